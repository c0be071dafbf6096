"""The 8-parameter sinusoidal wing kinematics of the paper, eqs. (1)-(3), and its design box.

DI(t)  = a_DI sin(2 pi t / p_DI)
TWi(t) = r_TWi + a_TWi sin(2 pi (t / p_DI + phase_TWi))
TWe(t) = r_TWe + a_TWe sin(2 pi (t / p_DI + phase_TWe))

Angles are radians, the period seconds, phases fractions of a period. The gene order used by
arrays everywhere in the project is ``GENE_NAMES``.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass

import numpy as np

from flap_sim.core.units import deg_to_rad

#: Gene order of every (N, 8) array in the project.
GENE_NAMES: tuple[str, ...] = (
    'dihedral_amplitude_rad',
    'period_s',
    'inner_twist_offset_rad',
    'inner_twist_amplitude_rad',
    'inner_twist_phase',
    'outer_twist_offset_rad',
    'outer_twist_amplitude_rad',
    'outer_twist_phase',
)

#: Short names at the command-line edge (degrees for angles), in gene order.
CLI_NAMES: tuple[str, ...] = (
    'a_di_deg', 'p_di_s', 'r_twi_deg', 'a_twi_deg', 'phase_twi', 'r_twe_deg', 'a_twe_deg',
    'phase_twe',
)

#: True where the gene is an angle (converted from degrees at the edges).
GENE_IS_ANGLE: tuple[bool, ...] = (True, False, True, True, False, True, True, False)

#: The paper's design box (section IV), SI units, in gene order.
DESIGN_LOWER = np.array([
    0.0, 0.2, deg_to_rad(-22.5), 0.0, 0.0, deg_to_rad(-22.5), 0.0, 0.0])
DESIGN_UPPER = np.array([
    deg_to_rad(45.0), 1.0, deg_to_rad(22.5), deg_to_rad(45.0), 1.0, deg_to_rad(22.5),
    deg_to_rad(45.0), 1.0])


@dataclass(frozen=True)
class WingKinematics:
    """One gait: the 8 sinusoid parameters (SI)."""

    dihedral_amplitude_rad: float
    period_s: float
    inner_twist_offset_rad: float = 0.0
    inner_twist_amplitude_rad: float = 0.0
    inner_twist_phase: float = 0.0
    outer_twist_offset_rad: float = 0.0
    outer_twist_amplitude_rad: float = 0.0
    outer_twist_phase: float = 0.0

    def __post_init__(self) -> None:
        """Reject non-finite values and a non-positive period (the box is checked separately)."""
        for name, value in zip(GENE_NAMES, astuple(self), strict=True):
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite, got {value!r}')
        if self.period_s <= 0.0:
            raise ValueError(f'period_s must be > 0, got {self.period_s!r}')

    def to_array(self) -> np.ndarray:
        """Return the 8 genes as a float64 array in ``GENE_NAMES`` order."""
        return np.array(astuple(self), dtype=np.float64)

    @classmethod
    def from_array(cls, genes: np.ndarray) -> WingKinematics:
        """Build from 8 genes in ``GENE_NAMES`` order."""
        values = np.asarray(genes, dtype=np.float64).reshape(-1)
        if values.shape != (8,):
            raise ValueError(f'expected 8 genes, got {values.shape[0]}')
        return cls(*(float(v) for v in values))

    def check_in_box(self) -> None:
        """Raise ``ValueError`` naming the first gene outside the paper's design box."""
        check_genes_in_box(self.to_array())


def check_genes_in_box(genes: np.ndarray, tolerance: float = 1e-12) -> None:
    """Raise ``ValueError`` naming the first gene of ``genes`` (8,) outside the design box."""
    values = np.asarray(genes, dtype=np.float64).reshape(-1)
    if values.shape != (8,):
        raise ValueError(f'expected 8 genes, got {values.shape[0]}')
    for i, name in enumerate(GENE_NAMES):
        v, lo, hi = values[i], DESIGN_LOWER[i], DESIGN_UPPER[i]
        if not math.isfinite(v) or v < lo - tolerance or v > hi + tolerance:
            raise ValueError(f'{name}={float(v)!r} outside the allowed range [{lo:.6g}, {hi:.6g}]')


def joint_angles(genes: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint angles, rates and accelerations (DI, TWi, TWe) at time ``t_s``; exact derivatives."""
    a_di, period, r_i, a_i, ph_i, r_e, a_e, ph_e = (float(v) for v in genes)
    w = 2.0 * math.pi / period
    args = (w * t_s, w * t_s + 2.0 * math.pi * ph_i, w * t_s + 2.0 * math.pi * ph_e)
    amps = (a_di, a_i, a_e)
    offs = (0.0, r_i, r_e)
    q = np.array([offs[k] + amps[k] * math.sin(args[k]) for k in range(3)])
    qd = np.array([amps[k] * w * math.cos(args[k]) for k in range(3)])
    qdd = np.array([-amps[k] * w * w * math.sin(args[k]) for k in range(3)])
    return q, qd, qdd
