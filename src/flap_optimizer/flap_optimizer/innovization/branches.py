"""Branches of the merged front (gait families), one fit each, and which model flies better.

One polynomial per gene cannot follow a front whose gaits jump between families: below about
9.8 m/s level flight needs the slow-flight family (near-maximal dihedral amplitude, the
shortest period; ``flap_optimizer.core.families``), and a single fit across both gave gaits
that fly neither. So the analysis splits the merged front, sorted by speed, where consecutive
points jump in gene space: the distance over the six genes that are not phases (each scaled
by its design range; a phase means little where its amplitude is small) between neighbours,
cut where it exceeds both ``JUMP_FACTOR`` times the median neighbour distance and
``JUMP_FLOOR``, largest jumps first, as long as every branch keeps ``MIN_BRANCH_POINTS``.
Before any jump it is cut at its speed gaps (``MergedFront.gaps``): where the search kept no
gait over a stretch of speed, a fit across it flies a gait nobody found. On a demo front the
cruise family's genes ran on across 20.5-22.7 m/s, under the jump threshold, while the outer
twist amplitude halved there (8.7 to 4.4 deg); the fit across the gap climbed 5-13 m in the
calibration flights from 18.5 to 25.5 m/s, and the fits either side flew 20 and 25 m/s level.

Whether the branches' own fits (a piecewise model) are used is decided by flying: the gaits
each candidate model gives at ``CHECK_POINTS`` speeds spread over every branch are evaluated
under the evaluation protocol, and a gait counts when it flies level within
``CHECK_TOLERANCE`` of the speed asked. The piecewise model is chosen only when its share of
such gaits beats the single fit's by ``CHOICE_MARGIN``; otherwise the single fit, the paper's
method, stays. The choice and both scores are written to ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from flap_controller.core.gait_model import AnyGaitModel, GaitModel, PiecewiseGaitModel
from flap_optimizer.innovization.front import MergedFront
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES
from flap_sim.core.protocol import STATUS_OK, EvaluationResult

#: Genes compared when looking for jumps: every gene but the two phases.
JUMP_GENES = tuple(i for i, name in enumerate(GENE_NAMES) if not name.endswith('_phase'))
JUMP_FACTOR = 5.0
JUMP_FLOOR = 0.15
MIN_BRANCH_POINTS = 8
MAX_BRANCHES = 4
CHECK_POINTS = 21
CHECK_TOLERANCE = 0.05
CHOICE_MARGIN = 0.1

Evaluator = Callable[[np.ndarray], Sequence[EvaluationResult]]


def neighbour_jumps(genes: np.ndarray) -> np.ndarray:
    """(n-1,) scaled gene distance between consecutive rows of ``genes`` (sorted by speed)."""
    scale = (DESIGN_UPPER - DESIGN_LOWER)[list(JUMP_GENES)]
    g = np.asarray(genes, dtype=np.float64)[:, list(JUMP_GENES)] / scale
    return np.sqrt(np.sum(np.diff(g, axis=0) ** 2, axis=1) / len(JUMP_GENES))


def gap_cut_indices(front: MergedFront) -> list[int]:
    """Indices ``i`` of the speed-sorted ``front`` where its points ``i`` and ``i + 1`` bound
    one of its speed gaps (``MergedFront.gaps``, found on the same sorted speeds)."""
    v = front.speed_mps
    return [i for i in range(v.size - 1) if (float(v[i]), float(v[i + 1])) in front.gaps]


def split_branches(front: MergedFront) -> list[np.ndarray]:
    """Index arrays (into the speed-sorted front) of its branches, slowest first."""
    n = front.n_points
    if n < 2 * MIN_BRANCH_POINTS:
        return [np.arange(n)]
    jumps = neighbour_jumps(front.genes)
    threshold = max(JUMP_FACTOR * float(np.median(jumps)), JUMP_FLOOR)
    # the front's speed gaps first (no gait the search kept lies across one), then the gene
    # jumps, largest first
    gap_cuts = gap_cut_indices(front)
    jump_cuts = [int(i) for i in np.argsort(-jumps, kind='stable') if jumps[i] > threshold]
    cuts: list[int] = []  # a cut after index i
    for i in [*gap_cuts, *(c for c in jump_cuts if c not in gap_cuts)]:
        if len(cuts) + 1 >= MAX_BRANCHES:
            break
        trial = sorted([*cuts, i])
        edges = [0, *(c + 1 for c in trial), n]
        if min(b - a for a, b in zip(edges[:-1], edges[1:], strict=True)) >= MIN_BRANCH_POINTS:
            cuts = trial
    edges = [0, *(c + 1 for c in cuts), n]
    return [np.arange(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def sub_front(front: MergedFront, index: np.ndarray) -> MergedFront:
    """The points ``index`` of ``front`` as a front of their own."""
    return dataclasses.replace(front, genes=front.genes[index],
                               speed_mps=front.speed_mps[index],
                               power_w=front.power_w[index],
                               run_index=front.run_index[index], gaps=())


def flight_score(model: AnyGaitModel, speeds: np.ndarray, evaluator: Evaluator) -> float:
    """Share of ``speeds`` whose model gait flies level within ``CHECK_TOLERANCE``."""
    genes = np.array([model.kinematics(float(v)) for v in speeds])
    good = 0
    for v, r in zip(speeds, evaluator(genes), strict=True):
        error = abs(r.speed_mps - v) / v if math.isfinite(r.speed_mps) else math.inf
        good += r.status == STATUS_OK and error <= CHECK_TOLERANCE
    return good / len(speeds)


def check_speeds(front: MergedFront, branches: Sequence[np.ndarray]) -> np.ndarray:
    """``CHECK_POINTS`` speeds spread over each branch's own speed range."""
    return np.concatenate([np.linspace(front.speed_mps[b].min(), front.speed_mps[b].max(),
                                       CHECK_POINTS) for b in branches])


def choose_model(single: GaitModel, pieces: Sequence[GaitModel], speeds: np.ndarray,
                 evaluator: Evaluator | None) -> tuple[AnyGaitModel, dict[str, Any]]:
    """The model to export and why (a dict for summary.json)."""
    if len(pieces) < 2:
        return single, {'chosen': 'single', 'reason': 'one branch'}
    if evaluator is None:
        return single, {'chosen': 'single',
                        'reason': 'several branches, but no flight check was run'}
    piecewise = PiecewiseGaitModel(tuple(pieces), {'branches': len(pieces)})
    score_single = flight_score(single, speeds, evaluator)
    score_pieces = flight_score(piecewise, speeds, evaluator)
    better = score_pieces >= score_single + CHOICE_MARGIN
    reason = (f'of {speeds.size} speeds spread over the branches, the branch fits fly '
              f'{score_pieces:.0%} level within {CHECK_TOLERANCE:.0%}, one fit '
              f'{score_single:.0%}: ' + ('piecewise, one piece per branch' if better else
                                         f'one fit (the pieces are not {CHOICE_MARGIN:.0%} '
                                         'better)'))
    info = {'chosen': 'piecewise' if better else 'single', 'reason': reason,
            'score_single': score_single, 'score_piecewise': score_pieces,
            'check_points_per_branch': CHECK_POINTS, 'tolerance': CHECK_TOLERANCE}
    return (piecewise if better else single), info


def cut_below(front: MergedFront, first: int) -> str:
    """Why the speed-sorted ``front`` is cut before point ``first``: its speed gap, or the gene
    jump (the scaled distance of ``neighbour_jumps``)."""
    lo, hi = float(front.speed_mps[first - 1]), float(front.speed_mps[first])
    if first - 1 in gap_cut_indices(front):
        return f'speed gap {lo:.2f}-{hi:.2f} m/s'
    jump = float(neighbour_jumps(front.genes[first - 1:first + 1])[0])
    return f'gene jump {jump:.2f} at {lo:.2f}-{hi:.2f} m/s'


def describe(front: MergedFront, branches: Sequence[np.ndarray]) -> list[dict[str, Any]]:
    """One entry per branch: speed and power range, points, dihedral amplitude and period, and
    why it is cut from the branch below (none for the first)."""
    out = []
    for k, b in enumerate(branches):
        out.append({'branch': k, 'points': int(b.size),
                    'speed_mps': [float(front.speed_mps[b].min()),
                                  float(front.speed_mps[b].max())],
                    'power_w': [float(front.power_w[b].min()), float(front.power_w[b].max())],
                    'median_dihedral_amplitude_deg': float(np.degrees(np.median(
                        front.genes[b, 0]))),
                    'median_period_s': float(np.median(front.genes[b, 1])),
                    'cut_below': cut_below(front, int(b[0])) if k else None})
    return out
