"""The evaluation protocol (what one fitness evaluation is) and the result of one evaluation."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from flap_sim.core.checks import check_float

#: Result status values. ``ok``: valid and level; ``not_level``: flew the whole protocol but left
#: the altitude band; ``invalid``: a guard ended the run early (see ``reason``).
STATUS_OK = 'ok'
STATUS_NOT_LEVEL = 'not_level'
STATUS_INVALID = 'invalid'
STATUSES = (STATUS_OK, STATUS_NOT_LEVEL, STATUS_INVALID)

#: Initial (and target) speeds the protocol, the simulator's reset and the front extension
#: accept [m/s]: the default airspeed guards' band.
INITIAL_SPEED_RANGE_MPS = (3.0, 40.0)


@dataclass(frozen=True)
class EvaluationProtocol:
    """Every number of the evaluation protocol of docs/physics.md, with its default."""

    duration_s: float = 60.0
    window_s: float = 20.0
    dt_s: float = 5e-3
    initial_speed_mps: float = 11.0
    altitude_band_m: float = 1.0
    max_pitch_rad: float = math.radians(60.0)
    min_airspeed_mps: float = 3.0
    max_airspeed_mps: float = 40.0

    def __post_init__(self) -> None:
        """Validate every field; errors name the field and the allowed range."""
        for f in fields(self):
            check_float(f.name, getattr(self, f.name))
        check_float('duration_s', self.duration_s, 0.1, 3600.0)
        check_float('window_s', self.window_s, 0.01, self.duration_s)
        check_float('dt_s', self.dt_s, 1e-5, 1e-2)
        check_float('initial_speed_mps', self.initial_speed_mps, *INITIAL_SPEED_RANGE_MPS)
        check_float('altitude_band_m', self.altitude_band_m, 0.0, 1000.0)
        check_float('max_pitch_rad', self.max_pitch_rad, 0.01, math.pi)
        check_float('min_airspeed_mps', self.min_airspeed_mps, 0.0, self.max_airspeed_mps)
        check_float('max_airspeed_mps', self.max_airspeed_mps, self.min_airspeed_mps, 1000.0)


@dataclass(frozen=True)
class EvaluationResult:
    """The outcome of one evaluation. Every float is finite (guards replace NaN by a status)."""

    speed_mps: float
    power_w: float
    net_power_w: float
    altitude_change_m: float
    altitude_band_m: float
    window_s: float
    violation: float
    status: str
    reason: str = ''
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0

    @property
    def feasible(self) -> bool:
        """True when the evaluation counts as level flight (``violation`` == 0)."""
        return self.status == STATUS_OK
