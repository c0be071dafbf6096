"""Gaits robust to their start: one gait flown from several initial speeds, scored as one.

The paper's evaluation starts every flight level at one speed, so a gait can be level from that
start and swing or dive from another (its "memory effect"). With ``robustness.initial_speeds_mps``
set, the run loop calls :func:`evaluate_robust` instead of the backend: each generation is
flown once per start (one backend call each, so the local and ros backends both work) and
:func:`combine` merges a gait's flights into the one result the search ranks.

The rule (written down in docs/design.md, "Gaits robust to their start"):

* level (``ok``) only if every start is level and the starts' mean speeds agree within
  ``speed_tolerance`` of their mean: the innovized model then maps a desired speed to a gait
  that flies it whatever the speed it is switched in at. The starts other than the protocol's
  own may be given a wider altitude band (``altitude_band_m``): from a start 3 m/s off, the
  phugoid (about 50 s to decay) is still swinging in the window, and with the protocol's 1 m
  band no gait of a demo-sized search was level from 8, 11 and 16 m/s (docs/results.md);
* objectives: the mean speed and the highest power over the starts (the gait must be paid for
  from its worst start);
* violation (the constraint that ranks infeasible gaits): the sum of the starts' graded
  violations plus the speed disagreement beyond the tolerance, in m/s, so a gait that is level
  from every start but not at one speed is still pushed toward one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from flap_optimizer.core.backend import Backend, Evaluated
from flap_optimizer.core.config import RobustnessConfig
from flap_sim.core.protocol import (
    STATUS_INVALID,
    STATUS_NOT_LEVEL,
    STATUS_OK,
    EvaluationProtocol,
    EvaluationResult,
)


def combine(results: Sequence[EvaluationResult], starts_mps: Sequence[float],
            speed_tolerance: float) -> EvaluationResult:
    """One result from the flights of one gait, one per start (same order as ``starts_mps``)."""
    if len(results) != len(starts_mps) or not results:
        raise ValueError(f'{len(results)} results for {len(starts_mps)} initial speeds')
    speeds = np.array([r.speed_mps for r in results], dtype=np.float64)
    mean_speed = float(speeds.mean())
    spread = float(speeds.max() - speeds.min())
    excess = max(0.0, spread - speed_tolerance * abs(mean_speed))
    violation = float(sum(max(float(r.violation), 0.0) for r in results)) + excess
    reasons = [f'from {v:g} m/s: {r.reason or r.status}' for r, v in
               zip(results, starts_mps, strict=True) if r.status != STATUS_OK]
    if any(r.status == STATUS_INVALID for r in results):
        status = STATUS_INVALID
    elif reasons or excess > 0.0:
        status = STATUS_NOT_LEVEL
        if excess > 0.0:
            reasons.append(f'mean speeds {speeds.min():.3f}-{speeds.max():.3f} m/s differ by '
                           f'more than {speed_tolerance:.1%}')
        violation = max(violation, 1e-9)  # never feasible
    else:
        status = STATUS_OK
        violation = 0.0
    worst_alt = max(results, key=lambda r: abs(r.altitude_change_m))
    out = EvaluationResult(
        speed_mps=mean_speed,
        power_w=max(float(r.power_w) for r in results),
        net_power_w=max(float(r.net_power_w) for r in results),
        altitude_change_m=float(worst_alt.altitude_change_m),
        altitude_band_m=max(float(r.altitude_band_m) for r in results),
        window_s=min(float(r.window_s) for r in results),
        violation=violation,
        status=status,
        reason='; '.join(reasons),
        sim_time_s=float(sum(r.sim_time_s for r in results)),
        wall_time_s=float(sum(r.wall_time_s for r in results)),
    )
    for f in dataclasses.fields(out):  # the kernel's guarantee, kept through the merge
        value = getattr(out, f.name)
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f'combined {f.name} is not finite ({value!r})')
    return out


def start_protocol(protocol: EvaluationProtocol, settings: RobustnessConfig,
                   initial_speed_mps: float) -> EvaluationProtocol:
    """The protocol of one start: its initial speed, and ``settings.altitude_band_m`` (when
    set) unless it is the protocol's own start."""
    out = dataclasses.replace(protocol, initial_speed_mps=initial_speed_mps)
    if settings.altitude_band_m > 0.0 and initial_speed_mps != protocol.initial_speed_mps:
        out = dataclasses.replace(out, altitude_band_m=settings.altitude_band_m)
    return out


def evaluate_robust(backend: Backend, genes: np.ndarray, protocol: EvaluationProtocol,
                    settings: RobustnessConfig) -> list[Evaluated]:
    """Evaluate ``genes`` as the run loop does; from each of ``settings``' starts when enabled."""
    if not settings.enabled:
        return backend.evaluate(genes, protocol)
    starts = settings.initial_speeds_mps
    flights = [backend.evaluate(genes, start_protocol(protocol, settings, v)) for v in starts]
    for v, batch in zip(starts, flights, strict=True):
        if len(batch) != genes.shape[0]:
            raise RuntimeError(f'backend {backend.name} returned {len(batch)} results for '
                               f'{genes.shape[0]} gaits (start {v:g} m/s)')
    out = []
    for i in range(genes.shape[0]):
        per_start = [batch[i] for batch in flights]
        instances = sorted({e.instance for e in per_start})
        out.append(Evaluated(combine([e.result for e in per_start], starts,
                                     settings.speed_tolerance), '+'.join(instances)))
    return out
