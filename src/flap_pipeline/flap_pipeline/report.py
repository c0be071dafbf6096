"""``flap report``: one Markdown report of a whole pipeline run, beside the paper's numbers.

It reads only files the earlier stages wrote (no ROS): ``optimize/`` (run directories with
``run.json``, ``archive.csv``, ``hypervolume.png``), ``analysis/`` (``summary.json``, figures,
``coefficients.md``), ``fly/`` (``speed_table.csv``, ``speed_traces.png``), ``transitions/``
(``transitions.png`` and its tables) and, when present, ``baseline/``, ``calibration/``
(``flap calibrate``: the model the flights use) and ``fly_uncalibrated/`` (the same flights
with the uncalibrated model); the search stages' sections (gait families, continuation,
branches, front check, closed loop) are in ``report_search``. A stage that is missing is named
in the report rather than silently skipped.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path

from flap_pipeline import report_flight, report_search
from flap_pipeline.readers import fmt, image, read_csv, read_json

LOG = logging.getLogger(__name__)

#: The paper's figures (Doncieux, section IV and V).
PAPER_MIN_POWER_W = 24.0
PAPER_MIN_POWER_SPEED_MPS = 10.7
PAPER_SPEED_TABLE = {  # desired m/s -> (mean m/s, abs error %)
    8.0: (10.15, 27.0), 10.0: (10.64, 6.4), 11.0: (11.23, 2.0), 13.0: (13.45, 3.5),
    15.0: (15.39, 2.6), 20.0: (17.61, 12.0), 25.0: (33.94, 36.0)}
PAPER_EVALUATIONS_PER_RUN = 200_000
PAPER_RUNS = 6
EXHAUSTIVE_GRID = 10 ** 8


def _count_rows(path: Path) -> int:
    try:
        with open(path, 'rb') as f:
            return max(sum(1 for _ in f) - 1, 0)
    except OSError:
        return 0


def _include(lines: list[str], path: Path) -> None:
    if path.is_file():
        lines.extend(path.read_text().rstrip().splitlines())
        lines.append('')


def _optimization_section(lines: list[str], out: Path, root: Path) -> int:
    runs = sorted(p.parent for p in (root / 'optimize').rglob('run.json'))
    lines.append('## 1. Optimization (NSGA-II)')
    lines.append('')
    if not runs:
        lines.append('*No optimization runs found under `optimize/`.*')
        lines.append('')
        return 0
    lines.append('| experiment | run | seed | generations | population | evaluations | '
                 'eval time s | algorithm time s |')
    lines.append('|---|---|---|---|---|---|---|---|')
    total = 0
    for run in runs:
        meta = read_json(run / 'run.json') or {}
        n = _count_rows(run / 'archive.csv')
        total += n
        timing = meta.get('timing', {}) if isinstance(meta.get('timing'), dict) else {}
        cfg = meta.get('config', {}) if isinstance(meta.get('config'), dict) else {}
        algo = cfg.get('algorithm', {}) if isinstance(cfg.get('algorithm'), dict) else {}
        lines.append(
            f"| {meta.get('experiment', '?')} | {meta.get('run', '?')} | {meta.get('seed', '?')} "
            f"| {meta.get('generations', algo.get('generations', '?'))} "
            f"| {algo.get('population', '?')} | {n} "
            f"| {fmt(timing.get('evaluation_s'))} | {fmt(timing.get('algorithm_s'))} |")
    lines.append('')
    paper_total = PAPER_EVALUATIONS_PER_RUN * PAPER_RUNS
    lines.append(f'Evaluations: **{total:,}** here, against {paper_total:,} in the paper '
                 f'({PAPER_RUNS} runs of about {PAPER_EVALUATIONS_PER_RUN:,}) and '
                 f'{EXHAUSTIVE_GRID:,} for an exhaustive grid of 10 values per parameter '
                 f'({EXHAUSTIVE_GRID / max(total, 1):,.0f} times more than here).')
    lines.append('')
    for run in runs:
        image(lines, out, run / 'hypervolume.png',
               f'Hypervolume per generation, {run.parent.name} {run.name}')
    report_search.families_section(lines, root)
    return total


def _model_domain(path: Path) -> tuple[float, float] | None:
    try:
        import yaml

        lo, hi = yaml.safe_load(path.read_text())['speed_domain_mps']
        return float(lo), float(hi)
    except (OSError, KeyError, TypeError, ValueError, ImportError):
        return None


def _analysis_section(lines: list[str], out: Path, root: Path) -> None:
    analysis = root / 'analysis'
    lines.append('## 2. The speed–power front and innovization')
    lines.append('')
    summary = read_json(analysis / 'summary.json')
    if summary is None:
        lines.append('*No analysis found (`analysis/summary.json` missing).*')
        lines.append('')
        return
    lines.append('| | here | paper |')
    lines.append('|---|---|---|')
    lines.append(f"| minimum power [W] | {fmt(summary.get('min_power_w'))} "
                 f'| {PAPER_MIN_POWER_W:g} |')
    lines.append(f"| speed at minimum power [m/s] | {fmt(summary.get('min_power_speed_mps'))} "
                 f'| {PAPER_MIN_POWER_SPEED_MPS:g} |')
    lines.append(f"| speed range on the front [m/s] | {fmt(summary.get('speed_min_mps'))} – "
                 f"{fmt(summary.get('speed_max_mps'))} | about 6 – 25 (Fig. 1) |")
    lines.append(f"| Pareto points | {summary.get('n_points', '–')} | – |")
    lines.append('')
    report_search.u_section(lines, root)
    report_search.extension_section(lines, root)
    image(lines, out, analysis / 'front.png', 'Merged front (paper Fig. 1)')
    image(lines, out, analysis / 'parameters.png', 'Parameters against speed (paper Fig. 2)')
    lines.append('### Fitted polynomials (paper Fig. 5)')
    lines.append('')
    _include(lines, analysis / 'coefficients.md')
    baseline = root / 'baseline'
    if baseline.is_dir():
        lines.append('### Single-objective baseline (the paper: dominated by NSGA-II)')
        lines.append('')
        rows = read_csv(baseline / 'baseline.csv')
        if rows:
            lines.append('| target m/s | found | speed m/s | power W | evaluations | verdict |')
            lines.append('|---|---|---|---|---|---|')
            for row in rows:
                lines.append(f"| {row.get('target_mps')} | {row.get('found')} "
                             f"| {fmt(row.get('speed_mps'))} | {fmt(row.get('power_w'))} "
                             f"| {row.get('evaluations')} | {row.get('verdict')} |")
            lines.append('')
        report_search.baseline_budget_line(lines, root)
        image(lines, out, baseline / 'baseline.png', 'Single-objective baseline vs the front')
    report_search.front_check_section(lines, root)


def _flight_section(lines: list[str], out: Path, root: Path) -> None:
    fly = root / 'fly'
    lines.append('## 3. Open-loop controller at constant desired speed (paper Fig. 3)')
    lines.append('')
    calibrated = (root / 'calibration' / 'model.yaml').is_file()
    domain = _model_domain(root / ('calibration' if calibrated else 'analysis') / 'model.yaml')
    if calibrated:
        lines.append('The flights use the calibrated model (`calibration/model.yaml`): the '
                     "fitted kinematics at the speed argument that the model's own gaits were "
                     'measured to fly under the evaluation protocol (`calibration/calibration.png`'
                     '); the uncalibrated column flies `analysis/model.yaml` as the paper does. '
                     'The constant-speed flights repeat the calibration protocol (start level at '
                     '11 m/s, last 20 s), so inside the domain the calibrated error is small by '
                     'construction; the in-flight changes below are the harder test.')
        lines.append('')
        image(lines, out, root / 'calibration' / 'calibration.png', 'Model calibration')
    if domain:
        lines.append(f'The speed model is valid over {domain[0]:.2f} – {domain[1]:.2f} m/s (the '
                     'speeds its gaits fly); the controller clamps a desired speed '
                     'outside it to the nearest end, with a warning, so those rows measure the '
                     'clamped gait.')
        lines.append('')
    rows = read_csv(fly / 'speed_table.csv')
    uncal = {float(r.get('desired_mps', 'nan')): r
             for r in read_csv(root / 'fly_uncalibrated' / 'speed_table.csv')}
    if not rows:
        lines.append('*No constant-speed flights found (`fly/speed_table.csv` missing).*')
        lines.append('')
    else:
        extra = ' uncalibrated error % |' if uncal else ''
        lines.append('| desired m/s | mean m/s | abs. error % | altitude change m |' + extra
                     + ' paper mean m/s | paper error % |')
        lines.append('|---|---|---|---|' + ('---|' if uncal else '') + '---|---|')
        for row in rows:
            desired = float(row.get('desired_mps', 'nan'))
            paper = PAPER_SPEED_TABLE.get(desired)
            cell = (f" {fmt(uncal.get(desired, {}).get('abs_error_pct'), 1)} |"
                    if uncal else '')
            lines.append(
                f"| {desired:g} | {fmt(row.get('mean_mps'))} "
                f"| {fmt(row.get('abs_error_pct'), 1)}"
                f" | {fmt(row.get('altitude_change_m'))} |{cell}"
                f" {paper[0] if paper else '–'} | {paper[1] if paper else '–'} |")
        lines.append('')
    image(lines, out, fly / 'speed_traces.png', 'Speed traces')
    report_search.closed_loop_section(lines, root, PAPER_SPEED_TABLE)
    trans = root / 'transitions'
    lines.append('## 4. In-flight speed changes with zero-dihedral switching (paper Fig. 4)')
    lines.append('')
    image(lines, out, trans / 'transitions.png', 'Transitions')
    for md in sorted(trans.glob('*.md')):
        _include(lines, md)


def write_report(root: Path, out: Path | None = None) -> Path:
    """Write ``REPORT.md`` for the pipeline output directory ``root``; return its path."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f'results directory {root} does not exist')
    out = Path(out) if out else root / 'REPORT.md'
    lines = ['# flap: report', '',
             'Reproduction of Doncieux, *Evolutionary Algorithms as Exploration and Analysis '
             'Helper tools, Application to a Flapping Wings aircraft*: NSGA-II over the 8 '
             'sinusoid parameters, innovization of the Pareto set, and an open-loop speed '
             'controller flown through the ROS 2 nodes. Every table sits beside the '
             "paper's numbers.", '']
    config = read_json(root / 'pipeline.json')
    if config:
        lines.append('Pipeline settings: ' + ', '.join(f'`{k}={v}`' for k, v in config.items()))
        lines.append('')
    _optimization_section(lines, out, root)
    _analysis_section(lines, out, root)
    _flight_section(lines, out, root)
    report_flight.flight_sections(lines, out, root)
    tmp = out.with_suffix('.md.tmp')
    tmp.write_text('\n'.join(lines) + '\n')
    os.replace(tmp, out)
    LOG.info('report written to %s', out)
    return out


def register_report(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``flap report RESULTS_DIR [--out FILE]``."""
    p = sub.add_parser('report', help='write REPORT.md for a pipeline results directory')
    p.add_argument('results', type=Path, help='directory with optimize/, analysis/, fly/ ...')
    p.add_argument('--out', type=Path, default=None, help='default: RESULTS/REPORT.md')
    p.set_defaults(func=lambda args: (print(write_report(args.results, args.out)), 0)[1])
