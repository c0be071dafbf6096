"""Plain tests of the ROS-free core: config, PI, averager, schedules, streaming, bags, analysis."""

import math
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from flap_controller.core import analysis
from flap_controller.core.bagio import SplitBagWriter, make_typestore, read_messages
from flap_controller.core.closed_loop import SpeedPI, WingbeatAverager
from flap_controller.core.config import ControllerConfig, RecorderConfig, from_mapping
from flap_controller.core.schedule import parse_schedule, parse_speeds
from flap_controller.core.streaming import StreamPolicy, plan_chunk
from flap_controller.core.switching import KinematicsSwitcher

GA = np.array([math.radians(30), 0.30, math.radians(5), math.radians(20), 0.25,
               math.radians(-3), math.radians(15), 0.6])


def test_config_defaults_and_ranges():
    cfg = ControllerConfig()
    assert cfg.joint_names == ('dihedral', 'inner_twist', 'outer_twist')
    assert len(ControllerConfig(six_joints=True).joint_names) == 6
    with pytest.raises(ValueError, match='zero_threshold_deg'):
        ControllerConfig(zero_threshold_deg=-1.0)
    with pytest.raises(ValueError, match='horizon_s'):
        ControllerConfig(horizon_s=float('nan'))
    with pytest.raises(ValueError, match='speed_source'):
        ControllerConfig(speed_source='gps')
    for field, bad, text in (('phugoid_max_amplitude_rad', 0.3, r'\[0, 0.2\]'),
                             ('phugoid_max_twist_rad', -0.01, r'\[0, 0.2\]'),
                             ('phugoid_energy_share', 1.5, r'\[0, 1\]'),
                             ('phugoid_energy_speed_mps', 0.0, r'\(0, 100\]')):
        with pytest.raises(ValueError, match=f'{field}={bad} outside the allowed range {text}'):
            ControllerConfig(**{field: bad})
    cfg = from_mapping(ControllerConfig, {'kp': 1, 'closed_loop': True})
    assert cfg.kp == 1.0 and isinstance(cfg.kp, float) and cfg.closed_loop is True
    rc = from_mapping(RecorderConfig, {'topics': ['', '/a'], 'output': 'x'})
    assert rc.topics == ('/a',)
    with pytest.raises(ValueError, match='split_period_s'):
        RecorderConfig(split_period_s=0.0)


@pytest.mark.parametrize('cls, values, text', [
    (ControllerConfig, {'kp': 1.0, 'kpp': 3},
     r'unknown ControllerConfig key\(s\): kpp \(known: model_path, .*warn_throttle_s\)'),
    (RecorderConfig, {'outptu': 'x', 'topic': []},
     r'unknown RecorderConfig key\(s\): outptu, topic \(known: output, topics, '),
    (ControllerConfig, {'closed_loop': 1}, r'closed_loop must be a bool .*got 1'),
    (ControllerConfig, {'six_joints': 'false'}, r"six_joints must be a bool .*got 'false'"),
    (ControllerConfig, {'kp': True}, r'kp must be a number in \[0.0, 10.0\], got True'),
    (ControllerConfig, {'kp': '3'}, r"kp must be a number in \[0.0, 10.0\], got '3'"),
    (ControllerConfig, {'closed_loop_wingbeats': 2.5},
     r'closed_loop_wingbeats must be an integer in \[1, 100\], got 2.5'),
    (ControllerConfig, {'closed_loop_wingbeats': True}, r'closed_loop_wingbeats must be an int'),
    (ControllerConfig, {'closed_loop_wingbeats': 0}, r'closed_loop_wingbeats=0 outside'),
    (ControllerConfig, {'speed_source': 3}, r'speed_source must be a string, got 3'),
    (ControllerConfig, {'model_path': None}, r'model_path must be a string'),
    (RecorderConfig, {'split_period_s': '5'}, r'split_period_s must be a number in \(0.0, '),
    (RecorderConfig, {'topics': '/odom'}, r"topics must be a list of strings, got '/odom'"),
    (RecorderConfig, {'topics': ['/odom', 3]}, r'topics must be a list of strings'),
    (RecorderConfig, {'output': 1}, r'output must be a string, got 1'),
])
def test_config_refuses_unknown_keys_and_wrong_types(cls, values, text):
    with pytest.raises(ValueError, match=text):
        from_mapping(cls, values)


def test_yaml_configs_mirror_the_dataclass_defaults():
    import dataclasses
    from pathlib import Path

    import yaml

    root = Path(__file__).resolve().parents[1] / 'config'
    ctl = yaml.safe_load((root / 'controller.yaml').read_text())['controller']['ros__parameters']
    assert set(ctl) == {f.name for f in dataclasses.fields(ControllerConfig)}
    assert from_mapping(ControllerConfig, ctl) == ControllerConfig()
    rec = yaml.safe_load((root / 'recorder.yaml').read_text())['recorder']['ros__parameters']
    assert set(rec) == {f.name for f in dataclasses.fields(RecorderConfig)}
    cfg = from_mapping(RecorderConfig, rec)
    assert cfg.split_period_s == RecorderConfig().split_period_s
    assert '/flight_state' in cfg.topics


def test_schedule_and_speeds_parsing():
    assert parse_speeds('8, 10,11') == [8.0, 10.0, 11.0]
    assert parse_schedule('0:11,20:15,40:8') == [(0.0, 11.0), (20.0, 15.0), (40.0, 8.0)]
    for bad in ('', 'a', '8,-1', 'nan'):
        with pytest.raises(ValueError, match='speeds'):
            parse_speeds(bad)
    for bad in ('', '5:11', '0:11,0:12', '0:11,10', '0:x', '0:-3', '0:11,inf:3'):
        with pytest.raises(ValueError, match='schedule'):
            parse_schedule(bad)


def test_averager_mean_over_whole_window():
    av = WingbeatAverager()
    assert av.mean(1.0, 1.0) is None
    for t in np.arange(0.0, 3.0001, 0.01):
        av.add(float(t), 10.0 + math.sin(2 * math.pi * t / 0.3))
    assert av.mean(3.0, 2.4) == pytest.approx(10.0, abs=0.01)  # 8 whole beats
    assert av.mean(3.0, 10.0) is None  # not covered
    av.add(0.5, float('nan'))
    av.add(0.1, 3.0)  # time went back: cleared
    assert av.mean(0.1, 0.05) is None


def test_pi_converges_bounded_and_antiwindup():
    pi = SpeedPI(kp=0.3, ki=0.3, max_correction_mps=3.0, domain_mps=(5.0, 30.0))
    # plant: measured = model speed - 2 (a steady offset); the loop must remove it
    v_model = 12.0
    for _ in range(200):
        v_model = pi.update(12.0, v_model - 2.0, 1.0)
    assert v_model - 2.0 == pytest.approx(12.0, abs=1e-3)
    # saturation: an impossible error keeps the output bounded and the integral limited
    pi.reset()
    for _ in range(100):
        out = pi.update(12.0, 0.0, 1.0)
        assert out <= 12.0 + 3.0 + 1e-12
    assert abs(pi.ki * pi.integral) <= 3.0 + 1e-9
    # recovers quickly once the error vanishes (no windup)
    out = pi.update(12.0, 12.0, 1.0)
    assert out <= 15.0
    # domain clamp + non-finite measurement ignored
    pi2 = SpeedPI(kp=1.0, ki=0.0, max_correction_mps=10.0, domain_mps=(5.0, 13.0))
    assert pi2.update(12.0, 2.0, 1.0) == 13.0
    assert pi2.update(12.0, float('nan'), 1.0) == 13.0


def test_plan_chunk_grid_horizon_six_joints():
    sw = KinematicsSwitcher(GA, math.radians(2), 0.05)
    c = plan_chunk(sw, 1.2345, 0.005, 0.5)
    assert c.t0_s == pytest.approx(1.230)
    assert c.time_from_start_s.size == 101 and c.t_end_s == pytest.approx(1.73)
    assert c.positions.shape == (101, 3) and np.all(np.isfinite(c.positions))
    c6 = plan_chunk(sw, 1.2345, 0.005, 0.5, six_joints=True)
    assert c6.positions.shape == (101, 6)
    np.testing.assert_allclose(c6.positions[:, :3], c6.positions[:, 3:])
    policy = StreamPolicy(0.25)
    assert policy.needs_refill(0.0)
    policy.sent(c)
    assert not policy.needs_refill(1.4) and policy.needs_refill(1.5)


def _series(t, v, period=0.3, desired=()):
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return analysis.FlightSeries(t, x, np.full_like(t, 100.0) - 0.01 * t, v, list(desired),
                                 [(0.0, period)])


def test_speed_row_and_window_of_whole_beats():
    t = np.arange(0.0, 60.0, 0.01)
    v = 11.0 + 0.5 * np.sin(2 * np.pi * t / 0.3)
    row = analysis.speed_row(_series(t, v), 10.0, 20.0)
    assert row.mean_mps == pytest.approx(11.0, abs=0.01)
    assert row.abs_error_pct == pytest.approx(10.0, abs=0.1)
    assert row.altitude_change_m == pytest.approx(-0.01 * 19.8, abs=0.01)


def test_step_rows_settling_and_error(tmp_path):
    t = np.arange(0.0, 40.0, 0.01)
    target = np.where(t < 20.0, 11.0, 15.0)
    v = np.empty_like(t)
    v[0] = 11.0
    for i in range(1, t.size):  # first-order response, tau = 2 s
        v[i] = v[i - 1] + (target[i] - v[i - 1]) * 0.01 / 2.0
    s = _series(t, v, desired=[(0.0, 11.0), (20.0, 15.0)])
    rows = analysis.step_rows(s, 10.0, 0.05)
    assert [r.desired_mps for r in rows] == [11.0, 15.0]
    assert rows[0].settling_time_s == pytest.approx(0.0, abs=0.5)
    # 15 -> band +-0.75 around ~15: from 11, e^(-t/2) * 4 < 0.75 -> t ~ 3.35 s (+ beat lag)
    assert 3.0 < rows[1].settling_time_s < 4.0
    assert rows[1].abs_error_pct < 1.0
    analysis.write_step_table(rows, tmp_path)
    analysis.plot_transitions(s, rows, tmp_path / 'transitions.png')
    analysis.write_speed_table([analysis.speed_row(s, 15.0, 10.0)], tmp_path)
    analysis.plot_speed_traces([(15.0, s)], tmp_path / 'speed_traces.png')
    for name in ('transitions.csv', 'transitions.md', 'transitions.png', 'speed_table.csv',
                 'speed_table.md', 'speed_traces.png'):
        assert (tmp_path / name).stat().st_size > 0
    md = (tmp_path / 'speed_table.md').read_text()
    assert '15.39' in md  # the paper's number side by side


def test_a_step_the_flight_did_not_finish_is_not_measured(tmp_path):
    # three steps of 20 s planned (60 s), the recording stops at 47 s (a guard tripped)
    t = np.arange(0.0, 47.0, 0.01)
    v = np.where(t < 20.0, 11.0, np.where(t < 40.0, 15.0, 8.0))
    s = _series(t, v, desired=[(0.0, 11.0), (20.0, 15.0), (40.0, 8.0)])
    schedule = [(0.0, 11.0), (20.0, 15.0), (40.0, 8.0), (60.0, 20.0)]
    rows = analysis.step_rows(s, 5.0, 0.05, schedule, t_end_s=80.0)
    assert [r.complete for r in rows] == [True, True, False, False]
    assert rows[1].last_error_pct < 1.0 and rows[1].settling_time_s < 5.0
    for r in rows[2:]:
        assert all(math.isnan(x) for x in (r.mean_mps, r.abs_error_pct, r.settling_time_s,
                                            r.residual_ptp_mps, r.last_error_pct))
    assert math.isfinite(rows[2].step_altitude_change_m)  # 40-47 s were flown
    assert math.isnan(rows[3].step_altitude_change_m)     # 60 s never came
    # without the nominal end the last step would end with the recording: 8 m/s "met"
    loose = analysis.step_rows(s, 5.0, 0.05, schedule[:3])
    assert loose[2].complete and loose[2].last_error_pct < 1.0
    analysis.write_step_table(rows, tmp_path, ended='|pitch| above the limit at t=47.0 s')
    md = (tmp_path / 'transitions.md').read_text()
    assert ('**The flight ended before the schedule did** (|pitch| above the limit at t=47.0 s)'
            ': the steps from 40.0 s on are not measured') in md
    csv_text = (tmp_path / 'transitions.csv').read_text()
    assert 'nan' not in csv_text.lower() and csv_text.count('False') == 2


def test_stamp_gaps_finds_a_missing_stretch_and_a_missing_tail():
    t = np.round(np.arange(1, 2601) * 0.01, 2)  # a 26 s flight of 100 Hz state
    with_pause = np.sort(np.append(t, 8.0))  # the sim publishes again where it paused
    assert analysis.stamp_gaps(with_pause, 26.0) == []
    holed = np.concatenate([t[:1102], t[1601:]])  # 11.03-16.01 s lost (as in a CI bag)
    assert analysis.stamp_gaps(holed, 26.0) == [(11.02, 16.02)]
    assert analysis.stamp_gaps(t[:2202], 26.0) == [(22.02, 26.0)]  # the tail lost
    assert analysis.stamp_gaps(t[:2202], 22.02) == []  # a flight that ended there
    gaps = analysis.stamp_gaps(t[:1], 26.0)
    assert len(gaps) == 1 and np.isnan(gaps[0][0]) and gaps[0][1] == 26.0


def test_split_bag_writer_roundtrip(tmp_path):
    ts = make_typestore()
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Float64 as F

    clock = {'t': 0.0}
    w = SplitBagWriter(tmp_path / 'bag', ts, 1.0, clock=lambda: clock['t'])
    w.add_topic('/a', 'std_msgs/msg/Float64')
    with pytest.raises(ValueError, match='unknown'):
        w.add_topic('/b', 'nope_msgs/msg/X')
    for i in range(10):
        clock['t'] = i * 0.35
        w.write('/a', i * 1000, ts.serialize_cdr(F(data=float(i)), 'std_msgs/msg/Float64'))
    w.close()
    got = [(topic, m.data) for topic, _, _, m in read_messages(tmp_path / 'bag')]
    assert got == [('/a', float(i)) for i in range(10)]
    assert len(list((tmp_path / 'bag').glob('*.mcap'))) == 4
    with pytest.raises(ValueError, match='not empty'):
        SplitBagWriter(tmp_path / 'bag', ts)


def test_split_bag_survives_sigkill(tmp_path):
    bag = tmp_path / 'bag'
    code = textwrap.dedent(f"""
        import time, sys
        from flap_controller.core.bagio import SplitBagWriter, make_typestore
        from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Float64 as F
        ts = make_typestore()
        w = SplitBagWriter({str(bag)!r}, ts, 0.2)
        w.add_topic('/a', 'std_msgs/msg/Float64')
        i = 0
        while True:
            w.write('/a', i * 1000, ts.serialize_cdr(F(data=float(i)), 'std_msgs/msg/Float64'))
            if i == 50:
                print('ready', flush=True)
            i += 1
            time.sleep(0.002)
    """)
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == b'ready'
        time.sleep(1.0)
    finally:
        proc.kill()
        proc.wait()
    values = [m.data for _, _, _, m in read_messages(bag)]
    assert len(values) > 100
    assert values == [float(i) for i in range(len(values))]  # a prefix, in order, no gap


def test_ramp_steps_toward_the_goal_and_lands_on_it():
    from flap_controller.core.ramp import ramp_next

    v, path = 15.0, []
    while v != 8.0:
        v = ramp_next(v, 8.0, 1.0)
        path.append(v)
    assert path == [14.0, 13.0, 12.0, 11.0, 10.0, 9.0, 8.0]
    assert ramp_next(11.0, 11.4, 1.0) == 11.4 and ramp_next(11.0, 13.0, 0.0) == 13.0
    assert ramp_next(9.6, 12.0, 1.0) == pytest.approx(10.6)
    for args, text in (((11.0, math.nan, 1.0), 'goal_mps=nan must be finite'),
                       ((11.0, 12.0, -1.0), 'step_mps=-1.0 must be >= 0')):
        with pytest.raises(ValueError, match=text):
            ramp_next(*args)
    with pytest.raises(ValueError, match=r'ramp_step_mps=-1.0 outside'):
        ControllerConfig(ramp_step_mps=-1.0)
