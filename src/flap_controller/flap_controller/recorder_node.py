"""The ``recorder`` node: chosen topics -> a crash-safe rosbag2 MCAP bag (raw CDR, rosbags).

Parameters: ``output`` (bag directory, must not exist), ``topics`` (list; empty = every topic
seen except /rosout and /parameter_events), ``split_period_s`` (files are closed and indexed this
often, so a SIGKILL loses at most that much), ``discovery_period_s``. Types are discovered from
the graph (``get_topic_names_and_types``); definitions come from rosbags' Jazzy typestore plus the
installed flap_msgs ``.msg`` files, and are embedded in the bag. Subscriptions are raw
(``raw=True``): the CDR bytes are written unchanged, stamped with the node clock (simulation
time under ``use_sim_time``), into deep histories (``SUBSCRIPTION_DEPTH``). SIGINT/SIGTERM
close the bag cleanly, after writing what has been received (``drain``).
"""

from __future__ import annotations

import atexit
import importlib
import time

from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from flap_controller.core.bagio import SplitBagWriter, make_typestore
from flap_controller.core.config import RecorderConfig
from flap_controller.node_params import declare_config
from flap_sim.ros_util import run_node

IGNORED = ('/rosout', '/parameter_events')
#: Each subscription's history. A recorder falls behind a lockstep sim (its state at 30-40x
#: real time, ~7000 messages/s, more than this Python writer takes on a shared core: measured
#: up to 9.6 s of sim time behind); a shallow history then drops the oldest unread messages
#: (with 1000, a 26 s flight lost 5 s of /flight_state and /odom). 100,000 holds a 1000 s
#: flight of 100 Hz state; the memory is spent only while the recorder is behind.
SUBSCRIPTION_DEPTH = 100_000
#: At shutdown the recorder writes what it has received and not yet taken (a recorder behind
#: its publishers would otherwise lose its tail): until nothing arrives for DRAIN_QUIET_S, at
#: most DRAIN_LIMIT_S, which is how long a stop takes while publishers keep publishing (a
#: flight's backlog took up to 1.4 s with 3000-4000 messages).
DRAIN_QUIET_S = 0.25
DRAIN_LIMIT_S = 3.0


def message_class(msgtype: str) -> type:
    """``pkg/msg/Name`` -> the generated Python class."""
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


class RecorderNode(Node):
    """Subscribes raw to the chosen topics once they appear and writes them to the bag."""

    def __init__(self) -> None:
        super().__init__('recorder')
        self.config: RecorderConfig = declare_config(self, RecorderConfig)
        if not self.config.output:
            raise ValueError('output must name the bag directory to create')
        self.wanted = {self._resolve(t) for t in self.config.topics}
        self.writer = SplitBagWriter(self.config.output, make_typestore(),
                                     self.config.split_period_s)
        # the bag is closed at interpreter exit too (close is idempotent): a signal that lands
        # while this constructor runs, or a shutdown that never reaches destroy_node, still
        # leaves a complete bag
        atexit.register(self.writer.close)
        self._subs: dict[str, object] = {}
        self._warned: set[str] = set()
        self.count = 0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.config.discovery_period_s, self._discover, clock=steady)
        self.create_timer(min(self.config.split_period_s, 1.0), self.writer.maybe_split,
                          clock=steady)
        self.get_logger().info(
            f'recording {sorted(self.wanted) or "all topics"} to {self.config.output}')
        self._discover()

    def _resolve(self, topic: str) -> str:
        if topic.startswith('/'):
            return topic
        ns = self.get_namespace().rstrip('/')
        return f'{ns}/{topic}'

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in IGNORED:
                continue
            if self.wanted and topic not in self.wanted:
                continue
            msgtype = types[0]
            try:
                self.writer.add_topic(topic, msgtype)
                cls = message_class(msgtype)
            except (ValueError, ImportError, AttributeError) as err:
                if topic not in self._warned:
                    self._warned.add(topic)
                    self.get_logger().warning(f'cannot record {topic} ({msgtype}): {err}')
                continue
            qos = self._qos_for(topic)
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self._on_message(t, data), qos, raw=True)
            self.get_logger().info(f'recording {topic} [{msgtype}]')

    def _qos_for(self, topic: str) -> QoSProfile:
        infos = self.get_publishers_info_by_topic(topic)
        latched = bool(infos) and all(
            i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        best_effort = any(
            i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
        return QoSProfile(
            depth=SUBSCRIPTION_DEPTH,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
            else ReliabilityPolicy.RELIABLE)

    def _on_message(self, topic: str, data: bytes) -> None:
        self.writer.write(topic, self.get_clock().now().nanoseconds, data)
        self.count += 1

    def drain(self, executor: Executor) -> None:
        """Write the messages received and not yet taken (``run_node`` calls this once the
        node is asked to stop, before ``destroy_node``)."""
        start = quiet_since = time.monotonic()
        count = before = self.count
        while (time.monotonic() - quiet_since < DRAIN_QUIET_S
               and time.monotonic() - start < DRAIN_LIMIT_S):
            executor.spin_once(timeout_sec=0.05)
            if self.count != count:
                count, quiet_since = self.count, time.monotonic()
        took = time.monotonic() - start
        if took >= DRAIN_LIMIT_S:
            self.get_logger().info(f'still receiving after {DRAIN_LIMIT_S:g} s (publishers '
                                   'still running): closing the bag')
        self.get_logger().info(f'stopping: wrote {count - before} messages received before '
                               f'the stop (in {took:.2f} s)')

    def destroy_node(self) -> None:
        """Close the bag (flush the last file, final metadata.yaml), then destroy."""
        self.writer.close()
        atexit.unregister(self.writer.close)
        self.get_logger().info(f'bag closed: {self.count} messages in {self.config.output}')
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``recorder`` executable."""
    return run_node(RecorderNode, args, events=True)


if __name__ == '__main__':
    raise SystemExit(main())
