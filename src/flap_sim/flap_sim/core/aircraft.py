"""Aircraft parameters (frozen dataclasses), their YAML loader and the derived wing geometry.

Two inconsistencies of the published data are settled as docs/physics.md sets out:

* span 1.93 m and area 0.407 m^2 give b^2/S = 9.15, not the stated aspect ratio 8.5. The
  geometry (chord, strip areas) uses b and S; ``aspect_ratio`` = 8.5 appears only in the
  lift-slope factor 2 pi AR / (AR + 2) and in the induced-drag factor 1 / (pi e AR).
* the published masses add to 1.353 kg, not 1.3 kg. The total is kept at 1.3 kg: 0.2 kg per
  half-wing, 0.038 kg of tail (lumped in the body), the rest (0.862 kg) fuselage.

Geometry conventions (body frame, origin = reference point = system CG with the wings at
DI = 0 and zero twist; x forward, y left, z up): the wing is rectangular (chord S / b), its
quarter-chord line lies along y at x = ``cg_behind_quarter_chord_m`` (the CG is behind it), z = 0;
the shoulder hinge is the body x-axis, both panels twist about the quarter-chord line; the tail's
aerodynamic centre is ``tail_arm_m`` behind the CG at wing height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flap_sim.core.checks import check_float, check_int, check_keys


@dataclass(frozen=True)
class Aircraft:
    """Every parameter of the flapping-wing model of docs/physics.md (SI units), with its default.

    Attributes
    ----------
    span_m, wing_area_m2 : geometry of the (rectangular) wing.
    aspect_ratio : used only in the lift slope and induced drag (see module docstring).
    mass_kg, half_wing_mass_kg : total mass and the mass of one half-wing.
    body_pitch_inertia_kgm2 : fuselage + tail pitch inertia about the reference point.
    cg_behind_quarter_chord_m : distance of the system CG behind the wing quarter-chord.
    wrist_fraction : inner panel span as a fraction of the half-span.
    strips_per_panel : strips per panel (2 panels per half-wing).
    lift_slope_per_rad : None = 2 pi AR / (AR + 2) (5.09 /rad).
    zero_lift_angle_rad, profile_drag, oswald_efficiency : strip polar.
    stall_angle_rad, stall_width_rad : centre and 10-90 % width of the logistic blend from the
        attached polar to the flat plate (C_L = sin 2a, C_D = c_d0 + 2 sin^2 a).
    fuselage_drag_area_m2 : C_D A of the fuselage, applied at the reference point.
    tail_area_m2, tail_aspect_ratio, tail_arm_m, tail_incidence_rad, tail_profile_drag : tail.
    downwash_gradient : epsilon = (downwash_gradient / a) C_L,wing(t) (instantaneous wing lift).
    air_density_kgpm3, gravity_mps2 : environment.
    """

    span_m: float = 1.93
    wing_area_m2: float = 0.407
    aspect_ratio: float = 8.5
    mass_kg: float = 1.3
    half_wing_mass_kg: float = 0.2
    body_pitch_inertia_kgm2: float = 0.05
    cg_behind_quarter_chord_m: float = 0.017
    wrist_fraction: float = 0.5
    strips_per_panel: int = 5
    lift_slope_per_rad: float | None = None
    zero_lift_angle_rad: float = math.radians(-2.0)
    profile_drag: float = 0.02
    oswald_efficiency: float = 0.9
    stall_angle_rad: float = math.radians(12.0)
    stall_width_rad: float = math.radians(2.0)
    fuselage_drag_area_m2: float = 0.003
    tail_area_m2: float = 0.06
    tail_aspect_ratio: float = 4.0
    tail_arm_m: float = 0.5
    tail_incidence_rad: float = math.radians(0.40)
    tail_profile_drag: float = 0.02
    downwash_gradient: float = 0.38
    air_density_kgpm3: float = 1.225
    gravity_mps2: float = 9.81

    def __post_init__(self) -> None:
        """Validate every field; errors name the field and the allowed range."""
        check_float('span_m', self.span_m, 0.05, 20.0)
        check_float('wing_area_m2', self.wing_area_m2, 1e-3, 20.0)
        check_float('aspect_ratio', self.aspect_ratio, 1.0, 40.0)
        check_float('mass_kg', self.mass_kg, 0.01, 100.0)
        check_float('half_wing_mass_kg', self.half_wing_mass_kg, 0.0, 0.45 * self.mass_kg)
        check_float('body_pitch_inertia_kgm2', self.body_pitch_inertia_kgm2, 1e-5, 100.0)
        check_float('cg_behind_quarter_chord_m', self.cg_behind_quarter_chord_m, -0.5, 0.5)
        check_float('wrist_fraction', self.wrist_fraction, 0.05, 0.95)
        object.__setattr__(self, 'strips_per_panel',
                           check_int('strips_per_panel', self.strips_per_panel, 1, 100))
        if self.lift_slope_per_rad is not None:
            check_float('lift_slope_per_rad', self.lift_slope_per_rad, 0.1, 10.0)
        check_float('zero_lift_angle_rad', self.zero_lift_angle_rad, -0.2, 0.2)
        check_float('profile_drag', self.profile_drag, 0.0, 1.0)
        check_float('oswald_efficiency', self.oswald_efficiency, 0.1, 1.0)
        check_float('stall_angle_rad', self.stall_angle_rad, 0.05, 0.6)
        check_float('stall_width_rad', self.stall_width_rad, 1e-3, 0.3)
        check_float('fuselage_drag_area_m2', self.fuselage_drag_area_m2, 0.0, 1.0)
        check_float('tail_area_m2', self.tail_area_m2, 0.0, 5.0)
        check_float('tail_aspect_ratio', self.tail_aspect_ratio, 0.5, 20.0)
        check_float('tail_arm_m', self.tail_arm_m, 0.0, 5.0)
        check_float('tail_incidence_rad', self.tail_incidence_rad, -0.3, 0.3)
        check_float('tail_profile_drag', self.tail_profile_drag, 0.0, 1.0)
        check_float('downwash_gradient', self.downwash_gradient, 0.0, 1.0)
        check_float('air_density_kgpm3', self.air_density_kgpm3, 0.0, 10.0)
        check_float('gravity_mps2', self.gravity_mps2, 0.0, 100.0)

    @property
    def chord_m(self) -> float:
        """Wing chord S / b (rectangular wing)."""
        return self.wing_area_m2 / self.span_m

    @property
    def wing_lift_slope_per_rad(self) -> float:
        """Strip lift slope a = 2 pi AR / (AR + 2) unless set explicitly."""
        if self.lift_slope_per_rad is not None:
            return self.lift_slope_per_rad
        return 2.0 * math.pi * self.aspect_ratio / (self.aspect_ratio + 2.0)

    @property
    def tail_lift_slope_per_rad(self) -> float:
        """Tail lift slope 2 pi AR_t / (AR_t + 2)."""
        return 2.0 * math.pi * self.tail_aspect_ratio / (self.tail_aspect_ratio + 2.0)

    @property
    def body_mass_kg(self) -> float:
        """Fuselage + tail mass (everything but the two half-wings)."""
        return self.mass_kg - 2.0 * self.half_wing_mass_kg

    @property
    def weight_n(self) -> float:
        """Total weight m g."""
        return self.mass_kg * self.gravity_mps2


@dataclass(frozen=True)
class WingGeometry:
    """Strip layout of one (left) half-wing, derived from an ``Aircraft``.

    Arrays are per strip, inner panel first. Each strip's mass is two point masses m/2 at
    chordwise offsets c/4 +- c/(2 sqrt 3) aft of the quarter chord: their centre is the mid-chord
    and their chordwise inertia is exactly m c^2 / 12.
    """

    quarter_chord_x_m: float
    chord_m: float
    strip_span_m: np.ndarray  # spanwise position of each strip centre (n,)
    strip_width_m: np.ndarray  # (n,)
    strip_panel: np.ndarray  # 0 inner, 1 outer (n,)
    strip_mass_kg: np.ndarray  # (n,)
    mass_offsets_m: tuple[float, float]  # chordwise offsets (aft of quarter chord) of the pair
    body_cg_x_m: float  # fuselage + tail CG x (so that the system CG is the origin)


def wing_geometry(aircraft: Aircraft) -> WingGeometry:
    """Derive the strip layout and the body CG position from ``aircraft``."""
    half = 0.5 * aircraft.span_m
    wrist = aircraft.wrist_fraction * half
    n = aircraft.strips_per_panel
    edges_in = np.linspace(0.0, wrist, n + 1)
    edges_out = np.linspace(wrist, half, n + 1)
    centres = np.concatenate([0.5 * (edges_in[1:] + edges_in[:-1]),
                              0.5 * (edges_out[1:] + edges_out[:-1])])
    widths = np.concatenate([np.diff(edges_in), np.diff(edges_out)])
    panel = np.concatenate([np.zeros(n, dtype=np.int64), np.ones(n, dtype=np.int64)])
    masses = aircraft.half_wing_mass_kg * widths / half
    c = aircraft.chord_m
    x_qc = aircraft.cg_behind_quarter_chord_m
    offsets = (0.25 * c - c / (2.0 * math.sqrt(3.0)), 0.25 * c + c / (2.0 * math.sqrt(3.0)))
    wing_moment_x = 2.0 * aircraft.half_wing_mass_kg * (x_qc - 0.25 * c)
    body_cg_x = -wing_moment_x / aircraft.body_mass_kg
    return WingGeometry(x_qc, c, centres, widths, panel, masses, offsets, body_cg_x)


def aircraft_from_mapping(values: dict[str, Any]) -> Aircraft:
    """Build an ``Aircraft`` from a mapping; unknown keys raise ``ValueError``."""
    check_keys('aircraft', values, (f.name for f in fields(Aircraft)))
    return Aircraft(**values)


def load_aircraft(path: str | Path | None = None) -> Aircraft:
    """Load an ``Aircraft`` from a YAML file (``None``: the defaults).

    The file holds a mapping of ``Aircraft`` field names, optionally under a top-level
    ``aircraft:`` key. Unknown keys are errors.
    """
    if path is None:
        return Aircraft()
    with open(path, encoding='utf-8') as handle:
        data = yaml.safe_load(handle) or {}
    if not isinstance(data, dict):
        raise ValueError(f'{path}: expected a mapping of aircraft parameters')
    if set(data) == {'aircraft'}:
        data = data['aircraft'] or {}
    return aircraft_from_mapping(dict(data))
