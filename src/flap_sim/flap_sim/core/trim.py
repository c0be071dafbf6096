"""Wings-fixed glide trim and the static polar of the reference model.

The trim is the glide of attached flow: the angle of attack below the wing's stall angle, the
flight path between level and vertical. It exists between the stall (about 6.65 m/s for the
reference aircraft: no attached-flow angle gives lift enough below it) and the terminal dive
(about 41 m/s). The solver also balances the forces on other branches from its usual start: a
deep stall (5-6 m/s: 38-62 deg angle of attack, as steep a descent) and, at 40 m/s, a flight
path beyond the vertical; and from 3-4.5 and 6.25-6.6 m/s it ended away from any balance. Each
of those was returned as the trim. Now a solution off the branch or away from a balance is
walked to in small speed steps from the nearest whole speed the solver does reach instead, and
where the walk meets the branch's edge ``glide_trim`` raises ``NoGlideTrim`` (carrying the trim
at the edge). Convergence is judged by the residual: ``fsolve``'s own status also flags
solutions it has found to 1e-15 when its 1e-13 step tolerance cannot be met (13.25, 17.75 and
20 m/s warned "not making good progress").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import fsolve

from flap_sim.core.aircraft import Aircraft
from flap_sim.core.dynamics import ModelParams, evaluate_loads, model_params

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


class NoGlideTrim(ValueError):
    """No wings-fixed glide balances the forces at ``speed_mps``; ``limit`` is the trim at the
    nearest speed that has one (the stall's or the terminal dive's edge, to 0.01 m/s)."""

    def __init__(self, speed_mps: float, limit: GlideTrim) -> None:
        side = 'below the stall' if speed_mps < limit.speed_mps else 'beyond the terminal dive'
        super().__init__(f'no wings-fixed glide trim at {speed_mps:g} m/s: {side}, whose '
                         f'edge is {limit.speed_mps:.2f} m/s for this aircraft')
        self.speed_mps = speed_mps
        self.limit = limit


#: Largest force-balance residual (m/s^2, both body axes) a trim is accepted with.
TRIM_TOLERANCE = 1e-9
#: The solver's start, and the whole speeds a walk to a speed it does not reach from there may
#: start at (the nearest one it reaches).
_GUESS = np.array([0.05, -0.08])
_WALK_FROM_MPS = (3.0, 40.0)
_WALK_STEP_MPS = 0.25
_EDGE_MPS = 0.01


def _solve(speed_mps: float, guess: np.ndarray, params: ModelParams, stall_rad: float
           ) -> np.ndarray | None:
    """(alpha, gamma) of the attached-flow glide at ``speed_mps`` from ``guess``, or None if the
    solver ends away from a balance or on another branch (``full_output`` keeps fsolve from
    warning: the residual decides)."""
    def residual(x: np.ndarray) -> np.ndarray:
        loads = evaluate_loads(0.0, _glide_state(speed_mps, x[0], x[1]), (_ZERO, _ZERO, _ZERO),
                               params, with_joint_loads=False)
        return loads.accel_body[:2]

    x, info, _, _ = fsolve(residual, guess, xtol=1e-13, full_output=True)
    fvec = info['fvec']
    if not (np.all(np.isfinite(x)) and np.max(np.abs(fvec)) <= TRIM_TOLERANCE
            and x[0] < stall_rad and -0.5 * math.pi < x[1] < 0.0):
        return None
    return np.asarray(x, dtype=np.float64)


def _walk(speed_mps: float, params: ModelParams, stall_rad: float
          ) -> tuple[float, np.ndarray]:
    """Walk the trim toward ``speed_mps`` from the nearest whole speed the solver reaches from
    its usual guess, each step started from the last solution: (the speed reached, its (alpha,
    gamma)), short of ``speed_mps`` where the branch ends. A failed step is halved until the
    edge is known to ``_EDGE_MPS``."""
    starts = sorted(np.arange(_WALK_FROM_MPS[0], _WALK_FROM_MPS[1] + 0.5, 1.0),
                    key=lambda v: (abs(v - speed_mps), v))
    for at in starts:
        x = _solve(float(at), _GUESS, params, stall_rad)
        if x is not None:
            break
    else:
        raise RuntimeError(f'no wings-fixed glide trim at any whole speed from '
                           f'{_WALK_FROM_MPS[0]:g} to {_WALK_FROM_MPS[1]:g} m/s: check the '
                           'aircraft parameters')
    at = float(at)
    step = math.copysign(_WALK_STEP_MPS, speed_mps - at)
    while at != speed_mps and abs(step) >= _EDGE_MPS / 2:
        nxt = speed_mps if abs(speed_mps - at) <= abs(step) else at + step
        y = _solve(nxt, x, params, stall_rad)
        if y is None:
            step /= 2.0
            if abs(nxt - at) <= _EDGE_MPS:
                break
            continue
        at, x = nxt, y
    return at, x


def _trim_from(speed_mps: float, alpha: float, gamma: float, params: ModelParams) -> GlideTrim:
    loads = evaluate_loads(0.0, _glide_state(speed_mps, alpha, gamma), (_ZERO, _ZERO, _ZERO),
                           params, with_joint_loads=False)
    return GlideTrim(speed_mps, float(alpha), float(gamma), float(alpha + gamma),
                     -speed_mps * math.sin(gamma),
                     1.0 / math.tan(-gamma) if gamma < 0 else math.inf,
                     float(loads.accel_body[2]))


def glide_trim(speed_mps: float = 11.0, aircraft: Aircraft | None = None) -> GlideTrim:
    """Angle of attack and glide angle that balance the forces (wings fixed, DI = twist = 0).

    The pitching moment is left as a residual (``pitch_acceleration_radps2``): with the fixed
    tail it vanishes only at the trimmed speed (see ``trim_speed``). This gives the initial
    attitude of the evaluation protocol. ``NoGlideTrim`` where no glide balances the forces.
    """
    aircraft = aircraft or Aircraft()
    params, stall = model_params(aircraft), aircraft.stall_angle_rad
    x = _solve(speed_mps, _GUESS, params, stall)
    if x is None:
        at, x = _walk(speed_mps, params, stall)
        if at != speed_mps:
            raise NoGlideTrim(speed_mps, _trim_from(at, x[0], x[1], params))
    return _trim_from(speed_mps, x[0], x[1], params)


def trim_speed(aircraft: Aircraft | None = None) -> GlideTrim:
    """The wings-fixed glide where forces and pitching moment all balance (tail-trimmed speed)."""
    params = model_params(aircraft or Aircraft())

    def residual(x: np.ndarray) -> np.ndarray:
        loads = evaluate_loads(0.0, _glide_state(x[0], x[1], x[2]), (_ZERO, _ZERO, _ZERO),
                               params, with_joint_loads=False)
        return loads.accel_body

    x, info, _, _ = fsolve(residual, np.array([11.0, 0.05, -0.08]), xtol=1e-13,
                           full_output=True)
    if not np.max(np.abs(info['fvec'])) <= TRIM_TOLERANCE:
        raise RuntimeError('no tail-trimmed wings-fixed glide found from 11 m/s: check the '
                           'aircraft parameters (tail incidence, centre of gravity)')
    return glide_trim(float(x[0]), aircraft)
