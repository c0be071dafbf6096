"""Joint-trajectory commands: validation, a quintic-Hermite buffer and lockstep coverage.

Commands carry knots (time, q, qd, qdd) for the three symmetric joints (DI, TWi, TWe). Between
two knots the buffer interpolates with a quintic Hermite polynomial that matches position,
rate and acceleration at both ends, so q, qd and qdd are continuous everywhere (both segments
meeting at a knot share its values, however they were obtained). Missing rates or accelerations
are estimated by finite differences. A new command is spliced in: knots of the old one before
the new first point are kept, and a knot with the current state is added at ``now`` when the
segment being flown would otherwise change, so the motion stays C2 at the splice; a command
that re-sends that segment's two knots unchanged leaves it untouched. With knot times snapped to
whole nanoseconds, a stream of chunks sampled on one grid then flies exactly the same motion
whenever its chunks arrive. A point at
exactly ``now`` (within half a microsecond) sets the state there, but only right after a
reset to a pose (nothing commanded yet and no time passed since): the initial condition.
A command that does not continue the motion it replaces (its first new knot differs from the
old motion there by more than ``MATCH_Q_RAD``/``MATCH_QD_RADPS``: a late command after the old
one ran out, a trajectory replacing the sim's own gait, a stream whose timeline jumped) is
joined to it over ``blend_s``: its knots closer than that to the junction are skipped, so the
joints move there smoothly instead of whipping across a few milliseconds.
Past the last knot the joints decelerate to rest over ``stop_time_s`` (another quintic) and hold.
``covered_until_s`` (the last knot) is what the lockstep mode may advance to.
"""

from __future__ import annotations

import math

import numpy as np

from flap_sim.core.joint_command import (
    MATCH_Q_RAD,
    MATCH_QD_RADPS,
    TIME_EPS_S,
    JointCommand,
    TrajectoryError,
    TrajectoryLimits,
)

#: A time this close to a knot is sampled as the knot itself (far below a step, above the
#: last-bit difference between a step's time and the nanosecond its knot was rounded to).
KNOT_EPS_S = 1e-12


def quintic_hermite(t: np.ndarray, t0: np.ndarray, h: np.ndarray, p0: np.ndarray,
                    v0: np.ndarray, a0: np.ndarray, p1: np.ndarray, v1: np.ndarray,
                    a1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, rate and acceleration of quintic Hermite segments at times ``t``.

    Each row of the (m, 3) end values belongs to the segment [t0, t0 + h] of that row.
    """
    s = ((t - t0) / h)[:, None]
    hh = h[:, None]
    s2, s3 = s * s, s * s * s
    s4, s5 = s3 * s, s3 * s2
    # Basis functions (h0 = 1 - h3 is folded into p0 + h3 (p1 - p0)) and their s-derivatives.
    h1 = s - 6 * s3 + 8 * s4 - 3 * s5
    h2 = 0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5
    h3 = 10 * s3 - 15 * s4 + 6 * s5
    h4 = -4 * s3 + 7 * s4 - 3 * s5
    h5 = 0.5 * s3 - s4 + 0.5 * s5
    d0 = -30 * s2 + 60 * s3 - 30 * s4
    d1 = 1 - 18 * s2 + 32 * s3 - 15 * s4
    d2 = s - 4.5 * s2 + 6 * s3 - 2.5 * s4
    d4 = -12 * s2 + 28 * s3 - 15 * s4
    d5 = 1.5 * s2 - 4 * s3 + 2.5 * s4
    e0 = -60 * s + 180 * s2 - 120 * s3
    e1 = -36 * s + 96 * s2 - 60 * s3
    e2 = 1 - 9 * s + 18 * s2 - 10 * s3
    e4 = -24 * s + 84 * s2 - 60 * s3
    e5 = 3 * s - 12 * s2 + 10 * s3
    dp = p1 - p0
    q = p0 + h1 * hh * v0 + h2 * hh * hh * a0 + h3 * dp + h4 * hh * v1 + h5 * hh * hh * a1
    qd = (-d0 * dp + d1 * hh * v0 + d2 * hh * hh * a0 + d4 * hh * v1 + d5 * hh * hh * a1) / hh
    qdd = (-e0 * dp + e1 * hh * v0 + e2 * hh * hh * a0 + e4 * hh * v1 + e5 * hh * hh * a1) / (
        hh * hh)
    return q, qd, qdd


def covered_steps(covered_until_s: float, now_s: float, dt_s: float, max_steps: int) -> int:
    """How many whole steps of ``dt_s`` from ``now_s`` end at or before ``covered_until_s``."""
    if not math.isfinite(covered_until_s) or covered_until_s < now_s + dt_s - TIME_EPS_S:
        return 0
    steps = math.floor((covered_until_s - now_s + TIME_EPS_S) / dt_s)
    return max(0, min(max_steps, steps))


class TrajectoryBuffer:
    """Knots of the commanded joint motion, interpolated C2; coverage for the lockstep mode."""

    #: Samples per segment when checking the rates and accelerations of new segments.
    CHECK_SAMPLES = 9

    def __init__(self, limits: TrajectoryLimits, stop_time_s: float = 0.2,
                 blend_s: float = 0.1) -> None:
        self.limits = limits
        self.stop_time_s = float(stop_time_s)
        self.blend_s = float(blend_s)
        self.reset(0.0)

    def reset(self, now_s: float, q_rad: np.ndarray | None = None,
              qd_radps: np.ndarray | None = None, qdd_radps2: np.ndarray | None = None) -> None:
        """Forget every command; start from ``q_rad`` (default zeros) at ``now_s``.

        With rates (and accelerations) given, the joints decelerate to rest from them.
        """
        def row(v: np.ndarray | None) -> np.ndarray:
            return np.zeros((1, 3)) if v is None else np.asarray(v, np.float64).reshape(1, 3)

        self._t = np.array([float(now_s)])
        self._q, self._qd, self._qdd = row(q_rad).copy(), row(qd_radps).copy(), row(
            qdd_radps2).copy()
        self._commanded = False
        self._settable = qd_radps is None  # a pose (not a motion) that a point at now may set
        self._update_stop()

    @property
    def commanded(self) -> bool:
        """True once a command has been accepted since the last reset."""
        return self._commanded

    @property
    def covered_until_s(self) -> float:
        """Sim time up to which commands define the motion (-inf before any command)."""
        return float(self._t[-1]) if self._commanded else -math.inf

    @property
    def knot_count(self) -> int:
        """Number of knots held (memory stays bounded by pruning)."""
        return int(self._t.size)

    def _update_stop(self) -> None:
        t_e, q_e, v_e = self._t[-1], self._q[-1], self._qd[-1]
        self._q_stop = np.clip(q_e + 0.5 * v_e * self.stop_time_s, self.limits.lower_rad,
                               self.limits.upper_rad)
        self._t_stop = float(t_e) + self.stop_time_s

    def sample(self, t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles, rates and accelerations (m, 3) at the times ``t_s`` (m,)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        m = t.size
        q = np.empty((m, 3))
        qd = np.empty((m, 3))
        qdd = np.empty((m, 3))
        n = self._t.size
        idx = np.searchsorted(self._t, t, side='right') - 1
        before = idx < 0
        if before.any():
            q[before], qd[before], qdd[before] = self._q[0], self._qd[0], self._qdd[0]
        inner = (idx >= 0) & (idx < n - 1)
        if inner.any():
            i = idx[inner]
            t0 = self._t[i]
            q[inner], qd[inner], qdd[inner] = quintic_hermite(
                t[inner], t0, self._t[i + 1] - t0, self._q[i], self._qd[i], self._qdd[i],
                self._q[i + 1], self._qd[i + 1], self._qdd[i + 1])
        stop = (idx == n - 1) & (t <= self._t_stop)
        if stop.any():
            k = int(stop.sum())
            t0 = np.full(k, self._t[-1])
            zeros = np.zeros((k, 3))
            q[stop], qd[stop], qdd[stop] = quintic_hermite(
                t[stop], t0, np.full(k, self.stop_time_s), np.broadcast_to(self._q[-1], (k, 3)),
                np.broadcast_to(self._qd[-1], (k, 3)), np.broadcast_to(self._qdd[-1], (k, 3)),
                np.broadcast_to(self._q_stop, (k, 3)), zeros, zeros)
        hold = (idx == n - 1) & (t > self._t_stop)
        if hold.any():
            q[hold], qd[hold], qdd[hold] = self._q_stop, 0.0, 0.0
        # at a knot, the knot: the segment after it (or the stop, after the last knot) gives
        # its rate and acceleration rounded differently, so a lockstep step ending where the
        # received commands ended flew other bits than the same step with the next chunk in
        # (within KNOT_EPS_S: a step's time and a knot's nanosecond may differ in the last bit)
        for knot in (np.maximum(idx, 0), np.minimum(idx + 1, n - 1)):
            at = np.abs(t - self._t[knot]) <= KNOT_EPS_S
            if at.any():
                i = knot[at]
                q[at], qd[at], qdd[at] = self._q[i], self._qd[i], self._qdd[i]
        return q, qd, qdd

    def insert(self, command: JointCommand, now_s: float) -> None:
        """Splice ``command`` in at sim time ``now_s``; raise ``TrajectoryError`` if it whips.

        On error the buffer is unchanged.
        """
        times = command.times_s
        t_first = float(times[0])
        # at a knot, at that knot's time: a step's time and the nanosecond a knot was rounded
        # to can differ in the last bit, and a knot put in at the step's time changed the next
        # segment's length, so the joints between, depending on where the sim was
        near = np.flatnonzero(np.abs(self._t - now_s) <= KNOT_EPS_S)
        if near.size:
            now_s = float(self._t[near[0]])
        nxt = int(np.searchsorted(self._t, now_s, side='right'))
        survives = nxt < self._t.size and self._t[nxt] < t_first - TIME_EPS_S
        ahead = times > now_s + TIME_EPS_S
        at_now = np.abs(times - now_s) <= TIME_EPS_S
        if self._commanded or not self._settable or abs(now_s - self._t[0]) > TIME_EPS_S:
            at_now[:] = False  # a running motion is joined (blended), never overwritten
        take = ahead | at_now
        if survives:
            keep = np.arange(max(nxt - 1, 0), self._t.size)
            keep = keep[self._t[keep] < t_first - TIME_EPS_S]
            head = (self._t[keep], self._q[keep], self._qd[keep], self._qdd[keep])
        elif at_now.any():
            head = (np.empty(0), np.empty((0, 3)), np.empty((0, 3)), np.empty((0, 3)))
        elif self._resends_segment(command, nxt):
            # the command repeats the segment being flown: keep it as it is (no knot at now),
            # so a stream gives the same motion whenever its chunks arrive
            i = nxt - 1
            head = (self._t[i:i + 1], self._q[i:i + 1], self._qd[i:i + 1], self._qdd[i:i + 1])
            take = times > self._t[i] + TIME_EPS_S
        else:
            q, qd, qdd = self.sample(now_s)
            head = (np.array([now_s]), q, qd, qdd)
        if head[0].size and take.any() and self.blend_s > 0.0:
            take &= self._blend_mask(command, take, float(head[0][-1]))
        new_t = np.concatenate([head[0], times[take]])
        if at_now.any():
            new_t[head[0].size] = now_s
        new_q = np.concatenate([head[1], command.q[take]])
        new_qd = np.concatenate([head[2], command.qd[take]])
        new_qdd = np.concatenate([head[3], command.qdd[take]])
        if new_t.size > self.limits.max_points:
            raise TrajectoryError(
                f'points: the buffer would hold {new_t.size} points, allowed at most '
                f'{self.limits.max_points}')
        first_new = max(head[0].size - 1, 0)
        self._check_segments(new_t, new_q, new_qd, new_qdd, first_new)
        self._t, self._q, self._qd, self._qdd = new_t, new_q, new_qd, new_qdd
        self._commanded = True
        self._update_stop()

    def _resends_segment(self, command: JointCommand, nxt: int) -> bool:
        """True if ``command`` has both knots of the segment ending at knot ``nxt``, equal."""
        if nxt == 0 or nxt >= self._t.size:
            return False
        for i in (nxt - 1, nxt):
            j = int(np.searchsorted(command.times_s, self._t[i] - TIME_EPS_S))
            if j >= command.times_s.size or abs(command.times_s[j] - self._t[i]) > TIME_EPS_S:
                return False
            for new, old in ((command.q, self._q), (command.qd, self._qd),
                             (command.qdd, self._qdd)):
                if not np.array_equal(new[j], old[i]):
                    return False
        return True

    def _blend_mask(self, command: JointCommand, take: np.ndarray, t_junction: float
                    ) -> np.ndarray:
        """Knots to keep: all if the command continues the old motion, else none within
        ``blend_s`` after ``t_junction`` (the last knot always stays).

        "Continues" compares, at the junction (or at the command's first knot if it starts
        later), the old motion with the command's own interpolation.
        """
        times = command.times_s
        t_cmp = max(t_junction, float(times[0]))
        i = min(int(np.searchsorted(times, t_cmp, side='right')) - 1, times.size - 1)
        if i == times.size - 1:
            q_new, qd_new = command.q[i], command.qd[i]
        else:
            q1, qd1, _ = quintic_hermite(
                np.array([t_cmp]), times[i:i + 1], times[i + 1:i + 2] - times[i:i + 1],
                command.q[i:i + 1], command.qd[i:i + 1], command.qdd[i:i + 1],
                command.q[i + 1:i + 2], command.qd[i + 1:i + 2], command.qdd[i + 1:i + 2])
            q_new, qd_new = q1[0], qd1[0]
        q_old, qd_old, _ = self.sample(t_cmp)
        if (np.all(np.abs(q_old[0] - q_new) <= MATCH_Q_RAD)
                and np.all(np.abs(qd_old[0] - qd_new) <= MATCH_QD_RADPS)):
            return np.ones_like(take)
        keep = times >= t_junction + self.blend_s
        keep[-1] = True
        return keep

    def _check_segments(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                        first: int) -> None:
        """Reject segments from ``first`` on whose interpolated rate or acceleration is too big."""
        if t.size - first < 2:
            return
        i = np.repeat(np.arange(first, t.size - 1), self.CHECK_SAMPLES)
        frac = np.tile(np.linspace(0.0, 1.0, self.CHECK_SAMPLES), t.size - 1 - first)
        h = t[i + 1] - t[i]
        ts = t[i] + frac * h
        _, rate, accel = quintic_hermite(ts, t[i], h, q[i], qd[i], qdd[i], q[i + 1], qd[i + 1],
                                         qdd[i + 1])
        for field, arr, bound in (('velocities', rate, self.limits.max_rate_radps),
                                  ('accelerations', accel, self.limits.max_accel_radps2)):
            peak = np.abs(arr).max(axis=1)
            if not np.all(peak <= bound):
                j = int(np.argmax(~(peak <= bound)))
                raise TrajectoryError(
                    f'points: interpolating from t={t[i[j]]:.6f} s to t={t[i[j] + 1]:.6f} s '
                    f'needs {field} of {peak[j]:.3g}, outside the allowed range '
                    f'[{-bound:g}, {bound:g}] (points too close to each other or to the current '
                    f'state)')

    def prune(self, now_s: float) -> None:
        """Drop knots that lie before the segment containing ``now_s``."""
        start = int(np.searchsorted(self._t, now_s, side='right')) - 1
        if start > 0:
            start = min(start, self._t.size - 1)
            self._t = self._t[start:]
            self._q = self._q[start:]
            self._qd = self._qd[start:]
            self._qdd = self._qdd[start:]
