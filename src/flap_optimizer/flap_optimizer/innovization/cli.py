"""The ``flap analyze`` and ``flap baseline`` subcommands (argument parsing only).

Both are registered through the ``flap.commands`` entry points of flap_optimizer's setup.py;
each ``register_*`` adds one subparser and sets ``func(args) -> int``. Bad input raises
``ValueError``, which the ``flap`` dispatcher prints as one line with exit status 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from flap_optimizer.innovization.paper import PAPER_TARGET_SPEEDS_MPS

LOG = logging.getLogger(__name__)


def register_analyze(subparsers: Any) -> None:
    """Add ``flap analyze RUN_DIR_OR_BAG... --out DIR``."""
    p = subparsers.add_parser(
        'analyze', help='merge optimizer runs, fit each parameter vs speed, export model.yaml',
        description='Merge the fronts of max_speed and min_speed runs into one U-shaped '
        'Pareto set, regress each kinematic parameter on speed with an automatically chosen '
        "polynomial degree (and the paper's degrees for comparison), and write summary.json, "
        'front.png, parameters.png, coefficients.csv/.md and model.yaml.')
    p.add_argument('paths', nargs='+', metavar='RUN_DIR_OR_BAG',
                   help='run directories, directories containing them, or rosbag2 bags')
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--selection', choices=('cv', 'aicc'), default='cv',
                   help='degree selection: k-fold CV + one-standard-error rule, or AICc')
    p.add_argument('--max-degree', type=int, default=None, help='highest degree tried')
    p.add_argument('--folds', type=int, default=None, help='cross-validation folds')
    p.add_argument('--seed', type=int, default=0, help='seed of the CV fold assignment')
    p.add_argument('--speed-range', type=float, nargs=2, metavar=('LO', 'HI'), default=None,
                   help='fit only the front points flying LO-HI m/s (one piece of a piecewise '
                   'model: see flap calibrate with several models)')
    p.add_argument('--power-range', type=float, nargs=2, metavar=('LO', 'HI'), default=None,
                   help='fit only the front points needing LO-HI W (with --speed-range: a box '
                   'around one branch)')
    p.add_argument('--no-flight-check', action='store_true',
                   help='do not fly the candidate models to choose between one fit and one '
                   'fit per branch of the front (keeps the single fit)')
    p.add_argument('--threads', type=int, default=None, help='evaluation threads')
    p.set_defaults(func=_run_analyze)


def _run_analyze(args: argparse.Namespace) -> int:
    from flap_optimizer.innovization.analyze import analyze
    from flap_optimizer.innovization.baseline import default_evaluator
    from flap_optimizer.innovization.models import FitSettings

    overrides = {k: v for k, v in (('max_degree', args.max_degree), ('folds', args.folds))
                 if v is not None}
    settings = FitSettings(method=args.selection, seed=args.seed, **overrides)
    result = analyze(args.paths, args.out, settings,
                     speed_range=tuple(args.speed_range) if args.speed_range else None,
                     power_range=tuple(args.power_range) if args.power_range else None,
                     evaluator=None if args.no_flight_check
                     else default_evaluator(threads=args.threads))
    s = result.summary
    for b in s['branches']:
        print(f"branch {b['branch']}: {b['points']} points, {b['speed_mps'][0]:.2f}-"
              f"{b['speed_mps'][1]:.2f} m/s, {b['power_w'][0]:.1f}-{b['power_w'][1]:.1f} W, "
              f"dihedral amplitude {b['median_dihedral_amplitude_deg']:.0f} deg, period "
              f"{b['median_period_s']:.2f} s" + (f"; cut: {b['cut_below']}" if b.get('cut_below')
                                                  else ''))
    if 'model_runs' in s:
        print(f"model runs: {s['model_runs']['reason']}")
    print(f"model: {s['model_choice']['chosen']} ({s['model_choice']['reason']})")
    print(s['degree_cap']['reason'])
    print(f"{s['n_points']} Pareto points, {s['speed_min_mps']:.2f}-{s['speed_max_mps']:.2f} "
          f"m/s, minimum {s['min_power_w']:.2f} W at {s['min_power_speed_mps']:.2f} m/s "
          f"(paper 24 W at 10.7 m/s); wrote {args.out}")
    return 0


def register_baseline(subparsers: Any) -> None:
    """Add ``flap baseline --targets ... --evaluations N --out DIR [--front DIR]``."""
    p = subparsers.add_parser(
        'baseline', help='single-objective min-power runs at fixed speeds, against the front',
        description='For each target speed run a GA minimizing power with the speed held '
        'within a tolerance and level flight required; write baseline.csv and baseline.png '
        'with the verdict "dominated" or "not dominated" by the merged front.')
    p.add_argument('--targets', default=','.join(f'{v:g}' for v in PAPER_TARGET_SPEEDS_MPS),
                   help="comma-separated target speeds in m/s (default: the paper's)")
    p.add_argument('--evaluations', type=int, default=None,
                   help='evaluations per target (default: the total NSGA-II spent, from '
                   '--front, shared by the targets)')
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--front', type=Path, default=None, metavar='FRONT_SUMMARY_DIR',
                   help='an analyze output directory (summary.json, merged_front.csv)')
    p.add_argument('--tolerance-mps', type=float, default=0.25, help='|speed - target| bound')
    p.add_argument('--population', type=int, default=0, help='GA population (0: automatic)')
    p.add_argument('--seed', type=int, default=0, help='seed of the first target')
    p.add_argument('--seeded', action='store_true',
                   help="start each GA from the optimizer's seeded population (Latin hypercube "
                   'plus near-trim gaits) instead of a uniform random one')
    p.add_argument('--threads', type=int, default=None, help='evaluation threads')
    p.add_argument('--duration-s', type=float, default=None, help='flight duration override')
    p.add_argument('--window-s', type=float, default=None, help='averaging window override')
    p.set_defaults(func=_run_baseline)


def parse_targets(text: str) -> list[float]:
    """Parse ``'8,10,11'`` into speeds; ``ValueError`` on anything else."""
    try:
        targets = [float(t) for t in text.split(',') if t.strip()]
    except ValueError:
        raise ValueError(f'--targets must be comma-separated numbers, got {text!r}') from None
    if not targets or any(not np.isfinite(t) or t <= 0.0 for t in targets):
        raise ValueError(f'--targets must be positive finite speeds, got {text!r}')
    return targets


def load_front_dir(path: Path) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """Read an analyze output directory: (summary, front speeds, front powers)."""
    try:
        summary = json.loads((path / 'summary.json').read_text(encoding='utf-8'))
        with (path / 'merged_front.csv').open(newline='', encoding='utf-8') as handle:
            rows = list(csv.DictReader(handle))
        speed = np.array([float(r['speed_mps']) for r in rows])
        power = np.array([float(r['power_w']) for r in rows])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f'{path}: not an analyze output directory: {err}') from None
    return summary, speed, power


def _protocol(args: argparse.Namespace) -> Any:
    """The evaluation protocol with the ``--duration-s``/``--window-s`` overrides given."""
    from flap_sim.core.protocol import EvaluationProtocol

    return EvaluationProtocol(**{k: v for k, v in (('duration_s', args.duration_s),
                                                   ('window_s', args.window_s))
                                 if v is not None})


def _run_baseline(args: argparse.Namespace) -> int:
    from flap_optimizer.innovization.baseline import (
        BaselineSettings,
        default_evaluator,
        run_baselines,
        write_baseline_csv,
    )
    from flap_optimizer.innovization.figures import plot_baseline

    targets = parse_targets(args.targets)
    summary, front_speed, front_power = (None, None, None)
    if args.front is not None:
        summary, front_speed, front_power = load_front_dir(args.front)
    evaluations = args.evaluations
    if evaluations is None:
        total = (summary or {}).get('evaluations', {}).get('nsga2_total')
        if not total:
            raise ValueError('give --evaluations, or --front with a summary.json that knows '
                             'the evaluations NSGA-II spent')
        evaluations = max(2, int(total) // len(targets))
        LOG.info('budget: %d evaluations per target (the %d NSGA-II spent, shared by %d '
                 'targets)', evaluations, int(total), len(targets))
    settings = BaselineSettings(evaluations=evaluations, tolerance_mps=args.tolerance_mps,
                                population=args.population, seed=args.seed)
    evaluator = default_evaluator(_protocol(args), threads=args.threads)
    results = run_baselines(targets, evaluator, settings, front_speed, front_power,
                            seeded=args.seeded)
    args.out.mkdir(parents=True, exist_ok=True)
    write_baseline_csv(results, args.out / 'baseline.csv')
    plot_baseline([r.as_row() for r in results], args.out / 'baseline.png',
                  front_speed, front_power)
    for r in results:
        print(f'target {r.target_mps:g} m/s: ' + (
            f'{r.power_w:.2f} W at {r.speed_mps:.2f} m/s, {r.verdict}' if r.found
            else 'no feasible gait'))
    return 0


def register_extend(subparsers: Any) -> None:
    """Add ``flap extend ANALYSIS_DIR --out DIR [--low 8 --high 25 ...]``."""
    from flap_optimizer.innovization.extend import ExtendSettings

    d = ExtendSettings()
    p = subparsers.add_parser(
        'extend', help='carry the merged front out to target speeds beyond its ends',
        description='From the merged front of an analysis, run minimum-power searches at '
        'target speeds beyond its ends, one step at a time outwards, each starting from the '
        'gaits nearest its target (a continuation). Writes one run directory per side '
        '(max_speed/run100, min_speed/run100) for `flap analyze`, and extension.csv.')
    p.add_argument('analysis', type=Path, nargs='+', metavar='DIR',
                   help='an analyze output directory (merged_front.csv), or run directories / '
                   'a flap optimize output directory, whose fronts are merged first')
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--low', type=float, default=d.low_mps, help='lowest target speed, m/s')
    p.add_argument('--high', type=float, default=d.high_mps, help='highest target speed, m/s')
    p.add_argument('--step', type=float, default=d.step_mps, help='spacing of targets, m/s')
    p.add_argument('--evaluations', type=int, default=d.evaluations,
                   help='evaluations per target')
    p.add_argument('--population', type=int, default=d.population, help='GA population')
    p.add_argument('--tolerance-mps', type=float, default=d.tolerance_mps,
                   help='|speed - target| bound')
    p.add_argument('--seed', type=int, default=d.seed, help='seed')
    p.add_argument('--refine', type=int, default=d.refinements,
                   help='after a target with no level gait, halve the step toward it up to '
                   'this many times before the side ends')
    p.add_argument('--seeds', type=Path, nargs='*', default=[], metavar='CSV',
                   help='front.csv files of further gaits to start from (any speed, level or '
                   'not); e.g. the families.csv of flap families for the slow end')
    p.add_argument('--walk', metavar='EXPERIMENT:T1,T2,...', default=None,
                   help='instead of both ends: search these targets in this order and write '
                   'them as EXPERIMENT (max_speed or min_speed), e.g. min_speed:8.5,9,9.5 to '
                   'walk back up from a seeded slow end across a gap in the front')
    p.add_argument('--branch-ends', action='store_true',
                   help='split the front into branches (gait families) and walk both ends of '
                   'each, the interior ones too; a walk also ends where its gait lies inside '
                   'the U of what is known')
    p.add_argument('--threads', type=int, default=None, help='evaluation threads')
    p.set_defaults(func=_run_extend)


def _run_extend(args: argparse.Namespace) -> int:
    from flap_optimizer.innovization.baseline import default_evaluator
    from flap_optimizer.innovization.extend import ExtendSettings, extend_front

    settings = ExtendSettings(low_mps=args.low, high_mps=args.high, step_mps=args.step,
                              evaluations=args.evaluations, population=args.population,
                              tolerance_mps=args.tolerance_mps, seed=args.seed,
                              refinements=args.refine)
    walk = None
    if args.walk is not None:
        experiment, _, targets = args.walk.partition(':')
        try:
            walk = (experiment, [float(t) for t in targets.split(',') if t.strip()])
        except ValueError:
            raise ValueError(f'--walk {args.walk!r}: expected EXPERIMENT:T1,T2,... with '
                             'numeric targets') from None
    merged = args.analysis[0] / 'merged_front.csv'
    if len(args.analysis) > 1 or not merged.is_file():
        from flap_optimizer.innovization.front import merge_fronts
        from flap_optimizer.innovization.report import write_merged_front_csv
        from flap_optimizer.innovization.runs import discover

        args.out.mkdir(parents=True, exist_ok=True)
        merged = args.out / 'start_front.csv'
        write_merged_front_csv(merge_fronts(discover(args.analysis)), merged)
    if args.branch_ends:
        if walk is not None or args.seeds:
            raise ValueError('--branch-ends walks the ends of the front itself: without --walk '
                             'and --seeds')
        from flap_optimizer.innovization.walks import extend_branch_ends

        walks = extend_branch_ends(merged, args.out, default_evaluator(threads=args.threads),
                                   settings)
        for name, (_, results) in walks.items():
            found = [r for r in results if r.found and not r.extra.get('inside_u')]
            print(f'{name}: {len(found)}/{len(results)} targets reached')
        return 0
    sides = extend_front(merged, args.out,
                         default_evaluator(threads=args.threads), settings, seeds=args.seeds,
                         walk=walk)
    for experiment, results in sides.items():
        found = [r for r in results if r.found]
        reach = (f'{min(r.speed_mps for r in found):.2f}-{max(r.speed_mps for r in found):.2f}'
                 ' m/s' if found else 'nothing')
        print(f'{experiment}: {len(found)}/{len(results)} targets reached ({reach})')
    return 0


def register_calibrate(subparsers: Any) -> None:
    """Add ``flap calibrate MODEL [MODEL ...] --out DIR [--points N]``."""
    p = subparsers.add_parser(
        'calibrate', help="measure which speed a gait model's gaits fly; write the inverse",
        description="Fly the model's gaits at --points speed arguments over its domain with "
        'the batch engine (the evaluation protocol) and write DIR/model.yaml holding the '
        'measurements, which flies for a desired speed the fitted kinematics measured to fly '
        'it, plus calibration.csv/.png. Given several models (e.g. one per gait family, each '
        'from its own flap analyze), each is calibrated into DIR/pieceN/ and DIR/model.yaml '
        'is the piecewise model that flies each speed with the piece whose domain holds it.')
    p.add_argument('model', type=Path, nargs='+', help='model.yaml from flap analyze')
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--points', type=int, default=81, help='arguments evaluated')
    p.add_argument('--max-band', type=float, default=None, metavar='M',
                   help='largest altitude band (m) over the window of a flight the calibration '
                   'uses (default 5)')
    p.add_argument('--threads', type=int, default=None, help='evaluation threads')
    p.add_argument('--duration-s', type=float, default=None, help='flight duration override')
    p.add_argument('--window-s', type=float, default=None, help='averaging window override')
    p.set_defaults(func=_run_calibrate)


def _run_calibrate(args: argparse.Namespace) -> int:
    from flap_controller.core.gait_model import GaitModel, PiecewiseGaitModel
    from flap_controller.core.gait_model_file import load_gait_model, save_gait_model
    from flap_optimizer.innovization.baseline import default_evaluator
    from flap_optimizer.innovization.calibrate import (
        CalibrationError,
        calibrate_model,
        write_calibration_csv,
    )
    from flap_optimizer.innovization.figures import plot_calibration

    protocol = _protocol(args)
    sources: list[tuple[str, GaitModel]] = []
    for path in args.model:
        loaded = load_gait_model(path)
        if isinstance(loaded, PiecewiseGaitModel):  # e.g. analyze's one fit per branch
            sources += [(f'{path} piece {k}', p) for k, p in enumerate(loaded.pieces)]
        else:
            sources.append((str(path), loaded))
    for path, model in sources:
        if model.calibration is not None:
            raise ValueError(f'{path}: already calibrated; calibrate its source model instead')
    pieces = []
    report: list[dict[str, Any]] = []
    for i, (path, model) in enumerate(sources):
        out = args.out if len(sources) == 1 else args.out / f'piece{i}'
        entry: dict[str, Any] = {'piece': i, 'source': path,
                                 'fit_speed_domain_mps': list(model.speed_domain_mps)}
        report.append(entry)
        try:
            calibrated, rows = calibrate_model(
                model, default_evaluator(protocol, args.threads), protocol, points=args.points,
                **({} if args.max_band is None else {'max_band_m': args.max_band}))
        except CalibrationError as err:
            if len(sources) == 1:
                raise
            out.mkdir(parents=True, exist_ok=True)
            write_calibration_csv(err.rows, out / 'calibration.csv')
            entry.update(kept=False, reason=str(err))
            print(f'{path}: left out of the calibrated model ({err}); its flights: '
                  f'{out}/calibration.csv')
            continue
        entry.update(kept=True, speed_domain_mps=list(calibrated.speed_domain_mps))
        out.mkdir(parents=True, exist_ok=True)
        save_gait_model(calibrated, out / 'model.yaml')
        write_calibration_csv(rows, out / 'calibration.csv')
        plot_calibration(rows, calibrated, out / 'calibration.png')
        lo, hi = calibrated.speed_domain_mps
        flying = sum(1 for r in rows if r['valid'])
        print(f'calibrated {path}: {flying}/{len(rows)} gaits fly, domain {lo:.2f}-{hi:.2f} '
              f'm/s (fitted on {model.speed_domain_mps[0]:.2f}-'
              f'{model.speed_domain_mps[1]:.2f}); wrote {out}/model.yaml')
        pieces.append(calibrated)
    if len(sources) > 1:
        (args.out / 'calibration.json').write_text(json.dumps({'pieces': report}, indent=2)
                                                   + '\n')
        if not pieces:
            raise ValueError('no piece of the model could be calibrated: ' + '; '.join(
                f"piece {e['piece']}: {e['reason']}" for e in report))
        combined = (pieces[0] if len(pieces) == 1 else PiecewiseGaitModel(
            tuple(pieces), {'sources': [e['source'] for e in report if e['kept']]}))
        save_gait_model(combined, args.out / 'model.yaml')
        print(f'calibrated model of {len(pieces)} of {len(sources)} pieces: ' + ', '.join(
            f'{p.speed_domain_mps[0]:.2f}-{p.speed_domain_mps[1]:.2f}' for p in pieces)
            + f' m/s; wrote {args.out}/model.yaml')
    return 0


def register_families(subparsers: Any) -> None:
    """Add ``flap families --out DIR [--samples N --seeds K --seed S]``."""
    from flap_optimizer.core.families import FamilySettings

    d = FamilySettings()
    p = subparsers.add_parser(
        'families', help='probe strata of the design box for level gaits: seeds of the searches',
        description='Latin-hypercube probes of the whole design box, of the glide-trim region '
        'and of the slow-flight region (flap_optimizer.core.families says why these); the '
        'level and nearly level gaits found become families.csv, for flap optimize '
        '--seed-gaits. Also writes probe.csv (every gait probed) and families.json.')
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--samples', type=int, default=d.samples_per_stratum,
                   help='gaits probed per stratum')
    p.add_argument('--seeds', type=int, default=d.seeds, help='seed gaits kept in all')
    p.add_argument('--seed', type=int, default=d.seed, help='seed of the probe')
    p.add_argument('--threads', type=int, default=None, help='evaluation threads')
    p.set_defaults(func=_run_families)


def _run_families(args: argparse.Namespace) -> int:
    from flap_optimizer.core.families import FamilySettings, run_families
    from flap_optimizer.innovization.baseline import default_evaluator

    settings = FamilySettings(samples_per_stratum=args.samples, seeds=args.seeds,
                              seed=args.seed)
    meta = run_families(default_evaluator(threads=args.threads), settings, args.out)
    print(f"families: {meta['seeds']} seed gaits from {meta['evaluations']} evaluations "
          f"({meta['wall_s']:.0f} s) -> {args.out / 'families.csv'}")
    return 0
