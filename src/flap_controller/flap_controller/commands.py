"""``flap fly`` (flights with the controller, recorded to bags) and ``flap bag-analyze``.

``flap fly`` runs, per flight, the ``sim``, ``controller`` and ``recorder`` nodes as separate
processes in their own ROS domain, publishes ``/desired_speed`` (at the schedule's simulation
times), stops everything after ``--duration`` simulated seconds and computes every number from
the recorded bag (``flap bag-analyze`` does the same for any flight bag).

Schedule times are kept in simulation time, not by watching ``/clock``: a lockstep or fast sim
runs 30-40x real time and this process can lag it by seconds. The sim is told to pause itself at
the next schedule time (its ``pause_at_s`` parameter); the command is published there, and the
sim resumes once the controller has taken it (its ``/model_speed`` answer).
"""

from __future__ import annotations

import argparse
import logging
import math
import random
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from flap_controller.core import analysis
from flap_controller.core.schedule import parse_schedule, parse_speeds

LOG = logging.getLogger(__name__)

PAPER_SPEEDS = '8,10,11,13,15,20,25'
#: Set on SIGINT/SIGTERM: every running flight stops its nodes (children outlive a killed parent).
_STOP = threading.Event()
RECORDED_TOPICS = ('/flight_state', '/odom', '/desired_speed', '/active_kinematics',
                   '/model_speed')


@dataclass
class FlightSpec:
    """One flight: what to fly and where to put it."""

    name: str
    out_dir: Path
    model: Path
    schedule: list[tuple[float, float]]
    duration_s: float
    mode: str = 'lockstep'
    closed_loop: bool = False
    domain_id: int = 1
    initial_speed_mps: float = 11.0
    wall_timeout_s: float = 600.0
    split_period_s: float = 5.0
    sim_params: list[str] = field(default_factory=list)
    controller_params: list[str] = field(default_factory=list)
    note: str = ''

    @property
    def bag(self) -> Path:
        """Bag directory of the flight."""
        return self.out_dir / 'bag'


def _params(pairs: list[str]) -> list[str]:
    out: list[str] = []
    for p in pairs:
        if ':=' not in p:
            raise ValueError(f'parameter {p!r} must be NAME:=VALUE')
        out += ['-p', p]
    return out


def run_flight(spec: FlightSpec) -> Path:
    """Fly ``spec`` with real nodes and return its bag path (raises RuntimeError on failure)."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64
    from std_srvs.srv import SetBool
    from trajectory_msgs.msg import JointTrajectory

    from flap_msgs.msg import FlightState
    from flap_msgs.srv import ResetSimulation
    from flap_sim.orchestrator import NodeProcess, ros_environment, wait_until
    from flap_sim.ros_util import until_answered

    spec.out_dir.mkdir(parents=True, exist_ok=True)
    logs = spec.out_dir / 'logs'
    env = ros_environment(spec.domain_id, logs / 'ros')
    common = ['-p', 'use_sim_time:=true']
    recorder = NodeProcess('recorder', [
        '--ros-args', '-p', f'output:={spec.bag}', '-p',
        'topics:=[' + ','.join(f"'{t}'" for t in RECORDED_TOPICS) + ']',
        '-p', f'split_period_s:={spec.split_period_s}', *common], env=env,
        log_path=logs / 'recorder.log')
    sim = NodeProcess('sim', [
        '--ros-args', '-p', f'mode:={spec.mode}', '-p',
        f'initial_speed_mps:={spec.initial_speed_mps}', *_params(spec.sim_params)], env=env,
        log_path=logs / 'sim.log')
    ctrl_args = ['-p', f'model_path:={spec.model}', '-p',
                 f'initial_speed_mps:={spec.schedule[0][1]}', '-p',
                 f'closed_loop:={str(spec.closed_loop).lower()}', *common]
    if spec.mode == 'fast':
        ctrl_args += ['-p', 'horizon_s:=1.0', '-p', 'refill_lead_s:=0.75']
    controller = NodeProcess('controller', ['--ros-args', *ctrl_args,
                                            *_params(spec.controller_params)], env=env,
                             log_path=logs / 'controller.log')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=spec.domain_id)
    node = rclpy.create_node(f'fly_{spec.name}'.replace('.', '_'), context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    latest = {'t': -1.0}
    node.create_subscription(Clock, '/clock', lambda m: latest.update(
        t=m.clock.sec + 1e-9 * m.clock.nanosec), 10)
    invalid = {'reason': ''}

    def on_state(msg: FlightState) -> None:
        if int(msg.status) != FlightState.STATUS_OK and not invalid['reason']:
            invalid['reason'] = f'flight invalid at t={msg.header.stamp.sec}s: {msg.reason}'

    node.create_subscription(FlightState, '/flight_state', on_state, 10)
    pub = node.create_publisher(Float64, '/desired_speed', QoSProfile(
        depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    taken = {'n': 0}  # /model_speed messages: the controller answers each desired speed
    node.create_subscription(Float64, '/model_speed', lambda m: taken.update(n=taken['n'] + 1),
                             QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def spin_until(pred, timeout_s: float) -> bool:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if _STOP.is_set():
                raise RuntimeError('interrupted')
            executor.spin_once(timeout_sec=0.02)
            if pred():
                return True
        return False

    procs = [recorder, sim, controller]

    def recording(topics: tuple[str, ...]) -> bool:
        return all(any(i.node_name == 'recorder' for i in node.get_subscriptions_info_by_topic(t))
                   for t in topics)

    def call(client, request, what: str) -> None:  # type: ignore[no-untyped-def]
        # pause, reset and parameter sets are idempotent: a request whose response is lost
        # (right after discovery, see flap_sim.ros_util) is sent again, every 5 s for up to 30 s
        try:
            response = until_answered(lambda: client.call_async(request), spin_until,
                                      f'sim {what}', timeout_s=30.0, attempt_s=5.0,
                                      forget=client.remove_pending_request)
        except TimeoutError as err:
            raise RuntimeError(str(err)) from None
        ok, message = ((response.results[0].successful, response.results[0].reason)
                       if isinstance(response, SetParameters.Response)
                       else (response.success, response.message))
        if not ok:
            raise RuntimeError(f'sim {what} failed: {message}')

    def pause_at(t_s: float) -> None:
        param = Parameter('pause_at_s', Parameter.Type.DOUBLE, float(t_s)).to_parameter_msg()
        call(params, SetParameters.Request(parameters=[param]), f'pause_at_s {t_s:g}')

    try:
        # 1. the sim, paused at once and reset: the recorded flight starts at t = 0, level at
        #    the initial speed (a realtime/fast sim runs uncommanded until paused)
        sim.start()
        reset = node.create_client(ResetSimulation, '/reset')
        pause = node.create_client(SetBool, '/pause')
        params = node.create_client(SetParameters, '/sim/set_parameters')
        if not spin_until(lambda: all(c.service_is_ready() for c in (reset, pause, params))
                          or not sim.running(), 30.0) or not sim.running():
            raise RuntimeError(f'sim did not start:\n{sim.log_text()[-2000:]}')
        # paused in every mode: a lockstep sim would otherwise fly the controller's initial
        # gait, streamed as soon as it starts, and be seconds ahead before the first command
        call(pause, SetBool.Request(data=True), 'pause')
        call(reset, ResetSimulation.Request(initial_speed=float(spec.initial_speed_mps)),
             'reset')
        # 2. the recorder, subscribed to the sim's topics before anything moves (this node's
        #    own /flight_state subscription must not count: ask for the recorder's by name)
        recorder.start()
        if not spin_until(lambda: recording(('/flight_state', '/odom'))
                          or not recorder.running(), 30.0) or not recorder.running():
            raise RuntimeError(f'recorder did not start:\n{recorder.log_text()[-2000:]}')
        # 3. the controller (its first chunk at t = 0), then the command and the flight; the
        #    recorder finds the controller's topics on its next discovery pass, which a
        #    lockstep flight (35x real time) would otherwise outrun
        controller.start()
        if not spin_until(lambda: (pub.get_subscription_count() >= 2
                                   and recording(RECORDED_TOPICS)) or
                          not controller.running() or not recorder.running(), 30.0) or not (
                controller.running() and recorder.running()):
            who = recorder if not recorder.running() else controller  # both read desired_speed
            raise RuntimeError(f'{who.name} not up:\n{who.log_text()[-2000:]}')
        spin_until(lambda: False, 0.2)  # the publishers match the recorder's readers too
        latest['t'] = 0.0
        steps = list(spec.schedule)
        # where the sim pauses itself: each later schedule time, then the end
        stops = sorted({t for t, _ in steps[1:] if 0.0 < t < spec.duration_s}
                       | {spec.duration_s})
        pause_at(stops[0])
        chunks = {'n': 0, 't': -1.0}  # chunks seen, latest chunk start (the controller's time)

        def on_chunk(msg: JointTrajectory) -> None:
            chunks['n'] += 1
            chunks['t'] = max(chunks['t'], msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)

        node.create_subscription(JointTrajectory, '/joint_command', on_chunk, 10)
        # the first command reaches the paused simulator at t = 0, so the chunk it triggers
        # is flown from t = 0 and not from wherever a running sim would have got to
        pub.publish(Float64(data=float(steps.pop(0)[1])))
        # resume once the controller's first chunk is out (it waits clock_wait_s)
        if not spin_until(lambda: chunks['n'] > 0, 30.0):
            raise RuntimeError(f'no joint_command from the controller:\n'
                               f'{controller.log_text()[-2000:]}')
        spin_until(lambda: False, 0.2)  # delivered to the sim too
        call(pause, SetBool.Request(data=False), 'resume')
        deadline = time.monotonic() + spec.wall_timeout_s
        while latest['t'] < spec.duration_s - 1e-6:
            if _STOP.is_set():
                raise RuntimeError('interrupted')
            executor.spin_once(timeout_sec=0.05)
            if invalid['reason']:
                LOG.warning('flight %s: %s (stopped)', spec.name, invalid['reason'])
                spec.note = invalid['reason']
                break
            if stops and latest['t'] >= stops[0] - 1e-6:  # paused there: command, go on
                stops.pop(0)
                before, sent = taken['n'], 0
                while steps and steps[0][0] <= latest['t'] + 1e-6:
                    pub.publish(Float64(data=float(steps.pop(0)[1])))
                    sent += 1
                if sent and not spin_until(lambda n=before + sent: taken['n'] >= n, 10.0):
                    LOG.warning('flight %s: the controller did not answer the command at '
                                '%.3f s within 10 s', spec.name, latest['t'])
                if stops:
                    pause_at(stops[0])
                    call(pause, SetBool.Request(data=False), 'resume')
            for p in procs:
                if not p.running():
                    raise RuntimeError(f'{p.name} exited early (rc {p.process.returncode}):\n'
                                       f'{p.log_text()[-2000:]}')  # type: ignore[union-attr]
            if time.monotonic() > deadline:
                raise RuntimeError(f'flight {spec.name}: wall timeout at sim time '
                                   f'{latest["t"]:.2f} s of {spec.duration_s} s')
        # the controller may lag a lockstep or fast sim: pause the sim at the end, then let the
        # controller catch up, so that what it publishes up to then (a switch's gait report)
        # is recorded, and nothing is flown past the end meanwhile
        call(pause, SetBool.Request(data=True), 'pause')
        if not invalid['reason'] and not spin_until(
                lambda: chunks['t'] >= min(latest['t'], spec.duration_s) - 0.05, 10.0):
            LOG.warning('flight %s: the controller did not reach the end (%.2f s) within 10 s',
                        spec.name, chunks['t'])
        spin_until(lambda: False, 0.2)  # the recorder receives the last messages
        LOG.info('flight %s: reached sim time %.2f s', spec.name, latest['t'])
    finally:
        for p in (controller, sim, recorder):
            p.stop(timeout_s=10.0)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
    if not wait_until(lambda: (spec.bag / 'metadata.yaml').exists(), 5.0):
        raise RuntimeError(f'no bag written at {spec.bag}')
    return spec.bag


def _domains(n: int) -> list[int]:
    base = random.SystemRandom().randint(1, 101 - n)
    return [base + i for i in range(n)]


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _run_flights(specs: list[FlightSpec], jobs: int) -> list[Path]:
    """Run flights (``jobs`` at a time); SIGINT/SIGTERM stop every node before returning."""
    _STOP.clear()
    old = signal.signal(signal.SIGTERM, _interrupt) if (
        threading.current_thread() is threading.main_thread()) else None
    pool = ThreadPoolExecutor(max_workers=max(1, jobs))
    try:
        return list(pool.map(run_flight, specs))
    except KeyboardInterrupt:
        _STOP.set()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def cmd_fly(args: argparse.Namespace) -> int:
    """Fly the speed table (``--speeds``) or one schedule (``--schedule``)."""
    model = Path(args.model).resolve()
    if not model.is_file():
        raise ValueError(f'--model {str(model)!r} is not a file')
    from flap_sim.core.gait_model import load_gait_model

    load_gait_model(model)  # fail early with a clear message
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError('--duration must be > 0 s')
    if args.window <= 0:
        raise ValueError('--window must be > 0 s')
    common = dict(model=model, mode=args.mode, closed_loop=args.closed_loop,
                  initial_speed_mps=args.initial_speed, wall_timeout_s=args.wall_timeout,
                  sim_params=list(args.sim_param or []),
                  controller_params=list(args.controller_param or []))
    if args.schedule:
        steps = parse_schedule(args.schedule)
        duration = args.duration or steps[-1][0] + 20.0
        spec = FlightSpec(name='schedule', out_dir=out / 'flights' / 'schedule',
                          schedule=steps, duration_s=duration, domain_id=_domains(1)[0],
                          **common)  # type: ignore[arg-type]
        bag = _run_flights([spec], 1)[0]
        return analyze_schedule(bag, out, args.window, args.band, steps)
    speeds = parse_speeds(args.speeds)
    duration = args.duration or 60.0
    specs = [FlightSpec(name=f'v{v:g}', out_dir=out / 'flights' / f'v{v:g}',
                        schedule=[(0.0, v)], duration_s=duration, domain_id=d,
                        **common)  # type: ignore[arg-type]
             for v, d in zip(speeds, _domains(len(speeds)), strict=True)]
    bags = _run_flights(specs, args.jobs)
    flights = []
    rows = []
    for spec, bag in zip(specs, bags, strict=True):
        v = spec.schedule[0][1]
        series = analysis.load_flight(bag)
        flights.append((v, series))
        rows.append(analysis.speed_row(series, v, args.window, note=spec.note,
                                       t_end_s=spec.duration_s))
    analysis.write_speed_table(rows, out)
    analysis.plot_speed_traces(flights, out / 'speed_traces.png')
    print((out / 'speed_table.md').read_text(), end='')
    return 0


def analyze_schedule(bag: Path, out: Path, window_s: float, band: float,
                     steps: list[tuple[float, float]] | None = None) -> int:
    """Transitions table and Fig. 4 of one schedule flight."""
    series = analysis.load_flight(bag)
    rows = analysis.step_rows(series, window_s, band, steps)
    analysis.write_step_table(rows, out, band)
    analysis.plot_transitions(series, rows, out / 'transitions.png')
    print((out / 'transitions.md').read_text(), end='')
    return 0


def cmd_bag_analyze(args: argparse.Namespace) -> int:
    """Speed table + traces (one command) or transitions (several commands) from a bag."""
    out = Path(args.out)
    series = analysis.load_flight(args.bag)
    steps = parse_schedule(args.schedule) if args.schedule else None
    commands = steps or analysis._dedupe(series.desired)
    if len(commands) > 1:
        return analyze_schedule(Path(args.bag), out, args.window, args.band, steps)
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
    p.add_argument('--closed-loop', action='store_true', help='PI correction of the speed')
    p.add_argument('--duration', type=float, default=None,
                   help='simulated seconds per flight (default 60; schedule: last step + 20)')
    p.add_argument('--window', type=float, default=20.0, help='steady window, s (whole beats)')
    p.add_argument('--band', type=float, default=0.05, help='settling band (fraction)')
    p.add_argument('--mode', choices=('lockstep', 'fast', 'realtime'), default='lockstep')
    p.add_argument('--jobs', type=int, default=2, help='flights in parallel')
    p.add_argument('--initial-speed', type=float, default=11.0, help='initial level speed m/s')
    p.add_argument('--wall-timeout', type=float, default=900.0, help='per flight, s')
    p.add_argument('--sim-param', action='append', help='extra sim parameter NAME:=VALUE')
    p.add_argument('--controller-param', action='append',
                   help='extra controller parameter NAME:=VALUE')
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
