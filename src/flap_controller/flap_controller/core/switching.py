"""Zero-dihedral kinematics switching (paper section IV) as a timeline-based state machine.

The commanded joint trajectory is a timeline of segments on the simulation clock ``t``:

* ``GaitSegment``: the paper's sinusoids on the absolute clock, ``q(t) = joint_angles(genes, t)``
  (eqs. (1)-(3) with ``t`` the simulation time, so every gait's dihedral is zero, rising, at
  ``t = k p``).
* ``HoldSegment``: the wings are held still between two gaits.

Switching rule (documented exactly, tested in ``test_switching.py``):

1. ``FLYING``: one gait, no pending command.
2. A command for different genes arrives at ``t_cmd`` -> ``WAITING_ZERO``. The switch starts at
   ``t1``, the first time ``>= t_cmd`` at which the active dihedral is inside the band
   ``|DI| <= zero_threshold`` (``t1 = t_cmd`` when already inside; otherwise the analytic band
   entry just before the next zero crossing). ``zero_threshold = 0`` means the exact crossing.
3. ``HOLDING`` on ``[t1, t2)``: the dihedral is held still at ``h = DI(t1)`` (``|h| <= threshold``,
   zero rate). The new gait (on the absolute clock) is waited for until it "also reaches the
   small angle": ``t2`` is the first time ``>= t1 + min_hold_s`` at which the new dihedral equals
   ``h`` while rising (phase ``tau0 = p'/(2 pi) asin(h / a')``, so ``t2 = tau0 + k p'``). The two
   twists follow a quintic from their old position/rate/acceleration at ``t1`` to the new gait's
   at ``t2`` (C2-continuous). The dihedral is therefore continuous in position everywhere; its
   rate jumps to zero at ``t1`` and back at ``t2`` ("we let the wings still"). If the new dihedral
   amplitude is below ``|h|`` the dihedral also follows a quintic to the new gait.
4. At ``t2`` the new gait is active -> ``FLYING``.

Wingbeat-by-wingbeat modulation (``modulate``, used by the phugoid loop of
``core/phugoid.py``): a gait of the *same period* replaces the one flown, starting at a rising
zero crossing of the dihedral (``t = k p``), by a C2 cross-fade ``q = (1 - s) q_old + s q_new``
(``s`` the quintic smoothstep) over ``blend_s``, without a hold. The rule still changes gaits
where the dihedral passes zero; the hold is dropped because with one period and one clock both
gaits cross zero together, so the dihedral never needs to wait (a hold each wingbeat would stop
the wings and their thrust every beat). A later ``command`` drops blends planned after its time.

A new command mid-switch: in ``WAITING_ZERO`` the pending target is replaced (``t1`` unchanged;
a command back to the active gait cancels the switch); in ``HOLDING`` a new hold piece starts at
``t_cmd`` from the current hold state towards the new target (so the hold simply lasts longer).
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass

import numpy as np

LOG = logging.getLogger(__name__)


class SwitchState(enum.Enum):
    """States of the switching state machine."""

    FLYING = 'flying'
    WAITING_ZERO = 'waiting_zero'
    HOLDING = 'holding'


def gait_state(genes: np.ndarray, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised ``joint_angles``: (n, 3) positions, rates, accelerations of DI, TWi, TWe."""
    a_di, period, r_i, a_i, ph_i, r_e, a_e, ph_e = (float(v) for v in genes)
    t = np.asarray(t_s, dtype=np.float64).reshape(-1, 1)
    w = 2.0 * math.pi / period
    phases = np.array([0.0, 2.0 * math.pi * ph_i, 2.0 * math.pi * ph_e])
    amps = np.array([a_di, a_i, a_e])
    offs = np.array([0.0, r_i, r_e])
    arg = w * t + phases
    s, c = np.sin(arg), np.cos(arg)
    return offs + amps * s, amps * w * c, -amps * w * w * s


def quintic(q0: np.ndarray, v0: np.ndarray, a0: np.ndarray, q1: np.ndarray, v1: np.ndarray,
            a1: np.ndarray, duration_s: float) -> np.ndarray:
    """Coefficients (6, m) of the quintic matching position/rate/acceleration at both ends."""
    T = float(duration_s)
    if not T > 0.0:
        raise ValueError(f'duration_s must be > 0, got {duration_s!r}')
    d = q1 - q0
    c3 = (20 * d - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T ** 2) / (2 * T ** 3)
    c4 = (-30 * d + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T ** 2) / (2 * T ** 4)
    c5 = (12 * d - 6 * (v1 + v0) * T + (a1 - a0) * T ** 2) / (2 * T ** 5)
    return np.vstack([q0, v0, a0 / 2.0, c3, c4, c5])


def eval_quintic(coef: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate quintic coefficients (6, m) at local times ``tau`` (n,): (n, m) each."""
    t = np.asarray(tau, dtype=np.float64).reshape(-1, 1)
    c = coef
    q = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))))
    qd = c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + t * 5 * c[5])))
    qdd = 2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + t * 20 * c[5]))
    return q, qd, qdd


@dataclass(frozen=True)
class GaitSegment:
    """A gait active from ``t_start_s``: ``q(t) = joint_angles(genes, t)`` (absolute clock)."""

    t_start_s: float
    genes: tuple[float, ...]

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint state (n, 3) at times ``t``."""
        return gait_state(np.asarray(self.genes), t)


@dataclass(frozen=True)
class HoldSegment:
    """Wings held between gaits on ``[t_start_s, t_end_s)``: per-joint quintics (6, 3)."""

    t_start_s: float
    t_end_s: float
    coefficients: np.ndarray

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint state (n, 3) at times ``t`` (clamped into the segment)."""
        tau = np.clip(np.asarray(t, dtype=np.float64) - self.t_start_s, 0.0,
                      self.t_end_s - self.t_start_s)
        return eval_quintic(self.coefficients, tau)


@dataclass(frozen=True)
class BlendSegment:
    """Cross-fade between two gaits of one period on ``[t_start_s, t_end_s)`` (C2 smoothstep)."""

    t_start_s: float
    t_end_s: float
    old: tuple[float, ...]
    new: tuple[float, ...]

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint state (n, 3) at times ``t``."""
        t = np.asarray(t, dtype=np.float64)
        qa, va, aa = gait_state(np.asarray(self.old), t)
        qb, vb, ab = gait_state(np.asarray(self.new), t)
        span = self.t_end_s - self.t_start_s
        u = np.clip((t - self.t_start_s) / span, 0.0, 1.0).reshape(-1, 1)
        inside = (u > 0.0) & (u < 1.0)
        s = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
        ds = np.where(inside, 30.0 * u * u * (1.0 - u) ** 2 / span, 0.0)
        dds = np.where(inside, 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / span ** 2, 0.0)
        dq, dv = qb - qa, vb - va
        q = qa + s * dq
        qd = va + s * dv + ds * dq
        qdd = aa + s * (ab - aa) + 2.0 * ds * dv + dds * dq
        return q, qd, qdd


Segment = GaitSegment | HoldSegment | BlendSegment


def band_entry_time(genes: np.ndarray, t_s: float, threshold_rad: float) -> float:
    """First time ``>= t_s`` with ``|DI| <= threshold_rad`` for the gait ``genes``."""
    amp, period = float(genes[0]), float(genes[1])
    if amp <= threshold_rad:
        return t_s
    s = math.asin(threshold_rad / amp)
    phi = 2.0 * math.pi * t_s / period
    r = math.fmod(phi, math.pi)
    if r < 0.0:
        r += math.pi
    if r <= s or r >= math.pi - s:
        return t_s
    return t_s + (math.pi - s - r) * period / (2.0 * math.pi)


class KinematicsSwitcher:
    """The switching state machine; all times are simulation seconds.

    Parameters
    ----------
    genes : array (8,)
        Initial gait, active from ``t_start_s``.
    zero_threshold_rad : float
        Dihedral band in which a switch may start (>= 0).
    min_hold_s : float
        Shortest hold (> 0) so the twist blend is never abrupt.
    """

    def __init__(self, genes: np.ndarray, zero_threshold_rad: float, min_hold_s: float,
                 t_start_s: float = 0.0) -> None:
        if not (math.isfinite(zero_threshold_rad) and zero_threshold_rad >= 0.0):
            raise ValueError(f'zero_threshold_rad must be >= 0, got {zero_threshold_rad!r}')
        if not (math.isfinite(min_hold_s) and min_hold_s > 0.0):
            raise ValueError(f'min_hold_s must be > 0, got {min_hold_s!r}')
        self.zero_threshold_rad = float(zero_threshold_rad)
        self.min_hold_s = float(min_hold_s)
        self._segments: list[Segment] = [GaitSegment(t_start_s, _check_genes(genes))]
        self._reported: tuple[float, ...] = self._segments[0].genes  # type: ignore[union-attr]
        self.reported_since_s = float(t_start_s)  # when the gait last reported began
        self._last_state = SwitchState.FLYING

    # ------------------------------------------------------------------ queries
    @property
    def segments(self) -> tuple[Segment, ...]:
        """The current timeline (read-only)."""
        return tuple(self._segments)

    @property
    def target_genes(self) -> np.ndarray:
        """Genes of the last gait of the timeline (active once any switch completes)."""
        last = self._segments[-1]
        assert isinstance(last, GaitSegment)
        return np.array(last.genes)

    def segment_index(self, t_s: float) -> int:
        """Index of the segment active at ``t_s`` (the first one before its start)."""
        index = 0
        for i, seg in enumerate(self._segments):
            if seg.t_start_s <= t_s:
                index = i
        return index

    def state_at(self, t_s: float) -> SwitchState:
        """State at time ``t_s``."""
        i = self.segment_index(t_s)
        if isinstance(self._segments[i], HoldSegment):
            return SwitchState.HOLDING
        if not any(isinstance(seg, HoldSegment) for seg in self._segments[i + 1:]):
            return SwitchState.FLYING  # the last gait, or blends of the same period ahead
        return SwitchState.WAITING_ZERO

    def active_genes(self, t_s: float) -> np.ndarray:
        """Genes of the gait flown at ``t_s`` (during a hold: the gait being left)."""
        i = self.segment_index(t_s)
        while not isinstance(self._segments[i], GaitSegment):
            i -= 1
        seg = self._segments[i]
        assert isinstance(seg, GaitSegment)
        return np.array(seg.genes)

    def switch_times(self) -> tuple[float, float] | None:
        """``(t1, t2)`` of the last planned switch (first hold start, new gait start), or None."""
        if len(self._segments) == 1:
            return None
        i = len(self._segments) - 2
        while i > 0 and isinstance(self._segments[i - 1], HoldSegment):
            i -= 1
        return self._segments[i].t_start_s, self._segments[-1].t_start_s

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions, rates, accelerations (n, 3) on the timeline at times ``t_s``."""
        t = np.asarray(t_s, dtype=np.float64).reshape(-1)
        q, qd, qdd = (np.zeros((t.size, 3)) for _ in range(3))
        starts = np.array([s.t_start_s for s in self._segments])
        idx = np.clip(np.searchsorted(starts, t, side='right') - 1, 0, len(starts) - 1)
        for i, seg in enumerate(self._segments):
            mask = idx == i
            if mask.any():
                q[mask], qd[mask], qdd[mask] = seg.sample(t[mask])
        return q, qd, qdd

    # ----------------------------------------------------------------- commands
    def command(self, genes: np.ndarray, t_s: float) -> str:
        """Request ``genes`` at time ``t_s``; return what happened (for logs and tests).

        One of ``'unchanged'``, ``'scheduled'`` (FLYING -> WAITING_ZERO or an immediate hold),
        ``'retargeted'`` (new target while waiting), ``'cancelled'`` (back to the active gait
        while waiting), ``'extended'`` (new target while holding). The timeline before ``t_s``
        is never changed (``t_s`` may lie ahead of the simulation).
        """
        new = _check_genes(genes)
        t_s = self._drop_blends(t_s)
        state = self.state_at(t_s)
        target = tuple(self.target_genes)
        i = self.segment_index(t_s)
        if state is SwitchState.FLYING:
            if new == target:
                return 'unchanged'
            self._plan_from_gait(i, new, t_s)
            return 'scheduled'
        if state is SwitchState.WAITING_ZERO:
            current = self._segments[i]
            assert isinstance(current, GaitSegment)
            if new == current.genes:
                self._segments = self._segments[:i + 1]
                return 'cancelled'
            if new == target:
                return 'unchanged'
            self._plan_from_gait(i, new, t_s)
            return 'retargeted'
        if new == target:
            return 'unchanged'
        q, qd, qdd = self._segments[i].sample(np.array([t_s]))
        kept = self._segments[:i + 1]
        if kept[-1].t_start_s == t_s:
            kept = kept[:-1]
        hold, gait = self._hold_to(t_s, q[0], qd[0], qdd[0], new)
        self._segments = [*kept, hold, gait]
        return 'extended'

    def modulate(self, genes: np.ndarray, t_s: float, blend_s: float) -> bool:
        """Cross-fade to ``genes`` (same period) from the first rising dihedral zero at or after
        ``t_s``, over ``blend_s`` (> 0, at most one period); blends planned later are dropped.

        Returns False (nothing changed) unless flying the last gait with no switch pending and
        ``genes`` has that gait's period; True when planned (or already the target).
        """
        new = _check_genes(genes)
        t_s = self._drop_blends(t_s)
        last = self._segments[-1]
        if not isinstance(last, GaitSegment) or self.state_at(t_s) is not SwitchState.FLYING:
            return False
        period = last.genes[1]
        if abs(new[1] - period) > 1e-12 or not 0.0 < blend_s <= period:
            return False
        if new == last.genes:
            return True
        t1 = max(math.ceil(t_s / period - 1e-9) * period, last.t_start_s)
        self._segments += [BlendSegment(t1, t1 + blend_s, last.genes, new),
                           GaitSegment(t1 + blend_s, new)]
        return True

    def _drop_blends(self, t_s: float) -> float:
        """Forget blends that start after ``t_s``; inside a blend, move ``t_s`` to its end."""
        i = self.segment_index(t_s)
        seg = self._segments[i]
        if isinstance(seg, BlendSegment):
            t_s = seg.t_end_s
            i += 1
        later = self._segments[i + 1:]
        if (any(isinstance(s, BlendSegment) for s in later)
                and not any(isinstance(s, HoldSegment) for s in later)):
            self._segments = self._segments[:i + 1]
        return t_s

    def advance(self, t_s: float, keep_s: float = 1.0) -> list[tuple[SwitchState, SwitchState]]:
        """Move the machine to ``t_s``: return state changes; forget segments older than
        ``keep_s`` before ``t_s`` (a chunk may start slightly before the latest time)."""
        events: list[tuple[SwitchState, SwitchState]] = []
        state = self.state_at(t_s)
        if state is not self._last_state:
            if self._last_state is SwitchState.FLYING and state is SwitchState.HOLDING:
                events.append((SwitchState.FLYING, SwitchState.WAITING_ZERO))
                events.append((SwitchState.WAITING_ZERO, SwitchState.HOLDING))
            else:
                events.append((self._last_state, state))
            self._last_state = state
        i = self.segment_index(t_s - keep_s)
        if i > 0:
            self._segments = self._segments[i:]
        return events

    def pending_report(self, t_s: float) -> np.ndarray | None:
        """Genes of the gait flown at ``t_s`` if not reported yet (once per new gait), else None.

        During a hold nothing is reported; the gait is reported once it is actually flown,
        from ``reported_since_s`` on.
        """
        seg = self._segments[self.segment_index(t_s)]
        if not isinstance(seg, GaitSegment) or seg.genes == self._reported:
            return None
        self._reported = seg.genes
        self.reported_since_s = seg.t_start_s
        return np.array(seg.genes)

    # ---------------------------------------------------------------- internals
    def _plan_from_gait(self, index: int, new: tuple[float, ...], t_s: float) -> None:
        """Plan a switch away from the gait ``segments[index]``, starting at or after ``t_s``."""
        current = self._segments[index]
        assert isinstance(current, GaitSegment)
        genes = np.array(current.genes)
        t1 = max(band_entry_time(genes, t_s, self.zero_threshold_rad), current.t_start_s)
        q, qd, qdd = current.sample(np.array([t1]))
        qd[0, 0] = 0.0
        qdd[0, 0] = 0.0
        hold, gait = self._hold_to(t1, q[0], qd[0], qdd[0], new)
        self._segments = [*self._segments[:index + 1], hold, gait]

    def _hold_to(self, t1: float, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                 new: tuple[float, ...]) -> tuple[HoldSegment, GaitSegment]:
        """Hold from state (q, qd, qdd) at ``t1`` to gait ``new`` at its matching phase."""
        genes = np.array(new)
        amp, period = float(genes[0]), float(genes[1])
        h = float(q[0])
        if amp > abs(h):
            tau0 = period / (2.0 * math.pi) * math.asin(h / amp)
        else:
            tau0 = math.copysign(period / 4.0, h) if h != 0.0 else 0.0
        k = math.ceil((t1 + self.min_hold_s - tau0) / period - 1e-12)
        t2 = tau0 + k * period
        q2, qd2, qdd2 = gait_state(genes, np.array([t2]))
        coef = quintic(q, qd, qdd, q2[0], qd2[0], qdd2[0], t2 - t1)
        if amp > abs(h):  # dihedral held still at h (the new gait starts at DI = h)
            coef[:, 0] = 0.0
            coef[0, 0] = h
        return HoldSegment(t1, t2, coef), GaitSegment(t2, new)


def _check_genes(genes: np.ndarray) -> tuple[float, ...]:
    values = np.asarray(genes, dtype=np.float64).reshape(-1)
    if values.shape != (8,) or not np.all(np.isfinite(values)):
        raise ValueError(f'genes must be 8 finite values, got {values.tolist()}')
    if values[1] <= 0.0:
        raise ValueError(f'period_s must be > 0, got {values[1]!r}')
    if values[0] < 0.0:
        raise ValueError(f'dihedral_amplitude_rad must be >= 0, got {values[0]!r}')
    return tuple(float(v) for v in values)
