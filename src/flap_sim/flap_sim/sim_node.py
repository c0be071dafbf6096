"""The ``sim`` node: flies the simulator in ROS time and evaluates gaits headless.

Interface (all names relative, so ``-r __ns:=/sim1`` isolates an instance; ``/clock`` is
global by convention: remap it, e.g. ``-r /clock:=/sim1/clock``, or set ``publish_clock``
false when several instances share a domain):

* publishes ``/clock`` (rosgraph_msgs/Clock), ``odom`` (nav_msgs/Odometry), ``joint_states``
  (sensor_msgs/JointState, six joints), ``flight_state`` (flap_msgs/FlightState), at rates in
  sim time; nothing at all when ``publish_state`` is false (pure evaluator: no background flight);
* subscribes ``joint_command`` (trajectory_msgs/JointTrajectory, see core/trajectory.py) and
  ``wing_kinematics`` (flap_msgs/WingKinematics: fly the analytic gait, evaluated at the sim time
  since the last reset, until the next joint_command);
* services ``reset`` (flap_msgs/ResetSimulation), ``pause`` (std_srvs/SetBool; the parameter
  ``pause_at_s`` makes the flight pause itself at a sim time), ``step``
  (flap_msgs/StepSimulation, only while paused, ignores lockstep coverage; at most
  ``MAX_STEP_SERVICE_STEPS`` steps a request, larger ones are refused naming ``steps``),
  ``disturb`` (flap_msgs/Disturb: a gust step or pitch-rate kick; see ``sim_services``);
* action ``evaluate`` (flap_msgs/EvaluateKinematics) via ``evaluate_batch`` in chunks.

Timing (``mode``): ``realtime`` paces sim time at ``real_time_factor`` x wall time; ``fast``
steps as fast as possible in chunks; ``lockstep`` steps only while the received commands cover
the next step (always, when flying wing_kinematics). A guard trip (diverging flight) publishes
FlightState INVALID with the reason; the node then stops advancing until ``reset``.
The node spins in a SingleThreadedExecutor: the flight timer, commands, services and parameters
never run at once (a timer tick lasts <= 50 ms of wall time and a step request a little more,
so a command waits at most that).
The evaluate action's batches run on a worker thread (the numba kernel releases the GIL) and are
awaited from a coroutine, so an evaluation never stops the flight or the services. (rclpy's
MultiThreadedExecutor is avoided on purpose: see ``flap_sim.ros_util``.)
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import Any

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory

from flap_msgs.action import EvaluateKinematics
from flap_msgs.msg import EvaluationResult as ResultMsg
from flap_msgs.msg import FlightState, WingKinematics
from flap_msgs.srv import Disturb, ResetSimulation, StepSimulation
from flap_sim import convert
from flap_sim.core.aircraft import load_aircraft
from flap_sim.core.evaluation import INVALID_BASE
from flap_sim.core.joint_command import TrajectoryError
from flap_sim.core.kinematics import joint_angles
from flap_sim.core.protocol import STATUS_INVALID, EvaluationProtocol, EvaluationResult
from flap_sim.core.simulator import Simulator, Snapshot
from flap_sim.core.trajectory import TrajectoryBuffer, covered_steps
from flap_sim.ros_util import in_worker, run_node
from flap_sim.sim_services import MAX_STEP_SERVICE_STEPS, SimParameters, SimServices

TICK_WALL_BUDGET_S = 0.05
STATE_DEPTH = 2000
#: At shutdown, how long the state publishers wait for their subscribers' acknowledgements, s.
ACK_WAIT_S = 5.0
SERVICE_QOS = QoSProfile(depth=100)
__all__ = ['MAX_STEP_SERVICE_STEPS', 'SimNode', 'main']


class SimNode(SimParameters, SimServices, Node):
    """Thin ROS shell around ``Simulator``, ``TrajectoryBuffer`` and ``evaluate_batch``
    (parameters and services: ``flap_sim.sim_services``)."""

    def __init__(self) -> None:
        super().__init__('sim')
        self.config = self._declare_parameters()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        cfg = self.config
        self.aircraft = load_aircraft(cfg.aircraft_file or None)
        self.sim = Simulator(self.aircraft, EvaluationProtocol(
            dt_s=cfg.dt_s, initial_speed_mps=cfg.initial_speed_mps))
        self.buffer = TrajectoryBuffer(self._limits(cfg), cfg.stop_time_s, cfg.splice_blend_s)
        self.genes: np.ndarray | None = None
        self.paused = False
        self.invalid_reported = False
        self._anchor()
        self.pub_clock = self.pub_odom = self.pub_joints = self.pub_state = None
        if cfg.publish_state:
            self.pub_clock = self.create_publisher(Clock, '/clock', 10)
            # deep histories: in fast and lockstep modes a state topic bursts at 30-40x real
            # time, and a reliable writer drops what a slower reader (a recorder) has not acked
            self.pub_odom = self.create_publisher(Odometry, 'odom', STATE_DEPTH)
            self.pub_joints = self.create_publisher(JointState, 'joint_states', STATE_DEPTH)
            self.pub_state = self.create_publisher(FlightState, 'flight_state', STATE_DEPTH)
        self.create_subscription(JointTrajectory, 'joint_command', self.joint_command_callback,
                                 100)
        self.create_subscription(WingKinematics, 'wing_kinematics',
                                 self.wing_kinematics_callback, 10)
        self.create_service(ResetSimulation, 'reset', self.reset_callback, qos_profile=SERVICE_QOS)
        self.create_service(SetBool, 'pause', self.pause_callback, qos_profile=SERVICE_QOS)
        self.create_service(StepSimulation, 'step', self.step_callback, qos_profile=SERVICE_QOS)
        self.create_service(Disturb, 'disturb', self.disturb_callback, qos_profile=SERVICE_QOS)
        self.eval_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix='evaluate')
        self.action_server = ActionServer(
            self, EvaluateKinematics, 'evaluate', self.execute_callback,
            goal_callback=self.goal_callback, cancel_callback=self.cancel_callback,
            goal_service_qos_profile=SERVICE_QOS,
            result_service_qos_profile=SERVICE_QOS, cancel_service_qos_profile=SERVICE_QOS)
        self.timer = None
        self._make_timer()
        self.publish(force=True)
        self.get_logger().info(
            f'sim ready: mode {cfg.mode}, dt {cfg.dt_s:g} s, publish_state {cfg.publish_state}')

    # --- timing -----------------------------------------------------------------------------

    def _make_timer(self) -> None:
        if self.timer is not None:
            self.destroy_timer(self.timer)
            self.timer = None
        if not self.config.publish_state:
            return
        period = 1.0 / self.config.update_rate_hz if self.config.mode == 'realtime' else 1e-3
        self.timer = self.create_timer(period, self.timer_callback)

    def _anchor(self) -> None:
        self.anchor_wall = time.perf_counter()
        self.anchor_sim = self.sim.t_s

    def timer_callback(self) -> None:
        """Advance the flight by as many steps as the timing mode allows now."""
        try:
            self._tick()
        except Exception:
            if self.context.ok():
                raise  # else: shutting down (SIGINT) while publishing

    def _tick(self) -> None:
        cfg = self.config
        if self.paused or self.sim.status == STATUS_INVALID:
            self._anchor()
            self._sleep()
            return
        if cfg.mode == 'realtime':
            target = self.anchor_sim + cfg.real_time_factor * (time.perf_counter()
                                                               - self.anchor_wall)
            n = math.floor((target - self.sim.t_s) / cfg.dt_s + 1e-9)
            if n > cfg.max_steps_per_update:
                self.get_logger().warn(
                    f'cannot keep real_time_factor {cfg.real_time_factor:g}: '
                    f'{n} steps behind', throttle_duration_sec=max(cfg.warn_throttle_s, 1.0))
                n = cfg.max_steps_per_update
                self._anchor()
        elif cfg.mode == 'lockstep' and self.genes is None:
            n = self.buffer_steps(cfg.fast_chunk_steps)
        else:
            n = cfg.fast_chunk_steps
        left = self.steps_to_pause()
        if 0 < left <= n:  # stop exactly there (in every mode), pause, and say so
            if self.advance(left, math.inf) == left:
                self.paused = True
                self.publish(force=True)
                self._anchor()
        elif n > 0:  # realtime: steps left undone are caught up next tick (capped above)
            self.advance(n, TICK_WALL_BUDGET_S)
        else:  # lockstep: no command covers the next step yet
            self._sleep()

    def _sleep(self) -> None:
        """Stop ticking until a callback can change what a tick would do (``_wake``).

        A paused, invalid or (lockstep) uncovered flight would otherwise run the executor
        through an empty tick every millisecond: in a lockstep flight through the nodes most
        ticks were empty. Realtime keeps its ticks (its anchor follows the wall clock)."""
        if self.timer is not None and self.config.mode != 'realtime':
            self.timer.cancel()

    def _wake(self) -> None:
        """Tick again: called by every callback that can give an idle tick work (a command, a
        gait, ``reset``, ``pause``, a parameter change)."""
        if self.timer is not None and self.timer.is_canceled():
            self.timer.reset()

    def steps_to_pause(self) -> int:
        """Steps from now to ``pause_at_s`` (0 when it is off, reached or behind)."""
        at = self.config.pause_at_s
        if at < 0.0:
            return 0
        return max(0, round((at - self.sim.t_s) / self.config.dt_s))

    def buffer_steps(self, max_steps: int) -> int:
        """Steps the received commands cover from now (lockstep)."""
        return covered_steps(self.buffer.covered_until_s, self.sim.t_s, self.config.dt_s,
                             max_steps)

    def advance(self, n: int, wall_budget_s: float = math.inf) -> int:
        """Step up to ``n`` times (publishing on schedule); return the steps done."""
        cfg = self.config
        start = time.perf_counter()
        if self.genes is None:  # joints at every RK4 stage time: start, middle, end of a step
            # on the half-step grid from t = 0, so that a time has the same bits whichever
            # tick samples it (ticks end where coverage did when they ran)
            t = (0.5 * cfg.dt_s) * (2 * self.sim.steps + np.arange(2 * n + 1))
            q, qd, qdd = self.buffer.sample(t)
        done = 0
        for k in range(n):
            if self.sim.status == STATUS_INVALID:
                break
            if self.genes is None:
                r = slice(2 * k, 2 * k + 3)
                self.sim.step_staged(q[r], qd[r], qdd[r])
            else:
                self.sim.step_kinematics(self.genes)
            done += 1
            # the joints at the step's end were sampled with its stages (index 2k + 2)
            self.publish(joints=None if self.genes is not None else
                         (q[2 * k + 2], qd[2 * k + 2]))
            if time.perf_counter() - start > wall_budget_s:
                break
        if self.genes is None:
            self.buffer.prune(self.sim.t_s)
        if self.sim.status == STATUS_INVALID and not self.invalid_reported:
            self.invalid_reported = True
            self.publish(force=True)
            self.get_logger().error(
                f'flight invalid: {self.sim.snapshot().reason}; waiting for reset')
        return done

    def publish(self, force: bool = False,
                joints: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Publish clock and state when their sim-time period is due (or ``force``);
        ``joints``: the joint angles and rates at this time where already known."""
        if self.pub_state is None:
            return
        cfg, steps = self.config, self.sim.steps
        if cfg.publish_clock and (force or steps % cfg.clock_every_steps == 0):
            self.pub_clock.publish(convert.clock_msg(self.sim.t_s))
        if force or steps % cfg.state_every_steps == 0:
            snap = self.snapshot(joints)
            self.pub_state.publish(convert.flight_state_msg(snap, cfg.frame_id))
            self.pub_odom.publish(convert.odometry_msg(snap, cfg.frame_id, cfg.child_frame_id))
            self.pub_joints.publish(convert.joint_state_msg(snap))

    def snapshot(self, joints: tuple[np.ndarray, np.ndarray] | None = None) -> Snapshot:
        """The simulator's snapshot with the joints of the active command at its time
        (``joints``, the angles and rates there, when the caller has them already: sampling
        the trajectory again for each state message was a sixth of the sim's CPU in a
        lockstep flight)."""
        snap = self.sim.snapshot()
        if joints is not None:
            q, qd = joints
        elif self.genes is not None:
            q, qd, _ = joint_angles(self.genes, snap.t_s)
        else:
            qs, qds, _ = self.buffer.sample(snap.t_s)
            q, qd = qs[0], qds[0]
        return replace(snap, joint_q_rad=tuple(float(v) for v in q),
                       joint_qd_radps=tuple(float(v) for v in qd))

    # --- commands ---------------------------------------------------------------------------

    def _reject(self, what: str, err: Exception) -> None:
        self.get_logger().warn(f'{what} rejected: {err}',
                               throttle_duration_sec=self.config.warn_throttle_s)

    def joint_command_callback(self, msg: JointTrajectory) -> None:
        """Validate and splice a joint trajectory; switches to trajectory mode."""
        now = self.sim.t_s
        try:
            cmd = convert.joint_command_from_msg(msg, now, self.buffer.limits)
            if self.genes is not None:  # continue from the gait's current joint motion
                self.buffer.reset(now, *joint_angles(self.genes, now))
            self.buffer.insert(cmd, now)
        except (TrajectoryError, ValueError) as err:
            self._reject('joint_command', err)
            return
        self.genes = None
        self._wake()

    def wing_kinematics_callback(self, msg: WingKinematics) -> None:
        """Fly the analytic gait (checked against the design box)."""
        try:
            genes = convert.checked_genes(msg)
        except ValueError as err:
            self._reject('wing_kinematics', err)
            return
        self.genes = genes
        self._wake()

    # --- evaluation action ------------------------------------------------------------------

    def goal_callback(self, goal: EvaluateKinematics.Goal) -> GoalResponse:
        """Reject goals larger than ``max_individuals``; everything else is checked later."""
        n = len(goal.individuals)
        if n > self.config.max_individuals:
            self.get_logger().warn(
                f'evaluate goal rejected: {n} individuals, allowed at most '
                f'{self.config.max_individuals}',
                throttle_duration_sec=self.config.warn_throttle_s)
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def cancel_callback(self, goal_handle: Any) -> CancelResponse:
        """Cancelling is always possible (between chunks)."""
        return CancelResponse.ACCEPT

    def destroy_node(self) -> None:
        """Stop the evaluation worker (a running batch is abandoned), wait (up to
        ``ACK_WAIT_S``) until every reliable subscriber has acknowledged the state published,
        then destroy the node: a recorder stopped after the sim still gets the last samples,
        whose repair after a transport loss needs the writer alive."""
        self.eval_pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + ACK_WAIT_S
        for pub in (self.pub_state, self.pub_odom, self.pub_joints):
            if pub is None:
                continue
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                self.get_logger().warning(
                    f'{pub.topic_name}: not acknowledged by every subscriber within '
                    f'{ACK_WAIT_S:g} s of the shutdown')
        super().destroy_node()

    async def execute_callback(self, goal_handle: Any) -> EvaluateKinematics.Result:
        """Evaluate the goal's individuals in chunks, with feedback, cancel and a timeout.

        Each chunk runs on the worker thread; between chunks this coroutine (on the executor
        thread) publishes feedback and checks cancel and the timeout; concurrent goals take turns
        on the one worker, chunk by chunk.
        """
        cfg = self.config
        goal = goal_handle.request
        n = len(goal.individuals)
        result = EvaluateKinematics.Result()
        try:
            protocol = convert.protocol_from_msg(goal.protocol)
            genes = np.array([convert.checked_genes(k, f'individuals[{i}]')
                              for i, k in enumerate(goal.individuals)]).reshape(-1, 8)
        except ValueError as err:
            self._reject('evaluate goal', err)
            result.results = [_failed(f'goal aborted: {err}') for _ in range(n)]
            goal_handle.abort()
            return result
        from flap_sim.core.batch import evaluate_batch  # numba: loaded on the first goal

        start = time.perf_counter()
        threads = None if cfg.evaluation_threads == 0 else cfg.evaluation_threads
        done: list[EvaluationResult] = []
        feedback = EvaluateKinematics.Feedback(done=0, total=n)
        while len(done) < n:
            if goal_handle.is_cancel_requested:
                result.results = _finish(done, n, 'not evaluated: goal canceled')
                goal_handle.canceled()
                return result
            if time.perf_counter() - start > cfg.evaluation_timeout_s:
                self.get_logger().warn(f'evaluate goal timed out after {len(done)}/{n}')
                result.results = _finish(
                    done, n, f'not evaluated: evaluation_timeout_s={cfg.evaluation_timeout_s:g} '
                    'exceeded')
                goal_handle.abort()
                return result
            chunk = genes[len(done):len(done) + cfg.evaluation_chunk]
            left = cfg.evaluation_timeout_s - (time.perf_counter() - start)
            try:  # bounded by wall time even inside a chunk (the kernel runs on, unheard)
                done.extend(await in_worker(self, self.eval_pool, evaluate_batch, chunk,
                                            protocol, self.aircraft, threads,
                                            timeout_s=max(left, 1e-3)))
            except TimeoutError:
                self.get_logger().warn(f'evaluate goal timed out after {len(done)}/{n}')
                result.results = _finish(
                    done, n, f'not evaluated: evaluation_timeout_s={cfg.evaluation_timeout_s:g} '
                    'exceeded')
                goal_handle.abort()
                return result
            feedback.done = len(done)
            goal_handle.publish_feedback(feedback)
        result.results = _finish(done, n, '')
        goal_handle.succeed()
        return result


def _failed(reason: str) -> ResultMsg:
    return ResultMsg(status=ResultMsg.STATUS_INVALID, reason=reason,
                     violation=INVALID_BASE + 1000.0)


def _finish(done: list[EvaluationResult], n: int, reason: str) -> list[ResultMsg]:
    return [convert.result_to_msg(r) for r in done] + [_failed(reason) for _ in
                                                       range(n - len(done))]


def main(args: list[str] | None = None) -> int:
    """Run the node (SingleThreadedExecutor; evaluations on the node's worker thread)."""
    return run_node(SimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
