"""Evaluation backends: the interface the run loop calls, and the in-process local backend."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from flap_sim.core.protocol import EvaluationProtocol, EvaluationResult


@dataclass(frozen=True)
class Evaluated:
    """One evaluation and the instance (backend worker) that produced it."""

    result: EvaluationResult
    instance: str


class BackendUnavailable(RuntimeError):
    """A backend that cannot start (e.g. a sim instance that is not found); the message is one
    line for the user, naming what to check."""


class Backend(Protocol):
    """Evaluates a batch of gaits; results in input order, each individual exactly once."""

    name: str

    def evaluate(self, genes: np.ndarray, protocol: EvaluationProtocol) -> list[Evaluated]:
        """Evaluate ``genes`` (N, 8) under ``protocol``."""
        ...

    def close(self) -> None:
        """Release workers."""
        ...


def cpu_count() -> int:
    """CPU cores available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


class LocalBackend:
    """``flap_sim.core.batch.evaluate_batch`` in this process (numba threads = cores)."""

    name = 'local'

    def __init__(self, threads: int = 0, aircraft_path: str | None = None,
                 evaluate_fn: Callable[..., Sequence[EvaluationResult]] | None = None) -> None:
        from flap_sim.core.aircraft import load_aircraft

        self.threads = threads or cpu_count()
        self.aircraft = load_aircraft(aircraft_path)
        self._evaluate_fn = evaluate_fn

    def evaluate(self, genes: np.ndarray, protocol: EvaluationProtocol) -> list[Evaluated]:
        """Evaluate in-process; the instance column reads ``local``."""
        fn = self._evaluate_fn
        if fn is None:
            from flap_sim.core.batch import evaluate_batch  # numba: imported on first use

            fn = evaluate_batch
        genes = np.ascontiguousarray(genes, dtype=np.float64)
        if genes.ndim != 2 or genes.shape[1] != 8:  # never reshaped: (8, 7) is not (7, 8)
            raise ValueError(f'genes must be an (N, 8) array, got shape {genes.shape}')
        results: Sequence[EvaluationResult] = fn(
            genes, protocol, aircraft=self.aircraft, threads=self.threads)
        if len(results) != genes.shape[0]:
            raise RuntimeError(f'evaluate_batch returned {len(results)} results for '
                               f'{genes.shape[0]} individuals')
        return [Evaluated(r, 'local') for r in results]

    def close(self) -> None:
        """Nothing to release."""
