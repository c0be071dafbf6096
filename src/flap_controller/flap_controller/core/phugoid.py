"""A wingbeat-by-wingbeat loop that damps the speed-pitch (phugoid) oscillation and holds altitude.

Plant: the one-wingbeat (Poincare) map of the step simulator flying a gait of period ``p``,
sampled where the dihedral crosses zero rising (``t = k p``), state
``x = [z, pitch, vx, vz, pitch_rate]``. Inputs: changes of the dihedral amplitude (thrust) and
of both twist offsets together (lift and pitching moment), ``u = [da_di, dr_tw]`` in rad; the
period is never changed, so each change is a cross-fade that starts at a zero crossing
(``KinematicsSwitcher.modulate``). Around the gait's periodic orbit ``x*`` (found from a level
start at the speed the gait is to fly, by damped Newton iterations on the map, each step kept
short so that they cannot leave for another orbit) the map is linearized by finite differences
on the simulator:

    x_{k+1} - x* = A (x_k - x*) + B1 w_k + B0 w_{k-1},

with ``w_k`` the input reached during beat k (``B1``: a cross-fade to it inside beat k; ``B0``:
what the input held since the beat before adds). The decision taken at beat k from ``x_k`` is
flown ``delay`` beats later (``w_k = u_{k-delay}``: the controller never changes what it has
streamed already). The state is augmented with the integral of the speed error and the past
decisions, and the gains are the discrete LQR of that system (``scipy.linalg``), weights by
Bryson's rule: each state's deviation divided by its tolerable size (``Tolerances``). Altitude
enters as ``z - z_ref``: the altitude the loop started from, lowered at speed by a share of the
kinetic energy (``EnergyShare``), so that a speed change trades height for speed as far as the
energy asks instead of the loop fighting the exchange (the speed/height weighting of a
total-energy autopilot).

ROS-free: ``design_loop`` builds a ``PhugoidDesign`` for one gait; ``PhugoidLoop`` turns strobe
samples into gene commands. ``core/phugoid_flight.py`` flies it in-process for tuning and tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from flap_controller.core.config import ControllerConfig
from flap_sim.core.aircraft import Aircraft
from flap_sim.core.checks import check_float
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import EvaluationProtocol

if TYPE_CHECKING:
    # imported where a design flies it (numba and scipy with it: a second of a controller
    # node's start, which the open loop and the PI never use)
    from flap_sim.core.simulator import Simulator

#: State of the strobe: altitude, pitch, horizontal and vertical velocity, pitch rate.
STATE_NAMES = ('z_m', 'pitch_rad', 'vx_mps', 'vz_mps', 'pitch_rate_radps')
#: Input columns: the genes each input moves (dihedral amplitude; both twist offsets).
INPUT_GENES = ((0,), (2, 5))
#: Finite-difference steps of the state and of the inputs.
STATE_EPS = np.array([0.1, 0.01, 0.1, 0.1, 0.01])
INPUT_EPS = 0.01
#: The gravity of the aircraft the loops are designed on (``design_loop``'s default one).
GRAVITY_MPS2 = Aircraft().gravity_mps2
#: Flight time before the Newton iterations on the periodic orbit, s.
SETTLE_S = 40.0
#: Halvings of a Newton step tried before the iterations stop, and the largest step (its
#: norm with each state scaled by ``STATE_EPS``).
NEWTON_HALVINGS = 6
NEWTON_MAX_STEP = 2.0


@dataclass(frozen=True)
class Tolerances:
    """Bryson's-rule sizes: a deviation of this size costs 1 (SI, rad)."""

    altitude_m: float = 3.0  # 2 m until 2026-12-18 (docs/sim_node.md, "An altitude size of 3 m")
    speed_mps: float = 0.3
    speed_integral_m: float = 1.0
    pitch_rad: float = 0.1
    vz_mps: float = 1.0
    pitch_rate_radps: float = 1.0
    input_rad: float = 0.01


@dataclass(frozen=True)
class InputBounds:
    """Bounds on the loop's inputs, rad: the dihedral amplitude and both twist offsets.

    The twist may move further: slowing from 20 to 11 m/s the stage gaits meet the wing with
    40-60 % more lift than they fly with, which only a lower twist offset takes away, while an
    amplitude bound of 0.1 rad pushed the 20 m/s gait onto another branch (docs/sim_node.md).
    """

    amplitude_rad: float = ControllerConfig.phugoid_max_amplitude_rad
    twist_rad: float = ControllerConfig.phugoid_max_twist_rad

    def __post_init__(self) -> None:
        """Refuse a bound outside [0, 0.2] rad, naming it."""
        check_float('amplitude_rad', self.amplitude_rad, 0.0, 0.2)
        check_float('twist_rad', self.twist_rad, 0.0, 0.2)

    def clip(self, u: np.ndarray) -> np.ndarray:
        """``u = [amplitude, twist]`` within the bounds."""
        return np.clip(u, [-self.amplitude_rad, -self.twist_rad],
                       [self.amplitude_rad, self.twist_rad])


@dataclass(frozen=True)
class EnergyShare:
    """The altitude the loop holds at a speed: the start's, plus ``share`` of the height that
    the kinetic energy from ``speed_mps`` to that speed is worth, ``share (V^2 - v^2) / 2 g``
    (lower when faster than ``speed_mps``). 0 holds the start altitude at every speed; 1 holds
    the total energy."""

    share: float = ControllerConfig.phugoid_energy_share
    speed_mps: float = ControllerConfig.phugoid_energy_speed_mps

    def __post_init__(self) -> None:
        """Refuse a share outside [0, 1] or a speed outside (0, 100] m/s, naming it."""
        check_float('share', self.share, 0.0, 1.0)
        check_float('speed_mps', self.speed_mps, 0.0, 100.0, open_lo=True)

    def height_m(self, speed_mps: float) -> float:
        """The altitude held at ``speed_mps`` above the start's (m)."""
        return self.share * (self.speed_mps ** 2 - float(speed_mps) ** 2) / (2.0 * GRAVITY_MPS2)


#: The controller's defaults (``ControllerConfig.phugoid_*``).
DEFAULT_BOUNDS = InputBounds()
DEFAULT_ENERGY = EnergyShare()


@dataclass(frozen=True)
class PhugoidDesign:
    """A trimmed gait, its linear one-wingbeat map and the LQR gains."""

    genes: tuple[float, ...]
    trim: np.ndarray          # x* at the wingbeat start (z: the orbit's, unused)
    trim_speed_mps: float     # mean speed over a wingbeat of the orbit
    trim_climb_mps: float     # mean climb rate of the orbit
    a: np.ndarray
    b1: np.ndarray
    b0: np.ndarray
    delay: int
    gain: np.ndarray          # (2, 6 + 2 (delay + 1)): u = -gain @ augmented state
    spectral_radius: float    # of the closed loop (linear); < 1 is stable

    @property
    def period_s(self) -> float:
        """Wingbeat period of the gait."""
        return self.genes[1]


def apply_inputs(genes: np.ndarray | tuple[float, ...], u: np.ndarray) -> np.ndarray:
    """The genes moved by the inputs ``u`` (rad), clipped into the design box."""
    g = np.array(genes, dtype=np.float64)
    for value, idx in zip(u, INPUT_GENES, strict=True):
        for i in idx:
            g[i] += float(value)
    return np.clip(g, DESIGN_LOWER, DESIGN_UPPER)


class _Map:
    """One-wingbeat map of the simulator around a gait, from a stored full state."""

    def __init__(self, genes: np.ndarray, aircraft: Aircraft | None, dt_s: float) -> None:
        self.genes = np.asarray(genes, dtype=np.float64)
        self.period = float(self.genes[1])
        self.dt = dt_s
        from flap_sim.core.simulator import Simulator

        self.sim: Simulator = Simulator(aircraft, EvaluationProtocol(dt_s=dt_s))
        # start the beat at an integer number of periods so the gait's clock matches
        self.k0 = 1
        self.speed = 0.0  # mean speed of the last beat (distance over time)

    def beat(self, state: np.ndarray, u_old: np.ndarray, u_new: np.ndarray,
             blend: bool) -> np.ndarray:
        """Strobe ``[z, pitch, vx, vz, q]`` after one beat from the strobe ``state``, flying
        ``u_old`` cross-fading to ``u_new`` (``blend``) or ``u_new`` throughout."""
        from flap_controller.core.phugoid_flight import fly_timeline
        from flap_controller.core.switching import KinematicsSwitcher

        old = apply_inputs(self.genes, u_old)
        new = apply_inputs(self.genes, u_new)
        t0 = self.k0 * self.period
        sw = KinematicsSwitcher(old, 0.0, 0.05, t_start_s=0.0)
        if blend and not np.array_equal(old, new):
            sw.modulate(new, t0, 0.5 * self.period)
        elif not np.array_equal(old, new):
            sw = KinematicsSwitcher(new, 0.0, 0.05, t_start_s=0.0)
        self.sim.reset()
        self.sim.state = np.array([0.0, *state])
        n0 = round(t0 / self.dt)
        self.sim.steps, self.sim.t_s = n0, n0 * self.dt
        n = round((t0 + self.period) / self.dt) - n0
        fly_timeline(self.sim, sw, n)
        y = self.sim.state
        self.speed = float(y[0]) / (n * self.dt)
        return np.array([y[1], y[2], y[3], y[4], y[5]])


def design_loop(genes: np.ndarray, delay: int, tolerances: Tolerances | None = None,
                aircraft: Aircraft | None = None, dt_s: float = 0.005,
                initial_speed_mps: float = 11.0) -> PhugoidDesign:
    """Trim ``genes`` on the step simulator, linearize its wingbeat map, compute LQR gains.

    Raises ``ValueError`` when the gait has no periodic orbit the simulator can fly (a guard
    trips) or the design is not stabilizing.
    """
    from scipy.linalg import solve_discrete_are

    if delay < 1:
        raise ValueError(f'delay={delay} must be >= 1 wingbeat')
    tol = tolerances or Tolerances()
    g = np.asarray(genes, dtype=np.float64)
    x, speed, climb, a, b1, b0 = linearize(tuple(float(v) for v in g), dt_s,
                                           float(initial_speed_mps), aircraft)
    p = float(g[1])
    big_a, big_b = augmented(a, b1, b0, p, delay)
    q = np.diag(1.0 / np.array([tol.altitude_m, tol.pitch_rad, tol.speed_mps, tol.vz_mps,
                                tol.pitch_rate_radps, tol.speed_integral_m]
                               + [1e3] * (2 * (delay + 1))) ** 2)
    rr = np.eye(2) / tol.input_rad ** 2
    sol = solve_discrete_are(big_a, big_b, q, rr)
    gain = np.linalg.solve(rr + big_b.T @ sol @ big_b, big_b.T @ sol @ big_a)
    rho = float(np.max(np.abs(np.linalg.eigvals(big_a - big_b @ gain))))
    if not (np.all(np.isfinite(gain)) and rho < 1.0):
        raise ValueError(f'LQR design not stabilizing (spectral radius {rho:.3f})')
    return PhugoidDesign(tuple(float(v) for v in g), x, speed, climb, a, b1, b0, delay, gain,
                         rho)


@lru_cache(maxsize=64)
def linearize(genes: tuple[float, ...], dt_s: float = 0.005, initial_speed_mps: float = 11.0,
              aircraft: Aircraft | None = None
              ) -> tuple[np.ndarray, float, float, np.ndarray, np.ndarray, np.ndarray]:
    """The gait's periodic orbit and its linear wingbeat map (cached per gait).

    Returns ``(x*, mean speed, mean climb rate, A, B1, B0)``; ValueError when the gait cannot
    be trimmed (a guard trips).
    """
    g = np.asarray(genes, dtype=np.float64)
    m = _Map(g, aircraft, dt_s)
    p = m.period
    zero = np.zeros(2)
    # settle on the gait, then Newton on the orbit (pitch, vx, vz, pitch rate; z is neutral)
    from flap_sim.core.simulator import Simulator

    sim = Simulator(aircraft, EvaluationProtocol(dt_s=dt_s))
    sim.reset(initial_speed_mps)
    n_settle = round(math.ceil(SETTLE_S / p) * p / dt_s)
    if sim.step_kinematics_many(g, n_settle) < n_settle:
        raise ValueError(f'gait cannot be trimmed: {sim.snapshot().reason}')
    y = sim.state
    x = np.array([0.0, y[2], y[3], y[4], y[5]])
    r = _orbit_change(m, x)
    residual = _scaled_norm(r)
    for _ in range(3):
        a = _jacobian(m, x)
        step = np.linalg.lstsq(np.eye(4) - a[1:, 1:], r, rcond=None)[0]
        size = float(np.linalg.norm(step / STATE_EPS[1:]))
        if size > NEWTON_MAX_STEP:  # a trust region: near the settled state, not another orbit
            step *= NEWTON_MAX_STEP / size
        # damped: a step is kept only where it brings the residual down (the phugoid pair
        # is close to 1, so I - A is nearly singular, and the full step can leave for another
        # orbit: the paper model's 25 m/s gait went to a 20.4 m/s one climbing at 5 m/s)
        for _halving in range(NEWTON_HALVINGS):
            trial = x.copy()
            trial[1:] += step
            r_trial = _orbit_change(m, trial)
            if _scaled_norm(r_trial) < residual:
                x, r, residual = trial, r_trial, _scaled_norm(r_trial)
                break
            step = 0.5 * step
        else:
            break
    fx = m.beat(x, zero, zero, False)
    if not np.all(np.isfinite(fx)) or m.sim.status != 'ok':
        raise ValueError('gait cannot be trimmed: no periodic orbit found')
    climb = float(fx[0] - x[0]) / p
    speed = m.speed
    a = _jacobian(m, x)
    b1 = np.zeros((5, 2))
    bc = np.zeros((5, 2))
    for j in range(2):
        du = np.zeros(2)
        du[j] = INPUT_EPS
        b1[:, j] = (m.beat(x, zero, du, True) - fx) / INPUT_EPS
        bc[:, j] = (m.beat(x, du, du, False) - fx) / INPUT_EPS
    return x, speed, climb, a, b1, bc - b1


def _orbit_change(m: _Map, x: np.ndarray) -> np.ndarray:
    """One beat's change of pitch, vx, vz and pitch rate from the strobe ``x``."""
    return m.beat(x, np.zeros(2), np.zeros(2), False)[1:] - x[1:]


def _scaled_norm(r: np.ndarray) -> float:
    """The norm of an orbit change, each state scaled by ``STATE_EPS``; inf where not finite
    (a guard tripped)."""
    return float(np.linalg.norm(r / STATE_EPS[1:])) if np.all(np.isfinite(r)) else math.inf


def _jacobian(m: _Map, x: np.ndarray) -> np.ndarray:
    zero = np.zeros(2)
    a = np.zeros((5, 5))
    for j in range(5):
        d = np.zeros(5)
        d[j] = STATE_EPS[j]
        up = m.beat(x + d, zero, zero, False)
        dn = m.beat(x - d, zero, zero, False)
        a[:, j] = (up - dn) / (2 * STATE_EPS[j])
    return a


def augmented(a: np.ndarray, b1: np.ndarray, b0: np.ndarray, period_s: float,
              delay: int) -> tuple[np.ndarray, np.ndarray]:
    """The system in ``[x (5), speed integral, u_{k-1} .. u_{k-delay-1}]`` with input ``u_k``."""
    n = 6 + 2 * (delay + 1)
    big_a = np.zeros((n, n))
    big_b = np.zeros((n, 2))
    big_a[:5, :5] = a
    w_now = 6 + 2 * (delay - 1)   # u_{k-delay}: flown in beat k
    w_prev = 6 + 2 * delay        # u_{k-delay-1}: flown in beat k-1
    big_a[:5, w_now:w_now + 2] = b1
    big_a[:5, w_prev:w_prev + 2] = b0
    big_a[5, 5] = 1.0
    big_a[5, 2] = period_s        # integral of the speed deviation at the strobe
    for i in range(delay):        # shift the past decisions
        big_a[6 + 2 * (i + 1):8 + 2 * (i + 1), 6 + 2 * i:8 + 2 * i] = np.eye(2)
    big_b[6:8, :] = np.eye(2)
    return big_a, big_b


class PhugoidLoop:
    """Strobe samples in, gene commands out, for one design (one gait)."""

    def __init__(self, design: PhugoidDesign, z_ref_m: float, desired_mps: float,
                 bounds: InputBounds = DEFAULT_BOUNDS) -> None:
        self.design = design
        self.z_ref_m = float(z_ref_m)
        # aim the strobe speed at the desired mean speed (the orbit's own mean is its bias)
        self.vx_ref = float(design.trim[2] + desired_mps - design.trim_speed_mps)
        self.bounds = bounds
        self.integral = 0.0
        self.past = np.zeros(2 * (design.delay + 1))

    def update(self, strobe: np.ndarray) -> np.ndarray:
        """The genes to fly ``delay`` beats after the strobe ``[z, pitch, vx, vz, q]``."""
        d = self.design
        s = np.asarray(strobe, dtype=np.float64)
        if s.shape != (5,) or not np.all(np.isfinite(s)):
            return apply_inputs(d.genes, self.past[:2])  # keep the last decision
        dx = s - d.trim
        dx[0] = s[0] - self.z_ref_m
        dx[2] = s[2] - self.vx_ref
        xi = np.concatenate([dx, [self.integral], self.past])
        u = -d.gain @ xi
        u = self.bounds.clip(u)
        limit = 5.0 * self.bounds.amplitude_rad / max(abs(float(d.gain[0, 5])), 1e-9)
        self.integral = float(np.clip(self.integral + d.period_s * dx[2], -limit, limit))
        self.past = np.concatenate([u, self.past[:-2]])
        return apply_inputs(d.genes, u)
