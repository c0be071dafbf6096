"""``flap fly`` (flights with the controller, recorded to bags) and ``flap bag-analyze``.

``flap fly`` runs, per flight, the ``sim``, ``controller`` and ``recorder`` nodes as separate
processes in their own ROS domain, publishes ``/desired_speed`` (at the schedule's simulation
times), stops everything after ``--duration`` simulated seconds and computes every number from
the recorded bag (``flap bag-analyze`` does the same for any flight bag).

Schedule times are kept in simulation time, not by watching ``/clock``: a lockstep or fast sim
runs 30-40x real time and this process can lag it by seconds. The sim is told to pause itself at
the next schedule time (its ``pause_at_s`` parameter); the command is published there, and the
sim resumes once the controller has taken it (its ``/model_speed`` answer).

``--disturb T:HEADWIND[:UPDRAFT[:KICK]]`` (repeatable, or several items separated by commas)
disturbs every flight at sim time T s, as the sim's ``disturb`` service does: a step of the
headwind (m/s, [-10, 10]; adds to the speed through the air) and of the updraft (m/s, [-5, 5]),
and a kick of the pitch rate (rad/s, [-3, 3], nose up > 0); left out: 0. The sim pauses itself
at T (on the step nearest it), is disturbed and resumes. A value out of range or a time outside
[0, duration) is refused before any node starts. Each disturbed flight writes
``disturbances.json`` beside its bag (asked for, applied at, the sim's answer), and the speed
table's note names them.

``--domain-id N`` puts the flights in domains N, N+1, ... (one each) instead of a free block
picked at random: two ``flap fly`` started at once (scripts/demo.sh flies its two schedules side
by side) could otherwise pick the same one before either's nodes show in ``domains_in_use``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from flap_controller.core import analysis
from flap_controller.core.schedule import parse_schedule, parse_speeds
from flap_sim.orchestrator import DOMAIN_RANGE, pick_domains

if TYPE_CHECKING:
    from flap_controller.core.gait_model import AnyGaitModel

PAPER_SPEEDS = '8,10,11,13,15,20,25'
#: Exit code of an interrupted ``flap fly`` (128 + SIGINT, as a shell reports Ctrl-C).
EXIT_INTERRUPTED = 130


def cmd_fly(args: argparse.Namespace) -> int:
    """Fly the speed table (``--speeds``) or one schedule (``--schedule``); SIGINT/SIGTERM
    stop every flight's nodes and exit with ``EXIT_INTERRUPTED``."""
    from flap_controller.fly import FlightsInterrupted

    try:
        return _fly(args)
    except FlightsInterrupted as err:
        print(f'flap fly: {err}', file=sys.stderr)
        return EXIT_INTERRUPTED


def flight_domains(n: int, first: int | None) -> list[int]:
    """The ROS domains of ``n`` flights: ``first``, ``first + 1``, ... or, ``first`` None, a
    free block at random (``pick_domains``); a block outside ``DOMAIN_RANGE`` is refused naming
    ``--domain-id``."""
    if first is None:
        return pick_domains(n)
    lo, hi = DOMAIN_RANGE
    if not lo <= first <= hi - n + 1:
        raise ValueError(f'--domain-id={first} outside the allowed range [{lo}, {hi - n + 1}] '
                         f'for {n} flight{"s" if n > 1 else ""} (domains {lo}-{hi}, one each)')
    return list(range(first, first + n))


def _fly(args: argparse.Namespace) -> int:
    from flap_controller.fly import FlightSpec, parse_disturbances, run_flights

    model = Path(args.model).resolve()
    if not model.is_file():
        raise ValueError(f'--model {str(model)!r} is not a file')
    from flap_controller.core.gait_model_file import load_gait_model

    gait_model = load_gait_model(model)  # fail early with a clear message
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError('--duration must be > 0 s')
    if args.window <= 0:
        raise ValueError('--window must be > 0 s')
    disturbances = parse_disturbances(args.disturb or [])
    common = dict(model=model, mode=args.mode, closed_loop=args.closed_loop,
                  initial_speed_mps=args.initial_speed, wall_timeout_s=args.wall_timeout,
                  sim_params=list(args.sim_param or []),
                  controller_params=([f'closed_loop_mode:={args.closed_loop_mode}']
                                     if args.closed_loop else [])
                  + list(args.controller_param or []), disturbances=disturbances)
    if args.schedule:
        steps = parse_schedule(args.schedule)
        duration = args.duration or steps[-1][0] + 20.0
        spec = FlightSpec(name='schedule', out_dir=out / 'flights' / 'schedule',
                          schedule=steps, duration_s=duration,
                          domain_id=flight_domains(1, args.domain_id)[0],
                          **common)  # type: ignore[arg-type]
        bag = run_flights([spec], 1)[0]
        rc = analyze_schedule(bag, out, args.window, args.band, steps, duration, spec.note,
                              spec.series)
        if spec.note:
            print(f'note: {spec.note}')
        return rc
    speeds = parse_speeds(args.speeds)
    duration = args.duration or 60.0
    specs = [FlightSpec(name=f'v{v:g}', out_dir=out / 'flights' / f'v{v:g}',
                        schedule=[(0.0, v)], duration_s=duration, domain_id=d,
                        **common)  # type: ignore[arg-type]
             for v, d in zip(speeds, flight_domains(len(speeds), args.domain_id),
                             strict=True)]
    for spec in specs:
        note = steady_gap_note(gait_model, spec.schedule[0][1])
        if note:
            spec.add_note(note)
    bags = run_flights(specs, args.jobs)
    flights = []
    rows = []
    for spec, bag in zip(specs, bags, strict=True):
        v = spec.schedule[0][1]
        series = spec.series if spec.series is not None else analysis.load_flight(bag)
        flights.append((v, series))
        rows.append(analysis.speed_row(series, v, args.window, note=spec.note,
                                       t_end_s=spec.duration_s))
    analysis.write_speed_table(rows, out)
    analysis.plot_speed_traces(flights, out / 'speed_traces.png')
    print((out / 'speed_table.md').read_text(), end='')
    return 0


def steady_gap_note(model: AnyGaitModel, speed_mps: float) -> str:
    """The speed table's note for a desired speed no steady calibration flight of ``model``
    brackets (``steady_gap``): the model flies the nearest one's gait; '' otherwise."""
    gap = model.steady_gap(speed_mps)
    if gap is None:
        return ''
    return (f'no steady calibration flight between {gap[0]:.2f} and {gap[1]:.2f} m/s: the '
            'nearest is flown')


def analyze_schedule(bag: Path, out: Path, window_s: float, band: float,
                     steps: list[tuple[float, float]] | None = None,
                     duration_s: float | None = None, note: str = '',
                     series: analysis.FlightSeries | None = None) -> int:
    """Transitions table and Fig. 4 of one schedule flight (``duration_s``: how long it was
    meant to fly, so that an early end shows; ``note``: why it ended, if it did; ``series``:
    the bag's, where the flight has read it already)."""
    if series is None:
        series = analysis.load_flight(bag)
    rows = analysis.step_rows(series, window_s, band, steps, duration_s)
    analysis.write_step_table(rows, out, band, note)
    analysis.plot_transitions(series, rows, out / 'transitions.png')
    print((out / 'transitions.md').read_text(), end='')
    return 0


def cmd_bag_analyze(args: argparse.Namespace) -> int:
    """Speed table + traces (one command) or transitions (several commands) from a bag."""
    out = Path(args.out)
    series = analysis.load_flight(args.bag)
    steps = parse_schedule(args.schedule) if args.schedule else None
    commands = steps or analysis.dedupe_commands(series.desired)
    if len(commands) > 1:
        return analyze_schedule(Path(args.bag), out, args.window, args.band, steps, args.end)
    desired = args.desired if args.desired is not None else (
        commands[0][1] if commands else None)
    if desired is None:
        raise ValueError('no desired_speed in the bag: pass --desired')
    row = analysis.speed_row(series, desired, args.window, t_end_s=args.end)
    analysis.write_speed_table([row], out)
    analysis.plot_speed_traces([(desired, series)], out / 'speed_traces.png')
    print((out / 'speed_table.md').read_text(), end='')
    return 0


def register_fly(subparsers: argparse._SubParsersAction) -> None:
    """Add ``flap fly``."""
    p = subparsers.add_parser('fly', help='fly the controller (speed table or schedule)',
                              description=__doc__)
    p.add_argument('--model', required=True, help='model.yaml from flap analyze')
    p.add_argument('--speeds', default=PAPER_SPEEDS, help='desired speeds, m/s (one flight each)')
    p.add_argument('--schedule', default=None, help='TIME_S:SPEED,... in-flight changes')
    p.add_argument('--out', required=True, help='output directory')
    p.add_argument('--closed-loop', action='store_true',
                   help='closed loop (see --closed-loop-mode)')
    p.add_argument('--closed-loop-mode', choices=('phugoid', 'speed_pi'), default='phugoid',
                   help='phugoid: wingbeat LQR loop on speed, pitch, pitch rate, climb rate and '
                        'altitude (default); speed_pi: the slow PI on the model speed')
    p.add_argument('--duration', type=float, default=None,
                   help='simulated seconds per flight (default 60; schedule: last step + 20)')
    p.add_argument('--window', type=float, default=20.0, help='steady window, s (whole beats)')
    p.add_argument('--band', type=float, default=0.05, help='settling band (fraction)')
    p.add_argument('--mode', choices=('lockstep', 'fast', 'realtime'), default='lockstep')
    p.add_argument('--jobs', type=int, default=2, help='flights in parallel')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS domain of the first flight, the others the next ones (default: a '
                        'free block at random)')
    p.add_argument('--initial-speed', type=float, default=11.0, help='initial level speed m/s')
    p.add_argument('--wall-timeout', type=float, default=900.0, help='per flight, s')
    p.add_argument('--sim-param', action='append', help='extra sim parameter NAME:=VALUE')
    p.add_argument('--controller-param', action='append',
                   help='extra controller parameter NAME:=VALUE')
    p.add_argument('--disturb', action='append', metavar='T:HEADWIND[:UPDRAFT[:KICK]]',
                   help='disturb every flight at sim time T s: headwind step m/s [-10, 10], '
                        'updraft step m/s [-5, 5], pitch-rate kick rad/s [-3, 3] (missing: '
                        '0); repeatable or comma-separated, e.g. --disturb 8:3:0:0.3')
    p.set_defaults(func=cmd_fly)


def register_bag_analyze(subparsers: argparse._SubParsersAction) -> None:
    """Add ``flap bag-analyze``."""
    p = subparsers.add_parser('bag-analyze', help='speed table / transitions from a flight bag')
    p.add_argument('bag', help='rosbag2 directory (MCAP or sqlite3)')
    p.add_argument('--out', required=True, help='output directory')
    p.add_argument('--window', type=float, default=20.0, help='steady window, s (whole beats)')
    p.add_argument('--band', type=float, default=0.05, help='settling band (fraction)')
    p.add_argument('--desired', type=float, default=None, help='desired speed if not recorded')
    p.add_argument('--end', type=float, default=None,
                   help='sim time the steady window ends at (flap fly: the --duration); '
                        'default the last sample')
    p.add_argument('--schedule', default=None, help='override the recorded commands')
    p.set_defaults(func=cmd_bag_analyze)
