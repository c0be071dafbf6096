"""Pieces of physics both numba kernels inline: one definition, whatever the data layout.

The scalar kernels (``scalar_kernel.py``, ``step_kernel.py``) run one flight with libm's
trigonometry; the lane kernel (``lanes.py``) runs 16 side by side with the vectorizable
``vecmath``. Each piece here takes the sines and cosines it needs from its caller, so the
arithmetic (and its order, hence the bits) is the same in both. The readable model they
implement is ``dynamics.py`` (frames and conventions there).

A stage's derivative is, in both kernels: ``world_to_body``, per panel ``panel_air``, per strip
``strip_air``, the caller's angle of attack and polar, ``strip_force`` and ``strip_sums``, per
panel ``panel_load``, then ``fuselage_and_downwash``, the tail (``tail_air``, the caller's
angle and polar, ``tail_force``), ``gravity_loads``, ``applied_loads``, ``body_accelerations``
and ``body_to_world``. What stays with the callers is only how each evaluates a function:
atan2, exp, sin and cos (libm or ``vecmath``), the strip's unit vector (the scalar kernel
divides by |v|, the lane kernel multiplies by its reciprocal), and a branch (scalar) or a
select (lanes) where the air speed is zero; each keeps its own bits.

Nothing here holds a float literal where a float32 value may flow (``strip_air``,
``strip_force``, ``strip_sums``): the lane kernel's mixed precision calls them with float32
arguments, and one float64 constant would promote its strip arithmetic to float64.
"""

from __future__ import annotations

import math

import numba

from flap_sim.core import cpu_target  # noqa: F401  (the target features, before any compile)
from flap_sim.core.kernel_layout import (
    P_AC0,
    P_AC1,
    P_AN0,
    P_AN1,
    P_BC0,
    P_BC1,
    P_BN0,
    P_BN1,
    P_CX,
    P_CZ,
    P_KC1,
    P_KN0,
    P_KN1,
    P_NX,
    P_NZ,
    P_SIZE,
)

assert P_SIZE == 30  # store_panel writes the 30 values of a panel_frame one by one


@numba.njit(cache=True, inline='always', error_model='numpy')
def cross(ax, ay, az, bx, by, bz):  # noqa: ANN001, ANN201
    """The cross product a x b."""
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@numba.njit(cache=True, inline='always', error_model='numpy')
def sinusoid(amplitude, omega, sin_arg, cos_arg):  # noqa: ANN001, ANN201
    """(q, q rate, q acceleration) of amplitude * sin(arg), arg advancing at ``omega``.

    The paper's kinematics, eqs. (1)-(3): a twist adds its offset to q.
    """
    return (amplitude * sin_arg, amplitude * omega * cos_arg,
            -amplitude * omega * omega * sin_arg)


@numba.njit(cache=True, inline='always', error_model='numpy')
def panel_frame(sin_tw, cos_tw, twd, twdd, sp, cp, phid, phidd, x_qc, half_c):  # noqa: ANN001, ANN201, E501
    """Joint-only quantities of one panel, in ``kernel_layout``'s ``P_*`` order (P_SIZE values).

    The panel twists by tw (rate ``twd``, acceleration ``twdd``; its sine and cosine given)
    in the dihedral frame rotated by phi (``sp``, ``cp``; rate ``phid``, acceleration
    ``phidd``): chord and normal directions, the span axis' rate and acceleration, the chord's
    rate and acceleration, and the coefficients of the air velocity at the 3/4-chord line and
    of the moment arms at the 1/4-chord line, each linear in span.
    """
    esy, esz = cp, sp
    esdy, esdz = -phid * sp, phid * cp  # e_s_dot (x component 0)
    cx, cy, cz = cos_tw, -sin_tw * sp, sin_tw * cp
    nx, ny, nz = -sin_tw, -cos_tw * sp, cos_tw * cp
    ox, oy, oz = phid, -twd * esy, -twd * esz  # Omega = phid x - twd e_s
    odx, ody, odz = phidd, -twdd * esy - twd * esdy, -twdd * esz - twd * esdz
    edx, edy, edz = cross(ox, oy, oz, 0.0, esy, esz)  # = e_s_dot
    cdx, cdy, cdz = cross(ox, oy, oz, cx, cy, cz)
    t1x, t1y, t1z = cross(odx, ody, odz, 0.0, esy, esz)
    t2x, t2y, t2z = cross(ox, oy, oz, edx, edy, edz)
    eax, eay, eaz = t1x + t2x, t1y + t2y, t1z + t2z
    t1x, t1y, t1z = cross(odx, ody, odz, cx, cy, cz)
    t2x, t2y, t2z = cross(ox, oy, oz, cdx, cdy, cdz)
    cax, cay, caz = t1x + t2x, t1y + t2y, t1z + t2z
    # 3/4-chord point p = r0 + s e_s - c/2 c_hat: A = p_x c_z - p_z c_x (pitch-rate term)
    px0, pz0 = x_qc - half_c * cx, -half_c * cz
    return (cx, cy, cz, nx, ny, nz, edx, edy, edz, cdx, cdy, cdz, eax, eay, eaz, cax, cay, caz,
            px0 * cz - pz0 * cx, -esz * cx, px0 * nz - pz0 * nx, -esz * nx,
            # joint velocity of that point, projected: s e_s_dot - c/2 c_dot
            edx * cx + edy * cy + edz * cz, -half_c * (cdx * nx + cdy * ny + cdz * nz),
            edx * nx + edy * ny + edz * nz,
            # quarter-chord point r0 + s e_s: moment arms
            x_qc * cz, -esz * cx, x_qc * nz, -esz * nx, twd)


@numba.njit(cache=True, inline='always', error_model='numpy')
def store_panel(buf, base, stride, frame):  # noqa: ANN001, ANN201
    """Write a ``panel_frame`` into ``buf[base + P_i * stride]`` (stride 1: a scalar kernel's
    buffer; LANES: the lane kernel's rows)."""
    # written out: a loop indexing the tuple at run time keeps the lane kernel from vectorizing
    buf[base + 0 * stride] = frame[0]
    buf[base + 1 * stride] = frame[1]
    buf[base + 2 * stride] = frame[2]
    buf[base + 3 * stride] = frame[3]
    buf[base + 4 * stride] = frame[4]
    buf[base + 5 * stride] = frame[5]
    buf[base + 6 * stride] = frame[6]
    buf[base + 7 * stride] = frame[7]
    buf[base + 8 * stride] = frame[8]
    buf[base + 9 * stride] = frame[9]
    buf[base + 10 * stride] = frame[10]
    buf[base + 11 * stride] = frame[11]
    buf[base + 12 * stride] = frame[12]
    buf[base + 13 * stride] = frame[13]
    buf[base + 14 * stride] = frame[14]
    buf[base + 15 * stride] = frame[15]
    buf[base + 16 * stride] = frame[16]
    buf[base + 17 * stride] = frame[17]
    buf[base + 18 * stride] = frame[18]
    buf[base + 19 * stride] = frame[19]
    buf[base + 20 * stride] = frame[20]
    buf[base + 21 * stride] = frame[21]
    buf[base + 22 * stride] = frame[22]
    buf[base + 23 * stride] = frame[23]
    buf[base + 24 * stride] = frame[24]
    buf[base + 25 * stride] = frame[25]
    buf[base + 26 * stride] = frame[26]
    buf[base + 27 * stride] = frame[27]
    buf[base + 28 * stride] = frame[28]
    buf[base + 29 * stride] = frame[29]


@numba.njit(cache=True, inline='always', error_model='numpy')
def tail_air(u, w, thd, lt, cit, sit):  # noqa: ANN001, ANN201
    """(chordwise, normal, magnitude) of the air at the tail, ``lt`` behind the reference
    point, in the tail's axes (incidence cosine ``cit``, sine ``sit``)."""
    atx, atz = -u, -(w - thd * lt)  # air at the tail point (-l_t, 0, 0)
    wct = atx * cit + atz * sit
    wnt = -atx * sit + atz * cit
    return wct, wnt, math.sqrt(wct * wct + wnt * wnt)


@numba.njit(cache=True, inline='always', error_model='numpy')
def tail_force(cl_t, cd_t, wct, wnt, kt, cit, sit):  # noqa: ANN001, ANN201
    """(x, z) body-axis force of the tail from its coefficients; ``kt`` = rho S_t |v| / 2."""
    ftc = kt * (cl_t * wnt + cd_t * wct)
    ftn = kt * (-cl_t * wct + cd_t * wnt)
    return ftc * cit - ftn * sit, ftc * sit + ftn * cit


@numba.njit(cache=True, inline='always', error_model='numpy')
def body_accelerations(fx, fz, m_o, thd, s1x, s1z, s2x, s2z, s3x, s3z, pdot, pcross, inertia,  # noqa: ANN001, ANN201, E501
                       m_tot):
    """(a_x, a_z, pitch acceleration) in body axes: the 3x3 Newton-Euler system solved by
    elimination, from the applied loads and the moving wing masses' sums (``K_S*`` rows)."""
    r1 = fx + thd * thd * s1x + 2.0 * thd * s2z - s3x
    r2 = fz + thd * thd * s1z - 2.0 * thd * s2x - s3z
    r3 = m_o - 2.0 * thd * pdot - pcross
    schur = inertia - (s1x * s1x + s1z * s1z) / m_tot
    thdd = (r3 + (s1z * r1 - s1x * r2) / m_tot) / schur
    return (r1 + s1z * thdd) / m_tot, (r2 - s1x * thdd) / m_tot, thdd


@numba.njit(cache=True, inline='always', error_model='numpy')
def world_to_body(cth, sth, vx, vz):  # noqa: ANN001, ANN201
    """(x, z) body-axis components of the world-frame vector (vx, vz), pitch theta given by
    its cosine and sine: the air-relative velocity (u, w) from the state."""
    return cth * vx + sth * vz, -sth * vx + cth * vz


@numba.njit(cache=True, inline='always', error_model='numpy')
def body_to_world(cth, sth, ax, az):  # noqa: ANN001, ANN201
    """(x, z) world components of the body-axis vector (ax, az): the state's acceleration."""
    return cth * ax - sth * az, sth * ax + cth * az


@numba.njit(cache=True, inline='always', error_model='numpy')
def panel_air(kin, base, stride, u, w, thd):  # noqa: ANN001, ANN201
    """(a_c, b_c, a_n, b_n): the air velocity on one panel's 3/4-chord line, chordwise
    a_c + s b_c and normal a_n + s b_n at span s (both linear in s), from the body velocity
    (u, w), the pitch rate ``thd`` and the panel's frame at ``kin[base + P_i * stride]``
    (``store_panel``'s layout)."""
    cx, cz = kin[base + P_CX * stride], kin[base + P_CZ * stride]
    nx, nz = kin[base + P_NX * stride], kin[base + P_NZ * stride]
    return (-(u * cx + w * cz + thd * kin[base + P_AC0 * stride]),
            -(thd * kin[base + P_AC1 * stride] + kin[base + P_KC1 * stride]),
            -(u * nx + w * nz + thd * kin[base + P_AN0 * stride] + kin[base + P_KN0 * stride]),
            -(thd * kin[base + P_AN1 * stride] + kin[base + P_KN1 * stride]))


@numba.njit(cache=True, inline='always', error_model='numpy')
def strip_air(a_c, b_c, a_n, b_n, s):  # noqa: ANN001, ANN201
    """(chordwise, normal, magnitude) of the air velocity at the strip at span ``s`` of a panel
    with ``panel_air`` coefficients (a_c, b_c, a_n, b_n); its angle of attack is
    atan2(normal, -chordwise), whose sine and cosine are normal / |v| and -chordwise / |v|."""
    wc = a_c + s * b_c
    wn = a_n + s * b_n
    return wc, wn, math.sqrt(wc * wc + wn * wn)


@numba.njit(cache=True, inline='always', error_model='numpy')
def strip_force(cl, cd, wc, wn, h):  # noqa: ANN001, ANN201
    """(chordwise, normal) force of one strip from its lift and drag coefficients and its air
    (``strip_air``); ``h`` = rho c width |v| / 2. Lift is normal to the air, drag along it."""
    return h * (cl * wn + cd * wc), h * (-cl * wc + cd * wn)


@numba.njit(cache=True, inline='always', error_model='numpy')
def strip_sums(sum_c, sum_n, sum_sc, sum_sn, s, f_c, f_n):  # noqa: ANN001, ANN201
    """A panel's four force sums (f_c, f_n, s f_c, s f_n) with the strip at span ``s`` added:
    forces are linear in the sums, moments need their first moments in span."""
    return sum_c + f_c, sum_n + f_n, sum_sc + s * f_c, sum_sn + s * f_n


@numba.njit(cache=True, inline='always', error_model='numpy')
def panel_load(kin, base, stride, sum_c, sum_n, sum_sc, sum_sn):  # noqa: ANN001, ANN201
    """(f_x, f_z, m_y) in body axes of one panel of both wings (the mirror panel doubles them;
    the lateral forces cancel) from its ``strip_sums``; frame at ``kin[base + P_i * stride]``."""
    cx, cz = kin[base + P_CX * stride], kin[base + P_CZ * stride]
    nx, nz = kin[base + P_NX * stride], kin[base + P_NZ * stride]
    return (2.0 * (cx * sum_c + nx * sum_n), 2.0 * (cz * sum_c + nz * sum_n),
            2.0 * (kin[base + P_BC0 * stride] * sum_c + kin[base + P_BC1 * stride] * sum_sc
                   + kin[base + P_BN0 * stride] * sum_n + kin[base + P_BN1 * stride] * sum_sn))


@numba.njit(cache=True, inline='always', error_model='numpy')
def fuselage_and_downwash(u, w, fwx, fwz, rho, cda, sw, dw):  # noqa: ANN001, ANN201
    """(airspeed, fuselage f_x, f_z, downwash angle at the tail) from the body velocity and
    the wing force (fwx, fwz): the wing's lift coefficient is its force normal to the air over
    rho |v|^2 S_w / 2 (0 at rest), the downwash ``dw`` = d eps / d C_L times it."""
    speed = math.sqrt(u * u + w * w)
    kf = -0.5 * rho * cda * speed
    denom = 0.5 * rho * speed * speed * speed * sw
    dpos = denom > 0.0
    cl_wing = (-w * fwx + u * fwz) / (denom if dpos else 1.0) if dpos else 0.0
    return speed, kf * u, kf * w, dw * cl_wing


@numba.njit(cache=True, inline='always', error_model='numpy')
def gravity_loads(g, m_tot, cth, sth, s1x, s1z):  # noqa: ANN001, ANN201
    """(x, z) body-axis weight and its pitching moment about the reference point (from the
    first mass moment ``s1``: body and moving wings)."""
    gx, gz = -g * sth, -g * cth
    return m_tot * gx, m_tot * gz, s1x * gz - s1z * gx


@numba.njit(cache=True, inline='always', error_model='numpy')
def applied_loads(fx_wf, fz_wf, m_w, ftx, ftz, lt, mgx, mgz, m_g):  # noqa: ANN001, ANN201
    """(f_x, f_z, m_y) applied to the aircraft, summed in one order: wing and fuselage
    (``fx_wf``, ``fz_wf``; wing moment ``m_w``), tail force (its moment arm ``lt`` behind the
    reference point), weight (``gravity_loads``)."""
    return fx_wf + ftx + mgx, fz_wf + ftz + mgz, m_w + (-lt * ftz) + m_g
