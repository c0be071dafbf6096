"""Parsing of ``flap fly`` speed lists and in-flight schedules (``0:11,20:15,...``)."""

from __future__ import annotations

import math


def parse_speeds(text: str) -> list[float]:
    """``'8,10,11'`` -> ``[8.0, 10.0, 11.0]``; ValueError names the bad entry."""
    speeds: list[float] = []
    for part in str(text).split(','):
        part = part.strip()
        if not part:
            continue
        try:
            v = float(part)
        except ValueError:
            raise ValueError(f'speeds: {part!r} is not a number') from None
        if not math.isfinite(v) or v <= 0.0:
            raise ValueError(f'speeds: {part!r} must be a finite speed > 0 m/s')
        speeds.append(v)
    if not speeds:
        raise ValueError('speeds: give at least one speed, e.g. 8,10,11')
    return speeds


def parse_schedule(text: str) -> list[tuple[float, float]]:
    """``'0:11,20:15'`` -> ``[(0.0, 11.0), (20.0, 15.0)]`` (sim time s, speed m/s).

    Times must start at 0 and increase strictly; speeds must be finite and > 0.
    """
    steps: list[tuple[float, float]] = []
    for part in str(text).split(','):
        part = part.strip()
        if not part:
            continue
        if ':' not in part:
            raise ValueError(f'schedule: {part!r} must be TIME_S:SPEED_MPS')
        t_text, v_text = part.split(':', 1)
        try:
            t, v = float(t_text), float(v_text)
        except ValueError:
            raise ValueError(f'schedule: {part!r} must be TIME_S:SPEED_MPS numbers') from None
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f'schedule: time in {part!r} must be finite and >= 0')
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f'schedule: speed in {part!r} must be finite and > 0')
        if steps and t <= steps[-1][0]:
            raise ValueError(f'schedule: times must increase strictly, {part!r} does not')
        steps.append((t, v))
    if not steps:
        raise ValueError('schedule: give at least one TIME_S:SPEED_MPS step')
    if steps[0][0] != 0.0:
        raise ValueError('schedule: the first step must be at time 0')
    return steps
