"""``flap report``: one Markdown report of a whole pipeline run, beside the paper's numbers.

It reads only files the earlier stages wrote (no ROS): ``optimize/`` (run directories with
``run.json``, ``archive.csv``, ``hypervolume.png``), ``analysis/`` (``summary.json``, figures,
``coefficients.md``), ``fly/`` (``speed_table.csv``, ``speed_traces.png``), ``transitions/``
(``transitions.png`` and its tables) and, when present, ``baseline/``, ``calibration/``
(``flap calibrate``: the model the flights use) and ``fly_uncalibrated/`` (the same flights
with the uncalibrated model); the search stages' sections (gait families, continuation,
branches, front check, closed loop) are in ``report_search``. A stage that is missing is named
in the report rather than silently skipped.

With ``--published DIR`` (``flap publish``'s copy of the paper-scale runs) the report adds
section 5 (``report_paper``): evaluation counts, run-to-run spread, hypervolume of every run and
the paper's protocol beside the demo pipeline (``--demo``) and the paper's figures; section 1
then lists the published runs when ``optimize/`` has none. A figure outside the report's own
folder is copied into ``<folder>/figures/`` and linked there, so a report written into the
repository (``docs/results/paper/REPORT.md``) does not link into the ignored ``results/``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import re
import shutil
from pathlib import Path

from flap_pipeline import report_flight, report_paper, report_search
from flap_pipeline.readers import fmt, image, number, read_csv, read_json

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


def _evaluations(run: Path, meta: dict[str, object]) -> int:
    """Archive rows; for a published run (no archive), its evaluations.json or run.json."""
    if (run / 'archive.csv').is_file():
        return _count_rows(run / 'archive.csv')
    counted = (read_json(run / 'evaluations.json') or {}).get('evaluations_total')
    value = number(counted if counted is not None else meta.get('evaluations'))
    return int(value) if math.isfinite(value) else 0


def _optimization_section(lines: list[str], out: Path, root: Path,
                          published: Path | None = None) -> int:
    runs = sorted(p.parent for p in (root / 'optimize').rglob('run.json'))
    lines.append('## 1. Optimization (NSGA-II)')
    lines.append('')
    if not runs and published is not None and published.is_dir():
        runs = sorted(p.parent for p in published.rglob('run.json'))
        if runs:
            lines += [f'The runs published in `{published}` (`optimize/` holds none here).', '']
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
        n = _evaluations(run, meta)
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


def _calibration_figures(lines: list[str], out: Path, cal: Path) -> None:
    """The calibration figure, or one per piece of a piecewise model, and which pieces the
    calibration left out and why (``calibration.json``)."""
    pieces = (read_json(cal / 'calibration.json') or {}).get('pieces') or []
    if not pieces:
        image(lines, out, cal / 'calibration.png', 'Model calibration')
        return
    for p in pieces:
        lo, hi = (number(v) for v in (p.get('fit_speed_domain_mps') or [math.nan] * 2))
        k = p.get('piece')
        if p.get('kept'):
            image(lines, out, cal / f'piece{k}' / 'calibration.png',
                  f'Calibration of piece {k} (fitted on {lo:.2f} – {hi:.2f} m/s)')
        else:
            lines += [f'Piece {k} of the model (fitted on {lo:.2f} – {hi:.2f} m/s) is left out '
                      f'of the calibrated model: {p.get("reason", "?")} (its flights: '
                      f'`calibration/piece{k}/calibration.csv`).', '']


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
        _calibration_figures(lines, out, root / 'calibration')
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
        notes = [f"{float(r.get('desired_mps', 'nan')):g} m/s: {r['note']}" for r in rows
                 if r.get('note')]
        if notes:
            lines += ['Notes of the flights (`fly/speed_table.csv`): ' + '; '.join(notes) + '.',
                      '']
    image(lines, out, fly / 'speed_traces.png', 'Speed traces')
    report_search.closed_loop_section(lines, root, PAPER_SPEED_TABLE)
    trans = root / 'transitions'
    lines.append('## 4. In-flight speed changes with zero-dihedral switching (paper Fig. 4)')
    lines.append('')
    image(lines, out, trans / 'transitions.png', 'Transitions')
    for md in sorted(trans.glob('*.md')):
        _include(lines, md)


_FIGURE = re.compile(r'^!\[(?P<caption>[^\]]*)\]\((?P<link>[^)]+)\)$')


def _own_figures(lines: list[str], out: Path, root: Path) -> None:
    """Copy each embedded figure outside the report's folder into its ``figures/``; relink."""
    folder = out.parent.resolve()
    for i, line in enumerate(lines):
        match = _FIGURE.match(line)
        if not match:
            continue
        source = (out.parent / match['link']).resolve()
        if source.is_relative_to(folder) or not source.is_file():
            continue
        name = '_'.join(part if part != '..' else 'up'
                        for part in Path(os.path.relpath(source, root.resolve())).parts)
        dest = folder / 'figures' / name
        dest.parent.mkdir(parents=True, exist_ok=True)
        if not dest.is_file() or dest.read_bytes() != source.read_bytes():
            shutil.copyfile(source, dest)
        lines[i] = f"![{match['caption']}](figures/{name})"


def write_report(root: Path, out: Path | None = None, published: Path | None = None,
                 demo: Path | None = None) -> Path:
    """Write ``REPORT.md`` for the pipeline output directory ``root``; return its path.

    ``published``: a ``flap publish`` directory, which adds section 5 (``report_paper``) with
    ``demo`` (a ``make demo`` output directory, may be missing) beside it.
    """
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
    _optimization_section(lines, out, root, published)
    _analysis_section(lines, out, root)
    _flight_section(lines, out, root)
    report_flight.flight_sections(lines, out, root)
    if published is not None:
        report_paper.paper_scale_section(lines, out, root, Path(published),
                                         Path(demo) if demo is not None else None)
    _own_figures(lines, out, root)
    tmp = out.with_suffix('.md.tmp')
    tmp.write_text('\n'.join(lines) + '\n')
    os.replace(tmp, out)
    LOG.info('report written to %s', out)
    return out


def register_report(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``flap report RESULTS_DIR [--out FILE] [--published DIR [--demo DIR]]``."""
    p = sub.add_parser('report', help='write REPORT.md for a pipeline results directory')
    p.add_argument('results', type=Path, help='directory with optimize/, analysis/, fly/ ...')
    p.add_argument('--out', type=Path, default=None,
                   help='default: RESULTS/REPORT.md; figures outside its folder are copied '
                   'into its figures/')
    p.add_argument('--published', type=Path, default=None, metavar='DIR',
                   help="flap publish's directory of the paper-scale runs (e.g. "
                   'docs/results/paper): adds their counts, spread, hypervolume and the '
                   'comparison with the demo pipeline')
    p.add_argument('--demo', type=Path, default=Path('results/demo'), metavar='DIR',
                   help='with --published: the demo pipeline directory set beside it '
                   '(default results/demo; missing: shown as not run)')
    p.set_defaults(func=lambda args: (print(write_report(
        args.results, args.out, args.published, args.demo)), 0)[1])
