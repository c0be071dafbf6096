"""Layouts the numba kernels share: the constants vector, the stage-kinematics buffer, the arrays.

``constants`` packs an aircraft's model parameters into the ``C_*`` vector; one stage time's
joint-only quantities live in a ``K_SIZE`` buffer (a ``P_SIZE`` block per panel, then the mass
sums); ``model_arrays`` gives the constants and the strip and mass-point arrays in the
kernels' argument order. ``scalar_kernel.py``, ``step_kernel.py`` and ``lanes.py`` use them.
"""

from __future__ import annotations

import numpy as np

from flap_sim.core.dynamics import ModelParams

# constants vector layout
(C_RHO, C_G, C_CHORD, C_XQC, C_A, C_A0, C_CD0, C_KI, C_STALL, C_SCALE, C_CDA, C_SW, C_ST, C_AT,
 C_CDT, C_KIT, C_LT, C_IT, C_DW, C_M, C_MB, C_XBC, C_IB) = range(23)
N_CONST = 23

# kinematics buffer layout (one stage time): per panel block of P_SIZE, then the mass sums
(P_CX, P_CY, P_CZ, P_NX, P_NY, P_NZ, P_ESDX, P_ESDY, P_ESDZ, P_CDX, P_CDY, P_CDZ, P_ESAX,
 P_ESAY, P_ESAZ, P_CAX, P_CAY, P_CAZ, P_AC0, P_AC1, P_AN0, P_AN1, P_KC1, P_KN0, P_KN1, P_BC0,
 P_BC1, P_BN0, P_BN1, P_QD) = range(30)
P_SIZE = 30
K_ESY, K_ESZ = 2 * P_SIZE, 2 * P_SIZE + 1
(K_S1X, K_S1Z, K_S2X, K_S2Z, K_S3X, K_S3Z, K_PDOT, K_PCROSS, K_INERTIA, K_QD0) = range(
    2 * P_SIZE + 2, 2 * P_SIZE + 12)
K_SIZE = 2 * P_SIZE + 12
N_TRAJ = 11


def constants(params: ModelParams) -> np.ndarray:
    """The ``C_*`` constants vector of ``params``."""
    ac, geo = params.aircraft, params.geometry
    c = np.zeros(N_CONST)
    c[C_RHO], c[C_G], c[C_CHORD], c[C_XQC] = (ac.air_density_kgpm3, ac.gravity_mps2, geo.chord_m,
                                              geo.quarter_chord_x_m)
    c[C_A], c[C_A0], c[C_CD0], c[C_KI] = (ac.wing_lift_slope_per_rad, ac.zero_lift_angle_rad,
                                          ac.profile_drag, params.wing_induced_factor)
    c[C_STALL], c[C_SCALE], c[C_CDA], c[C_SW] = (ac.stall_angle_rad, params.stall_scale,
                                                 ac.fuselage_drag_area_m2, ac.wing_area_m2)
    c[C_ST], c[C_AT], c[C_CDT], c[C_KIT] = (ac.tail_area_m2, ac.tail_lift_slope_per_rad,
                                            ac.tail_profile_drag, params.tail_induced_factor)
    c[C_LT], c[C_IT] = ac.tail_arm_m, ac.tail_incidence_rad
    c[C_DW] = ac.downwash_gradient / ac.wing_lift_slope_per_rad
    c[C_M], c[C_MB], c[C_XBC] = ac.mass_kg, ac.body_mass_kg, geo.body_cg_x_m
    c[C_IB] = ac.body_pitch_inertia_kgm2
    return c


def model_arrays(params: ModelParams) -> tuple:
    """Constants and strip / mass-point arrays of ``params`` in the kernels' argument order."""
    geo = params.geometry
    n_in = int(np.sum(geo.strip_panel == 0))
    return (constants(params), geo.strip_span_m.astype(np.float64),
            geo.strip_width_m.astype(np.float64), geo.strip_panel.astype(np.int64), n_in,
            params.point_span_m.astype(np.float64), params.point_offset_m.astype(np.float64),
            params.point_mass_kg.astype(np.float64), params.point_panel.astype(np.int64))
