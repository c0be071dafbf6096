"""Closed-loop speed correction: wingbeat-averaged measured speed, bounded PI with anti-windup.

The model input speed is ``v_model = clamp(v_des + kp e + ki I, domain)`` with ``e = v_des -
v_meas`` and ``|kp e + ki I| <= max_correction``. Anti-windup: the integral is clamped so that
``|ki I| <= max_correction`` and is not integrated further while the output is saturated in the
direction of the error (conditional integration).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


class WingbeatAverager:
    """Time-stamped speed samples; the mean over a whole number of wingbeats."""

    def __init__(self, max_age_s: float = 30.0) -> None:
        self._samples: deque[tuple[float, float]] = deque()
        self.max_age_s = float(max_age_s)

    def add(self, t_s: float, speed_mps: float) -> None:
        """Add a finite sample (non-finite ones are dropped); old samples are forgotten."""
        if not (math.isfinite(t_s) and math.isfinite(speed_mps)):
            return
        if self._samples and t_s < self._samples[-1][0]:
            self._samples.clear()  # the clock went back (simulator reset)
        self._samples.append((t_s, speed_mps))
        while self._samples and self._samples[0][0] < t_s - self.max_age_s:
            self._samples.popleft()

    def clear(self) -> None:
        """Forget every sample."""
        self._samples.clear()

    def mean(self, t_end_s: float, duration_s: float) -> float | None:
        """Time-weighted mean over ``[t_end - duration, t_end]``; None without full coverage."""
        if not self._samples or duration_s <= 0.0:
            return None
        t0 = t_end_s - duration_s
        if self._samples[0][0] > t0 + 0.05 * duration_s:
            return None
        pts = [(t, v) for t, v in self._samples if t0 <= t <= t_end_s]
        if len(pts) < 2:
            return None
        total = 0.0
        span = 0.0
        for (ta, va), (tb, vb) in zip(pts, pts[1:], strict=False):
            total += 0.5 * (va + vb) * (tb - ta)
            span += tb - ta
        return total / span if span > 0.0 else None


@dataclass
class SpeedPI:
    """PI correction of the speed fed to the gait model, bounded, with anti-windup."""

    kp: float
    ki: float
    max_correction_mps: float
    domain_mps: tuple[float, float]
    integral: float = 0.0
    correction_mps: float = 0.0

    def reset(self) -> None:
        """Zero the integral and the correction (new desired speed)."""
        self.integral = 0.0
        self.correction_mps = 0.0

    def update(self, desired_mps: float, measured_mps: float, dt_s: float) -> float:
        """Return the model input speed after one measurement ``dt_s`` seconds long."""
        lo, hi = self.domain_mps
        if not (math.isfinite(measured_mps) and math.isfinite(dt_s) and dt_s > 0.0):
            return min(max(desired_mps + self.correction_mps, lo), hi)
        error = desired_mps - measured_mps
        candidate = self.integral + error * dt_s
        if self.ki > 0.0:
            bound = self.max_correction_mps / self.ki
            candidate = min(max(candidate, -bound), bound)
        raw = self.kp * error + self.ki * candidate
        bounded = min(max(raw, -self.max_correction_mps), self.max_correction_mps)
        out = min(max(desired_mps + bounded, lo), hi)
        saturated_high = out < desired_mps + raw - 1e-12
        saturated_low = out > desired_mps + raw + 1e-12
        if not ((saturated_high and error > 0.0) or (saturated_low and error < 0.0)):
            self.integral = candidate
        self.correction_mps = out - desired_mps
        return out
