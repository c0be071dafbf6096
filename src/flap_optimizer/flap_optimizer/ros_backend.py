"""The ``ros`` backend: EvaluateKinematics goals load-balanced over N headless sim instances.

A generation is split into chunks; each idle instance gets the next chunk. A chunk whose
instance dies (its process exits, its action server disappears), rejects the goal, aborts,
exceeds the per-goal timeout, or answers with results that do not fit the goal (a count other
than the goal's, a non-finite number, an unknown status: ``convert.results_from_msgs``) is put
back at the head of the queue for another instance; the failed instance is retired for the rest
of the session. Results are stored by index, so each individual is evaluated into the archive
exactly once, with the instance that produced it. Instances are started by the optimizer
(``flap_sim.orchestrator.NodeProcess``, namespaces ``/flap_<pid>/sim<i>``), are already
running (``namespaces``), or both in one run (``namespaces`` and ``instances`` > 0). A failed
instance the optimizer started is replaced by a new one (the next ``sim<i>``; it takes chunks
once its action server has answered a probe goal), at most ``retries`` times per instance
started at first; an instance already running is not replaced.
Managed instances get SIGTERM from the kernel if the optimizer dies, even by SIGKILL.

Interruption: the stop flag (``flap_sim.orchestrator.stop_on_signals``, set by SIGINT/SIGTERM)
is checked between generations (the run stops after its last checkpoint) and in every wait of
this module (``Interrupted`` is raised there, never from a signal handler).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.node import Node

from flap_msgs.action import EvaluateKinematics
from flap_optimizer.convert import (
    BadAnswer,
    genes_to_msgs,
    protocol_to_msg,
    results_from_msgs,
)
from flap_optimizer.core.backend import BackendUnavailable, Evaluated, cpu_count
from flap_optimizer.core.runner import Interrupted
from flap_optimizer.ros_environment import instance_environment
from flap_sim.core.protocol import EvaluationProtocol
from flap_sim.orchestrator import NodeProcess, stop_together, wait_until
from flap_sim.ros_util import call_in_executor, probe_action

LOG = logging.getLogger(__name__)
#: How long an in-flight instance's action server may be missing before its goal fails.
SERVER_GONE_S = 3.0


@dataclass
class Instance:
    """One sim instance as seen by the dispatcher."""

    namespace: str
    client: ActionClient
    process: NodeProcess | None = None
    alive: bool = True
    evaluated: int = 0
    # in-flight goal: (chunk index, send future, result future, goal handle, start time)
    chunk: int | None = None
    send_future: Any = None
    result_future: Any = None
    handle: Any = None
    started: float = 0.0
    gone_since: float | None = None
    failures: list[str] = field(default_factory=list)
    #: a replacement whose action server has not answered its probe yet (takes no chunks)
    starting: bool = False
    #: when the process was started (replacements: their start-up deadline counts from it)
    launched: float = 0.0

    @property
    def label(self) -> str:
        """The instance column of the archive: the namespace without the leading slash."""
        return self.namespace.strip('/')


class RosBackend:
    """Evaluates batches over sim instances through a node spun by a background executor."""

    name = 'ros'

    def __init__(self, node: Node, executor: Any, namespaces: list[str] | None = None,
                 instances: int = 0,
                 chunk_size: int = 0, goal_timeout_s: float = 600.0, retries: int = 3,
                 log_dir: Path | None = None, start_timeout_s: float = 120.0,
                 server_wait_s: float = 10.0, stop: threading.Event | None = None) -> None:
        self.node = node
        self.executor = executor
        self.chunk_size = chunk_size
        self.goal_timeout_s = goal_timeout_s
        self.retries = retries
        self.start_timeout_s = start_timeout_s
        self.stop = stop or threading.Event()
        self.log_dir = log_dir
        self.instances: list[Instance] = []
        # the instances join this node's domain, whatever set it
        self.env = instance_environment(node.context.get_domain_id())
        # without namespaces, ``instances`` (0 = one per core) are started; with them,
        # ``instances`` more are started beside the running ones (0 = none)
        n = (instances or cpu_count()) if namespaces is None else instances
        self._next_index = n
        for ns in namespaces or []:
            client = ActionClient(node, EvaluateKinematics, f'{ns.rstrip("/")}/evaluate')
            self.instances.append(Instance(ns, client))
        for i in range(n):
            self.instances.append(self._start_instance(i))
        #: replacements this session may still start (``retries`` per managed instance)
        self.replacements_left = retries * sum(i.process is not None for i in self.instances)
        try:
            self._wait_ready(start_timeout_s, server_wait_s)
        except BaseException:  # a running instance not found: stop the ones started beside it
            self.close()
            raise

    def _start_instance(self, index: int) -> Instance:
        """Start the managed sim instance ``/flap_<pid>/sim<index>`` (not waited for)."""
        ns = f'/flap_{os.getpid()}/sim{index}'
        client = ActionClient(self.node, EvaluateKinematics, f'{ns}/evaluate')
        stem = ns.strip('/').replace('/', '_')
        log_path = (self.log_dir / f'{stem}.log') if self.log_dir else None
        proc = NodeProcess('sim', ['--ros-args', '-r', f'__ns:={ns}',
                                   '-p', 'publish_state:=false',
                                   '-p', 'evaluation_threads:=1'],
                           env=self.env, log_path=log_path, die_with_parent=True).start()
        return Instance(ns, client, proc, launched=time.monotonic())

    def _wait(self, predicate: Any, timeout_s: float) -> bool:
        """``wait_until`` that raises ``Interrupted`` as soon as the stop flag is set."""
        def done() -> bool:
            if self.stop.is_set():
                raise Interrupted('stop requested')
            return bool(predicate())

        return wait_until(done, timeout_s)

    def _probe(self, inst: Instance) -> None:
        """One empty goal, sent until answered: a response the server sends before it has
        matched this client is lost (flap_sim.ros_util), and a lost goal response would stall
        that instance's first chunk until goal_timeout_s. Its deadline is not the goal timeout
        (a short one is for evaluations): the first goal loads the engine, seconds."""
        probe = EvaluateKinematics.Goal(individuals=[],
                                        protocol=protocol_to_msg(EvaluationProtocol()))
        probe_action(self._in_executor, inst.client, probe, self._wait,
                     f'sim instance {inst.namespace}',
                     timeout_s=max(self.goal_timeout_s, self.start_timeout_s))

    def _wait_ready(self, start_timeout_s: float, server_wait_s: float) -> None:
        """Wait for every evaluate action server: an instance this backend started may take
        ``start_timeout_s`` (process start-up), one already running ``server_wait_s``."""
        start = time.monotonic()
        # all at once: a running instance that is missing is reported after server_wait_s,
        # not after the start-up of the instances this run starts beside it
        pending = list(self.instances)
        while pending:
            if self.stop.is_set():
                raise Interrupted('stop requested')
            for inst in list(pending):
                if inst.client.server_is_ready():
                    pending.remove(inst)
                    continue
                if inst.process is not None and not inst.process.running():
                    raise RuntimeError(f'sim instance {inst.namespace} exited at start-up:\n'
                                       f'{inst.process.log_text()[-2000:]}')
                wait_s = start_timeout_s if inst.process is not None else server_wait_s
                if time.monotonic() - start > wait_s:
                    raise BackendUnavailable(self._not_found(inst, wait_s))
            if pending:
                time.sleep(0.05)
        for inst in self.instances:
            self._probe(inst)
        LOG.info('%d sim instances ready: %s', len(self.instances),
                 ', '.join(i.namespace for i in self.instances))

    def _not_found(self, inst: Instance, wait_s: float) -> str:
        """One line: which instance was not found, and what to check."""
        ns = inst.namespace.rstrip('/')
        here = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or 'unset (ROS default SUBNET)'
        how = ('started by this run' if inst.process is not None
               else 'given by --instances-namespaces')
        return (f'sim instance {ns} ({how}): no action server {ns}/evaluate found within '
                f'{wait_s:g} s; check that a sim runs under namespace {ns} on ROS domain '
                f'{self.node.context.get_domain_id()} (ROS_DOMAIN_ID) with a discovery range '
                f'that reaches this process (ROS_AUTOMATIC_DISCOVERY_RANGE here: {here}; SUBNET '
                f'on both sides for another machine), or raise evaluation.server_wait_s '
                f'(--server-wait)')

    def _in_executor(self, fn: Any, *args: Any) -> Any:
        """``fn(*args)`` run on the executor thread (rclpy's ActionClient is not thread-safe)."""
        return call_in_executor(self.executor, fn, *args)

    def alive(self) -> list[Instance]:
        """Instances in service (replacements once they have answered their probe)."""
        return [i for i in self.instances if i.alive and not i.starting]

    def starting(self) -> list[Instance]:
        """Replacements started and not yet in service."""
        return [i for i in self.instances if i.alive and i.starting]

    def _replace(self, failed: Instance) -> None:
        """Start a replacement for a failed managed instance, while the budget lasts."""
        if failed.process is None:
            return
        if self.replacements_left <= 0:
            LOG.warning('sim instance %s is not replaced: every replacement of this run '
                        '(evaluation.retries per instance) has been used', failed.namespace)
            return
        self.replacements_left -= 1
        inst = self._start_instance(self._next_index)
        self._next_index += 1
        inst.starting = True
        self.instances.append(inst)
        LOG.warning('sim instance %s started to replace %s', inst.namespace, failed.namespace)

    def _admit_replacements(self) -> None:
        """Put replacements whose server answers into service; give up on failed starts."""
        for inst in self.starting():
            assert inst.process is not None
            failure = None
            if not inst.process.running():
                code = inst.process.process.returncode if inst.process.process else None
                failure = f'exited at start-up with code {code}'
            elif time.monotonic() - inst.launched > self.start_timeout_s:
                failure = f'no action server after {self.start_timeout_s:g} s'
            elif inst.client.server_is_ready():
                try:
                    self._probe(inst)
                except (TimeoutError, RuntimeError) as err:
                    failure = f'probe goal failed: {err}'
                else:
                    inst.starting = False
                    LOG.warning('sim instance %s (replacement) is in service', inst.namespace)
                    continue
            else:
                continue
            inst.starting = False
            self._retire(inst, failure)

    # ------------------------------------------------------------------ dispatch
    def evaluate(self, genes: np.ndarray, protocol: EvaluationProtocol) -> list[Evaluated]:
        """Evaluate ``genes`` (N, 8): chunks to idle instances, failed chunks re-dispatched."""
        genes = np.asarray(genes, dtype=np.float64).reshape(-1, 8)
        n = genes.shape[0]
        proto_msg = protocol_to_msg(protocol)
        size = self.chunk_size or auto_chunk_size(n, len(self.alive()))
        # strided chunks: individual i goes to chunk i % n_chunks, so that every chunk mixes
        # cheap gaits (a guard ends them early) and full flights, and instances finish together
        n_chunks = -(-n // size)
        chunks = [np.arange(k, n, n_chunks) for k in range(n_chunks)]
        queue: deque[int] = deque(range(len(chunks)))
        attempts = [0] * len(chunks)
        results: list[Evaluated | None] = [None] * n
        while queue or any(i.chunk is not None for i in self.instances):
            if self.stop.is_set():
                raise Interrupted('stop requested')
            self._admit_replacements()
            for inst in self.alive():
                if inst.chunk is None and queue:
                    k = queue.popleft()
                    goal = EvaluateKinematics.Goal(individuals=genes_to_msgs(genes[chunks[k]]),
                                                   protocol=proto_msg)
                    inst.chunk, inst.started, inst.gone_since = k, time.monotonic(), None
                    inst.handle = inst.result_future = None
                    # sent from the executor thread: rclpy's send_goal_async races with a
                    # goal response handled concurrently in another thread
                    inst.send_future = self.executor.create_task(
                        _send_goal, inst.client, goal)
            for inst in self.instances:
                if inst.chunk is None:
                    continue
                k = inst.chunk
                failure = self._poll(inst, chunks[k], results)
                if failure is None:
                    continue
                if failure == '':
                    inst.evaluated += len(chunks[k])
                    inst.chunk = None
                    continue
                self._retire(inst, failure)
                attempts[k] += 1
                if attempts[k] > self.retries:
                    raise RuntimeError(f'chunk {k} failed {attempts[k]} times; last: '
                                       f'{failure}')
                queue.appendleft(k)
            if ((queue or any(i.chunk is not None for i in self.instances))
                    and not self.alive() and not self.starting()):
                raise RuntimeError('every sim instance failed: ' + '; '.join(
                    f'{i.namespace}: {i.failures[-1] if i.failures else "?"}'
                    for i in self.instances))
            time.sleep(0.002)
        assert all(r is not None for r in results)
        return [r for r in results if r is not None]

    def _poll(self, inst: Instance, chunk: np.ndarray,
              results: list[Evaluated | None]) -> str | None:
        """None: still running; '': done (results stored); otherwise the failure reason."""
        now = time.monotonic()
        if inst.process is not None and not inst.process.running():
            return f'process exited with code {inst.process.process.returncode}'  # type: ignore
        if now - inst.started > self.goal_timeout_s:
            return f'goal timed out after {self.goal_timeout_s:.0f} s'
        if not inst.client.server_is_ready():
            inst.gone_since = inst.gone_since or now
            if now - inst.gone_since > SERVER_GONE_S:
                return 'action server disappeared'
        else:
            inst.gone_since = None
        if inst.result_future is None:
            if not inst.send_future.done():
                return None
            inner = inst.send_future.result()
            if not inner.done():
                return None
            handle = inner.result()
            if handle is None or not handle.accepted:
                return 'goal rejected'
            inst.handle = handle
            inst.result_future = handle.get_result_async()
            return None
        if not inst.result_future.done():
            return None
        response = inst.result_future.result()
        if response is None or response.status != GoalStatus.STATUS_SUCCEEDED:
            status = None if response is None else response.status
            return f'goal ended with status {status}'
        try:  # checked whole before any is stored: a bad answer stores nothing
            checked = results_from_msgs(list(response.result.results), len(chunk))
        except BadAnswer as err:
            return f'bad answer: {err}'
        for j, result in enumerate(checked):
            results[int(chunk[j])] = Evaluated(result, inst.label)
        return ''

    def _retire(self, inst: Instance, reason: str) -> None:
        LOG.warning('sim instance %s failed (%s); its chunk goes to another instance',
                    inst.namespace, reason)
        was_managed = inst.process is not None
        inst.failures.append(reason)
        inst.alive = False
        if inst.handle is not None:
            try:
                inst.handle.cancel_goal_async()
            except Exception:  # noqa: BLE001 - best effort on a dead server
                pass
        inst.chunk = None
        if inst.process is not None:
            inst.process.stop(timeout_s=2.0)
        if was_managed:
            self._replace(inst)

    def close(self) -> None:
        """Stop the instances this backend started (at once: ``stop_together``)."""
        stop_together([inst.process for inst in self.instances if inst.process is not None])
        for inst in self.instances:
            self.node.destroy_client(inst.client)


def _send_goal(client: ActionClient, goal: Any) -> Any:
    return client.send_goal_async(goal)


#: Gaits the batch engine advances side by side (flap_sim.core.lanes.LANES): chunks are
#: multiples of it so that no instance runs a half-empty lane block.
ENGINE_LANES = 16


def auto_chunk_size(n: int, instances: int) -> int:
    """One chunk per instance, rounded up to whole lane blocks (a goal costs a round trip,
    and the engine is most efficient on full blocks); a failed chunk is re-dispatched whole."""
    per_instance = -(-n // max(1, instances))
    return max(1, -(-per_instance // ENGINE_LANES) * ENGINE_LANES)


