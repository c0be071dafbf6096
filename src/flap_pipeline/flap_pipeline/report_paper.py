"""The paper-scale section of ``flap report``: the published runs of the paper's protocol.

Reads a ``flap publish`` directory (``<experiment>/run<k>/`` with ``run.json``, ``front.csv``,
``hypervolume.csv`` and ``evaluations.json``), the pipeline directory the report is written for
(its ``analysis/``: the front after the continuation stage; ``fly*/``: the controller) and, when
present, a ``make demo`` output directory for the column beside it. It renders the evaluation
counts per run (total and distinct), the run-to-run spread of each experiment, the hypervolume
per generation of every run, the merged front of the NSGA-II runs alone against the front after
continuation, and one table of the paper's protocol, the demo pipeline and the paper's figures.
A number that no stage produced is shown as *not run*; nothing is estimated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flap_pipeline.readers import fmt, image, number, read_csv, read_json

#: The issue's targets for the paper-scale run: the merged front spans <= 8 to >= 24 m/s, and
#: the controller flies every paper speed within 5 %.
TARGET_LOW_MPS = 8.0
TARGET_HIGH_MPS = 24.0
TARGET_ERROR_PCT = 5.0
#: Section IV: the seven desired speeds of the controller test, and the paper's open-loop errors.
PAPER_ERRORS_PCT = {8.0: 27.0, 10.0: 6.4, 11.0: 2.0, 13.0: 3.5, 15.0: 2.6, 20.0: 12.0,
                    25.0: 36.0}
PAPER_MIN_POWER = '24 W at 10.7 m/s'
PAPER_EXTENT = 'about 6 – 25 (Fig. 1)'
PAPER_DISTINCT_PER_RUN = 200_000
PAPER_RUNS = 6
NOT_RUN = 'not run'
#: The controller's flights, as scripts/demo.sh names their directories.
FLIGHTS = (('fly', 'open loop, calibrated'), ('fly_uncalibrated', 'open loop, uncalibrated'),
           ('fly_closed', 'closed loop'))
FIGURES = {'fronts': 'paper_runs_fronts.png', 'hypervolume': 'paper_hypervolume.png',
           'before_after': 'paper_front_before_after.png'}


@dataclass(frozen=True)
class PublishedRun:
    """One run read from a published (or a full) run directory."""

    experiment: str
    run: int
    meta: dict[str, Any]
    counts: dict[str, Any] | None
    history: np.ndarray
    speed: np.ndarray
    power: np.ndarray

    @property
    def label(self) -> str:
        """E.g. ``max_speed/run0``."""
        return f'{self.experiment}/run{self.run}'

    @property
    def total(self) -> int | None:
        """Evaluations, from ``evaluations.json`` or else ``run.json``."""
        value = (self.counts or {}).get('evaluations_total', self.meta.get('evaluations'))
        return value if isinstance(value, int) else None

    @property
    def distinct(self) -> int | None:
        """Distinct evaluations (``evaluations.json``), None when not counted."""
        value = (self.counts or {}).get('evaluations_distinct')
        return value if isinstance(value, int) else None

    @property
    def wall_s(self) -> float:
        """The run's wall time (``run.json`` timing), NaN when not recorded."""
        timing = self.meta.get('timing')
        return number(timing.get('total_s')) if isinstance(timing, dict) else math.nan

    @property
    def population(self) -> Any:
        """Population size from the run's config."""
        config = self.meta.get('config')
        algorithm = config.get('algorithm') if isinstance(config, dict) else None
        return algorithm.get('population', '?') if isinstance(algorithm, dict) else '?'


def _columns(rows: list[dict[str, str]], names: Sequence[str]) -> np.ndarray:
    data = np.array([[number(r.get(n)) for n in names] for r in rows], dtype=np.float64)
    data = data.reshape(-1, len(names))
    return data[np.all(np.isfinite(data), axis=1)]


def load_runs(directory: Path) -> list[PublishedRun]:
    """Every run directory under ``directory`` with a readable ``run.json``, sorted."""
    runs = []
    for path in sorted(directory.rglob('run.json')):
        meta = read_json(path)
        if (meta is None or meta.get('experiment') not in ('max_speed', 'min_speed')
                or not isinstance(meta.get('run'), int)):
            continue
        front = _columns(read_csv(path.parent / 'front.csv'), ('speed_mps', 'power_w'))
        history = _columns(read_csv(path.parent / 'hypervolume.csv'),
                           ('generation', 'evaluations', 'hypervolume'))
        runs.append(PublishedRun(str(meta['experiment']), int(meta['run']), meta,
                                 read_json(path.parent / 'evaluations.json'), history,
                                 front[:, 0], front[:, 1]))
    return sorted(runs, key=lambda r: (r.experiment, r.run))


# ---------------------------------------------------------------- fronts


@dataclass(frozen=True)
class Front:
    """A merged U: speeds sorted, powers, and the gaps found in it."""

    speed: np.ndarray
    power: np.ndarray
    gaps: tuple[tuple[float, float], ...]

    @property
    def v_min(self) -> float:
        """Speed of the minimum-power point."""
        return float(self.speed[int(np.argmin(self.power))])

    def arms(self) -> tuple[int, int]:
        """Points slower and faster than the minimum-power speed."""
        return int(np.sum(self.speed < self.v_min)), int(np.sum(self.speed > self.v_min))


def nsga2_front(directory: Path) -> Front | None:
    """The merged front of the NSGA-II runs under ``directory`` alone (as flap analyze merges)."""
    from flap_optimizer.innovization.front import merge_fronts
    from flap_optimizer.innovization.runs import discover

    try:
        merged = merge_fronts(discover([directory]))
    except ValueError:
        return None
    return Front(merged.speed_mps, merged.power_w, merged.gaps)


def analysis_front(analysis: Path) -> Front | None:
    """The merged front an analysis wrote (``merged_front.csv``, gaps from ``summary.json``)."""
    data = _columns(read_csv(analysis / 'merged_front.csv'), ('speed_mps', 'power_w'))
    if not len(data):
        return None
    data = data[np.argsort(data[:, 0], kind='stable')]
    gaps = (read_json(analysis / 'summary.json') or {}).get('gaps_mps') or []
    return Front(data[:, 0], data[:, 1], tuple((number(a), number(b)) for a, b in gaps))


def power_spread(fronts: Sequence[tuple[np.ndarray, np.ndarray]], points: int = 41
                 ) -> tuple[float, float] | None:
    """Median relative power spread between runs, cheaper half and costlier half of the front.

    Over the speeds every run's front covers, each front's power is interpolated on ``points``
    speeds; the spread at a speed is (highest - lowest) / lowest over the runs. The speeds are
    split at the median of the runs' mean power there: the paper's "similar pareto front, except
    for points at highest energy" is a small first number and a larger second one.
    """
    usable = [(s, p) for s, p in fronts if s.size >= 2]
    if len(usable) < 2:
        return None
    lo, hi = max(float(s.min()) for s, _ in usable), min(float(s.max()) for s, _ in usable)
    if not hi > lo:
        return None
    grid = np.linspace(lo, hi, points)
    curves = np.array([np.interp(grid, s[np.argsort(s)], p[np.argsort(s)]) for s, p in usable])
    if np.any(curves <= 0.0):
        return None
    spread = (curves.max(axis=0) - curves.min(axis=0)) / curves.min(axis=0)
    mean = curves.mean(axis=0)
    cheap = mean <= np.median(mean)
    return float(np.median(spread[cheap])), float(np.median(spread[~cheap]))


def _hv_convergence(history: np.ndarray) -> tuple[float, float]:
    """(first generation at 99 % of the final HV, HV gained over the last 10 % of generations)."""
    if not len(history) or history[-1, 2] <= 0.0:
        return math.nan, math.nan
    final = history[-1, 2]
    reached = float(history[np.argmax(history[:, 2] >= 0.99 * final), 0])
    before = history[history[:, 0] <= 0.9 * history[-1, 0]]
    gain = (final - before[-1, 2]) / final if len(before) else math.nan
    return reached, float(gain)


# ---------------------------------------------------------------- figures


def _figure(width: float, height: float, panels: int = 1) -> tuple[Any, list[Any]]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout='constrained')
    return fig, [fig.add_subplot(1, panels, i + 1) for i in range(panels)]


def _save(fig: Any, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def plot_run_fronts(runs: Sequence[PublishedRun], path: Path) -> Path:
    """Each experiment's runs' fronts overlaid, one panel per experiment."""
    experiments = sorted({r.experiment for r in runs})
    fig, axes = _figure(5.0 * len(experiments), 4.2, len(experiments))
    for ax, experiment in zip(axes, experiments, strict=True):
        for i, r in enumerate(x for x in runs if x.experiment == experiment):
            order = np.argsort(r.speed)
            ax.plot(r.speed[order], r.power[order], '.-', ms=3, lw=0.7, color=f'C{i}',
                    label=f'run {r.run} ({r.speed.size} pts)')
        ax.set_title(f'{experiment}: the front of each run')
        ax.set_xlabel('speed (m/s)')
        ax.set_ylabel('power (W)')
        ax.set_yscale('log')
        ax.grid(alpha=0.3, which='both')
        ax.legend(fontsize=8)
    return _save(fig, path)


def plot_hypervolume(runs: Sequence[PublishedRun], path: Path) -> Path:
    """Normalized hypervolume per generation of every run, one panel per experiment."""
    experiments = sorted({r.experiment for r in runs})
    fig, axes = _figure(5.0 * len(experiments), 3.8, len(experiments))
    for ax, experiment in zip(axes, experiments, strict=True):
        for i, r in enumerate(x for x in runs if x.experiment == experiment):
            if len(r.history):
                ax.plot(r.history[:, 0], r.history[:, 2], lw=1.0, color=f'C{i}',
                        label=f'run {r.run}')
        ax.set_title(f'{experiment}: hypervolume per generation')
        ax.set_xlabel('generation')
        ax.set_ylabel('normalized hypervolume')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path)


def plot_before_after(fronts: dict[str, Front], path: Path) -> Path:
    """The merged fronts side by side: NSGA-II alone, after continuation, the demo's."""
    fig, (ax,) = _figure(7.5, 4.8)
    styles = ('o', 's', '^', 'v')
    for i, (label, front) in enumerate(fronts.items()):
        ax.plot(front.speed, front.power, styles[i % len(styles)], ms=3.5, mfc='none',
                color=f'C{i}', label=f'{label} ({front.speed.size} pts)')
    ax.plot([10.7], [24.0], 'X', ms=11, color='crimson', mec='k', label='paper: 24 W at 10.7 m/s')
    for v in (TARGET_LOW_MPS, TARGET_HIGH_MPS):
        ax.axvline(v, color='0.5', lw=0.8, ls=':')
    ax.set_xlabel('speed (m/s)')
    ax.set_ylabel('power (W)')
    ax.set_yscale('log')
    ax.set_title('Merged U: the NSGA-II runs alone and after the continuation stage')
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=8)
    return _save(fig, path)


# ---------------------------------------------------------------- numbers of a pipeline


def _int(value: Any) -> str:
    return f'{value:,}' if isinstance(value, int) else NOT_RUN


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return 'not recorded'
    if seconds < 120:
        return f'{seconds:.0f} s'
    return f'{seconds / 3600:.2f} h' if seconds >= 3600 else f'{seconds / 60:.1f} min'


def _extent(front: Front | None) -> str:
    if front is None:
        return NOT_RUN
    lo, hi = fmt(front.speed.min()), fmt(front.speed.max())
    return lo if lo == hi else f'{lo} – {hi}'


def _front(run: PublishedRun) -> Front:
    return Front(run.speed, run.power, ())


def _minimum(front: Front | None) -> str:
    if front is None:
        return NOT_RUN
    k = int(np.argmin(front.power))
    return f'{fmt(front.power[k])} W at {fmt(front.speed[k])} m/s'


def _arms(front: Front | None) -> str:
    return ' / '.join(map(str, front.arms())) if front else NOT_RUN


def _gaps(front: Front | None) -> str:
    if front is None:
        return NOT_RUN
    return ', '.join(f'{fmt(a)} – {fmt(b)}' for a, b in front.gaps) or 'none'


def _errors(root: Path | None, name: str) -> dict[float, float]:
    if root is None:
        return {}
    return {number(r.get('desired_mps')): number(r.get('abs_error_pct'))
            for r in read_csv(root / name / 'speed_table.csv')}


def _within(errors: dict[float, float]) -> str:
    if not errors:
        return NOT_RUN
    ok = sum(1 for v in PAPER_ERRORS_PCT if errors.get(v, math.inf) <= TARGET_ERROR_PCT)
    return f'{ok}/{len(PAPER_ERRORS_PCT)}'


@dataclass(frozen=True)
class Pipeline:
    """What one pipeline directory's stages measured (every field may be missing)."""

    root: Path
    runs: list[PublishedRun]
    nsga2: Front | None
    after: Front | None
    families: int | None
    continuation: int | None
    baselines: int | None
    wall_s: float

    @property
    def total(self) -> int | None:
        """NSGA-II evaluations, when every run knows its count."""
        counts = [r.total for r in self.runs]
        return sum(c for c in counts if c is not None) if counts and None not in counts else None

    @property
    def distinct(self) -> int | None:
        """Distinct NSGA-II evaluations, when every run's were counted."""
        counts = [r.distinct for r in self.runs]
        return sum(c for c in counts if c is not None) if counts and None not in counts else None

    @property
    def nsga2_wall_s(self) -> float:
        """The runs' wall times summed (NaN when one is missing)."""
        return float(sum(r.wall_s for r in self.runs)) if self.runs else math.nan

    def shape(self) -> str:
        """E.g. ``6 runs, population 500, 1000 generations``."""
        if not self.runs:
            return NOT_RUN
        pops = sorted({str(r.population) for r in self.runs})
        gens = sorted({str(r.meta.get('generations', '?')) for r in self.runs})
        return (f'{len(self.runs)} runs, population {"/".join(pops)}, '
                f'{"/".join(gens)} generations')


def _stage_evaluations(root: Path) -> tuple[int | None, int | None, int | None]:
    families = (read_json(root / 'families' / 'families.json') or {}).get('evaluations')
    sides = ((read_json(root / 'extend' / 'extension.json') or {}).get('sides') or {}).values()
    continuation = (int(sum(number(s.get('evaluations')) for s in sides))
                    if sides else None)
    rows = read_csv(root / 'baseline' / 'baseline.csv') + read_csv(
        root / 'front_check' / 'baseline.csv')
    baselines = int(sum(number(r.get('evaluations')) for r in rows)) if rows else None
    return (families if isinstance(families, int) else None), continuation, baselines


def read_pipeline(root: Path | None, runs_dir: Path | None = None,
                  count_distinct: bool = False) -> Pipeline | None:
    """Read a pipeline directory; its runs from ``runs_dir`` (default: ``root/optimize``).

    ``count_distinct``: count the distinct evaluations of runs that were not published (their
    ``archive.csv``; the demo's archives are small).
    """
    if root is None or not root.is_dir():
        return None
    runs_dir = runs_dir or root / 'optimize'
    runs = load_runs(runs_dir) if runs_dir.is_dir() else []
    if count_distinct:
        runs = [_with_counts(r, runs_dir) for r in runs]
    families, continuation, baselines = _stage_evaluations(root)
    wall = read_json(root / 'wall.json') or {}
    return Pipeline(root, runs, nsga2_front(runs_dir) if runs else None,
                    analysis_front(root / 'analysis'), families, continuation, baselines,
                    number(wall.get('wall_s')))


def _with_counts(run: PublishedRun, runs_dir: Path) -> PublishedRun:
    if run.distinct is not None:
        return run
    from flap_pipeline.publish import count_archive

    archive = runs_dir / run.experiment / f'run{run.run}' / 'archive.csv'
    try:
        count = count_archive(archive)
    except ValueError:
        return run
    counts = {'evaluations_total': count.rows, 'evaluations_distinct': count.distinct}
    return PublishedRun(run.experiment, run.run, run.meta, counts, run.history, run.speed,
                        run.power)


# ---------------------------------------------------------------- the section


def _runs_table(lines: list[str], runs: Sequence[PublishedRun]) -> None:
    lines += ['| run | seed | generations × population | evaluations | distinct | level (ok) '
              '| wall time | final HV | 99 % of final HV at generation | HV gain, last 10 % '
              'of generations |', '|---|---|---|---|---|---|---|---|---|---|']
    for r in runs:
        statuses = (r.counts or {}).get('statuses') or {}
        level = statuses.get('ok')
        share = (f'{level:,} ({level / r.total:.1%})' if isinstance(level, int) and r.total
                 else NOT_RUN)
        distinct = (f'{r.distinct:,} ({r.distinct / r.total:.1%})' if r.distinct is not None
                    and r.total else 'not counted')
        reached, gain = _hv_convergence(r.history)
        final = r.history[-1, 2] if len(r.history) else math.nan
        lines.append(f"| {r.label} | {r.meta.get('seed', '?')} | "
                     f"{r.meta.get('generations', '?')} × {r.population} | {_int(r.total)} | "
                     f'{distinct} | {share} | {_duration(r.wall_s)} | {fmt(final, 4)} | '
                     f"{fmt(reached, 0)} | {fmt(gain * 100, 2, '–')} % |")
    lines.append('')


def _spread_table(lines: list[str], runs: Sequence[PublishedRun]) -> None:
    lines += ['| run | front points | speeds m/s | minimum power | highest power on the front W |',
              '|---|---|---|---|---|']
    for r in runs:
        if r.speed.size:
            k = int(np.argmin(r.power))
            lines.append(f'| {r.label} | {r.speed.size} | {_extent(_front(r))} | '
                         f'{fmt(r.power[k])} W at {fmt(r.speed[k])} m/s | '
                         f'{fmt(r.power.max(), 1)} |')
        else:
            lines.append(f'| {r.label} | 0 | – | – | – |')
    lines += ['', '| experiment | runs | slowest point m/s (range over runs) | fastest point m/s '
              '| minimum power W | final HV | power spread between runs, cheaper half | '
              'costlier half |', '|---|---|---|---|---|---|---|---|']
    for experiment in sorted({r.experiment for r in runs}):
        mine = [r for r in runs if r.experiment == experiment]
        full = [r for r in mine if r.speed.size]

        def span(values: list[float], digits: int = 2) -> str:
            finite = [v for v in values if math.isfinite(v)]
            if not finite:
                return '–'
            lo, hi = fmt(min(finite), digits), fmt(max(finite), digits)
            return lo if lo == hi else f'{lo} – {hi}'

        spread = power_spread([(r.speed, r.power) for r in full])
        lines.append(
            f'| {experiment} | {len(mine)} | {span([float(r.speed.min()) for r in full])} | '
            f'{span([float(r.speed.max()) for r in full])} | '
            f'{span([float(r.power.min()) for r in full])} | '
            f'{span([float(r.history[-1, 2]) for r in mine if len(r.history)], 4)} | '
            + (f'{spread[0]:.1%} | {spread[1]:.1%} |' if spread else '– | – |'))
    lines.append('')


def _comparison_table(lines: list[str], paper: Pipeline | None, demo: Pipeline | None) -> None:
    def cell(p: Pipeline | None, fn: Any) -> str:
        return NOT_RUN if p is None else fn(p)

    paper_within = sum(1 for v in PAPER_ERRORS_PCT.values() if v <= TARGET_ERROR_PCT)
    rows: list[tuple[str, Any, str]] = [
        ('NSGA-II', Pipeline.shape, '6 runs, population 500, 1000 generations'),
        ('NSGA-II evaluations, total', lambda p: _int(p.total), 'not given'),
        ('NSGA-II evaluations, distinct', lambda p: _int(p.distinct),
         f'about {PAPER_DISTINCT_PER_RUN:,} per run '
         f'({PAPER_DISTINCT_PER_RUN * PAPER_RUNS:,})'),
        ('gait-family probe evaluations', lambda p: _int(p.families), 'none'),
        ('continuation evaluations', lambda p: _int(p.continuation), 'none'),
        ('baseline and front-check evaluations', lambda p: _int(p.baselines), 'not given'),
        ("NSGA-II wall time (the runs' run.json, summed)",
         lambda p: _duration(p.nsga2_wall_s), 'not given'),
        ("the last scripts/demo.sh invocation's wall time (wall.json)",
         lambda p: _duration(p.wall_s), 'not given'),
        ('front extent m/s, NSGA-II alone', lambda p: _extent(p.nsga2), PAPER_EXTENT),
        ('front extent m/s, after continuation', lambda p: _extent(p.after), '–'),
        ('minimum power, NSGA-II alone', lambda p: _minimum(p.nsga2), PAPER_MIN_POWER),
        ('minimum power, after continuation', lambda p: _minimum(p.after), '–'),
        ('points slower / faster than the minimum-power speed, NSGA-II alone',
         lambda p: _arms(p.nsga2), 'not given'),
        ('points slower / faster, after continuation', lambda p: _arms(p.after), '–'),
        ('gaps in the front m/s, NSGA-II alone', lambda p: _gaps(p.nsga2), 'not given'),
        ('gaps in the front m/s, after continuation', lambda p: _gaps(p.after), '–'),
    ]
    lines += ["| | the paper's protocol (`make paper`) | the demo pipeline (`make demo`) | "
              "the paper's figures |", '|---|---|---|---|']
    for label, fn, ref in rows:
        lines.append(f'| {label} | {cell(paper, fn)} | {cell(demo, fn)} | {ref} |')
    for name, what in FLIGHTS:
        ref = f'{paper_within}/7 (open loop)' if name == 'fly_uncalibrated' else '–'
        mine, demos = (_within(_errors(p.root, name)) if p else NOT_RUN for p in (paper, demo))
        lines.append(f'| speeds within {TARGET_ERROR_PCT:g} %, {what} | {mine} | {demos} '
                     f'| {ref} |')
    lines.append('')


def _controller_table(lines: list[str], roots: dict[str, Path | None]) -> None:
    tables = {(label, name): _errors(root, name) for label, root in roots.items()
              for name, _ in FLIGHTS}
    lines += ['Absolute speed error % over the last 20 s at the seven speeds of the paper '
              f'(target {TARGET_ERROR_PCT:g} %); *not run*: that stage has no '
              '`speed_table.csv`.', '',
              '| desired m/s | ' + ' | '.join(f'{label}: {what}' for label in roots
                                               for _, what in FLIGHTS)
              + ' | the paper (open loop) |',
              '|---|' + '---|' * (len(tables) + 1)]
    for v, ref in PAPER_ERRORS_PCT.items():
        cells = [fmt(t[v], 1) if v in t else NOT_RUN for t in tables.values()]
        lines.append(f'| {v:g} | ' + ' | '.join(cells) + f' | {ref:g} |')
    lines.append('')


def _answer(lines: list[str], paper: Pipeline | None) -> None:
    lines += ["### Does the paper's protocol find the whole U?", '']
    if paper is None or paper.nsga2 is None:
        lines += ['*The NSGA-II runs have no feasible front point: not answered.*', '']
        return
    alone, after = paper.nsga2, paper.after

    def meets(front: Front) -> str:
        ok = front.speed.min() <= TARGET_LOW_MPS and front.speed.max() >= TARGET_HIGH_MPS
        return (f'{"meets" if ok else "misses"} the target span ≤ {TARGET_LOW_MPS:g} to '
                f'≥ {TARGET_HIGH_MPS:g} m/s')

    slower, faster = alone.arms()
    lines.append(f'- The NSGA-II runs alone: {_extent(alone)} m/s, {alone.speed.size} points '
                 f'({slower} slower and {faster} faster than their minimum-power speed, '
                 f'{_minimum(alone)}); {meets(alone)}.')
    for experiment, end, pick in (('min_speed', 'slowest', np.min), ('max_speed', 'fastest',
                                                                       np.max)):
        ends = [f'{fmt(pick(r.speed))}' for r in paper.runs
                if r.experiment == experiment and r.speed.size]
        if ends:
            lines.append(f"- {experiment} runs' {end} points: {', '.join(ends)} m/s.")
    if after is None:
        lines += ['- After continuation: not run (no `analysis/merged_front.csv`).', '']
        return
    lines.append(f'- After continuation: {_extent(after)} m/s, {after.speed.size} points; '
                 f'{meets(after)}.')
    added = []
    if after.speed.min() < alone.speed.min():
        added.append(f'{fmt(after.speed.min())} – {fmt(alone.speed.min())} m/s at the slow end')
    if after.speed.max() > alone.speed.max():
        added.append(f'{fmt(alone.speed.max())} – {fmt(after.speed.max())} m/s at the fast end')
    lines.append('- The continuation added ' + (' and '.join(added) if added else
                                                 'nothing beyond the ends of the runs') + '.')
    if alone.gaps:
        lines.append(f'- Gaps in the front of the runs alone: {_gaps(alone)} m/s; after '
                     f'continuation: {_gaps(after)}.')
    lines.append('')


def paper_scale_section(lines: list[str], out: Path, root: Path, published: Path,
                        demo: Path | None) -> None:
    """Section 5: the published runs, their spread, and the three-way comparison."""
    lines += ["## 5. The paper's protocol at full scale: published runs beside the demo "
              'pipeline', '']
    runs = load_runs(published) if published.is_dir() else []
    if not runs:
        lines += [f'*No published runs under `{published}` (`flap publish RUN_DIR... --to '
                  f'{published}`).*', '']
        return
    lines += [f'{len(runs)} runs published in `{published}` (`flap publish`: front, '
              'hypervolume history, run.json and the evaluation counts; the full archives '
              'stay in `results/`). *Distinct* evaluations are the rows of `archive.csv` whose '
              'eight gene values are equal as written (exact float equality). The paper '
              f'counts about {PAPER_DISTINCT_PER_RUN:,} different evaluations per run; here '
              'NSGA-II regenerates an offspring equal to a member of the population or to '
              "another offspring before it is evaluated (pymoo's `eliminate_duplicates=True`), "
              'so on these continuous genes nearly every evaluation is of a new gait.', '']
    _runs_table(lines, runs)
    total = sum(r.total or 0 for r in runs)
    distinct = [r.distinct for r in runs]
    lines += [f'In all: {total:,} evaluations'
              + (f', {sum(d for d in distinct if d is not None):,} distinct'
                 if None not in distinct else '')
              + f', against about {PAPER_DISTINCT_PER_RUN * PAPER_RUNS:,} different ones in '
              "the paper's six runs.", '']
    figures = out.parent / 'figures'
    lines += ['### Run-to-run spread', '',
              'The paper: "each run shows a similar pareto front, except for points at highest '
              'energy". Per run, then per experiment; the power spread compares the runs where '
              'all of them have front points, split at the median power there.', '']
    _spread_table(lines, runs)
    image(lines, out, plot_run_fronts(runs, figures / FIGURES['fronts']),
          "The fronts of each experiment's runs")
    lines += ['### Hypervolume per generation', '']
    image(lines, out, plot_hypervolume(runs, figures / FIGURES['hypervolume']),
          'Hypervolume per generation, every run')
    paper = read_pipeline(root, published)
    demo_pipeline = read_pipeline(demo, count_distinct=True)
    _answer(lines, paper)
    fronts = {label: f for label, f in (
        ("paper's protocol: NSGA-II alone", paper.nsga2 if paper else None),
        ("paper's protocol: after continuation", paper.after if paper else None),
        ('demo pipeline: after continuation',
         demo_pipeline.after if demo_pipeline else None)) if f is not None}
    if fronts:
        image(lines, out, plot_before_after(fronts, figures / FIGURES['before_after']),
              'The merged U, NSGA-II alone and after continuation')
    lines += ["### The paper's protocol, the demo pipeline and the paper's figures", '',
              f'Demo pipeline: `{demo}`' + ('' if demo_pipeline else ' (not run)') + '. The '
              "NSGA-II wall time sums the runs' own timing (kept across resumes); the whole "
              "pipeline's is `wall.json` of its directory, scripts/demo.sh's last invocation "
              '(a stage found up to date costs nothing there).', '']
    _comparison_table(lines, paper, demo_pipeline)
    lines += ['### Controller errors at the seven speeds', '']
    _controller_table(lines, {"paper's protocol": root,
                              'demo': demo if demo_pipeline else None})
