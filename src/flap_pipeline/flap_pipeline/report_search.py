"""Report sections of the search stages: gait families, continuation, branches, checks.

Read-only over a pipeline directory: ``families/families.json`` (``flap families``),
``extend/extension.json`` (``flap extend``), ``analysis/summary.json`` (branches and the model
choice of ``flap analyze``), ``baseline/baseline.csv`` and ``front_check/baseline.csv``
(``flap baseline``), ``fly_closed/speed_table.csv`` (closed-loop flights).
"""

from __future__ import annotations

import math
from pathlib import Path

from flap_pipeline.readers import fmt, number, read_csv, read_json

#: The front check's target: the front's power within this of the independent search's best.
FRONT_CHECK_TOLERANCE = 0.05


def families_section(lines: list[str], root: Path) -> None:
    """What the gait-family probe sampled and found."""
    meta = read_json(root / 'families' / 'families.json')
    if meta is None:
        return
    seeded = sorted(f'{p.parent.parent.name}/{p.parent.name}'
                    for p in (root / 'optimize').glob('*/run*/run.json')
                    if (read_json(p) or {}).get('seed_gaits_sha256'))
    where = (f"the initial population of {', '.join(seeded)}" if seeded else
             'no run here (no run.json of optimize/ records them)')
    lines += ['### Gait families (seeds of the searches)', '',
              'Latin-hypercube probes of three strata of the design box '
              '(`flap_optimizer/core/families.py` says why these); the level and nearly level '
              f'gaits found open {where}.', '',
              '| stratum | gaits | flew 60 s | level | level speeds m/s | seeds (level) |',
              '|---|---|---|---|---|---|']
    for o in meta.get('outcomes', []):
        span = o.get('level_speed_range_mps')
        where = f'{fmt(span[0])} – {fmt(span[1])}' if span else '–'
        lines.append(f"| {o.get('stratum')} | {o.get('samples')} | "
                     f"{o.get('flew_whole_flight')} | {o.get('level')} | {where} | "
                     f"{o.get('seeds')} ({o.get('seeds_level')}) |")
    lines += ['', f"{meta.get('evaluations', '–')} evaluations, {meta.get('wall_s', '–')} s.",
              '']


def u_section(lines: list[str], root: Path) -> None:
    """The U's two arms, its branches, and the model the analysis chose."""
    summary = read_json(root / 'analysis' / 'summary.json')
    front = read_csv(root / 'analysis' / 'merged_front.csv')
    if summary is None or not front:
        return
    speed = [number(r.get('speed_mps')) for r in front]
    v_min = number(summary.get('min_power_speed_mps'))
    left = sum(1 for v in speed if v < v_min)
    right = sum(1 for v in speed if v > v_min)
    lines += ['### The whole U', '',
              f'{len(speed)} points from {fmt(min(speed))} to {fmt(max(speed))} m/s; '
              f"{left} slower than the minimum-power speed ({fmt(v_min)} m/s, "
              f"{fmt(summary.get('min_power_w'))} W) and {right} faster.", '']
    branches = summary.get('branches') or []
    if branches:
        lines += ['Branches of the front found by the analysis (split at its speed gaps, '
                  'then where neighbouring points jump in gene space; '
                  '`flap_optimizer/innovization/branches.py`):', '',
                  '| branch | points | speed m/s | power W | median dihedral amplitude deg | '
                  'median period s | cut from the branch below |',
                  '|---|---|---|---|---|---|---|']
        for b in branches:
            lines.append(f"| {b.get('branch')} | {b.get('points')} | "
                         f"{fmt(b['speed_mps'][0])} – {fmt(b['speed_mps'][1])} | "
                         f"{fmt(b['power_w'][0], 1)} – {fmt(b['power_w'][1], 1)} | "
                         f"{fmt(b.get('median_dihedral_amplitude_deg'), 0)} | "
                         f"{fmt(b.get('median_period_s'))} | "
                         f"{b.get('cut_below', 'not recorded') or '–'} |")
        lines.append('')
    runs = summary.get('model_runs') or {}
    if runs:
        chosen = runs.get('chosen')
        names = ', '.join(chosen) if isinstance(chosen, list) else chosen
        lines += [f"Runs the model is fitted on: **{names}** — {runs.get('reason')}. The "
                  "branches above are those of every run; the model's pieces and degrees "
                  "below are those of its runs' front.", '']
    choice = summary.get('model_choice') or {}
    if choice:
        lines += [f"Model: **{choice.get('chosen')}** — {choice.get('reason')}.", '']
    cap = summary.get('degree_cap') or {}
    if cap:
        lines += [f"Polynomial degrees: **at most {cap.get('chosen')}** — {cap.get('reason')}.",
                  '']


def extension_section(lines: list[str], root: Path) -> None:
    """Where each end's continuation stopped, and at what cost."""
    info = read_json(root / 'extend' / 'extension.json')
    if info is None:
        return
    start = info.get('start_front_mps') or [math.nan, math.nan]
    lines += ['### Continuation of both ends', '',
              f"From the searches' front ({fmt(start[0])} – {fmt(start[1])} m/s), one target "
              f"every {fmt(info.get('step_mps'))} m/s outwards, "
              f"{info.get('evaluations_per_target')} evaluations each, until a target has no "
              'level gait (`extend/extension.csv` holds every target).', '',
              '| end | targets tried | reached | furthest m/s | stopped because | '
              'evaluations |', '|---|---|---|---|---|---|']
    names = {'min_speed': 'slow', 'max_speed': 'fast'}
    for side, s in (info.get('sides') or {}).items():
        lines.append(f"| {names.get(side, side)} | {s.get('targets')} | {s.get('reached')} | "
                     f"{fmt(s.get('furthest_speed_mps'))} | {s.get('stop_reason')} | "
                     f"{s.get('evaluations')} |")
    lines.append('')


def front_check_section(lines: list[str], root: Path) -> None:
    """The front against longer independent fixed-speed searches."""
    rows = read_csv(root / 'front_check' / 'baseline.csv')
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
        search, front = number(r.get('power_w')), number(r.get('front_power_near_speed_w'))
        ratio = front / search if search > 0 else math.nan
        if not math.isfinite(search):
            verdict = 'the search found nothing level'
        elif not math.isfinite(front):
            verdict = 'outside the front'
        else:
            verdict = 'pass' if ratio <= 1.0 + FRONT_CHECK_TOLERANCE else 'FAIL'
        lines.append(f"| {r.get('target_mps')} | {fmt(r.get('speed_mps'))} | {fmt(search)} | "
                     f"{fmt(front)} | {fmt(ratio, 3)} | {r.get('evaluations')} | {verdict} |")
    lines.append('')


def baseline_budget_line(lines: list[str], root: Path) -> None:
    """How the single-objective baseline's budget was set."""
    rows = read_csv(root / 'baseline' / 'baseline.csv')
    summary = read_json(root / 'analysis' / 'summary.json') or {}
    total = (summary.get('evaluations') or {}).get('nsga2_total')
    if rows and total:
        spent = sum(int(number(r.get('evaluations'))) for r in rows
                    if math.isfinite(number(r.get('evaluations'))))
        lines += [f'The baseline got the {int(total):,} evaluations NSGA-II spent, shared by its '
                  f'{len(rows)} targets ({spent:,} spent).', '']


def closed_loop_section(lines: list[str], root: Path, paper: dict[float, tuple[float, float]]
                        ) -> None:
    """The closed-loop speed table beside the open-loop one."""
    closed = read_csv(root / 'fly_closed' / 'speed_table.csv')
    if not closed:
        return
    open_loop = {number(r.get('desired_mps')): r
                 for r in read_csv(root / 'fly' / 'speed_table.csv')}
    def seconds(column: str) -> str:
        values = sorted({round(v) for r in closed if math.isfinite(v := number(r.get(column)))})
        return '/'.join(str(v) for v in values) or '?'

    lines += ['### Closed loop at constant desired speed', '',
              '`fly_closed/`: the calibrated model with the speed loop on, '
              f'{seconds("sim_time_s")} s flights, the error over the last '
              f'{seconds("window_s")} s.', '',
              '| desired m/s | closed loop mean m/s | closed loop error % | altitude change m | '
              'open loop error % | paper error % (open loop) |', '|---|---|---|---|---|---|']
    for r in closed:
        desired = number(r.get('desired_mps'))
        ref = paper.get(desired)
        lines.append(f"| {desired:g} | {fmt(r.get('mean_mps'))} | "
                     f"{fmt(r.get('abs_error_pct'), 1)} | {fmt(r.get('altitude_change_m'))} | "
                     f"{fmt(open_loop.get(desired, {}).get('abs_error_pct'), 1)} | "
                     f"{ref[1] if ref else '–'} |")
    lines.append('')
