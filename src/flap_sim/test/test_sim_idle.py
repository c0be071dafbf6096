"""An idle sim node stops its tick timer, and every callback that can give it work restarts it.

The node runs in this process (its callbacks called as the executor calls them), so the test
sees its timer: a paused, or in lockstep uncovered, flight must not run the executor through an
empty tick every millisecond (docs/design.md, "Lockstep timing"), and must fly again as soon as
it has something to fly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('flap_msgs')

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from flap_sim import convert  # noqa: E402
from flap_sim.sim_node import SimNode  # noqa: E402

pytestmark = pytest.mark.ros

GAIT = np.array([math.radians(30.0), 0.25, math.radians(2.0), math.radians(10.0), 0.25,
                 math.radians(1.0), math.radians(15.0), 0.3])


@pytest.fixture
def node():
    rclpy.init()
    sim = SimNode()
    executor = SingleThreadedExecutor()
    executor.add_node(sim)
    sim.spin = lambda n=20: [executor.spin_once(timeout_sec=0.005) for _ in range(n)]
    try:
        yield sim
    finally:
        executor.shutdown()
        sim.destroy_node()
        rclpy.shutdown()


def _pause(sim: SimNode, on: bool) -> None:
    sim.pause_callback(SetBool.Request(data=on), SetBool.Response())


@pytest.mark.parametrize('mode', ['lockstep', 'fast'])
def test_idle_ticks_stop_and_work_restarts_them(node, mode):
    assert node.set_parameters([Parameter('mode', value=mode)])[0].successful
    node.spin()
    if mode == 'lockstep':  # no command covers the first step: nothing to fly
        assert node.timer.is_canceled() and node.sim.t_s == 0.0
    node.wing_kinematics_callback(convert.genes_to_kinematics(GAIT))
    assert not node.timer.is_canceled()
    node.spin()
    flown = node.sim.t_s
    assert flown > 0.0 and not node.timer.is_canceled()
    _pause(node, True)
    node.spin()
    assert node.timer.is_canceled()
    node.spin()
    assert node.sim.t_s == flown  # paused: not a step
    _pause(node, False)
    assert not node.timer.is_canceled()
    node.spin()
    assert node.sim.t_s > flown


def test_realtime_keeps_ticking_while_paused(node):
    _pause(node, True)
    node.spin()
    assert not node.timer.is_canceled()
