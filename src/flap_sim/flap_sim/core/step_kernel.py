"""The step-by-step simulator's kernels (``simulator.py``): one flight, one step at a time.

State and work buffers live in arrays the caller owns (``sim_arrays``). ``sim_fly_streamed``
takes the joints at each step's start and holds the acceleration over the step,
``sim_fly_staged`` takes them at RK4's three stage times, ``sim_fly_gait`` flies the sinusoidal
gait; all run the batch kernel's physics (``scalar_kernel.py``) through one RK4 step
(``_sim_rk4``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from flap_sim.core.dynamics import ModelParams
from flap_sim.core.evaluation import REASON_NONE
from flap_sim.core.kernel_layout import (
    K_SIZE,
    N_CONST,
    model_arrays,
)
from flap_sim.core.kernel_physics import sinusoid
from flap_sim.core.scalar_kernel import (
    _derivatives,
    _guard,
    _joint_kinematics,
    _joint_power,
    _kinematics,
    _rk4_rest,
)

# model vector: the C_* constants, dt and the guards, then the strip and mass-point arrays
M_DT, M_MAX_PITCH, M_MIN_SPEED, M_MAX_SPEED = range(N_CONST, N_CONST + 4)
M_ARRAYS = N_CONST + 4
# work rows: state, state at the last step's start, trial state, RK4 slopes, body accelerations,
# the three stage kinematics, strip forces, joints at the last step's start (q, qd, qdd: 9) and
# the last step's start time (W_T0[0], NaN before the first step)
(W_Y, W_Y0, W_YT, W_K1, W_K2, W_K3, W_K4, W_ACC, W_KA, W_KB, W_KC, W_FC, W_FN, W_J,
 W_T0) = range(15)
W_ROWS = 15


def sim_arrays(params: ModelParams, dt_s: float, max_pitch_rad: float, min_speed_mps: float,
               max_speed_mps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(model, imodel, work) of the simulator kernels: float model, int model, work buffers."""
    cst, st_s, st_w, st_panel, n_in, pt_s, pt_xi, pt_m, pt_panel = model_arrays(params)
    head = np.array([dt_s, max_pitch_rad, min_speed_mps, max_speed_mps])
    model = np.concatenate((cst, head, st_s, st_w, pt_s, pt_xi, pt_m))
    imodel = np.concatenate((np.array([st_s.size, n_in, pt_s.size], dtype=np.int64), st_panel,
                             pt_panel)).astype(np.int64)
    work = np.zeros((W_ROWS, max(K_SIZE, st_s.size, 9)))
    work[W_T0, 0] = math.nan
    return model, imodel, work


@numba.njit(cache=True)
def _unpack(model, imodel):  # noqa: ANN001, ANN202
    n_st, n_in, n_pt = imodel[0], imodel[1], imodel[2]
    o = M_ARRAYS
    return (model[:N_CONST], model[o:o + n_st], model[o + n_st:o + 2 * n_st],
            imodel[3:3 + n_st], n_in, model[o + 2 * n_st:o + 2 * n_st + n_pt],
            model[o + 2 * n_st + n_pt:o + 2 * n_st + 2 * n_pt],
            model[o + 2 * n_st + 2 * n_pt:o + 2 * n_st + 3 * n_pt],
            imodel[3 + n_st:3 + n_st + n_pt])


@numba.njit(cache=True)
def _held_kinematics(j, tau, cst, pt_s, pt_xi, pt_m, pt_panel, kin):  # noqa: ANN001, ANN202
    """``kin`` for joints j = (q, qd, qdd) at a step's start, acceleration held for ``tau``."""
    _joint_kinematics(j[0] + j[3] * tau + 0.5 * j[6] * tau * tau, j[3] + j[6] * tau, j[6],
                      j[1] + j[4] * tau + 0.5 * j[7] * tau * tau, j[4] + j[7] * tau, j[7],
                      j[2] + j[5] * tau + 0.5 * j[8] * tau * tau, j[5] + j[8] * tau, j[8],
                      cst, pt_s, pt_xi, pt_m, pt_panel, kin)


@numba.njit(cache=True)
def _sim_rk4(work, model, imodel):  # noqa: ANN001, ANN202
    """RK4 step of work[W_Y] over the stage kinematics W_KA/KB/KC; (ppos, pnet, reason).

    The state advances only when no guard trips; W_Y0 keeps the state at the step's start.
    """
    cst, st_s, st_w, st_panel, n_in, pt_s, pt_xi, pt_m, pt_panel = _unpack(model, imodel)
    y, y0, yt, acc = work[W_Y], work[W_Y0], work[W_YT], work[W_ACC]
    k1, k2, k3, k4 = work[W_K1], work[W_K2], work[W_K3], work[W_K4]
    kin_a, kin_b, kin_c, fc, fn = work[W_KA], work[W_KB], work[W_KC], work[W_FC], work[W_FN]
    dt = model[M_DT]
    _derivatives(y, kin_a, cst, st_s, st_w, st_panel, n_in, k1, acc, fc, fn)
    ppos, pnet = _joint_power(y, kin_a, cst, st_s, st_panel, pt_s, pt_xi, pt_m, pt_panel, acc,
                              fc, fn)
    _rk4_rest(y, yt, k1, k2, k3, k4, acc, fc, fn, kin_b, kin_c, dt, cst, st_s, st_w, st_panel,
              n_in)
    reason = _guard(yt[0], yt[1], yt[2], yt[3], yt[4], yt[5], model[M_MAX_PITCH],
                    model[M_MIN_SPEED], model[M_MAX_SPEED])
    for m in range(6):
        y0[m] = y[m]
        if reason == REASON_NONE:
            y[m] = yt[m]
    return ppos, pnet, reason


@numba.njit(cache=True)
def _sim_rk4_recorded(work, model, imodel, k, out, energy):  # noqa: ANN001, ANN202
    """``_sim_rk4``, the energy used so far, and row k of ``out`` (if it has one) recorded."""
    ppos, pnet, reason = _sim_rk4(work, model, imodel)
    energy += ppos * model[M_DT]
    if k < out.shape[0]:
        out[k, 0], out[k, 1], out[k, 2] = ppos, pnet, energy
    return ppos, pnet, reason, energy


@numba.njit(cache=True)
def sim_fly_streamed(work, model, imodel, steps0, q, qd, qdd, out, energy):  # noqa: ANN001, ANN202, E501
    """Fly the rows of q, qd, qdd (n, 3: values at each step's start) from step ``steps0``.

    Stops after a guard trips. Returns (steps advanced, positive and net power of the last step
    tried, its guard reason, energy used); row k of ``out`` (if it has one) gets step k's
    (positive power, net power, energy used).
    """
    cst, st_s, st_w, st_panel, n_in, pt_s, pt_xi, pt_m, pt_panel = _unpack(model, imodel)
    dt = model[M_DT]
    j = work[W_J]
    ppos = pnet = 0.0
    reason = REASON_NONE
    done = 0
    for k in range(q.shape[0]):
        t0 = (steps0 + k) * dt
        for m in range(3):
            j[m], j[3 + m], j[6 + m] = q[k, m], qd[k, m], qdd[k, m]
        work[W_T0, 0] = t0
        _held_kinematics(j, t0 - t0, cst, pt_s, pt_xi, pt_m, pt_panel, work[W_KA])
        _held_kinematics(j, (t0 + 0.5 * dt) - t0, cst, pt_s, pt_xi, pt_m, pt_panel, work[W_KB])
        _held_kinematics(j, (t0 + dt) - t0, cst, pt_s, pt_xi, pt_m, pt_panel, work[W_KC])
        ppos, pnet, reason, energy = _sim_rk4_recorded(work, model, imodel, k, out, energy)
        if reason != REASON_NONE:
            break
        done += 1
    return done, ppos, pnet, reason, energy


@numba.njit(cache=True)
def sim_fly_staged(work, model, imodel, steps0, q, qd, qdd, out, energy):  # noqa: ANN001, ANN202, E501
    """Fly (rows - 1) // 2 steps of joints sampled at RK4's stage times; as ``sim_fly_streamed``.

    Rows 2k, 2k + 1 and 2k + 2 of q, qd, qdd ((2n + 1, 3)) are the joints at the start, the
    middle and the end of step k, so each stage sees the commanded motion itself (no
    acceleration held over the step).
    """
    cst, st_s, st_w, st_panel, n_in, pt_s, pt_xi, pt_m, pt_panel = _unpack(model, imodel)
    dt = model[M_DT]
    j = work[W_J]
    ppos = pnet = 0.0
    reason = REASON_NONE
    done = 0
    for k in range((q.shape[0] - 1) // 2):
        for m in range(3):
            j[m], j[3 + m], j[6 + m] = q[2 * k, m], qd[2 * k, m], qdd[2 * k, m]
        work[W_T0, 0] = (steps0 + k) * dt
        for stage in range(3):
            r = 2 * k + stage
            _joint_kinematics(q[r, 0], qd[r, 0], qdd[r, 0], q[r, 1], qd[r, 1], qdd[r, 1],
                              q[r, 2], qd[r, 2], qdd[r, 2], cst, pt_s, pt_xi, pt_m, pt_panel,
                              work[W_KA + stage])
        ppos, pnet, reason, energy = _sim_rk4_recorded(work, model, imodel, k, out, energy)
        if reason != REASON_NONE:
            break
        done += 1
    return done, ppos, pnet, reason, energy


@numba.njit(cache=True)
def sim_fly_gait(work, model, imodel, steps0, genes, n, out, energy):  # noqa: ANN001, ANN202
    """Fly ``n`` steps of the gait ``genes`` from step ``steps0``; as ``sim_fly_streamed``."""
    cst, st_s, st_w, st_panel, n_in, pt_s, pt_xi, pt_m, pt_panel = _unpack(model, imodel)
    dt = model[M_DT]
    j = work[W_J]
    two_pi = 2.0 * math.pi
    w = two_pi / genes[1]
    ppos = pnet = 0.0
    reason = REASON_NONE
    done = 0
    for k in range(n):
        t0 = (steps0 + k) * dt
        for m in range(3):  # joints at the step's start (for the snapshot), as joint_angles
            arg = w * t0 + (0.0 if m == 0 else two_pi * genes[1 + 3 * m])
            amp = genes[0] if m == 0 else genes[3 * m]
            q, qd, qdd = sinusoid(amp, w, math.sin(arg), math.cos(arg))
            j[m] = (0.0 if m == 0 else genes[3 * m - 1]) + q
            j[3 + m], j[6 + m] = qd, qdd
        work[W_T0, 0] = t0
        _kinematics(genes, t0, cst, pt_s, pt_xi, pt_m, pt_panel, work[W_KA])
        _kinematics(genes, t0 + 0.5 * dt, cst, pt_s, pt_xi, pt_m, pt_panel, work[W_KB])
        _kinematics(genes, t0 + dt, cst, pt_s, pt_xi, pt_m, pt_panel, work[W_KC])
        ppos, pnet, reason, energy = _sim_rk4_recorded(work, model, imodel, k, out, energy)
        if reason != REASON_NONE:
            break
        done += 1
    return done, ppos, pnet, reason, energy
