"""The ``flap analyze`` pipeline: runs -> merged front -> per-parameter models -> report files.

Outputs in ``out_dir``: summary.json, merged_front.csv (the merged Pareto set), front.png
(Fig. 1), parameters.png (Fig. 2), coefficients.csv and coefficients.md (Fig. 5), model.yaml
(the gait model a controller loads with ``flap_controller.core.gait_model.load_gait_model``).

The degree of each polynomial is chosen by cross-validation on the front's genes, which says
how well a fit follows the points, not how its gaits fly. So when the candidates can be flown
(an ``evaluator``), the fits are made again with the degree capped at each of ``DEGREE_CAPS``
below ``FitSettings.max_degree``, each candidate model (single or piecewise, chosen as usual)
is flown at the same check speeds (``branches.check_speeds``), and a lower cap replaces the
cross-validated fits only when strictly more of its gaits fly level within the tolerance.
Measured on a demo front: degree 9 in the cruise branch flew 25 m/s at 22 m/s (11.9 %), the
fits capped at 7 flew each of the paper's seven speeds within 1.3 %.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from flap_controller.core.gait_model import AnyGaitModel, GaitModel
from flap_controller.core.gait_model_file import save_gait_model
from flap_optimizer.innovization.baseline import Evaluator
from flap_optimizer.innovization.branches import (
    check_speeds,
    choose_model,
    describe,
    flight_score,
    split_branches,
    sub_front,
)
from flap_optimizer.innovization.extend import EXTENSION_RUN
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

#: Degree caps tried below ``FitSettings.max_degree`` when the candidate models can be flown.
DEGREE_CAPS = (7, 5, 3)

#: Most subsets of one run per experiment flown against the model of all runs.
MAX_RUN_SUBSETS = 16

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
    exported model is the single fit or the piecewise one (``branches.choose_model``) and
    whether a lower degree cap than ``settings.max_degree`` flies better (``DEGREE_CAPS``).
    With an ``evaluator`` and several runs of an experiment, the models fitted on one run of
    each (``run_subsets``) are flown too, at the merged front's check speeds, and one of them
    replaces the model of all runs only when strictly more of its gaits fly level: runs of one
    experiment can converge on different gait families at the same speeds, and a fit through
    two families' genes flies neither's gait. The front files always describe every run; the
    fits, coefficients and parameters.png those of the runs the model was fitted on.
    """
    settings = settings or FitSettings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    front = merge_fronts(runs)
    LOG.info('merged front: %d points from %d run(s), %.2f-%.2f m/s', front.n_points,
             len(front.runs), front.speed_mps.min(), front.speed_mps.max())
    parts = split_branches(front)
    speeds = check_speeds(front, parts)
    fitted = _Fitted(front, speeds, *_best_candidate(front, parts, speeds, settings,
                                                     evaluator))
    runs_info = None
    subsets = run_subsets(runs) if evaluator is not None else []
    if subsets:
        assert evaluator is not None
        fitted, runs_info = _choose_runs(fitted, subsets, settings, evaluator)
    best, model_front = fitted.best, fitted.front
    settings, fits, model_single, chosen, choice = (best.settings, best.fits, best.single,
                                                    best.chosen, best.choice)
    summary = build_summary(front, fits, settings)
    summary['branches'] = describe(front, parts)
    summary['model_choice'] = choice
    summary['degree_cap'] = _degree_cap_info(fitted.candidates, best, fitted.speeds.size)
    if runs_info is not None:
        summary['model_runs'] = runs_info
    LOG.info('%d branch(es); model: %s (%s); %s', len(parts), choice['chosen'], choice['reason'],
             summary['degree_cap']['reason'])
    files = {
        'summary.json': write_summary(summary, out / 'summary.json'),
        'merged_front.csv': write_merged_front_csv(front, out / 'merged_front.csv'),
        'front.png': plot_front(front, out / 'front.png'),
        'parameters.png': plot_parameters(model_front, fits, out / 'parameters.png'),
        'coefficients.csv': write_coefficients_csv(fits, out / 'coefficients.csv'),
        'coefficients.md': write_coefficients_md(model_front, fits, summary,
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


def run_subsets(runs: Sequence[RunFront]) -> list[list[RunFront]]:
    """The subsets of ``runs`` with one optimizer run of each experiment that has several
    (every choice; experiments with one run and the continuation's runs, numbered from
    ``EXTENSION_RUN``, are in all of them); empty when no experiment has several runs or
    there would be more than ``MAX_RUN_SUBSETS``."""
    groups: dict[str, list[RunFront]] = {}
    kept: list[RunFront] = []
    for r in runs:
        if r.run >= EXTENSION_RUN:
            kept.append(r)
        else:
            groups.setdefault(r.experiment, []).append(r)
    several = [g for g in groups.values() if len(g) > 1]
    if not several:
        return []
    single = [g[0] for g in groups.values() if len(g) == 1]
    count = math.prod(len(g) for g in several)
    if count > MAX_RUN_SUBSETS:
        LOG.info('%d subsets of one run per experiment: more than %d, not tried', count,
                 MAX_RUN_SUBSETS)
        return []
    return [sorted([*choice, *single, *kept], key=lambda r: (r.experiment, r.run))
            for choice in itertools.product(*several)]


def _choose_runs(fitted: _Fitted, subsets: Sequence[Sequence[RunFront]],
                 settings: FitSettings, evaluator: Evaluator) -> tuple[_Fitted, dict[str, Any]]:
    """The model of all runs (``fitted``) against those of ``subsets``, each flown at the
    merged front's check speeds: a subset's replaces it only with a strictly higher score."""
    speeds = fitted.speeds
    all_score = (fitted.best.score if fitted.best.score is not None  # flown at these speeds
                 else flight_score(fitted.best.chosen, speeds, evaluator))
    tried: list[dict[str, Any]] = [{'runs': 'all', 'score': all_score}]
    chosen, chosen_score, chosen_runs = fitted, all_score, None
    for subset in subsets:
        sub = merge_fronts(subset)
        sub_parts = split_branches(sub)
        sub_speeds = check_speeds(sub, sub_parts)
        cand = _Fitted(sub, sub_speeds,
                       *_best_candidate(sub, sub_parts, sub_speeds, settings, evaluator))
        score = flight_score(cand.best.chosen, speeds, evaluator)
        labels = [r.label for r in subset]
        tried.append({'runs': labels, 'score': score})
        LOG.info("model of %s: %.0f%% of the merged front's %d check speeds level",
                 ', '.join(labels), 100 * score, speeds.size)
        if score > chosen_score:
            chosen, chosen_score, chosen_runs = cand, score, labels
    scores = ', '.join(f"{'+'.join(t['runs'])} {t['score']:.0%}" for t in tried[1:])
    why = (f"share of the merged front's {speeds.size} check speeds flown level within the "
           f'tolerance: all runs {all_score:.0%}, {scores}')
    info = {'chosen': 'all' if chosen_runs is None else chosen_runs, 'candidates': tried,
            'reason': (f'the model of all runs: no subset flies more ({why})'
                       if chosen_runs is None else
                       f'the model of {", ".join(chosen_runs)}: it flies more ({why})')}
    LOG.info('model runs: %s', info['reason'])
    return chosen, info


@dataclass(frozen=True)
class _Fitted:
    """A front, its check speeds, its candidates by degree cap and the best."""

    front: MergedFront
    speeds: np.ndarray
    best: _Candidate
    candidates: list[_Candidate]


@dataclass(frozen=True)
class _Candidate:
    """The fits at one degree cap, the model they give, and how it flew."""

    settings: FitSettings
    fits: dict[str, ParameterFits]
    single: GaitModel
    chosen: AnyGaitModel
    choice: dict[str, Any]
    score: float | None  # share of the check speeds flown level within tolerance; None unflown


def _best_candidate(front: MergedFront, parts: Sequence[np.ndarray], speeds: np.ndarray,
                    settings: FitSettings, evaluator: Evaluator | None
                    ) -> tuple[_Candidate, list[_Candidate]]:
    """The candidate at each degree cap (``DEGREE_CAPS`` below the default, when flown) and
    the one kept: a lower cap only when it flies strictly more of ``speeds``."""
    caps = [settings.max_degree] + ([c for c in DEGREE_CAPS if c < settings.max_degree]
                                    if evaluator is not None else [])
    candidates = [_candidate(front, parts, speeds, replace(settings, max_degree=cap), evaluator)
                  for cap in caps]
    best = candidates[0]
    for cand in candidates[1:]:
        if cand.score is not None and best.score is not None and cand.score > best.score:
            best = cand
    return best, candidates


def _candidate(front: MergedFront, parts: Sequence[np.ndarray], speeds: np.ndarray,
               settings: FitSettings, evaluator: Evaluator | None) -> _Candidate:
    fits = fit_parameters(front, settings)
    single = gait_model_from_fits(front, fits, settings)
    pieces = [single] if len(parts) == 1 else [
        gait_model_from_fits(sub, fit_parameters(sub, settings), settings)
        for sub in (sub_front(front, b) for b in parts)]
    chosen, choice = choose_model(single, pieces, speeds, evaluator)
    score = choice.get(f"score_{choice['chosen']}")
    if score is None and evaluator is not None:
        score = flight_score(chosen, speeds, evaluator)
    LOG.info('degree cap %d: %s model%s', settings.max_degree, choice['chosen'],
             '' if score is None else f', {score:.0%} of {speeds.size} check speeds level')
    return _Candidate(settings, fits, single, chosen, choice, score)


def _degree_cap_info(candidates: Sequence[_Candidate], best: _Candidate,
                     n_speeds: int) -> dict[str, Any]:
    """summary.json's account of the degree caps tried and the one kept."""
    cap = best.settings.max_degree
    if len(candidates) == 1:
        return {'chosen': cap, 'candidates': [{'max_degree': cap, 'score': best.score}],
                'reason': f'degree cap {cap} (no flight check, so no lower cap was tried)'}
    tried = ', '.join(f'{c.settings.max_degree}: {c.score:.0%}' for c in candidates)
    default = candidates[0].settings.max_degree
    why = ('no lower cap flies more of them' if best is candidates[0]
           else f'it flies more of them than the cross-validated degrees up to {default}')
    return {'chosen': cap, 'candidates': [{'max_degree': c.settings.max_degree,
                                           'model': c.choice['chosen'], 'score': c.score}
                                          for c in candidates],
            'reason': f'degree cap {cap}: {why} (share of {n_speeds} check speeds flown level '
                      f'within the tolerance, by cap: {tried})'}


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
