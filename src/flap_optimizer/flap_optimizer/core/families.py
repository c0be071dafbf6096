"""Gait families: a seeded probe of the design box that finds level gaits the searches start from.

Why the ``min_speed`` experiment alone yields no left arm: the gaits of the family it starts in
(small to moderate flapping, twist offsets near the glide trim, the one that holds the power
minimum near 10.5 m/s) stop flying level below about 9.8 m/s. Slower, they swing out of the
altitude band by 6 m and more (the 64 least-violating gaits slower than 10.2 m/s of a demo
run's archive stay out of the band restarted at 9 or 10 m/s instead of 11, and flown 120 s
instead of 60), so the feasibility-first ranking pulls every population back to about 10 m/s.
Level flight from about 7.3 to 9.5 m/s belongs to another family, which no feasible path
from the first one reaches: near-maximal dihedral amplitude at the shortest periods, positive
twist offsets, hundreds of watts (docs/results.md). A random or near-trim initial population
holds no member of it (a Latin hypercube over the whole box finds about 3 level gaits in 10,000,
none of them slow).

So before the searches the pipeline probes **strata** of the box, each a Latin hypercube with
its own seed, and keeps the level and nearly level gaits as seeds of every run's initial
population (``algorithm.seed_gaits``). The strata are physical guesses written down here, not
tuned to a known answer:

* ``box``: the whole design box (what a random start sees);
* ``glide_trim``: twist offsets within +-3 deg of the unpowered glide trim, small flapping (the
  family of the power minimum);
* ``slow_flight``: level flight at 8 m/s needs a lift coefficient near 0.8 against 0.42 at
  11 m/s (docs/physics.md): more incidence (positive twist offsets, +5 to +12 deg inboard,
  -6 to +10 deg outboard; each degree of offset is worth about -0.5 m/s of trim speed) and lift
  from flapping (the largest dihedral amplitudes, 35-45 deg, at the shortest periods,
  0.20-0.25 s); twist amplitudes and phases are left free.

Every level gait found is a seed; the strata share the places left, each giving its gaits that
flew the whole flight nearest the band (a nearly level gait is a good parent). Everything is
recorded: ``probe.csv`` holds every gait probed with its result, ``families.csv`` the seeds
(front.csv columns), ``families.json`` the strata, counts, evaluations and seed.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flap_optimizer.core.archive import write_front
from flap_sim.core.checks import check_int
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES
from flap_sim.core.protocol import STATUS_INVALID, STATUS_OK, EvaluationResult

#: genes (N, 8) -> one result per row.
Evaluator = Any

_D = math.radians


@dataclass(frozen=True)
class Stratum:
    """A box inside the design box, (lower, upper) per gene in GENE_NAMES order (SI units)."""

    name: str
    lower: tuple[float, ...]
    upper: tuple[float, ...]

    def __post_init__(self) -> None:
        """Refuse a box that is not inside the design box or is empty along a gene."""
        lo, hi = np.asarray(self.lower, float), np.asarray(self.upper, float)
        if lo.shape != (8,) or hi.shape != (8,):
            raise ValueError(f'stratum {self.name}: need 8 lower and 8 upper bounds')
        if np.any(lo < DESIGN_LOWER - 1e-12) or np.any(hi > DESIGN_UPPER + 1e-12) \
                or np.any(lo > hi):
            raise ValueError(f'stratum {self.name}: bounds outside the design box or crossed')


def _full_box() -> Stratum:
    return Stratum('box', tuple(DESIGN_LOWER), tuple(DESIGN_UPPER))


#: The strata probed by default (see the module docstring for why these).
STRATA: tuple[Stratum, ...] = (
    _full_box(),
    Stratum('glide_trim',
            (_D(5), 0.25, _D(-3), 0.0, 0.0, _D(-3), 0.0, 0.0),
            (_D(30), 0.8, _D(3), _D(15), 1.0, _D(3), _D(15), 1.0)),
    Stratum('slow_flight',
            (_D(35), 0.2, _D(5), 0.0, 0.0, _D(-6), 0.0, 0.0),
            (_D(45), 0.25, _D(12), _D(45), 1.0, _D(10), _D(45), 1.0)),
)


@dataclass(frozen=True)
class FamilySettings:
    """Probe size per stratum, number of seeds kept, and the probe's seed."""

    samples_per_stratum: int = 4000
    seeds: int = 24
    seed: int = 0

    def __post_init__(self) -> None:
        """Validate every field (the message names the field and its allowed range)."""
        check_int('samples_per_stratum', self.samples_per_stratum, 1, 10_000_000)
        check_int('seeds', self.seeds, 1, 100_000)
        check_int('seed', self.seed, 0, 2**63 - 1)


def latin_hypercube(stratum: Stratum, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` gaits of a Latin hypercube over ``stratum`` (one per stratum row per gene)."""
    u = (rng.permuted(np.tile(np.arange(n), (8, 1)), axis=1).T + rng.random((n, 8))) / n
    lo, hi = np.asarray(stratum.lower), np.asarray(stratum.upper)
    return np.clip(lo + u * (hi - lo), DESIGN_LOWER, DESIGN_UPPER)


def rank_key(result: EvaluationResult) -> tuple[int, float]:
    """Sort key of a probe result: level first, then flown-through by violation, then crashes."""
    if result.status == STATUS_OK:
        return (0, 0.0)
    violation = float(result.violation) if math.isfinite(result.violation) else math.inf
    return (1 if result.status != STATUS_INVALID else 2, violation)


@dataclass
class ProbeOutcome:
    """What one stratum's probe found."""

    stratum: str
    genes: np.ndarray
    results: list[EvaluationResult]
    chosen: np.ndarray  # indices of the seeds taken from this stratum

    def summary(self) -> dict[str, Any]:
        """Counts for families.json and the report."""
        level = [r for r in self.results if r.status == STATUS_OK]
        speeds = sorted(r.speed_mps for r in level)
        return {'stratum': self.stratum, 'samples': len(self.results),
                'flew_whole_flight': sum(r.status != STATUS_INVALID for r in self.results),
                'level': len(level),
                'level_speed_range_mps': [speeds[0], speeds[-1]] if speeds else None,
                'seeds': int(self.chosen.size),
                'seeds_level': int(sum(self.results[i].status == STATUS_OK
                                       for i in self.chosen))}


def probe_families(evaluator: Evaluator, settings: FamilySettings,
                   strata: Sequence[Stratum] = STRATA) -> list[ProbeOutcome]:
    """Probe each stratum and choose ``settings.seeds`` seeds.

    Every level gait found is a seed (while they fit); the remaining places are shared equally
    by the strata, each giving its least-violating gaits that flew the whole flight (a stratum
    with fewer leaves the rest of its share to the next).
    """
    if not strata:
        raise ValueError('strata: need at least one')
    root = np.random.SeedSequence(settings.seed)
    outcomes: list[ProbeOutcome] = []
    for stratum, child in zip(strata, root.spawn(len(strata)), strict=True):
        genes = latin_hypercube(stratum, settings.samples_per_stratum,
                                np.random.default_rng(child))
        results = list(evaluator(genes))
        if len(results) != genes.shape[0]:
            raise RuntimeError(f'evaluator returned {len(results)} results for '
                               f'{genes.shape[0]} gaits')
        outcomes.append(ProbeOutcome(stratum.name, genes, results, np.zeros(0, dtype=int)))
    ranked = [_ranked(o.results) for o in outcomes]
    chosen: list[list[int]] = [[i for i in r if o.results[i].status == STATUS_OK]
                               for r, o in zip(ranked, outcomes, strict=True)]
    while sum(map(len, chosen)) > settings.seeds:  # more level gaits than seeds: trim the
        k = max(range(len(chosen)), key=lambda j: len(chosen[j]))  # stratum holding most
        chosen[k].pop()
    left = settings.seeds - sum(map(len, chosen))
    for k, (r, o) in enumerate(zip(ranked, outcomes, strict=True)):
        share = int(math.ceil(left / (len(outcomes) - k)))
        more = [i for i in r if o.results[i].status not in (STATUS_OK, STATUS_INVALID)][:share]
        chosen[k].extend(more)
        left -= len(more)
    for o, c in zip(outcomes, chosen, strict=True):
        o.chosen = np.asarray(c, dtype=int)
    return outcomes


def _ranked(results: Sequence[EvaluationResult]) -> list[int]:
    """Indices of ``results`` by ``rank_key``, best first."""
    return sorted(range(len(results)), key=lambda i: rank_key(results[i]))


def write_families(outcomes: Sequence[ProbeOutcome], out_dir: Path,
                   settings: FamilySettings, wall_s: float) -> dict[str, Any]:
    """``probe.csv``, ``families.csv`` (the seeds) and ``families.json``; returns the json."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with (out_dir / 'probe.csv').open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(['stratum', *GENE_NAMES, 'speed_mps', 'power_w', 'violation',
                         'status', 'seed'])
        for o in outcomes:
            chosen = set(int(i) for i in o.chosen)
            for i, (g, r) in enumerate(zip(o.genes, o.results, strict=True)):
                writer.writerow([o.stratum, *(repr(float(v)) for v in g),
                                 repr(float(r.speed_mps)), repr(float(r.power_w)),
                                 repr(float(r.violation)), r.status, i in chosen])
    seeds = [(o.genes[i], o.results[i]) for o in outcomes for i in o.chosen]
    write_front(out_dir / 'families.csv', np.array([g for g, _ in seeds]).reshape(-1, 8),
                np.array([r.speed_mps for _, r in seeds]),
                np.array([r.power_w for _, r in seeds]))
    meta = {'kind': 'gait-family probe (flap families)', 'settings': asdict(settings),
            'strata': [{'name': s.name, 'lower': list(s.lower), 'upper': list(s.upper)}
                       for s in STRATA if s.name in {o.stratum for o in outcomes}],
            'outcomes': [o.summary() for o in outcomes],
            'evaluations': int(sum(len(o.results) for o in outcomes)),
            'seeds': len(seeds), 'wall_s': round(wall_s, 1)}
    (out_dir / 'families.json').write_text(json.dumps(meta, indent=2) + '\n', encoding='utf-8')
    return meta


def run_families(evaluator: Evaluator, settings: FamilySettings, out_dir: Path) -> dict[str, Any]:
    """Probe, choose, write; print one line per stratum."""
    start = time.perf_counter()
    outcomes = probe_families(evaluator, settings)
    meta = write_families(outcomes, out_dir, settings, time.perf_counter() - start)
    for s in meta['outcomes']:
        span = s['level_speed_range_mps']
        where = f'{span[0]:.2f}-{span[1]:.2f} m/s' if span else 'none'
        print(f"families: {s['stratum']:<12} {s['samples']} gaits, {s['flew_whole_flight']} "
              f"flew 60 s, {s['level']} level ({where}); {s['seeds']} seeds "
              f"({s['seeds_level']} level)", flush=True)
    return meta


def load_seed_gaits(path: str | Path) -> np.ndarray:
    """The (n, 8) genes of a front.csv-style file (``ValueError`` naming the file if unusable)."""
    from flap_optimizer.innovization.runs import read_front_csv

    try:
        genes, _, _ = read_front_csv(Path(path))
    except (OSError, ValueError, KeyError) as err:
        raise ValueError(f'algorithm.seed_gaits: cannot read {path}: {err}') from None
    genes = np.asarray(genes, dtype=np.float64).reshape(-1, 8)
    if not genes.size or not np.all(np.isfinite(genes)):
        raise ValueError(f'algorithm.seed_gaits: {path} holds no finite gaits')
    return np.clip(genes, DESIGN_LOWER, DESIGN_UPPER)
