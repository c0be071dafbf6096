"""Report sections of the search stages: gait families, continuation, branches, checks.

Read-only over a pipeline directory: ``families/families.json`` (``flap families``),
``extend/extension.json`` (``flap extend``), ``analysis/summary.json`` (branches and the model
choice of ``flap analyze``), ``baseline/baseline.csv`` and ``front_check/baseline.csv``
(``flap baseline``), ``fly_closed/speed_table.csv`` (closed-loop flights).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

#: The front check's target: the front's power within this of the independent search's best.
FRONT_CHECK_TOLERANCE = 0.05


def _json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _rows(path: Path) -> list[dict[str, str]]:
    try:
        with path.open(newline='', encoding='utf-8') as handle:
            return list(csv.DictReader(handle))
    except OSError:
        return []


def _num(value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return math.nan
    return number


def _f(value: Any, digits: int = 2) -> str:
    number = _num(value)
    return f'{number:.{digits}f}' if math.isfinite(number) else '–'


def families_section(lines: list[str], root: Path) -> None:
    """What the gait-family probe sampled and found."""
    meta = _json(root / 'families' / 'families.json')
    if meta is None:
        return
    lines += ['### Gait families (seeds of the searches)', '',
              'Latin-hypercube probes of three strata of the design box '
              '(`flap_optimizer/core/families.py` says why these); the level and nearly level '
              "gaits found open both searches' initial populations.", '',
              '| stratum | gaits | flew 60 s | level | level speeds m/s | seeds (level) |',
              '|---|---|---|---|---|---|']
    for o in meta.get('outcomes', []):
        span = o.get('level_speed_range_mps')
        where = f'{_f(span[0])} – {_f(span[1])}' if span else '–'
        lines.append(f"| {o.get('stratum')} | {o.get('samples')} | "
                     f"{o.get('flew_whole_flight')} | {o.get('level')} | {where} | "
                     f"{o.get('seeds')} ({o.get('seeds_level')}) |")
    lines += ['', f"{meta.get('evaluations', '–')} evaluations, {meta.get('wall_s', '–')} s.",
              '']


def u_section(lines: list[str], root: Path) -> None:
    """The U's two arms, its branches, and the model the analysis chose."""
    summary = _json(root / 'analysis' / 'summary.json')
    front = _rows(root / 'analysis' / 'merged_front.csv')
    if summary is None or not front:
        return
    speed = [_num(r.get('speed_mps')) for r in front]
    v_min = _num(summary.get('min_power_speed_mps'))
    left = sum(1 for v in speed if v < v_min)
    right = sum(1 for v in speed if v > v_min)
    lines += ['### The whole U', '',
              f'{len(speed)} points from {_f(min(speed))} to {_f(max(speed))} m/s; '
              f"{left} slower than the minimum-power speed ({_f(v_min)} m/s, "
              f"{_f(summary.get('min_power_w'))} W) and {right} faster.", '']
    branches = summary.get('branches') or []
    if branches:
        lines += ['Branches of the front found by the analysis (split where neighbouring '
                  'points jump in gene space; `flap_optimizer/innovization/branches.py`):', '',
                  '| branch | points | speed m/s | power W | median dihedral amplitude deg | '
                  'median period s |', '|---|---|---|---|---|---|']
        for b in branches:
            lines.append(f"| {b.get('branch')} | {b.get('points')} | "
                         f"{_f(b['speed_mps'][0])} – {_f(b['speed_mps'][1])} | "
                         f"{_f(b['power_w'][0], 1)} – {_f(b['power_w'][1], 1)} | "
                         f"{_f(b.get('median_dihedral_amplitude_deg'), 0)} | "
                         f"{_f(b.get('median_period_s'))} |")
        lines.append('')
    choice = summary.get('model_choice') or {}
    if choice:
        lines += [f"Model: **{choice.get('chosen')}** — {choice.get('reason')}.", '']


def extension_section(lines: list[str], root: Path) -> None:
    """Where each end's continuation stopped, and at what cost."""
    info = _json(root / 'extend' / 'extension.json')
    if info is None:
        return
    start = info.get('start_front_mps') or [math.nan, math.nan]
    lines += ['### Continuation of both ends', '',
              f"From the searches' front ({_f(start[0])} – {_f(start[1])} m/s), one target "
              f"every {_f(info.get('step_mps'))} m/s outwards, "
              f"{info.get('evaluations_per_target')} evaluations each, until a target has no "
              'level gait (`extend/extension.csv` holds every target).', '',
              '| end | targets tried | reached | furthest m/s | stopped because | '
              'evaluations |', '|---|---|---|---|---|---|']
    names = {'min_speed': 'slow', 'max_speed': 'fast'}
    for side, s in (info.get('sides') or {}).items():
        lines.append(f"| {names.get(side, side)} | {s.get('targets')} | {s.get('reached')} | "
                     f"{_f(s.get('furthest_speed_mps'))} | {s.get('stop_reason')} | "
                     f"{s.get('evaluations')} |")
    lines.append('')


def front_check_section(lines: list[str], root: Path) -> None:
    """The front against longer independent fixed-speed searches."""
    rows = _rows(root / 'front_check' / 'baseline.csv')
    if not rows:
        return
    lines += ['### Front check: independent fixed-speed searches', '',
              'A GA minimizing power at each speed (within 0.25 m/s, level), started from the '
              "optimizer's seeded population and not from the front; the front passes where "
              f'its power at the speed found is within {FRONT_CHECK_TOLERANCE:.0%} of the '
              "search's best, or below it.", '',
              '| target m/s | search: speed m/s | search: power W | front there W | '
              'front / search | evaluations | verdict |', '|---|---|---|---|---|---|---|']
    for r in rows:
        search, front = _num(r.get('power_w')), _num(r.get('front_power_near_speed_w'))
        ratio = front / search if search > 0 else math.nan
        if not math.isfinite(search):
            verdict = 'the search found nothing level'
        elif not math.isfinite(front):
            verdict = 'outside the front'
        else:
            verdict = 'pass' if ratio <= 1.0 + FRONT_CHECK_TOLERANCE else 'FAIL'
        lines.append(f"| {r.get('target_mps')} | {_f(r.get('speed_mps'))} | {_f(search)} | "
                     f"{_f(front)} | {_f(ratio, 3)} | {r.get('evaluations')} | {verdict} |")
    lines.append('')


def baseline_budget_line(lines: list[str], root: Path) -> None:
    """How the single-objective baseline's budget was set."""
    rows = _rows(root / 'baseline' / 'baseline.csv')
    summary = _json(root / 'analysis' / 'summary.json') or {}
    total = (summary.get('evaluations') or {}).get('nsga2_total')
    if rows and total:
        spent = sum(int(_num(r.get('evaluations'))) for r in rows
                    if math.isfinite(_num(r.get('evaluations'))))
        lines += [f'The baseline got the {int(total):,} evaluations NSGA-II spent, shared by its '
                  f'{len(rows)} targets ({spent:,} spent).', '']


def closed_loop_section(lines: list[str], root: Path, paper: dict[float, tuple[float, float]]
                        ) -> None:
    """The closed-loop speed table beside the open-loop one."""
    closed = _rows(root / 'fly_closed' / 'speed_table.csv')
    if not closed:
        return
    open_loop = {_num(r.get('desired_mps')): r for r in _rows(root / 'fly' / 'speed_table.csv')}
    lines += ['### Closed loop at constant desired speed', '',
              '`fly_closed/`: the calibrated model with the speed loop on, 120 s flights, the '
              'error over the last 20 s.', '',
              '| desired m/s | closed loop mean m/s | closed loop error % | altitude change m | '
              'open loop error % | paper error % (open loop) |', '|---|---|---|---|---|---|']
    for r in closed:
        desired = _num(r.get('desired_mps'))
        ref = paper.get(desired)
        lines.append(f"| {desired:g} | {_f(r.get('mean_mps'))} | "
                     f"{_f(r.get('abs_error_pct'), 1)} | {_f(r.get('altitude_change_m'))} | "
                     f"{_f(open_loop.get(desired, {}).get('abs_error_pct'), 1)} | "
                     f"{ref[1] if ref else '–'} |")
    lines.append('')
