"""The ``controller`` node: desired speed -> gait model -> zero-dihedral switching -> joint stream.

Interfaces (names relative to the node namespace unless absolute):

* sub ``/desired_speed`` (std_msgs/Float64, m/s): outside the model's domain -> clamped with a
  warning stating the domain; NaN, inf, negative -> rejected with a throttled warning (the
  current kinematics is kept). The speed in force received again changes nothing (a publisher
  repeating it, as ``ros2 topic pub -r`` does, neither hurries a ramp or stage nor resets the
  closed loop).
* sub ``/clock`` (rosgraph_msgs/Clock): latest simulation time (also run with use_sim_time).
* sub ``flight_state`` (flap_msgs/FlightState) or ``odom`` (nav_msgs/Odometry): measured speed
  for ``closed_loop``; with ``closed_loop_mode: phugoid`` the FlightState (altitude, pitch,
  velocities, pitch rate) feeds the wingbeat loop (``core/phugoid_flight.PhugoidRunner``), and
  a far desired speed is reached through its stages (``phugoid_stage_*``), each ended by the
  measured speed.
* pub ``joint_command`` (trajectory_msgs/JointTrajectory): dense samples over ``horizon_s``
  from the latest simulation time, re-sent every ``publish_period_s`` (wall clock, so a lockstep
  simulator waiting for coverage is always fed) and whenever coverage runs low. In ``phugoid``
  mode only a state read starts a chunk (coverage running low, a loop decision, a command;
  the timer re-sends the last chunk unchanged), so a lockstep flight is the same whatever the
  load: what is streamed depends on the states read, not on when they were read. The state of
  a pause (the sim publishes its time's state again) is answered with the last chunk again:
  every state up to the pause has been read (``flap fly`` waits for that at the end).
* pub ``active_kinematics`` (flap_msgs/WingKinematics, TRANSIENT_LOCAL): the gait being flown,
  published when a switch completes (provenance for bags).
* pub ``model_speed`` (std_msgs/Float64, TRANSIENT_LOCAL): the speed fed to the gait model.
"""

from __future__ import annotations

import math
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from flap_controller.convert import (
    chunk_to_trajectory,
    genes_to_msg,
    seconds_to_time,
    time_to_seconds,
)
from flap_controller.core.closed_loop import SpeedPI, WingbeatAverager
from flap_controller.core.config import ControllerConfig
from flap_controller.core.gait_model_file import load_gait_model
from flap_controller.core.phugoid import EnergyShare, InputBounds, Tolerances
from flap_controller.core.phugoid_flight import DesignCache, PhugoidRunner, Stages
from flap_controller.core.speed_plan import SpeedLoop, SpeedPlan
from flap_controller.core.streaming import (
    StreamPolicy,
    chunk_end_s,
    command_time_s,
    plan_chunk,
)
from flap_controller.core.switching import KinematicsSwitcher, SwitchState
from flap_controller.node_params import declare_config
from flap_msgs.msg import FlightState, WingKinematics
from flap_sim.ros_util import run_node

#: ``active_kinematics`` and ``model_speed``: a late-joining subscriber gets the last
#: ``LATCHED_DEPTH`` reports, not only the last one. A recorder that matches the controller's
#: writers late (discovery under load can take longer than a lockstep flight's first seconds,
#: 35x real time) otherwise loses the gait reports and answers published before: seen once in a
#: CI run, a bag holding the final 11 m/s answer of a 15 -> 11 m/s flight and not the 15.
LATCHED_DEPTH = 100
LATCHED = QoSProfile(depth=LATCHED_DEPTH, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


class ControllerNode(Node):
    """Thin ROS shell around ``KinematicsSwitcher``, ``plan_chunk`` and ``SpeedPlan``."""

    def __init__(self) -> None:
        super().__init__('controller')
        self.config: ControllerConfig = declare_config(self, ControllerConfig)
        cfg = self.config
        if not cfg.model_path:
            raise ValueError('model_path must name a model.yaml (flap analyze output)')
        self.model = load_gait_model(cfg.model_path)
        lo, hi = self.model.speed_domain_mps
        v0, _ = self.model.clamp_speed(cfg.initial_speed_mps)
        self._t_sim: float | None = None
        self.switcher = KinematicsSwitcher(self.model.kinematics(v0), cfg.zero_threshold_rad,
                                           cfg.min_hold_s)
        self.policy = StreamPolicy(cfg.refill_lead_s)
        self.averager = WingbeatAverager()  # measured speed (closed_loop)
        self.phugoid: PhugoidRunner | None = None
        self.stages = Stages(cfg.phugoid_stage_mps, cfg.phugoid_stage_tolerance,
                             cfg.phugoid_stage_max_s)
        if cfg.closed_loop and cfg.closed_loop_mode == 'phugoid':
            self.phugoid = PhugoidRunner(DesignCache(
                Tolerances(input_rad=cfg.phugoid_input_tolerance_rad), cfg.horizon_s,
                cfg.command_lead_s),
                InputBounds(cfg.phugoid_max_amplitude_rad, cfg.phugoid_max_twist_rad),
                EnergyShare(cfg.phugoid_energy_share, cfg.phugoid_energy_speed_mps))
            self.phugoid.new_desired(v0)
        loop = SpeedLoop(SpeedPI(cfg.kp, cfg.ki, cfg.max_correction_mps, (lo, hi)),
                         self.averager, cfg.closed_loop_wingbeats,
                         cfg.closed_loop_deadband_mps) if (
            cfg.closed_loop and self.phugoid is None) else None
        # staged (phugoid): the loop's runner ends each stage, never the plan's dwell
        self.staged = self.phugoid is not None and self.stages.step_mps > 0.0
        self.plan = (SpeedPlan(v0, self.model.edge_toward, self.stages.step_mps, math.inf)
                     if self.staged else SpeedPlan(v0, self.model.edge_toward,
                                                   cfg.ramp_step_mps, cfg.ramp_dwell_s, loop))
        self._last_warn: dict[str, float] = {}
        self.rejected = 0

        self.traj_pub = self.create_publisher(JointTrajectory, 'joint_command', 10)
        self.active_pub = self.create_publisher(WingKinematics, 'active_kinematics', LATCHED)
        self.speed_pub = self.create_publisher(Float64, 'model_speed', LATCHED)
        self.create_subscription(Float64, '/desired_speed', self._on_desired, 10)
        self.create_subscription(ClockMsg, '/clock', self._on_clock, 10)
        # chunks only where a state is read (a refill, a decision, a command), so what is
        # streamed is a function of the states read, never of the wall clock
        self._state_driven = self.phugoid is not None or cfg.stream_from_states
        # the PI's speed from the states; a state-driven stream's time from them (every state
        # of a lockstep flight read: the sim is never more than a horizon, 100 states, ahead)
        self._pi_states = loop is not None and cfg.speed_source == 'flight_state'
        if self._state_driven or self._pi_states:
            self.create_subscription(FlightState, 'flight_state', self._on_flight_state,
                                     200 if self._state_driven else 50)
        if loop is not None and cfg.speed_source == 'odom':
            self.create_subscription(Odometry, 'odom', self._on_odom, 50)
        self._dirty = False
        self._last_chunk: JointTrajectory | None = None
        self._in_state = False  # handling a state: chunks asked for are sent at its end
        self._chunk_due = False
        self._sent_until_s = -math.inf  # the end of the last chunk published
        self._clock_t: float | None = None  # latest /clock
        self._last_state_wall = -math.inf  # when the last state's callback ended
        # desired speeds held until the state of the latest /clock when they came is read
        self._pending: list[tuple[float, float]] = []
        self._started_wall = time.monotonic()
        self._use_sim_time = bool(self.get_parameter('use_sim_time').value)
        self._last_publish_wall = -math.inf
        self._last_publish_t = -math.inf
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(min(cfg.publish_period_s, 0.01), self._on_timer, clock=steady)
        self.active_pub.publish(self._gait_report(self.switcher.target_genes, 0.0))
        self.speed_pub.publish(Float64(data=float(v0)))
        self.get_logger().info(
            f'controller: model {cfg.model_path}, domain [{lo:g}, {hi:g}] m/s, initial '
            f'{v0:g} m/s, closed_loop={cfg.closed_loop}, horizon {cfg.horizon_s:g} s, '
            f'dt {cfg.sample_dt_s:g} s')
        self._publish_chunk()

    # ------------------------------------------------------------------- time
    def sim_time(self) -> float:
        """Latest simulation time seen (node clock before the first /clock message)."""
        if self._t_sim is not None:
            return self._t_sim
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_clock(self, msg: ClockMsg) -> None:
        t = time_to_seconds(msg.clock)
        self._clock_t = t
        if self._state_driven:  # the stream's own time base: the states it has read
            self._on_time(t, advance=self._t_sim is not None and t < self._t_sim - 1e-6)
            return
        self._on_time(t)

    def _on_time(self, t: float, advance: bool = True) -> None:
        """Take ``t`` as the latest simulation time (a reset when it goes back); refill.

        With a state-driven stream only the ``flight_state`` samples advance it (``/clock``
        still signals a reset), so the streamed horizon never runs ahead of the last state
        read, and a phugoid decision reaches the wingbeat its design assumed."""
        if not advance:
            return
        if self._t_sim is not None and t < self._t_sim - 1e-6:
            self._restart(t)
        self._t_sim = t
        self._advance(t)
        if self.policy.needs_refill(self._t_sim):
            self._publish_chunk()

    def _restart(self, t: float) -> None:
        """Simulation time went back (reset): fly the target gait on a fresh timeline."""
        cfg = self.config
        self.get_logger().info(f'simulation time went back to {t:.3f} s (reset): restarting')
        self.switcher = KinematicsSwitcher(self.switcher.target_genes, cfg.zero_threshold_rad,
                                           cfg.min_hold_s)
        self.policy = StreamPolicy(cfg.refill_lead_s)
        self._sent_until_s = -math.inf
        self.plan.restart()
        if self.phugoid is not None:
            self.phugoid.reset()
            self.phugoid.new_desired(self.plan.model_speed_mps if self.staged
                                     else self.plan.desired_mps or self.plan.model_speed_mps)
        self._last_publish_t = -math.inf

    def _advance(self, t: float) -> None:
        """Move the switch state machine to ``t``; publish a completed switch's gait.

        Called on every /clock and timer tick, always before a chunk is published, so a
        chunk stamped at t or later is never sent before the gait report due by t."""
        for old, new in self.switcher.advance(t):
            self.get_logger().info(f'switch state {old.value} -> {new.value} at t={t:.3f} s')
        report = self.switcher.pending_report(t)
        if report is not None:
            self.active_pub.publish(self._gait_report(report, self.switcher.reported_since_s))

    def _gait_report(self, genes: np.ndarray, since_s: float) -> WingKinematics:
        """``active_kinematics``: the gait, stamped with the sim time it is flown from (the
        analysis places the gait change there, not at the recorder's receipt)."""
        msg = genes_to_msg(genes)
        msg.stamp = seconds_to_time(since_s)
        return msg

    def _on_timer(self) -> None:
        t = self.sim_time()
        self._advance(t)
        if self._state_driven:  # the plan's steps too are taken at the states read
            self._keep_alive()
            return
        self._plan_step(t)
        # re-send every period while simulation time moves (a paused or waiting simulator
        # gets a keep-alive each second instead of a flood of identical chunks)
        since = time.monotonic() - self._last_publish_wall
        due = since >= self.config.publish_period_s and t != self._last_publish_t
        if self._dirty or due or since >= 1.0 or self.policy.needs_refill(t):
            self._publish_chunk()

    def _keep_alive(self) -> None:
        """State-driven streaming's timer: the first chunk once the clock wait is over, then
        the last chunk again (unchanged: coverage never grows on the wall clock) after a
        second without a chunk or a state (a sim waiting for a lost chunk; a second spent in
        one callback, a loop's design, is not that)."""
        if self._last_chunk is None:
            self._publish_chunk()
            return
        if time.monotonic() - max(self._last_publish_wall, self._last_state_wall) >= 1.0:
            self._resend()

    def _resend(self) -> None:
        """The last chunk again, unchanged."""
        assert self._last_chunk is not None
        self._last_publish_wall = time.monotonic()
        self.traj_pub.publish(self._last_chunk)

    def _publish_chunk(self, wait_for_clock: bool = True) -> None:
        if wait_for_clock and self._t_sim is None and self._use_sim_time and (
                time.monotonic() - self._started_wall < self.config.clock_wait_s):
            return  # a running simulator publishes /clock soon; a lockstep one waits at t = 0
        if self._in_state:
            # one chunk per state read (a refill, a decision and a command can each ask for
            # one), sent once the state is handled; each chunk asked for covers the same span
            # and the decisions after it start past it, so the last is the one that counts. A
            # second chunk with the stamp of the first read as "the last chunk again", which
            # tells flap fly that every state up to a pause has been read
            self.policy.covered_until_s = chunk_end_s(self.sim_time(), self.config.sample_dt_s,
                                                      self.config.horizon_s)
            self._chunk_due = True
            return
        self._send_chunk()

    def _send_chunk(self) -> None:
        """Plan the chunk from the latest sim time and publish it (never a non-finite one)."""
        self._dirty = False
        self._last_publish_wall = time.monotonic()
        self._last_publish_t = self.sim_time()
        try:
            chunk = plan_chunk(self.switcher, self.sim_time(), self.config.sample_dt_s,
                               self.config.horizon_s, self.config.six_joints)
        except ValueError as err:  # never publish a non-finite command
            self._warn('nonfinite', f'trajectory not published: {err}')
            self.policy.covered_until_s = self._sent_until_s
            return
        # once a /clock was seen the stamp is absolute sim time even when the plan starts at 0;
        # a state-driven stream on sim time is absolute from the start: its first chunks, sent
        # before any state is read, plan from t = 0, and a lockstep sim that reads one after
        # it has started ("now" for a zero stamp) flew the gait again from there
        absolute = self._t_sim is not None or (self._state_driven and self._use_sim_time)
        self._last_chunk = chunk_to_trajectory(chunk, self.config.joint_names, absolute)
        self.traj_pub.publish(self._last_chunk)
        self.policy.sent(chunk)
        self._sent_until_s = self.policy.covered_until_s

    # -------------------------------------------------------------- commands
    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= self.config.warn_throttle_s:
            self._last_warn[key] = now
            self.get_logger().warning(text)

    def _on_desired(self, msg: Float64) -> None:
        v = float(msg.data)
        if not math.isfinite(v) or v < 0.0:
            self.rejected += 1
            self._warn('rejected', f'desired_speed {v!r} rejected (must be finite and >= 0 '
                       f'm/s); keeping {self.plan.model_speed_mps:g} m/s '
                       f'({self.rejected} rejected)')
            return
        clock = self._clock_t
        if self._pending or (self._state_driven and clock is not None and (
                self._t_sim is None or self._t_sim < clock - 1e-9)):
            # the sim publishes /clock before the state of that time, and the command may
            # come before that state is read: taken once it is (_on_flight_state), so that
            # it lands at the same point of the stream whichever came first
            self._pending.append((-math.inf if clock is None else clock, v))
            return
        self._take_desired(v)

    def _take_desired(self, v: float) -> None:
        clamped, was_clamped = self.model.clamp_speed(v)
        if was_clamped:
            domain = ' and '.join(f'[{p.speed_domain_mps[0]:g}, {p.speed_domain_mps[1]:g}]'
                                  for p in self.model.pieces)
            self._warn('clamped', f'desired_speed {v:g} m/s outside the model domain '
                       f'{domain} m/s: clamped to {clamped:g} m/s')
        if clamped == self.plan.desired_mps:
            return  # the speed in force, again (a periodic publisher): nothing changes
        target = self.plan.desire(clamped)
        if self.phugoid is not None:
            self.phugoid.new_desired(target if self.staged else clamped)
        self._command(target)

    def _command(self, speed_mps: float) -> None:
        if self._state_driven and self._last_chunk is None:
            # the stream starts first, whether the clock wait is over or not, so that the first
            # command lands at the same time whichever came first
            self._publish_chunk(wait_for_clock=False)
        # never change what was already sent
        t_cmd = command_time_s(self.sim_time(), self.policy.covered_until_s,
                               self.config.command_lead_s)
        result = self.switcher.command(self.model.kinematics(speed_mps), t_cmd)
        if result != 'unchanged':
            times = self.switcher.switch_times()
            when = f' (hold {times[0]:.3f} -> {times[1]:.3f} s)' if times else ''
            self.get_logger().info(f'speed {speed_mps:g} m/s: {result}{when}')
        self.speed_pub.publish(Float64(data=float(speed_mps)))
        if self._state_driven or time.monotonic() - self._last_publish_wall >= 0.005:
            self._publish_chunk()
        else:  # a burst of commands: the 10 ms timer sends the latest plan
            self._dirty = True

    # ----------------------------------------------------------- closed loop
    def _on_flight_state(self, msg: FlightState) -> None:
        if int(msg.status) != FlightState.STATUS_OK:
            return
        t = time_to_seconds(msg.header.stamp)
        if self._pi_states:
            self.averager.add(t, float(msg.vx))
        if not self._state_driven:
            return
        repeated = self._t_sim is not None and abs(t - self._t_sim) < 1e-9
        self._in_state = True
        try:
            self._on_time(t)
            self._plan_step(t)
            if self.phugoid is not None:
                self._phugoid_sample(t, msg)
            while self._pending and t >= self._pending[0][0] - 1e-9:
                self._take_desired(self._pending.pop(0)[1])
        finally:
            self._in_state = False
        if self._chunk_due:
            self._chunk_due = False
            self._send_chunk()
        if repeated and self._last_chunk is not None:
            # the sim says so when it pauses (the state of its time again): the last chunk
            # again tells a driver that every state up to the pause has been read
            self._resend()
        self._last_state_wall = time.monotonic()

    def _phugoid_sample(self, t: float, msg: FlightState) -> None:
        """The phugoid loop's share of a state: its decision, the next stage."""
        assert self.phugoid is not None
        state = np.array([msg.z, msg.pitch, msg.vx, msg.vz, msg.pitch_rate], dtype=np.float64)
        ramping = self.plan.goal_mps is not None and not self.staged  # (stages: loop on)
        if self.phugoid.on_sample(t, state, self.switcher, ramping,
                                  self.policy.covered_until_s):
            self._publish_chunk()  # at this state's time (state-driven streaming)
        if self.staged:
            mean = self.phugoid.beat_mean_mps  # next_stage starts the next stage's mean afresh
            target = self.phugoid.next_stage(t, self.plan, self.stages)
            if target is not None:
                self.get_logger().info(
                    f'stage done at t={t:.3f} s (wingbeat mean {mean:.3f} m/s): next '
                    f'{target:g} m/s toward {self.plan.desired_mps:g}')
                self._command(target)

    def _on_odom(self, msg: Odometry) -> None:
        self.averager.add(time_to_seconds(msg.header.stamp), float(msg.twist.twist.linear.x))

    def _plan_step(self, t: float) -> None:
        """Command what the speed plan asks for now: a ramp's next step or a correction."""
        flying = self.switcher.state_at(t) is SwitchState.FLYING
        step = self.plan.tick(t, self.switcher.segments[-1].t_start_s if flying else None,
                              float(self.switcher.active_genes(t)[1]) if flying else 0.0)
        if step is None:
            return
        if step.measured_mps is not None:
            self.get_logger().info(
                f'closed loop: measured {step.measured_mps:.3f} m/s, desired '
                f'{self.plan.desired_mps:g}, model speed {step.from_mps:.3f} -> '
                f'{step.speed_mps:.3f} m/s')
        self._command(step.speed_mps)


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``controller`` executable."""
    return run_node(ControllerNode, args, events=True)


if __name__ == '__main__':
    raise SystemExit(main())
