"""A whole optimization over ROS: the optimizer's node and executor, its live Generation topic,
and the ros backend for the runs (``run_session``, ``run_with_ros``).
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flap_msgs.msg import Generation
from flap_optimizer.convert import (
    generation_to_msg,
)
from flap_optimizer.core.config import ExperimentConfig
from flap_optimizer.core.runner import Interrupted, RunSummary
from flap_optimizer.ros_backend import RosBackend
from flap_optimizer.ros_environment import prepare_ros_environment

LOG = logging.getLogger(__name__)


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
                namespaces: list[str] | None = None, instances: int | None = None,
                stop: threading.Event | None = None) -> list[RunSummary]:
    """Run (or resume) every run of ``config`` with the ros backend on ``node``.

    ``instances``: the sim instances this run starts; None: ``evaluation.instances`` (0 = one
    per core) without ``namespaces``, none beside them (the running instances do the work).
    ``stop`` (set by ``stop_on_signals``): the run stops after its last finished generation
    (mid-generation, the dispatch stops at once) and ``Interrupted`` is raised."""
    from flap_optimizer.bag import write_generation_bag
    from flap_optimizer.core.experiment import run_all

    stop = stop or threading.Event()
    session = Session(node)
    backend: RosBackend | None = None
    try:
        ev = config.evaluation
        if instances is None:
            instances = ev.instances if namespaces is None else 0
        backend = RosBackend(node, session.executor, namespaces, instances, ev.chunk_size,
                             ev.goal_timeout_s, ev.retries, log_dir=Path(out) / '.logs',
                             server_wait_s=ev.server_wait_s, stop=stop)
        summaries = run_all(config, out, backend, resume=resume,
                            on_generation=session.publish,
                            should_stop=lambda: stop.is_set() or not rclpy.ok(),
                            bag_writer=write_generation_bag)
        if stop.is_set():
            raise Interrupted('stop requested')
        return summaries
    finally:
        if backend is not None:
            backend.close()
        session.close()


def init_without_signal_handlers(args: list[str] | None = None) -> None:
    """``rclpy.init`` without rclpy's signal handlers: its handler shuts the context down
    from under the dispatch loop (a traceback from whatever rclpy call came next, and the sim
    instances left to the atexit hooks). The caller holds ``stop_on_signals`` instead."""
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)


def run_with_ros(config: ExperimentConfig, out: Path, *, resume: bool,
                 namespaces: list[str] | None = None, instances: int | None = None,
                 stop: threading.Event | None = None) -> list[RunSummary]:
    """``flap optimize --backend ros``: the optimizer node in this process; ``instances`` and
    ``stop`` as in ``run_session``."""
    owns = not rclpy.ok()
    if owns:
        prepare_ros_environment()
        init_without_signal_handlers()
    node = rclpy.create_node('optimizer')
    try:
        return run_session(node, config, out, resume=resume, namespaces=namespaces,
                           instances=instances, stop=stop)
    finally:
        node.destroy_node()
        if owns:
            rclpy.try_shutdown()
