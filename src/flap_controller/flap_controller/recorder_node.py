"""The ``recorder`` node: chosen topics -> a crash-safe rosbag2 MCAP bag (raw CDR, rosbags).

Parameters: ``output`` (bag directory, must not exist), ``topics`` (list; empty = every topic
seen except /rosout and /parameter_events), ``split_period_s`` (files are closed and indexed this
often, so a SIGKILL loses at most that much), ``discovery_period_s``. Types are discovered from
the graph (``get_topic_names_and_types``); definitions come from rosbags' Jazzy typestore plus the
installed flap_msgs ``.msg`` files, and are embedded in the bag. Subscriptions are raw
(``raw=True``): the CDR bytes are written unchanged, stamped with the node clock (simulation
time under ``use_sim_time``). SIGINT/SIGTERM close the bag cleanly.
"""

from __future__ import annotations

import atexit
import importlib

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from flap_controller.core.bagio import SplitBagWriter, make_typestore
from flap_controller.core.config import RecorderConfig
from flap_controller.node_params import declare_config
from flap_sim.ros_util import run_node

IGNORED = ('/rosout', '/parameter_events')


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
            depth=1000,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
            else ReliabilityPolicy.RELIABLE)

    def _on_message(self, topic: str, data: bytes) -> None:
        self.writer.write(topic, self.get_clock().now().nanoseconds, data)
        self.count += 1

    def destroy_node(self) -> None:
        """Close the bag (flush the last file, final metadata.yaml), then destroy."""
        self.writer.close()
        atexit.unregister(self.writer.close)
        self.get_logger().info(f'bag closed: {self.count} messages in {self.config.output}')
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``recorder`` executable."""
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
