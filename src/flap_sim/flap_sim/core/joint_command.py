"""Joint-trajectory commands as the sim node receives them: names, knots, limits, checks.

``parse_command`` turns a ``JointTrajectory``'s fields into a ``JointCommand`` of knots for the
three symmetric joints (DI, TWi, TWe), or refuses it with a ``TrajectoryError`` naming the field
and the allowed range; ``trajectory.TrajectoryBuffer`` flies the knots.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: The three symmetric joint names (both wings move alike).
SYMMETRIC_JOINT_NAMES: tuple[str, ...] = ('dihedral', 'inner_twist', 'outer_twist')

#: The six joint names of both wings, as published on ``joint_states``.
SIX_JOINT_NAMES: tuple[str, ...] = (
    'left_dihedral', 'right_dihedral', 'left_inner_twist', 'right_inner_twist',
    'left_outer_twist', 'right_outer_twist')

#: Index of each six-joint name in (DI, TWi, TWe).
SIX_TO_SYMMETRIC: tuple[int, ...] = (0, 0, 1, 1, 2, 2)

#: Times closer than this are the same instant [s].
TIME_EPS_S = 5e-7

#: A new knot "continues" the old motion when it is this close to it (position, rate).
MATCH_Q_RAD = 1e-3
MATCH_QD_RADPS = 0.05

#: Largest allowed difference between the left and right values of a joint.
MIRROR_TOLERANCE = 1e-9


class TrajectoryError(ValueError):
    """A command was rejected; the message names the field and the allowed range."""


@dataclass(frozen=True)
class TrajectoryLimits:
    """What a command may ask for: joint envelope, rates, accelerations, timing, size."""

    lower_rad: np.ndarray
    upper_rad: np.ndarray
    max_rate_radps: float = 200.0
    max_accel_radps2: float = 1e5
    max_age_s: float = 1.0
    max_horizon_s: float = 3600.0
    max_points: int = 200_000


@dataclass(frozen=True)
class JointCommand:
    """A validated command: absolute knot times and (n, 3) q, qd, qdd for (DI, TWi, TWe)."""

    times_s: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


def _mapping(joint_names: Sequence[str]) -> list[int]:
    names = list(joint_names)
    if len(set(names)) != len(names):
        raise TrajectoryError(f'joint_names {names} contain duplicates')
    for allowed in (SYMMETRIC_JOINT_NAMES, SIX_JOINT_NAMES):
        if sorted(names) == sorted(allowed):
            if allowed is SYMMETRIC_JOINT_NAMES:
                return [SYMMETRIC_JOINT_NAMES.index(n) for n in names]
            return [SIX_TO_SYMMETRIC[SIX_JOINT_NAMES.index(n)] for n in names]
    raise TrajectoryError(
        f'joint_names {names} must be the 3 names {list(SYMMETRIC_JOINT_NAMES)} or the 6 names '
        f'{list(SIX_JOINT_NAMES)} (any order)')


def _columns(rows: np.ndarray, index: list[int], field: str) -> np.ndarray:
    """Map (n, len(names)) values to (n, 3), checking that mirrored joints agree."""
    out = np.zeros((rows.shape[0], 3))
    seen: dict[int, int] = {}
    for col, k in enumerate(index):
        if k in seen:
            diff = np.abs(rows[:, col] - rows[:, seen[k]])
            if np.any(diff > MIRROR_TOLERANCE):
                i = int(np.argmax(diff))
                raise TrajectoryError(
                    f'points[{i}].{field}: left and right {SYMMETRIC_JOINT_NAMES[k]} differ by '
                    f'{diff[i]:.3g} (allowed {MIRROR_TOLERANCE:g}): the wings move symmetrically')
        else:
            seen[k] = col
            out[:, k] = rows[:, col]
    return out


def _matrix(values: Sequence[Sequence[float]], width: int, field: str, optional: bool
            ) -> np.ndarray | None:
    lengths = {len(v) for v in values}
    if optional and lengths == {0}:
        return None
    for i, v in enumerate(values):
        if len(v) != width:
            allowed = f'0 or {width}' if optional else f'{width}'
            raise TrajectoryError(
                f'points[{i}].{field} has {len(v)} values; expected {allowed} (one per joint '
                f'name, and the same for every point)')
    arr = np.array(values, dtype=np.float64).reshape(len(values), width)
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise TrajectoryError(f'points[{i}].{field}[{j}]={float(arr[i, j])!r} must be finite')
    return arr


def _derivative(times: np.ndarray, values: np.ndarray) -> np.ndarray:
    if times.size < 2:
        return np.zeros_like(values)
    return np.gradient(values, times, axis=0, edge_order=1)


def parse_command(joint_names: Sequence[str], stamp_s: float, times_from_start_s: Sequence[float],
                  positions: Sequence[Sequence[float]], velocities: Sequence[Sequence[float]],
                  accelerations: Sequence[Sequence[float]], now_s: float,
                  limits: TrajectoryLimits) -> JointCommand:
    """Validate a trajectory command and return it in absolute time for (DI, TWi, TWe).

    ``stamp_s`` 0 means "now". Raises ``TrajectoryError`` (a ``ValueError``) naming the field.
    """
    n = len(times_from_start_s)
    if n == 0:
        raise TrajectoryError('points: empty trajectory (at least 1 point required)')
    if n > limits.max_points:
        raise TrajectoryError(f'points: {n} points, allowed at most {limits.max_points}')
    if not (len(positions) == len(velocities) == len(accelerations) == n):
        raise TrajectoryError('points: positions, velocities and accelerations per point')
    if not math.isfinite(stamp_s) or stamp_s < 0.0:
        raise TrajectoryError(f'header.stamp={stamp_s!r} must be finite and >= 0')
    index = _mapping(joint_names)
    width = len(index)
    tfs = np.array(times_from_start_s, dtype=np.float64)
    if not np.all(np.isfinite(tfs)) or np.any(tfs < 0.0):
        raise TrajectoryError('points[].time_from_start must be finite and >= 0')
    if np.any(np.diff(tfs) <= TIME_EPS_S):
        i = int(np.argmax(np.diff(tfs) <= TIME_EPS_S)) + 1
        raise TrajectoryError(f'points[{i}].time_from_start must increase strictly')
    base = now_s if stamp_s == 0.0 else stamp_s
    if base < now_s - limits.max_age_s:
        raise TrajectoryError(
            f'header.stamp={base:.6f} s is {now_s - base:.3f} s in the past; allowed at most '
            f'{limits.max_age_s:g} s (sim time now {now_s:.6f} s; stamp 0 means now)')
    # whole nanoseconds (the message's time resolution): the same knot re-sent in another
    # chunk (another stamp, another offset) gets exactly the same time
    times = np.round((base + tfs) * 1e9) * 1e-9
    if times[-1] <= now_s + TIME_EPS_S:
        raise TrajectoryError(
            f'points: the last point (t={times[-1]:.6f} s) is not after sim time now '
            f'({now_s:.6f} s): the trajectory lies in the past')
    if times[-1] > now_s + limits.max_horizon_s:
        raise TrajectoryError(
            f'points[{n - 1}].time_from_start: t={times[-1]:.3f} s is more than '
            f'{limits.max_horizon_s:g} s after sim time now ({now_s:.3f} s)')
    q_raw = _matrix(positions, width, 'positions', optional=False)
    assert q_raw is not None
    q = _columns(q_raw, index, 'positions')
    for k in range(3):
        lo, hi = limits.lower_rad[k], limits.upper_rad[k]
        out = (q[:, k] < lo - 1e-12) | (q[:, k] > hi + 1e-12)
        if out.any():
            i = int(np.argmax(out))
            raise TrajectoryError(
                f'points[{i}].positions ({SYMMETRIC_JOINT_NAMES[k]})={float(q[i, k])!r} rad '
                f'outside the joint limits [{lo:.6g}, {hi:.6g}] rad')
    qd_raw = _matrix(velocities, width, 'velocities', optional=True)
    qd = _derivative(times, q) if qd_raw is None else _columns(qd_raw, index, 'velocities')
    qdd_raw = _matrix(accelerations, width, 'accelerations', optional=True)
    if qdd_raw is None:
        qdd = _derivative(times, qd)
    else:
        qdd = _columns(qdd_raw, index, 'accelerations')
    for field, arr, bound in (('velocities', qd, limits.max_rate_radps),
                              ('accelerations', qdd, limits.max_accel_radps2)):
        over = np.abs(arr) > bound
        if over.any():
            i, k = np.argwhere(over)[0]
            raise TrajectoryError(
                f'points[{i}].{field} ({SYMMETRIC_JOINT_NAMES[k]})={float(arr[i, k])!r} '
                f'outside the allowed range [{-bound:g}, {bound:g}]')
    return JointCommand(times, q, qd, qdd)
