"""Bookkeeping of one evaluation shared by both engines: window, guards, graded violation.

Both the scalar reference and the batch engine fill the same raw record (``RAW_*`` indices,
a float array so that compiled code can write it) and ``result_from_raw`` turns it into an
``EvaluationResult``. Conventions:

* the window is the last ``window_s`` rounded down to whole wingbeats, on the step grid;
* power samples are taken at the start of each step (the RK4 first stage) and averaged over
  the steps of the window; speed is the reference point's Delta x / Delta t over the window;
* guards are checked after every step on the new state; a run that trips reports what it flew
  (over the part of the window flown, else over the whole flight) and status ``invalid``;
* violation: 0 when ok; band excess in metres (capped at 999) when not level; for invalid
  ``INVALID_BASE + 1000 (1 - t_trip / duration)`` (earlier trip, larger violation); genes outside
  the design box get ``OUTSIDE_BOX_BASE`` plus their normalised distance to the box.
"""

from __future__ import annotations

import math

import numpy as np

from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES
from flap_sim.core.protocol import (
    STATUS_INVALID,
    STATUS_NOT_LEVEL,
    STATUS_OK,
    EvaluationProtocol,
    EvaluationResult,
)

INVALID_BASE = 1000.0
OUTSIDE_BOX_BASE = 3000.0
NOT_LEVEL_CAP = 999.0

REASON_NONE = 0
REASON_NONFINITE = 1
REASON_PITCH = 2
REASON_SLOW = 3
REASON_FAST = 4
REASON_TEXT = {
    REASON_NONFINITE: 'non-finite state',
    REASON_PITCH: '|pitch| above the limit',
    REASON_SLOW: 'airspeed below the limit',
    REASON_FAST: 'airspeed above the limit',
}

(RAW_TRIP_STEP, RAW_REASON, RAW_LAST_STEP, RAW_X0, RAW_Z0, RAW_X_WS, RAW_Z_WS, RAW_WS_REACHED,
 RAW_X_LAST, RAW_Z_LAST, RAW_DEV_WINDOW, RAW_DEV_ALL, RAW_PPOS_WINDOW, RAW_PNET_WINDOW,
 RAW_N_WINDOW, RAW_PPOS_ALL, RAW_PNET_ALL, RAW_N_ALL, RAW_K_WS, RAW_N_STEPS) = range(20)
RAW_SIZE = 20


def window_steps(protocol: EvaluationProtocol, period_s: float) -> tuple[int, int]:
    """Return (number of steps, index of the window's first step) for a gait period."""
    n_steps = int(round(protocol.duration_s / protocol.dt_s))
    beats = math.floor(protocol.window_s / period_s + 1e-9)
    window = beats * period_s if beats >= 1 else protocol.window_s
    n_window = max(1, min(n_steps, int(round(window / protocol.dt_s))))
    return n_steps, n_steps - n_window


def guard_reason(x: float, z: float, pitch: float, vx: float, vz: float, pitch_rate: float,
                 max_pitch: float, min_airspeed: float, max_airspeed: float) -> int:
    """Reason code of the first guard the state trips (``REASON_NONE`` if none)."""
    total = x + z + pitch + vx + vz + pitch_rate
    if not math.isfinite(total):
        return REASON_NONFINITE
    if abs(pitch) > max_pitch:
        return REASON_PITCH
    speed = math.sqrt(vx * vx + vz * vz)
    if speed < min_airspeed:
        return REASON_SLOW
    if speed > max_airspeed:
        return REASON_FAST
    return REASON_NONE


def box_distance(genes: np.ndarray) -> float:
    """Normalised distance of ``genes`` outside the design box (0 inside, inf if non-finite)."""
    g = np.asarray(genes, dtype=np.float64)
    if not np.all(np.isfinite(g)):
        return math.inf
    width = DESIGN_UPPER - DESIGN_LOWER
    below = np.maximum(DESIGN_LOWER - g, 0.0) / width
    above = np.maximum(g - DESIGN_UPPER, 0.0) / width
    return float(np.sqrt(np.sum(below ** 2 + above ** 2)))


def outside_box_result(genes: np.ndarray, protocol: EvaluationProtocol) -> EvaluationResult:
    """The invalid result of a gene vector outside the design box (not simulated)."""
    g = np.asarray(genes, dtype=np.float64)
    name = 'genes'
    for i, gene in enumerate(GENE_NAMES):
        lo, hi = DESIGN_LOWER[i] - 1e-12, DESIGN_UPPER[i] + 1e-12
        if not math.isfinite(g[i]) or not lo <= g[i] <= hi:
            name = gene
            break
    dist = box_distance(g)
    violation = OUTSIDE_BOX_BASE + (min(dist, 1e6) if math.isfinite(dist) else 1e6)
    return EvaluationResult(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, violation, STATUS_INVALID,
                            f'{name} outside the design box', 0.0, 0.0)


def in_box(genes: np.ndarray) -> bool:
    """True when every gene is finite and inside the design box (1e-12 tolerance)."""
    g = np.asarray(genes, dtype=np.float64)
    return bool(np.all(np.isfinite(g)) and np.all(g >= DESIGN_LOWER - 1e-12)
                and np.all(g <= DESIGN_UPPER + 1e-12))


def _finite(value: float) -> float:
    return float(value) if math.isfinite(value) else 0.0


def result_from_raw(raw: np.ndarray, protocol: EvaluationProtocol,
                    wall_time_s: float = 0.0) -> EvaluationResult:
    """Turn a raw record into an ``EvaluationResult`` (every float finite)."""
    dt = protocol.dt_s
    k_ws = int(raw[RAW_K_WS])
    last = int(raw[RAW_LAST_STEP])
    tripped = raw[RAW_TRIP_STEP] >= 0
    if raw[RAW_WS_REACHED] > 0 and last > k_ws:
        span = (last - k_ws) * dt
        speed = (raw[RAW_X_LAST] - raw[RAW_X_WS]) / span
        dz = raw[RAW_Z_LAST] - raw[RAW_Z_WS]
        dev = raw[RAW_DEV_WINDOW]
        n = max(raw[RAW_N_WINDOW], 1.0)
        ppos, pnet = raw[RAW_PPOS_WINDOW] / n, raw[RAW_PNET_WINDOW] / n
        window = span
    else:
        span = max(last, 1) * dt
        speed = (raw[RAW_X_LAST] - raw[RAW_X0]) / span
        dz = raw[RAW_Z_LAST] - raw[RAW_Z0]
        dev = raw[RAW_DEV_ALL]
        n = max(raw[RAW_N_ALL], 1.0)
        ppos, pnet = raw[RAW_PPOS_ALL] / n, raw[RAW_PNET_ALL] / n
        window = 0.0
    speed, ppos, pnet, dz, dev = (float(v) for v in (speed, ppos, pnet, dz, dev))
    values = (speed, ppos, pnet, dz, dev)
    sim_time = last * dt
    if tripped or not all(math.isfinite(v) for v in values):
        reason = REASON_TEXT.get(int(raw[RAW_REASON]), 'non-finite result')
        t_trip = (raw[RAW_TRIP_STEP] if tripped else last) * dt
        violation = float(INVALID_BASE + 1000.0 * (1.0 - t_trip / protocol.duration_s))
        return EvaluationResult(
            _finite(speed), _finite(ppos), _finite(pnet), _finite(dz), _finite(dev),
            window, violation, STATUS_INVALID, f'{reason} at t={t_trip:.3f} s', sim_time,
            wall_time_s)
    if dev > protocol.altitude_band_m:
        return EvaluationResult(
            speed, ppos, pnet, dz, dev, window,
            min(dev - protocol.altitude_band_m, NOT_LEVEL_CAP), STATUS_NOT_LEVEL,
            f'altitude band {dev:.3f} m > {protocol.altitude_band_m:g} m', sim_time, wall_time_s)
    return EvaluationResult(speed, ppos, pnet, dz, dev, window, 0.0, STATUS_OK, '', sim_time,
                            wall_time_s)
