"""Continuation from the ends of every branch of a front, interior ends included.

A front that holds two gait families has four ends, not two: between the slow family's fastest
point and the cruise family's slowest one, each family may fly further toward the other. So
``flap extend --branch-ends`` splits the front into branches (``branches.split_branches``) and
walks each end of each branch outwards with ``extend.extend_side``, starting from that branch's
own gaits. The interior ends go first, the faster branch's slow end before the slower branch's
fast end; a walk ends as ``extend_side`` ends it (no level gait after the allowed halvings of
the step) or as soon as its gait lies strictly inside the U of everything known: another family
flies that speed cheaper, so the walk can only add dominated points.
"""

from __future__ import annotations

import csv
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flap_optimizer.innovization.baseline import BaselineResult, Evaluator
from flap_optimizer.innovization.extend import (
    EXTENSION_RUN,
    ExtendSettings,
    extend_side,
    targets_beyond,
    write_side,
    write_stops,
)
from flap_sim.core.kinematics import GENE_NAMES

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class Walk:
    """One continuation: the gaits it starts from, its direction and targets."""

    name: str
    experiment: str  # 'max_speed' walks up, 'min_speed' walks down
    genes: np.ndarray
    speed: np.ndarray
    targets: tuple[float, ...]


def branch_walks(genes: np.ndarray, speed: np.ndarray, power: np.ndarray,
                 branches: Sequence[np.ndarray], settings: ExtendSettings) -> list[Walk]:
    """Walks from both ends of every branch of a front (index arrays, slowest branch first).

    Interior ends come first, the faster branch's slow end before the slower branch's fast
    end, so that a walk which only re-finds gaits the other family flies cheaper stops at once
    (``extend_walks``); then the front's two outer ends.
    """
    walks: list[Walk] = []
    ordered = sorted(branches, key=lambda b: float(speed[b].min()))

    def walk(k: int, up: bool) -> Walk:
        b = ordered[k]
        lo, hi = float(speed[b].min()), float(speed[b].max())
        above, below = targets_beyond(lo, hi, settings)
        return Walk(f"branch{k} {'up' if up else 'down'}", 'max_speed' if up else 'min_speed',
                    genes[b], speed[b], tuple(above if up else below))

    for k in range(len(ordered) - 1):
        walks += [walk(k + 1, up=False), walk(k, up=True)]
    walks += [walk(0, up=False), walk(len(ordered) - 1, up=True)]
    return [w for w in walks if w.targets]


def inside_u(s: float, p: float, speed: np.ndarray, power: np.ndarray) -> bool:
    """True when (s, p) is dominated both by a faster-or-equal and by a slower-or-equal point
    at no more power (strictly inside the U of the known front)."""
    cheaper = power <= p
    faster = np.any(cheaper & (speed >= s) & ((speed > s) | (power < p)))
    slower = np.any(cheaper & (speed <= s) & ((speed < s) | (power < p)))
    return bool(faster and slower)


def extend_walks(walks: Sequence[Walk], known_speed: np.ndarray, known_power: np.ndarray,
                 evaluator: Evaluator, settings: ExtendSettings
                 ) -> dict[str, tuple[Walk, list[BaselineResult]]]:
    """Run every walk in order; a walk also ends when its gait lies strictly inside the U of
    everything known (the front and the walks before it): another family flies it cheaper.
    That last gait is flagged ``extra['inside_u']`` and not added to what is known."""
    known = [np.asarray(known_speed, float), np.asarray(known_power, float)]

    def inside(result: BaselineResult) -> bool:
        flag = inside_u(result.speed_mps, result.power_w, known[0], known[1])
        result.extra['inside_u'] = flag
        return flag

    out: dict[str, tuple[Walk, list[BaselineResult]]] = {}
    for k, w in enumerate(walks):
        print(f'extend: {w.name} from {w.speed.min():.2f}-{w.speed.max():.2f} m/s', flush=True)
        results = extend_side(w.targets, w.genes, w.speed, evaluator, settings,
                              settings.seed + 1000 * k, stop=inside)
        for r in results:
            if r.found and not r.extra.get('inside_u'):
                known = [np.append(known[0], r.speed_mps), np.append(known[1], r.power_w)]
        out[w.name] = (w, results)
    return out


def extend_branch_ends(front_csv: Path, out_dir: Path, evaluator: Evaluator,
                       settings: ExtendSettings) -> dict[str, tuple[Walk, list[BaselineResult]]]:
    """Walk both ends of every branch of the front in ``front_csv`` outwards (``branch_walks``,
    ``extend_walks``); write ``max_speed``/``min_speed`` run directories of the gaits found
    (every upward walk's in one, every downward walk's in the other), ``extension.csv`` and
    ``extension.json``."""
    from flap_optimizer.innovization.branches import split_branches
    from flap_optimizer.innovization.front import MergedFront
    from flap_optimizer.innovization.runs import read_front_csv

    genes, speed, power = read_front_csv(front_csv)
    order = np.argsort(speed, kind='stable')
    genes, speed, power = genes[order], speed[order], power[order]
    front = MergedFront(genes, speed, power, np.zeros(speed.size, dtype=int), (), ())
    branches = split_branches(front)
    LOG.info('front %.2f-%.2f m/s in %d branch(es)', speed.min(), speed.max(), len(branches))
    walks = extend_walks(branch_walks(genes, speed, power, branches, settings), speed, power,
                         evaluator, settings)
    out_dir.mkdir(parents=True, exist_ok=True)
    for experiment in ('max_speed', 'min_speed'):
        found = [r for w, results in walks.values() if w.experiment == experiment
                 for r in results if r.found and not r.extra.get('inside_u')]
        write_side(found, experiment, out_dir / experiment / f'run{EXTENSION_RUN}',
                   settings.seed, settings)
    with (out_dir / 'extension.csv').open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(['walk', 'experiment', 'target_mps', 'found', 'inside_u', 'speed_mps',
                         'power_w', 'evaluations', 'feasible_evaluations', *GENE_NAMES])
        for name, (w, results) in walks.items():
            for r in results:
                cells = [repr(float(v)) if r.found else '' for v in (r.speed_mps, r.power_w)]
                genes_out = [repr(float(g)) if r.found else '' for g in r.genes]
                writer.writerow([name, w.experiment, repr(r.target_mps), r.found,
                                 bool(r.extra.get('inside_u')), *cells, r.evaluations,
                                 r.feasible_evaluations, *genes_out])
    write_stops({name: results for name, (_, results) in walks.items()},
                (float(speed.min()), float(speed.max())), settings, out_dir / 'extension.json',
                experiments={name: w.experiment for name, (w, _) in walks.items()})
    return walks
