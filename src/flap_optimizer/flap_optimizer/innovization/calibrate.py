"""Calibrating a gait model against the simulator: which speed do its own gaits fly?

The regressions are fitted to a Pareto set that a short search has not converged: each
parameter scatters around its polynomial, and the gait the polynomials give for a speed ``v``
flies at some other speed (the demo's model: 14.4 m/s for ``v`` = 15). Calibration evaluates
the model's gaits at ``points`` arguments spread over its domain with the batch engine, under
the evaluation protocol (the same start, level at 11 m/s, and window as the optimizer's), and
keeps the longest chain of arguments whose speeds increase with the argument, inside one
stretch of consecutive arguments whose flights are all valid (no guard tripped): so no
interpolation ever spans a gait that crashed. The calibrated model flies, for a desired
speed, the fitted kinematics at the argument that was measured to fly it (linear
interpolation between measured neighbours): a feed-forward inverse, no feedback. Arguments
stay inside the fitted domain (no extrapolation), so the calibrated domain is the range those
gaits fly, possibly narrower.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from flap_optimizer.innovization.baseline import Evaluator
from flap_sim.core.gait_model import GaitModel
from flap_sim.core.protocol import STATUS_INVALID, EvaluationProtocol


def longest_increasing(values: Sequence[float], min_gap: float = 0.0) -> list[int]:
    """Indices of a longest subsequence of ``values`` increasing by more than ``min_gap`` at
    each step (the earliest such subsequence on ties)."""
    n = len(values)
    length = [1] * n
    before = [-1] * n
    for j in range(n):
        for i in range(j):
            if values[j] - values[i] > min_gap and length[i] + 1 > length[j]:
                length[j], before[j] = length[i] + 1, i
    if not n:
        return []
    k = int(np.argmax(length))
    chain = []
    while k >= 0:
        chain.append(k)
        k = before[k]
    return chain[::-1]


def calibrate_model(model: GaitModel, evaluator: Evaluator, protocol: EvaluationProtocol,
                    points: int = 81, min_gap_mps: float = 0.01
                    ) -> tuple[GaitModel, list[dict[str, Any]]]:
    """Return the calibrated model and one row per argument evaluated (``kept`` marks the
    calibration points). ``ValueError`` if fewer than 2 arguments fly a valid increasing run."""
    if model.calibration is not None:
        raise ValueError('the model is already calibrated')
    if not 2 <= points <= 10_000:
        raise ValueError(f'points={points} outside the allowed range [2, 10000]')
    if not (math.isfinite(min_gap_mps) and 0.0 <= min_gap_mps <= 1.0):
        raise ValueError(f'min_gap_mps={min_gap_mps!r} outside the allowed range [0, 1]')
    lo, hi = model.speed_domain_mps
    arguments = np.linspace(lo, hi, points)
    genes = np.array([model.kinematics(a) for a in arguments])
    results = list(evaluator(genes))
    chain: list[int] = []
    for stretch in _valid_stretches(results):
        found = [stretch[k] for k in longest_increasing(
            [results[i].speed_mps for i in stretch], min_gap_mps)]
        if len(found) > len(chain):
            chain = found
    if len(chain) < 2:
        raise ValueError(f'only {len(chain)} of {points} model gaits fly a valid, increasing '
                         'speed: cannot calibrate')
    speed = tuple(float(results[i].speed_mps) for i in chain)
    argument = tuple(float(arguments[i]) for i in chain)
    metadata = dict(model.metadata)
    metadata.update(fit_speed_domain_mps=[lo, hi], calibration_points=points,
                    calibration_protocol={'duration_s': protocol.duration_s,
                                          'window_s': protocol.window_s,
                                          'initial_speed_mps': protocol.initial_speed_mps})
    calibrated = GaitModel((speed[0], speed[-1]), model.parameters, metadata, (speed, argument))
    kept = set(chain)
    rows = [{'argument_mps': float(a), 'speed_mps': float(r.speed_mps),
             'power_w': float(r.power_w), 'altitude_band_m': float(r.altitude_band_m),
             'status': r.status, 'kept': i in kept}
            for i, (a, r) in enumerate(zip(arguments, results, strict=True))]
    return calibrated, rows


def _valid_stretches(results: Sequence[Any]) -> list[list[int]]:
    """Maximal runs of consecutive indices whose flights are valid."""
    stretches: list[list[int]] = [[]]
    for i, r in enumerate(results):
        if r.status != STATUS_INVALID and math.isfinite(r.speed_mps):
            stretches[-1].append(i)
        elif stretches[-1]:
            stretches.append([])
    return [s for s in stretches if s]


def write_calibration_csv(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """One row per evaluated argument; never a NaN (guards give finite numbers)."""
    columns = ['argument_mps', 'speed_mps', 'power_w', 'altitude_band_m', 'status', 'kept']
    with path.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([repr(v) if isinstance(v, float) else v
                             for v in (row[c] for c in columns)])
    return path


def plot_calibration(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Flown speed against the model's argument: kept points joined, the rest marked."""
    fig = Figure(figsize=(6.4, 4.6), layout='constrained')
    ax = fig.add_subplot()
    a = np.array([r['argument_mps'] for r in rows])
    v = np.array([r['speed_mps'] for r in rows])
    kept = np.array([bool(r['kept']) for r in rows])
    level = np.array([r['status'] == 'ok' for r in rows])
    invalid = np.array([r['status'] == STATUS_INVALID for r in rows])
    ax.plot(a, a, color='0.6', linestyle='--', linewidth=1.0, label='flown = argument')
    ax.plot(a[kept], v[kept], color='tab:blue', linewidth=1.2, label='calibration (kept)')
    ax.scatter(a[level], v[level], s=18, color='tab:green', zorder=3, label='level (band ≤ 1 m)')
    ax.scatter(a[~level & ~invalid], v[~level & ~invalid], s=18, color='tab:orange', zorder=3,
               label='not level')
    ax.scatter(a[invalid], v[invalid], s=18, marker='x', color='tab:red', zorder=3,
               label='invalid (guard)')
    ax.set_xlabel('model speed argument [m/s]')
    ax.set_ylabel('mean speed flown [m/s]')
    ax.set_title('Gait model calibration (evaluation protocol)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
