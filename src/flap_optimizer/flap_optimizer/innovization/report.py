"""Written outputs of the analysis: summary.json, coefficients.csv and coefficients.md (Fig. 5).

Coefficients are ascending powers of speed in m/s. The CSV is in SI output units (radians),
like model.yaml; the Markdown tables use the paper's display units (degrees) so that they can be
read against the paper's own table, which is reproduced below ours.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from flap_controller.core.gait_model import default_unit
from flap_optimizer.innovization.front import MergedFront
from flap_optimizer.innovization.models import FitSettings, ParameterFits
from flap_optimizer.innovization.paper import (
    GRID_EVALUATIONS,
    GRID_LEVELS_PER_PARAMETER,
    PAPER_COEFFICIENTS,
    PAPER_EVALUATIONS_TOTAL,
    PAPER_MIN_POWER_SPEED_MPS,
    PAPER_MIN_POWER_W,
    display_unit,
    symbol,
)
from flap_sim.core.kinematics import GENE_IS_ANGLE, GENE_NAMES


def evaluation_counts(front: MergedFront) -> dict[str, Any]:
    """Evaluations spent by the runs, against the paper's and an exhaustive grid's."""
    per_run = {r.label: r.evaluations for r in front.runs}
    known = [n for n in per_run.values() if n is not None]
    total = int(sum(known))
    return {
        'per_run': per_run,
        'total': total,
        'runs_with_unknown_count': sum(1 for n in per_run.values() if n is None),
        'per_front_point': total / front.n_points if front.n_points and known else None,
        # NSGA-II's own runs (front extensions are numbered from EXTENSION_RUN = 100)
        'nsga2_total': int(sum(r.evaluations or 0 for r in front.runs if r.run < 100)),
        'grid_levels_per_parameter': GRID_LEVELS_PER_PARAMETER,
        'grid_evaluations': GRID_EVALUATIONS,
        'fraction_of_grid': total / GRID_EVALUATIONS,
        'orders_of_magnitude_below_grid': (math.log10(GRID_EVALUATIONS / total) if total
                                           else None),
        'paper_total': PAPER_EVALUATIONS_TOTAL,
    }


def build_summary(front: MergedFront, fits: dict[str, ParameterFits],
                  settings: FitSettings) -> dict[str, Any]:
    """Return the content of summary.json."""
    k = front.argmin_power
    return {
        'min_power_w': float(front.power_w[k]),
        'min_power_speed_mps': float(front.speed_mps[k]),
        'speed_min_mps': float(np.min(front.speed_mps)),
        'speed_max_mps': float(np.max(front.speed_mps)),
        'n_points': front.n_points,
        'branch_points': front.branch_counts(),
        'runs': [{'label': r.label, 'experiment': r.experiment, 'run': r.run, 'seed': r.seed,
                  'front_points': r.n_points, 'evaluations': r.evaluations,
                  'source': r.source} for r in front.runs],
        'gaps_mps': [list(g) for g in front.gaps],
        'paper': {'min_power_w': PAPER_MIN_POWER_W,
                  'min_power_speed_mps': PAPER_MIN_POWER_SPEED_MPS,
                  'evaluations_total': PAPER_EVALUATIONS_TOTAL},
        'evaluations': evaluation_counts(front),
        'selection': {'method': settings.method, 'max_degree': settings.max_degree,
                      'folds': settings.folds, 'repeats': settings.repeats,
                      'seed': settings.seed},
        'parameters': {
            name: {'degree': f.auto.degree, 'r2': _num(f.auto.r2),
                   'cv_rmse': _num(f.auto.cv_rmse), 'paper_degree': f.paper.requested_degree,
                   'paper_degree_used': f.paper.degree, 'paper_degree_r2': _num(f.paper.r2),
                   'paper_degree_cv_rmse': _num(f.paper.cv_rmse), 'unit': default_unit(name)}
            for name, f in fits.items()},
    }


def write_summary(summary: dict[str, Any], path: str | Path) -> Path:
    """Write ``summary`` as indented JSON (non-finite numbers as null)."""
    path = Path(path)
    path.write_text(json.dumps(summary, indent=2, allow_nan=False) + '\n', encoding='utf-8')
    return path


def write_merged_front_csv(front: MergedFront, path: str | Path) -> Path:
    """Write the merged Pareto set: genes (SI), speed_mps, power_w and the source run."""
    path = Path(path)
    with path.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow([*GENE_NAMES, 'speed_mps', 'power_w', 'run'])
        for genes, v, p, i in zip(front.genes, front.speed_mps, front.power_w, front.run_index,
                                  strict=True):
            writer.writerow([*(repr(float(g)) for g in genes), repr(float(v)), repr(float(p)),
                             front.runs[int(i)].label])
    return path


def write_coefficients_csv(fits: dict[str, ParameterFits], path: str | Path) -> Path:
    """Write both fits of every gene: SI output, ascending powers of speed (m/s)."""
    path = Path(path)
    width = 1 + max(max(f.auto.degree, f.paper.degree) for f in fits.values())
    with path.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(['parameter', 'symbol', 'unit', 'fit', 'degree', 'r2', 'cv_rmse',
                         *[f'c{i}' for i in range(width)]])
        for name, f in fits.items():
            for kind, fit in (('auto', f.auto), ('paper_degree', f.paper)):
                coef = [repr(float(c)) for c in fit.power_coefficients]
                writer.writerow([name, symbol(name), default_unit(name), kind, fit.degree,
                                 _fmt(fit.r2, '.6g'), _fmt(fit.cv_rmse, '.6g'),
                                 *coef, *[''] * (width - len(coef))])
    return path


def write_coefficients_md(front: MergedFront, fits: dict[str, ParameterFits],
                          summary: dict[str, Any], path: str | Path) -> Path:
    """Write the Markdown report: our Fig. 5 tables, fit quality, the paper's table, counts."""
    path = Path(path)
    ours = {n: _display_coefficients(n, f.auto.power_coefficients) for n, f in fits.items()}
    fixed = {n: _display_coefficients(n, f.paper.power_coefficients) for n, f in fits.items()}
    sel = summary['selection']
    rule = ('repeated k-fold cross-validation ({folds} folds x {repeats}) with the '
            'one-standard-error rule'.format(**sel) if sel['method'] == 'cv' else 'AICc')
    lines = [
        '# Innovization: each kinematic parameter as a polynomial of speed',
        '',
        f"Merged Pareto set: {front.n_points} points from {len(front.runs)} run(s), speed "
        f"{summary['speed_min_mps']:.2f}-{summary['speed_max_mps']:.2f} m/s; minimum power "
        f"{summary['min_power_w']:.2f} W at {summary['min_power_speed_mps']:.2f} m/s "
        f'(paper: {PAPER_MIN_POWER_W:g} W at {PAPER_MIN_POWER_SPEED_MPS:g} m/s).',
        '',
        'Coefficients multiply ascending powers of speed v in m/s. Units of the parameter: '
        'degrees for angles, seconds for the period, fractions of a period for phases '
        '(coefficients.csv and model.yaml hold the same polynomials in SI, radians).',
        '',
        f'## Ours, degree chosen automatically ({rule}, degrees 0-{sel["max_degree"]})',
        '',
        *_coefficient_table(ours),
        '',
        "## Ours, at the paper's fixed degrees",
        '',
        *_coefficient_table(fixed),
        '',
        '## Fit quality (R-squared on the Pareto set; CV RMSE in display units)',
        '',
        '| param | unit | auto degree | R2 | CV RMSE | paper degree | R2 | CV RMSE |',
        '| :---: | :---: | :---: | :---: | :---: | :---: | :---: | :---: |',
    ]
    for name, f in fits.items():
        scale = math.degrees(1.0) if GENE_IS_ANGLE[GENE_NAMES.index(name)] else 1.0
        paper_deg = (f'{f.paper.degree}' if f.paper.degree == f.paper.requested_degree
                     else f'{f.paper.degree} (capped from {f.paper.requested_degree})')
        lines.append(
            f'| {symbol(name)} | {display_unit(name)} | {f.auto.degree} | '
            f'{_fmt(f.auto.r2, ".3f")} | {_fmt(f.auto.cv_rmse * scale, ".3g")} | {paper_deg} | '
            f'{_fmt(f.paper.r2, ".3f")} | {_fmt(f.paper.cv_rmse * scale, ".3g")} |')
    ev = summary['evaluations']
    lines += [
        '',
        "## The paper's table (Fig. 5), for comparison",
        '',
        *_coefficient_table({n: np.array(PAPER_COEFFICIENTS[n]) for n in GENE_NAMES}),
        '',
        '## Evaluations against an exhaustive grid',
        '',
        f"Our runs spent {ev['total']:,} evaluations"
        + (f" ({ev['runs_with_unknown_count']} run(s) without a count)"
           if ev['runs_with_unknown_count'] else '')
        + f"; the paper's 6 runs about {PAPER_EVALUATIONS_TOTAL:,}. A grid of "
        f'{GRID_LEVELS_PER_PARAMETER} values per parameter over 8 parameters needs '
        f'{GRID_EVALUATIONS:,} evaluations'
        + (f", {ev['orders_of_magnitude_below_grid']:.1f} orders of magnitude more than ours."
           if ev['orders_of_magnitude_below_grid'] is not None else '.'),
        '',
    ]
    path.write_text('\n'.join(lines), encoding='utf-8')
    return path


def _display_coefficients(name: str, coef_si: np.ndarray) -> np.ndarray:
    scale = math.degrees(1.0) if GENE_IS_ANGLE[GENE_NAMES.index(name)] else 1.0
    return np.asarray(coef_si, dtype=np.float64) * scale


def _coefficient_table(table: dict[str, np.ndarray]) -> list[str]:
    width = max(len(c) for c in table.values())
    head = '| param | ' + ' | '.join(f'v^{i}' for i in range(width)) + ' |'
    rule = '| :---: |' + ' :---: |' * width
    rows = [head, rule]
    for name in GENE_NAMES:
        coef = list(table[name])
        cells = [f'{c:.3g}' for c in coef] + ['-'] * (width - len(coef))
        rows.append(f'| {symbol(name)} | ' + ' | '.join(cells) + ' |')
    return rows


def _num(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _fmt(value: float, spec: str) -> str:
    return format(value, spec) if math.isfinite(value) else 'n/a'
