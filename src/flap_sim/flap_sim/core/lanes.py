"""Population-lane batch kernel: LANES individuals advanced together so the math runs in SIMD.

The physics and the order of operations are those of ``scalar_kernel.py`` (and so of the
reference ``dynamics.py``); only the data layout differs, and the arithmetic that does not
depend on it (gait sinusoid, panel frame, the air at a panel and at a strip, strip forces and
their sums, panel, fuselage, tail and gravity loads, the 3x3 solve) is the same inline
functions of ``kernel_physics.py``. The kinematics' mass sums and the joint torques are the
exception: the lanes take them from each panel's mass moments (``_moments``), the scalar
kernel point by point. One ``_panel_strips`` serves both precisions: the float32 path passes a
cast to float32 and ``vm.atan2_f32``/``exp_f32`` as arguments (numba inlines a function passed
to an inline function, and the loop still vectorizes). Each worker keeps one flat work array
``W`` of ``N_ROWS`` rows x ``LANES`` lanes (lane = individual, innermost and contiguous; every
row offset a compile-time constant) and runs each piece of a stage as a loop over the lanes,
which LLVM vectorizes. An RK4 step is a loop over its four stages around one inlined copy of
``_derivs`` and one of ``_kin`` (numba's inlining, mostly copying IR, was most of the compile: a
cold warm-up took 106-124 s with four copies of each, 49-58 s so, host E), every stage reading
the same rows: its state from R_YT (the first stage's copied there), its kinematics from R_K
(recomputed in place for t + dt/2 and for t + dt, which is then the next step's start), its
derivative into R_KD, added to the stages' weighted sum R_KS in the order of the RK4 formula, so
the bits are those of four copies. A stage-dependent row (the kinematics' R_KB/R_KC of one
variant) cost 20-25 % of the speed (probably LLVM's alias checks on rows it cannot tell apart;
not profiled). libm's atan2/exp/sin/cos would stop the vectorizing, so ``vecmath`` replaces them
(about one ulp from libm: batch and reference still agree to ~1e-12, far inside the 1e-9 gate).
Lanes have their own step counter: a lane whose individual finishes (guard trip or end of the
protocol) is refilled at once from a queue the workers share, so early failures cost nothing
extra.
The lanes of all workers are shared round robin (``SLICE_STEPS``): while individuals wait, a lane
parks its individual after a slice of steps (its genes, state and kinematics, ``_park``) at the
queue's tail and takes the one at its head. A step of a worker costs the same however few of its
lanes are busy, so first come, first flown left a batch's tail to few lanes of one worker (96
gaits of which 42 fly the whole protocol fill two workers' 32 lanes twice, one worker's 16 three
times: 1.5x on two threads); shared, every individual advances at the same pace and the long
flights end together.
Every lane computes exactly what it would compute alone, and a parked individual resumes with
the very values it left, so results do not depend on the lane, the slice, the worker or the
thread count.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from flap_sim.core import vecmath as vm
from flap_sim.core.aero import blended_polar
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
    RAW_X_LAST,
    RAW_X_WS,
    RAW_Z0,
    RAW_Z_LAST,
    RAW_Z_WS,
    REASON_NONE,
)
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
    K_SIZE,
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
from flap_sim.core.scalar_kernel import _guard
from flap_sim.core.vecmath import fetch_add

#: Individuals per worker advanced together (a multiple of the widest SIMD vector).
LANES = 16
L = LANES

# rows of the work array
R_G = 0  # 8 genes
R_Y = 8  # state (6)
R_YT = 14  # stage state (6)
R_KD, R_KS = 20, 26  # a stage's derivative, the weighted sum of the stages' (6 each)
R_ACC = 44  # body accelerations of the last stage (3)
R_T = 47  # time at which _kin evaluates
R_U, R_W, R_CTH, R_STH = 48, 49, 50, 51
R_PAN = 52  # per panel: a_c, b_c, a_n, b_n (8)
R_SUM = 60  # per panel: sum f_c, f_n, s f_c, s f_n (8)
R_PPOS, R_PNET, R_TDI = 68, 69, 70
R_TQ = 71  # per panel mass-point torque about r0 (6)
R_K = 80  # kinematics at the time of the RK4 stage (t, t + dt/2, t + dt)
R_KN = R_K + K_SIZE  # a scratch set for refills
R_F = R_KN + K_SIZE  # stage scratch: f_x, f_z, m_y, wing C_L, m g_x, m g_z, m_y(g) (7)
N_ROWS = R_F + 7
# what a step carries to the next: genes and state (rows R_G..R_Y + 6) and the kinematics at the
# lane's time (R_K); every other row is rewritten before it is read
N_PARK = R_Y + 6 + K_SIZE

#: Steps a lane flies an individual before it lets a waiting one in (1 s of flight at 5 ms).
SLICE_STEPS = 200

# the shared queue's control words (int64): ticket lock, head, tail, individuals waiting
Q_TICKET, Q_SERVING, Q_HEAD, Q_TAIL, Q_WAITING = 0, 1, 2, 3, 4
Q_SIZE = 5


@numba.njit(cache=True, inline='always', error_model='numpy')
def _coefficients(alpha, sin_alpha, cos_alpha, a, a0, cd0, ki, stall, inv_scale, one, exp):  # noqa: ANN001, ANN202, E501
    """``aero.section_coefficients`` with 1 / scale and a vectorizable ``exp``: ``vm.exp``
    with ``one`` = 1.0, or ``vm.exp_f32`` with a float32 one and float32 arguments."""
    sigma = one / (one + exp(-(abs(alpha) - stall) * inv_scale))
    return blended_polar(alpha, sin_alpha, cos_alpha, a, a0, cd0, ki, sigma)


@numba.njit(cache=True, inline='always', error_model='numpy')
def _panel_kin(W, kb, k, ln, w, t, sp, cp, phid, phidd, x_qc, half_c, mom):  # noqa: ANN001, ANN202, E501
    b = (kb + k * P_SIZE) * L + ln
    g_r, g_a, g_p = W[(R_G + 2 + 3 * k) * L + ln], W[(R_G + 3 + 3 * k) * L + ln], \
        W[(R_G + 4 + 3 * k) * L + ln]
    arg_k = w * t + 2.0 * math.pi * g_p
    s_k, c_k = vm.sin_cos(arg_k)
    q_k, twd, twdd = sinusoid(g_a, w, s_k, c_k)
    st, ct = vm.sin_cos(g_r + q_k)
    f = panel_frame(st, ct, twd, twdd, sp, cp, phid, phidd, x_qc, half_c)
    store_panel(W, b, L, f)
    esz = sp
    cx, cz, edx, edz, cdx, cdz = f[P_CX], f[P_CZ], f[P_ESDX], f[P_ESDZ], f[P_CDX], f[P_CDZ]
    eax, eaz, cax, caz = f[P_ESAX], f[P_ESAZ], f[P_CAX], f[P_CAZ]
    o = k * N_MOM
    m0, ms, mx = mom[o], mom[o + 1], mom[o + 2]
    mss, msx, mxx = mom[o + 3], mom[o + 4], mom[o + 5]
    s1x = m0 * x_qc - mx * cx
    s1z = ms * esz - mx * cz
    s2x = ms * edx - mx * cdx
    s2z = ms * edz - mx * cdz
    s3x = ms * eax - mx * cax
    s3z = ms * eaz - mx * caz
    pdot = (x_qc * s2x - cx * (msx * edx - mxx * cdx) + esz * (mss * edz - msx * cdz)
            - cz * (msx * edz - mxx * cdz))
    pcross = (x_qc * s3z - cx * (msx * eaz - mxx * caz) - esz * (mss * eax - msx * cax)
              + cz * (msx * eax - mxx * cax))
    inertia = (x_qc * (x_qc * m0 - 2.0 * cx * mx) + cx * cx * mxx
               + esz * (esz * mss - 2.0 * cz * msx) + cz * cz * mxx)
    return s1x, s1z, s2x, s2z, s3x, s3z, pdot, pcross, inertia


N_MOM = 6  # per panel: sum over its points of 2 m times 1, s, xi, s^2, s xi, xi^2


@numba.njit(cache=True, error_model='numpy')
def _moments(pt_s, pt_xi, pt_m, pt_panel):  # noqa: ANN001, ANN202
    """Mass moments of each panel's points (both wings: factor 2), ``N_MOM`` per panel.

    Every point's position, velocity and acceleration is linear in its (s, xi), so the mass
    sums of ``_kin`` and the point torques of ``_joint_power`` reduce to these moments.
    """
    mom = np.zeros(2 * N_MOM)
    for i in range(pt_s.size):
        o = pt_panel[i] * N_MOM
        s, xi, m2 = pt_s[i], pt_xi[i], 2.0 * pt_m[i]
        mom[o] += m2
        mom[o + 1] += m2 * s
        mom[o + 2] += m2 * xi
        mom[o + 3] += m2 * s * s
        mom[o + 4] += m2 * s * xi
        mom[o + 5] += m2 * xi * xi
    return mom


@numba.njit(cache=True, inline='always', error_model='numpy')
def _kin(W, kb, cst, mom):  # noqa: ANN001, ANN202
    """Joint-only quantities of every lane at the lane's time ``W[R_T]`` into rows kb..."""
    two_pi = 2.0 * math.pi
    x_qc = cst[C_XQC]
    half_c = 0.5 * cst[C_CHORD]
    s1x_b, i_b = cst[C_MB] * cst[C_XBC], cst[C_IB]
    for ln in range(L):
        t = W[R_T * L + ln]
        a_di = W[R_G * L + ln]
        w = two_pi / W[(R_G + 1) * L + ln]
        arg = w * t
        s_arg, c_arg = vm.sin_cos(arg)
        phi, phid, phidd = sinusoid(a_di, w, s_arg, c_arg)
        sp, cp = vm.sin_cos(phi)
        W[(kb + K_ESY) * L + ln], W[(kb + K_ESZ) * L + ln] = cp, sp
        W[(kb + K_QD0) * L + ln] = phid
        a1x, a1z, a2x, a2z, a3x, a3z, apd, apc, ain = _panel_kin(
            W, kb, 0, ln, w, t, sp, cp, phid, phidd, x_qc, half_c, mom)
        b1x, b1z, b2x, b2z, b3x, b3z, bpd, bpc, bin_ = _panel_kin(
            W, kb, 1, ln, w, t, sp, cp, phid, phidd, x_qc, half_c, mom)
        W[(kb + K_S1X) * L + ln] = s1x_b + a1x + b1x
        W[(kb + K_S1Z) * L + ln] = a1z + b1z
        W[(kb + K_S2X) * L + ln] = a2x + b2x
        W[(kb + K_S2Z) * L + ln] = a2z + b2z
        W[(kb + K_S3X) * L + ln] = a3x + b3x
        W[(kb + K_S3Z) * L + ln] = a3z + b3z
        W[(kb + K_PDOT) * L + ln] = apd + bpd
        W[(kb + K_PCROSS) * L + ln] = apc + bpc
        W[(kb + K_INERTIA) * L + ln] = i_b + (ain + bin_)


@numba.njit(cache=True, inline='always', error_model='numpy')
def _panel_air(W, kb, k, ln, u, w, thd):  # noqa: ANN001, ANN202
    """Air velocity coefficients (a + s b) of panel ``k`` in lane ``ln`` into its R_PAN rows
    (``_strips_f32``/``_f64`` then write the panel's force sums whole)."""
    rp = (R_PAN + 4 * k) * L + ln
    W[rp], W[rp + L], W[rp + 2 * L], W[rp + 3 * L] = panel_air(
        W, (kb + k * P_SIZE) * L + ln, L, u, w, thd)


@numba.njit(cache=True, inline='always', error_model='numpy')
def _as_float32(x):  # noqa: ANN001, ANN202
    """``x`` as a float32: the cast of the strips' float32 path."""
    return np.float32(x)


@numba.njit(cache=True, inline='always', error_model='numpy')
def _as_float64(x):  # noqa: ANN001, ANN202
    """``x`` unchanged (a float64): the cast of the strips' float64 path."""
    return x


#: The float32 strips' fast-math flag: LLVM may fuse a multiply and an add into one FMA (one
#: rounding instead of two). 9 % off the float32 strip loops, which take half of a step; not
#: ``arcp`` (a reciprocal square-root estimate, 10 % more) because the estimate differs
#: between AVX2 and AVX-512, and results would then depend on the host's vector width; FMA
#: rounds the same on every host with FMA (all AVX2 and AVX-512 ones). The float64 path keeps
#: plain IEEE arithmetic, so its agreement with the scalar kernel and the reference stays.
STRIP_F32_FASTMATH = {'contract'}


@numba.njit(cache=True, error_model='numpy', fastmath=STRIP_F32_FASTMATH)
def _strips_f32(W, n_in, half_rho_c, cst, st_s, st_w, S):  # noqa: ANN001, ANN202
    """Strip forces of both panels (strips 0..n_in on the inner one) into the panel sums, the
    per-strip arithmetic in float32 (twice the lanes per SIMD register) in the scratch ``S``
    (8, L); the state stays float64.

    Compiled once and called (not inlined): the kernel holds one copy of each loop, which
    halves its compile time. One function per precision, and ``S`` indexed by rows rather than
    sliced, so that nothing in it is reference counted: numba prunes every incref/decref pair
    here, where a precision branch and row views left 23 atomic counts per call (10 % of a
    step, measured).
    """
    ns = st_s.size
    _panel_strips(W, 0, 0, n_in, half_rho_c, cst, st_s, st_w, S, _as_float32, vm.atan2_f32,
                  vm.exp_f32)
    _panel_strips(W, 1, n_in, ns, half_rho_c, cst, st_s, st_w, S, _as_float32, vm.atan2_f32,
                  vm.exp_f32)


@numba.njit(cache=True, error_model='numpy')
def _strips_f64(W, n_in, half_rho_c, cst, st_s, st_w, D):  # noqa: ANN001, ANN202
    """``_strips_f32`` in float64, in the scratch ``D`` (8, L)."""
    ns = st_s.size
    _panel_strips(W, 0, 0, n_in, half_rho_c, cst, st_s, st_w, D, _as_float64, vm.atan2, vm.exp)
    _panel_strips(W, 1, n_in, ns, half_rho_c, cst, st_s, st_w, D, _as_float64, vm.atan2, vm.exp)


@numba.njit(cache=True, inline='always', error_model='numpy')
def _panel_strips(W, k, j0, j1, half_rho_c, cst, st_s, st_w, block, real, atan2, exp):  # noqa: ANN001, ANN202, E501
    """Force sums of panel ``k`` (strips j0..j1) into its R_SUM rows, in the precision of the
    scratch ``block`` (8, L), of the cast ``real`` and of ``atan2`` and ``exp``: float64 with
    ``_as_float64``, ``vm.atan2``, ``vm.exp``; float32 with ``_as_float32``,
    ``vm.atan2_f32``, ``vm.exp_f32`` (every constant cast, so nothing promotes).

    The panel's air-velocity coefficients are copied into rows 4..7 of ``block`` and its sums
    accumulated, lane by lane, in rows 0..3, then written to W once.
    """
    zero, one = real(0.0), real(1.0)
    a, a0, cd0, ki = real(cst[C_A]), real(cst[C_A0]), real(cst[C_CD0]), real(cst[C_KI])
    stall, inv_scale = real(cst[C_STALL]), real(1.0 / cst[C_SCALE])
    rp = (R_PAN + 4 * k) * L
    for ln in range(L):
        for m in range(4):
            block[4 + m, ln] = W[rp + m * L + ln]
            block[m, ln] = 0
    for j in range(j0, j1):
        s = real(st_s[j])
        hw = real(half_rho_c * st_w[j])
        for ln in range(L):
            wc, wn, vv = strip_air(block[4, ln], block[5, ln], block[6, ln], block[7, ln], s)
            ok = vv > zero
            inv = one / (vv if ok else one)
            alpha = atan2(wn, -wc)
            cl, cd = _coefficients(alpha, wn * inv, -wc * inv, a, a0, cd0, ki, stall, inv_scale,
                                   one, exp)
            f_c, f_n = strip_force(cl, cd, wc, wn, hw * vv)
            f_c = f_c if ok else zero
            f_n = f_n if ok else zero
            block[0, ln], block[1, ln], block[2, ln], block[3, ln] = strip_sums(
                block[0, ln], block[1, ln], block[2, ln], block[3, ln], s, f_c, f_n)
    rs = (R_SUM + 4 * k) * L
    for ln in range(L):
        for m in range(4):
            W[rs + m * L + ln] = block[m, ln]


@numba.njit(cache=True, inline='always', error_model='numpy')
def _panel_load(W, kb, k, ln):  # noqa: ANN001, ANN202
    """(f_x, f_z, m_y) of panel ``k`` of both wings in lane ``ln``."""
    rs = (R_SUM + 4 * k) * L + ln
    return panel_load(W, (kb + k * P_SIZE) * L + ln, L, W[rs], W[rs + L], W[rs + 2 * L],
                      W[rs + 3 * L])


@numba.njit(cache=True, inline='always', error_model='numpy')
def _stage_post(W, ry, kb, rdy, cst, cos_it, sin_it):  # noqa: ANN001, ANN202
    """Wing loads from the panel sums, fuselage, tail, and the 3x3 solve of one stage (the
    tail incidence's cosine and sine given)."""
    rho, g = cst[C_RHO], cst[C_G]
    stall, inv_scale = cst[C_STALL], 1.0 / cst[C_SCALE]
    lt, m_tot = cst[C_LT], cst[C_M]
    for ln in range(L):  # wing and fuselage (each piece of the stage in a loop of its own:
        # one loop holding all of it does not vectorize)
        u, w, cth, sth = W[R_U * L + ln], W[R_W * L + ln], W[R_CTH * L + ln], W[R_STH * L + ln]
        fx0, fz0, m0 = _panel_load(W, kb, 0, ln)
        fx1, fz1, m1 = _panel_load(W, kb, 1, ln)
        fwx = (0.0 + fx0) + fx1  # the scalar kernel's sums from zero, in its order
        fwz = (0.0 + fz0) + fz1
        mw = (0.0 + m0) + m1
        _, ffx, ffz, eps = fuselage_and_downwash(u, w, fwx, fwz, rho, cst[C_CDA], cst[C_SW],
                                                 cst[C_DW])
        mgx, mgz, m_g = gravity_loads(g, m_tot, cth, sth, W[(kb + K_S1X) * L + ln],
                                      W[(kb + K_S1Z) * L + ln])
        W[R_F * L + ln] = fwx + ffx
        W[(R_F + 1) * L + ln] = fwz + ffz
        W[(R_F + 2) * L + ln] = mw
        W[(R_F + 3) * L + ln] = eps
        W[(R_F + 4) * L + ln] = mgx
        W[(R_F + 5) * L + ln] = mgz
        W[(R_F + 6) * L + ln] = m_g
    for ln in range(L):  # tail
        u, w = W[R_U * L + ln], W[R_W * L + ln]
        thd = W[(ry + 5) * L + ln]
        wct, wnt, vt = tail_air(u, w, thd, lt, cos_it, sin_it)
        alpha_t = vm.atan2(wnt, -wct) - W[(R_F + 3) * L + ln]
        s_t, c_t = vm.sin_cos(alpha_t)
        cl_t, cd_t = _coefficients(alpha_t, s_t, c_t, cst[C_AT], 0.0, cst[C_CDT], cst[C_KIT],
                                   stall, inv_scale, 1.0, vm.exp)
        ftx, ftz = tail_force(cl_t, cd_t, wct, wnt, 0.5 * rho * cst[C_ST] * vt, cos_it, sin_it)
        tok = vt > 0.0
        ftx = ftx if tok else 0.0
        ftz = ftz if tok else 0.0
        W[R_F * L + ln], W[(R_F + 1) * L + ln], W[(R_F + 2) * L + ln] = applied_loads(
            W[R_F * L + ln], W[(R_F + 1) * L + ln], W[(R_F + 2) * L + ln], ftx, ftz, lt,
            W[(R_F + 4) * L + ln], W[(R_F + 5) * L + ln], W[(R_F + 6) * L + ln])
    for ln in range(L):  # the 3x3 solve
        cth, sth = W[R_CTH * L + ln], W[R_STH * L + ln]
        thd = W[(ry + 5) * L + ln]
        s1x, s1z = W[(kb + K_S1X) * L + ln], W[(kb + K_S1Z) * L + ln]
        fx, fz, m_o = W[R_F * L + ln], W[(R_F + 1) * L + ln], W[(R_F + 2) * L + ln]
        ax_b, az_b, thdd = body_accelerations(
            fx, fz, m_o, thd, s1x, s1z, W[(kb + K_S2X) * L + ln], W[(kb + K_S2Z) * L + ln],
            W[(kb + K_S3X) * L + ln], W[(kb + K_S3Z) * L + ln], W[(kb + K_PDOT) * L + ln],
            W[(kb + K_PCROSS) * L + ln], W[(kb + K_INERTIA) * L + ln], m_tot)
        W[rdy * L + ln] = W[(ry + 3) * L + ln]
        W[(rdy + 1) * L + ln] = W[(ry + 4) * L + ln]
        W[(rdy + 2) * L + ln] = thd
        W[(rdy + 3) * L + ln], W[(rdy + 4) * L + ln] = body_to_world(cth, sth, ax_b, az_b)
        W[(rdy + 5) * L + ln] = thdd
        W[R_ACC * L + ln], W[(R_ACC + 1) * L + ln], W[(R_ACC + 2) * L + ln] = ax_b, az_b, thdd


@numba.njit(cache=True, inline='always', error_model='numpy')
def _derivs(W, ry, kb, rdy, cst, st_s, st_w, n_in, cos_it, sin_it, single, S, D):  # noqa: ANN001, ANN202, E501
    """State derivative of rows ry.. into rows rdy..; body accelerations into R_ACC."""
    half_rho_c = 0.5 * cst[C_RHO] * cst[C_CHORD]
    for ln in range(L):
        theta, vxw, vzw, thd = W[(ry + 2) * L + ln], W[(ry + 3) * L + ln], \
            W[(ry + 4) * L + ln], W[(ry + 5) * L + ln]
        sth, cth = vm.sin_cos(theta)
        u, w = world_to_body(cth, sth, vxw, vzw)
        W[R_U * L + ln], W[R_W * L + ln], W[R_CTH * L + ln], W[R_STH * L + ln] = u, w, cth, sth
        _panel_air(W, kb, 0, ln, u, w, thd)
        _panel_air(W, kb, 1, ln, u, w, thd)
    if single:
        _strips_f32(W, n_in, half_rho_c, cst, st_s, st_w, S)
    else:
        _strips_f64(W, n_in, half_rho_c, cst, st_s, st_w, D)
    _stage_post(W, ry, kb, rdy, cst, cos_it, sin_it)


@numba.njit(cache=True, inline='always', error_model='numpy')
def _panel_torque(W, k, ln, mom, x_qc, thd, thdd, ax_b, az_b, gx, gz, esy, esz):  # noqa: ANN001, ANN202, E501
    """Torque about r0 of the mass points of panel ``k`` (one wing) in lane ``ln``.

    A point at (s, xi) has arm s e_s - xi c_hat and force m (f0 + s fs + xi fx), so the sum
    is e_s x (sum m s f) - c_hat x (sum m xi f), from the panel's mass moments.
    """
    kb = R_K
    b = (kb + k * P_SIZE) * L + ln
    cx, cy, cz = W[b + P_CX * L], W[b + P_CY * L], W[b + P_CZ * L]
    edx, edz = W[b + P_ESDX * L], W[b + P_ESDZ * L]
    cdx, cdz = W[b + P_CDX * L], W[b + P_CDZ * L]
    eax, eay, eaz = W[b + P_ESAX * L], W[b + P_ESAY * L], W[b + P_ESAZ * L]
    cax, cay, caz = W[b + P_CAX * L], W[b + P_CAY * L], W[b + P_CAZ * L]
    o = k * N_MOM
    hs, hx = 0.5 * mom[o + 1], 0.5 * mom[o + 2]
    hss, hsx, hxx = 0.5 * mom[o + 3], 0.5 * mom[o + 4], 0.5 * mom[o + 5]
    thd2 = thd * thd
    f0x = ax_b - gx - thd2 * x_qc
    f0z = az_b - gz + thdd * x_qc
    fsx = -thdd * esz - 2.0 * thd * edz + eax
    fsy = eay
    fsz = -thd2 * esz + 2.0 * thd * edx + eaz
    fxx = thdd * cz + thd2 * cx + 2.0 * thd * cdz - cax
    fxy = -cay
    fxz = -thdd * cx + thd2 * cz - 2.0 * thd * cdx - caz
    asx, asy, asz = hs * f0x + hss * fsx + hsx * fxx, hss * fsy + hsx * fxy, \
        hs * f0z + hss * fsz + hsx * fxz
    axx, axy, axz = hx * f0x + hsx * fsx + hxx * fxx, hsx * fsy + hxx * fxy, \
        hx * f0z + hsx * fsz + hxx * fxz
    t1x, t1y, t1z = cross(0.0, esy, esz, asx, asy, asz)
    t2x, t2y, t2z = cross(cx, cy, cz, axx, axy, axz)
    return t1x - t2x, t1y - t2y, t1z - t2z


@numba.njit(cache=True, inline='always', error_model='numpy')
def _joint_power(W, cst, mom):  # noqa: ANN001, ANN202
    """(positive, net) joint power at rows R_Y / R_K right after their ``_derivs`` (which
    left the panel force sums in R_SUM), into R_PPOS / R_PNET.

    The aerodynamic torque about the DI axis, sum over strips of s (f_n c - f_c n)_x, is taken
    from the panel sums: c_x sum(s f_n) - n_x sum(s f_c).
    """
    g = cst[C_G]
    x_qc = cst[C_XQC]
    kb = R_K
    for ln in range(L):
        thd = W[(R_Y + 5) * L + ln]
        gx, gz = -g * W[R_STH * L + ln], -g * W[R_CTH * L + ln]
        ax_b, az_b, thdd = W[R_ACC * L + ln], W[(R_ACC + 1) * L + ln], W[(R_ACC + 2) * L + ln]
        esy, esz = W[(kb + K_ESY) * L + ln], W[(kb + K_ESZ) * L + ln]
        t0x, t0y, t0z = _panel_torque(W, 0, ln, mom, x_qc, thd, thdd, ax_b, az_b, gx, gz, esy,
                                      esz)
        t1x, t1y, t1z = _panel_torque(W, 1, ln, mom, x_qc, thd, thdd, ax_b, az_b, gx, gz, esy,
                                      esz)
        tdi = t0x + t1x
        for k in range(2):
            b = (kb + k * P_SIZE) * L + ln
            rs = (R_SUM + 4 * k) * L + ln
            tdi -= W[b + P_CX * L] * W[rs + 3 * L] - W[b + P_NX * L] * W[rs + 2 * L]
        tau_i = -(esy * t0y + esz * t0z)
        tau_e = -(esy * t1y + esz * t1z)
        p0 = tdi * W[(kb + K_QD0) * L + ln]
        p1 = tau_i * W[(kb + P_QD) * L + ln]
        p2 = tau_e * W[(kb + P_SIZE + P_QD) * L + ln]
        W[R_PPOS * L + ln] = 2.0 * (max(p0, 0.0) + max(p1, 0.0) + max(p2, 0.0))
        W[R_PNET * L + ln] = 2.0 * (p0 + p1 + p2)


@numba.njit(cache=True, inline='always', error_model='numpy')
def _stage_state(W, rk, h):  # noqa: ANN001, ANN202
    """The state of an RK4 stage into rows R_YT: rows R_Y plus ``h`` times the slope in rows
    ``rk``."""
    for m in range(6):
        for ln in range(L):
            W[(R_YT + m) * L + ln] = W[(R_Y + m) * L + ln] + h * W[(rk + m) * L + ln]


@numba.njit(cache=True, inline='always', error_model='numpy')
def _load(W, rec, ln, ind, genes, theta0, speed0, n_steps_arr, k_ws_arr):  # noqa: ANN001, ANN202
    """Put individual ``ind`` into lane ``ln`` at the protocol start."""
    for m in range(8):
        W[(R_G + m) * L + ln] = genes[ind, m]
    for m in range(6):
        W[(R_Y + m) * L + ln] = 0.0
    W[(R_Y + 2) * L + ln], W[(R_Y + 3) * L + ln] = theta0, speed0
    W[R_T * L + ln] = 0.0
    for m in range(RAW_SIZE):
        rec[ln, m] = 0.0
    rec[ln, RAW_TRIP_STEP] = -1.0
    rec[ln, RAW_K_WS], rec[ln, RAW_N_STEPS] = k_ws_arr[ind], n_steps_arr[ind]
    if k_ws_arr[ind] == 0:
        rec[ln, RAW_X_WS], rec[ln, RAW_Z_WS], rec[ln, RAW_WS_REACHED] = 0.0, 0.0, 1.0


@numba.njit(cache=True, inline='always', error_model='numpy')
def _lock(ctl):  # noqa: ANN001, ANN202
    """Take the queue's ticket lock (fair; every word read through an atomic)."""
    ticket: int = fetch_add(ctl[Q_TICKET:], 1)  # type: ignore[call-arg]
    while fetch_add(ctl[Q_SERVING:], 0) != ticket:  # type: ignore[call-arg]
        pass


@numba.njit(cache=True, inline='always', error_model='numpy')
def _unlock(ctl):  # noqa: ANN001, ANN202
    fetch_add(ctl[Q_SERVING:], 1)  # type: ignore[call-arg]


@numba.njit(cache=True, error_model='numpy')
def _next(ring, ctl, back):  # noqa: ANN001, ANN202
    """The individual at the queue's head (-1 if none waits); ``back`` >= 0 joins the tail in
    the same turn of the lock (the individual a lane parks)."""
    if fetch_add(ctl[Q_WAITING:], 0) == 0:  # type: ignore[call-arg]
        return -1  # nothing waits, and nothing joins except in exchange for a head
    n = ring.size
    _lock(ctl)
    nxt = -1
    if ctl[Q_HEAD] < ctl[Q_TAIL]:
        nxt = ring[ctl[Q_HEAD] % n]
        ctl[Q_HEAD] += 1
        if back >= 0:
            ring[ctl[Q_TAIL] % n] = back
            ctl[Q_TAIL] += 1
        else:
            fetch_add(ctl[Q_WAITING:], -1)  # type: ignore[call-arg]
    _unlock(ctl)
    return nxt


@numba.njit(cache=True, inline='always', error_model='numpy')
def _park(W, rec, ln, ind, steps, park, park_steps, raw):  # noqa: ANN001, ANN202
    """Keep what lane ``ln``'s individual ``ind`` carries to its next step: W rows, its record
    (in ``raw``, where it ends anyway) and its step count."""
    for m in range(R_Y + 6):
        park[ind, m] = W[m * L + ln]
    for m in range(K_SIZE):
        park[ind, R_Y + 6 + m] = W[(R_K + m) * L + ln]
    for m in range(RAW_SIZE):
        raw[ind, m] = rec[ln, m]
    park_steps[ind] = steps[ln]


@numba.njit(cache=True, inline='always', error_model='numpy')
def _resume(W, rec, ln, ind, steps, park, park_steps, raw):  # noqa: ANN001, ANN202
    """Put parked individual ``ind`` back into lane ``ln`` exactly as ``_park`` kept it."""
    for m in range(R_Y + 6):
        W[m * L + ln] = park[ind, m]
    for m in range(K_SIZE):
        W[(R_K + m) * L + ln] = park[ind, R_Y + 6 + m]
    for m in range(RAW_SIZE):
        rec[ln, m] = raw[ind, m]
    steps[ln] = park_steps[ind]


@numba.njit(cache=True, error_model='numpy')
def _run_worker(ring, ctl, park, park_steps, genes, theta0, speed0, n_steps_arr, k_ws_arr, dt,  # noqa: ANN001, ANN202, E501
                guards, cst, st_s, st_w, st_panel, n_in, pt_s, pt_xi, pt_m, pt_panel, raw, cos_it,
                sin_it, single):
    """Fly the individuals of the shared queue ``ring`` (control words ``ctl``) through LANES
    lanes, refilling lanes as individuals finish and, while others wait, parking each after
    ``SLICE_STEPS`` steps in ``park``/``park_steps`` (steps -1: not started yet) for the next.
    """
    W = np.zeros(N_ROWS * L)
    S = np.zeros((8, L), dtype=np.float32)
    D = np.zeros((8, L))
    mom = _moments(pt_s, pt_xi, pt_m, pt_panel)
    rec = np.zeros((L, RAW_SIZE))
    lane_ind = np.full(L, -1, dtype=np.int64)
    steps = np.zeros(L, dtype=np.int64)
    sliced = np.zeros(L, dtype=np.int64)  # steps since the lane took its individual
    fresh = np.ones(L, dtype=np.bool_)  # lanes whose kinematics at t = 0 are to be computed
    for ln in range(L):  # idle lanes fly a harmless gait that is never recorded
        W[(R_G + 1) * L + ln] = 0.5
        W[(R_Y + 2) * L + ln], W[(R_Y + 3) * L + ln] = theta0, speed0
    live = 0
    for ln in range(L):
        nxt: int = _next(ring, ctl, -1)
        if nxt >= 0:
            _load(W, rec, ln, nxt, genes, theta0, speed0, n_steps_arr, k_ws_arr)
            lane_ind[ln] = nxt
            live += 1
    half = 0.5 * dt
    sixth = dt / 6.0
    refill = True  # every lane starts at t = 0
    while live > 0:
        if refill:  # kinematics at t = 0 for the new lanes only (scratch set, then copied)
            for ln in range(L):
                W[R_T * L + ln] = 0.0
            _kin(W, R_KN, cst, mom)
            for ln in range(L):
                if fresh[ln]:
                    for r in range(K_SIZE):
                        W[(R_K + r) * L + ln] = W[(R_KN + r) * L + ln]
                    fresh[ln] = False
            refill = False
        for m in range(6):  # the first stage reads its state from the stage rows too
            for ln in range(L):
                W[(R_YT + m) * L + ln] = W[(R_Y + m) * L + ln]
        for stage in range(4):  # RK4 (one inlined copy of _derivs: see the module docstring)
            if stage == 1 or stage == 3:  # R_K: the kinematics at t + dt/2, then at t + dt
                h = half if stage == 1 else dt
                for ln in range(L):
                    W[R_T * L + ln] = steps[ln] * dt + h
                _kin(W, R_K, cst, mom)
            _derivs(W, R_YT, R_K, R_KD, cst, st_s, st_w, n_in, cos_it, sin_it, single, S, D)
            if stage == 0:
                _joint_power(W, cst, mom)
                for m in range(6):
                    for ln in range(L):
                        W[(R_KS + m) * L + ln] = W[(R_KD + m) * L + ln]
            else:  # k1 + 2 k2 + 2 k3 + k4, added in that order
                wk = 2.0 if stage < 3 else 1.0
                for m in range(6):
                    for ln in range(L):
                        W[(R_KS + m) * L + ln] += wk * W[(R_KD + m) * L + ln]
            if stage < 3:
                _stage_state(W, R_KD, half if stage < 2 else dt)
        for m in range(6):  # R_K now holds the kinematics at the end of the step
            for ln in range(L):
                W[(R_YT + m) * L + ln] = W[(R_Y + m) * L + ln] + sixth * W[(R_KS + m) * L + ln]
        for ln in range(L):
            ind = lane_ind[ln]
            if ind < 0:
                continue
            k = steps[ln]
            ppos, pnet = W[R_PPOS * L + ln], W[R_PNET * L + ln]
            if k >= rec[ln, RAW_K_WS]:
                rec[ln, RAW_PPOS_WINDOW] += ppos
                rec[ln, RAW_PNET_WINDOW] += pnet
                rec[ln, RAW_N_WINDOW] += 1.0
            rec[ln, RAW_PPOS_ALL] += ppos
            rec[ln, RAW_PNET_ALL] += pnet
            rec[ln, RAW_N_ALL] += 1.0
            reason = _guard(W[R_YT * L + ln], W[(R_YT + 1) * L + ln],
                                  W[(R_YT + 2) * L + ln], W[(R_YT + 3) * L + ln],
                                  W[(R_YT + 4) * L + ln], W[(R_YT + 5) * L + ln],
                                  guards[0], guards[1], guards[2])
            done = False
            if reason != REASON_NONE:
                rec[ln, RAW_TRIP_STEP], rec[ln, RAW_REASON] = k + 1, reason
                done = True
            else:
                for m in range(6):
                    W[(R_Y + m) * L + ln] = W[(R_YT + m) * L + ln]
                x, z = W[R_Y * L + ln], W[(R_Y + 1) * L + ln]
                rec[ln, RAW_LAST_STEP], rec[ln, RAW_X_LAST], rec[ln, RAW_Z_LAST] = k + 1, x, z
                rec[ln, RAW_DEV_ALL] = max(rec[ln, RAW_DEV_ALL], abs(z - rec[ln, RAW_Z0]))
                k_ws = int(rec[ln, RAW_K_WS])
                if k + 1 == k_ws:
                    rec[ln, RAW_X_WS], rec[ln, RAW_Z_WS], rec[ln, RAW_WS_REACHED] = x, z, 1.0
                if k + 1 >= k_ws:
                    rec[ln, RAW_DEV_WINDOW] = max(rec[ln, RAW_DEV_WINDOW],
                                                  abs(z - rec[ln, RAW_Z_WS]))
                steps[ln] = k + 1
                done = k + 1 >= n_steps_arr[ind]
            nxt = -1
            if done:
                for m in range(RAW_SIZE):
                    raw[ind, m] = rec[ln, m]
                lane_ind[ln] = -1
                live -= 1
                nxt = _next(ring, ctl, -1)
            else:
                sliced[ln] += 1
                if sliced[ln] >= SLICE_STEPS:
                    sliced[ln] = 0
                    if fetch_add(ctl[Q_WAITING:], 0) > 0:  # type: ignore[call-arg]
                        _park(W, rec, ln, ind, steps, park, park_steps, raw)
                        nxt = _next(ring, ctl, ind)
                        if nxt >= 0:
                            live -= 1
            if nxt >= 0:
                lane_ind[ln] = nxt
                sliced[ln] = 0
                live += 1
                if park_steps[nxt] < 0:
                    _load(W, rec, ln, nxt, genes, theta0, speed0, n_steps_arr, k_ws_arr)
                    steps[ln] = 0
                    fresh[ln] = True
                    refill = True
                else:
                    _resume(W, rec, ln, nxt, steps, park, park_steps, raw)


@numba.njit(cache=True, parallel=True, nogil=True, error_model='numpy')
def fly_lanes(order, n_workers, genes, theta0_rad, speed0_mps, n_steps, window_start_step,  # noqa: ANN001, ANN202, E501
              dt_s, guards, constants, strip_span_m, strip_width_m, strip_panel, n_inner_strips,
              point_span_m, point_offset_m, point_mass_kg, point_panel, raw,
              cos_tail_incidence, sin_tail_incidence, float32_strips):
    """Fly the individuals ``order`` (indices into ``genes``) on ``n_workers`` workers.

    Arguments after ``guards`` are ``kernel_layout.model_arrays`` and the tail incidence's
    cosine and sine; ``raw`` (N, RAW_SIZE) receives the records; ``float32_strips`` selects
    the mixed precision. The workers share one queue and park store (``_run_worker``). Runs
    without the GIL (``nogil``): the sim node's executor thread keeps serving while a batch runs
    on its worker thread.
    """
    ring = order.copy()
    ctl = np.zeros(Q_SIZE, dtype=np.int64)
    ctl[Q_TAIL] = ctl[Q_WAITING] = order.size
    park = np.empty((genes.shape[0], N_PARK))
    park_steps = np.full(genes.shape[0], -1, dtype=np.int64)
    for _ in numba.prange(n_workers):
        _run_worker(ring, ctl, park, park_steps, genes, theta0_rad, speed0_mps, n_steps,
                    window_start_step, dt_s, guards, constants, strip_span_m, strip_width_m,
                    strip_panel, n_inner_strips, point_span_m, point_offset_m, point_mass_kg,
                    point_panel, raw, cos_tail_incidence, sin_tail_incidence, float32_strips)
