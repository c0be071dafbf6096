"""Per-parameter polynomial models of speed over the merged Pareto set (Fig. 2 and Fig. 5).

Each of the 8 genes is regressed on speed twice: with a degree chosen automatically
(``polyfit.select_degree``) and with the paper's fixed degree, so the two can be compared on
R-squared and cross-validated error. The automatic fits become the exported ``GaitModel``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from flap_controller.core.gait_model import GaitModel, ParameterModel, default_unit
from flap_optimizer.innovization.front import MergedFront
from flap_optimizer.innovization.paper import PAPER_DEGREES
from flap_optimizer.innovization.polyfit import (
    DEFAULT_MAX_DEGREE,
    DegreeSelection,
    PolyFit,
    fit_polynomial,
    select_degree,
)
from flap_sim.core.kinematics import GENE_NAMES

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class ParameterFits:
    """The fits of one gene: automatic degree, paper degree, and the degree search."""

    name: str
    auto: PolyFit
    paper: PolyFit
    selection: DegreeSelection


@dataclass(frozen=True)
class FitSettings:
    """How models are selected and scored; defaults are the analysis defaults."""

    method: str = 'cv'
    max_degree: int = DEFAULT_MAX_DEGREE
    folds: int = 5
    repeats: int = 3
    seed: int = 0

    def __post_init__(self) -> None:
        """Validate every field."""
        if self.method not in ('cv', 'aicc'):
            raise ValueError(f"method must be 'cv' or 'aicc', got {self.method!r}")
        if not 0 <= self.max_degree <= 20:
            raise ValueError(f'max_degree={self.max_degree} outside the allowed range [0, 20]')
        if not 2 <= self.folds <= 100:
            raise ValueError(f'folds={self.folds} outside the allowed range [2, 100]')
        if not 1 <= self.repeats <= 100:
            raise ValueError(f'repeats={self.repeats} outside the allowed range [1, 100]')


def fit_parameters(front: MergedFront,
                   settings: FitSettings | None = None) -> dict[str, ParameterFits]:
    """Fit every gene of ``front`` as a polynomial of speed, automatic and paper degree.

    Returns a dictionary in ``GENE_NAMES`` order.
    """
    settings = settings or FitSettings()
    speed = front.speed_mps
    fits: dict[str, ParameterFits] = {}
    for i, name in enumerate(GENE_NAMES):
        y = front.genes[:, i]
        selection = select_degree(speed, y, method=settings.method,
                                  max_degree=settings.max_degree, label=name,
                                  folds=settings.folds, repeats=settings.repeats,
                                  seed=settings.seed)
        auto = fit_polynomial(speed, y, selection.degree, label=name, cv_folds=settings.folds,
                              cv_repeats=settings.repeats, seed=settings.seed)
        paper = fit_polynomial(speed, y, PAPER_DEGREES[name],
                               label=f'{name} (paper degree)', cv_folds=settings.folds,
                               cv_repeats=settings.repeats, seed=settings.seed)
        LOG.info('%s: degree %d (%s), R2 %.3f, CV RMSE %.3g; paper degree %d: R2 %.3f, '
                 'CV RMSE %.3g', name, auto.degree, settings.method, auto.r2, auto.cv_rmse,
                 paper.degree, paper.r2, paper.cv_rmse)
        fits[name] = ParameterFits(name=name, auto=auto, paper=paper, selection=selection)
    return fits


def gait_model_from_fits(front: MergedFront, fits: dict[str, ParameterFits],
                         settings: FitSettings | None = None) -> GaitModel:
    """Build the exportable ``GaitModel`` from the automatic fits."""
    settings = settings or FitSettings()
    params = {}
    for name in GENE_NAMES:
        fit = fits[name].auto
        params[name] = ParameterModel(degree=fit.degree,
                                      coefficients=tuple(fit.power_coefficients),
                                      unit=default_unit(name), r2=fit.r2, cv_rmse=fit.cv_rmse)
    lo, hi = float(np.min(front.speed_mps)), float(np.max(front.speed_mps))
    metadata = {
        'selection': {'method': settings.method, 'max_degree': settings.max_degree,
                      'folds': settings.folds, 'repeats': settings.repeats,
                      'seed': settings.seed,
                      'rule': ('k-fold CV, one-standard-error rule' if settings.method == 'cv'
                               else 'AICc')},
        'n_points': front.n_points,
        'runs': [r.label for r in front.runs],
    }
    return GaitModel(speed_domain_mps=(lo, hi), parameters=params, metadata=metadata)
