"""Message <-> core conversion for flap_controller (the only module that touches both)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from flap_controller.core.streaming import TrajectoryChunk
from flap_msgs.msg import WingKinematics


def seconds_to_time(t_s: float) -> Time:
    """Seconds -> builtin_interfaces/Time (non-negative)."""
    t = max(float(t_s), 0.0)
    sec = int(math.floor(t))
    nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return Time(sec=sec, nanosec=nsec)


def seconds_to_duration(t_s: float) -> Duration:
    """Seconds (>= 0) -> builtin_interfaces/Duration."""
    t = max(float(t_s), 0.0)
    sec = int(math.floor(t))
    nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return Duration(sec=sec, nanosec=nsec)


def time_to_seconds(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def genes_to_msg(genes: np.ndarray) -> WingKinematics:
    """8 genes (SI, GENE_NAMES order) -> WingKinematics."""
    g = [float(v) for v in np.asarray(genes, dtype=np.float64).reshape(8)]
    return WingKinematics(
        dihedral_amplitude=g[0], period=g[1], inner_twist_offset=g[2],
        inner_twist_amplitude=g[3], inner_twist_phase=g[4], outer_twist_offset=g[5],
        outer_twist_amplitude=g[6], outer_twist_phase=g[7])


def msg_to_genes(msg: WingKinematics) -> np.ndarray:
    """WingKinematics -> 8 genes."""
    return np.array([
        msg.dihedral_amplitude, msg.period, msg.inner_twist_offset, msg.inner_twist_amplitude,
        msg.inner_twist_phase, msg.outer_twist_offset, msg.outer_twist_amplitude,
        msg.outer_twist_phase], dtype=np.float64)


def chunk_to_trajectory(chunk: TrajectoryChunk, joint_names: Sequence[str],
                        absolute: bool = True) -> JointTrajectory:
    """TrajectoryChunk -> JointTrajectory stamped at its start (time_from_start relative).

    A zero ``header.stamp`` means "start now" (the JointTrajectory convention). With
    ``absolute`` a chunk that starts at sim time 0 is stamped 1 ns instead, so that it still
    means t = 0 when it reaches a simulator that is already running (a zero stamp arriving at
    t = 0.05 s would shift the whole gait by 50 ms), and its points after the first 1 ns
    earlier, so that each knot keeps the nanosecond every other chunk gives it (the sim
    rounds knot times to whole nanoseconds; a knot 1 ns late interpolated differently, by
    2.6e-9 rad, depending on which chunk the sim had spliced in). Without ``absolute`` (no
    clock seen yet) the stamp is the plan's start, 0 meaning now.
    """
    traj = JointTrajectory()
    traj.header.stamp = seconds_to_time(chunk.t0_s)
    shift = absolute and traj.header.stamp.sec == 0 and traj.header.stamp.nanosec == 0
    if shift:
        traj.header.stamp.nanosec = 1
    traj.joint_names = list(joint_names)
    points = []
    for k in range(chunk.time_from_start_s.size):
        offset = seconds_to_duration(float(chunk.time_from_start_s[k]))
        if shift and k > 0:  # 1 ns earlier (a borrowed second when its nanoseconds are 0)
            ns = offset.sec * 1_000_000_000 + offset.nanosec - 1
            offset = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        points.append(JointTrajectoryPoint(
            positions=chunk.positions[k].tolist(), velocities=chunk.velocities[k].tolist(),
            accelerations=chunk.accelerations[k].tolist(), time_from_start=offset))
    traj.points = points
    return traj


def trajectory_arrays(msg: JointTrajectory) -> tuple[float, np.ndarray, np.ndarray, np.ndarray,
                                                        np.ndarray]:
    """JointTrajectory -> (t0_s, times_s absolute (n,), q, qd, qdd (n, joints)) for tests."""
    t0 = time_to_seconds(msg.header.stamp)
    rel = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in msg.points])
    q = np.array([list(p.positions) for p in msg.points])
    qd = np.array([list(p.velocities) for p in msg.points])
    qdd = np.array([list(p.accelerations) for p in msg.points])
    return t0, t0 + rel, q, qd, qdd
