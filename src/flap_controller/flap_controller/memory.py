"""``flap memory``: the memory effect, in process — constant-speed flights from several starts.

The paper's evaluation starts every flight level at one speed; a gait switched in at another
speed may swing or dive instead ("memory effect", issue 14). For each desired speed and each
initial speed this flies the model's gait of that speed from a level start at the initial speed
and reports the error of the mean speed and the altitude change over the last ``window`` s:

* open loop: the batch engine (``evaluate_batch``) with the protocol's initial speed replaced,
  which is exactly a constant-gait flight of the controller in open loop;
* closed loop: ``core.phugoid_flight.fly_schedule`` with ``loop=True``, the controller node's
  phugoid loop on the step simulator (the node's ``flap fly --closed-loop --initial-speed``
  flights are the same flights through ROS, at about 50 times the wall time). The loop knows
  its start: it flies the start speed's gait first and reaches the desired speed through its
  stages, so what these flights measure is the closed loop's answer to the start, not the
  desired gait's own memory (the open-loop table is that).

Output: ``OUT/init<V0>/speed_table.csv`` per initial speed, the columns of ``flap fly``'s speed
table, which the pipeline report reads for its memory-effect table and figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from flap_sim.core.checks import check_float, check_int
from flap_sim.core.protocol import INITIAL_SPEED_RANGE_MPS, STATUS_OK, EvaluationProtocol

LOG = logging.getLogger(__name__)

#: Desired speeds of issue 14's memory-effect target (10 to 20 m/s) and its three starts.
DEFAULT_SPEEDS = '10,11,13,15,18,20'
DEFAULT_STARTS = '8,11,16'
COLUMNS = ('desired_mps', 'mean_mps', 'abs_error_pct', 'altitude_change_m', 'window_s',
           'sim_time_s', 'note')


@dataclasses.dataclass(frozen=True)
class MemoryRow:
    """One flight: desired speed, start, and what was flown over the window."""

    desired_mps: float
    initial_mps: float
    mean_mps: float
    altitude_change_m: float
    window_s: float
    sim_time_s: float
    note: str = ''

    @property
    def abs_error_pct(self) -> float:
        """Error of the window's mean speed, percent of the desired speed."""
        return abs(self.mean_mps - self.desired_mps) / self.desired_mps * 100.0


def parse_speeds(text: str, name: str) -> list[float]:
    """Comma-separated speeds within the simulator's initial-speed range."""
    values = [check_float(name, float(v), *INITIAL_SPEED_RANGE_MPS)
              for v in (p.strip() for p in text.split(',')) if v] if text else []
    if not values:
        raise ValueError(f'{name} needs at least one speed in m/s, got {text!r}')
    return values


def open_loop(model: object, speeds: Sequence[float], starts: Sequence[float],
              protocol: EvaluationProtocol) -> list[MemoryRow]:
    """Every (desired, start) pair flown by the batch engine with the model's gait."""
    from flap_sim.core.batch import evaluate_batch

    gaits = np.array([model.kinematics(model.clamp_speed(v)[0])  # type: ignore[attr-defined]
                      for v in speeds])
    rows = []
    for v0 in starts:
        results = evaluate_batch(gaits, dataclasses.replace(protocol, initial_speed_mps=v0))
        for v, r in zip(speeds, results, strict=True):
            note = '' if r.status == STATUS_OK else (r.reason or r.status)
            rows.append(MemoryRow(v, v0, r.speed_mps, r.altitude_change_m, r.window_s,
                                  r.sim_time_s, note))
    return rows


def _closed_flight(args: tuple[str, float, float, float, float]) -> MemoryRow:
    """One closed-loop flight (a worker process: loads the model itself)."""
    from flap_controller.core.analysis import window_stats
    from flap_controller.core.gait_model_file import load_gait_model
    from flap_controller.core.phugoid_flight import fly_schedule

    path, v, v0, duration, window = args
    model = load_gait_model(path)
    series = fly_schedule(model, [(0.0, v)], duration, initial_speed_mps=v0, loop=True)
    end = float(series.t_s[-1])
    note = '' if end >= duration - 1e-6 else f'guard at {end:.2f} s'
    stats = window_stats(series, end, window)
    mean = stats.mean_mps if math.isfinite(stats.mean_mps) else 0.0
    dz = stats.altitude_change_m if math.isfinite(stats.altitude_change_m) else 0.0
    if not (math.isfinite(stats.mean_mps) and math.isfinite(stats.altitude_change_m)):
        note = note or 'no steady window'
    return MemoryRow(v, v0, mean, dz, stats.t_end_s - stats.t_start_s, end, note)


def closed_loop(model_path: str, speeds: Sequence[float], starts: Sequence[float],
                duration_s: float, window_s: float, jobs: int) -> list[MemoryRow]:
    """Every (desired, start) pair flown with the phugoid loop, ``jobs`` processes."""
    tasks = [(model_path, v, v0, duration_s, window_s) for v0 in starts for v in speeds]
    if jobs <= 1:
        return [_closed_flight(t) for t in tasks]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_closed_flight, tasks))


def write_tables(rows: Sequence[MemoryRow], out: Path) -> list[Path]:
    """``out/init<V0>/speed_table.csv`` for each initial speed; returns the paths."""
    paths = []
    for v0 in sorted({r.initial_mps for r in rows}):
        d = out / f'init{v0:g}'
        d.mkdir(parents=True, exist_ok=True)
        lines = [','.join(COLUMNS)]
        for r in sorted((r for r in rows if r.initial_mps == v0), key=lambda r: r.desired_mps):
            values = (r.desired_mps, r.mean_mps, r.abs_error_pct, r.altitude_change_m,
                      r.window_s, r.sim_time_s)
            if not all(math.isfinite(x) for x in values):
                raise ValueError(f'non-finite result at {r.desired_mps:g} m/s from '
                                 f'{v0:g} m/s: {values!r}')
            note = r.note.replace(',', ';')
            lines.append(f'{r.desired_mps:.3f},{r.mean_mps:.3f},{r.abs_error_pct:.2f},'
                         f'{r.altitude_change_m:.3f},{r.window_s:.3f},{r.sim_time_s:.2f},{note}')
        (d / 'speed_table.csv').write_text('\n'.join(lines) + '\n')
        paths.append(d / 'speed_table.csv')
    return paths


def cmd_memory(args: argparse.Namespace) -> int:
    """``flap memory``: fly, write the tables, print a summary."""
    from flap_controller.core.gait_model_file import load_gait_model

    speeds = parse_speeds(args.speeds, '--speeds')
    starts = parse_speeds(args.starts, '--starts')
    duration = check_float('--duration', args.duration, 1.0, 3600.0)
    window = check_float('--window', args.window, 0.1, duration)
    jobs = check_int('--jobs', args.jobs, 1, 64)
    model = load_gait_model(args.model)
    if args.closed_loop:
        rows = closed_loop(args.model, speeds, starts, duration, window, jobs)
    else:
        protocol = EvaluationProtocol(duration_s=duration, window_s=window)
        rows = open_loop(model, speeds, starts, protocol)
    out = Path(args.out)
    paths = write_tables(rows, out)
    loop = 'closed' if args.closed_loop else 'open'
    print(f'memory effect, {loop} loop ({args.model}): error % / altitude change m')
    print('desired | ' + ' | '.join(f'from {v0:g}' for v0 in starts))
    for v in speeds:
        cells = [next(f'{r.abs_error_pct:5.1f} / {r.altitude_change_m:+5.1f}'
                      + (f' ({r.note})' if r.note else '')
                      for r in rows if r.desired_mps == v and r.initial_mps == v0)
                 for v0 in starts]
        print(f'{v:7g} | ' + ' | '.join(cells))
    LOG.info('wrote %s', ', '.join(str(p) for p in paths))
    return 0


def register_memory(subparsers: argparse._SubParsersAction) -> None:
    """Add ``flap memory``."""
    p = subparsers.add_parser('memory', help='memory effect: constant speed from several starts',
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--model', required=True,
                   help='model.yaml (the calibrated one, as the controller flies)')
    p.add_argument('--speeds', default=DEFAULT_SPEEDS, help='desired speeds, m/s')
    p.add_argument('--starts', default=DEFAULT_STARTS, help='initial level speeds, m/s')
    p.add_argument('--closed-loop', action='store_true', help='the phugoid loop (step simulator)')
    p.add_argument('--duration', type=float, default=60.0, help='simulated seconds per flight')
    p.add_argument('--window', type=float, default=20.0, help='window at the end, s')
    p.add_argument('--jobs', type=int, default=2, help='closed loop: flights in parallel')
    p.add_argument('--out', required=True, help='output directory (init<V0>/speed_table.csv)')
    p.set_defaults(func=cmd_memory)
