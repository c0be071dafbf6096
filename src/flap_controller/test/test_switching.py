"""Unit tests of the zero-dihedral switching state machine (every transition)."""

import math

import numpy as np
import pytest

from flap_controller.core.streaming import command_time_s
from flap_controller.core.switching import (
    KinematicsSwitcher,
    SwitchState,
    band_entry_time,
    eval_quintic,
    gait_state,
    quintic,
)
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, joint_angles

GA = np.array([math.radians(30), 0.30, math.radians(5), math.radians(20), 0.25,
               math.radians(-3), math.radians(15), 0.6])
GB = np.array([math.radians(25), 0.40, math.radians(-4), math.radians(10), 0.10,
               math.radians(8), math.radians(25), 0.3])
GC = np.array([math.radians(40), 0.22, math.radians(0), math.radians(30), 0.9,
               math.radians(2), math.radians(5), 0.05])
THR = math.radians(2.0)


def make(genes=GA, thr=THR, hold=0.05):
    return KinematicsSwitcher(genes, thr, hold)


def assert_continuous(sw, t0, t1, dt=1e-4):
    t = np.arange(t0, t1, dt)
    q, qd, _ = sw.sample(t)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd))
    jumps = np.abs(np.diff(q, axis=0))
    bound = np.max(np.abs(qd)) * dt * 1.01 + 1e-9
    assert jumps.max() <= bound, f'position jump {jumps.max()} > {bound}'


def test_gait_state_matches_joint_angles():
    for t in (0.0, 0.13, 1.777):
        q, qd, qdd = gait_state(GA, np.array([t]))
        rq, rqd, rqdd = joint_angles(GA, t)
        np.testing.assert_allclose(q[0], rq, atol=1e-12)
        np.testing.assert_allclose(qd[0], rqd, atol=1e-12)
        np.testing.assert_allclose(qdd[0], rqdd, atol=1e-10)


def test_quintic_matches_boundary_conditions():
    q0, v0, a0 = np.array([0.1, -0.2]), np.array([1.0, 0.5]), np.array([-3.0, 2.0])
    q1, v1, a1 = np.array([-0.3, 0.4]), np.array([0.0, -1.0]), np.array([5.0, 0.0])
    c = quintic(q0, v0, a0, q1, v1, a1, 0.2)
    q, qd, qdd = eval_quintic(c, np.array([0.0, 0.2]))
    np.testing.assert_allclose(q, [q0, q1], atol=1e-12)
    np.testing.assert_allclose(qd, [v0, v1], atol=1e-10)
    np.testing.assert_allclose(qdd, [a0, a1], atol=1e-8)
    with pytest.raises(ValueError):
        quintic(q0, v0, a0, q1, v1, a1, 0.0)


def test_band_entry_time():
    p = GA[1]
    assert band_entry_time(GA, 0.0, THR) == 0.0  # DI(0) = 0: inside
    t = band_entry_time(GA, 0.05, THR)  # DI(0.05) ~ 26 deg: wait for the next entry
    assert 0.05 < t < p / 2
    di = joint_angles(GA, t)[0][0]
    assert abs(abs(di) - THR) < 1e-9
    assert band_entry_time(GA, 0.05, 0.0) == pytest.approx(p / 2)
    small = GA.copy()
    small[0] = math.radians(1.0)
    assert band_entry_time(small, 0.07, THR) == 0.07


def test_flying_same_command_is_unchanged():
    sw = make()
    assert sw.state_at(1.0) is SwitchState.FLYING
    assert sw.command(GA, 1.0) == 'unchanged'
    assert len(sw.segments) == 1


def test_full_switch_sequence_and_rules():
    sw = make()
    t_cmd = 1.10
    assert sw.command(GB, t_cmd) == 'scheduled'
    t1, t2 = sw.switch_times()
    assert t1 >= t_cmd
    assert sw.state_at(t_cmd) is SwitchState.WAITING_ZERO
    assert sw.state_at(0.5 * (t1 + t2)) is SwitchState.HOLDING
    assert sw.state_at(t2 + 1e-6) is SwitchState.FLYING
    # the hold starts with the dihedral inside the band, and holds it still
    h = sw.sample(np.array([t1]))[0][0, 0]
    assert abs(h) <= THR + 1e-12
    q, qd, _ = sw.sample(np.linspace(t1, t2 - 1e-9, 50))
    np.testing.assert_allclose(q[:, 0], h, atol=1e-12)
    np.testing.assert_allclose(qd[:, 0], 0.0, atol=1e-12)
    # the new gait starts where its own dihedral equals the held angle, rising
    assert t2 - t1 >= 0.05 - 1e-9 and t2 - t1 < 0.05 + GB[1] + 1e-9
    qn, qdn, _ = joint_angles(GB, t2)
    assert qn[0] == pytest.approx(h, abs=1e-9)
    assert qdn[0] > 0.0
    # after t2 the timeline is exactly the new gait on the absolute clock
    qs = sw.sample(np.array([t2 + 0.123]))[0][0]
    np.testing.assert_allclose(qs, joint_angles(GB, t2 + 0.123)[0], atol=1e-12)
    assert_continuous(sw, t_cmd - 0.2, t2 + 0.3)
    events = []
    for t in np.arange(t_cmd, t2 + 0.1, 0.001):
        events += sw.advance(float(t))
    assert events == [(SwitchState.FLYING, SwitchState.WAITING_ZERO),
                      (SwitchState.WAITING_ZERO, SwitchState.HOLDING),
                      (SwitchState.HOLDING, SwitchState.FLYING)]
    assert len(sw.segments) == 3  # kept for a while: a chunk may start before the latest time
    sw.advance(t2 + 1.5)
    assert len(sw.segments) == 1
    np.testing.assert_allclose(sw.active_genes(t2 + 0.1), GB)


def test_command_ahead_never_changes_the_timeline_before_it():
    sw = make()
    sw.command(GB, 1.10)
    _, t2 = sw.switch_times()
    t_probe = np.arange(1.0, t2 + 0.6, 0.001)
    before = sw.sample(t_probe)[0]
    t_cmd = t2 + 0.3  # planned ahead of the simulation (end of the sent coverage)
    sw.command(GC, t_cmd)
    after = sw.sample(t_probe)[0]
    early = t_probe < t_cmd
    np.testing.assert_array_equal(before[early], after[early])
    assert sw.state_at(1.10) is SwitchState.WAITING_ZERO
    assert_continuous(sw, 1.0, sw.switch_times()[1] + 0.3)


def test_a_command_at_its_command_time_keeps_the_last_knot_streamed():
    """The dihedral inside the band where the stream ends: a command at that very knot holds
    the dihedral there and changes the rate already sent (the reason for
    ``command_time_s``); at ``command_time_s`` every knot up to the end is kept."""
    covered = band_entry_time(GA, 2.0, THR) + 1e-3  # inside the band
    assert abs(gait_state(GA, np.array([covered]))[0][0, 0]) <= THR
    knots = covered - 0.005 * np.arange(5)
    sent = make().sample(knots)
    at_end = make()
    at_end.command(GB, covered)
    assert np.abs(at_end.sample(knots)[1] - sent[1]).max() > 1.0  # the rate at the end changed
    sw = make()
    t_cmd = command_time_s(covered - 0.3, covered, 0.05)
    assert covered < t_cmd <= covered + 1e-5
    assert sw.command(GB, t_cmd) == 'scheduled'
    for a, b in zip(sw.sample(knots), sent, strict=True):
        np.testing.assert_array_equal(a, b)
    assert sw.switch_times()[0] == pytest.approx(t_cmd, abs=1e-9)  # the hold starts at once


def test_twists_are_c2_continuous_at_both_ends():
    sw = make()
    sw.command(GB, 2.03)
    t1, t2 = sw.switch_times()
    for t in (t1, t2):
        before = sw.sample(np.array([t - 1e-7]))
        after = sw.sample(np.array([t + 1e-7]))
        for k in range(3):
            np.testing.assert_allclose(before[k][0, 1:], after[k][0, 1:], atol=1e-3 * (k + 1))


def test_retarget_while_waiting_keeps_t1():
    sw = make()
    sw.command(GB, 1.10)
    t1, _ = sw.switch_times()
    assert sw.command(GC, 1.11) == 'retargeted'
    t1b, t2b = sw.switch_times()
    assert t1b == pytest.approx(t1)
    np.testing.assert_allclose(sw.target_genes, GC)
    assert joint_angles(GC, t2b)[0][0] == pytest.approx(sw.sample(np.array([t1b]))[0][0, 0])
    assert sw.command(GC, 1.12) == 'unchanged'
    assert_continuous(sw, 1.0, t2b + 0.3)


def test_cancel_while_waiting_returns_to_flying():
    sw = make()
    sw.command(GB, 1.10)
    assert sw.command(GA, 1.11) == 'cancelled'
    assert sw.state_at(1.11) is SwitchState.FLYING
    assert sw.switch_times() is None
    np.testing.assert_allclose(sw.sample(np.array([1.5]))[0][0], joint_angles(GA, 1.5)[0])


def test_new_command_while_holding_extends_the_hold():
    sw = make(hold=0.1)
    sw.command(GB, 1.10)
    t1, t2 = sw.switch_times()
    t_mid = t1 + 0.05
    assert sw.state_at(t_mid) is SwitchState.HOLDING
    assert sw.command(GC, t_mid) == 'extended'
    assert sw.state_at(t_mid) is SwitchState.HOLDING
    t1b, t2b = sw.switch_times()
    assert t1b == pytest.approx(t1)
    assert t2b >= t_mid + 0.1 - 1e-9
    h = sw.sample(np.array([t1]))[0][0, 0]
    assert joint_angles(GC, t2b)[0][0] == pytest.approx(h, abs=1e-9)
    assert_continuous(sw, 1.0, t2b + 0.3)
    # back to the original gait while holding: still through a hold
    assert sw.command(GA, t_mid + 0.02) == 'extended'
    assert_continuous(sw, 1.0, sw.switch_times()[1] + 0.3)
    assert sw.command(GA, t_mid + 0.03) == 'unchanged'


def test_pending_report_once_after_switch():
    sw = make()
    assert sw.pending_report(0.0) is None
    sw.command(GB, 1.10)
    _, t2 = sw.switch_times()
    assert sw.pending_report(t2 - 0.01) is None
    np.testing.assert_allclose(sw.pending_report(t2 + 0.01), GB)
    assert sw.pending_report(t2 + 0.02) is None


def test_small_new_amplitude_blends_the_dihedral():
    tiny = GB.copy()
    tiny[0] = math.radians(0.5)
    sw = make()
    sw.command(tiny, 1.10)
    _, t2 = sw.switch_times()
    assert_continuous(sw, 1.0, t2 + 0.3)


def test_random_command_sequences_stay_finite_and_continuous():
    rng = np.random.default_rng(7)
    sw = make()
    t = 0.0
    for _ in range(60):
        t += float(rng.uniform(0.0, 0.4))
        genes = rng.uniform(DESIGN_LOWER, DESIGN_UPPER)
        sw.command(genes, t)
        if rng.random() < 0.3:
            sw.advance(t)
    end = sw.switch_times()[1] + 0.5 if sw.switch_times() else t + 0.5
    assert_continuous(sw, max(sw.segments[0].t_start_s, t - 2.0), end, dt=2e-4)


def test_invalid_inputs_raise():
    with pytest.raises(ValueError, match='zero_threshold'):
        KinematicsSwitcher(GA, -1.0, 0.05)
    with pytest.raises(ValueError, match='min_hold'):
        KinematicsSwitcher(GA, THR, 0.0)
    sw = make()
    bad = GA.copy()
    bad[3] = math.nan
    with pytest.raises(ValueError, match='finite'):
        sw.command(bad, 1.0)
    with pytest.raises(ValueError):
        sw.command(GA[:7], 1.0)
