"""Single-objective baselines: minimum power at a fixed target speed, to check the NSGA-II front.

The paper reports that single-objective runs at given speeds were "clearly dominated" by the
points of NSGA-II. For each target speed this module runs a real-coded GA (pymoo ``GA``: binary
tournament on Deb's feasibility-first ranking, i.e. a rank-based selection; SBX crossover
eta 10 and polynomial mutation eta 15 as in the paper's appendix) minimizing power subject to
``|speed - target| <= tolerance`` and level flight (``violation <= 0``). Every evaluation goes
through an ``Evaluator`` (by default ``flap_sim.core.batch.evaluate_batch``), so tests can plug
in a synthetic one. The best feasible evaluation seen is the answer; its verdict is whether the
merged front dominates it.

``run_baselines`` advances the targets' GAs together, one generation at a time, and evaluates
each generation of every target in one call: a population of about 80 gaits leaves most of the
batch engine's lanes and of its two workers idle at its tail, the targets' together fill them.
Each GA has its own random state and an evaluation does not depend on the batch it is in, so
the results are those of running the targets one after the other.
"""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flap_optimizer.innovization.front import dominated_by_front
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import EvaluationProtocol, EvaluationResult

LOG = logging.getLogger(__name__)

#: genes (N, 8) -> one result per row.
Evaluator = Callable[[np.ndarray], Sequence[EvaluationResult]]

#: Power assigned to an evaluation whose power is not finite (never expected).
_BAD_POWER_W = 1e9


@dataclass(frozen=True)
class BaselineSettings:
    """Budget and constraints of each single-objective run; defaults are the only defaults."""

    evaluations: int
    tolerance_mps: float = 0.25
    population: int = 0  # 0: chosen from the budget
    seed: int = 0

    def __post_init__(self) -> None:
        """Validate every field."""
        if not 2 <= self.evaluations <= 100_000_000:
            raise ValueError(
                f'evaluations={self.evaluations} outside the allowed range [2, 1e8]')
        if not 0.0 < self.tolerance_mps <= 10.0 or not math.isfinite(self.tolerance_mps):
            raise ValueError(
                f'tolerance_mps={self.tolerance_mps} outside the allowed range (0, 10]')
        if self.population != 0 and not 2 <= self.population <= self.evaluations:
            raise ValueError(f'population={self.population} outside the allowed range '
                             f'[2, evaluations={self.evaluations}] (or 0 for automatic)')

    @property
    def population_size(self) -> int:
        """The population used: given, else about sqrt(budget) clipped into [4, 100]."""
        if self.population:
            return self.population
        return int(min(100, max(4, round(math.sqrt(self.evaluations))), self.evaluations))


@dataclass
class BaselineResult:
    """The best feasible evaluation of one target speed's run (``found`` False if none)."""

    target_mps: float
    found: bool
    speed_mps: float
    power_w: float
    genes: np.ndarray
    evaluations: int
    feasible_evaluations: int
    verdict: str = 'no front'
    extra: dict[str, Any] = field(default_factory=dict)
    #: (pop, 8) genes of the GA's final population (a continuation's next start), if run
    population: np.ndarray | None = field(default=None, repr=False)

    def as_row(self) -> dict[str, Any]:
        """Flat dictionary for baseline.csv and the figure."""
        row: dict[str, Any] = {
            'target_mps': self.target_mps, 'found': self.found, 'speed_mps': self.speed_mps,
            'power_w': self.power_w, 'evaluations': self.evaluations,
            'feasible_evaluations': self.feasible_evaluations, 'verdict': self.verdict}
        row.update(self.extra)
        return row


class _Tracker:
    """One target's scoring of its gaits' results: counts evaluations and keeps the best
    feasible one."""

    def __init__(self, target_mps: float, tolerance_mps: float) -> None:
        self.target_mps = target_mps
        self.tolerance_mps = tolerance_mps
        self.count = 0
        self.feasible = 0
        self.best: tuple[float, float, np.ndarray] | None = None

    def score(self, genes: np.ndarray, results: Sequence[EvaluationResult]
              ) -> tuple[np.ndarray, np.ndarray]:
        """Objective (power) and constraints (speed band, level flight) of ``genes``."""
        self.count += len(results)
        f = np.empty(len(results))
        g = np.empty((len(results), 2))
        for i, r in enumerate(results):
            speed = r.speed_mps if math.isfinite(r.speed_mps) else 0.0
            power = r.power_w if math.isfinite(r.power_w) else _BAD_POWER_W
            level = max(float(r.violation), 0.0) if math.isfinite(r.violation) else 1e6
            if not r.feasible:
                level = max(level, 1e-6)
            f[i] = power
            g[i] = (abs(speed - self.target_mps) - self.tolerance_mps, level)
            if g[i, 0] <= 0.0 and g[i, 1] <= 0.0:
                self.feasible += 1
                if self.best is None or power < self.best[1]:
                    self.best = (speed, power, genes[i].copy())
        return f, g


def optimize_target(target_mps: float, evaluator: Evaluator, settings: BaselineSettings,
                    initial: np.ndarray | None = None) -> BaselineResult:
    """Minimize power at ``target_mps`` with a GA under the evaluation budget.

    ``initial`` (pop, 8), clipped into the design box, replaces the random initial population.
    """
    return optimize_targets([target_mps], evaluator, [settings], [initial])[0]


def optimize_targets(targets_mps: Sequence[float], evaluator: Evaluator,
                     settings: Sequence[BaselineSettings],
                     initials: Sequence[np.ndarray | None]) -> list[BaselineResult]:
    """``optimize_target`` for each target (with its settings and initial population), the
    GAs advanced together and each generation's gaits of all of them evaluated in one call."""
    from pymoo.problems.static import StaticProblem

    runs = [_setup(float(t), one, x0)
            for t, one, x0 in zip(targets_mps, settings, initials, strict=True)]
    while True:
        live = [(algorithm, tracker) for algorithm, tracker in runs if algorithm.has_next()]
        if not live:
            break
        asked = [(algorithm, tracker, algorithm.ask()) for algorithm, tracker in live]
        xs = [np.empty((0, 8)) if infills is None else
              np.asarray(infills.get('X'), dtype=np.float64).reshape(-1, 8)
              for _, _, infills in asked]
        genes = np.vstack(xs)
        results = list(evaluator(genes)) if len(genes) else []
        if len(results) != genes.shape[0]:
            raise RuntimeError(f'evaluator returned {len(results)} results for '
                               f'{genes.shape[0]} genomes')
        start = 0
        for (algorithm, tracker, infills), x in zip(asked, xs, strict=True):
            if infills is None:  # as pymoo's Algorithm.next does
                algorithm.tell()
                continue
            f, g = tracker.score(x, results[start:start + len(x)])
            start += len(x)
            # the batch's values, handed to pymoo as the optimizer's runner does
            algorithm.evaluator.eval(StaticProblem(algorithm.problem, F=f, G=g), infills,
                                     algorithm=algorithm)
            algorithm.tell(infills=infills)
    return [_result(float(t), algorithm, tracker)
            for t, (algorithm, tracker) in zip(targets_mps, runs, strict=True)]


def _setup(target_mps: float, settings: BaselineSettings,
           initial: np.ndarray | None) -> tuple[Any, _Tracker]:
    """One target's GA, set up to run ``settings.evaluations // population`` generations."""
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM

    tracker = _Tracker(target_mps, settings.tolerance_mps)
    # power at a fixed speed; its values come from the batch (``optimize_targets``)
    problem = Problem(n_var=8, n_obj=1, n_ieq_constr=2, xl=DESIGN_LOWER, xu=DESIGN_UPPER)
    pop = settings.population_size
    generations = max(1, settings.evaluations // pop)
    extra: dict[str, Any] = {}
    if initial is not None:
        x0 = np.clip(np.asarray(initial, dtype=np.float64).reshape(-1, 8), DESIGN_LOWER,
                     DESIGN_UPPER)
        if x0.shape[0] != pop:
            raise ValueError(f'initial population has {x0.shape[0]} rows, population is {pop}')
        extra['sampling'] = x0
    algorithm = GA(pop_size=pop, n_offsprings=pop, crossover=SBX(prob=0.9, eta=10),
                   mutation=PM(eta=15), eliminate_duplicates=True, **extra)
    algorithm.setup(problem, termination=('n_gen', generations),
                    seed=settings.seed, verbose=False)
    return algorithm, tracker


def _result(target_mps: float, algorithm: Any, tracker: _Tracker) -> BaselineResult:
    """The best feasible evaluation one target's finished GA has seen."""
    final = None if algorithm.pop is None else np.asarray(algorithm.pop.get('X'),
                                                          dtype=np.float64)
    if tracker.best is None:
        LOG.warning('target %.3g m/s: no feasible gait in %d evaluations', target_mps,
                    tracker.count)
        return BaselineResult(target_mps, False, math.nan, math.nan, np.full(8, np.nan),
                              tracker.count, 0, verdict='none feasible', population=final)
    speed, power, genes = tracker.best
    LOG.info('target %.3g m/s: %.2f W at %.3f m/s (%d evaluations, %d feasible)', target_mps,
             power, speed, tracker.count, tracker.feasible)
    return BaselineResult(target_mps, True, speed, power, genes, tracker.count,
                          tracker.feasible, population=final)


def run_baselines(targets_mps: Sequence[float], evaluator: Evaluator,
                  settings: BaselineSettings, front_speed_mps: np.ndarray | None = None,
                  front_power_w: np.ndarray | None = None,
                  seeded: bool = False) -> list[BaselineResult]:
    """Run ``optimize_target`` for every target and judge each against the front if given.

    ``seeded``: each GA starts from the optimizer's seeded initial population (a Latin
    hypercube plus gaits near glide trim, ``flap_optimizer.core.seeding``) instead of a
    uniform random one; either way the start knows nothing of the front.
    """
    from flap_optimizer.core.seeding import seeded_population

    settings_k = [BaselineSettings(evaluations=settings.evaluations,
                                   tolerance_mps=settings.tolerance_mps,
                                   population=settings.population, seed=settings.seed + k)
                  for k in range(len(targets_mps))]
    starts = [seeded_population(one.population_size, one.seed) if seeded else None
              for one in settings_k]
    results = optimize_targets([float(t) for t in targets_mps], evaluator, settings_k, starts)
    for result in results:
        if result.found and front_speed_mps is not None and front_power_w is not None:
            dominated = dominated_by_front(result.speed_mps, result.power_w, front_speed_mps,
                                           front_power_w)
            result.verdict = 'dominated' if dominated else 'not dominated'
            result.extra['front_power_near_speed_w'] = _front_power_near(
                result.speed_mps, front_speed_mps, front_power_w)
    return results


def default_evaluator(protocol: EvaluationProtocol | None = None,
                      threads: int | None = None) -> Evaluator:
    """Return an evaluator backed by ``flap_sim.core.batch.evaluate_batch``.

    Raises
    ------
    ValueError
        If the batch evaluator is not installed.
    """
    try:
        from flap_sim.core.batch import evaluate_batch
    except ImportError as err:
        raise ValueError(f'flap_sim.core.batch.evaluate_batch is not available: {err}') from None
    protocol = protocol or EvaluationProtocol()

    def evaluate(genes: np.ndarray) -> Sequence[EvaluationResult]:
        return evaluate_batch(genes, protocol=protocol, threads=threads)

    return evaluate


def _front_power_near(speed_mps: float, front_speed_mps: np.ndarray,
                      front_power_w: np.ndarray) -> float:
    """Front power linearly interpolated at ``speed_mps`` (NaN outside the front's range)."""
    s = np.asarray(front_speed_mps, dtype=np.float64)
    p = np.asarray(front_power_w, dtype=np.float64)
    if s.size == 0 or speed_mps < s.min() or speed_mps > s.max():
        return math.nan
    order = np.argsort(s)
    return float(np.interp(speed_mps, s[order], p[order]))


def write_baseline_csv(results: Sequence[BaselineResult], path: str | Path) -> Path:
    """Write one row per target: best feasible speed, power, genes (SI) and the verdict."""
    from flap_sim.core.kinematics import GENE_NAMES

    path = Path(path)
    columns = ['target_mps', 'found', 'speed_mps', 'power_w', 'evaluations',
               'feasible_evaluations', 'verdict', 'front_power_near_speed_w', *GENE_NAMES]
    with path.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for r in results:
            row = r.as_row()
            writer.writerow([_cell(row.get(c, '')) for c in columns[:8]]
                            + [_cell(float(g)) for g in r.genes])
    return path


def _cell(value: Any) -> Any:
    """A CSV cell: an undefined number (nothing feasible found) is written empty, never NaN."""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ''
    return value
