"""Trajectory streaming: dense samples of the switching timeline over a horizon ahead of sim time.

Each chunk starts at ``t0``, the latest simulation time seen rounded down to the sample grid,
and holds ``ceil(horizon / dt) + 1`` points ``t0 + k dt`` with positions, rates and
accelerations. Chunks are re-sent every period and whenever the simulation comes within
``refill_lead_s`` of the end of what was sent, so a lockstep simulator (which waits for
coverage) never starves and a fast one never runs past the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flap_controller.core.switching import KinematicsSwitcher
from flap_sim.core.sim_config import DIHEDRAL_LIMIT_RAD, TWIST_LIMIT_RAD

#: Joint envelope of the simulator (DI +-45 deg, twists +-67.5 deg): positions are clipped to it.
JOINT_LIMIT_RAD = np.array([DIHEDRAL_LIMIT_RAD, TWIST_LIMIT_RAD, TWIST_LIMIT_RAD])


@dataclass(frozen=True)
class TrajectoryChunk:
    """Samples on ``t0_s + time_from_start_s``; arrays (n, joints)."""

    t0_s: float
    time_from_start_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @property
    def t_end_s(self) -> float:
        """Absolute time of the last point."""
        return self.t0_s + float(self.time_from_start_s[-1])


def chunk_grid(t_now_s: float, dt_s: float, horizon_s: float) -> tuple[int, int]:
    """First knot index (``t_now_s`` floored to the grid) and knot count of a chunk."""
    return math.floor(t_now_s / dt_s + 1e-9), int(math.ceil(horizon_s / dt_s - 1e-9)) + 1


def chunk_end_s(t_now_s: float, dt_s: float, horizon_s: float) -> float:
    """Absolute time of the last knot of a chunk planned from ``t_now_s``."""
    k0, n = chunk_grid(t_now_s, dt_s, horizon_s)
    return k0 * dt_s + (n - 1) * dt_s


def plan_chunk(switcher: KinematicsSwitcher, t_now_s: float, dt_s: float, horizon_s: float,
               six_joints: bool = False) -> TrajectoryChunk:
    """Sample the timeline from ``t_now_s`` (floored to the grid) over ``horizon_s``.

    Raises
    ------
    ValueError
        If any sample is non-finite (never published).
    """
    k0, n = chunk_grid(t_now_s, dt_s, horizon_s)
    t0 = k0 * dt_s
    rel = np.arange(n) * dt_s
    # sampled at (k0 + i) dt, not t0 + i dt: every chunk gives knot k exactly the same values
    q, qd, qdd = switcher.sample((k0 + np.arange(n)) * dt_s)
    q = np.clip(q, -JOINT_LIMIT_RAD, JOINT_LIMIT_RAD)
    if six_joints:
        q, qd, qdd = (np.hstack([a, a]) for a in (q, qd, qdd))
    for name, arr in (('positions', q), ('velocities', qd), ('accelerations', qdd)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f'trajectory {name} not finite at t0={t0}')
    return TrajectoryChunk(t0, rel, q, qd, qdd)


#: A command's gait change starts this long after the end of what was streamed (s).
AFTER_COVERAGE_S = 1e-6


def command_time_s(t_now_s: float, covered_until_s: float, lead_s: float) -> float:
    """The earliest time a command read at ``t_now_s`` may change the joints: ``lead_s``
    ahead and after everything streamed (a lockstep or fast simulator may be anywhere up to its
    end). Just after its last knot, not at it: a switch whose hold starts at once stops the
    dihedral there, and the knot sent keeps the rate it was sent with."""
    return max(t_now_s + lead_s, covered_until_s + AFTER_COVERAGE_S)


class StreamPolicy:
    """When to send the next chunk: every period, or when coverage runs low."""

    def __init__(self, refill_lead_s: float) -> None:
        self.refill_lead_s = float(refill_lead_s)
        self.covered_until_s = -math.inf

    def needs_refill(self, t_now_s: float) -> bool:
        """True if the simulation is within ``refill_lead_s`` of the end of what was sent."""
        return t_now_s >= self.covered_until_s - self.refill_lead_s

    def sent(self, chunk: TrajectoryChunk) -> None:
        """Record a published chunk."""
        self.covered_until_s = chunk.t_end_s
