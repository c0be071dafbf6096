"""Quasi-steady section polar: attached-flow line blended smoothly into the flat plate.

Plain-math scalar functions: the reference model calls them as they are, the batch engines
compile the very same source with numba (``blended_polar`` is registered as jittable, so the
lane kernel inlines it too), so all share one definition of the aerodynamics.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable


def stall_scale_rad(stall_width_rad: float) -> float:
    """Logistic scale k whose 10-90 % transition width is ``stall_width_rad`` (w = 2 ln 9 k)."""
    return stall_width_rad / (2.0 * math.log(9.0))


def section_coefficients(alpha_rad: float, sin_alpha: float, cos_alpha: float,
                         lift_slope_per_rad: float, zero_lift_angle_rad: float,
                         profile_drag: float, induced_factor: float, stall_angle_rad: float,
                         stall_scale: float) -> tuple[float, float]:
    """Lift and drag coefficients at angle of attack ``alpha_rad``.

    Attached flow: C_L = a (alpha - alpha_0), C_D = c_d0 + K C_L^2 (K = 1 / (pi e AR)).
    Separated (flat plate): C_L = sin 2 alpha, C_D = c_d0 + 2 sin^2 alpha. The two are blended by
    sigma = 1 / (1 + exp(-(|alpha| - alpha_stall) / k)). The blend is continuous with continuous
    derivatives except a jump of order exp(-alpha_stall / k) ~ 1e-11 in d sigma / d alpha at
    alpha = 0, far below anything an optimizer can see. ``sin_alpha`` and ``cos_alpha`` are passed
    in (the caller has them from the velocity components) to avoid recomputing trigonometry.

    Returns
    -------
    (C_L, C_D)
    """
    sigma = 1.0 / (1.0 + math.exp(-(abs(alpha_rad) - stall_angle_rad) / stall_scale))
    return blended_polar(alpha_rad, sin_alpha, cos_alpha, lift_slope_per_rad,
                         zero_lift_angle_rad, profile_drag, induced_factor, sigma)


@register_jitable(inline='always')
def blended_polar(alpha_rad: float, sin_alpha: float, cos_alpha: float,
                  lift_slope_per_rad: float, zero_lift_angle_rad: float, profile_drag: float,
                  induced_factor: float, sigma: float) -> tuple[float, float]:
    """(C_L, C_D) of ``section_coefficients`` for a given stall blend weight ``sigma``.

    Every kernel evaluates the polar with this one function, the lane kernel with its own
    vectorizable exp for sigma, in float64 or in float32: it holds no literal constant (2 x is
    written x + x, the same bits), so float32 arguments keep it in float32.
    """
    cl_lin = lift_slope_per_rad * (alpha_rad - zero_lift_angle_rad)
    cd_lin = profile_drag + induced_factor * cl_lin * cl_lin
    sin_cos = sin_alpha * cos_alpha
    sin_sq = sin_alpha * sin_alpha
    cl_plate = sin_cos + sin_cos
    cd_plate = profile_drag + (sin_sq + sin_sq)
    return (cl_lin + sigma * (cl_plate - cl_lin), cd_lin + sigma * (cd_plate - cd_lin))
