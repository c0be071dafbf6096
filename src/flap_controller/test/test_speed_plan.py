"""Plain tests of the speed plan: ramp steps and their dwell, piece edges, closed-loop timing."""

import math

import pytest

from flap_controller.core.closed_loop import SpeedPI, WingbeatAverager
from flap_controller.core.speed_plan import SpeedLoop, SpeedPlan

PERIOD_S = 0.25  # wingbeat period of the gait being flown


def no_edge(current_mps: float, target_mps: float) -> None:
    """A plain gait model: no piece to leave."""
    return None


def edge_at_10(current_mps: float, target_mps: float) -> float | None:
    """Two pieces, [5, 10) and [10, 25] m/s: the edge facing the target's piece."""
    here, there = current_mps < 10.0, target_mps < 10.0
    return None if here == there else 10.0


def pure_integral_loop(deadband_mps: float, wingbeats: int = 4) -> SpeedLoop:
    """A loop with ki 0.5 (no proportional part), corrections up to 2 m/s."""
    return SpeedLoop(SpeedPI(0.0, 0.5, 2.0, (5.0, 25.0)), WingbeatAverager(), wingbeats,
                     deadband_mps)


def feed(plan: SpeedPlan, measured_mps: float, t_end_s: float = 20.0) -> None:
    """Measurements of a constant speed every 10 ms from t = 0 to ``t_end_s``."""
    assert plan.loop is not None
    for k in range(int(round(t_end_s / 0.01)) + 1):
        plan.loop.averager.add(0.01 * k, measured_mps)


def test_ramp_steps_reach_the_goal_exactly_each_after_its_dwell():
    plan = SpeedPlan(11.0, no_edge, ramp_step_mps=1.0, ramp_dwell_s=2.0)
    assert plan.desire(13.5) == 12.0 and plan.goal_mps == 13.5
    assert plan.tick(5.0, None, PERIOD_S) is None  # a switch under way: nothing
    assert plan.tick(1.9, 0.0, PERIOD_S) is None  # flown 1.9 s of the 2 s dwell
    step = plan.tick(2.0, 0.0, PERIOD_S)
    assert step is not None and (step.speed_mps, step.from_mps) == (13.0, 12.0)
    assert step.measured_mps is None
    assert plan.tick(3.0, 2.5, PERIOD_S) is None  # the dwell restarts at the new gait
    step = plan.tick(4.5, 2.5, PERIOD_S)
    assert step is not None and step.speed_mps == 13.5  # the goal itself, not 14
    assert plan.goal_mps is None and plan.model_speed_mps == 13.5
    assert plan.tick(100.0, 4.5, PERIOD_S) is None  # reached: nothing more


def test_no_ramp_jumps_at_once_and_a_near_goal_is_one_step():
    plan = SpeedPlan(11.0, no_edge, ramp_step_mps=0.0, ramp_dwell_s=2.0)
    assert plan.desire(20.0) == 20.0 and plan.goal_mps is None
    ramp = SpeedPlan(11.0, no_edge, ramp_step_mps=1.0, ramp_dwell_s=2.0)
    assert ramp.desire(11.8) == 11.8 and ramp.goal_mps is None


def test_advance_steps_when_its_caller_decides_and_never_past_the_goal():
    plan = SpeedPlan(20.0, edge_at_10, ramp_step_mps=3.0, ramp_dwell_s=math.inf)
    assert plan.desire(8.0) == 17.0 and plan.goal_mps == 8.0
    assert plan.tick(1e6, 0.0, PERIOD_S) is None  # no dwell ends it: the caller does
    assert [plan.advance(), plan.advance(), plan.advance()] == [14.0, 11.0, 10.0]  # the edge
    assert plan.advance() == 8.0 and plan.goal_mps is None  # the goal, not 7
    with pytest.raises(ValueError, match='no ramp under way'):
        plan.advance()


def test_leaving_a_piece_flies_its_edge_first():
    plan = SpeedPlan(15.0, edge_at_10, ramp_step_mps=0.0, ramp_dwell_s=1.0)
    assert plan.desire(8.0) == 10.0 and plan.goal_mps == 8.0
    assert plan.tick(0.5, 0.0, PERIOD_S) is None
    step = plan.tick(1.0, 0.0, PERIOD_S)
    assert step is not None and step.speed_mps == 8.0 and plan.goal_mps is None
    on_edge = SpeedPlan(10.0, edge_at_10, ramp_step_mps=0.0, ramp_dwell_s=1.0)
    assert on_edge.desire(8.0) == 8.0  # already at the edge: straight to the goal


def test_closed_loop_waits_a_window_after_the_switch_and_between_updates():
    window_s = 4 * PERIOD_S
    plan = SpeedPlan(11.0, no_edge, 0.0, 2.0, pure_integral_loop(0.0))
    plan.desire(11.0)
    feed(plan, 10.0)
    assert plan.tick(5.0 + window_s - 0.01, 5.0, PERIOD_S) is None  # window not yet flown
    first = plan.tick(5.0 + window_s, 5.0, PERIOD_S)
    assert first is not None and first.measured_mps == pytest.approx(10.0)
    assert first.from_mps == 11.0 and first.speed_mps > 11.0  # too slow: fly faster
    t = 5.0 + window_s
    assert plan.tick(t + window_s - 0.01, 5.0, PERIOD_S) is None  # one update per window
    assert plan.tick(t + window_s, 5.0, PERIOD_S) is not None
    assert plan.model_speed_mps > first.speed_mps


def test_closed_loop_respects_the_deadband():
    plan = SpeedPlan(11.0, no_edge, 0.0, 2.0, pure_integral_loop(0.6))
    plan.desire(11.0)
    feed(plan, 10.0)
    # a pure integral of 1 m/s error: 0.5 m/s after the first 1 s window, inside 0.6 m/s
    assert plan.tick(6.0, 5.0, PERIOD_S) is None and plan.model_speed_mps == 11.0
    assert plan.loop is not None and plan.loop.pi.correction_mps == pytest.approx(0.5)
    step = plan.tick(7.0, 5.0, PERIOD_S)  # 1.0 m/s: outside
    assert step is not None and step.speed_mps == pytest.approx(12.0)


def test_closed_loop_waits_for_a_ramp_and_for_a_desired_speed():
    plan = SpeedPlan(11.0, no_edge, 1.0, 2.0, pure_integral_loop(0.0))
    assert plan.tick(10.0, 0.0, PERIOD_S) is None  # no desired speed yet
    plan.desire(13.0)
    feed(plan, 10.0)
    step = plan.tick(10.0, 0.0, PERIOD_S)
    assert step is not None and step.measured_mps is None and step.speed_mps == 13.0
    assert plan.loop is not None and plan.loop.last_update_s is None  # no update meanwhile
    step = plan.tick(12.0, 10.5, PERIOD_S)  # the ramp is done: now the loop
    assert step is not None and step.measured_mps is not None


def test_a_new_desired_speed_or_a_restart_resets_the_loop():
    loop = pure_integral_loop(0.0)
    plan = SpeedPlan(11.0, no_edge, 0.0, 2.0, loop)
    plan.desire(11.0)
    feed(plan, 10.0)
    assert plan.tick(6.0, 5.0, PERIOD_S) is not None and loop.pi.integral != 0.0
    plan.desire(11.0)  # the same desired speed: the loop keeps its state
    assert loop.pi.integral != 0.0 and loop.last_update_s == 6.0
    plan.desire(12.0)
    assert loop.pi.integral == 0.0 and loop.averager.mean(6.0, 1.0) is None
    assert loop.last_update_s == 6.0
    plan.restart()
    assert loop.last_update_s is None
