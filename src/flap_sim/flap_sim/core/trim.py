"""Wings-fixed glide trim and the static polar of the reference model."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import fsolve

from flap_sim.core.aircraft import Aircraft
from flap_sim.core.dynamics import evaluate_loads, model_params

_ZERO = np.zeros(3)


@dataclass(frozen=True)
class GlideTrim:
    """A steady wings-fixed glide at a given airspeed."""

    speed_mps: float
    alpha_rad: float  # body angle of attack
    flight_path_rad: float  # negative when descending
    pitch_rad: float
    sink_mps: float
    lift_to_drag: float
    pitch_acceleration_radps2: float  # residual: 0 only at the tail-trimmed speed


def _glide_state(speed: float, alpha: float, gamma: float) -> np.ndarray:
    return np.array([0.0, 0.0, gamma + alpha, speed * math.cos(gamma), speed * math.sin(gamma),
                     0.0])


def glide_trim(speed_mps: float = 11.0, aircraft: Aircraft | None = None) -> GlideTrim:
    """Angle of attack and glide angle that balance the forces (wings fixed, DI = twist = 0).

    The pitching moment is left as a residual (``pitch_acceleration_radps2``): with the fixed
    tail it vanishes only at the trimmed speed (see ``trim_speed``). This gives the initial
    attitude of the evaluation protocol.
    """
    params = model_params(aircraft or Aircraft())

    def residual(x: np.ndarray) -> np.ndarray:
        loads = evaluate_loads(0.0, _glide_state(speed_mps, x[0], x[1]), (_ZERO, _ZERO, _ZERO),
                               params, with_joint_loads=False)
        return loads.accel_body[:2]

    alpha, gamma = fsolve(residual, np.array([0.05, -0.08]), xtol=1e-13)
    loads = evaluate_loads(0.0, _glide_state(speed_mps, alpha, gamma), (_ZERO, _ZERO, _ZERO),
                           params, with_joint_loads=False)
    return GlideTrim(speed_mps, float(alpha), float(gamma), float(alpha + gamma),
                     -speed_mps * math.sin(gamma),
                     1.0 / math.tan(-gamma) if gamma < 0 else math.inf,
                     float(loads.accel_body[2]))


def trim_speed(aircraft: Aircraft | None = None) -> GlideTrim:
    """The wings-fixed glide where forces and pitching moment all balance (tail-trimmed speed)."""
    params = model_params(aircraft or Aircraft())

    def residual(x: np.ndarray) -> np.ndarray:
        loads = evaluate_loads(0.0, _glide_state(x[0], x[1], x[2]), (_ZERO, _ZERO, _ZERO),
                               params, with_joint_loads=False)
        return loads.accel_body

    speed, _, _ = fsolve(residual, np.array([11.0, 0.05, -0.08]), xtol=1e-13)
    return glide_trim(float(speed), aircraft)
