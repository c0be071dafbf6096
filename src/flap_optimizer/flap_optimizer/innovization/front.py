"""Merging the fronts of both experiments into one U-shaped speed/power Pareto set (Fig. 1).

Each branch is reduced to its own non-dominated set: ``max_speed`` runs in the sense
(maximize speed, minimize power), ``min_speed`` runs in the sense (minimize speed, minimize
power), pooling all runs of the branch as the paper does. The union is then cleaned of points
that lie strictly inside the U, i.e. dominated in *both* senses by a point of the union, and of
exact duplicates (the same individual found by two runs). What remains is the minimum-power
envelope seen from each side: for every speed, nothing cheaper flies that speed or further from
the most economical speed.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flap_optimizer.innovization.runs import EXPERIMENTS, RunFront

LOG = logging.getLogger(__name__)

#: A spacing between consecutive front speeds larger than this multiple of the median spacing
#: (and of this fraction of the speed range) is reported as a gap.
GAP_FACTOR = 5.0
GAP_RANGE_FRACTION = 0.1


@dataclass(frozen=True)
class MergedFront:
    """The merged Pareto set, sorted by speed.

    Attributes
    ----------
    genes : numpy.ndarray
        (n, 8) genes (SI).
    speed_mps, power_w : numpy.ndarray
        (n,) objectives.
    run_index : numpy.ndarray
        (n,) index into ``runs`` of the run each point came from.
    runs : tuple of RunFront
        All runs that were merged.
    gaps : tuple of (float, float)
        Speed intervals with no point, judged abnormally wide.
    """

    genes: np.ndarray
    speed_mps: np.ndarray
    power_w: np.ndarray
    run_index: np.ndarray
    runs: tuple[RunFront, ...]
    gaps: tuple[tuple[float, float], ...]

    @property
    def n_points(self) -> int:
        """Number of merged Pareto points."""
        return int(self.speed_mps.size)

    @property
    def argmin_power(self) -> int:
        """Index of the minimum-power point."""
        return int(np.argmin(self.power_w))

    def branch_counts(self) -> dict[str, int]:
        """Number of merged points contributed by each experiment."""
        exps = np.array([self.runs[i].experiment for i in self.run_index], dtype=object)
        return {e: int(np.sum(exps == e)) for e in EXPERIMENTS}


def non_dominated(speed_mps: np.ndarray, power_w: np.ndarray, maximize_speed: bool) -> np.ndarray:
    """Boolean mask of the points non-dominated in (speed sense, minimize power).

    Duplicated objective vectors are all kept (none strictly dominates the other).
    """
    speed = np.asarray(speed_mps, dtype=np.float64)
    power = np.asarray(power_w, dtype=np.float64)
    s = -speed if maximize_speed else speed  # minimize s and power
    n = s.size
    mask = np.ones(n, dtype=bool)
    if n == 0:
        return mask
    order = np.lexsort((power, s))  # by s, then by power
    best_power = np.inf  # lowest power among strictly smaller s
    i = 0
    while i < n:
        j = i
        while j + 1 < n and s[order[j + 1]] == s[order[i]]:
            j += 1
        group = order[i:j + 1]
        group_min = power[group[0]]
        # dominated by a smaller s with <= power, or by the same s with < power
        mask[group] = (power[group] < best_power) & (power[group] <= group_min)
        best_power = min(best_power, group_min)
        i = j + 1
    return mask


def merge_fronts(runs: Sequence[RunFront]) -> MergedFront:
    """Merge the runs of both experiments into the U-shaped Pareto set; warn on odd inputs.

    Raises
    ------
    ValueError
        If no run contributes a single point.
    """
    runs = tuple(runs)
    if not runs or sum(r.n_points for r in runs) == 0:
        raise ValueError('no feasible front point in any run')
    genes = np.concatenate([r.genes.reshape(-1, 8) for r in runs])
    speed = np.concatenate([r.speed_mps for r in runs])
    power = np.concatenate([r.power_w for r in runs])
    owner = np.concatenate([np.full(r.n_points, i) for i, r in enumerate(runs)]).astype(int)
    experiment = np.array([runs[i].experiment for i in owner], dtype=object)
    keep = np.zeros(speed.size, dtype=bool)
    for exp in EXPERIMENTS:
        on = experiment == exp
        if not np.any(on):
            LOG.warning('no %s run: only one branch of the U; the merged front covers one side '
                        'of the most economical speed', exp)
            continue
        idx = np.flatnonzero(on)
        keep[idx[non_dominated(speed[idx], power[idx], exp == 'max_speed')]] = True
    idx = np.flatnonzero(keep)
    inside = ~non_dominated(speed[idx], power[idx], True) & \
        ~non_dominated(speed[idx], power[idx], False)
    idx = idx[~inside]
    # the same individual reported by two runs or branches counts once
    _, first = np.unique(np.column_stack([genes[idx], speed[idx], power[idx]]), axis=0,
                         return_index=True)
    idx = idx[np.sort(first)]
    idx = idx[np.argsort(speed[idx], kind='stable')]
    if len(runs) == 1:
        LOG.warning('only one run (%s): no replicate to check the front against',
                    runs[0].label)
    gaps = find_gaps(speed[idx])
    for lo, hi in gaps:
        LOG.warning('gap in the merged front: no point between %.3g and %.3g m/s; the fitted '
                    'models interpolate across it', lo, hi)
    if idx.size < 10:
        LOG.warning('merged front has only %d point(s): polynomial models will be crude',
                    idx.size)
    return MergedFront(genes=genes[idx], speed_mps=speed[idx], power_w=power[idx],
                       run_index=owner[idx], runs=runs, gaps=tuple(gaps))


def find_gaps(speed_sorted: np.ndarray) -> list[tuple[float, float]]:
    """Return intervals between consecutive sorted speeds that are abnormally wide."""
    v = np.asarray(speed_sorted, dtype=np.float64)
    if v.size < 3:
        return []
    steps = np.diff(v)
    span = float(v[-1] - v[0])
    positive = steps[steps > 0]
    if span <= 0.0 or positive.size == 0:
        return []
    limit = max(GAP_FACTOR * float(np.median(positive)), GAP_RANGE_FRACTION * span)
    return [(float(v[i]), float(v[i + 1])) for i in np.flatnonzero(steps > limit)]


def dominated_by_front(speed_mps: float, power_w: float, front_speed_mps: np.ndarray,
                       front_power_w: np.ndarray) -> bool:
    """True when a front point beats (``speed_mps``, ``power_w``) on its side of the U.

    Below the front's most economical speed the sense is (min speed, min power), above it
    (max speed, min power): a point is dominated when the front has one at least as cheap and at
    least as far from the economical speed, better in one of the two.
    """
    s = np.asarray(front_speed_mps, dtype=np.float64)
    p = np.asarray(front_power_w, dtype=np.float64)
    if s.size == 0:
        return False
    v_star = float(s[int(np.argmin(p))])
    if speed_mps >= v_star:
        better = (s >= speed_mps) & (p <= power_w) & ((s > speed_mps) | (p < power_w))
    else:
        better = (s <= speed_mps) & (p <= power_w) & ((s < speed_mps) | (p < power_w))
    return bool(np.any(better))
