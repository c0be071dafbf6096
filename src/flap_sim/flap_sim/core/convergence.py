"""Time-step convergence: a step is accepted when it agrees with a step four times finer.

The default ``EvaluationProtocol.dt_s`` is the outcome of this criterion, run by
``test/test_time_step.py`` on the gait set ``test/data/dt_convergence_gaits.csv`` (front,
near-front and random gaits; ``benchmarks/make_convergence_gaits.py`` wrote it) and tabulated
by ``benchmarks/bench_time_step.py``:

* the status (ok / not_level / invalid) is identical, except for gaits whose altitude band is
  within ``BAND_MARGIN_M`` of the band limit (their status flips with any change of the model
  that moves the band by a few centimetres, e.g. the strip count);
* for flights that complete (not ``invalid``) the mean speed agrees within ``SPEED_TOL_MPS``
  and the mean positive power within ``POWER_TOL_REL``.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from flap_sim.core.batch import evaluate_batch
from flap_sim.core.kinematics import GENE_NAMES
from flap_sim.core.protocol import STATUS_INVALID, EvaluationProtocol, EvaluationResult

SPEED_TOL_MPS = 0.01
POWER_TOL_REL = 0.005
BAND_MARGIN_M = 0.05
#: The gait set of the study, beside the test that applies it.
GAITS_FILE = Path(__file__).resolve().parents[2] / 'test' / 'data' / 'dt_convergence_gaits.csv'


def load_gaits(path: Path = GAITS_FILE) -> tuple[np.ndarray, list[str]]:
    """(genes (N, 8), kind of each row: front, near_front or random) of a gait-set CSV."""
    with open(path, newline='', encoding='utf-8') as handle:
        rows = list(csv.DictReader(handle))
    genes = np.array([[float(r[name]) for name in GENE_NAMES] for r in rows])
    return genes, [r['kind'] for r in rows]


@dataclass(frozen=True)
class Comparison:
    """How a step compares with one four times finer over a gait set."""

    dt_s: float
    gaits: int
    status_identical: int
    status_flips_near_band: int
    status_flips_elsewhere: int
    completed: int
    max_speed_diff_mps: float
    max_power_diff_rel: float

    @property
    def passes(self) -> bool:
        """True when the criterion of this module holds."""
        return (self.status_flips_elsewhere == 0 and self.max_speed_diff_mps <= SPEED_TOL_MPS
                and self.max_power_diff_rel <= POWER_TOL_REL)


def compare(coarse: list[EvaluationResult], fine: list[EvaluationResult],
            protocol: EvaluationProtocol, dt_s: float) -> Comparison:
    """Apply the criterion to results of the same gaits at ``dt_s`` and at a finer step."""
    same = near = elsewhere = completed = 0
    dv = dp = 0.0
    for c, f in zip(coarse, fine, strict=True):
        if c.status == f.status:
            same += 1
        elif min(abs(c.altitude_band_m - protocol.altitude_band_m),
                 abs(f.altitude_band_m - protocol.altitude_band_m)) <= BAND_MARGIN_M:
            near += 1
        else:
            elsewhere += 1
        if STATUS_INVALID not in (c.status, f.status):
            completed += 1
            dv = max(dv, abs(c.speed_mps - f.speed_mps))
            dp = max(dp, abs(c.power_w - f.power_w) / max(abs(f.power_w), 1e-9))
    return Comparison(dt_s, len(coarse), same, near, elsewhere, completed, dv, dp)


def study(genes: np.ndarray, dt_s: float, protocol: EvaluationProtocol | None = None,
          threads: int | None = None) -> Comparison:
    """Fly ``genes`` at ``dt_s`` and at ``dt_s / 4`` and compare them."""
    base = protocol or EvaluationProtocol()
    coarse_p = replace(base, dt_s=dt_s)
    coarse = evaluate_batch(genes, coarse_p, threads=threads)
    fine = evaluate_batch(genes, replace(base, dt_s=dt_s / 4.0), threads=threads)
    return compare(coarse, fine, coarse_p, dt_s)
