"""Step-by-step flight simulator (for the ROS node and the reference evaluation).

One ``Simulator`` advances the reference dynamics by the protocol's time step, with the joint
motion either streamed from outside (``step``) or generated from the sinusoidal gait
(``step_kinematics``). Both go through the same ``_advance``: the only difference is the
function giving the joint angles, rates and accelerations at the RK4 stage times.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from flap_sim.core.aircraft import Aircraft
from flap_sim.core.dynamics import Loads, derivatives, evaluate_loads, model_params
from flap_sim.core.evaluation import REASON_NONE, REASON_TEXT, guard_reason
from flap_sim.core.integrator import rk4_step
from flap_sim.core.kinematics import joint_angles
from flap_sim.core.protocol import STATUS_INVALID, STATUS_OK, EvaluationProtocol
from flap_sim.core.trim import glide_trim

Joints = tuple[np.ndarray, np.ndarray, np.ndarray]


@lru_cache(maxsize=32)
def initial_alpha_rad(aircraft: Aircraft, speed_mps: float) -> float:
    """Glide-trim body angle of attack at ``speed_mps`` (computed, cached; 0 in vacuum)."""
    if aircraft.air_density_kgpm3 <= 0.0:
        return 0.0
    return glide_trim(speed_mps, aircraft).alpha_rad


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


class Simulator:
    """Reference-physics simulator advanced one fixed step at a time."""

    def __init__(self, aircraft: Aircraft | None = None,
                 protocol: EvaluationProtocol | None = None) -> None:
        self.aircraft = aircraft or Aircraft()
        self.protocol = protocol or EvaluationProtocol()
        self.params = model_params(self.aircraft)
        self.reset()

    def reset(self, initial_speed_mps: float | None = None) -> Snapshot:
        """Restart at the protocol's initial condition (optionally another speed)."""
        speed = self.protocol.initial_speed_mps if initial_speed_mps is None else initial_speed_mps
        if not 3.0 <= speed <= 40.0:
            raise ValueError(f'initial_speed_mps={speed!r} outside the allowed range [3, 40]')
        self.t_s = 0.0
        self.steps = 0
        self.state = initial_state(self.aircraft, float(speed))
        self.joints: Joints = (np.zeros(3), np.zeros(3), np.zeros(3))
        self.positive_power_w = 0.0
        self.net_power_w = 0.0
        self.energy_used_j = 0.0
        self.reason_code = REASON_NONE
        self.trip_step = -1
        self.last_loads: Loads | None = None
        return self.snapshot()

    @property
    def status(self) -> str:
        """``ok`` while flying, ``invalid`` once a guard tripped."""
        return STATUS_OK if self.reason_code == REASON_NONE else STATUS_INVALID

    def step(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Snapshot:
        """Advance one step with joints streamed from outside.

        ``q, qd, qdd`` (DI, TWi, TWe of the left wing; rad, rad/s, rad/s^2) are the values at
        the start of the step; within the step the acceleration is held constant, i.e. the
        joints follow q + qd tau + qdd tau^2 / 2 (exact to O(dt^3) for a smooth motion).
        """
        q0, qd0, qdd0 = (np.asarray(v, dtype=np.float64).reshape(3) for v in (q, qd, qdd))
        t0 = self.t_s

        def joints_at(t: float) -> Joints:
            tau = t - t0
            return q0 + qd0 * tau + 0.5 * qdd0 * tau * tau, qd0 + qdd0 * tau, qdd0

        return self._advance(joints_at)

    def step_kinematics(self, genes: np.ndarray) -> Snapshot:
        """Advance one step with the analytic sinusoidal gait ``genes`` (8, SI)."""
        g = np.asarray(genes, dtype=np.float64)
        return self._advance(lambda t: joint_angles(g, t))

    def _advance(self, joints_at: Callable[[float], Joints]) -> Snapshot:
        if self.reason_code != REASON_NONE:
            return self.snapshot()
        t, dt = self.t_s, self.protocol.dt_s
        joints = joints_at(t)
        loads = evaluate_loads(t, self.state, joints, self.params)
        self.joints = joints
        self.last_loads = loads
        self.positive_power_w = 2.0 * float(np.sum(np.maximum(loads.joint_power_w, 0.0)))
        self.net_power_w = 2.0 * float(np.sum(loads.joint_power_w))
        new_state = rk4_step(lambda tt, yy: derivatives(tt, yy, joints_at(tt), self.params),
                             t, self.state, dt, k1=loads.state_dot)
        self.energy_used_j += self.positive_power_w * dt
        p = self.protocol
        reason = guard_reason(*(float(v) for v in new_state), p.max_pitch_rad,
                              p.min_airspeed_mps, p.max_airspeed_mps)
        if reason != REASON_NONE:
            self.reason_code = reason
            self.trip_step = self.steps + 1
        else:
            self.state = new_state
            self.steps += 1
            self.t_s = self.steps * dt
        return self.snapshot()

    def snapshot(self) -> Snapshot:
        """The current state and the last step's diagnostics."""
        x, z, th, vx, vz, thd = (float(v) for v in self.state)
        cth, sth = math.cos(th), math.sin(th)
        u, w = cth * vx + sth * vz, -sth * vx + cth * vz
        q, qd, _ = self.joints
        reason = REASON_TEXT.get(self.reason_code, '')
        if reason:
            reason = f'{reason} at t={self.trip_step * self.protocol.dt_s:.3f} s'
        return Snapshot(self.t_s, x, z, vx, vz, th, thd, math.hypot(vx, vz), math.atan2(-w, u),
                        (float(q[0]), float(q[1]), float(q[2])),
                        (float(qd[0]), float(qd[1]), float(qd[2])),
                        self.positive_power_w, self.net_power_w, self.energy_used_j,
                        self.status, reason)
