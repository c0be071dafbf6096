"""The ``flap analyze`` pipeline: runs -> merged front -> per-parameter models -> report files.

Outputs in ``out_dir``: summary.json, merged_front.csv (the merged Pareto set), front.png
(Fig. 1), parameters.png (Fig. 2), coefficients.csv and coefficients.md (Fig. 5), model.yaml
(the gait model a controller loads with ``flap_controller.core.gait_model.load_gait_model``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from flap_controller.core.gait_model import AnyGaitModel
from flap_controller.core.gait_model_file import save_gait_model
from flap_optimizer.innovization.baseline import Evaluator
from flap_optimizer.innovization.branches import (
    check_speeds,
    choose_model,
    describe,
    split_branches,
    sub_front,
)
from flap_optimizer.innovization.figures import plot_front, plot_parameters
from flap_optimizer.innovization.front import MergedFront, merge_fronts
from flap_optimizer.innovization.models import (
    FitSettings,
    ParameterFits,
    fit_parameters,
    gait_model_from_fits,
)
from flap_optimizer.innovization.report import (
    build_summary,
    write_coefficients_csv,
    write_coefficients_md,
    write_merged_front_csv,
    write_summary,
)
from flap_optimizer.innovization.runs import RunFront, discover

LOG = logging.getLogger(__name__)

#: Names of the files ``analyze`` writes.
OUTPUT_FILES = ('summary.json', 'merged_front.csv', 'front.png', 'parameters.png',
                'coefficients.csv', 'coefficients.md', 'model.yaml')


@dataclass(frozen=True)
class AnalysisResult:
    """Everything ``analyze`` computed, and where it wrote it."""

    front: MergedFront
    fits: dict[str, ParameterFits]
    model: AnyGaitModel
    summary: dict[str, Any]
    files: dict[str, Path]


def analyze_runs(runs: Sequence[RunFront], out_dir: str | Path,
                 settings: FitSettings | None = None,
                 evaluator: Evaluator | None = None) -> AnalysisResult:
    """Merge ``runs``, fit the models and write every output file into ``out_dir``.

    The front is split into branches (``branches.split_branches``); with more than one, each
    branch is fitted too, and ``evaluator`` (the batch engine) decides by flying whether the
    exported model is the single fit or the piecewise one (``branches.choose_model``).
    """
    settings = settings or FitSettings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    front = merge_fronts(runs)
    LOG.info('merged front: %d points from %d run(s), %.2f-%.2f m/s', front.n_points,
             len(front.runs), front.speed_mps.min(), front.speed_mps.max())
    fits = fit_parameters(front, settings)
    model = gait_model_from_fits(front, fits, settings)
    summary = build_summary(front, fits, settings)
    parts = split_branches(front)
    pieces = [model] if len(parts) == 1 else [
        gait_model_from_fits(sub, fit_parameters(sub, settings), settings)
        for sub in (sub_front(front, b) for b in parts)]
    model_single = model
    chosen, choice = choose_model(model, pieces, check_speeds(front, parts), evaluator)
    summary['branches'] = describe(front, parts)
    summary['model_choice'] = choice
    LOG.info('%d branch(es); model: %s (%s)', len(parts), choice['chosen'], choice['reason'])
    files = {
        'summary.json': write_summary(summary, out / 'summary.json'),
        'merged_front.csv': write_merged_front_csv(front, out / 'merged_front.csv'),
        'front.png': plot_front(front, out / 'front.png'),
        'parameters.png': plot_parameters(front, fits, out / 'parameters.png'),
        'coefficients.csv': write_coefficients_csv(fits, out / 'coefficients.csv'),
        'coefficients.md': write_coefficients_md(front, fits, summary,
                                                 out / 'coefficients.md'),
    }
    save_gait_model(chosen, out / 'model.yaml')
    files['model.yaml'] = out / 'model.yaml'
    if chosen is not model_single:
        save_gait_model(model_single, out / 'model_single_fit.yaml')
        files['model_single_fit.yaml'] = out / 'model_single_fit.yaml'
    LOG.info('minimum power %.2f W at %.2f m/s; wrote %s', summary['min_power_w'],
             summary['min_power_speed_mps'], out)
    return AnalysisResult(front=front, fits=fits, model=chosen, summary=summary, files=files)


def analyze(paths: Sequence[str | Path], out_dir: str | Path,
            settings: FitSettings | None = None,
            speed_range: tuple[float, float] | None = None,
            power_range: tuple[float, float] | None = None,
            evaluator: Evaluator | None = None) -> AnalysisResult:
    """Discover runs under ``paths`` (run dirs, parents, bags) and analyse them.

    ``speed_range`` and ``power_range`` = (lo, hi) keep only the runs' points inside that box
    of objective space: one piece of a piecewise model (one family of gaits) is fitted on its
    own branch of the front. Near 10 m/s two families fly the same speeds at 30 W and 190 W,
    so a speed range alone cannot separate them.
    """
    runs = discover(paths)
    LOG.info('found %d run(s): %s', len(runs), ', '.join(r.label for r in runs))
    box = [(r, name) for r, name in ((speed_range, 'speed'), (power_range, 'power'))
           if r is not None]
    for (lo, hi), name in box:
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
            raise ValueError(f'{name} range [{lo}, {hi}] must be finite with 0 <= lo < hi')
    if box:
        kept = []
        for r in runs:
            inside = np.ones(r.speed_mps.shape, dtype=bool)
            for (lo, hi), name in box:
                values = r.speed_mps if name == 'speed' else r.power_w
                inside &= (values >= lo) & (values <= hi)
            if inside.any():
                kept.append(replace(r, genes=r.genes[inside], speed_mps=r.speed_mps[inside],
                                    power_w=r.power_w[inside]))
        if not kept:
            raise ValueError('no front point inside ' + ' and '.join(
                f'{name} [{lo:g}, {hi:g}]' for (lo, hi), name in box))
        runs = kept
    return analyze_runs(runs, out_dir, settings, evaluator)
