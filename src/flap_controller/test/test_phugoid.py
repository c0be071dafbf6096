"""The wingbeat phugoid loop: cross-fade switching, the disturbance, recovery on the simulator."""

import math
from pathlib import Path

import numpy as np
import pytest

from flap_controller.core import analysis
from flap_controller.core.gait_model import GaitModel, ParameterModel
from flap_controller.core.gait_model_file import load_gait_model
from flap_controller.core.phugoid import EnergyShare, InputBounds, PhugoidLoop, design_loop
from flap_controller.core.phugoid_flight import (
    DesignCache,
    Disturbance,
    PhugoidRunner,
    Stages,
    fly_schedule,
)
from flap_controller.core.switching import KinematicsSwitcher, SwitchState
from flap_sim.core.simulator import Simulator

GA = np.array([0.22, 0.3, 0.02, 0.003, 0.56, -0.013, 0.15, 0.36])


def test_modulate_cross_fades_at_a_zero_crossing_without_a_hold():
    sw = KinematicsSwitcher(GA, math.radians(2), 0.05)
    new = GA.copy()
    new[0] += 0.02
    new[2] -= 0.02
    assert sw.modulate(new, 1.01, 0.15)
    t1 = math.ceil(1.01 / 0.3) * 0.3  # the next rising zero of the dihedral
    assert sw.segments[-1].t_start_s == pytest.approx(t1 + 0.15)
    assert sw.state_at(t1 + 0.05) is SwitchState.FLYING  # no hold: the wings keep flapping
    t = np.arange(0.5, 2.5, 1e-4)
    q, qd, qdd = sw.sample(t)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qdd))
    assert np.max(np.abs(np.diff(q, axis=0))) < 2e-3  # continuous positions
    assert np.max(np.abs(np.diff(qd, axis=0))) < 0.05  # continuous rates (C1 at least)
    assert abs(qd[np.searchsorted(t, t1 + 0.02), 0]) > 2.0  # the dihedral still moves
    q_old, _, _ = KinematicsSwitcher(GA, 0.0, 0.05).sample(np.array([t1 - 0.1]))
    q_new, _, _ = KinematicsSwitcher(new, 0.0, 0.05).sample(np.array([t1 + 0.2]))
    np.testing.assert_allclose(sw.sample(np.array([t1 - 0.1]))[0], q_old)
    np.testing.assert_allclose(sw.sample(np.array([t1 + 0.2]))[0], q_new)
    other = GA.copy()
    other[1] = 0.25
    assert not sw.modulate(other, 2.0, 0.1)  # another period: only through command()
    assert sw.command(other, t1 + 0.05) == 'scheduled'  # a switch after the blend, kept
    assert sw.state_at(t1 + 0.05) is SwitchState.WAITING_ZERO
    hold_start, _ = sw.switch_times()
    assert hold_start >= t1 + 0.15  # the blend is flown to its end first


def test_simulator_disturb_changes_the_state_and_refuses_bad_values():
    sim = Simulator()
    sim.reset(11.0)
    before = sim.state
    sim.disturb(headwind_mps=2.0, updraft_mps=1.0, pitch_rate_kick_radps=-0.5)
    np.testing.assert_allclose(sim.state - before, [0, 0, 0, 2.0, -1.0, -0.5])
    for kwargs, text in (({'headwind_mps': math.nan}, 'headwind_mps=nan'),
                         ({'updraft_mps': 6.0}, 'updraft_mps=6.0 outside the allowed range '
                                                '[-5, 5]'),
                         ({'pitch_rate_kick_radps': True}, 'pitch_rate_kick_radps')):
        with pytest.raises(ValueError, match=text.replace('[', r'\[').replace(']', r'\]')):
            sim.disturb(**kwargs)
    np.testing.assert_allclose(sim.state - before, [0, 0, 0, 2.0, -1.0, -0.5])


def test_closed_loop_recovers_from_a_gust_open_loop_does_not(demo_model):
    model = demo_model
    gust = [Disturbance(8.0, headwind_mps=3.0, pitch_rate_kick_radps=0.3)]
    results = {}
    for loop in (True, False):
        s = fly_schedule(model, [(0.0, 13.0)], 26.0, initial_speed_mps=13.0, loop=loop,
                         disturbances=gust)
        assert s.t_s[-1] == pytest.approx(26.0)
        avg = analysis.wingbeat_average(s)
        late = s.t_s >= 18.0  # 10 s after the gust
        results[loop] = (float(np.nanmax(np.abs(avg[late] - 13.0))),
                         float(np.ptp(s.z_m[s.t_s >= 8.0])))
    closed, open_ = results[True], results[False]
    assert closed[0] < 0.05 * 13.0, results  # back within +-5 % 10 s after the gust
    assert open_[0] > 2.0 * closed[0], results  # the phugoid the loop damps
    assert closed[1] < open_[1], results


def test_the_loop_moves_the_amplitude_and_the_twist_each_within_its_own_bound(demo_model):
    design = DesignCache().get(demo_model.kinematics(13.0), 13.0)
    assert design is not None
    far = design.trim + np.array([-40.0, -0.4, -4.0, -3.0, -1.0])  # both inputs saturate
    for bounds in (InputBounds(0.02, 0.05), InputBounds(0.04, 0.1)):
        change = PhugoidLoop(design, 0.0, 13.0, bounds).update(far) - np.array(design.genes)
        assert abs(change[0]) == pytest.approx(bounds.amplitude_rad, abs=1e-12), change
        assert abs(change[2]) == pytest.approx(bounds.twist_rad, abs=1e-12), change
        assert change[5] == pytest.approx(change[2], abs=1e-12), change  # both twist offsets
        assert np.count_nonzero(change) == 3, change
    for kwargs, text in (({'twist_rad': 0.3}, r'twist_rad=0.3 outside the allowed range \['),
                         ({'amplitude_rad': math.nan}, 'amplitude_rad=nan')):
        with pytest.raises(ValueError, match=text):
            InputBounds(**kwargs)
    for kwargs, text in (({'share': -0.1}, r'share=-0.1 outside the allowed range \[0, 1\]'),
                         ({'speed_mps': 0.0}, r'speed_mps=0.0 outside the allowed range \(0, 1')):
        with pytest.raises(ValueError, match=text):
            EnergyShare(**kwargs)


def test_the_altitude_held_at_speed_gives_a_share_of_the_kinetic_energy(demo_model):
    """From 11 to 15 m/s the loop holds share (15^2 - 11^2) / 2 g lower than with share 0 (whose
    own steady offset, about 3 m here, is the loop's: it integrates the speed, not the height)."""
    settled = {}
    for share in (0.0, 0.5, 1.0):
        energy = EnergyShare(share, 11.0)
        assert energy.height_m(15.0) == pytest.approx(-share * (15.0**2 - 11.0**2) / 19.62)
        s = fly_schedule(demo_model, [(0.0, 15.0)], 60.0, initial_speed_mps=11.0, energy=energy)
        assert s.t_s[-1] == pytest.approx(60.0)
        assert analysis.speed_row(s, 15.0, 5.0).abs_error_pct < 1.0
        settled[share] = float(np.mean(s.z_m[s.t_s >= 55.0]) - s.z_m[0])
    for share in (0.5, 1.0):
        lower = settled[share] - settled[0.0]
        assert lower == pytest.approx(EnergyShare(share, 11.0).height_m(15.0), abs=0.3), settled


def test_a_new_desired_speed_changes_the_gait_only_after_what_the_node_has_streamed(demo_model):
    """The node never changes what it has streamed (about one 0.5 s horizon ahead), so the
    in-process flight must not switch sooner: with the change 0.05 s after the command the demo's
    schedule completed in process while the same model crashed through the nodes."""
    switched = {}
    for delay in (None, 0.05):
        s = fly_schedule(demo_model, [(0.0, 13.0), (1.0, 15.0)], 3.0, initial_speed_mps=13.0,
                         loop=False, command_delay_s=delay)
        assert len(s.periods) == 2, s.periods  # the 15 m/s gait has another period
        switched[delay] = s.periods[1][0]
    assert switched[None] >= 1.0 + 0.5, switched  # the default: one horizon after the command
    assert switched[0.05] < 1.0 + 0.5, switched
    with pytest.raises(ValueError, match=r'command_delay_s=0.01 outside the allowed range'):
        fly_schedule(demo_model, [(0.0, 13.0)], 1.0, command_delay_s=0.01)


def test_step_metrics_residual_and_settling_to_desired():
    t = np.arange(0.0, 40.0, 0.01)
    v = np.where(t < 20.0, 11.0, 15.0 + np.cos(2 * np.pi * (t - 40.0) / 5.0))  # ends at a peak
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    z = np.where(t < 20.0, 0.0, -0.5 * (t - 20.0))
    s = analysis.FlightSeries(t, x, z, v, [(0.0, 11.0), (20.0, 15.0)], [(0.0, 0.3)])
    rows = analysis.step_rows(s, 20.0, 0.05)
    assert rows[0].residual_ptp_mps < 0.1  # (the last sample already sees the next step)
    assert rows[0].settling_time_s == 0.0 and rows[0].step_altitude_change_m == 0.0
    assert 1.8 < rows[1].residual_ptp_mps < 2.05  # a +-1 m/s swing
    assert math.isnan(rows[1].settling_time_s)  # never inside +-0.75 m/s for good
    assert rows[1].step_altitude_change_m == pytest.approx(-10.0, abs=0.01)
    assert rows[1].max_altitude_excursion_m == pytest.approx(10.0, abs=0.01)
    assert rows[1].last_error_pct < 3.0


#: The paper-scale model's calibrated 25 m/s gait (docs/results/paper): level at 25 m/s from a
#: 25 m/s start, but a full Newton step from its settled orbit went to another one, 20.4 m/s
#: climbing at 5 m/s, and the loop designed about that one drove the flight off 25 m/s (12 %).
G25 = (0.546275, 0.238074, -0.025577, 0.077615, 0.527834, -0.027704, 0.211855, 0.340333)


def _constant_model(genes, speed_mps):
    names = ('dihedral_amplitude_rad', 'period_s', 'inner_twist_offset_rad',
             'inner_twist_amplitude_rad', 'inner_twist_phase', 'outer_twist_offset_rad',
             'outer_twist_amplitude_rad', 'outer_twist_phase')
    return GaitModel((speed_mps - 1.0, speed_mps + 1.0),
                     {n: ParameterModel(0, (g,), 's' if n == 'period_s' else 'rad')
                      for n, g in zip(names, genes, strict=True)})


def test_the_loop_is_designed_about_the_orbit_the_gait_flies_and_holds_it():
    design = design_loop(np.array(G25), delay=3, initial_speed_mps=25.0)
    assert design.trim_speed_mps == pytest.approx(25.0, abs=0.3)  # not the 20.4 m/s orbit
    assert abs(design.trim_climb_mps) < 0.5
    s = fly_schedule(_constant_model(G25, 25.0), [(0.0, 25.0)], 120.0, initial_speed_mps=25.0)
    row = analysis.speed_row(s, 25.0, 20.0)
    assert s.t_s[-1] == pytest.approx(120.0)  # (with inputs weighted at 0.03 rad: a crash)
    assert row.abs_error_pct < 1.0 and abs(row.altitude_change_m) < 1.0, row


def test_a_stage_ends_on_the_measured_wingbeat_speed_or_after_its_longest_time(demo_model):
    stages = Stages(step_mps=3.0, tolerance=0.1, max_s=3.0, min_s=0.5)
    genes = demo_model.kinematics(13.0)
    ends = {}
    for vx in (13.5, 10.0):  # within 10 % of the stage's 13 m/s, and not
        runner = PhugoidRunner(DesignCache())
        runner.new_desired(13.0)
        sw = KinematicsSwitcher(genes, math.radians(2), 0.05)
        ends[vx] = None
        for t in np.arange(0.0, 5.0, 0.01):
            runner.on_sample(float(t), np.array([0.0, 0.0, vx, 0.0, 0.0]), sw, False, t + 0.5)
            if ends[vx] is None and runner.stage_done(float(t), stages):
                ends[vx] = float(t)
        assert runner.loop_since_s == pytest.approx(genes[1], abs=0.011)  # the first strobe
    started, period = float(genes[1]), float(genes[1])
    assert ends[13.5] == pytest.approx(started + max(stages.min_s, period), abs=0.011), ends
    assert ends[10.0] == pytest.approx(started + stages.max_s, abs=0.011), ends
    for kwargs, text in (({'step_mps': -1.0}, r'step_mps=-1.0 outside the allowed range \[0, 50'),
                         ({'tolerance': math.nan}, r'tolerance=nan outside'),
                         ({'max_s': 61.0}, r'max_s=61.0 outside the allowed range \[0, 60\]')):
        with pytest.raises(ValueError, match=text):
            Stages(**kwargs)


def test_the_loop_reaches_a_far_speed_through_stages_each_with_its_own_gait(demo_model):
    periods = {v: round(float(demo_model.kinematics(v)[1]), 4) for v in (11.0, 14.0, 15.0)}
    # in flight, and from the start (the loop starts on the gait of the start's speed)
    for schedule in ([(0.0, 11.0), (2.0, 15.0)], [(0.0, 15.0)]):
        flown = {}
        for step in (3.0, 0.0):
            s = fly_schedule(demo_model, schedule, 14.0, initial_speed_mps=11.0,
                             stages=Stages(step_mps=step))
            flown[step] = [round(p, 4) for _, p in s.periods]
            assert analysis.speed_row(s, 15.0, 3.0).abs_error_pct < 3.0
        assert flown[3.0] == [periods[11.0], periods[14.0], periods[15.0]], (schedule, flown)
        assert flown[0.0] == [periods[11.0], periods[15.0]], (schedule, flown)


#: ``make demo``'s calibrated model of 2026-12-17, frozen: in its schedule the phugoid loop's
#: jump from the 20 m/s gait to the 11 m/s one zoomed up into the pitch guard through the
#: nodes, and in process at some command delays (docs/results.md).
DEMO_MODEL = Path(__file__).parent / 'data' / 'demo_calibrated_model.yaml'


@pytest.mark.slow
def test_stages_fly_the_demo_schedule_through_the_far_changes_at_every_command_delay():
    model = load_gait_model(DEMO_MODEL)
    schedule = [(0.0, 8.0), (5.0, 20.0), (25.0, 11.0)]
    delays = (0.25, 0.3, 0.35, 0.4, 0.45, 0.5)
    ends = {}
    for step in (0.0, 3.0):
        cache = DesignCache()
        for delay in delays:
            s = fly_schedule(model, schedule, 45.0, initial_speed_mps=8.0, cache=cache,
                             command_delay_s=delay, stages=Stages(step_mps=step))
            ends[step, delay] = round(float(s.t_s[-1]), 2)
            if step > 0.0:
                assert s.t_s[-1] == pytest.approx(45.0), ends
                assert analysis.speed_row(s, 11.0, 5.0).abs_error_pct < 3.0
    # the hazard the stages remove: the jump meets the guard at some delay (0.4 s on
    # 2026-12-17, 27.2 s in)
    assert min(ends[0.0, d] for d in delays) < 44.0, ends


#: ``make demo``'s calibrated model of 2026-12-18 (four pieces, 7.8-28.0 m/s), frozen.
DEMO_MODEL_1218 = Path(__file__).parent / 'data' / 'demo_calibrated_model_1218.yaml'


@pytest.mark.slow
@pytest.mark.parametrize('path', [DEMO_MODEL_1218, DEMO_MODEL], ids=['demo-1218', 'demo-1217'])
def test_the_demo_schedule_meets_its_targets_with_the_node_defaults(path):
    """Issue 14's targets on ``make demo``'s schedule, flown by the node's twin with the
    controller's defaults, on the demo's calibrated models of 2026-12-18 and 2026-12-17: each step
    settled within 10 s, within 3 % over its last 5 s, residual peak-to-peak at most 1 m/s, the
    whole flight within 10 m of the start altitude (with the one 0.04 rad bound, the start's
    altitude and stages of 3 m/s: 10.5 s and 11.3 m, 11.8 s and 12.9 m)."""
    model = load_gait_model(path)
    schedule = [(0.0, 11.0), (20.0, 15.0), (40.0, 8.0), (60.0, 20.0), (80.0, 11.0)]
    s = fly_schedule(model, schedule, 100.0)
    assert s.t_s[-1] == pytest.approx(100.0)
    rows = analysis.step_rows(s, 5.0, steps=schedule, t_end_s=100.0)
    for r in rows[1:]:
        assert r.settling_time_s <= 10.0, r
        assert r.last_error_pct <= 3.0 and r.residual_ptp_mps <= 1.0, r
    assert rows[0].max_altitude_excursion_m <= 10.0, rows[0]
