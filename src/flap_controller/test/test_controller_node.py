"""The controller node as a real process against an in-test fake simulator (real DDS)."""

import math
import random
import struct
import time

import numpy as np
import pytest

from flap_controller.core.gait_model import GaitModel, ParameterModel
from flap_controller.core.gait_model_file import save_gait_model
from flap_sim.orchestrator import NodeProcess, ros_environment, wait_until

pytestmark = pytest.mark.ros

DOMAIN = (8.0, 25.0)


def make_model(path):
    """A hand-made gait model: amplitude and period vary linearly with speed."""
    coef = {
        'dihedral_amplitude_rad': (0.7, -0.015), 'period_s': (0.2, 0.01),
        'inner_twist_offset_rad': (0.05,), 'inner_twist_amplitude_rad': (0.3,),
        'inner_twist_phase': (0.25,), 'outer_twist_offset_rad': (-0.05,),
        'outer_twist_amplitude_rad': (0.2,), 'outer_twist_phase': (0.6,)}
    units = {'period_s': 's', 'inner_twist_phase': '1', 'outer_twist_phase': '1'}
    model = GaitModel(DOMAIN, {n: ParameterModel(len(c) - 1, c, units.get(n, 'rad'))
                               for n, c in coef.items()})
    save_gait_model(model, path)
    return model


class FakeSim:
    """Publishes /clock (and flight_state), records joint_command; lockstep, fast or realtime."""

    def __init__(self, mode, vx_of_model_speed=None):
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64
        from trajectory_msgs.msg import JointTrajectory

        from flap_msgs.msg import FlightState, WingKinematics

        self.rclpy = rclpy
        self.Clock, self.FlightState, self.Float64 = Clock, FlightState, Float64
        rclpy.init()
        self.node = rclpy.create_node('fake_sim')
        self.mode = mode
        self.t = 0.0
        self.trajs = []
        self.active = []
        self.model_speed = []
        self.latest = None
        self.executed = []
        self.starved = 0
        self.vx_of = vx_of_model_speed
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.clock_pub = self.node.create_publisher(Clock, '/clock', 10)
        self.state_pub = self.node.create_publisher(FlightState, 'flight_state', 10)
        self.speed_pub = self.node.create_publisher(Float64, '/desired_speed', 10)
        self.node.create_subscription(JointTrajectory, 'joint_command', self._on_traj, 50)
        self.node.create_subscription(WingKinematics, 'active_kinematics',
                                      lambda m: self.active.append(m), latched)
        self.node.create_subscription(Float64, 'model_speed',
                                      lambda m: self.model_speed.append(m.data), latched)

    def _on_traj(self, msg):
        from flap_controller.convert import trajectory_arrays

        arrays = trajectory_arrays(msg)
        self.trajs.append(arrays)
        self.latest = arrays

    def spin(self, timeout=0.0):
        self.rclpy.spin_once(self.node, timeout_sec=timeout)

    def wait_for(self, pred, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.spin(0.01)
            if pred():
                return True
        return False

    def connected(self, state=False):
        """Whether the controller's subscriptions to what this sim publishes are matched: a
        /clock sent before it is lost, and a fast sim runs past the stream unseen."""
        pubs = [self.clock_pub, self.speed_pub] + ([self.state_pub] if state else [])
        return all(p.get_subscription_count() >= 1 for p in pubs)

    def covered(self):
        return -1.0 if self.latest is None else self.latest[1][-1]

    def step(self, dt=0.01):
        """Advance like the sim: lockstep only within coverage; record the executed command."""
        if self.mode == 'lockstep' and self.t + dt > self.covered() + 1e-9:
            return False
        if self.latest is not None and self.t + dt > self.covered() + 1e-9:
            self.starved += 1
        self.t += dt
        if self.latest is not None:
            _, times, q, _, _ = self.latest
            self.executed.append([self.t] + [float(np.interp(self.t, times, q[:, k]))
                                             for k in range(q.shape[1])])
        msg = self.publish_clock()
        if self.vx_of is not None and self.model_speed:
            fs = self.FlightState()
            fs.header.stamp = msg.clock
            fs.vx = float(self.vx_of(self.model_speed[-1]))
            self.state_pub.publish(fs)
        return True

    def publish_clock(self):
        sec = int(self.t)
        msg = self.Clock()
        msg.clock.sec, msg.clock.nanosec = sec, int(round((self.t - sec) * 1e9))
        self.clock_pub.publish(msg)
        return msg

    def run_until(self, t_end, wall_s, rate=None, on_step=None):
        deadline = time.monotonic() + wall_s
        t_wall0 = time.monotonic()
        while self.t < t_end and time.monotonic() < deadline:
            self.spin(0.0)
            if rate is not None and self.t > (time.monotonic() - t_wall0) * rate:
                time.sleep(0.001)
                continue
            if self.step() and on_step is not None:
                on_step(self.t)
            elif self.mode == 'lockstep':
                self.spin(0.002)
        return self.t >= t_end

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown()


@pytest.fixture
def controller(tmp_path):
    model_path = tmp_path / 'model.yaml'
    model = make_model(model_path)
    procs = []

    def start(*params):
        args = ['--ros-args', '-p', f'model_path:={model_path}', '-p', 'use_sim_time:=true',
                '-p', 'warn_throttle_s:=0.5']
        for p in params:
            args += ['-p', p]
        proc = NodeProcess('controller', args, env=ros_environment(),
                           log_path=tmp_path / f'controller{len(procs)}.log')
        proc.start()
        procs.append(proc)
        return proc, model

    yield start
    for p in procs:
        p.stop()


def assert_executed_continuous(sim, max_rate=40.0):
    ex = np.array(sim.executed)
    assert ex.shape[0] > 10
    assert np.all(np.isfinite(ex))
    jumps = np.abs(np.diff(ex[:, 1:], axis=0))
    dts = np.diff(ex[:, 0])[:, None]
    bad = np.nonzero(np.any(jumps > max_rate * dts + 1e-6, axis=1))[0]
    assert bad.size == 0, (f'jump {jumps.max()} at t={ex[bad[0], 0]:.4f} '
                           f'(starved steps {sim.starved})')


@pytest.mark.parametrize('mode', ['lockstep', 'fast'])
def test_streams_and_switches_in_sim_time(controller, mode):
    # fast mode: the sim runs ahead of real time, so the default 0.25 s refill lead is 50 ms of
    # wall time at 5x, a scheduling hiccup from starving; this test checks streaming and
    # switching, not that margin, so it gives the stream 1.5 s (300 ms of wall time; with the
    # 0.75 s of `flap fly`'s flights, 150 ms, a loaded CI host once starved it for 11 steps)
    fast = ('horizon_s:=2.0', 'refill_lead_s:=1.5') if mode == 'fast' else ()
    proc, model = controller(*fast)
    sim = FakeSim(mode)
    try:
        assert sim.wait_for(lambda: sim.latest is not None and sim.active, 20.0), \
            proc.log_text()
        np.testing.assert_allclose(
            [sim.active[-1].period], [model.kinematics(11.0)[1]], atol=1e-12)
        assert sim.wait_for(sim.connected, 10.0)
        sent = {}

        def on_step(t):
            if t >= 1.0 and not sent:
                sent['t'] = t
                sim.speed_pub.publish(sim.Float64(data=20.0))

        rate = None if mode == 'lockstep' else 5.0
        # the gait report is published once the controller's clock reaches the switch, which
        # fast mode places after the 2 s horizon already streamed (3.2 s when the command is
        # read at 1.0 s): the fake sim runs to 6 s there, so a controller a few hundred ms of
        # wall time late in reading the command (a loaded CI host) still switches in the run
        t_end = 4.0 if mode == 'lockstep' else 6.0
        assert sim.run_until(t_end, 40.0, rate=rate, on_step=on_step), \
            f'sim time starved at {sim.t}'
        sim.wait_for(lambda: len(sim.active) >= 2, 2.0)
        assert sim.active[-1].period == pytest.approx(model.kinematics(20.0)[1])
        assert_executed_continuous(sim)
        if mode == 'fast':
            assert sim.starved == 0
        # every published trajectory: dense, finite, starting at (or before) sim time
        for t0, times, q, qd, qdd in sim.trajs:
            assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd))
            assert np.all(np.isfinite(qdd))
            assert np.allclose(np.diff(times), 0.005, atol=1e-6)
            assert times[-1] - t0 >= 0.5 - 1e-6 or mode == 'fast'
    finally:
        sim.close()


def test_fuzz_desired_speed_1000_messages(controller):
    proc, model = controller()
    sim = FakeSim('lockstep')  # the clock advances only within coverage (as lockstep)
    try:
        assert sim.wait_for(sim.connected, 20.0)
        assert sim.wait_for(lambda: sim.latest is not None, 20.0)
        rng = random.Random(1234)
        specials = [math.nan, math.inf, -math.inf, -1.0, -1e300, 0.0, 1e300, 5e-324, -0.0,
                    7.99, 25.01, 1e6, 3.0]
        raw_pub = sim.speed_pub
        raw_sent = 0
        for _i in range(1000):
            r = rng.random()
            if r < 0.3:
                value = rng.choice(specials)
            elif r < 0.6:
                value = rng.uniform(-50.0, 80.0)
            elif r < 0.7:
                value = struct.unpack('<d', rng.randbytes(8))[0]  # any bit pattern
            else:
                value = rng.uniform(*DOMAIN)
            if r > 0.95:  # malformed CDR: CDR header + random bytes of random length
                try:
                    raw_pub.publish(b'\x00\x01\x00\x00' + rng.randbytes(rng.randint(0, 20)))
                    raw_sent += 1
                except Exception:  # the middleware may refuse some byte strings
                    pass
            else:
                raw_pub.publish(sim.Float64(data=value))
            sim.step(0.002)
            sim.spin(0.0)
        raw_pub.publish(sim.Float64(data=12.5))
        assert sim.run_until(sim.t + 3.0, 30.0)
        assert proc.running(), proc.log_text()
        assert sim.wait_for(lambda: sim.model_speed and sim.model_speed[-1] == 12.5, 5.0)
        for _, times, q, qd, qdd in sim.trajs:
            assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(
                np.isfinite(qdd)) and np.all(np.isfinite(times))
        for m in sim.active:
            assert all(math.isfinite(getattr(m, f)) for f in (
                'dihedral_amplitude', 'period', 'inner_twist_offset', 'outer_twist_phase'))
        assert all(DOMAIN[0] <= v <= DOMAIN[1] for v in sim.model_speed)
        assert_executed_continuous(sim)
        log = proc.log_text()
        assert raw_sent > 10
        assert 'rejected' in log and 'outside the model domain [8, 25]' in log
    finally:
        sim.close()


def test_closed_loop_removes_a_steady_offset(controller):
    proc, model = controller('closed_loop:=true', 'kp:=0.5', 'ki:=0.5',
                             'closed_loop_wingbeats:=2', 'closed_loop_deadband_mps:=0.05',
                             'initial_speed_mps:=12.0')
    sim = FakeSim('lockstep', vx_of_model_speed=lambda v: v - 1.5)
    try:
        assert sim.wait_for(lambda: sim.latest is not None and sim.model_speed, 20.0)
        assert sim.wait_for(lambda: sim.connected(state=True), 10.0)
        sim.speed_pub.publish(sim.Float64(data=12.0))
        assert sim.run_until(25.0, 60.0), f'starved at {sim.t}'
        sim.wait_for(lambda: False, 0.3)
        assert sim.model_speed[-1] == pytest.approx(13.5, abs=0.15), sim.model_speed
        assert max(sim.model_speed) <= 12.0 + 5.0 + 1e-9  # bounded correction
        assert_executed_continuous(sim)
    finally:
        sim.close()


def test_bad_model_path_exits_2(tmp_path):
    from pathlib import Path

    params = Path(__file__).resolve().parents[1] / 'config' / 'controller.yaml'
    proc = NodeProcess('controller', ['--ros-args', '--params-file', str(params), '-p',
                                      f'model_path:={tmp_path}/none.yaml'],
                       env=ros_environment(), log_path=tmp_path / 'c.log')
    with proc:
        assert proc.process.wait(timeout=20) == 2
    assert 'cannot read gait model' in proc.log_text()


def test_bad_parameter_names_field_and_range(tmp_path):
    make_model(tmp_path / 'model.yaml')
    proc = NodeProcess('controller', ['--ros-args', '-p', f'model_path:={tmp_path}/model.yaml',
                                      '-p', 'zero_threshold_deg:=45.0'],
                       env=ros_environment(), log_path=tmp_path / 'c.log')
    with proc:
        assert proc.process.wait(timeout=20) == 2
    assert 'zero_threshold_deg=45.0 outside the allowed range [0.0, 10.0]' in proc.log_text()


def test_parameter_of_the_wrong_type_exits_2_naming_it(tmp_path):
    make_model(tmp_path / 'model.yaml')
    proc = NodeProcess('controller', ['--ros-args', '-p', f'model_path:={tmp_path}/model.yaml',
                                      '-p', 'closed_loop_wingbeats:=2.5'],
                       env=ros_environment(), log_path=tmp_path / 'c.log')
    with proc:
        assert proc.process.wait(timeout=20) == 2
    assert 'parameter closed_loop_wingbeats:' in proc.log_text(), proc.log_text()


def test_unknown_parameter_in_a_params_file_is_named_in_a_warning(tmp_path):
    make_model(tmp_path / 'model.yaml')
    params = tmp_path / 'params.yaml'
    params.write_text('controller:\n  ros__parameters:\n    zero_treshold_deg: 1.0\n')
    proc = NodeProcess('controller', ['--ros-args', '--params-file', str(params), '-p',
                                      f'model_path:={tmp_path}/model.yaml'],
                       env=ros_environment(), log_path=tmp_path / 'c.log')
    with proc:
        assert wait_until(lambda: 'controller: model' in proc.log_text()
                          or not proc.running(), 20), proc.log_text()
        assert proc.running(), proc.log_text()
    text = proc.log_text()
    assert 'unknown parameter(s) ignored: zero_treshold_deg (known: model_path,' in text, text


def test_simulator_reset_restarts_the_timeline(controller):
    proc, model = controller()
    sim = FakeSim('lockstep')
    try:
        assert sim.wait_for(lambda: sim.latest is not None, 20.0), proc.log_text()
        assert sim.wait_for(sim.connected, 10.0)
        assert sim.run_until(2.0, 30.0)
        sim.t, sim.latest, sim.executed = 0.0, None, []  # reset: time back to 0
        sim.publish_clock()  # the controller sees the time jump back
        assert sim.wait_for(lambda: sim.latest is not None and sim.latest[0] < 0.1, 10.0), \
            proc.log_text()
        assert sim.wait_for(sim.connected, 10.0)
        sim.speed_pub.publish(sim.Float64(data=20.0))
        assert sim.run_until(1.6, 30.0), f'starved at {sim.t}'
        assert sim.active[-1].period == pytest.approx(model.kinematics(20.0)[1])
        assert_executed_continuous(sim)
        assert 'reset' in proc.log_text()
    finally:
        sim.close()


def test_chunk_at_time_zero_keeps_its_meaning_on_a_running_sim():
    """Stamp 0 means "now": once a clock was seen, a plan starting at t = 0 is stamped 1 ns."""
    from flap_controller.convert import chunk_to_trajectory, trajectory_arrays
    from flap_controller.core.streaming import TrajectoryChunk

    rel = np.arange(3) * 0.005
    chunk = TrajectoryChunk(0.0, rel, np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)))
    names = ('dihedral', 'inner_twist', 'outer_twist')
    before_clock = chunk_to_trajectory(chunk, names, absolute=False)
    assert (before_clock.header.stamp.sec, before_clock.header.stamp.nanosec) == (0, 0)
    running = chunk_to_trajectory(chunk, names)
    assert (running.header.stamp.sec, running.header.stamp.nanosec) == (0, 1)
    t0, times, *_ = trajectory_arrays(running)
    assert np.allclose(times, rel, atol=1e-8)  # the knots stay at t = 0, 5, 10 ms
    # to the nanosecond after the first: a knot 1 ns late interpolates differently
    ns = [running.header.stamp.nanosec + p.time_from_start.sec * 10**9
          + p.time_from_start.nanosec for p in running.points]
    assert ns == [1, 5_000_000, 10_000_000], ns
    later = chunk_to_trajectory(TrajectoryChunk(2.5, rel, *(np.zeros((3, 3)),) * 3), names)
    assert (later.header.stamp.sec, later.header.stamp.nanosec) == (2, 500_000_000)


def test_the_desired_speed_repeated_neither_hurries_a_ramp_nor_restarts_it(controller):
    """A publisher that repeats its speed (``ros2 topic pub -r``): each message used to start the
    ramp again from the model speed, so every repeat skipped the dwell of a step."""
    proc, model = controller('ramp_step_mps:=1.0', 'ramp_dwell_s:=0.5',
                             'initial_speed_mps:=11.0')
    sim = FakeSim('lockstep')
    changes = []
    sim.node.create_subscription(sim.Float64, 'model_speed',
                                 lambda m: changes.append((sim.t, m.data)), 10)
    try:
        assert sim.wait_for(lambda: sim.latest is not None and sim.model_speed, 20.0)
        assert sim.wait_for(sim.connected, 10.0)
        sim.speed_pub.publish(sim.Float64(data=14.0))

        def repeat(t):
            if round(t / 0.01) % 5 == 0:  # every 0.05 s of sim time
                sim.speed_pub.publish(sim.Float64(data=14.0))

        assert sim.run_until(8.0, 60.0, on_step=repeat), f'starved at {sim.t}'
        sim.wait_for(lambda: False, 0.3)
        seen = [(t, v) for t, v in changes if v != 11.0]  # (the start's 11 m/s may arrive)
        steps = [(t, v) for i, (t, v) in enumerate(seen) if i == 0 or v != seen[i - 1][1]]
        assert [v for _, v in steps] == [12.0, 13.0, 14.0], changes
        gaps = np.diff([t for t, _ in steps])
        assert np.all(gaps >= 0.5), steps  # each step flew its dwell (and its switch)
    finally:
        sim.close()


def test_ramp_reaches_a_far_speed_in_steps(controller):
    proc, model = controller('ramp_step_mps:=1.0', 'ramp_dwell_s:=0.5',
                             'initial_speed_mps:=11.0')
    sim = FakeSim('lockstep')
    try:
        assert sim.wait_for(lambda: sim.latest is not None and sim.model_speed, 20.0)
        assert sim.wait_for(sim.connected, 10.0)
        sim.speed_pub.publish(sim.Float64(data=14.0))
        assert sim.run_until(8.0, 60.0), f'starved at {sim.t}'
        sim.wait_for(lambda: False, 0.3)
        steps = [v for i, v in enumerate(sim.model_speed) if i == 0 or v != sim.model_speed[i - 1]]
        assert steps == [11.0, 12.0, 13.0, 14.0], sim.model_speed
        assert len({round(float(m.period), 6) for m in sim.active}) == 4  # four gaits flown
        assert_executed_continuous(sim)
    finally:
        sim.close()


def test_a_late_subscriber_gets_every_answer_and_gait_report_not_only_the_last(controller):
    # a recorder that matches the controller late (discovery under load) still records them
    from rclpy.qos import DurabilityPolicy, QoSProfile

    from flap_msgs.msg import WingKinematics

    proc, _ = controller()
    sim = FakeSim('lockstep')
    try:
        assert sim.wait_for(sim.connected, 20.0)
        assert sim.wait_for(lambda: sim.model_speed, 20.0)
        for v in (12.0, 13.0, 14.0):
            sim.speed_pub.publish(sim.Float64(data=v))
            assert sim.wait_for(lambda v=v: sim.model_speed[-1] == v, 10.0), sim.model_speed
        late, reports = [], []
        qos = QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        sim.node.create_subscription(sim.Float64, 'model_speed', lambda m: late.append(m.data),
                                     qos)
        sim.node.create_subscription(WingKinematics, 'active_kinematics', reports.append, qos)
        assert sim.wait_for(lambda: len(late) >= 4 and reports, 10.0), (late, reports)
        assert late == [11.0, 12.0, 13.0, 14.0]
        assert proc.running()
    finally:
        sim.close()


def test_the_controller_spins_on_the_events_executor(controller):
    """The controller handles every /clock and /flight_state message of a flight: it spins on
    rclpy's EventsExecutor (flap_sim.ros_util; FLAP_EXECUTOR=single is the recorder test's)."""
    proc, _ = controller()
    assert wait_until(lambda: 'spinning on ' in proc.log_text(), 30.0), proc.log_text()
    assert 'spinning on EventsExecutor\n' in proc.log_text()


def _hold_after_command(controller, desired_first):
    """Where the phugoid-mode controller's switch to 15 m/s starts when the desired speed comes
    at the sim's pause at T, before or after the state of T (T: a state where the controller
    refills its stream)."""
    proc, _ = controller('closed_loop:=true', 'closed_loop_mode:=phugoid',
                         'phugoid_stage_mps:=0.0')
    sim = FakeSim('lockstep')
    try:
        assert sim.wait_for(lambda: sim.latest is not None, 20.0), proc.log_text()
        assert sim.wait_for(lambda: sim.connected(state=True), 10.0)

        def state(t):
            clock = sim.publish_clock()
            fs = sim.FlightState()
            fs.header.stamp = clock.clock
            fs.z, fs.vx = 0.0, 11.0
            sim.state_pub.publish(fs)

        while True:  # states every 10 ms, within coverage, until a refill is due at T >= 1 s
            t = round(sim.t + 0.01, 6)
            assert sim.wait_for(lambda t=t: t <= sim.covered() + 1e-9, 10.0), proc.log_text()
            if t >= 1.0 and t >= sim.covered() - 0.25:
                break
            sim.t = t
            state(t)
        sim.wait_for(lambda: False, 0.3)  # every state read
        sim.t = t
        if desired_first:  # the sim publishes /clock before the state of its time
            sim.publish_clock()
            sim.speed_pub.publish(sim.Float64(data=15.0))
            sim.wait_for(lambda: False, 0.3)  # read, before the state
            state(t)
        else:
            state(t)
            sim.wait_for(lambda: False, 0.3)
            sim.speed_pub.publish(sim.Float64(data=15.0))
        assert sim.wait_for(lambda: 15.0 in sim.model_speed, 10.0), proc.log_text()
        line = next(x for x in proc.log_text().splitlines() if 'speed 15 m/s: scheduled' in x)
        return t, float(line.split('(hold ')[1].split(' ->')[0])
    finally:
        sim.close()
        proc.stop()


def test_a_desired_speed_before_the_state_of_its_time_lands_where_it_would_after(controller):
    """Phugoid mode: a desired speed read before the state of the latest /clock waits for that
    state, so it lands where it would have landed after it (``flap fly`` publishes it at the
    sim's pause, and which of the two the controller reads first is a race)."""
    t_a, after = _hold_after_command(controller, desired_first=False)
    t_b, before = _hold_after_command(controller, desired_first=True)
    assert t_a == t_b
    assert after >= t_a + 0.5  # after the chunk that the state of T started
    assert before == after


def test_a_stream_from_states_starts_its_chunks_at_states_only(controller):
    """``stream_from_states`` (which ``flap fly`` sets, open loop too): the first chunk, sent
    before any state, means absolute t = 0 (stamp 1 ns: a zero stamp is "now", and a lockstep
    sim that read it after starting flew the gait again from there); a /clock ahead of the
    states read moves nothing; a chunk starts at the state where coverage runs low."""
    proc, _ = controller('stream_from_states:=true')
    sim = FakeSim('lockstep')
    try:
        assert sim.wait_for(lambda: sim.latest is not None, 20.0), proc.log_text()
        first = sim.trajs[0][0]
        assert 0.0 < first < 1e-6, first
        assert sim.wait_for(lambda: sim.connected(state=True), 10.0)
        sim.t = 0.2
        sim.publish_clock()
        sim.wait_for(lambda: False, 1.5)  # the timer's keep-alive re-sends the t = 0 chunk
        assert {tr[0] for tr in sim.trajs} == {first}, [tr[0] for tr in sim.trajs]
        for k in range(1, 31):  # states every 10 ms up to 0.3 s (covered to 0.5 s)
            sim.t = round(0.01 * k, 6)
            fs = sim.FlightState()
            fs.header.stamp = sim.publish_clock().clock
            fs.vx = 11.0
            sim.state_pub.publish(fs)
            sim.wait_for(lambda: False, 0.005)
        assert sim.wait_for(lambda: any(abs(tr[0] - 0.25) < 1e-9 for tr in sim.trajs), 10.0)
        sim.wait_for(lambda: False, 0.3)
        starts = sorted({round(tr[0], 9) for tr in sim.trajs} - {first})
        assert starts == [0.25], starts  # within refill_lead_s (0.25 s) of the end
    finally:
        sim.close()


def test_the_open_loop_controller_starts_without_the_simulator():
    """A ``flap fly`` flight starts a controller node in a fresh process: the open loop and the
    PI use no simulator, so the node's module imports neither it nor numba and scipy (a
    second of every flight's start, on a core its sim and recorder share; the phugoid mode
    imports them where it designs its loop, which test_phugoid.py flies)."""
    import subprocess
    import sys

    code = ('import sys, flap_controller.controller_node; '
            'print(sorted(m for m in ("numba", "scipy", "flap_sim.core.simulator") '
            'if m in sys.modules))')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.strip() == '[]', done.stdout
