"""Message <-> core conversion for flap_sim (the only module that knows both sides).

Frames (REP 103): the world frame (``frame_id``, default ``world``) has x forward (initial
flight direction), y left, z up; the body frame (``child_frame_id``, default ``base_link``) has
x towards the nose, y left, z up. Body pitch theta is nose-up positive, which in this
right-handed frame is a rotation by -theta about y: the orientation quaternion is
(w, x, y, z) = (cos(theta/2), 0, -sin(theta/2), 0). As nav_msgs/Odometry specifies, the pose is
in the world frame and the twist in the body frame: linear (u, 0, w) with
u = vx cos(theta) + vz sin(theta), w = -vx sin(theta) + vz cos(theta), angular (0, -pitch_rate, 0).
Joint states carry six joints (``SIX_JOINT_NAMES``); both wings mirror, so left and right have
equal values, each signed the same way on its wing (dihedral tip up, twists leading edge up).
Nothing non-finite is ever put into a message: ``finite_snapshot`` replaces a non-finite field
by 0 and marks the state invalid.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from flap_msgs.msg import EvaluationProtocol as ProtocolMsg
from flap_msgs.msg import EvaluationResult as ResultMsg
from flap_msgs.msg import FlightState
from flap_msgs.msg import WingKinematics as KinematicsMsg
from flap_sim.core.checks import check_float
from flap_sim.core.joint_command import (
    SIX_JOINT_NAMES,
    SIX_TO_SYMMETRIC,
    JointCommand,
    TrajectoryLimits,
    parse_command,
)
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES
from flap_sim.core.protocol import (
    STATUS_INVALID,
    STATUS_NOT_LEVEL,
    STATUS_OK,
    EvaluationProtocol,
    EvaluationResult,
)
from flap_sim.core.simulator import Snapshot

#: WingKinematics message fields, in gene order (SI in both).
KINEMATICS_FIELDS: tuple[str, ...] = (
    'dihedral_amplitude', 'period', 'inner_twist_offset', 'inner_twist_amplitude',
    'inner_twist_phase', 'outer_twist_offset', 'outer_twist_amplitude', 'outer_twist_phase')

RESULT_STATUS = {STATUS_OK: ResultMsg.STATUS_OK, STATUS_NOT_LEVEL: ResultMsg.STATUS_NOT_LEVEL,
                 STATUS_INVALID: ResultMsg.STATUS_INVALID}
RESULT_STATUS_NAME = {v: k for k, v in RESULT_STATUS.items()}

_SNAPSHOT_FLOATS = ('t_s', 'x_m', 'z_m', 'vx_mps', 'vz_mps', 'pitch_rad', 'pitch_rate_radps',
                    'airspeed_mps', 'alpha_rad', 'positive_power_w', 'net_power_w',
                    'energy_used_j')


# --- time -----------------------------------------------------------------------------------

def time_to_msg(t_s: float) -> TimeMsg:
    """Sim time [s] (finite, >= 0) as builtin_interfaces/Time."""
    ns = max(0, int(round(t_s * 1e9)))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_from_msg(stamp: TimeMsg | DurationMsg) -> float:
    """builtin_interfaces/Time or Duration as seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def clock_msg(t_s: float) -> Clock:
    """A rosgraph_msgs/Clock at sim time ``t_s``."""
    return Clock(clock=time_to_msg(t_s))


# --- kinematics, protocol, results ----------------------------------------------------------

def kinematics_to_genes(msg: KinematicsMsg) -> np.ndarray:
    """WingKinematics message -> genes (8,) in ``GENE_NAMES`` order (not checked)."""
    return np.array([float(getattr(msg, f)) for f in KINEMATICS_FIELDS], dtype=np.float64)


def checked_genes(msg: KinematicsMsg, where: str = 'wing_kinematics') -> np.ndarray:
    """Genes of ``msg``; ``ValueError`` naming ``where``.field, value and the design box range."""
    genes = kinematics_to_genes(msg)
    for j, field in enumerate(KINEMATICS_FIELDS):
        v, lo, hi = float(genes[j]), float(DESIGN_LOWER[j]), float(DESIGN_UPPER[j])
        # a gene within 1e-12 of the box (rounding of a converted value) counts as on its edge
        if lo - 1e-12 <= v <= hi + 1e-12:
            v = min(max(v, lo), hi)
        check_float(f'{where}.{field}', v, lo, hi)
    return genes


def genes_to_kinematics(genes: np.ndarray) -> KinematicsMsg:
    """Genes (8,) -> WingKinematics message."""
    values = np.asarray(genes, dtype=np.float64).reshape(len(GENE_NAMES))
    return KinematicsMsg(**{f: float(v) for f, v in zip(KINEMATICS_FIELDS, values, strict=True)})


def protocol_from_msg(msg: ProtocolMsg, base: EvaluationProtocol | None = None
                      ) -> EvaluationProtocol:
    """EvaluationProtocol message -> dataclass (guards from ``base``); ValueError if invalid."""
    return replace(base or EvaluationProtocol(), duration_s=float(msg.duration),
                   window_s=float(msg.window), dt_s=float(msg.dt),
                   initial_speed_mps=float(msg.initial_speed),
                   altitude_band_m=float(msg.altitude_band))


def protocol_to_msg(protocol: EvaluationProtocol) -> ProtocolMsg:
    """EvaluationProtocol dataclass -> message (the guards are not carried)."""
    return ProtocolMsg(duration=float(protocol.duration_s), window=float(protocol.window_s),
                       dt=float(protocol.dt_s), initial_speed=float(protocol.initial_speed_mps),
                       altitude_band=float(protocol.altitude_band_m))


def _finite(value: float) -> float:
    v = float(value)
    return v if math.isfinite(v) else 0.0


def result_to_msg(result: EvaluationResult) -> ResultMsg:
    """EvaluationResult dataclass -> message (non-finite numbers become 0, status invalid)."""
    values = [result.speed_mps, result.power_w, result.net_power_w, result.altitude_change_m,
              result.altitude_band_m, result.window_s, result.violation, result.sim_time_s,
              result.wall_time_s]
    status, reason = RESULT_STATUS[result.status], result.reason
    if not all(math.isfinite(float(v)) for v in values):
        status, reason = ResultMsg.STATUS_INVALID, (reason + '; ' if reason else '') + 'non-finite'
    return ResultMsg(
        speed=_finite(result.speed_mps), power=_finite(result.power_w),
        net_power=_finite(result.net_power_w), altitude_change=_finite(result.altitude_change_m),
        altitude_band=_finite(result.altitude_band_m), window=_finite(result.window_s),
        violation=_finite(result.violation), status=status, reason=reason,
        sim_time=_finite(result.sim_time_s), wall_time=_finite(result.wall_time_s))


def result_from_msg(msg: ResultMsg) -> EvaluationResult:
    """EvaluationResult message -> dataclass."""
    return EvaluationResult(
        speed_mps=msg.speed, power_w=msg.power, net_power_w=msg.net_power,
        altitude_change_m=msg.altitude_change, altitude_band_m=msg.altitude_band,
        window_s=msg.window, violation=msg.violation,
        status=RESULT_STATUS_NAME.get(msg.status, STATUS_INVALID), reason=msg.reason,
        sim_time_s=msg.sim_time, wall_time_s=msg.wall_time)


# --- joint commands -------------------------------------------------------------------------

def joint_command_from_msg(msg: JointTrajectory, now_s: float, limits: TrajectoryLimits
                           ) -> JointCommand:
    """JointTrajectory -> validated ``JointCommand``; raises ``TrajectoryError`` naming the field.

    ``time_from_start`` is relative to ``header.stamp`` in sim time; a zero stamp means now.
    """
    points = msg.points
    return parse_command(
        list(msg.joint_names), time_from_msg(msg.header.stamp),
        [time_from_msg(p.time_from_start) for p in points],
        [list(p.positions) for p in points], [list(p.velocities) for p in points],
        [list(p.accelerations) for p in points], now_s, limits)


# --- state ----------------------------------------------------------------------------------

def finite_snapshot(snap: Snapshot) -> Snapshot:
    """``snap`` unchanged if every number is finite, else zeros there and status invalid."""
    floats = {name: float(getattr(snap, name)) for name in _SNAPSHOT_FLOATS}
    joints = (tuple(float(v) for v in snap.joint_q_rad), tuple(float(v) for v in
                                                                snap.joint_qd_radps))
    if all(math.isfinite(v) for v in floats.values()) and all(
            math.isfinite(v) for j in joints for v in j):
        return snap
    fixed = {k: (v if math.isfinite(v) else 0.0) for k, v in floats.items()}
    q, qd = (tuple(v if math.isfinite(v) else 0.0 for v in j) for j in joints)
    reason = snap.reason or 'non-finite state'
    return replace(snap, **fixed, joint_q_rad=q, joint_qd_radps=qd, status=STATUS_INVALID,
                   reason=reason)


def flight_state_msg(snap: Snapshot, frame_id: str) -> FlightState:
    """Snapshot -> flap_msgs/FlightState (stamp = sim time)."""
    s = finite_snapshot(snap)
    msg = FlightState()
    msg.header.stamp = time_to_msg(s.t_s)
    msg.header.frame_id = frame_id
    msg.x, msg.z, msg.vx, msg.vz = s.x_m, s.z_m, s.vx_mps, s.vz_mps
    msg.pitch, msg.pitch_rate = s.pitch_rad, s.pitch_rate_radps
    msg.airspeed, msg.angle_of_attack = s.airspeed_mps, s.alpha_rad
    msg.joint_angles = [float(v) for v in s.joint_q_rad]
    msg.joint_rates = [float(v) for v in s.joint_qd_radps]
    msg.positive_power, msg.net_power = s.positive_power_w, s.net_power_w
    msg.energy = s.energy_used_j
    msg.status = FlightState.STATUS_OK if s.status == STATUS_OK else FlightState.STATUS_INVALID
    msg.reason = s.reason
    return msg


def odometry_msg(snap: Snapshot, frame_id: str, child_frame_id: str) -> Odometry:
    """Snapshot -> nav_msgs/Odometry (see the module docstring for the frames)."""
    s = finite_snapshot(snap)
    th = s.pitch_rad
    msg = Odometry()
    msg.header.stamp = time_to_msg(s.t_s)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = s.x_m
    msg.pose.pose.position.z = s.z_m
    msg.pose.pose.orientation.w = math.cos(0.5 * th)
    msg.pose.pose.orientation.y = -math.sin(0.5 * th)
    c, sn = math.cos(th), math.sin(th)
    msg.twist.twist.linear.x = s.vx_mps * c + s.vz_mps * sn
    msg.twist.twist.linear.z = -s.vx_mps * sn + s.vz_mps * c
    msg.twist.twist.angular.y = -s.pitch_rate_radps
    return msg


def joint_state_msg(snap: Snapshot) -> JointState:
    """Snapshot -> sensor_msgs/JointState with the six mirrored joints (no efforts)."""
    s = finite_snapshot(snap)
    msg = JointState()
    msg.header.stamp = time_to_msg(s.t_s)
    msg.name = list(SIX_JOINT_NAMES)
    msg.position = [float(s.joint_q_rad[k]) for k in SIX_TO_SYMMETRIC]
    msg.velocity = [float(s.joint_qd_radps[k]) for k in SIX_TO_SYMMETRIC]
    return msg
