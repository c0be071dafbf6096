"""One ``flap fly`` flight: the sim, controller and recorder processes driven from this process.

A ``Flight`` starts the three nodes as separate processes in the flight's own ROS domain and
drives them from a node of its own (its own rclpy context, so flights run side by side in
threads), keeping the schedule in simulation time (see ``flap fly --help``). Disturbances
(``FlightSpec.disturbances``) are applied the same way: the sim pauses itself at the
disturbance's time, its ``disturb`` service is called, and it resumes. ``run_flights`` runs
several; SIGINT/SIGTERM set a flag (``flap_sim.ros_util.stop_on_signals``) that every
flight's wait loop checks, so each stops its nodes before ``FlightsInterrupted`` is raised.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import Float64
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory

from flap_controller.core import analysis
from flap_msgs.msg import FlightState
from flap_msgs.srv import Disturb, ResetSimulation
from flap_sim.orchestrator import (
    NodeProcess,
    prepare_own_environment,
    ros_environment,
    stop_together,
    wait_until,
)
from flap_sim.ros_util import events_executor, stop_on_signals, until_answered

if TYPE_CHECKING:
    from flap_controller.core.phugoid_flight import Disturbance

LOG = logging.getLogger(__name__)

RECORDED_TOPICS = ('/flight_state', '/odom', '/desired_speed', '/active_kinematics',
                   '/model_speed')
#: How long each start-up step and each service call may take, s.
START_TIMEOUT_S = 30.0
#: How long the controller may take to answer a command or to catch up at the end, s.
ANSWER_TIMEOUT_S = 10.0
#: Spun after a step so that the messages published meanwhile are delivered, s.
SETTLE_S = 0.2
LOG_TAIL_CHARS = 2000
#: Written beside a disturbed flight's bag: each disturbance asked for and when it was applied.
DISTURBANCES_FILE = 'disturbances.json'


class FlightsInterrupted(Exception):
    """SIGINT or SIGTERM stopped the flights (every node they started has been stopped)."""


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
    #: applied through the sim's ``disturb`` service at their sim times, in time order
    disturbances: list[Disturbance] = field(default_factory=list)
    note: str = ''
    #: what the analysis reads from the bag, read once by the flight (in its thread) as it
    #: checks that the recording is whole; None until then
    series: analysis.FlightSeries | None = None

    def __post_init__(self) -> None:
        self.disturbances = checked_disturbances(self.disturbances, self.duration_s)

    @property
    def bag(self) -> Path:
        """Bag directory of the flight."""
        return self.out_dir / 'bag'

    def add_note(self, text: str) -> None:
        """Append ``text`` to the flight's note (the speed table's note column)."""
        self.note = f'{self.note}; {text}' if self.note else text


def checked_disturbances(disturbances: Sequence[Disturbance], duration_s: float
                         ) -> list[Disturbance]:
    """``disturbances`` in time order, each checked as the sim's ``disturb`` service checks
    it, and its time within [0, ``duration_s``); ValueError naming the field and the range."""
    if not disturbances:
        return []
    from flap_sim.core.checks import check_float
    from flap_sim.core.simulator import DISTURBANCE_RANGES  # (imports the engine: only here)

    for d in disturbances:
        try:  # t_s first: the others' messages say which disturbance
            check_float('t_s', d.t_s, 0.0, duration_s, open_hi=True)
        except ValueError as err:
            raise ValueError(f'disturbance {err} s (the flight lasts {duration_s:g} s)'
                             ) from None
        for name, (lo, hi) in DISTURBANCE_RANGES.items():
            try:
                check_float(name, getattr(d, name), lo, hi)
            except ValueError as err:
                raise ValueError(f'disturbance at t_s={d.t_s:g}: {err}') from None
    return sorted(disturbances, key=lambda d: d.t_s)


def parse_disturbances(texts: Sequence[str]) -> list[Disturbance]:
    """``T:HEADWIND[:UPDRAFT[:KICK]]`` items (comma-separated, in one or several texts) as
    disturbances: sim time s, headwind m/s, updraft m/s, pitch-rate kick rad/s (missing: 0).
    ValueError naming the item; the ranges are checked by ``FlightSpec``."""
    from flap_controller.core.phugoid_flight import Disturbance

    out: list[Disturbance] = []
    for text in texts:
        for item in text.split(','):
            if not item.strip():
                continue
            parts = item.strip().split(':')
            try:
                if not 2 <= len(parts) <= 4:
                    raise ValueError
                values = [float(v) for v in parts]
            except ValueError:
                raise ValueError(f'--disturb item {item.strip()!r} must be '
                                 'T:HEADWIND[:UPDRAFT[:KICK]] (numbers: s, m/s, m/s, rad/s)'
                                 ) from None
            values += [0.0] * (4 - len(values))
            out.append(Disturbance(*values))
    return out


def describe(d: Disturbance) -> str:
    """One disturbance in words, e.g. ``t=8 s: headwind 3 m/s, pitch-rate kick 0.3 rad/s``."""
    parts = [f'{what} {v:g} {unit}' for what, v, unit in (
        ('headwind', d.headwind_mps, 'm/s'), ('updraft', d.updraft_mps, 'm/s'),
        ('pitch-rate kick', d.pitch_rate_kick_radps, 'rad/s')) if v != 0.0]
    return f't={d.t_s:g} s: ' + (', '.join(parts) or 'nothing')


def node_params(pairs: Sequence[str]) -> list[str]:
    """``NAME:=VALUE`` pairs as ``-p`` arguments (ValueError for a pair without ``:=``)."""
    out: list[str] = []
    for p in pairs:
        if ':=' not in p:
            raise ValueError(f'parameter {p!r} must be NAME:=VALUE')
        out += ['-p', p]
    return out


def _stamp_s(stamp: Any) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


class Flight:
    """One flight in progress: its three node processes and this process's node."""

    def __init__(self, spec: FlightSpec, stop: threading.Event) -> None:
        self.spec = spec
        self.stop = stop
        logs = spec.out_dir / 'logs'
        env = ros_environment(spec.domain_id, logs / 'ros')
        common = ['-p', 'use_sim_time:=true']
        self.recorder = NodeProcess('recorder', [
            '--ros-args', '-p', f'output:={spec.bag}', '-p',
            'topics:=[' + ','.join(f"'{t}'" for t in RECORDED_TOPICS) + ']',
            '-p', f'split_period_s:={spec.split_period_s}', *common], env=env,
            log_path=logs / 'recorder.log')
        self.sim = NodeProcess('sim', [
            '--ros-args', '-p', f'mode:={spec.mode}', '-p',
            f'initial_speed_mps:={spec.initial_speed_mps}', *node_params(spec.sim_params)],
            env=env, log_path=logs / 'sim.log')
        # the phugoid loop starts on the gait of the start's speed and reaches the first desired
        # speed through its stages (core/phugoid_flight.py); the open loop and the PI fly the
        # first desired speed's gait from t = 0, as every evaluation does
        phugoid = spec.closed_loop and 'closed_loop_mode:=phugoid' in spec.controller_params
        first = spec.initial_speed_mps if phugoid else spec.schedule[0][1]
        # every chunk from a state read, loop or not: the same flight whatever the load
        ctrl_args = ['-p', f'model_path:={spec.model}', '-p',
                     f'initial_speed_mps:={first}', '-p',
                     f'closed_loop:={str(spec.closed_loop).lower()}', '-p',
                     'stream_from_states:=true', *common]
        if spec.mode == 'fast':
            ctrl_args += ['-p', 'horizon_s:=1.0', '-p', 'refill_lead_s:=0.75']
        self.controller = NodeProcess('controller', [
            '--ros-args', *ctrl_args, *node_params(spec.controller_params)], env=env,
            log_path=logs / 'controller.log')
        self.t_sim_s = -1.0  # the latest state's time
        self.invalid_reason = ''  # the first non-OK flight state
        self.answers = 0  # /model_speed messages: the controller answers each desired speed
        self.chunks = 0  # /joint_command messages seen
        self.chunk_t_s = -1.0  # latest chunk start (the controller's time)
        self.resent_at_s = -1.0  # the sim time when the controller last re-sent its last chunk
        self.dt_s = 0.0  # the sim's step, asked once it is up
        self.state_dt_s = 0.0  # and the period of its states
        # a state-driven controller (phugoid mode, or stream_from_states, which flap fly sets
        # unless told otherwise) answers a pause's state, published again, with its last chunk
        self.state_driven = phugoid or 'stream_from_states:=false' not in [
            p.replace(' ', '') for p in spec.controller_params]
        self.pending = list(spec.disturbances)  # not applied yet, in time order
        self.applied: list[tuple[float, str]] = []  # sim time and answer of those applied

    # --- this process's node ----------------------------------------------------------------

    def _open(self) -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=self.spec.domain_id)
        node = rclpy.create_node(f'fly_{self.spec.name}'.replace('.', '_'), context=self.ctx)
        self.node = node
        # thousands of /flight_state messages a flight: the EventsExecutor where
        # there is one (flap_sim.ros_util says why and when not)
        self.executor = events_executor(self.ctx) or SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(node)
        # the sim's time from its states, not from /clock: the sim publishes both at 100 Hz,
        # at a pause both once more, and one topic less is 6,000 callbacks a minute of flight
        # less here and one reader less for the sim to serve
        node.create_subscription(FlightState, '/flight_state', self._on_state, 10)
        self.desired_pub = node.create_publisher(Float64, '/desired_speed', QoSProfile(
            depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        node.create_subscription(Float64, '/model_speed', self._on_model_speed, QoSProfile(
            depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.reset_client = node.create_client(ResetSimulation, '/reset')
        self.pause_client = node.create_client(SetBool, '/pause')
        self.params_client = node.create_client(SetParameters, '/sim/set_parameters')
        self.disturb_client = node.create_client(Disturb, '/disturb')
        self.get_params_client = node.create_client(GetParameters, '/sim/get_parameters')

    def _close(self) -> None:
        # the controller and the sim at once (neither's end waits on the other's), then the
        # recorder, which must take every message they sent
        stop_together([self.controller, self.sim], timeout_s=10.0)
        self.recorder.stop(timeout_s=10.0)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.ctx)

    def _on_state(self, msg: FlightState) -> None:
        self.t_sim_s = _stamp_s(msg.header.stamp)
        if int(msg.status) != FlightState.STATUS_OK and not self.invalid_reason:
            self.invalid_reason = f'flight invalid at t={msg.header.stamp.sec}s: {msg.reason}'

    def _on_model_speed(self, msg: Float64) -> None:
        self.answers += 1

    def _on_chunk(self, msg: JointTrajectory) -> None:
        self.chunks += 1
        t = _stamp_s(msg.header.stamp)
        if t == self.chunk_t_s:  # the last chunk again: every state so far read (phugoid mode)
            self.resent_at_s = self.t_sim_s
        self.chunk_t_s = max(self.chunk_t_s, t)

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Spin until ``predicate()`` holds (True) or ``timeout_s`` passes (False); raises
        RuntimeError('interrupted') once the stop flag is set."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self._check_stop()
            self.executor.spin_once(timeout_sec=0.02)
            if predicate():
                return True
        return False

    def _check_stop(self) -> None:
        if self.stop.is_set():
            raise RuntimeError('interrupted')

    def _recording(self, topics: Sequence[str]) -> bool:
        """The recorder (asked by name: this node's own subscriptions do not count) has
        subscribed to every one of ``topics``."""
        return all(any(i.node_name == 'recorder'
                       for i in self.node.get_subscriptions_info_by_topic(t)) for t in topics)

    def _call(self, client: Client, request: Any, what: str) -> None:
        # pause, reset and parameter sets are idempotent: a request whose response is lost
        # (right after discovery, see flap_sim.ros_util) is sent again, every 5 s for up to 30 s
        try:
            response = until_answered(lambda: client.call_async(request), self.spin_until,
                                      f'sim {what}', timeout_s=START_TIMEOUT_S, attempt_s=5.0,
                                      forget=client.remove_pending_request)
        except TimeoutError as err:
            raise RuntimeError(str(err)) from None
        ok, message = ((response.results[0].successful, response.results[0].reason)
                       if isinstance(response, SetParameters.Response)
                       else (response.success, response.message))
        if not ok:
            raise RuntimeError(f'sim {what} failed: {message}')

    def _pause(self, paused: bool) -> None:
        self._call(self.pause_client, SetBool.Request(data=paused),
                   'pause' if paused else 'resume')

    def _sim_steps(self) -> tuple[float, float]:
        """The sim's ``dt_s`` and the period of its states (read-only: asked once)."""
        client = self.get_params_client
        try:
            response = until_answered(
                lambda: client.call_async(GetParameters.Request(names=['dt_s',
                                                                       'state_rate_hz'])),
                self.spin_until, 'sim get dt_s', timeout_s=START_TIMEOUT_S, attempt_s=5.0,
                forget=client.remove_pending_request)
        except TimeoutError as err:
            raise RuntimeError(str(err)) from None
        values = [float(v.double_value) for v in response.values]
        if len(values) != 2 or not (values[0] > 0.0 and values[1] > 0.0):
            raise RuntimeError(f'sim get dt_s, state_rate_hz: {response.values!r} are not a '
                               f'step > 0 s and a rate > 0 Hz')
        dt_s, rate_hz = values
        return dt_s, max(1, round(1.0 / (rate_hz * dt_s))) * dt_s

    def _on_grid(self, t_s: float) -> float:
        """The step ``pause_at_s`` = ``t_s`` pauses the sim at (it rounds to the nearest one):
        schedule steps, disturbances and the end are waited for there, so a time between two
        steps is neither missed nor waited for past the step the sim stopped at."""
        return round(t_s / self.dt_s) * self.dt_s

    def _pause_at(self, t_s: float) -> None:
        param = Parameter('pause_at_s', Parameter.Type.DOUBLE, float(t_s)).to_parameter_msg()
        self._call(self.params_client, SetParameters.Request(parameters=[param]),
                   f'pause_at_s {t_s:g}')

    def _disturb_due(self) -> None:
        """Apply the disturbances due by now (the sim is paused at their time). Sent once: a
        disturbance is not idempotent, and by now the sim has answered this node's requests
        for seconds."""
        while self.pending and self._on_grid(self.pending[0].t_s) <= self.t_sim_s + 1e-6:
            d = self.pending.pop(0)
            future = self.disturb_client.call_async(Disturb.Request(
                headwind_mps=float(d.headwind_mps), updraft_mps=float(d.updraft_mps),
                pitch_rate_kick_radps=float(d.pitch_rate_kick_radps)))
            if not self.spin_until(future.done, START_TIMEOUT_S):
                self.disturb_client.remove_pending_request(future)
                raise RuntimeError(f'sim disturb ({describe(d)}): no answer in '
                                   f'{START_TIMEOUT_S:g} s')
            response = future.result()
            if not response.success:
                raise RuntimeError(f'sim disturb ({describe(d)}) failed: {response.message}')
            self.applied.append((float(response.sim_time), str(response.message)))
            LOG.info('flight %s: disturbance %s', self.spec.name, response.message)

    def _write_disturbances(self) -> None:
        """The flight's disturbances beside its bag (``DISTURBANCES_FILE``) and in its note."""
        if not self.spec.disturbances:
            return
        rows = []
        for i, d in enumerate(self.spec.disturbances):  # those applied come first
            at, message = self.applied[i] if i < len(self.applied) else (None, 'not reached')
            rows.append({'t_s': d.t_s, 'headwind_mps': d.headwind_mps,
                         'updraft_mps': d.updraft_mps,
                         'pitch_rate_kick_radps': d.pitch_rate_kick_radps,
                         'applied_at_s': at, 'message': message})
            self.spec.add_note(f'disturbed {describe(d)}' if at is not None
                               else f'disturbance {describe(d)} not reached')
        (self.spec.out_dir / DISTURBANCES_FILE).write_text(json.dumps(rows, indent=2) + '\n')

    def _publish_desired(self, speed_mps: float) -> None:
        self.desired_pub.publish(Float64(data=float(speed_mps)))

    # --- the flight -------------------------------------------------------------------------

    def run(self) -> Path:
        """Fly and return the bag path (raises RuntimeError on failure)."""
        self.spec.out_dir.mkdir(parents=True, exist_ok=True)
        self._open()
        try:
            self._start_sim()
            self._start_recorder()
            self._start_controller()
            steps = list(self.spec.schedule)
            stops = self._first_command(steps)
            self._fly(steps, stops)
            self._finish()
        finally:
            self._close()
            self._write_disturbances()
        if not wait_until(lambda: (self.spec.bag / 'metadata.yaml').exists(), 5.0):
            raise RuntimeError(f'no bag written at {self.spec.bag}')
        # every analysis reads the state from the bag: a flight whose bag lacks part of it
        # fails here, loudly, instead of giving tables of a shorter or broken flight
        stamps, self.spec.series = analysis.read_flight(self.spec.bag)
        gaps = analysis.stamp_gaps(stamps, self.t_sim_s)
        if gaps:
            where = ', '.join(f'{a:.3f}-{b:.3f} s' for a, b in gaps[:5])
            raise RuntimeError(f'flight {self.spec.name}: the bag {self.spec.bag} lacks '
                               f'/flight_state samples between {where} (flown to '
                               f'{self.t_sim_s:.2f} s): the recording is incomplete')
        return self.spec.bag

    def _start_sim(self) -> None:
        """The sim, paused at once and reset: the recorded flight starts at t = 0, level at the
        initial speed (a realtime/fast sim runs uncommanded until paused)."""
        sim = self.sim
        sim.start()
        clients = (self.reset_client, self.pause_client, self.params_client,
                   self.disturb_client, self.get_params_client)
        if not self.spin_until(lambda: all(c.service_is_ready() for c in clients)
                               or not sim.running(), START_TIMEOUT_S) or not sim.running():
            raise RuntimeError(f'sim did not start:\n{sim.log_text()[-LOG_TAIL_CHARS:]}')
        # paused in every mode: a lockstep sim would otherwise fly the controller's initial
        # gait, streamed as soon as it starts, and be seconds ahead before the first command
        self._pause(True)
        self._call(self.reset_client,
                   ResetSimulation.Request(initial_speed=float(self.spec.initial_speed_mps)),
                   'reset')
        self.dt_s, self.state_dt_s = self._sim_steps()

    def _start_recorder(self) -> None:
        """The recorder, subscribed to the sim's topics before anything moves."""
        recorder = self.recorder
        recorder.start()
        if not self.spin_until(lambda: self._recording(('/flight_state', '/odom'))
                               or not recorder.running(), START_TIMEOUT_S) or (
                not recorder.running()):
            raise RuntimeError(f'recorder did not start:\n'
                               f'{recorder.log_text()[-LOG_TAIL_CHARS:]}')

    def _start_controller(self) -> None:
        """The controller (its first chunk at t = 0); the recorder finds the controller's
        topics on its next discovery pass, which a lockstep flight (35x real time) would
        otherwise outrun."""
        controller, recorder = self.controller, self.recorder
        controller.start()
        if not self.spin_until(lambda: (self.desired_pub.get_subscription_count() >= 2
                                        and self._recording(RECORDED_TOPICS))
                               or not controller.running() or not recorder.running(),
                               START_TIMEOUT_S) or not (controller.running()
                                                        and recorder.running()):
            who = recorder if not recorder.running() else controller  # both read desired_speed
            raise RuntimeError(f'{who.name} not up:\n{who.log_text()[-LOG_TAIL_CHARS:]}')
        self.spin_until(lambda: False, SETTLE_S)  # the publishers match the recorder's readers

    def _first_command(self, steps: list[tuple[float, float]]) -> list[float]:
        """Publish the first command to the paused sim, resume after the controller's first
        chunk (and the disturbances at t = 0); return the times where the sim pauses itself
        (each later step and disturbance, then the end)."""
        self.t_sim_s = 0.0
        end_s = self._on_grid(self.spec.duration_s)
        times = [t for t, _ in steps[1:]] + [d.t_s for d in self.pending]
        stops = sorted({t for t in map(self._on_grid, times) if 0.0 < t < end_s} | {end_s})
        self._pause_at(stops[0])
        self.node.create_subscription(JointTrajectory, '/joint_command', self._on_chunk, 10)
        # the first command reaches the paused simulator at t = 0, so the chunk it triggers
        # is flown from t = 0 and not from wherever a running sim would have got to
        self._publish_desired(steps.pop(0)[1])
        # resume once the controller's first chunk is out (it waits clock_wait_s)
        if not self.spin_until(lambda: self.chunks > 0, START_TIMEOUT_S):
            raise RuntimeError(f'no joint_command from the controller:\n'
                               f'{self.controller.log_text()[-LOG_TAIL_CHARS:]}')
        self.spin_until(lambda: False, SETTLE_S)  # delivered to the sim too
        self._disturb_due()
        self._pause(False)
        return stops

    def _fly(self, steps: list[tuple[float, float]], stops: list[float]) -> None:
        """Until the end: at each pause, the disturbances and commands due, then on to the
        next pause."""
        spec = self.spec
        deadline = time.monotonic() + spec.wall_timeout_s
        while self.t_sim_s < self._on_grid(spec.duration_s) - 1e-6:
            self._check_stop()
            self.executor.spin_once(timeout_sec=0.05)
            if self.invalid_reason:
                LOG.warning('flight %s: %s (stopped)', spec.name, self.invalid_reason)
                spec.add_note(self.invalid_reason)
                break
            if stops and self.t_sim_s >= stops[0] - 1e-6:  # paused there: command, go on
                stops.pop(0)
                self._disturb_due()
                self._read_to_pause(steps)
                self._command_due(steps)
                if stops:
                    self._pause_at(stops[0])
                    self._pause(False)
            for p in (self.recorder, self.sim, self.controller):
                if not p.running():
                    rc = p.process.returncode if p.process is not None else None
                    raise RuntimeError(f'{p.name} exited early (rc {rc}):\n'
                                       f'{p.log_text()[-LOG_TAIL_CHARS:]}')
            if time.monotonic() > deadline:
                raise RuntimeError(f'flight {spec.name}: wall timeout at sim time '
                                   f'{self.t_sim_s:.2f} s of {spec.duration_s} s')

    def _read_to_pause(self, steps: list[tuple[float, float]]) -> None:
        """Before a command at a pause: wait until the controller has read every state up to
        it (its last chunk again, the answer to the pause's state published again). A command
        it took before the pause's /clock reached it started the gait change at the end of a
        shorter stream: a quarter second earlier, once in six flights of one schedule."""
        t = self.t_sim_s
        if not (self.state_driven and steps and self._on_grid(steps[0][0]) <= t + 1e-6):
            return
        if abs(t / self.state_dt_s - round(t / self.state_dt_s)) > 1e-6:
            return  # off the states' grid: the pause's state is not published twice
        if not self.spin_until(lambda: self.resent_at_s >= t - 1e-6, ANSWER_TIMEOUT_S):
            LOG.warning('flight %s: the controller did not read the states up to the pause at '
                        '%.3f s within %g s', self.spec.name, t, ANSWER_TIMEOUT_S)

    def _command_due(self, steps: list[tuple[float, float]]) -> None:
        """Publish the commands due by now and wait for the controller's answers."""
        before, sent = self.answers, 0
        while steps and self._on_grid(steps[0][0]) <= self.t_sim_s + 1e-6:
            self._publish_desired(steps.pop(0)[1])
            sent += 1
        if sent and not self.spin_until(lambda: self.answers >= before + sent,
                                        ANSWER_TIMEOUT_S):
            LOG.warning('flight %s: the controller did not answer the command at %.3f s '
                        'within %g s', self.spec.name, self.t_sim_s, ANSWER_TIMEOUT_S)

    def _finish(self) -> None:
        """The controller may lag a lockstep or fast sim: pause the sim at the end, then let
        the controller catch up, so that what it publishes up to then (a switch's gait report)
        is recorded, and nothing is flown past the end meanwhile."""
        spec = self.spec
        self._pause(True)
        # caught up: a chunk from the end, or (phugoid mode, whose chunks start only where a
        # refill or decision falls) the last chunk re-sent at the end
        def caught_up() -> bool:
            end = min(self.t_sim_s, spec.duration_s)
            return self.chunk_t_s >= end - 0.05 or self.resent_at_s >= end - 1e-6

        if not self.invalid_reason and not self.spin_until(caught_up, ANSWER_TIMEOUT_S):
            LOG.warning('flight %s: the controller did not reach the end (%.2f s) within %g s',
                        spec.name, self.chunk_t_s, ANSWER_TIMEOUT_S)
        self.spin_until(lambda: False, SETTLE_S)  # the recorder receives the last messages
        LOG.info('flight %s: reached sim time %.2f s', spec.name, self.t_sim_s)


def run_flight(spec: FlightSpec, stop: threading.Event | None = None) -> Path:
    """Fly ``spec`` with real nodes and return its bag path (raises RuntimeError on failure;
    ``RuntimeError('interrupted')`` once ``stop`` is set)."""
    prepare_own_environment()
    return Flight(spec, stop if stop is not None else threading.Event()).run()


def run_flights(specs: Sequence[FlightSpec], jobs: int,
                fly: Callable[[FlightSpec, threading.Event], Path] = run_flight) -> list[Path]:
    """Run ``fly(spec, stop)`` for every spec, ``jobs`` at a time; return the bags in order.

    A flight's error is raised once the flights running beside it have ended (flights not yet
    started are not started). SIGINT/SIGTERM set ``stop``: every flight stops its nodes, then
    ``FlightsInterrupted`` is raised.
    """
    prepare_own_environment()  # here, before any thread of rclpy reads the environment
    stop = threading.Event()
    with stop_on_signals(stop), ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures: list[Future[Path]] = [pool.submit(fly, spec, stop) for spec in specs]
        try:
            for future in futures:
                while not (future.done() or stop.is_set()):
                    wait([future], timeout=0.1)
                if stop.is_set():
                    break
                future.result()
        finally:
            for future in futures:
                future.cancel()
        if stop.is_set():
            wait(futures)  # every started flight stops its nodes
            raise FlightsInterrupted('interrupted: every node of the flights has been stopped')
        return [future.result() for future in futures]
