"""The sim node across processes (real DDS): it runs as a child process, the test is a node.

Instances (each a separate ``sim`` process under its own namespace, in lockstep so that
nothing moves unless the test commands it): /lock (commands, reset, lockstep equivalence,
action), /bad (bad input, warnings unthrottled), /other (isolation). Every float of every
message received from any instance is checked to be finite.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('flap_msgs')

import rclpy  # noqa: E402
from builtin_interfaces.msg import Duration  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from flap_msgs.action import EvaluateKinematics  # noqa: E402
from flap_msgs.msg import FlightState, WingKinematics  # noqa: E402
from flap_msgs.srv import Disturb, ResetSimulation, StepSimulation  # noqa: E402
from flap_sim import convert  # noqa: E402
from flap_sim.core.batch import evaluate_batch  # noqa: E402
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, joint_angles  # noqa: E402
from flap_sim.core.protocol import EvaluationProtocol  # noqa: E402
from flap_sim.core.sim_config import SimConfig  # noqa: E402
from flap_sim.orchestrator import NodeProcess, ros_environment, wait_until  # noqa: E402
from flap_sim.ros_util import probe_action, until_answered  # noqa: E402
from flap_sim.sim_node import MAX_STEP_SERVICE_STEPS  # noqa: E402

pytestmark = pytest.mark.ros

GAIT = np.array([math.radians(30.0), 0.25, math.radians(2.0), math.radians(10.0), 0.25,
                 math.radians(1.0), math.radians(15.0), 0.3])
NAMES3 = ['dihedral', 'inner_twist', 'outer_twist']


def all_floats_finite(msg) -> bool:
    """True when every float (nested, in arrays too) of a ROS message is finite."""
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if isinstance(value, float):
            if not math.isfinite(value):
                return False
        elif hasattr(value, 'get_fields_and_field_types'):
            if not all_floats_finite(value):
                return False
        elif isinstance(value, (list, tuple, np.ndarray)) or hasattr(value, 'typecode'):
            for v in value:
                if isinstance(v, float) and not math.isfinite(v):
                    return False
                if hasattr(v, 'get_fields_and_field_types') and not all_floats_finite(v):
                    return False
    return True


def stamp_s(msg) -> float:
    return convert.time_from_msg(msg.header.stamp)


class Instance:
    """Client side of one sim instance: publishers, subscriptions, services, action."""

    def __init__(self, harness: Harness, ns: str) -> None:
        node, self.ns = harness.node, ns
        self.harness = harness
        self.states: list[FlightState] = []
        self.joints: list[JointState] = []
        self.odoms: list[Odometry] = []
        self.counts = {'flight_state': 0, 'joint_states': 0, 'odom': 0}
        node.create_subscription(FlightState, f'{ns}/flight_state', self._on('flight_state',
                                                                             self.states), 1000)
        node.create_subscription(JointState, f'{ns}/joint_states', self._on('joint_states',
                                                                            self.joints), 1000)
        node.create_subscription(Odometry, f'{ns}/odom', self._on('odom', self.odoms), 1000)
        self.cmd = node.create_publisher(JointTrajectory, f'{ns}/joint_command', 100)
        self.kin = node.create_publisher(WingKinematics, f'{ns}/wing_kinematics', 10)
        qos = QoSProfile(depth=1000)
        self.reset_client = node.create_client(ResetSimulation, f'{ns}/reset', qos_profile=qos)
        self.pause_client = node.create_client(SetBool, f'{ns}/pause', qos_profile=qos)
        self.step_client = node.create_client(StepSimulation, f'{ns}/step', qos_profile=qos)
        self.action = ActionClient(node, EvaluateKinematics, f'{ns}/evaluate',
                                   goal_service_qos_profile=qos, result_service_qos_profile=qos,
                                   cancel_service_qos_profile=qos)
        self.params = AsyncParameterClient(node, f'{ns}/sim')

    def _on(self, key, store):
        def callback(msg):
            self.counts[key] += 1
            if not all_floats_finite(msg):
                self.harness.non_finite.append((self.ns, key, msg))
            store.append(msg)
            if len(store) > 5000:
                del store[:2500]
        return callback

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        """Discovered, and every service and the action answered once (see flap_sim.ros_util:
        until then a response can be lost). The probes are harmless at start: reset, resume,
        step 0, a tiny evaluation."""
        assert self.reset_client.wait_for_service(timeout_sec=timeout_s), 'reset service'
        assert self.step_client.wait_for_service(timeout_sec=timeout_s)
        assert self.pause_client.wait_for_service(timeout_sec=timeout_s)
        assert self.action.wait_for_server(timeout_sec=timeout_s)
        assert wait_until(lambda: self.cmd.get_subscription_count() > 0
                          and self.kin.get_subscription_count() > 0, timeout_s)
        assert wait_until(lambda: self.harness.node.count_publishers(
            f'{self.ns}/flight_state') > 0, timeout_s)
        assert self.reset().success
        self.call(self.pause_client, SetBool.Request(data=False), tries=10)
        self.call(self.step_client, StepSimulation.Request(steps=0), tries=10)
        assert self.params.wait_for_services(timeout_sec=timeout_s)
        until_answered(lambda: self.params.get_parameters(['mode']), wait_until,
                       f'{self.ns} parameters', timeout_s=timeout_s)
        warm_up(self)

    def call(self, client, request, timeout_s: float = 30.0, tries: int = 1):
        """Call a service; only idempotent requests may be tried more than once."""
        return until_answered(lambda: client.call_async(request), wait_until, client.srv_name,
                              timeout_s=timeout_s, attempt_s=timeout_s / tries,
                              forget=client.remove_pending_request)

    def reset(self, speed: float = 0.0):
        """Reset the sim; what was received before is dropped first (a state stamped 0.05 s
        left over from an earlier test's flight would otherwise pass for this flight's)."""
        for received in (self.states, self.joints, self.odoms):
            received.clear()
        return self.call(self.reset_client, ResetSimulation.Request(initial_speed=speed),
                         tries=10)

    def latest_time(self) -> float:
        return stamp_s(self.states[-1]) if self.states else -1.0

    def states_at(self, t_s: float) -> list[FlightState]:
        """The states received so far stamped ``t_s``, in arrival order."""
        return [m for m in list(self.states) if abs(stamp_s(m) - t_s) < 5e-7]

    def wait_state_at(self, t_s: float, timeout_s: float = 30.0) -> FlightState:
        assert wait_until(lambda: bool(self.states_at(t_s)), timeout_s), \
            f'{self.ns}: no state at t={t_s}, latest {self.latest_time()}'
        return self.states_at(t_s)[-1]

    def evaluate(self, genes, protocol, timeout_s: float = 180.0):
        goal = EvaluateKinematics.Goal(
            individuals=[convert.genes_to_kinematics(g) for g in genes],
            protocol=convert.protocol_to_msg(protocol))
        feedback = []
        future = self.harness.run(self.action.send_goal_async, goal,
                                  feedback_callback=feedback.append)
        assert wait_until(future.done, timeout_s)
        handle = future.result()
        if not handle.accepted:
            return None, feedback
        result = self.harness.run(handle.get_result_async)
        assert wait_until(result.done, timeout_s)
        return result.result(), feedback


class Harness:
    """A plain rclpy node spun in a background thread."""

    def __init__(self) -> None:
        rclpy.init()
        self.node = rclpy.create_node(f'test_sim_client_{int(time.time() * 1e3) % 100000}')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.non_finite: list = []
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def run(self, fn, *args, timeout_s: float = 30.0, **kwargs):
        """Call ``fn`` in the executor thread (rclpy's ActionClient is not thread-safe)."""
        task = self.executor.create_task(fn, *args, **kwargs)
        assert wait_until(task.done, timeout_s), f'{fn} not run'
        return task.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(timeout=10)
        self.node.destroy_node()
        rclpy.try_shutdown()


def start_sim(log_dir: Path, ns: str, *params: str) -> NodeProcess:
    """Start a sim under ``ns`` logging to a new file in ``log_dir`` (a fresh directory), so
    that what a test finds there was written by this process (NodeProcess appends)."""
    args = ['--ros-args', '-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock']
    for p in params:
        args += ['-p', p]
    log_path = log_dir / f'{ns.strip("/")}.log'
    assert not log_path.exists(), f'{log_path} is not fresh'
    env = ros_environment(log_dir=log_dir / 'ros')
    return NodeProcess('sim', args, env=env, log_path=log_path).start()


class LogSince:
    """What a process shared by several tests has logged since this test began."""

    def __init__(self, proc: NodeProcess) -> None:
        self.path = proc.log_path
        self.offset = self.path.stat().st_size if self.path.exists() else 0

    def text(self) -> str:
        """The log text written after the mark."""
        with open(self.path, 'rb') as fh:
            fh.seek(self.offset)
            return fh.read().decode(errors='replace')


def warm_up(inst: Instance) -> None:
    """One tiny evaluation, sent until answered (so that the action's goal and result
    responses reach the test), which also waits out numba's compilation when its cache is
    stale."""
    goal = EvaluateKinematics.Goal(
        individuals=[convert.genes_to_kinematics(GAIT)],
        protocol=convert.protocol_to_msg(EvaluationProtocol(duration_s=0.1, window_s=0.05)))
    result = probe_action(inst.harness.run, inst.action, goal, wait_until, f'{inst.ns} evaluate',
                          timeout_s=300.0)
    assert result.status == 4


def gait_trajectory(genes, t0: float, t1: float, spacing: float = 0.01,
                    stamp: float | None = None) -> JointTrajectory:
    """Exact samples of the analytic gait on [t0, t1] as a JointTrajectory."""
    base = t0 if stamp is None else stamp
    msg = JointTrajectory(joint_names=NAMES3)
    msg.header.stamp = convert.time_to_msg(base)
    for t in np.arange(t0, t1 + 1e-9, spacing):
        q, qd, qdd = joint_angles(genes, float(t))
        ns = int(round((t - base) * 1e9))
        msg.points.append(JointTrajectoryPoint(
            positions=[float(v) for v in q], velocities=[float(v) for v in qd],
            accelerations=[float(v) for v in qdd],
            time_from_start=Duration(sec=ns // 10**9, nanosec=ns % 10**9)))
    return msg


@pytest.fixture(scope='module')
def harness():
    h = Harness()
    yield h
    h.close()


@pytest.fixture(scope='module')
def lock(harness, tmp_path_factory):
    proc = start_sim(tmp_path_factory.mktemp('lock'), '/lock', 'mode:=lockstep',
                     'state_rate_hz:=100.0')
    try:
        inst = Instance(harness, '/lock')
        inst.wait_ready()
        inst.proc = proc
        yield inst
        assert proc.running(), proc.log_text()[-2000:]
    finally:
        proc.stop()
    assert not harness.non_finite, harness.non_finite[:3]


def test_invalid_parameter_at_start_exits_2(tmp_path):
    proc = start_sim(tmp_path / 'rtf', '/badparam', 'real_time_factor:=0.0')
    assert proc.process.wait(timeout=30) == 2
    assert 'real_time_factor' in proc.log_text() and '0.01' in proc.log_text()
    proc = start_sim(tmp_path / 'mode', '/badparam', 'mode:=warp')
    assert proc.process.wait(timeout=30) == 2
    assert "mode='warp' not one of" in proc.log_text()


def test_command_moves_joint_states(lock):
    assert lock.reset().success
    msg = JointTrajectory(joint_names=['left_dihedral', 'right_dihedral', 'left_inner_twist',
                                       'right_inner_twist', 'left_outer_twist',
                                       'right_outer_twist'])
    msg.points = [JointTrajectoryPoint(positions=[0.3, 0.3, -0.1, -0.1, 0.2, 0.2],
                                       time_from_start=Duration(nanosec=200_000_000))]
    lock.joints.clear()
    lock.cmd.publish(msg)
    lock.wait_state_at(0.2)
    # joint_states is its own topic: its sample at 0.2 s may arrive after flight_state's
    assert wait_until(lambda: any(abs(stamp_s(m) - 0.2) < 5e-7 for m in list(lock.joints)), 30)
    js = next(m for m in reversed(lock.joints) if abs(stamp_s(m) - 0.2) < 5e-7)
    np.testing.assert_allclose(js.position, [0.3, 0.3, -0.1, -0.1, 0.2, 0.2], atol=1e-9)
    mid = next(m for m in lock.joints if abs(stamp_s(m) - 0.1) < 5e-7)
    assert 0.0 < mid.position[0] < 0.3
    time.sleep(0.3)  # lockstep: nothing beyond the commanded 0.2 s
    assert lock.latest_time() == pytest.approx(0.2)


def test_pause_at_stops_the_flight_exactly_there(lock):
    def set_pause_at(value):
        future = lock.params.set_parameters([Parameter('pause_at_s', value=value)])
        assert wait_until(future.done, 20)
        return future.result().results[0]

    assert lock.reset().success
    bad = set_pause_at(-5.0)
    assert not bad.successful and 'pause_at_s' in bad.reason, bad.reason
    assert set_pause_at(0.235).successful
    try:
        lock.states.clear()
        lock.cmd.publish(gait_trajectory(GAIT, 0.0, 0.5))
        lock.wait_state_at(0.235)  # off the 10 ms state grid: published because it paused
        time.sleep(0.3)
        assert lock.latest_time() == pytest.approx(0.235)
        step = lock.call(lock.step_client, StepSimulation.Request(steps=3))  # it is paused
        assert step.success and step.sim_time == pytest.approx(0.235 + 3 * SimConfig().dt_s)
        assert lock.call(lock.pause_client, SetBool.Request(data=False)).success
        lock.wait_state_at(0.5)  # resumed past the pause time, as far as commanded
    finally:
        assert set_pause_at(-1.0).successful
        lock.call(lock.pause_client, SetBool.Request(data=False))


def test_too_large_step_request_is_refused_and_the_node_goes_on(lock):
    future = lock.params.get_parameters(['dt_s'])
    assert wait_until(future.done, 20)
    dt_s = future.result().values[0].double_value
    assert lock.call(lock.pause_client, SetBool.Request(data=True), tries=3).success
    try:
        assert lock.reset().success
        too_many = lock.call(lock.step_client,
                             StepSimulation.Request(steps=MAX_STEP_SERVICE_STEPS + 1))
        assert not too_many.success and too_many.sim_time == 0.0  # nothing stepped
        assert (f'steps={MAX_STEP_SERVICE_STEPS + 1} outside the allowed range '
                f'[0, {MAX_STEP_SERVICE_STEPS}]') in too_many.message, too_many.message
        step = lock.call(lock.step_client, StepSimulation.Request(steps=3))  # still serving
        assert step.success and step.sim_time == pytest.approx(3 * dt_s)
        assert lock.proc.running()
    finally:
        lock.call(lock.pause_client, SetBool.Request(data=False))


def test_reset_twenty_times(lock):
    assert lock.call(lock.pause_client, SetBool.Request(data=True), tries=3).success
    try:
        first = None
        for i in range(20):
            lock.states.clear()
            res = lock.reset(0.0 if i % 2 == 0 else 12.0)
            assert res.success, res.message
            state = lock.wait_state_at(0.0)
            speed = 11.0 if i % 2 == 0 else 12.0
            assert (state.x, state.z, state.vz, state.status) == (0.0, 0.0, 0.0, 0)
            assert state.vx == pytest.approx(speed) and state.energy == 0.0
            if i % 2 == 0:
                first = first or (state.pitch, state.vx)
                assert (state.pitch, state.vx) == first
            step = lock.call(lock.step_client, StepSimulation.Request(steps=30))
            assert step.success and step.sim_time == pytest.approx(30 * SimConfig().dt_s)
    finally:
        lock.call(lock.pause_client, SetBool.Request(data=False))


def test_lockstep_stream_matches_evaluate_batch(lock):
    """Stream the gait as 0.5 s chunks, sent only when the node waits at the chunk's end.

    The node computes nothing special: the window means come from two FlightState samples,
    speed = delta x / window and power = delta energy / window (energy is the integral of the
    positive power sampled at each step start, the same definition as evaluate_batch).
    """
    protocol = EvaluationProtocol(duration_s=4.0, window_s=2.0)
    (ref,) = evaluate_batch(GAIT[None, :], protocol, threads=1)
    assert ref.status != 'invalid', ref
    assert lock.reset().success
    for k in range(8):
        t0, t1 = 0.5 * k, 0.5 * (k + 1)
        lock.cmd.publish(gait_trajectory(GAIT, t0, t1, stamp=t0))
        lock.wait_state_at(t1, timeout_s=60.0)
    a, b = lock.wait_state_at(2.0), lock.wait_state_at(4.0)
    speed, power = (b.x - a.x) / 2.0, (b.energy - a.energy) / 2.0
    print(f'lockstep vs batch: speed {speed:.6f} / {ref.speed_mps:.6f}, power {power:.6f} / '
          f'{ref.power_w:.6f}')
    assert speed == pytest.approx(ref.speed_mps, rel=5e-3)
    assert power == pytest.approx(ref.power_w, rel=5e-3)
    assert max(abs(m.z - a.z) for m in lock.states if 2.0 <= stamp_s(m) <= 4.0) == \
        pytest.approx(ref.altitude_band_m, rel=0.05, abs=0.02)
    # the joints of each state are the commanded gait's at the state's own time (a sample of
    # the trajectory half a step off would be 0.01-0.04 rad away)
    window = [m for m in lock.states if 2.0 <= stamp_s(m) <= 4.0]
    assert len(window) >= 190
    for m in window:
        q, qd, _ = joint_angles(GAIT, stamp_s(m))
        np.testing.assert_allclose(m.joint_angles, q, atol=1e-6)
        np.testing.assert_allclose(m.joint_rates, qd, atol=1e-5)


def test_action_matches_evaluate_batch(lock):
    rng = np.random.default_rng(7)
    genes = DESIGN_LOWER + rng.random((50, 8)) * (DESIGN_UPPER - DESIGN_LOWER)
    genes[:10] = GAIT
    protocol = EvaluationProtocol(duration_s=4.0, window_s=2.0)
    ref = evaluate_batch(genes, protocol, threads=1)
    result, feedback = lock.evaluate(genes, protocol)
    assert result is not None and result.status == 4  # SUCCEEDED
    assert wait_until(lambda: feedback and feedback[-1].feedback.done == 50, 10)
    assert feedback[-1].feedback.total == 50
    got = [convert.result_from_msg(m) for m in result.result.results]
    assert len(got) == 50
    for r, g in zip(ref, got, strict=True):
        assert (g.status, g.reason) == (r.status, r.reason)
        for f in ('speed_mps', 'power_w', 'net_power_w', 'violation', 'altitude_band_m'):
            assert getattr(g, f) == pytest.approx(getattr(r, f), rel=1e-12, abs=1e-12), f


def test_action_out_of_range_aborts_naming_index(lock):
    genes = np.tile(GAIT, (3, 1))
    genes[1, 1] = 2.0
    result, _ = lock.evaluate(genes, EvaluationProtocol(duration_s=1.0, window_s=0.5))
    assert result.status == 6  # ABORTED
    reason = result.result.results[0].reason
    assert 'individuals[1].period=2.0 outside the allowed range [0.2, 1]' in reason
    protocol_bad = EvaluationProtocol(duration_s=1.0, window_s=0.5)
    goal_protocol = convert.protocol_to_msg(protocol_bad)
    goal_protocol.dt = 0.5
    goal = EvaluateKinematics.Goal(individuals=[convert.genes_to_kinematics(GAIT)],
                                   protocol=goal_protocol)
    future = lock.harness.run(lock.action.send_goal_async, goal)
    assert wait_until(future.done, 30)
    res = lock.harness.run(future.result().get_result_async)
    assert wait_until(res.done, 30)
    assert res.result().status == 6 and 'dt_s=0.5' in res.result().result.results[0].reason


def set_params(inst: Instance, **values):
    future = inst.params.set_parameters([Parameter(k, value=v) for k, v in values.items()])
    assert wait_until(future.done, 20)
    assert all(r.successful for r in future.result().results), future.result()


def test_action_cancel_and_timeout_between_chunks(lock):
    assert lock.params.wait_for_services(timeout_sec=20)
    genes = np.tile(GAIT, (320, 1))
    protocol = EvaluationProtocol(duration_s=10.0, window_s=2.0)
    set_params(lock, evaluation_chunk=16)
    try:
        goal = EvaluateKinematics.Goal(
            individuals=[convert.genes_to_kinematics(g) for g in genes],
            protocol=convert.protocol_to_msg(protocol))
        feedback = []
        future = lock.harness.run(lock.action.send_goal_async, goal,
                                  feedback_callback=feedback.append)
        assert wait_until(future.done, 30)
        handle = future.result()
        assert wait_until(lambda: feedback, 60)
        lock.harness.run(handle.cancel_goal_async)
        result = lock.harness.run(handle.get_result_async)
        assert wait_until(result.done, 60)
        assert result.result().status == 5  # CANCELED
        results = result.result().result.results
        assert len(results) == 320 and 'canceled' in results[-1].reason
        assert results[0].status != 2 or 'canceled' not in results[0].reason
        assert feedback[0].feedback.total == 320 and feedback[0].feedback.done % 16 == 0
        set_params(lock, evaluation_timeout_s=0.1)
        result, _ = lock.evaluate(genes, protocol)
        assert result.status == 6  # ABORTED
        assert 'evaluation_timeout_s=0.1 exceeded' in result.result.results[-1].reason
    finally:
        set_params(lock, evaluation_chunk=128, evaluation_timeout_s=600.0)


def test_runtime_parameters_are_validated(lock):
    assert lock.params.wait_for_services(timeout_sec=20)
    for param, ok, text in ((Parameter('real_time_factor', value=500.0), False, 'range'),
                            (Parameter('mode', value='warp'), False, 'mode'),
                            (Parameter('dt_s', value=0.002), False, 'read-only'),
                            (Parameter('state_rate_hz', value=50.0), True, ''),
                            (Parameter('state_rate_hz', value=100.0), True, '')):
        future = lock.params.set_parameters([param])
        assert wait_until(future.done, 20)
        res = future.result().results[0]
        assert res.successful == ok, (param.name, res.reason)
        assert text.lower() in res.reason.lower()


def test_diverging_flight_goes_invalid_and_waits_for_reset(lock):
    assert lock.reset(3.0).success  # far below stall: a guard trips within a few steps
    lock.kin.publish(convert.genes_to_kinematics(GAIT))  # lockstep + gait: always covered
    assert wait_until(lambda: any(m.status == FlightState.STATUS_INVALID for m in lock.states),
                      30)
    bad = next(m for m in lock.states if m.status == FlightState.STATUS_INVALID)
    assert 'above the limit' in bad.reason or 'below the limit' in bad.reason
    t_bad = lock.latest_time()
    time.sleep(0.3)
    assert lock.latest_time() == t_bad
    assert lock.call(lock.pause_client, SetBool.Request(data=True), tries=3).success
    step = lock.call(lock.step_client, StepSimulation.Request(steps=5))
    assert not step.success and 'reset' in step.message
    lock.call(lock.pause_client, SetBool.Request(data=False))
    lock.states.clear()
    assert lock.reset().success
    # Back to the trajectory mode (and so to waiting) with an empty command buffer.
    lock.cmd.publish(gait_trajectory(GAIT, 0.0, 0.05))
    assert lock.wait_state_at(0.05).status == FlightState.STATUS_OK


BAD_INPUTS = [
    ('nan', dict(pos=[math.nan, 0.0, 0.0]), 'must be finite'),
    ('inf', dict(vel=[0.0, math.inf, 0.0]), 'velocities[1]=inf must be finite'),
    ('names', dict(names=['dihedral', 'inner', 'outer_twist']), 'joint_names'),
    ('length', dict(pos=[0.1, 0.1]), 'positions has 2 values'),
    ('limit', dict(pos=[0.0, 0.0, 1.2]), '(outer_twist)=1.2 rad outside the joint limits'),
    ('past', dict(stamp=0.08, tfs=0.01), 'lies in the past'),
    ('stale', dict(stamp=1e-3, tfs=0.5), 's in the past; allowed at most 0.05 s'),
    ('future', dict(tfs=1e5), 'more than 3600 s after'),
    ('empty', dict(points=0), 'empty trajectory'),
    ('mirror', dict(names=['left_dihedral', 'right_dihedral', 'left_inner_twist',
                           'right_inner_twist', 'left_outer_twist', 'right_outer_twist'],
                    pos=[0.1, 0.2, 0.0, 0.0, 0.0, 0.0]), 'differ'),
]


@pytest.fixture(scope='module')
def bad(harness, tmp_path_factory):
    proc = start_sim(tmp_path_factory.mktemp('bad'), '/bad', 'mode:=lockstep',
                     'warn_throttle_s:=0.0', 'max_command_age_s:=0.05')
    try:
        inst = Instance(harness, '/bad')
        inst.wait_ready()
        inst.proc = proc
        # Move to t = 0.1 so that "past" stamps exist.
        inst.cmd.publish(gait_trajectory(GAIT, 0.0, 0.1))
        inst.wait_state_at(0.1)
        yield inst
    finally:
        proc.stop()


@pytest.mark.parametrize('label, spec, text', BAD_INPUTS, ids=[b[0] for b in BAD_INPUTS])
def test_bad_joint_command_rejected(bad, label, spec, text):
    names = spec.get('names', NAMES3)
    msg = JointTrajectory(joint_names=names)
    if 'stamp' in spec:
        msg.header.stamp = convert.time_to_msg(spec['stamp'])
    tfs = spec.get('tfs', 0.05)
    ns = int(tfs * 1e9)
    for _ in range(spec.get('points', 1)):
        msg.points.append(JointTrajectoryPoint(
            positions=spec.get('pos', [0.1] * len(names)), velocities=spec.get('vel', []),
            time_from_start=Duration(sec=ns // 10**9, nanosec=ns % 10**9)))
    before = bad.latest_time()
    log = LogSince(bad.proc)
    bad.cmd.publish(msg)
    assert wait_until(lambda: text in log.text(), 10), (text, log.text()[-600:])
    assert bad.proc.running()
    time.sleep(0.05)
    assert bad.latest_time() == before  # state untouched (lockstep: nothing moved)


def test_bad_wing_kinematics_rejected_and_buffer_untouched(bad):
    kin = convert.genes_to_kinematics(GAIT)
    kin.period = math.nan
    log = LogSince(bad.proc)
    bad.kin.publish(kin)
    text = 'wing_kinematics rejected: wing_kinematics.period=nan'
    assert wait_until(lambda: text in log.text(), 10)
    kin.period, kin.dihedral_amplitude = 0.25, 1.0
    log = LogSince(bad.proc)
    bad.kin.publish(kin)
    assert wait_until(lambda: 'dihedral_amplitude=1.0 outside' in log.text(), 10)
    # Still in the trajectory mode with the old buffer: a valid chunk continues from 0.1 s.
    t0 = bad.latest_time()
    assert t0 == pytest.approx(0.1)
    bad.cmd.publish(gait_trajectory(GAIT, 0.1, 0.2, stamp=0.1))
    assert bad.wait_state_at(0.2).status == FlightState.STATUS_OK


def test_two_instances_do_not_interfere(harness, lock, tmp_path):
    proc = start_sim(tmp_path, '/other', 'mode:=lockstep')
    try:
        other = Instance(harness, '/other')
        other.wait_ready()
        assert lock.reset().success and other.reset().success
        lock.cmd.publish(gait_trajectory(GAIT, 0.0, 0.3))
        lock.wait_state_at(0.3)
        time.sleep(0.2)
        # /other has not moved: its latest state (if its post-reset state has arrived at all:
        # -1 = none received yet) is at t = 0
        assert other.latest_time() in (-1.0, 0.0)
        protocol = EvaluationProtocol(duration_s=1.0, window_s=0.5)
        genes = np.tile(GAIT, (4, 1))
        results = {}

        def run(inst):
            results[inst.ns] = inst.evaluate(genes, protocol)[0]
        threads = [threading.Thread(target=run, args=(i,)) for i in (lock, other)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        a, b = (results[k].result.results for k in ('/lock', '/other'))
        assert [m.speed for m in a] == [m.speed for m in b]
        assert proc.running()
    finally:
        proc.stop()


# --- fuzz -----------------------------------------------------------------------------------

SPECIAL = (math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, 1e-300)


def _value(rng) -> float:
    r = rng.random()
    if r < 0.15:
        return float(SPECIAL[rng.integers(len(SPECIAL))])
    if r < 0.3:
        return float(rng.normal() * 100.0)
    return float(rng.normal() * 0.3)


def _random_trajectory(rng) -> JointTrajectory:
    six = ['left_dihedral', 'right_dihedral', 'left_inner_twist', 'right_inner_twist',
           'left_outer_twist', 'right_outer_twist']
    pool = [NAMES3, six, NAMES3[:2], ['dihedral', 'dihedral', 'outer_twist'], ['x', 'y', 'z'],
            [], list(reversed(NAMES3)), six[:5]]
    names = list(pool[rng.integers(len(pool))])
    msg = JointTrajectory(joint_names=names)
    if rng.random() < 0.3:
        msg.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
    elif rng.random() < 0.3:
        msg.header.stamp.nanosec = int(rng.integers(0, 10**9))
    n = int(rng.choice([0, 1, 2, 3, 5, 20]))
    t = 0
    for _ in range(n):
        width = len(names) if rng.random() < 0.8 else int(rng.integers(0, 8))
        sym = rng.random() < 0.5
        if sym and len(names) == 6:
            base = [_value(rng) for _ in range(3)]
            pos = [base[0], base[0], base[1], base[1], base[2], base[2]][:width]
        else:
            pos = [_value(rng) for _ in range(width)]
        vel = [] if rng.random() < 0.5 else [_value(rng) for _ in range(width)]
        acc = [] if rng.random() < 0.5 else [_value(rng) for _ in range(width)]
        t += int(rng.integers(-10**7, 2 * 10**8))
        t = max(t, 0)
        sec = t // 10**9 if rng.random() < 0.95 else int(rng.integers(0, 2**31 - 1))
        msg.points.append(JointTrajectoryPoint(
            positions=pos, velocities=vel, accelerations=acc,
            time_from_start=Duration(sec=int(sec), nanosec=int(t % 10**9))))
    return msg


def _random_kinematics(rng) -> WingKinematics:
    genes = DESIGN_LOWER + rng.random(8) * (DESIGN_UPPER - DESIGN_LOWER)
    for j in range(8):
        if rng.random() < 0.15:
            genes[j] = _value(rng)
    return convert.genes_to_kinematics(genes)


def _random_goal(rng) -> EvaluateKinematics.Goal:
    n = int(rng.choice([0, 1, 2, 3]))
    goal = EvaluateKinematics.Goal(individuals=[_random_kinematics(rng) for _ in range(n)])
    p = goal.protocol
    p.duration, p.window, p.dt = 0.1, 0.05, 1e-3
    if rng.random() < 0.5:
        field = ['duration', 'window', 'dt', 'initial_speed', 'altitude_band'][rng.integers(5)]
        setattr(p, field, _value(rng))
    return goal


def _wait_all(futures, timeout_s: float) -> None:
    assert wait_until(lambda: all(f.done() for f in futures), timeout_s), \
        f'{sum(not f.done() for f in futures)} of {len(futures)} not answered'


@pytest.mark.slow
def test_fuzz_every_input_node_survives_and_never_publishes_non_finite(harness, tmp_path):
    """>= 1000 malformed or random messages to each input while the node flies fast."""
    proc = start_sim(tmp_path, '/fuzz', 'mode:=fast', 'max_command_age_s:=100.0')
    rng = np.random.default_rng(2024)
    n = 1000
    try:
        fz = Instance(harness, '/fuzz')
        fz.wait_ready()
        for _ in range(0, n, 50):  # topics, in bursts so that the node's queues keep up
            for _ in range(50):
                fz.cmd.publish(_random_trajectory(rng))
            for _ in range(50):
                fz.kin.publish(_random_kinematics(rng))
            time.sleep(0.05)
        speeds = [_value(rng) if rng.random() < 0.7 else float(rng.choice([5.0, 11.0, 25.0]))
                  for _ in range(n)]
        for i in range(0, n, 100):
            futures = [fz.reset_client.call_async(ResetSimulation.Request(initial_speed=v))
                       for v in speeds[i:i + 100]]
            futures += [fz.pause_client.call_async(SetBool.Request(data=bool(rng.random() < .5)))
                        for _ in range(100)]
            futures += [fz.step_client.call_async(StepSimulation.Request(
                steps=int(rng.choice([0, 1, 3, 2**32 - 1])))) for _ in range(100)]
            _wait_all(futures, 60)
        for _ in range(0, n, 50):
            goals = [_random_goal(rng) for _ in range(50)]
            sent = harness.run(lambda gs=goals: [fz.action.send_goal_async(g) for g in gs])
            _wait_all(sent, 60)
            results = harness.run(lambda fs=sent: [f.result().get_result_async() for f in fs
                                                   if f.result().accepted])
            _wait_all(results, 60)
            for r in results:
                assert all(all_floats_finite(m) for m in r.result().result.results)
        assert proc.running(), proc.log_text()[-3000:]
        fz.call(fz.pause_client, SetBool.Request(data=False))
        fz.states.clear()
        res = fz.reset()
        assert res.success, res.message
        state = fz.wait_state_at(0.0)
        assert state.status == FlightState.STATUS_OK and state.vx == pytest.approx(11.0)
        assert wait_until(lambda: fz.latest_time() > 0.05, 30)  # flying again
        assert all(c > 0 for c in fz.counts.values()), fz.counts
        assert not harness.non_finite, harness.non_finite[:3]
    finally:
        proc.stop()


def test_disturb_service_applies_a_gust_and_refuses_bad_values(lock):
    """The real node's ``disturb``: a headwind step adds to vx, a kick to the pitch rate, at
    once; a value that is not finite or outside its range is refused naming the field and the
    range, and the state is left untouched."""
    client = lock.harness.node.create_client(Disturb, '/lock/disturb',
                                             qos_profile=QoSProfile(depth=1000))
    assert client.wait_for_service(timeout_sec=30)
    assert lock.call(lock.pause_client, SetBool.Request(data=True), tries=3).success
    try:
        assert lock.reset().success
        assert lock.call(client, Disturb.Request(), tries=10).success  # all zero: a no-op
        assert lock.call(lock.step_client, StepSimulation.Request(steps=10)).success
        before = lock.wait_state_at(0.05)
        res = lock.call(client, Disturb.Request(headwind_mps=2.0, pitch_rate_kick_radps=0.5))
        assert res.success, res.message
        assert res.sim_time == pytest.approx(0.05)

        def disturbed() -> list[FlightState]:  # the state republished at 0.05 s after the gust
            return [m for m in lock.states_at(0.05) if m.vx != before.vx]
        assert wait_until(lambda: bool(disturbed()), 30), 'no state changed by the gust'
        after = disturbed()[0]
        assert after.vx == pytest.approx(before.vx + 2.0)
        assert after.pitch_rate == pytest.approx(before.pitch_rate + 0.5)
        assert after.vz == before.vz and after.z == before.z
        for request, field, allowed in (
                (Disturb.Request(headwind_mps=math.nan), 'headwind_mps', '[-10, 10]'),
                (Disturb.Request(updraft_mps=7.5), 'updraft_mps', '[-5, 5]'),
                (Disturb.Request(pitch_rate_kick_radps=-math.inf), 'pitch_rate_kick_radps',
                 '[-3, 3]')):
            lock.states.clear()
            res = lock.call(client, request)
            assert not res.success
            assert field in res.message and allowed in res.message, res.message
        assert lock.call(lock.step_client, StepSimulation.Request(steps=2)).success
        state = lock.wait_state_at(0.06)
        assert all_floats_finite(state) and state.status == 0
        assert state.vx == pytest.approx(after.vx, abs=0.2)  # nothing else was applied
    finally:
        lock.call(lock.pause_client, SetBool.Request(data=False))
        lock.harness.node.destroy_client(client)
