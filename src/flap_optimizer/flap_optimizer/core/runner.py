"""NSGA-II runs driven by ask/tell: evaluate, archive, checkpoint, report, resume; the runs of
one spec advance in lockstep, one evaluation batch per generation (``run_together``).

Output of a run (DIR/<experiment>/run<k>/): run.json, archive.csv, front.csv,
hypervolume.csv, hypervolume.png, bag/ (rosbag2 bag, written from generations.journal at the
end), checkpoint.pkl (after every generation, atomic).
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.evaluator import Evaluator
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.sampling.rnd import FloatRandomSampling
from pymoo.problems.static import StaticProblem

from flap_optimizer.core.archive import (
    BAG_NAME,
    JOURNAL_NAME,
    ArchiveWriter,
    GenerationJournal,
    write_front,
)
from flap_optimizer.core.backend import Backend, Evaluated
from flap_optimizer.core.checkpoint import CHECKPOINT_NAME, load_checkpoint, save_checkpoint
from flap_optimizer.core.config import ExperimentConfig, config_from_mapping, same_results_config
from flap_optimizer.core.families import load_seed_gaits
from flap_optimizer.core.hypervolume import normalized_hypervolume, plot_history, write_history
from flap_optimizer.core.problem import GaitProblem, non_dominated_mask, objectives
from flap_optimizer.core.progress import Progress, Timing
from flap_optimizer.core.provenance import provenance
from flap_optimizer.core.robust import evaluate_robust
from flap_optimizer.core.seeding import run_seed, seeded_population

LOG = logging.getLogger(__name__)

#: Called after every generation with its record (the node publishes it live).
GenerationCallback = Callable[[dict[str, Any]], None]
#: Writes the run's bag from its journal: (journal path, bag path, metadata) -> None.
BagWriter = Callable[[Path, Path], None]


def run_dir(out_dir: Path, experiment: str, run: int) -> Path:
    """DIR/<experiment>/run<k>."""
    return Path(out_dir) / experiment / f'run{run}'


def _file_sha256(path: str) -> str | None:
    """SHA-256 of the seed-gait file a run started from (None: no file)."""
    if not path:
        return None
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def build_algorithm(config: ExperimentConfig, seed: int, experiment: str = '',
                    run: int = 0) -> NSGA2:
    """NSGA-II with the configured SBX / polynomial mutation and initial population.

    The seed gaits (``algorithm.seed_gaits``) join the initial population of the experiments
    named in ``algorithm.seed_experiments`` (all of them when it is empty): of every run, or in
    'extra_run' seed mode of the one run added for them (``ExperimentConfig.seeded_run``).
    """
    alg = config.algorithm
    if alg.initial_population == 'seeded':
        wanted = config.seeded_run(experiment, run)
        gaits = load_seed_gaits(alg.seed_gaits) if wanted else None
        sampling: Any = seeded_population(alg.population, seed, seed_gaits=gaits)
    else:
        sampling = FloatRandomSampling()
    return NSGA2(pop_size=alg.population, sampling=sampling,
                 crossover=SBX(prob=alg.crossover_prob, eta=alg.crossover_eta),
                 mutation=PM(prob=1.0, prob_var=alg.mutation_prob_var, eta=alg.mutation_eta),
                 eliminate_duplicates=True, seed=seed)


class Interrupted(Exception):
    """A run stopped on request (SIGINT/SIGTERM set the stop flag): every generation finished
    before it is checkpointed, and ``flap resume`` continues from there."""


@dataclass
class RunSummary:
    """What a finished run reports."""

    directory: Path
    generations: int
    evaluations: int
    hypervolume: float
    front_size: int
    timing: Timing


class Run:
    """One run of one experiment: ``open`` starts it or resumes it from its checkpoint, then
    ``ask`` and ``tell`` once a generation, ``close`` at the end (``run_together`` drives it)."""

    def __init__(self, config: ExperimentConfig, experiment: str, run: int, out_dir: Path,
                 backend: Backend, *, on_generation: GenerationCallback | None = None,
                 bag_writer: BagWriter | None = None) -> None:
        self.config = config
        self.experiment = experiment
        self.run = run
        self.dir = run_dir(out_dir, experiment, run)
        self.backend = backend
        self.on_generation = on_generation
        self.bag_writer = bag_writer
        self.seed = run_seed(config.runs.master_seed, experiment, run)
        self.problem = GaitProblem(experiment)

    @property
    def checkpoint_path(self) -> Path:
        """This run's checkpoint file."""
        return self.dir / CHECKPOINT_NAME

    # ------------------------------------------------------------------ state
    def _fresh_state(self) -> dict[str, Any]:
        algorithm = build_algorithm(self.config, self.seed, self.experiment, self.run)
        algorithm.setup(self.problem)
        return {'experiment': self.experiment, 'run': self.run, 'seed': self.seed,
                'master_seed': self.config.runs.master_seed, 'config': self.config.to_dict(),
                'algorithm': algorithm, 'generation': 0, 'evaluations': 0,
                'archive': (0, 0), 'journal': 0, 'hv_history': [], 'timing': Timing(),
                'complete': False, 'started': time.time()}

    def _resumed_state(self) -> dict[str, Any]:
        state = load_checkpoint(self.checkpoint_path)
        if (state['experiment'], state['run']) != (self.experiment, self.run):
            raise ValueError(f'checkpoint {self.checkpoint_path} belongs to '
                             f'{state["experiment"]} run {state["run"]}')
        saved = config_from_mapping(state['config'])
        if not same_results_config(saved, self.config):
            raise ValueError(f'checkpoint {self.checkpoint_path} was written with another '
                             'config; resume with the saved one (flap resume DIR)')
        return state

    # ------------------------------------------------------------------ main loop
    def open(self, resume: bool = False) -> None:
        """Start the run, or load it from its checkpoint; opens its archive and journal."""
        if resume:
            state = self._resumed_state()
        else:
            if self.checkpoint_path.exists():
                raise ValueError(f'{self.dir} already holds a run; use flap resume to continue')
            self.dir.mkdir(parents=True, exist_ok=True)
            state = self._fresh_state()
        self.state = state
        self.archive = ArchiveWriter(self.dir / 'archive.csv',
                                     state['archive'] if resume else None)
        self.journal = GenerationJournal(self.dir / JOURNAL_NAME,
                                         state['journal'] if resume else None)
        if not resume:
            self._write_run_json(state, status='running')
        self.label = f'{self.experiment} run{self.run}'
        self.progress = Progress(self.label, self.config.algorithm.generations,
                                 state['generation'])
        if state['generation'] > 0:
            LOG.info('%s resumed after generation %d/%d', self.label, state['generation'],
                     self.config.algorithm.generations)

    @property
    def finished(self) -> bool:
        """True once every configured generation is done."""
        return bool(self.state['complete']
                    or self.state['generation'] >= self.config.algorithm.generations)

    def ask(self) -> np.ndarray:
        """The next generation's offspring (N, 8), to be evaluated and passed to ``tell``."""
        t0 = time.perf_counter()
        self._pop = self.state['algorithm'].ask()
        self._x = np.asarray(self._pop.get('X'), dtype=np.float64)
        self.state['timing'].algorithm_s += time.perf_counter() - t0
        return self._x

    def tell(self, evaluated: list[Evaluated], evaluation_s: float, batch: int,
             batch_s: float) -> None:
        """Rank the evaluated offspring of ``ask``, record, checkpoint and report the generation.

        ``evaluation_s``: this run's share of the evaluation time; ``batch`` gaits were evaluated
        in ``batch_s`` with it (every run of a lockstep generation), which the progress line's
        rate shows."""
        state, algorithm, pop, x = self.state, self.state['algorithm'], self._pop, self._x
        timing: Timing = state['timing']
        t2 = time.perf_counter()
        results = [e.result for e in evaluated]
        f, g = objectives(self.experiment, results)
        Evaluator().eval(StaticProblem(self.problem, F=f, G=g), pop)
        algorithm.tell(infills=pop)
        front_x, front_speed, front_power = current_front(algorithm, self.experiment)
        hv = normalized_hypervolume(self.experiment, front_speed, front_power,
                                    self.config.hypervolume)
        t3 = time.perf_counter()
        state['generation'] += 1
        state['evaluations'] += len(x)
        state['hv_history'].append((state['generation'], state['evaluations'], hv))
        self.archive.append(x, evaluated, state['generation'])
        record = self._record(state, algorithm, hv)
        self.journal.append(record)
        state['archive'] = self.archive.flush()
        state['journal'] = self.journal.flush()
        timing.evaluation_s += evaluation_s
        timing.algorithm_s += t3 - t2
        save_checkpoint(self.checkpoint_path, state)
        write_history(self.dir / 'hypervolume.csv', state['hv_history'])
        timing.io_s += time.perf_counter() - t3
        self.progress.line(state['generation'], state['evaluations'], batch, batch_s,
                           front_speed, hv)
        if self.on_generation is not None:
            self.on_generation(record)

    def close(self) -> RunSummary:
        """Close the archive and journal; write the outputs of a complete run; its summary."""
        self.archive.close()
        self.journal.close()
        if self.finished and not self.state['complete']:  # the last generation's, then this
            self.state['complete'] = True
            save_checkpoint(self.checkpoint_path, self.state)
        if self.state['complete']:
            self._finalize(self.state)
        return self._summary(self.state)

    def _record(self, state: dict[str, Any], algorithm: NSGA2, hv: float) -> dict[str, Any]:
        pop = algorithm.pop
        f = np.asarray(pop.get('F'), dtype=np.float64)
        sign = -1.0 if self.experiment == 'max_speed' else 1.0
        return {'generation': state['generation'], 'experiment': self.experiment,
                'run': self.run, 'evaluations': state['evaluations'],
                'genes': np.asarray(pop.get('X'), dtype=np.float64).copy(),
                'speed': sign * f[:, 0], 'power': f[:, 1].copy(),
                'violation': np.asarray(pop.get('CV'), dtype=np.float64).reshape(-1),
                'hypervolume': hv, 'stamp_ns': time.time_ns()}

    # ------------------------------------------------------------------ outputs
    def _finalize(self, state: dict[str, Any]) -> None:
        front_x, front_speed, front_power = current_front(state['algorithm'], self.experiment)
        write_front(self.dir / 'front.csv', front_x, front_speed, front_power)
        write_history(self.dir / 'hypervolume.csv', state['hv_history'])
        plot_history(self.dir / 'hypervolume.png', state['hv_history'],
                     f'{self.experiment} run {self.run}')
        if self.bag_writer is not None:
            self.bag_writer(self.dir / JOURNAL_NAME, self.dir / BAG_NAME)
        self._write_run_json(state, status='complete')

    def _write_run_json(self, state: dict[str, Any], status: str) -> None:
        hv = state['hv_history'][-1][2] if state['hv_history'] else 0.0
        info = {'experiment': self.experiment, 'run': self.run, 'seed': self.seed,
                'master_seed': self.config.runs.master_seed, 'status': status,
                'generations': state['generation'], 'evaluations': state['evaluations'],
                'final_hypervolume': hv,
                'hypervolume_reference': {
                    'objectives': ['-speed_mps' if self.experiment == 'max_speed'
                                   else 'speed_mps', 'power_w'],
                    **self.config.hypervolume.__dict__},
                'seed_gaits_sha256': (_file_sha256(self.config.algorithm.seed_gaits)
                                      if self.config.seeded_run(self.experiment, self.run)
                                      else None),
                'backend': self.backend.name, 'config': self.config.to_dict(),
                'timing': state['timing'].as_dict(), **provenance()}
        tmp = self.dir / 'run.json.tmp'
        tmp.write_text(json.dumps(info, indent=2, default=str) + '\n')
        tmp.replace(self.dir / 'run.json')

    def _summary(self, state: dict[str, Any]) -> RunSummary:
        _, speed, _ = current_front(state['algorithm'], self.experiment)
        hv = state['hv_history'][-1][2] if state['hv_history'] else 0.0
        return RunSummary(self.dir, state['generation'], state['evaluations'], hv, speed.size,
                          state['timing'])


def current_front(algorithm: NSGA2, experiment: str) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """Feasible non-dominated, de-duplicated individuals of the population: (X, speed, power)."""
    pop = algorithm.pop
    if pop is None or len(pop) == 0:
        return np.empty((0, 8)), np.empty(0), np.empty(0)
    x = np.asarray(pop.get('X'), dtype=np.float64)
    f = np.asarray(pop.get('F'), dtype=np.float64)
    cv = np.asarray(pop.get('CV'), dtype=np.float64).reshape(-1)
    feasible = cv <= 0.0
    x, f = x[feasible], f[feasible]
    if len(x):
        _, unique = np.unique(x, axis=0, return_index=True)
        unique.sort()
        x, f = x[unique], f[unique]
        keep = non_dominated_mask(f)
        x, f = x[keep], f[keep]
    sign = -1.0 if experiment == 'max_speed' else 1.0
    return x, sign * f[:, 0], f[:, 1]


def run_together(runs: list[Run], resume: list[bool], backend: Backend,
                 should_stop: Callable[[], bool] | None = None) -> list[RunSummary]:
    """Advance ``runs`` (of one config) a generation at a time, all in one evaluation batch.

    Each run asks for its offspring, the backend evaluates all of them at once, and each run
    is told its own: a gait's result does not depend on its batch, and each run keeps its own
    random state, so every run's results are those it gives alone. One batch of every run's
    offspring keeps the batch engine's lanes and the sim instances full where one run's
    generation leaves them part idle at its end (docs/design.md, "Runs in lockstep").
    Checkpoints stay per run: a stop or a kill leaves each at its last finished generation.
    """
    if not runs:
        return []
    stop = should_stop or (lambda: False)
    config = runs[0].config
    opened: list[Run] = []
    try:
        for run, again in zip(runs, resume, strict=True):
            run.open(again)
            opened.append(run)
        while active := [r for r in opened if not r.finished]:
            if stop():
                for r in active:
                    LOG.info('%s stopping after generation %d', r.label, r.state['generation'])
                break
            xs = [r.ask() for r in active]
            genes = np.concatenate(xs)
            t1 = time.perf_counter()
            evaluated = evaluate_robust(backend, genes, config.protocol, config.robustness)
            batch_s = time.perf_counter() - t1
            start = 0
            for r, x in zip(active, xs, strict=True):
                share = evaluated[start:start + len(x)]
                start += len(x)
                r.tell(share, batch_s * len(x) / len(genes), len(genes), batch_s)
    finally:
        summaries = [r.close() for r in opened]
    return summaries
