"""The live progress line of a run and its timing summary."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

LOG = logging.getLogger('flap_optimizer.progress')


@dataclass
class Timing:
    """Wall time spent in evaluation, in the algorithm (ask/tell/ranking) and in record I/O."""

    evaluation_s: float = 0.0
    algorithm_s: float = 0.0
    io_s: float = 0.0

    def as_dict(self) -> dict[str, float]:
        """Plain form for run.json, with the evaluation share of the total."""
        total = self.evaluation_s + self.algorithm_s + self.io_s
        return {'evaluation_s': round(self.evaluation_s, 3),
                'algorithm_s': round(self.algorithm_s, 3), 'io_s': round(self.io_s, 3),
                'total_s': round(total, 3),
                'evaluation_fraction': round(self.evaluation_s / total, 4) if total else 0.0}


class Progress:
    """Formats and logs one line per generation: gen/total, evals/s, front speeds, HV, ETA."""

    def __init__(self, label: str, total_generations: int, start_generation: int) -> None:
        self.label = label
        self.total = total_generations
        self.start_generation = start_generation
        self.t0 = time.monotonic()

    def line(self, generation: int, evaluations: int, batch: int, batch_s: float,
             front_speed: np.ndarray, hypervolume: float) -> str:
        """The progress line for a finished generation (also logged at INFO)."""
        rate = batch / batch_s if batch_s > 0 else float('inf')
        done = generation - self.start_generation
        elapsed = time.monotonic() - self.t0
        eta = elapsed / done * (self.total - generation) if done > 0 else 0.0
        speeds = (f'{front_speed.min():.2f}-{front_speed.max():.2f} m/s ({front_speed.size} pts)'
                  if front_speed.size else 'none feasible')
        text = (f'{self.label} gen {generation}/{self.total} | {evaluations} evals, '
                f'{rate:.1f} evals/s | front {speeds} | HV {hypervolume:.5f} | '
                f'ETA {_duration(eta)}')
        LOG.info('%s', text)
        return text


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f'{h}h{m:02d}m{s:02d}s' if h else f'{m}m{s:02d}s'
