"""Report sections on in-flight speed changes and the memory effect (called by ``report.py``).

Reads only what ``flap fly`` wrote: ``transitions/`` (open loop) and ``transitions_closed/``
(``transitions.csv`` with the per-step metrics of ``core/analysis.step_rows``, and
``transitions.png``), and the memory-effect flights ``memory/init<V0>/`` and
``memory_closed/init<V0>/`` (``flap fly --speeds ... --initial-speed V0``: ``speed_table.csv``),
from which it draws ``memory/memory.png``. Each table sits beside issue 14's targets.
"""

from __future__ import annotations

import re
from pathlib import Path

from flap_pipeline.readers import fmt, image, number, read_csv

#: Issue 14's targets for the closed loop.
TARGET_ERROR_PCT = 3.0
TARGET_SETTLING_S = 10.0
TARGET_PTP_MPS = 1.0
TARGET_EXCURSION_M = 10.0
TARGET_MEMORY_ALTITUDE_M = 5.0


def _na(value: float, digits: int = 2) -> str:
    return fmt(value, digits, missing='n/a')


def _step_verdict(ok: bool, complete: str | None) -> str:
    """A step's 'meets targets' cell: an incomplete step (the flight ended) says so."""
    if complete == 'False':
        return 'no: the flight ended before this step did'
    return 'yes' if ok else 'no'


def transitions_section(lines: list[str], out: Path, root: Path) -> None:
    """Per-step metrics of the schedule, open and closed loop side by side, and the figures."""
    runs = [(name, read_csv(root / name / 'transitions.csv'))
            for name in ('transitions', 'transitions_closed')]
    runs = [(name, rows) for name, rows in runs if rows]
    lines += ['### In-flight speed changes: per-step metrics', '']
    if not runs:
        lines += ['*No schedule flights found (`transitions*/transitions.csv` missing).*', '']
        return
    lines += ['Per step: settling time of the wingbeat-averaged speed into ±5 % of the desired '
              "speed (n/a: not by the step's end), its peak-to-peak and the error of the mean "
              "over the step's last 5 s, and the altitude change over the step. Targets "
              f'(closed loop): error ≤ {TARGET_ERROR_PCT:g} %, settled within '
              f'{TARGET_SETTLING_S:g} s, residual ≤ {TARGET_PTP_MPS:g} m/s, the whole schedule '
              f'within ±{TARGET_EXCURSION_M:g} m of its start altitude. A desired speed outside '
              "the model's domain is clamped, so its error measures the clamp.", '',
              '| loop | t command s | desired m/s | settling s | residual p-p m/s '
              '| last 5 s error % | altitude change m | meets targets |',
              '|---|---|---|---|---|---|---|---|']
    for name, rows in runs:
        loop = 'closed (phugoid)' if name.endswith('closed') else 'open'
        for r in rows:
            err, settle = number(r.get('last_error_pct')), number(r.get('settling_time_s'))
            ptp = number(r.get('residual_ptp_mps'))
            ok = (err <= TARGET_ERROR_PCT and settle <= TARGET_SETTLING_S
                  and ptp <= TARGET_PTP_MPS)
            lines.append(f"| {loop} | {_na(number(r.get('t_command_s')), 1)} "
                         f"| {_na(number(r.get('desired_mps')), 1)} | {_na(settle, 1)} "
                         f"| {_na(ptp)} | {_na(err, 1)} "
                         f"| {_na(number(r.get('step_altitude_change_m')), 1)} "
                         f"| {_step_verdict(ok, r.get('complete'))} |")
    lines.append('')
    for name, rows in runs:
        excursion = number(rows[0].get('max_altitude_excursion_m'))
        verdict = 'within' if excursion <= TARGET_EXCURSION_M else 'outside'
        lines.append(f'- {name}: largest altitude excursion {_na(excursion, 1)} m ({verdict} '
                     f'±{TARGET_EXCURSION_M:g} m).')
    lines.append('')
    image(lines, out, root / 'transitions_closed' / 'transitions.png',
           'In-flight speed changes, closed loop (phugoid)')


def _memory_runs(base: Path) -> dict[float, dict[float, dict[str, str]]]:
    """``{initial speed: {desired: speed-table row}}`` from ``base/init<V0>/speed_table.csv``."""
    runs: dict[float, dict[float, dict[str, str]]] = {}
    for path in sorted(base.glob('init*/speed_table.csv')):
        match = re.fullmatch(r'init([0-9.]+)', path.parent.name)
        if not match:
            continue
        runs[float(match.group(1))] = {number(r.get('desired_mps')): r for r in read_csv(path)}
    return runs


def plot_memory(tables: dict[str, dict[float, dict[float, dict[str, str]]]],
                path: Path) -> Path:
    """Error and altitude change against desired speed, one line per initial speed and loop."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ae, az) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for (label, runs), style in zip(tables.items(), ('-o', '--s'), strict=False):
        for i, (v0, rows) in enumerate(sorted(runs.items())):
            desired = sorted(rows)
            err = [number(rows[d].get('abs_error_pct')) for d in desired]
            dz = [number(rows[d].get('altitude_change_m')) for d in desired]
            ae.plot(desired, err, style, color=f'C{i}', label=f'{label}, start {v0:g} m/s')
            az.plot(desired, dz, style, color=f'C{i}')
    ae.axhline(TARGET_ERROR_PCT, color='0.5', lw=0.8, ls=':')
    for sign in (1, -1):
        az.axhline(sign * TARGET_MEMORY_ALTITUDE_M, color='0.5', lw=0.8, ls=':')
    ae.set_ylabel('abs. speed error (%)')
    az.set_ylabel('altitude change over the window (m)')
    az.set_xlabel('desired speed (m/s)')
    ae.set_title('Memory effect: constant-speed flights from several initial speeds')
    for ax in (ae, az):
        ax.grid(alpha=0.3)
    ae.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def memory_section(lines: list[str], out: Path, root: Path) -> None:
    """The memory effect: error and altitude change per desired and initial speed."""
    tables = {label: _memory_runs(root / name)
              for label, name in (('open', 'memory'), ('closed', 'memory_closed'))}
    tables = {k: v for k, v in tables.items() if v}
    lines += ['### The memory effect: constant speed from several initial speeds', '']
    if not tables:
        lines += ['*No memory-effect flights found (`memory/init<V0>/speed_table.csv`).*', '']
        return
    lines += ['Each flight starts level at the initial speed and flies the gait of the desired '
              'speed; error and altitude change over the last 20 s (whole wingbeats). Target '
              f'(closed loop): error ≤ {TARGET_ERROR_PCT:g} % and |altitude change| ≤ '
              f'{TARGET_MEMORY_ALTITUDE_M:g} m from every start.', '',
              '| loop | desired m/s | ' + ' | '.join(
                  f'start {v0:g}: error % / Δz m' for v0 in sorted(next(iter(
                      tables.values())))) + ' |',
              '|---|---|' + '---|' * len(next(iter(tables.values())))]
    for label, runs in tables.items():
        starts = sorted(runs)
        for desired in sorted({d for rows in runs.values() for d in rows}):
            cells = []
            for v0 in starts:
                row = runs[v0].get(desired)
                cells.append('–' if row is None else
                             f"{_na(number(row.get('abs_error_pct')), 1)} / "
                             f"{_na(number(row.get('altitude_change_m')), 1)}")
            lines.append(f'| {label} | {desired:g} | ' + ' | '.join(cells) + ' |')
    lines.append('')
    figure = plot_memory(tables, root / 'memory' / 'memory.png')
    image(lines, out, figure, 'Memory effect')


def flight_sections(lines: list[str], out: Path, root: Path) -> None:
    """Both sections, in order (the one call ``report.py`` makes)."""
    transitions_section(lines, out, root)
    memory_section(lines, out, root)
