"""Scalar reference evaluation: one gait flown by the readable ``Simulator`` (the spec in code)."""

from __future__ import annotations

import time

import numpy as np

from flap_sim.core.aircraft import Aircraft
from flap_sim.core.evaluation import (
    RAW_DEV_ALL,
    RAW_DEV_WINDOW,
    RAW_K_WS,
    RAW_LAST_STEP,
    RAW_N_ALL,
    RAW_N_STEPS,
    RAW_N_WINDOW,
    RAW_PNET_ALL,
    RAW_PNET_WINDOW,
    RAW_PPOS_ALL,
    RAW_PPOS_WINDOW,
    RAW_REASON,
    RAW_SIZE,
    RAW_TRIP_STEP,
    RAW_WS_REACHED,
    RAW_X0,
    RAW_X_LAST,
    RAW_X_WS,
    RAW_Z0,
    RAW_Z_LAST,
    RAW_Z_WS,
    REASON_NONE,
    in_box,
    outside_box_result,
    result_from_raw,
    window_steps,
)
from flap_sim.core.protocol import EvaluationProtocol, EvaluationResult
from flap_sim.core.simulator import Simulator

#: The default protocol (a frozen value, safe as a default argument).
DEFAULT_PROTOCOL = EvaluationProtocol()

TRAJECTORY_COLUMNS = ('t_s', 'x_m', 'z_m', 'pitch_rad', 'airspeed_mps', 'alpha_rad',
                      'dihedral_rad', 'inner_twist_rad', 'outer_twist_rad', 'positive_power_w',
                      'net_power_w')


def fly_reference(genes: np.ndarray, protocol: EvaluationProtocol,
                  aircraft: Aircraft | None = None, record_every: int = 0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Fly ``genes`` through the protocol; return the raw record and (optionally) a trajectory.

    The trajectory (rows every ``record_every`` steps, columns ``TRAJECTORY_COLUMNS``) holds the
    state at the start of each recorded step with the power sampled there.
    """
    g = np.asarray(genes, dtype=np.float64).reshape(8)
    sim = Simulator(aircraft, protocol, engine='reference')
    n_steps, k_ws = window_steps(protocol, float(g[1]))
    raw = np.zeros(RAW_SIZE)
    raw[RAW_TRIP_STEP] = -1.0
    raw[RAW_K_WS], raw[RAW_N_STEPS] = k_ws, n_steps
    raw[RAW_X0], raw[RAW_Z0] = sim.state[0], sim.state[1]
    raw[RAW_X_LAST], raw[RAW_Z_LAST] = sim.state[0], sim.state[1]
    if k_ws == 0:
        raw[RAW_X_WS], raw[RAW_Z_WS], raw[RAW_WS_REACHED] = sim.state[0], sim.state[1], 1.0
    rows = []
    for k in range(n_steps):
        before = sim.state.copy()
        snap = sim.step_kinematics(g)
        if record_every and k % record_every == 0:
            q = sim.joints[0]
            loads = sim.last_loads
            assert loads is not None
            rows.append((k * protocol.dt_s, before[0], before[1], before[2], loads.airspeed_mps,
                         loads.alpha_rad, q[0], q[1], q[2], snap.positive_power_w,
                         snap.net_power_w))
        if k >= k_ws:
            raw[RAW_PPOS_WINDOW] += snap.positive_power_w
            raw[RAW_PNET_WINDOW] += snap.net_power_w
            raw[RAW_N_WINDOW] += 1.0
        raw[RAW_PPOS_ALL] += snap.positive_power_w
        raw[RAW_PNET_ALL] += snap.net_power_w
        raw[RAW_N_ALL] += 1.0
        if sim.reason_code != REASON_NONE:
            raw[RAW_TRIP_STEP], raw[RAW_REASON] = k + 1, sim.reason_code
            break
        x, z = sim.state[0], sim.state[1]
        raw[RAW_LAST_STEP], raw[RAW_X_LAST], raw[RAW_Z_LAST] = k + 1, x, z
        raw[RAW_DEV_ALL] = max(raw[RAW_DEV_ALL], abs(z - raw[RAW_Z0]))
        if k + 1 == k_ws:
            raw[RAW_X_WS], raw[RAW_Z_WS], raw[RAW_WS_REACHED] = x, z, 1.0
        if k + 1 >= k_ws:
            raw[RAW_DEV_WINDOW] = max(raw[RAW_DEV_WINDOW], abs(z - raw[RAW_Z_WS]))
    return raw, np.array(rows).reshape(-1, len(TRAJECTORY_COLUMNS))


def evaluate_reference(genes: np.ndarray, protocol: EvaluationProtocol = DEFAULT_PROTOCOL,
                       aircraft: Aircraft | None = None) -> EvaluationResult:
    """Evaluate one gait (8 genes, SI, ``GENE_NAMES`` order) with the scalar reference.

    Never raises for a bad gait: outside the design box (or non-finite) gives status
    ``invalid`` with a reason, a diverging flight gives ``invalid`` with the guard's reason.
    """
    g = np.asarray(genes, dtype=np.float64).reshape(-1)
    if g.shape != (8,) or not in_box(g):
        return outside_box_result(np.resize(g, 8), protocol)
    start = time.perf_counter()
    raw, _ = fly_reference(g, protocol, aircraft)
    return result_from_raw(raw, protocol, time.perf_counter() - start)


def reference_trajectory(genes: np.ndarray, protocol: EvaluationProtocol = DEFAULT_PROTOCOL,
                         aircraft: Aircraft | None = None, every: int = 10
                         ) -> tuple[EvaluationResult, np.ndarray]:
    """Evaluate one gait and return its result and a time series (``TRAJECTORY_COLUMNS``)."""
    g = np.asarray(genes, dtype=np.float64).reshape(8)
    if not in_box(g):
        return outside_box_result(g, protocol), np.zeros((0, len(TRAJECTORY_COLUMNS)))
    start = time.perf_counter()
    raw, rows = fly_reference(g, protocol, aircraft, record_every=max(1, int(every)))
    return result_from_raw(raw, protocol, time.perf_counter() - start), rows
