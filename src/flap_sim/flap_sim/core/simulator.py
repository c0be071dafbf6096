"""Step-by-step flight simulator (for the ROS node and the reference evaluation).

One ``Simulator`` advances the dynamics by the protocol's time step, with the joint motion either
streamed from outside (``step``) or generated from the sinusoidal gait (``step_kinematics``).
Engine ``numba`` (default) runs the compiled step kernel (``step_kernel.py``, the batch
engine's physics; streamed and analytic joints go through the same joint-kinematics and
derivative code, only the joint values at the RK4 stage times differ); ``reference`` runs the
readable numpy model (``dynamics.py``) through ``_advance``. They agree to ~1e-12 relative.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np

from flap_sim.core.aircraft import Aircraft
from flap_sim.core.checks import check_float
from flap_sim.core.dynamics import Loads, derivatives, evaluate_loads, model_params
from flap_sim.core.evaluation import REASON_NONE, REASON_TEXT, guard_reason
from flap_sim.core.integrator import rk4_step
from flap_sim.core.kinematics import joint_angles
from flap_sim.core.protocol import (
    INITIAL_SPEED_RANGE_MPS,
    STATUS_INVALID,
    STATUS_OK,
    EvaluationProtocol,
)
from flap_sim.core.step_kernel import (
    W_J,
    W_T0,
    W_Y,
    W_Y0,
    sim_arrays,
    sim_fly_gait,
    sim_fly_staged,
    sim_fly_streamed,
)
from flap_sim.core.trim import NoGlideTrim, glide_trim

Joints = tuple[np.ndarray, np.ndarray, np.ndarray]
ENGINES = ('numba', 'reference')
#: Allowed sizes of one ``Simulator.disturb`` call (m/s, m/s, rad/s), both signs.
DISTURBANCE_RANGES: dict[str, tuple[float, float]] = {
    'headwind_mps': (-10.0, 10.0), 'updraft_mps': (-5.0, 5.0),
    'pitch_rate_kick_radps': (-3.0, 3.0)}


@lru_cache(maxsize=32)
def initial_alpha_rad(aircraft: Aircraft, speed_mps: float) -> float:
    """Glide-trim body angle of attack at ``speed_mps`` (computed, cached; 0 in vacuum).

    Below the stall (or beyond the terminal dive) no wings-fixed glide exists: the start takes
    the angle of attack of the glide at that edge (below the stall the largest lift an attached
    glide has), so a slow start sinks, as it would."""
    if aircraft.air_density_kgpm3 <= 0.0:
        return 0.0
    try:
        return glide_trim(speed_mps, aircraft).alpha_rad
    except NoGlideTrim as edge:
        return edge.limit.alpha_rad


def initial_state(aircraft: Aircraft, speed_mps: float) -> np.ndarray:
    """Protocol start: origin, horizontal velocity, glide-trim attitude, no pitch rate."""
    return np.array([0.0, 0.0, initial_alpha_rad(aircraft, speed_mps), speed_mps, 0.0, 0.0])


@dataclass(frozen=True)
class Snapshot:
    """Simulator state after a step. Power values were sampled at the start of that step."""

    t_s: float
    x_m: float
    z_m: float
    vx_mps: float
    vz_mps: float
    pitch_rad: float
    pitch_rate_radps: float
    airspeed_mps: float
    alpha_rad: float
    joint_q_rad: tuple[float, float, float]
    joint_qd_radps: tuple[float, float, float]
    positive_power_w: float
    net_power_w: float
    energy_used_j: float
    status: str
    reason: str


_SNAPSHOT_FIELDS = tuple(f.name for f in fields(Snapshot))


def _fast_snapshot(values: tuple) -> Snapshot:
    """``Snapshot(*values)`` without the frozen dataclass's per-field ``__setattr__`` (2x faster).

    The result is an ordinary ``Snapshot`` (equality, ``replace``, repr all as usual).
    """
    snap = object.__new__(Snapshot)
    snap.__dict__.update(zip(_SNAPSHOT_FIELDS, values, strict=True))
    return snap


class Simulator:
    """Flight simulator advanced one fixed step at a time (``engine``: numba or reference).

    ``state`` ([x, z, pitch, vx, vz, pitch_rate]) and ``joints`` ((q, qd, qdd) at the start of
    the last step) read as copies and may be assigned. ``step_many`` / ``step_kinematics_many``
    run a whole block of steps inside the compiled kernel (numba engine; a loop otherwise) and
    can record each step's (positive power, net power, energy used).
    """

    def __init__(self, aircraft: Aircraft | None = None,
                 protocol: EvaluationProtocol | None = None, engine: str = 'numba') -> None:
        if engine not in ENGINES:
            raise ValueError(f'engine={engine!r} not one of {", ".join(ENGINES)}')
        self.aircraft = aircraft or Aircraft()
        self.protocol = protocol or EvaluationProtocol()
        self.engine = engine
        self.params = model_params(self.aircraft)
        p = self.protocol
        self._dt = float(p.dt_s)
        self._model, self._imodel, self._work = sim_arrays(
            self.params, self._dt, p.max_pitch_rad, p.min_airspeed_mps, p.max_airspeed_mps)
        self._fast = engine == 'numba'
        self._y = self._work[W_Y, :6]  # views: the kernel writes them in place
        self._y0 = self._work[W_Y0, :6]
        self._j = self._work[W_J, :9].reshape(3, 3)
        self._q1, self._qd1, self._qdd1 = np.zeros((3, 1, 3))  # one step's joints (views)
        self._no_out = np.zeros((0, 3))
        self.reset()

    def reset(self, initial_speed_mps: float | None = None) -> Snapshot:
        """Restart at the protocol's initial condition (optionally another speed)."""
        speed = self.protocol.initial_speed_mps if initial_speed_mps is None else initial_speed_mps
        lo, hi = INITIAL_SPEED_RANGE_MPS
        if not lo <= speed <= hi:
            raise ValueError(f'initial_speed_mps={speed!r} outside the allowed range '
                             f'[{lo:g}, {hi:g}]')
        self.t_s = 0.0
        self.steps = 0
        self._work[:] = 0.0
        self._work[W_T0, 0] = math.nan
        self._y[:] = initial_state(self.aircraft, float(speed))
        self.positive_power_w = 0.0
        self.net_power_w = 0.0
        self.energy_used_j = 0.0
        self.reason_code = REASON_NONE
        self.trip_step = -1
        self._loads: Loads | None = None
        return self.snapshot()

    @property
    def state(self) -> np.ndarray:
        """[x, z, pitch, vx, vz, pitch_rate] (world frame; a copy)."""
        return self._y.copy()

    @state.setter
    def state(self, value: np.ndarray) -> None:
        self._y[:] = np.asarray(value, dtype=np.float64).reshape(6)
        self._loads = None

    def disturb(self, headwind_mps: float = 0.0, updraft_mps: float = 0.0,
                pitch_rate_kick_radps: float = 0.0) -> Snapshot:
        """A gust step and/or pitch-rate kick now. The state is air-relative, so a step of the
        air's velocity shows at once: a headwind ``h`` adds ``h`` to vx, an updraft ``u``
        subtracts ``u`` from vz; the kick adds to the pitch rate (nose up > 0). ValueError
        naming the field and range outside ``DISTURBANCE_RANGES`` or after a guard trip."""
        values = {'headwind_mps': headwind_mps, 'updraft_mps': updraft_mps,
                  'pitch_rate_kick_radps': pitch_rate_kick_radps}
        checked = {k: check_float(k, v, *DISTURBANCE_RANGES[k]) for k, v in values.items()}
        if self.reason_code != REASON_NONE:
            raise ValueError(f'flight invalid ({self.snapshot().reason}): reset first')
        self._y[3] += checked['headwind_mps']
        self._y[4] -= checked['updraft_mps']
        self._y[5] += checked['pitch_rate_kick_radps']
        self._loads = None
        return self.snapshot()

    @property
    def joints(self) -> Joints:
        """(q, qd, qdd) of (DI, TWi, TWe) at the start of the last step (copies)."""
        j = self._j
        return j[0].copy(), j[1].copy(), j[2].copy()

    @joints.setter
    def joints(self, value: Joints) -> None:
        self._j[:] = np.asarray(value, dtype=np.float64).reshape(3, 3)

    @property
    def last_loads(self) -> Loads | None:
        """Reference ``Loads`` at the start of the last step (None before the first step)."""
        if self._loads is None and self._fast:
            t0 = float(self._work[W_T0, 0])
            if math.isfinite(t0):
                self._loads = evaluate_loads(t0, self._y0.copy(), self.joints, self.params)
        return self._loads

    @property
    def status(self) -> str:
        """``ok`` while flying, ``invalid`` once a guard tripped."""
        return STATUS_OK if self.reason_code == REASON_NONE else STATUS_INVALID

    def step(self, q: Sequence[float] | np.ndarray, qd: Sequence[float] | np.ndarray,
             qdd: Sequence[float] | np.ndarray) -> Snapshot:
        """Advance one step with joints streamed from outside.

        ``q, qd, qdd`` (DI, TWi, TWe of the left wing; rad, rad/s, rad/s^2; 3 values each) are
        the values at the start of the step; within the step the acceleration is held constant,
        i.e. the joints follow q + qd tau + qdd tau^2 / 2 (exact to O(dt^3) for a smooth motion).
        """
        if not self._fast:
            q0, qd0, qdd0 = (np.asarray(v, dtype=np.float64).reshape(3) for v in (q, qd, qdd))
            t0 = self.t_s

            def joints_at(t: float) -> Joints:
                tau = t - t0
                return q0 + qd0 * tau + 0.5 * qdd0 * tau * tau, qd0 + qdd0 * tau, qdd0

            return self._advance(joints_at)
        if self.reason_code == REASON_NONE:
            if len(q) != 3 or len(qd) != 3 or len(qdd) != 3:
                raise ValueError('q, qd and qdd must have 3 values each (DI, TWi, TWe)')
            self._q1[0] = q
            self._qd1[0] = qd
            self._qdd1[0] = qdd
            self._finish(sim_fly_streamed(self._work, self._model, self._imodel, self.steps,
                                          self._q1, self._qd1, self._qdd1, self._no_out,
                                          self.energy_used_j))
        return self.snapshot()

    def step_staged(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Snapshot:
        """Advance one step with joints given at its start, middle and end (RK4's stages).

        ``q, qd, qdd`` are (3, 3): row 0 at the step's start, row 1 at its middle, row 2 at its
        end; column order DI, TWi, TWe. Sampling a commanded trajectory there makes every stage
        see the commanded motion itself, as the analytic gait does (the sim node streams this
        way: ``step`` holds the acceleration over the step, which is coarse at 5 ms).
        """
        self.step_many_staged(q, qd, qdd)
        return self.snapshot()

    def step_many_staged(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                         record: np.ndarray | None = None) -> int:
        """Advance (rows - 1) // 2 steps; rows 2k, 2k+1, 2k+2 ((2n+1, 3)) are step k's stages.

        As ``step_many`` otherwise (returns the steps advanced; ``record`` optional).
        """
        arrays = [np.ascontiguousarray(v, dtype=np.float64) for v in (q, qd, qdd)]
        rows = arrays[0].shape[0] if arrays[0].ndim == 2 else -1
        if rows < 1 or rows % 2 == 0 or any(a.shape != (rows, 3) for a in arrays):
            raise ValueError("q, qd and qdd must have the same shape (2n + 1, 3): each step's "
                             'start, middle and end')
        n = (rows - 1) // 2
        out = self._record(record, n)
        if n == 0 or self.reason_code != REASON_NONE:
            return 0
        if not self._fast:
            t_first = self.t_s

            def one(k: int) -> Snapshot:
                t0 = t_first + k * self._dt

                def joints_at(t: float) -> Joints:
                    r = 2 * k + min(2, max(0, round((t - t0) / (0.5 * self._dt))))
                    return arrays[0][r], arrays[1][r], arrays[2][r]

                return self._advance(joints_at)

            return self._loop(one, n, out)
        return self._finish(sim_fly_staged(  # type: ignore[call-arg]
            self._work, self._model, self._imodel, self.steps, *arrays, out, self.energy_used_j))

    def step_kinematics(self, genes: np.ndarray) -> Snapshot:
        """Advance one step with the analytic sinusoidal gait ``genes`` (8, SI)."""
        if not self._fast:
            g = np.asarray(genes, dtype=np.float64)
            return self._advance(lambda t: joint_angles(g, t))
        if self.reason_code == REASON_NONE:
            self._finish(sim_fly_gait(self._work, self._model, self._imodel, self.steps,
                                      _genes(genes), 1, self._no_out, self.energy_used_j))
        return self.snapshot()

    def step_many(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                  record: np.ndarray | None = None) -> int:
        """Advance len(q) steps; row k of q, qd, qdd (n, 3) holds the joints at step k's start.

        Same as calling ``step`` row by row, but the loop runs compiled. Stops when a guard
        trips (the tripping step is tried, not counted). Returns the steps advanced. ``record``
        (n, 3), if given, receives each step's (positive power, net power, energy used).
        """
        arrays = [np.ascontiguousarray(v, dtype=np.float64) for v in (q, qd, qdd)]
        n = arrays[0].shape[0] if arrays[0].ndim == 2 else -1
        if any(a.shape != (n, 3) for a in arrays):
            raise ValueError('q, qd and qdd must have the same shape (n, 3)')
        out = self._record(record, n)
        if n == 0 or self.reason_code != REASON_NONE:
            return 0
        if not self._fast:
            return self._loop(lambda k: self.step(arrays[0][k], arrays[1][k], arrays[2][k]), n,
                              out)
        return self._finish(sim_fly_streamed(  # type: ignore[call-arg]
            self._work, self._model, self._imodel, self.steps, *arrays, out, self.energy_used_j))

    def step_kinematics_many(self, genes: np.ndarray, n: int,
                             record: np.ndarray | None = None) -> int:
        """Advance ``n`` steps of the gait ``genes``; as ``step_many`` (returns steps advanced)."""
        n = int(n)
        if n < 0:
            raise ValueError(f'n={n} must be >= 0')
        g = _genes(genes)
        out = self._record(record, n)
        if n == 0 or self.reason_code != REASON_NONE:
            return 0
        if not self._fast:
            return self._loop(lambda k: self.step_kinematics(g), n, out)
        return self._finish(sim_fly_gait(self._work, self._model, self._imodel, self.steps, g, n,
                                         out, self.energy_used_j))

    @staticmethod
    def _record(record: np.ndarray | None, n: int) -> np.ndarray:
        if record is None:
            return np.zeros((0, 3))
        if (not isinstance(record, np.ndarray) or record.shape != (n, 3)
                or record.dtype != np.float64 or not record.flags.c_contiguous
                or not record.flags.writeable):
            raise ValueError(f'record must be a writeable C-contiguous float64 array ({n}, 3)')
        return record

    def _loop(self, one_step: Callable[[int], Snapshot], n: int, out: np.ndarray) -> int:
        start = self.steps
        for k in range(n):
            one_step(k)
            if k < out.shape[0]:
                out[k] = self.positive_power_w, self.net_power_w, self.energy_used_j
            if self.reason_code != REASON_NONE:
                break
        return self.steps - start

    def _finish(self, result: tuple[int, float, float, int, float]) -> int:
        done, ppos, pnet, reason, energy = result
        self.positive_power_w, self.net_power_w, self.energy_used_j = ppos, pnet, energy
        self.steps += done
        self.t_s = self.steps * self._dt
        self._loads = None
        if reason != REASON_NONE:
            self.reason_code = reason
            self.trip_step = self.steps + 1
        return done

    def _advance(self, joints_at: Callable[[float], Joints]) -> Snapshot:
        if self.reason_code != REASON_NONE:
            return self.snapshot()
        t, dt = self.t_s, self.protocol.dt_s
        state = self.state
        joints = joints_at(t)
        loads = evaluate_loads(t, state, joints, self.params)
        self.joints = joints
        self._loads = loads
        self.positive_power_w = 2.0 * float(np.sum(np.maximum(loads.joint_power_w, 0.0)))
        self.net_power_w = 2.0 * float(np.sum(loads.joint_power_w))
        new_state = rk4_step(lambda tt, yy: derivatives(tt, yy, joints_at(tt), self.params),
                             t, state, dt, k1=loads.state_dot)
        self.energy_used_j += self.positive_power_w * dt
        p = self.protocol
        x, z, th, vx, vz, thd = (float(v) for v in new_state)
        reason = guard_reason(x, z, th, vx, vz, thd, p.max_pitch_rad, p.min_airspeed_mps,
                              p.max_airspeed_mps)
        self._work[W_T0, 0] = t
        self._y0[:] = state
        if reason != REASON_NONE:
            self.reason_code = reason
            self.trip_step = self.steps + 1
        else:
            self._y[:] = new_state
            self.steps += 1
            self.t_s = self.steps * dt
        return self.snapshot()

    def snapshot(self) -> Snapshot:
        """The current state and the last step's diagnostics."""
        x, z, th, vx, vz, thd = self._y.tolist()
        cth, sth = math.cos(th), math.sin(th)
        u, w = cth * vx + sth * vz, -sth * vx + cth * vz
        q, qd, _ = self._j.tolist()
        if self.reason_code == REASON_NONE:
            status, reason = STATUS_OK, ''
        else:
            status = STATUS_INVALID
            reason = REASON_TEXT.get(self.reason_code, '')
            if reason:
                reason = f'{reason} at t={self.trip_step * self.protocol.dt_s:.3f} s'
        return _fast_snapshot((self.t_s, x, z, vx, vz, th, thd, math.hypot(vx, vz),
                               math.atan2(-w, u), (q[0], q[1], q[2]), (qd[0], qd[1], qd[2]),
                               self.positive_power_w, self.net_power_w, self.energy_used_j,
                               status, reason))


def _genes(genes: np.ndarray) -> np.ndarray:
    g = np.ascontiguousarray(genes, dtype=np.float64)
    if g.shape != (8,):
        raise ValueError(f'genes must have 8 values, got shape {g.shape}')
    return g
