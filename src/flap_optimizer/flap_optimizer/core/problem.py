"""The gait search as a pymoo problem: 8 genes in the design box, 2 objectives, 1 constraint."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pymoo.core.problem import Problem

from flap_optimizer.core.config import EXPERIMENTS
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import EvaluationResult


class GaitProblem(Problem):  # type: ignore[misc]
    """Minimize (-speed, power) for ``max_speed`` or (speed, power) for ``min_speed``.

    The level-flight requirement is one inequality constraint G = violation (<= 0 feasible),
    graded by the evaluator. Evaluation happens outside pymoo (ask/tell), so ``_evaluate`` is
    never called.
    """

    def __init__(self, experiment: str) -> None:
        if experiment not in EXPERIMENTS:
            raise ValueError(f'experiment={experiment!r} not one of {", ".join(EXPERIMENTS)}')
        super().__init__(n_var=8, n_obj=2, n_ieq_constr=1, xl=DESIGN_LOWER.copy(),
                         xu=DESIGN_UPPER.copy())
        self.experiment = experiment

    def _evaluate(self, x: np.ndarray, out: dict, *args: object, **kwargs: object) -> None:
        raise RuntimeError('GaitProblem is evaluated by the run loop (ask/tell), not by pymoo')


def objectives(experiment: str, results: Sequence[EvaluationResult]) -> tuple[np.ndarray,
                                                                               np.ndarray]:
    """Objective matrix F (N, 2) and constraint matrix G (N, 1) of evaluation results.

    Infeasible or invalid evaluations keep their (finite) measured objectives; the constraint
    (graded violation, strictly positive when the status is not ``ok``) is what ranks them.
    """
    speed = np.array([r.speed_mps for r in results], dtype=np.float64)
    power = np.array([r.power_w for r in results], dtype=np.float64)
    violation = np.array([_violation(r) for r in results], dtype=np.float64)
    speed = np.where(np.isfinite(speed), speed, 0.0)
    power = np.where(np.isfinite(power), power, 1e6)
    sign = -1.0 if experiment == 'max_speed' else 1.0
    f = np.column_stack([sign * speed, power])
    return f, violation.reshape(-1, 1)


def _violation(result: EvaluationResult) -> float:
    v = float(result.violation)
    if not np.isfinite(v):
        v = 1e6
    v = max(v, 0.0)
    if result.status != 'ok' and v <= 0.0:
        v = 1e-9  # a not-level or invalid result is never feasible
    if result.status == 'ok':
        v = 0.0
    return v


def non_dominated_mask(f: np.ndarray) -> np.ndarray:
    """Boolean mask of the non-dominated rows of an (N, 2) minimization objective matrix."""
    n = f.shape[0]
    mask = np.ones(n, dtype=bool)
    order = np.lexsort((f[:, 1], f[:, 0]))
    best = np.inf
    last: tuple[float, float] | None = None
    for i in order:
        f0, f1 = float(f[i, 0]), float(f[i, 1])
        if f1 < best:
            best = f1
            last = (f0, f1)
        elif last is not None and (f0, f1) == last:
            pass  # an exact duplicate of a front point stays (dropped later by dedup)
        else:
            mask[i] = False
    return mask
