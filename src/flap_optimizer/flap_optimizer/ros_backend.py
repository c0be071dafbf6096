"""The ``ros`` backend: EvaluateKinematics goals load-balanced over N headless sim instances.

A generation is split into chunks; each idle instance gets the next chunk. A chunk whose
instance dies (its process exits, its action server disappears), rejects the goal, aborts,
exceeds the per-goal timeout, or answers with results that do not fit the goal (a count other
than the goal's, a non-finite number, an unknown status: ``convert.results_from_msgs``) is put
back at the head of the queue for another instance; the failed instance is retired for the rest
of the session. Results are stored by index, so each individual is evaluated into the archive
exactly once, with the instance that produced it. Instances are started by the optimizer
(``flap_sim.orchestrator.NodeProcess``, namespaces ``/flap_<pid>/sim<i>``) or are already
running (``namespaces``).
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
import rclpy
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flap_msgs.action import EvaluateKinematics
from flap_msgs.msg import Generation
from flap_optimizer.convert import (
    BadAnswer,
    generation_to_msg,
    genes_to_msgs,
    protocol_to_msg,
    results_from_msgs,
)
from flap_optimizer.core.backend import BackendUnavailable, Evaluated, cpu_count
from flap_optimizer.core.config import ExperimentConfig
from flap_optimizer.core.runner import RunSummary
from flap_sim.core.protocol import EvaluationProtocol
from flap_sim.orchestrator import NodeProcess, ros_environment, wait_until
from flap_sim.ros_util import call_in_executor, probe_action

LOG = logging.getLogger(__name__)
#: How long an in-flight instance's action server may be missing before its goal fails.
SERVER_GONE_S = 3.0
#: The ROS domain of this project's commands when ROS_DOMAIN_ID is unset (docs/design.md).
DEFAULT_DOMAIN_ID = 42
#: The discovery range of this project's commands unless the user set one.
DEFAULT_DISCOVERY_RANGE = 'LOCALHOST'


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
                 server_wait_s: float = 10.0) -> None:
        self.node = node
        self.executor = executor
        self.chunk_size = chunk_size
        self.goal_timeout_s = goal_timeout_s
        self.retries = retries
        self.instances: list[Instance] = []
        managed = namespaces is None
        # the instances join this node's domain, whatever set it
        env = instance_environment(node.context.get_domain_id())
        if namespaces is None:
            n = instances or cpu_count()
            namespaces = [f'/flap_{os.getpid()}/sim{i}' for i in range(n)]
        for ns in namespaces:
            client = ActionClient(node, EvaluateKinematics, f'{ns.rstrip("/")}/evaluate')
            proc = None
            if managed:
                stem = ns.strip('/').replace('/', '_')
                log_path = (log_dir / f'{stem}.log') if log_dir else None
                proc = NodeProcess('sim', ['--ros-args', '-r', f'__ns:={ns}',
                                           '-p', 'publish_state:=false',
                                           '-p', 'evaluation_threads:=1'],
                                   env=env, log_path=log_path).start()
            self.instances.append(Instance(ns, client, proc))
        self._wait_ready(start_timeout_s, server_wait_s)

    def _wait_ready(self, start_timeout_s: float, server_wait_s: float) -> None:
        """Wait for every evaluate action server: an instance this backend started may take
        ``start_timeout_s`` (process start-up), one already running ``server_wait_s``."""
        start = time.monotonic()
        for inst in self.instances:
            wait_s = start_timeout_s if inst.process is not None else server_wait_s
            while not inst.client.server_is_ready():
                if inst.process is not None and not inst.process.running():
                    raise RuntimeError(f'sim instance {inst.namespace} exited at start-up:\n'
                                       f'{inst.process.log_text()[-2000:]}')
                if time.monotonic() - start > wait_s:
                    raise BackendUnavailable(self._not_found(inst, wait_s))
                inst.client.wait_for_server(timeout_sec=0.2)
        # one empty goal per instance, sent until answered: a response the server sends before
        # it has matched this client is lost (flap_sim.ros_util), and a lost goal response
        # would stall that instance's first chunk until goal_timeout_s
        probe = EvaluateKinematics.Goal(individuals=[],
                                        protocol=protocol_to_msg(EvaluationProtocol()))
        for inst in self.instances:
            probe_action(self._in_executor, inst.client, probe, wait_until,
                         f'sim instance {inst.namespace}', timeout_s=self.goal_timeout_s)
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
        """Instances still in service."""
        return [i for i in self.instances if i.alive]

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
            if (queue or any(i.chunk is not None for i in self.instances)) and not self.alive():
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

    def close(self) -> None:
        """Stop the instances this backend started."""
        for inst in self.instances:
            if inst.process is not None:
                inst.process.stop()
            self.node.destroy_client(inst.client)


def domain_id() -> int:
    """This process's ROS domain: ``ROS_DOMAIN_ID``, or ``DEFAULT_DOMAIN_ID`` where it is unset
    or empty (never a silent 0); ``ValueError`` naming the variable and its range otherwise."""
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return DEFAULT_DOMAIN_ID
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f'ROS_DOMAIN_ID={text!r} is not an integer in [0, 101]') from None
    if not 0 <= value <= 101:
        raise ValueError(f'ROS_DOMAIN_ID={value} outside the allowed range [0, 101]')
    return value


def instance_environment(domain: int) -> dict[str, str]:
    """The environment of a sim instance the optimizer starts: ``domain``, the fast-discovery
    profile, and LOCALHOST discovery unless the user set a range."""
    env = ros_environment(domain)
    if not env.get('ROS_AUTOMATIC_DISCOVERY_RANGE'):
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DEFAULT_DISCOVERY_RANGE
    return env


def prepare_ros_environment() -> str | None:
    """Before ``rclpy.init`` of the optimizer's own participant: the settings its sim instances
    get (``instance_environment``), so that they find each other.

    Sets ``ROS_DOMAIN_ID`` where it is unset (``DEFAULT_DOMAIN_ID``) and returns the line that
    says so (also logged at INFO); sets LOCALHOST discovery and the fast-discovery profile where
    the user set none. ``ValueError`` for a malformed ``ROS_DOMAIN_ID``.
    """
    domain = domain_id()
    env = instance_environment(domain)
    for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE'):
        if key in env and not os.environ.get(key):
            os.environ[key] = env[key]
    if os.environ.get('ROS_DOMAIN_ID', '').strip():
        return None
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    note = (f'ROS_DOMAIN_ID is unset: using ROS domain {domain} for the optimizer and its sim '
            f'instances (export ROS_DOMAIN_ID to choose; hand-started instances need the same)')
    LOG.info('%s', note)
    return note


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


class Session:
    """rclpy context, a node spun in a background thread, its Generation publisher."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.publisher = node.create_publisher(Generation, '/optimizer/generation', 10)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - shutdown races end the spin thread
            pass

    def publish(self, record: dict[str, Any]) -> None:
        """Publish one generation live."""
        self.publisher.publish(generation_to_msg(record))

    def close(self) -> None:
        """Stop spinning and join the spin thread (a thread still inside rclpy at interpreter
        exit aborts the process: 'terminate called without an active exception')."""
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=5.0)
        self.publisher.destroy()


def run_session(node: Node, config: ExperimentConfig, out: Path, *, resume: bool,
                namespaces: list[str] | None = None) -> list[RunSummary]:
    """Run (or resume) every run of ``config`` with the ros backend on ``node``."""
    from flap_optimizer.bag import write_generation_bag
    from flap_optimizer.core.experiment import run_all

    session = Session(node)
    backend: RosBackend | None = None
    try:
        ev = config.evaluation
        backend = RosBackend(node, session.executor, namespaces, ev.instances, ev.chunk_size,
                             ev.goal_timeout_s, ev.retries, log_dir=Path(out) / '.logs',
                             server_wait_s=ev.server_wait_s)
        return run_all(config, out, backend, resume=resume, on_generation=session.publish,
                       should_stop=lambda: not rclpy.ok(), bag_writer=write_generation_bag)
    finally:
        if backend is not None:
            backend.close()
        session.close()


def init_interruptible(args: list[str] | None = None) -> None:
    """``rclpy.init`` without rclpy's signal handlers; SIGINT and SIGTERM raise
    KeyboardInterrupt in the main thread instead.

    rclpy's handler shuts the context down from under the dispatch loop (a traceback from
    whatever rclpy call came next, and the sim instances left to the atexit hooks); this way the
    run stops between two calls, the ``finally`` blocks stop the instances, and every generation
    already checkpointed stays resumable.
    """
    import signal

    from rclpy.signals import SignalHandlerOptions

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)


def run_with_ros(config: ExperimentConfig, out: Path, *, resume: bool,
                 namespaces: list[str] | None = None) -> list[RunSummary]:
    """``flap optimize --backend ros``: the optimizer node in this process."""
    owns = not rclpy.ok()
    if owns:
        prepare_ros_environment()
        init_interruptible()
    node = rclpy.create_node('optimizer')
    try:
        return run_session(node, config, out, resume=resume, namespaces=namespaces)
    finally:
        node.destroy_node()
        if owns:
            rclpy.try_shutdown()
