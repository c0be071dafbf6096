"""The physics of the scalar kernels: one flight's kinematics, derivatives, power and RK4 step.

Same physics as ``dynamics.py`` (see there for frames and conventions), reorganised for speed:
everything that depends only on the joints (panel frames, mass sums, strip geometry) is computed
once per distinct stage time (t, t + dt/2, t + dt; the end of one step is the start of the next),
strip quantities are linear in span within a panel so only two coefficients per panel are kept,
twist trigonometry is done once per panel, the mirrored wing is never computed (symmetry), the
3x3 system is solved by elimination, and joint torques are computed only at the first RK4 stage
(where power is sampled).

It uses libm's atan2/exp/sin/cos exactly as the reference does. The batch kernel
(``scalar_kernel.fly_batch_scalar``) and the step-by-step simulator's kernel (``step_kernel.py``)
run these functions; the layout-free pieces (all of a stage's derivative but how atan2,
exp, sin and cos are evaluated) are in ``kernel_physics.py`` and the buffer layouts in
``kernel_layout.py``, both shared with the population-lane kernel (``lanes.py``). The mass sums
of ``_joint_kinematics`` and the torques of ``_joint_power`` are this kernel's own: it sums them
point by point, as the reference does, where the lane kernel uses each panel's mass moments
(the same quantities, other bits).
"""

from __future__ import annotations

import math

import numba

from flap_sim.core.aero import section_coefficients
from flap_sim.core.evaluation import guard_reason
from flap_sim.core.kernel_layout import (
    C_A,
    C_A0,
    C_AT,
    C_CD0,
    C_CDA,
    C_CDT,
    C_CHORD,
    C_DW,
    C_G,
    C_IB,
    C_IT,
    C_KI,
    C_KIT,
    C_LT,
    C_M,
    C_MB,
    C_RHO,
    C_SCALE,
    C_ST,
    C_STALL,
    C_SW,
    C_XBC,
    C_XQC,
    K_ESY,
    K_ESZ,
    K_INERTIA,
    K_PCROSS,
    K_PDOT,
    K_QD0,
    K_S1X,
    K_S1Z,
    K_S2X,
    K_S2Z,
    K_S3X,
    K_S3Z,
    P_CAX,
    P_CAY,
    P_CAZ,
    P_CDX,
    P_CDZ,
    P_CX,
    P_CY,
    P_CZ,
    P_ESAX,
    P_ESAY,
    P_ESAZ,
    P_ESDX,
    P_ESDZ,
    P_NX,
    P_QD,
    P_SIZE,
)
from flap_sim.core.kernel_physics import (
    applied_loads,
    body_accelerations,
    body_to_world,
    cross,
    fuselage_and_downwash,
    gravity_loads,
    panel_air,
    panel_frame,
    panel_load,
    sinusoid,
    store_panel,
    strip_air,
    strip_force,
    strip_sums,
    tail_air,
    tail_force,
    world_to_body,
)

_coefficients = numba.njit(cache=True, inline='always')(section_coefficients)
_guard = numba.njit(cache=True, inline='always')(guard_reason)

@numba.njit(cache=True)
def _kinematics(genes, t, cst, pt_s, pt_xi, pt_m, pt_panel, kin):  # noqa: ANN001, ANN202
    """Fill ``kin`` with every joint-only quantity of the sinusoidal gait ``genes`` at ``t``."""
    two_pi = 2.0 * math.pi
    w = two_pi / genes[1]
    arg = w * t
    phi, phid, phidd = sinusoid(genes[0], w, math.sin(arg), math.cos(arg))
    arg_i = w * t + two_pi * genes[4]
    arg_e = w * t + two_pi * genes[7]
    q_i, qd_i, qdd_i = sinusoid(genes[3], w, math.sin(arg_i), math.cos(arg_i))
    q_e, qd_e, qdd_e = sinusoid(genes[6], w, math.sin(arg_e), math.cos(arg_e))
    _joint_kinematics(phi, phid, phidd, genes[2] + q_i, qd_i, qdd_i, genes[5] + q_e, qd_e,
                      qdd_e, cst, pt_s, pt_xi, pt_m, pt_panel, kin)


@numba.njit(cache=True)
def _joint_kinematics(phi, phid, phidd, tw_i, twd_i, twdd_i, tw_e, twd_e, twdd_e,  # noqa: ANN001, ANN202, E501
                      cst, pt_s, pt_xi, pt_m, pt_panel, kin):
    """Fill ``kin`` with every joint-only quantity of the joints (DI, TWi, TWe) q, qd, qdd."""
    cp, sp = math.cos(phi), math.sin(phi)
    esz = sp
    kin[K_ESY], kin[K_ESZ] = cp, sp
    kin[K_QD0] = phid
    x_qc = cst[C_XQC]
    half_c = 0.5 * cst[C_CHORD]
    for k in range(2):
        tw, twd, twdd = (tw_i, twd_i, twdd_i) if k == 0 else (tw_e, twd_e, twdd_e)
        store_panel(kin, k * P_SIZE, 1, panel_frame(math.sin(tw), math.cos(tw), twd, twdd, sp,
                                                    cp, phid, phidd, x_qc, half_c))
    s1x = cst[C_MB] * cst[C_XBC]
    s1z = s2x = s2z = s3x = s3z = pdot = pcross = 0.0
    inertia = 0.0
    for i in range(pt_s.size):
        b = pt_panel[i] * P_SIZE
        s, xi, m = pt_s[i], pt_xi[i], pt_m[i]
        px = x_qc - xi * kin[b + P_CX]
        pz = s * esz - xi * kin[b + P_CZ]
        vx = s * kin[b + P_ESDX] - xi * kin[b + P_CDX]
        vz = s * kin[b + P_ESDZ] - xi * kin[b + P_CDZ]
        ax = s * kin[b + P_ESAX] - xi * kin[b + P_CAX]
        az = s * kin[b + P_ESAZ] - xi * kin[b + P_CAZ]
        s1x += 2.0 * m * px
        s1z += 2.0 * m * pz
        s2x += 2.0 * m * vx
        s2z += 2.0 * m * vz
        s3x += 2.0 * m * ax
        s3z += 2.0 * m * az
        pdot += 2.0 * m * (px * vx + pz * vz)
        pcross += 2.0 * m * (px * az - pz * ax)
        inertia += 2.0 * m * (px * px + pz * pz)
    kin[K_S1X], kin[K_S1Z], kin[K_S2X], kin[K_S2Z] = s1x, s1z, s2x, s2z
    kin[K_S3X], kin[K_S3Z], kin[K_PDOT], kin[K_PCROSS] = s3x, s3z, pdot, pcross
    kin[K_INERTIA] = cst[C_IB] + inertia


@numba.njit(cache=True)
def _derivatives(y, kin, cst, st_s, st_w, st_panel, n_in, dy, acc, fc, fn):  # noqa: ANN001, ANN202
    """State derivative into ``dy``; body accelerations into ``acc``; strip forces into fc, fn.

    The physics is ``kernel_physics``'s, in its order; here only libm's functions, the strip's
    unit vector by division and the branches where an air speed is zero.
    """
    rho = cst[C_RHO]
    theta, vxw, vzw, thd = y[2], y[3], y[4], y[5]
    cth, sth = math.cos(theta), math.sin(theta)
    u, w = world_to_body(cth, sth, vxw, vzw)
    half_rho_c = 0.5 * rho * cst[C_CHORD]
    fwx = fwz = mw = 0.0
    for k in range(2):
        a_c, b_c, a_n, b_n = panel_air(kin, k * P_SIZE, 1, u, w, thd)
        sum_c = sum_n = sum_sc = sum_sn = 0.0
        j0 = 0 if k == 0 else n_in
        j1 = n_in if k == 0 else st_s.size
        for j in range(j0, j1):
            s = st_s[j]
            wc, wn, vv = strip_air(a_c, b_c, a_n, b_n, s)
            f_c = f_n = 0.0
            if vv > 0.0:
                alpha = math.atan2(wn, -wc)
                cl, cd = _coefficients(alpha, wn / vv, -wc / vv, cst[C_A], cst[C_A0],
                                       cst[C_CD0], cst[C_KI], cst[C_STALL], cst[C_SCALE])
                f_c, f_n = strip_force(cl, cd, wc, wn, half_rho_c * st_w[j] * vv)
            fc[j] = f_c
            fn[j] = f_n
            sum_c, sum_n, sum_sc, sum_sn = strip_sums(sum_c, sum_n, sum_sc, sum_sn, s, f_c, f_n)
        fx, fz, my = panel_load(kin, k * P_SIZE, 1, sum_c, sum_n, sum_sc, sum_sn)
        fwx += fx
        fwz += fz
        mw += my
    speed, ffx, ffz, eps = fuselage_and_downwash(u, w, fwx, fwz, rho, cst[C_CDA], cst[C_SW],
                                                 cst[C_DW])
    lt = cst[C_LT]
    cit, sit = math.cos(cst[C_IT]), math.sin(cst[C_IT])
    wct, wnt, vt = tail_air(u, w, thd, lt, cit, sit)
    ftx = ftz = 0.0
    if vt > 0.0:
        alpha_t = math.atan2(wnt, -wct) - eps
        cl_t, cd_t = _coefficients(alpha_t, math.sin(alpha_t), math.cos(alpha_t), cst[C_AT],
                                   0.0, cst[C_CDT], cst[C_KIT], cst[C_STALL], cst[C_SCALE])
        ftx, ftz = tail_force(cl_t, cd_t, wct, wnt, 0.5 * rho * cst[C_ST] * vt, cit, sit)
    m_tot = cst[C_M]
    s1x, s1z = kin[K_S1X], kin[K_S1Z]
    mgx, mgz, m_g = gravity_loads(cst[C_G], m_tot, cth, sth, s1x, s1z)
    fx, fz, m_o = applied_loads(fwx + ffx, fwz + ffz, mw, ftx, ftz, lt, mgx, mgz, m_g)
    ax_b, az_b, thdd = body_accelerations(fx, fz, m_o, thd, s1x, s1z, kin[K_S2X], kin[K_S2Z],
                                          kin[K_S3X], kin[K_S3Z], kin[K_PDOT], kin[K_PCROSS],
                                          kin[K_INERTIA], m_tot)
    dy[0], dy[1], dy[2] = vxw, vzw, thd
    dy[3], dy[4] = body_to_world(cth, sth, ax_b, az_b)
    dy[5] = thdd
    acc[0], acc[1], acc[2] = ax_b, az_b, thdd
    return speed, math.atan2(-w, u)


@numba.njit(cache=True)
def _joint_power(y, kin, cst, st_s, st_panel, pt_s, pt_xi, pt_m, pt_panel, acc, fc, fn):  # noqa: ANN001, ANN202, E501
    """(positive, net) joint power of both wings at the state of the last ``_derivatives``."""
    theta, thd = y[2], y[5]
    g = cst[C_G]
    gx, gz = -g * math.sin(theta), -g * math.cos(theta)
    ax_b, az_b, thdd = acc[0], acc[1], acc[2]
    esy, esz = kin[K_ESY], kin[K_ESZ]
    x_qc = cst[C_XQC]
    tau_di = 0.0
    tx0 = ty0 = tz0 = tx1 = ty1 = tz1 = 0.0  # mass-point torque about r0, per panel
    for i in range(pt_s.size):
        b = pt_panel[i] * P_SIZE
        s, xi, m = pt_s[i], pt_xi[i], pt_m[i]
        dx = -xi * kin[b + P_CX]
        dy_ = s * esy - xi * kin[b + P_CY]
        dz = s * esz - xi * kin[b + P_CZ]
        px, pz = x_qc + dx, dz
        vx = s * kin[b + P_ESDX] - xi * kin[b + P_CDX]
        vz = s * kin[b + P_ESDZ] - xi * kin[b + P_CDZ]
        ax = ax_b - thdd * pz - thd * thd * px - 2.0 * thd * vz + s * kin[b + P_ESAX] \
            - xi * kin[b + P_CAX]
        ay = s * kin[b + P_ESAY] - xi * kin[b + P_CAY]
        az = az_b + thdd * px - thd * thd * pz + 2.0 * thd * vx + s * kin[b + P_ESAZ] \
            - xi * kin[b + P_CAZ]
        fx, fy, fz = m * (ax - gx), m * ay, m * (az - gz)
        cx_, cy_, cz_ = cross(dx, dy_, dz, fx, fy, fz)
        if pt_panel[i] == 0:
            tx0 += cx_
            ty0 += cy_
            tz0 += cz_
        else:
            tx1 += cx_
            ty1 += cy_
            tz1 += cz_
    tau_di = tx0 + tx1
    for j in range(st_s.size):  # aero: arm s e_s, force fc c_hat + fn n_hat -> s (fn c - fc n)
        b = st_panel[j] * P_SIZE
        s = st_s[j]
        tau_di -= s * (fn[j] * kin[b + P_CX] - fc[j] * kin[b + P_NX])
    tau_i = -(esy * ty0 + esz * tz0)
    tau_e = -(esy * ty1 + esz * tz1)
    p0 = tau_di * kin[K_QD0]
    p1 = tau_i * kin[P_QD]
    p2 = tau_e * kin[P_SIZE + P_QD]
    pos = 2.0 * (max(p0, 0.0) + max(p1, 0.0) + max(p2, 0.0))
    return pos, 2.0 * (p0 + p1 + p2)


@numba.njit(cache=True, inline='always')
def _rk4_rest(y, yt, k1, k2, k3, k4, acc, fc, fn, kin_b, kin_c, dt, cst, st_s, st_w, st_panel,  # noqa: ANN001, ANN202, E501
              n_in):
    """RK4 stages 2-4 from the slope ``k1`` at ``y``; the new state into ``yt``.

    Stages 2 and 3 use the kinematics ``kin_b`` (t + dt/2), stage 4 ``kin_c`` (t + dt); the
    step kernel (``_sim_rk4``) and the batch kernel (``fly_batch_scalar``) share it.
    """
    half = 0.5 * dt
    sixth = dt / 6.0
    for m in range(6):
        yt[m] = y[m] + half * k1[m]
    _derivatives(yt, kin_b, cst, st_s, st_w, st_panel, n_in, k2, acc, fc, fn)
    for m in range(6):
        yt[m] = y[m] + half * k2[m]
    _derivatives(yt, kin_b, cst, st_s, st_w, st_panel, n_in, k3, acc, fc, fn)
    for m in range(6):
        yt[m] = y[m] + dt * k3[m]
    _derivatives(yt, kin_c, cst, st_s, st_w, st_panel, n_in, k4, acc, fc, fn)
    for m in range(6):
        yt[m] = y[m] + sixth * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m])
