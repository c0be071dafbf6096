"""Reference dynamics of the flapping-wing aircraft: derivatives(t, state, inputs, params).

This is the model of docs/physics.md written to be read: plain numpy, one half-wing computed and
mirrored. State (world frame, z up): ``[x, z, pitch, vx, vz, pitch_rate]`` of the reference
point (the system CG with the wings at DI = 0). Inputs: joint angles, rates and accelerations
``q, qd, qdd`` = (DI, TWi, TWe) of the left half-wing (the right one mirrors it).

Frames: body x forward, y left, z up; pitch theta nose-up; the body angular velocity is
(0, -theta_dot, 0). DI rotates the half-wing about body x (tip up positive); each panel twists
about the quarter-chord line (leading edge up positive), i.e. about -e_s where e_s is the
spanwise unit vector of the dihedral frame. Both joint axes pass through r0 = (x_qc, 0, 0), so a
wing point at span s and chordwise offset xi (aft of the quarter chord) sits at
``p = r0 + s e_s - xi c_hat`` and moves relative to the body with ``Omega x (p - r0)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flap_sim.core.aero import section_coefficients, stall_scale_rad
from flap_sim.core.aircraft import Aircraft, WingGeometry, wing_geometry

X_HAT = np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True)
class ModelParams:
    """An ``Aircraft`` with its derived geometry and coefficients, ready for the dynamics."""

    aircraft: Aircraft
    geometry: WingGeometry
    stall_scale: float
    wing_induced_factor: float
    tail_induced_factor: float
    point_span_m: np.ndarray  # mass points of one half-wing (2 per strip)
    point_offset_m: np.ndarray
    point_panel: np.ndarray
    point_mass_kg: np.ndarray
    body_inertia_own_kgm2: float  # fuselage + tail inertia about their own CG


def model_params(aircraft: Aircraft) -> ModelParams:
    """Precompute everything of ``aircraft`` that the dynamics needs."""
    geo = wing_geometry(aircraft)
    span = np.repeat(geo.strip_span_m, 2)
    offset = np.tile(np.array(geo.mass_offsets_m), geo.strip_span_m.size)
    panel = np.repeat(geo.strip_panel, 2)
    mass = np.repeat(0.5 * geo.strip_mass_kg, 2)
    own = aircraft.body_pitch_inertia_kgm2 - aircraft.body_mass_kg * geo.body_cg_x_m ** 2
    return ModelParams(
        aircraft, geo, stall_scale_rad(aircraft.stall_width_rad),
        1.0 / (math.pi * aircraft.oswald_efficiency * aircraft.aspect_ratio),
        1.0 / (math.pi * aircraft.oswald_efficiency * aircraft.tail_aspect_ratio),
        span, offset, panel, mass, own)


@dataclass
class PanelFrames:
    """Joint-driven frames of the two panels of the left half-wing (body components)."""

    e_s: np.ndarray  # (3,) spanwise unit vector (shared by both panels)
    c_hat: np.ndarray  # (2, 3) chord unit vector (towards the leading edge)
    n_hat: np.ndarray  # (2, 3) chord normal
    omega: np.ndarray  # (2, 3) panel angular velocity relative to the body
    omega_dot: np.ndarray  # (2, 3)
    r0: np.ndarray  # (3,) common point of the joint axes


def panel_frames(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, x_qc: float) -> PanelFrames:
    """Frames of the panels for joint angles ``q``, rates ``qd`` and accelerations ``qdd``."""
    phi, phid, phidd = q[0], qd[0], qdd[0]
    cp, sp = math.cos(phi), math.sin(phi)
    e_s = np.array([0.0, cp, sp])
    e_s_dot = phid * np.array([0.0, -sp, cp])
    c_hat = np.empty((2, 3))
    n_hat = np.empty((2, 3))
    omega = np.empty((2, 3))
    omega_dot = np.empty((2, 3))
    for k in range(2):
        tw, twd, twdd = q[1 + k], qd[1 + k], qdd[1 + k]
        ct, st = math.cos(tw), math.sin(tw)
        c_hat[k] = (ct, -st * sp, st * cp)
        n_hat[k] = (-st, -ct * sp, ct * cp)
        omega[k] = phid * X_HAT - twd * e_s
        omega_dot[k] = phidd * X_HAT - twdd * e_s - twd * e_s_dot
    return PanelFrames(e_s, c_hat, n_hat, omega, omega_dot, np.array([x_qc, 0.0, 0.0]))


def _points(frames: PanelFrames, span: np.ndarray, offset: np.ndarray, panel: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Body-frame position, velocity and acceleration (relative to the body) of wing points."""
    d = span[:, None] * frames.e_s[None, :] - offset[:, None] * frames.c_hat[panel]
    om = frames.omega[panel]
    vel = np.cross(om, d)
    acc = np.cross(frames.omega_dot[panel], d) + np.cross(om, vel)
    return frames.r0 + d, d, vel, acc


@dataclass
class Loads:
    """Everything one evaluation of the dynamics computes (body frame unless stated)."""

    state_dot: np.ndarray  # (6,)
    accel_body: np.ndarray  # (3,) (a_x, a_z) of the reference point in body axes, theta_ddot
    airspeed_mps: float
    alpha_rad: float  # body angle of attack
    wing_lift_coefficient: float
    joint_torque_nm: np.ndarray  # (3,) left half-wing (DI, TWi, TWe)
    joint_power_w: np.ndarray  # (3,) left half-wing
    air_power_w: float  # rate of work done by the aircraft on the air (both wings, tail, body)
    mech_energy_j: float  # kinetic + potential energy of the whole system


def derivatives(t: float, state: np.ndarray, inputs: tuple[np.ndarray, np.ndarray, np.ndarray],
                params: ModelParams) -> np.ndarray:
    """Time derivative of ``state`` at time ``t`` for joint ``inputs`` = (q, qd, qdd)."""
    return evaluate_loads(t, state, inputs, params).state_dot


def evaluate_loads(t: float, state: np.ndarray,
                   inputs: tuple[np.ndarray, np.ndarray, np.ndarray], params: ModelParams,
                   with_joint_loads: bool = True) -> Loads:
    """Forces, accelerations and (optionally) joint torques, powers and energies."""
    ac, geo = params.aircraft, params.geometry
    rho, g = ac.air_density_kgpm3, ac.gravity_mps2
    q, qd, qdd = (np.asarray(v, dtype=np.float64) for v in inputs)
    _, _, theta, vx, vz, thetad = (float(v) for v in state)
    cth, sth = math.cos(theta), math.sin(theta)
    u = cth * vx + sth * vz  # reference-point velocity in body axes
    w = -sth * vx + cth * vz
    v_o = np.array([u, 0.0, w])
    omega_b = np.array([0.0, -thetad, 0.0])
    g_b = np.array([-g * sth, 0.0, -g * cth])
    frames = panel_frames(q, qd, qdd, geo.quarter_chord_x_m)

    # --- wing strips (left half-wing): velocity at 3/4 chord, force at 1/4 chord
    c = geo.chord_m
    sp = geo.strip_span_m
    pan = geo.strip_panel
    p34, d34, v34_rel, _ = _points(frames, sp, np.full(sp.size, 0.5 * c), pan)
    air = -(v_o + np.cross(omega_b, p34) + v34_rel)
    c_hat, n_hat = frames.c_hat[pan], frames.n_hat[pan]
    wc = np.einsum('ij,ij->i', air, c_hat)
    wn = np.einsum('ij,ij->i', air, n_hat)
    f_c = np.zeros(sp.size)
    f_n = np.zeros(sp.size)
    for i in range(sp.size):
        vv = math.sqrt(wc[i] * wc[i] + wn[i] * wn[i])
        if vv <= 0.0:
            continue
        alpha = math.atan2(wn[i], -wc[i])
        cl, cd = section_coefficients(
            alpha, wn[i] / vv, -wc[i] / vv, ac.wing_lift_slope_per_rad, ac.zero_lift_angle_rad,
            ac.profile_drag, params.wing_induced_factor, ac.stall_angle_rad, params.stall_scale)
        half_rho_a_v = 0.5 * rho * c * geo.strip_width_m[i] * vv
        f_c[i] = half_rho_a_v * (cl * wn[i] + cd * wc[i])
        f_n[i] = half_rho_a_v * (-cl * wc[i] + cd * wn[i])
    f_strip = f_c[:, None] * c_hat + f_n[:, None] * n_hat  # (n, 3) left half-wing
    p_qc = frames.r0 + sp[:, None] * frames.e_s
    # both wings: x and z double, y cancels; pitch moment m_y = x f_z - z f_x doubles
    f_wing = 2.0 * f_strip.sum(axis=0)
    m_wing = 2.0 * float(np.sum(p_qc[:, 0] * f_strip[:, 2] - p_qc[:, 2] * f_strip[:, 0]))

    # --- fuselage drag at the reference point
    speed = math.sqrt(u * u + w * w)
    f_fus = -0.5 * rho * ac.fuselage_drag_area_m2 * speed * v_o

    # --- tail: fixed surface at (-l_t, 0, 0), downwash from the instantaneous wing lift
    denom = 0.5 * rho * speed ** 3 * ac.wing_area_m2
    cl_wing = (-w * f_wing[0] + u * f_wing[2]) / denom if denom > 0.0 else 0.0
    eps = ac.downwash_gradient / ac.wing_lift_slope_per_rad * cl_wing
    r_t = np.array([-ac.tail_arm_m, 0.0, 0.0])
    air_t = -(v_o + np.cross(omega_b, r_t))
    it = ac.tail_incidence_rad
    ct_hat = np.array([math.cos(it), 0.0, math.sin(it)])
    nt_hat = np.array([-math.sin(it), 0.0, math.cos(it)])
    wct, wnt = float(air_t @ ct_hat), float(air_t @ nt_hat)
    vt = math.sqrt(wct * wct + wnt * wnt)
    f_tail = np.zeros(3)
    if vt > 0.0:
        alpha_t = math.atan2(wnt, -wct) - eps
        cl_t, cd_t = section_coefficients(
            alpha_t, math.sin(alpha_t), math.cos(alpha_t), ac.tail_lift_slope_per_rad, 0.0,
            ac.tail_profile_drag, params.tail_induced_factor, ac.stall_angle_rad,
            params.stall_scale)
        k = 0.5 * rho * ac.tail_area_m2 * vt
        f_tail = k * (cl_t * wnt + cd_t * wct) * ct_hat + k * (-cl_t * wct + cd_t * wnt) * nt_hat
    m_tail = r_t[0] * f_tail[2] - r_t[2] * f_tail[0]

    # --- mass distribution: body (fuselage + tail) and the wing point masses (both wings)
    pp, dp, vp, ap = _points(frames, params.point_span_m, params.point_offset_m,
                             params.point_panel)
    mp = params.point_mass_kg
    m_b = ac.body_mass_kg
    m_tot = ac.mass_kg
    s1 = 2.0 * (mp[:, None] * pp[:, [0, 2]]).sum(axis=0) + np.array([m_b * geo.body_cg_x_m, 0.0])
    s2 = 2.0 * (mp[:, None] * vp[:, [0, 2]]).sum(axis=0)
    s3 = 2.0 * (mp[:, None] * ap[:, [0, 2]]).sum(axis=0)
    p_dot = 2.0 * float(np.sum(mp * (pp[:, 0] * vp[:, 0] + pp[:, 2] * vp[:, 2])))
    p_cross = 2.0 * float(np.sum(mp * (pp[:, 0] * ap[:, 2] - pp[:, 2] * ap[:, 0])))
    inertia = ac.body_pitch_inertia_kgm2 + 2.0 * float(
        np.sum(mp * (pp[:, 0] ** 2 + pp[:, 2] ** 2)))

    # --- Newton-Euler of the whole system in body axes: 3x3 symmetric solve
    fx = f_wing[0] + f_fus[0] + f_tail[0] + m_tot * g_b[0]
    fz = f_wing[2] + f_fus[2] + f_tail[2] + m_tot * g_b[2]
    m_o = m_wing + m_tail + (s1[0] * g_b[2] - s1[1] * g_b[0])
    r1 = fx + thetad ** 2 * s1[0] + 2.0 * thetad * s2[1] - s3[0]
    r2 = fz + thetad ** 2 * s1[1] - 2.0 * thetad * s2[0] - s3[1]
    r3 = m_o - 2.0 * thetad * p_dot - p_cross
    matrix = np.array([[m_tot, 0.0, -s1[1]], [0.0, m_tot, s1[0]], [-s1[1], s1[0], inertia]])
    ax_b, az_b, thetadd = np.linalg.solve(matrix, np.array([r1, r2, r3]))
    ax_w = cth * ax_b - sth * az_b
    az_w = sth * ax_b + cth * az_b
    state_dot = np.array([vx, vz, thetad, ax_w, az_w, thetadd])
    alpha_body = math.atan2(-w, u)

    torque = np.zeros(3)
    power = np.zeros(3)
    air_power = 0.0
    energy = 0.0
    if with_joint_loads:
        alpha_vec = np.array([0.0, -thetadd, 0.0])
        a_o = np.array([ax_b, 0.0, az_b])
        a_pts = (a_o + np.cross(alpha_vec, pp) + np.cross(omega_b, np.cross(omega_b, pp))
                 + 2.0 * np.cross(omega_b, vp) + ap)
        f_pts = mp[:, None] * (a_pts - g_b)  # force the structure must supply to each point
        tau_pts = np.cross(dp, f_pts)  # about r0 (on both joint axes)
        tau_aero = np.cross(p_qc - frames.r0, f_strip)
        net = tau_pts.sum(axis=0) - tau_aero.sum(axis=0)
        torque[0] = float(X_HAT @ net)
        for k in range(2):
            sel_p, sel_s = params.point_panel == k, pan == k
            net_k = tau_pts[sel_p].sum(axis=0) - tau_aero[sel_s].sum(axis=0)
            torque[1 + k] = float(-frames.e_s @ net_k)
        power = torque * qd
        # diagnostics for the energy balance
        v_qc = v_o + np.cross(omega_b, p_qc) + np.cross(frames.omega[pan], p_qc - frames.r0)
        air_power = -(2.0 * float(np.sum(f_strip * v_qc)) + float(f_fus @ v_o)
                      + float(f_tail @ (v_o + np.cross(omega_b, r_t))))
        v_pts = v_o + np.cross(omega_b, pp) + vp
        v_body = v_o + np.cross(omega_b, np.array([geo.body_cg_x_m, 0.0, 0.0]))
        kinetic = (float(np.sum(mp * np.einsum('ij,ij->i', v_pts, v_pts)))  # x2 wings, /2
                   + 0.5 * m_b * float(v_body @ v_body)
                   + 0.5 * params.body_inertia_own_kgm2 * thetad ** 2)
        z = float(state[1])
        z_pts = z + sth * pp[:, 0] + cth * pp[:, 2]
        potential = g * (2.0 * float(np.sum(mp * z_pts)) + m_b * (z + sth * geo.body_cg_x_m))
        energy = kinetic + potential
    return Loads(state_dot, np.array([ax_b, az_b, thetadd]), speed, alpha_body, cl_wing,
                 torque, power, air_power, energy)
