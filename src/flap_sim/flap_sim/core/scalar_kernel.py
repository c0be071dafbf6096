"""Scalar batch kernel: the reference model compiled with numba, one individual per thread.

``fly_batch_scalar`` flies each gait with the physics of ``scalar_physics.py`` (the reference
model reorganised for speed), all work buffers allocated once per individual, and records the
protocol's sums and, when asked, a trajectory. ``batch.py`` runs it when a trajectory is
recorded. The helpers are also importable from here under their old names.
"""

from __future__ import annotations

import math

import numba
import numpy as np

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
    RAW_TRIP_STEP,
    RAW_WS_REACHED,
    RAW_X0,
    RAW_X_LAST,
    RAW_X_WS,
    RAW_Z0,
    RAW_Z_LAST,
    RAW_Z_WS,
    REASON_NONE,
)
from flap_sim.core.kernel_layout import K_SIZE
from flap_sim.core.kernel_physics import sinusoid
from flap_sim.core.scalar_physics import (
    _derivatives,
    _guard,
    _joint_kinematics,
    _joint_power,
    _kinematics,
    _rk4_rest,
)

#: ``step_kernel.py`` and ``lanes.py`` import the helpers from here.
__all__ = ['_derivatives', '_guard', '_joint_kinematics', '_joint_power', '_kinematics',
           '_rk4_rest', 'fly_batch_scalar']


@numba.njit(cache=True, parallel=True, nogil=True)
def fly_batch_scalar(genes, theta0_rad, speed0_mps, n_steps, window_start_step, dt_s, guards,  # noqa: ANN001, ANN202, E501
                     constants, strip_span_m, strip_width_m, strip_panel, n_inner_strips,
                     point_span_m, point_offset_m, point_mass_kg, point_panel, active, raw, traj,
                     record_every):
    """Fly ``genes`` (N, 8) one individual per thread; rows of ``raw`` receive the records.

    Arguments after ``guards`` are ``kernel_layout.model_arrays``; ``active`` marks the rows to
    fly; ``traj`` (N, rows, N_TRAJ) receives every ``record_every``-th step (0: none).
    """
    theta0, speed0, n_steps_arr, k_ws_arr, dt = (theta0_rad, speed0_mps, n_steps,
                                                 window_start_step, dt_s)
    cst, st_s, st_w, st_panel, n_in = (constants, strip_span_m, strip_width_m, strip_panel,
                                       n_inner_strips)
    pt_s, pt_xi, pt_m, pt_panel = point_span_m, point_offset_m, point_mass_kg, point_panel
    n = genes.shape[0]
    for ind in numba.prange(n):
        if not active[ind]:
            continue
        gi = genes[ind]
        n_steps, k_ws = n_steps_arr[ind], k_ws_arr[ind]
        r = raw[ind]
        kin_a = np.empty(K_SIZE)
        kin_b = np.empty(K_SIZE)
        kin_c = np.empty(K_SIZE)
        y = np.zeros(6)
        yt = np.empty(6)
        k1 = np.empty(6)
        k2 = np.empty(6)
        k3 = np.empty(6)
        k4 = np.empty(6)
        acc = np.empty(3)
        fc = np.empty(st_s.size)
        fn = np.empty(st_s.size)
        y[2], y[3] = theta0, speed0
        r[RAW_TRIP_STEP] = -1.0
        r[RAW_K_WS], r[RAW_N_STEPS] = k_ws, n_steps
        r[RAW_X0], r[RAW_Z0], r[RAW_X_LAST], r[RAW_Z_LAST] = 0.0, 0.0, 0.0, 0.0
        if k_ws == 0:
            r[RAW_X_WS], r[RAW_Z_WS], r[RAW_WS_REACHED] = 0.0, 0.0, 1.0
        _kinematics(gi, 0.0, cst, pt_s, pt_xi, pt_m, pt_panel, kin_a)
        half = 0.5 * dt
        for k in range(n_steps):
            t = k * dt
            _kinematics(gi, t + half, cst, pt_s, pt_xi, pt_m, pt_panel, kin_b)
            _kinematics(gi, t + dt, cst, pt_s, pt_xi, pt_m, pt_panel, kin_c)
            airspeed, alpha = _derivatives(y, kin_a, cst, st_s, st_w, st_panel, n_in, k1, acc,
                                           fc, fn)
            ppos, pnet = _joint_power(y, kin_a, cst, st_s, st_panel, pt_s, pt_xi, pt_m,
                                      pt_panel, acc, fc, fn)
            if record_every > 0 and k % record_every == 0 and k // record_every < traj.shape[1]:
                row = traj[ind, k // record_every]
                row[0], row[1], row[2], row[3] = t, y[0], y[1], y[2]
                row[4], row[5] = airspeed, alpha
                w_g = 2.0 * math.pi / gi[1]
                row[6] = sinusoid(gi[0], w_g, math.sin(w_g * t), 1.0)[0]
                for jj in range(2):
                    arg_j = w_g * t + 2.0 * math.pi * gi[4 + 3 * jj]
                    row[7 + jj] = gi[2 + 3 * jj] + sinusoid(gi[3 + 3 * jj], w_g, math.sin(arg_j),
                                                            1.0)[0]
                row[9], row[10] = ppos, pnet
            _rk4_rest(y, yt, k1, k2, k3, k4, acc, fc, fn, kin_b, kin_c, dt, cst, st_s, st_w,
                      st_panel, n_in)
            if k >= k_ws:
                r[RAW_PPOS_WINDOW] += ppos
                r[RAW_PNET_WINDOW] += pnet
                r[RAW_N_WINDOW] += 1.0
            r[RAW_PPOS_ALL] += ppos
            r[RAW_PNET_ALL] += pnet
            r[RAW_N_ALL] += 1.0
            reason = _guard(yt[0], yt[1], yt[2], yt[3], yt[4], yt[5], guards[0], guards[1],
                            guards[2])
            if reason != REASON_NONE:
                r[RAW_TRIP_STEP], r[RAW_REASON] = k + 1, reason
                break
            for m in range(6):
                y[m] = yt[m]
            r[RAW_LAST_STEP], r[RAW_X_LAST], r[RAW_Z_LAST] = k + 1, y[0], y[1]
            r[RAW_DEV_ALL] = max(r[RAW_DEV_ALL], abs(y[1] - r[RAW_Z0]))
            if k + 1 == k_ws:
                r[RAW_X_WS], r[RAW_Z_WS], r[RAW_WS_REACHED] = y[0], y[1], 1.0
            if k + 1 >= k_ws:
                r[RAW_DEV_WINDOW] = max(r[RAW_DEV_WINDOW], abs(y[1] - r[RAW_Z_WS]))
            kin_a, kin_c = kin_c, kin_a
