"""Calibrating a gait model against the simulator: which speed do its own gaits fly?

The regressions are fitted to a Pareto set that a short search has not converged: each
parameter scatters around its polynomial, and the gait the polynomials give for a speed ``v``
flies at some other speed (the demo's model: 14.4 m/s for ``v`` = 15). Calibration evaluates
the model's gaits at ``points`` arguments spread over its domain with the batch engine, under
the evaluation protocol (the same start, level at 11 m/s, and window as the optimizer's), and
stores the measurements in the model. The calibrated model flies, for a desired speed, the
fitted kinematics at the argument measured to fly it, interpolating only between adjacent valid
measurements (``flap_controller.core.gait_model``): a feed-forward inverse, no feedback.
Arguments stay inside the fitted domain (no extrapolation), so the calibrated domain is the
range those gaits fly.

A measurement counts only when its flight is steady enough for its mean speed to mean
something: not invalid, and its altitude band over the window at most ``MAX_BAND_M``. A gait
that climbs or dives tens of metres flies some mean speed too, and a demo model's did so for
arguments 25.3-26.7 m/s (bands 32-44 m, mean speeds 20.7-23.2 m/s): the inverse picked 26.8
for 25 m/s, where the next steady flights lie, and that gait flew 26.6 m/s (6.6 %) while the
uncalibrated argument 25 flew 24.8.

A piecewise model is calibrated piece by piece (``flap calibrate``); a piece whose gaits fly
fewer than two such flights (``CalibrationError``) is left out of the calibrated model and said
so in ``calibration.json``, with its flights kept as evidence, instead of failing the others:
its branch's fit does not fly, so the controller should not fly it either.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flap_controller.core.gait_model import GaitModel
from flap_optimizer.innovization.baseline import Evaluator
from flap_sim.core.protocol import STATUS_INVALID, EvaluationProtocol

#: Largest altitude band over the window (m) of a flight the calibration uses: the limit the
#: constant-speed flights are held to (within 5 m over the window).
MAX_BAND_M = 5.0


class CalibrationError(ValueError):
    """Too few of a model's gaits fly a steady flight to calibrate it; ``rows`` holds every
    flight (``calibrate_model``'s rows) as evidence."""

    def __init__(self, message: str, rows: list[dict[str, Any]]) -> None:
        super().__init__(message)
        self.rows = rows


def calibrate_model(model: GaitModel, evaluator: Evaluator, protocol: EvaluationProtocol,
                    points: int = 81, max_band_m: float = MAX_BAND_M
                    ) -> tuple[GaitModel, list[dict[str, Any]]]:
    """Return the calibrated model and one row per argument evaluated.

    ``ValueError`` if fewer than 2 of the model's gaits fly a valid flight (not invalid, an
    altitude band of at most ``max_band_m``).
    """
    if model.calibration is not None:
        raise ValueError('the model is already calibrated')
    if not 2 <= points <= 10_000:
        raise ValueError(f'points={points} outside the allowed range [2, 10000]')
    if not (math.isfinite(max_band_m) and max_band_m > 0.0):
        raise ValueError(f'max_band_m={max_band_m!r} must be a finite number of metres > 0')
    lo, hi = model.speed_domain_mps
    arguments = np.linspace(lo, hi, points)
    genes = np.array([model.kinematics(a) for a in arguments])
    results = list(evaluator(genes))
    valid = tuple(r.status != STATUS_INVALID and math.isfinite(r.speed_mps)
                  and r.altitude_band_m <= max_band_m for r in results)
    rows = [{'argument_mps': float(a), 'speed_mps': float(r.speed_mps),
             'power_w': float(r.power_w), 'altitude_band_m': float(r.altitude_band_m),
             'status': r.status, 'valid': ok}
            for a, r, ok in zip(arguments, results, valid, strict=True)]
    if sum(valid) < 2:
        raise CalibrationError(f'only {sum(valid)} of {points} model gaits fly a valid flight '
                               f'with an altitude band of at most {max_band_m:g} m: cannot '
                               'calibrate', rows)
    speed = tuple(float(r.speed_mps) if ok else 0.0
                  for r, ok in zip(results, valid, strict=True))
    flown = [v for v, ok in zip(speed, valid, strict=True) if ok]
    metadata = dict(model.metadata)
    metadata.update(fit_speed_domain_mps=[lo, hi], calibration_points=points,
                    calibration_max_band_m=max_band_m,
                    calibration_protocol={'duration_s': protocol.duration_s,
                                          'window_s': protocol.window_s,
                                          'initial_speed_mps': protocol.initial_speed_mps})
    calibrated = GaitModel((min(flown), max(flown)), model.parameters, metadata,
                           (tuple(float(a) for a in arguments), speed, valid))
    return calibrated, rows


def write_calibration_csv(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """One row per evaluated argument; never a NaN (guards give finite numbers)."""
    columns = ['argument_mps', 'speed_mps', 'power_w', 'altitude_band_m', 'status', 'valid']
    with path.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([repr(v) if isinstance(v, float) else v
                             for v in (row[c] for c in columns)])
    return path
