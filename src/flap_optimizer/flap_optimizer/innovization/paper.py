"""Reference numbers of Doncieux's paper, for comparison with our results (never for fitting).

Fig. 5's coefficients are in the paper's display units: degrees for angles, seconds for the
period, fractions of a period for phases; powers of speed in m/s.
"""

from __future__ import annotations

import numpy as np

from flap_sim.core.kinematics import CLI_NAMES, GENE_IS_ANGLE, GENE_NAMES

#: Fig. 1: minimal energy consumption and the speed where it occurs.
PAPER_MIN_POWER_W = 24.0
PAPER_MIN_POWER_SPEED_MPS = 10.7

#: Section V: about 200,000 evaluations per run, 6 runs, against a 10-level grid on 8 genes.
PAPER_EVALUATIONS_PER_RUN = 200_000
PAPER_RUNS = 6
PAPER_EVALUATIONS_TOTAL = PAPER_EVALUATIONS_PER_RUN * PAPER_RUNS
GRID_LEVELS_PER_PARAMETER = 10
GRID_EVALUATIONS = GRID_LEVELS_PER_PARAMETER ** len(GENE_NAMES)

#: Section IV: desired speeds of the controller test (m/s), also the baseline targets.
PAPER_TARGET_SPEEDS_MPS = (8.0, 10.0, 11.0, 13.0, 15.0, 20.0, 25.0)

#: The paper's symbols, in gene order (for tables and plots).
PAPER_SYMBOLS: tuple[str, ...] = (
    'a_DI', 'p_DI', 'r_TWi', 'a_TWi', 'p_TWi', 'r_TWe', 'a_TWe', 'p_TWe')

#: Fig. 5, ascending powers of speed, paper display units, keyed by gene name.
PAPER_COEFFICIENTS: dict[str, tuple[float, ...]] = {
    'dihedral_amplitude_rad': (
        5.83e3, -2.85e3, 5.98e2, -7.03e1, 5.12e0, -2.40e-1, 7.25e-3, -1.36e-4, 1.46e-6,
        -6.73e-9),
    'period_s': (-3.89e0, 1.07e0, -9.68e-2, 4.09e-3, -8.27e-5, 6.45e-7),
    'inner_twist_offset_rad': (-1.16e2, 2.44e1, -2.07, 8.78e-2, -1.82e-3, 1.47e-5),
    'inner_twist_phase': (-2.89e-1, 2.10e-1, -1.35e-2, 3.58e-4, -3.39e-6),
    'inner_twist_amplitude_rad': (
        1.30e4, -6.60e3, 1.44e3, -1.76e2, 1.34e1, -6.57e-1, 2.09e-2, -4.14e-4, 4.66e-6,
        -2.28e-8),
    'outer_twist_offset_rad': (
        3.55e2, -1.38e2, 2.24e1, -1.94e0, 9.62e-2, -2.76e-3, 4.22e-5, -2.68e-7),
    'outer_twist_phase': (2.11e-2, 1.49e-1, -1.04e-2, 2.97e-4, -3.03e-6),
    'outer_twist_amplitude_rad': (3.00e2, -6.69e1, 5.94e0, -2.55e-1, 5.35e-3, -4.38e-5),
}

#: The paper's fixed degrees (chosen "until the match is visually satisfying").
PAPER_DEGREES: dict[str, int] = {name: len(c) - 1 for name, c in PAPER_COEFFICIENTS.items()}


def symbol(name: str) -> str:
    """Return the paper's symbol of gene ``name``."""
    return PAPER_SYMBOLS[GENE_NAMES.index(name)]


def display_unit(name: str) -> str:
    """Return the display unit of gene ``name``: ``deg``, ``s`` or ``1`` (phase fraction)."""
    i = GENE_NAMES.index(name)
    if GENE_IS_ANGLE[i]:
        return 'deg'
    return 's' if name == 'period_s' else '1'


def to_display(name: str, values_si: np.ndarray) -> np.ndarray:
    """Convert SI values of gene ``name`` to its display unit (radians -> degrees)."""
    values = np.asarray(values_si, dtype=np.float64)
    return np.degrees(values) if GENE_IS_ANGLE[GENE_NAMES.index(name)] else values


def cli_name(name: str) -> str:
    """Return the command-line (display-unit) name of gene ``name``."""
    return CLI_NAMES[GENE_NAMES.index(name)]
