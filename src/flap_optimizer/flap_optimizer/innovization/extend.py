"""Front extension: minimum-power searches at target speeds beyond the ends of the front.

The controller's model is fitted over the Pareto set and clamps outside it, and a short
NSGA-II search does not reach the speeds a user asks of the controller (the demo's front spans
about 10-17 m/s; the paper's 27 % and 36 % open-loop errors at 8 and 25 m/s came from commanding
speeds its regressions did not cover). The minimum power at a fixed speed is a point of the
speed-power Pareto front (the epsilon-constraint view of the same problem), so the front can be
carried outwards one target speed at a time: from the front's end outwards in ``step_mps``
steps, the baseline's GA (``optimize_target``: minimize power subject to
``|speed - target| <= tolerance`` and level flight) starts from the front's members nearest the
target and the previous target's final population, perturbed: a continuation, each search a
short step from a solved one. A target with no feasible gait ends that side.

``seeds`` (front.csv files of other gaits) join the pool the searches start from. The slow end
needs them: the front's slowest gaits (about 10 m/s, 30 W, 0.31 s period) do not continue
below 9.5 m/s, while level flight at 8-9 m/s lies in another family (near-maximal dihedral
amplitude at the 0.2 s period bound, inner twist offset near +10 deg, hundreds of watts)
that no continuation from the front reaches. A seed needs not be on the front, nor be level.

The best gait of each target is written into a run directory per side (experiment
``max_speed`` above the front, ``min_speed`` below; run index ``EXTENSION_RUN``), so that
``flap analyze`` merges them like any run, keeping them only where they are non-dominated.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flap_optimizer.core.archive import write_front
from flap_optimizer.innovization.baseline import (
    BaselineResult,
    BaselineSettings,
    Evaluator,
    optimize_target,
)
from flap_optimizer.innovization.runs import read_front_csv
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES
from flap_sim.core.protocol import INITIAL_SPEED_RANGE_MPS

LOG = logging.getLogger(__name__)

#: Run index of an extension's run directories (NSGA-II runs are numbered from 0).
EXTENSION_RUN = 100


@dataclass(frozen=True)
class ExtendSettings:
    """Target range, step and the budget of each target's search."""

    low_mps: float = 8.0
    high_mps: float = 25.0
    step_mps: float = 1.0
    evaluations: int = 960
    population: int = 48
    tolerance_mps: float = 0.25
    spread: float = 0.03
    seed: int = 0
    #: after a target with no level gait, halve the step toward it this many times in a row
    #: before the side ends (0: the first such target ends it)
    refinements: int = 0

    def __post_init__(self) -> None:
        """Validate every field (the message names the field and its allowed range)."""
        lo, hi = INITIAL_SPEED_RANGE_MPS
        checks = (('low_mps', self.low_mps, lo, hi), ('high_mps', self.high_mps, lo, hi),
                  ('step_mps', self.step_mps, 0.05, 10.0),
                  ('tolerance_mps', self.tolerance_mps, 0.01, 5.0),
                  ('spread', self.spread, 0.0, 0.5))
        for name, value, lo, hi in checks:
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f'{name}={value!r} outside the allowed range [{lo:g}, {hi:g}]')
        if self.low_mps >= self.high_mps:
            raise ValueError(f'low_mps={self.low_mps:g} must be below high_mps={self.high_mps:g}')
        if not 4 <= self.population <= 10_000:
            raise ValueError(f'population={self.population} outside the allowed range '
                             '[4, 10000]')
        if not 0 <= self.refinements <= 20:
            raise ValueError(f'refinements={self.refinements} outside the allowed range [0, 20]')
        if not self.population <= self.evaluations <= 10_000_000:
            raise ValueError(f'evaluations={self.evaluations} outside the allowed range '
                             f'[population={self.population}, 1e7]')


def targets_beyond(front_min_mps: float, front_max_mps: float,
                   settings: ExtendSettings) -> tuple[list[float], list[float]]:
    """Targets above the front (ascending) and below it (descending), on the ``step_mps``
    grid, ending exactly at ``high_mps`` and ``low_mps``; none on a side the front covers."""
    step = settings.step_mps
    up: list[float] = []
    t = (math.floor(front_max_mps / step) + 1) * step
    while t < settings.high_mps - 1e-9:
        up.append(round(t, 9))
        t += step
    if front_max_mps < settings.high_mps:
        up.append(settings.high_mps)
    down: list[float] = []
    t = (math.ceil(front_min_mps / step) - 1) * step
    while t > settings.low_mps + 1e-9:
        down.append(round(t, 9))
        t -= step
    if front_min_mps > settings.low_mps:
        down.append(settings.low_mps)
    return up, down


def _start_population(target: float, genes: np.ndarray, speed: np.ndarray,
                      previous: np.ndarray | None, settings: ExtendSettings,
                      rng: np.random.Generator) -> np.ndarray:
    """Nearest known gaits (a quarter), the previous final population (up to half), and
    perturbed copies of both (the rest)."""
    n = settings.population
    order = np.argsort(np.abs(speed - target), kind='stable')
    near = genes[order[:max(1, n // 4)]]
    parts = [near]
    if previous is not None and previous.size:
        parts.append(previous[:n // 2])
    base = np.vstack(parts)
    fill = n - base.shape[0]
    picks = base[rng.integers(0, base.shape[0], fill)]
    noise = rng.normal(0.0, settings.spread, picks.shape) * (DESIGN_UPPER - DESIGN_LOWER)
    return np.clip(np.vstack([base, picks + noise])[:n], DESIGN_LOWER, DESIGN_UPPER)


def extend_side(targets: Sequence[float], front_genes: np.ndarray, front_speed: np.ndarray,
                evaluator: Evaluator, settings: ExtendSettings, seed: int,
                stop: Callable[[BaselineResult], bool] | None = None) -> list[BaselineResult]:
    """Run the continuation over ``targets`` (in order) and return every search, in order.

    A target with no level gait ends the side, unless ``settings.refinements`` allows a
    shorter step: then the midpoint between the last target reached (at first, the nearest
    known gait's speed) and the failed one is tried first, and the failed one again after it.
    A success resets the count of halvings. ``stop(result)`` True after a success also ends
    the side (that result kept).
    """
    rng = np.random.default_rng(seed)
    genes, speed = np.asarray(front_genes, dtype=np.float64), np.asarray(front_speed, float)
    previous: np.ndarray | None = None
    results: list[BaselineResult] = []
    pending = [float(t) for t in targets]
    anchor: float | None = None
    halvings = 0
    while pending:
        target = pending.pop(0)
        start = time.perf_counter()
        x0 = _start_population(target, genes, speed, previous, settings, rng)
        one = BaselineSettings(evaluations=settings.evaluations,
                               tolerance_mps=settings.tolerance_mps,
                               population=settings.population, seed=seed + len(results))
        result = optimize_target(target, evaluator, one, initial=x0)
        results.append(result)
        elapsed = time.perf_counter() - start
        if not result.found:
            base = anchor if anchor is not None else float(speed[np.argmin(np.abs(speed -
                                                                                  target))])
            middle = round(0.5 * (base + target), 9)
            if halvings < settings.refinements and abs(middle - base) >= settings.tolerance_mps:
                halvings += 1
                pending[:0] = [middle, target]
                print(f'extend: {target:6.2f} m/s  none feasible ({result.evaluations} '
                      f'evaluations, {elapsed:.0f} s); trying {middle:.2f} m/s first', flush=True)
                continue
            LOG.warning('extension: no feasible gait at %.2f m/s in %d evaluations; this side '
                        'ends here', target, result.evaluations)
            print(f'extend: {target:6.2f} m/s  none feasible ({result.evaluations} evaluations, '
                  f'{elapsed:.0f} s); stopping this side', flush=True)
            break
        print(f'extend: {target:6.2f} m/s  {result.power_w:8.2f} W at {result.speed_mps:6.2f} '
              f'm/s ({result.evaluations} evaluations, {result.feasible_evaluations} feasible, '
              f'{result.evaluations / elapsed:.0f}/s)', flush=True)
        if stop is not None and stop(result):
            print(f'extend: {target:6.2f} m/s  lies inside the U of the known front; stopping '
                  'this walk', flush=True)
            break
        genes = np.vstack([genes, result.genes[None, :]])
        speed = np.append(speed, result.speed_mps)
        previous = result.population
        anchor, halvings = target, 0
    return results


def write_side(results: Sequence[BaselineResult], experiment: str, out_dir: Path,
               seed: int, settings: ExtendSettings) -> Path:
    """One run directory: ``run.json`` and ``front.csv`` of the gaits found."""
    out_dir.mkdir(parents=True, exist_ok=True)
    found = [r for r in results if r.found]
    meta = {'experiment': experiment, 'run': EXTENSION_RUN, 'seed': seed,
            'kind': 'front extension (flap extend)',
            'targets_mps': [r.target_mps for r in results],
            'evaluations': int(sum(r.evaluations for r in results)),
            'settings': {k: getattr(settings, k) for k in settings.__dataclass_fields__}}
    (out_dir / 'run.json').write_text(json.dumps(meta, indent=2) + '\n', encoding='utf-8')
    write_front(out_dir / 'front.csv', np.array([r.genes for r in found]).reshape(-1, 8),
                np.array([r.speed_mps for r in found]), np.array([r.power_w for r in found]))
    return out_dir


def write_table(sides: dict[str, list[BaselineResult]], path: Path) -> Path:
    """``extension.csv``: one row per target tried, empty cells where nothing was found."""
    with path.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(['experiment', 'target_mps', 'found', 'speed_mps', 'power_w',
                         'evaluations', 'feasible_evaluations', *GENE_NAMES])
        for experiment, results in sides.items():
            for r in results:
                cells = [repr(float(v)) if r.found else '' for v in (r.speed_mps, r.power_w)]
                genes = [repr(float(g)) if r.found else '' for g in r.genes]
                writer.writerow([experiment, repr(r.target_mps), r.found, *cells,
                                 r.evaluations, r.feasible_evaluations, *genes])
    return path


def extend_front(front_csv: Path, out_dir: Path, evaluator: Evaluator,
                 settings: ExtendSettings, seeds: Sequence[Path] = (),
                 walk: tuple[str, Sequence[float]] | None = None
                 ) -> dict[str, list[BaselineResult]]:
    """Extend the front of ``front_csv`` on both sides; write run directories and the table.

    The targets follow from the front's ends; the gaits of ``seeds`` (front.csv files) join
    the front's as starting points. ``walk`` = (experiment, targets) replaces both sides by
    one walk over the given targets in the given order, e.g. back up from a seeded slow end
    through a gap in the front (a target's search starts from the gaits found before it).
    """
    genes, speed = _read_gaits(front_csv, 'front')  # an analysis' merged_front.csv
    up, down = targets_beyond(float(speed.min()), float(speed.max()), settings)
    if walk is not None:
        experiment, targets = walk
        if experiment not in ('max_speed', 'min_speed'):
            raise ValueError(f'experiment={experiment!r} not one of max_speed, min_speed')
        lo, hi = INITIAL_SPEED_RANGE_MPS
        bad = [t for t in targets if not (math.isfinite(t) and lo <= t <= hi)]
        if not targets or bad:
            raise ValueError(f'targets {list(targets)}: need at least one, each within the '
                             f'allowed range [{lo:g}, {hi:g}] m/s')
        up, down = (list(targets), []) if experiment == 'max_speed' else ([], list(targets))
    LOG.info('front %.2f-%.2f m/s; targets above %s, below %s', speed.min(), speed.max(), up,
             down)
    for path in seeds:
        more_genes, more_speed = _read_gaits(path, 'seeds')
        genes, speed = np.vstack([genes, more_genes]), np.append(speed, more_speed)
        LOG.info('%s: %d seed gait(s) at %.2f-%.2f m/s', path, more_speed.size,
                 more_speed.min(), more_speed.max())
    sides: dict[str, list[BaselineResult]] = {}
    for experiment, targets, seed in (('max_speed', up, settings.seed),
                                      ('min_speed', down, settings.seed + 1000)):
        if not targets:
            continue
        sides[experiment] = extend_side(targets, genes, speed, evaluator, settings, seed)
        write_side(sides[experiment], experiment, out_dir / experiment / f'run{EXTENSION_RUN}',
                   seed, settings)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_table(sides, out_dir / 'extension.csv')
    write_stops(sides, (float(speed.min()), float(speed.max())), settings,
                out_dir / 'extension.json')
    return sides


def write_stops(sides: dict[str, list[BaselineResult]], front_mps: tuple[float, float],
                settings: ExtendSettings, path: Path,
                experiments: dict[str, str] | None = None) -> dict[str, Any]:
    """``extension.json``: per side, how far the walk got, where it stopped and at what cost.

    A side is named by its experiment, or mapped to one by ``experiments`` (the walks of
    ``walks.extend_branch_ends``, whose entries then also say their experiment). A side whose
    last result is flagged ``extra['inside_u']`` stopped there because another family flies
    that speed cheaper.
    """
    info: dict[str, Any] = {'start_front_mps': list(front_mps), 'step_mps': settings.step_mps,
                            'evaluations_per_target': settings.evaluations, 'sides': {}}
    for side, results in sides.items():
        experiment = (experiments or {}).get(side, side)
        found = [r for r in results if r.found]
        last = results[-1] if results else None
        reached = (max if experiment == 'max_speed' else min)(
            (r.speed_mps for r in found if not r.extra.get('inside_u')), default=None)
        stopped: float | None = None
        if last is not None and last.extra.get('inside_u'):
            why = (f'its gait at {last.speed_mps:.2f} m/s ({last.power_w:.0f} W) lies inside '
                   'the U: another family flies it cheaper')
            stopped = last.target_mps
        elif last is not None and not last.found:
            why = f'no level gait at {last.target_mps:g} m/s'
            stopped = last.target_mps
        else:
            why = 'the last target was reached (the walk hit its bound)'
        info['sides'][side] = {
            'targets': len(results), 'reached': len(found),
            'furthest_speed_mps': reached, 'stopped_at_target_mps': stopped,
            'stop_reason': why,
            'evaluations': int(sum(r.evaluations for r in results))}
        if experiments:
            info['sides'][side]['experiment'] = experiment
    path.write_text(json.dumps(info, indent=2) + '\n', encoding='utf-8')
    return info


def _read_gaits(path: Path, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Genes and speeds of a front.csv; ``ValueError`` naming the file if unusable."""
    try:
        genes, speed, _ = read_front_csv(path)
    except OSError as err:
        raise ValueError(f'{path}: cannot read the {what}: {err}') from None
    if not speed.size:
        raise ValueError(f'{path}: no {what} points')
    return genes, speed

