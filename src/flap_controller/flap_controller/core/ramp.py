"""Speed ramp: approach a far desired speed through intermediate gaits (ROS-free).

The paper's controller jumps to the new speed's gait at the next zero-dihedral crossing. With a
model whose slow end is another family of gaits (``PiecewiseGaitModel``), a jump from 15 to
8 m/s puts the slow family's high-incidence gait (inner twist offset near +10 deg, meant for
8 m/s) on a wing flying at 15 m/s: it zooms up, stalls, and the airspeed falls below the 3 m/s
guard within 3 s (measured). So a change whose target another piece flies goes through the
current piece's edge facing it (``PiecewiseGaitModel.edge_toward``), flown ``ramp_dwell_s``
before the target's gait: the next family's gait then starts near the speed its calibration
started from. ``ramp_step_mps`` > 0 also steps any far change (1 m/s every 2 s reached 8 m/s
from 15 within 2.5 % in the same flight). Each step is an ordinary switch (zero-dihedral rule).
"""

from __future__ import annotations

import math


def ramp_next(current_mps: float, goal_mps: float, step_mps: float) -> float:
    """The next model speed from ``current_mps`` toward ``goal_mps``: at most ``step_mps``
    away (``step_mps`` 0: the goal at once)."""
    for name, value in (('current_mps', current_mps), ('goal_mps', goal_mps),
                        ('step_mps', step_mps)):
        if not math.isfinite(value):
            raise ValueError(f'{name}={value!r} must be finite')
    if step_mps < 0.0:
        raise ValueError(f'step_mps={step_mps!r} must be >= 0')
    gap = goal_mps - current_mps
    if step_mps == 0.0 or abs(gap) <= step_mps * (1.0 + 1e-9):
        return float(goal_mps)
    return float(current_mps + math.copysign(step_mps, gap))
