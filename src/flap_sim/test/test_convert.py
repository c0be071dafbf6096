"""Round trips and frame conventions of flap_sim.convert (messages only, no DDS)."""

import math

import numpy as np
import pytest

pytest.importorskip('flap_msgs')

from builtin_interfaces.msg import Duration  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from flap_sim import convert  # noqa: E402
from flap_sim.core.joint_command import TrajectoryError, TrajectoryLimits  # noqa: E402
from flap_sim.core.protocol import EvaluationProtocol, EvaluationResult  # noqa: E402
from flap_sim.core.sim_config import SimConfig  # noqa: E402
from flap_sim.core.simulator import Snapshot  # noqa: E402

SNAP = Snapshot(1.25, 3.0, -0.5, 10.0, -1.0, 0.2, 0.1, 10.05, 0.03, (0.1, 0.2, 0.3),
                (1.0, 2.0, 3.0), 15.0, 5.0, 20.0, 'ok', '')


def test_genes_round_trip():
    genes = np.array([0.5, 0.4, 0.05, 0.3, 0.25, -0.02, 0.35, 0.3])
    msg = convert.genes_to_kinematics(genes)
    assert msg.period == 0.4 and msg.outer_twist_offset == -0.02
    np.testing.assert_array_equal(convert.kinematics_to_genes(msg), genes)


def test_protocol_round_trip_and_validation():
    p = EvaluationProtocol(duration_s=4.0, window_s=2.0, dt_s=1e-3, initial_speed_mps=12.0)
    assert convert.protocol_from_msg(convert.protocol_to_msg(p)) == p
    msg = convert.protocol_to_msg(p)
    msg.window = 10.0
    with pytest.raises(ValueError, match='window_s'):
        convert.protocol_from_msg(msg)
    assert convert.protocol_from_msg(type(msg)()) == EvaluationProtocol()


@pytest.mark.parametrize('name, bad', [('duration_s', math.nan), ('window_s', math.inf),
                                       ('dt_s', True), ('max_airspeed_mps', math.nan),
                                       ('altitude_band_m', '1.0')])
def test_protocol_refuses_non_numbers_naming_the_field(name, bad):
    with pytest.raises(ValueError, match=f'{name}=.* must be a finite number'):
        EvaluationProtocol(**{name: bad})
    with pytest.raises(ValueError, match=r'window_s=30.0 outside the allowed range \[0.01, 20\]'):
        EvaluationProtocol(duration_s=20.0, window_s=30.0)


def test_checked_genes_names_the_field_and_the_design_box():
    genes = np.array([0.5, 0.4, 0.0, 0.3, 0.2, 0.0, 0.4, 0.5])
    np.testing.assert_array_equal(convert.checked_genes(convert.genes_to_kinematics(genes)),
                                  genes)
    edge = genes.copy()
    edge[0] = -1e-13  # rounding below the box's lower edge 0 is tolerated, and kept
    got = convert.checked_genes(convert.genes_to_kinematics(edge), 'goal')
    assert got[0] == -1e-13
    bad = genes.copy()
    bad[1] = 2.0
    with pytest.raises(ValueError,
                       match=r'^goal.period=2.0 outside the allowed range \[0.2, 1\]$'):
        convert.checked_genes(convert.genes_to_kinematics(bad), 'goal')
    bad[1] = math.nan
    with pytest.raises(ValueError,
                       match=r'^goal.period=nan must be a finite number in \[0.2, 1\]'):
        convert.checked_genes(convert.genes_to_kinematics(bad), 'goal')


def test_result_round_trip_and_non_finite():
    r = EvaluationResult(10.5, 20.0, 18.0, 0.1, 0.4, 19.6, 0.0, 'not_level', 'band', 60.0, 2.0)
    assert convert.result_from_msg(convert.result_to_msg(r)) == r
    bad = EvaluationResult(math.nan, 20.0, 18.0, 0.1, 0.4, 19.6, 0.0, 'ok')
    msg = convert.result_to_msg(bad)
    assert msg.speed == 0.0 and msg.status == msg.STATUS_INVALID and 'non-finite' in msg.reason


def test_state_messages_and_frames():
    fs = convert.flight_state_msg(SNAP, 'world')
    assert fs.header.stamp.sec == 1 and fs.header.stamp.nanosec == 250_000_000
    assert fs.x == 3.0 and list(fs.joint_angles) == [0.1, 0.2, 0.3] and fs.energy == 20.0
    odom = convert.odometry_msg(SNAP, 'world', 'base_link')
    q = odom.pose.pose.orientation
    # Nose-up pitch: the body x axis (rotated by the quaternion) points up.
    w, y = q.w, q.y
    nose_z = -2 * w * y  # z component of R(q) e_x for a rotation about y only
    assert nose_z == pytest.approx(math.sin(0.2)) and w * w + y * y == pytest.approx(1.0)
    u = odom.twist.twist.linear.x
    assert u == pytest.approx(10.0 * math.cos(0.2) - 1.0 * math.sin(0.2))
    assert odom.twist.twist.angular.y == -0.1
    js = convert.joint_state_msg(SNAP)
    assert js.name[0] == 'left_dihedral' and list(js.position[:2]) == [0.1, 0.1]
    assert js.velocity[-1] == 3.0


def test_non_finite_snapshot_never_reaches_a_message():
    bad = Snapshot(1.0, math.inf, math.nan, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0, (math.nan, 0.0, 0.0),
                   (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 'ok', '')
    fs = convert.flight_state_msg(bad, 'world')
    assert fs.status == fs.STATUS_INVALID and fs.x == 0.0 and fs.joint_angles[0] == 0.0
    assert 'non-finite' in fs.reason


def test_joint_command_from_msg():
    cfg = SimConfig()
    limits = TrajectoryLimits(cfg.joint_lower_rad, cfg.joint_upper_rad)
    msg = JointTrajectory(joint_names=['dihedral', 'inner_twist', 'outer_twist'])
    msg.header.stamp.sec = 2
    msg.points = [JointTrajectoryPoint(positions=[0.1, 0.0, 0.0],
                                       time_from_start=Duration(sec=0, nanosec=500_000_000))]
    cmd = convert.joint_command_from_msg(msg, 2.1, limits)
    assert cmd.times_s[0] == pytest.approx(2.5) and cmd.q[0, 0] == 0.1
    msg.points[0].positions = [1.0, 0.0, 0.0]
    with pytest.raises(TrajectoryError, match='dihedral'):
        convert.joint_command_from_msg(msg, 2.1, limits)
