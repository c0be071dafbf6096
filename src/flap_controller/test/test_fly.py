"""``flap fly`` and ``flap bag-analyze`` end to end with the real sim, controller and recorder."""

import csv
import sys

import numpy as np
import pytest

from flap_controller.core.bagio import read_messages
from flap_pipeline.cli import main as flap_main
from flap_sim.orchestrator import ros_environment

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture
def model_path(tmp_path):
    sys.path.insert(0, str(__import__('pathlib').Path(__file__).parent))
    from test_controller_node import make_model

    path = tmp_path / 'model.yaml'
    make_model(path)
    return path


def _joint_motion(bag):
    rows = [(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, *m.joint_angles,
             *m.joint_rates) for topic, _, _, m in read_messages(bag)
            if topic == '/flight_state']
    return np.array(rows)


def _positions(bag):
    """(stamp, x) of every valid /flight_state message of a bag, in time order."""
    rows = sorted((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.x)
                  for topic, _, _, m in read_messages(bag)
                  if topic == '/flight_state' and m.status == 0)
    return np.array(rows).T


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_fly_schedule_then_bag_analyze(tmp_path, model_path, mode):
    out = tmp_path / 'sched'
    rc = flap_main(['fly', '--model', str(model_path), '--schedule', '0:11,1:15',
                    '--duration', '2.5', '--window', '0.5', '--out', str(out), '--mode', mode])
    assert rc == 0
    for name in ('transitions.csv', 'transitions.md', 'transitions.png'):
        assert (out / name).stat().st_size > 0
    with open(out / 'transitions.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r['desired_mps']) for r in rows] == [11.0, 15.0]
    assert all(r['mean_mps'] != 'n/a' for r in rows)
    bag = out / 'flights' / 'schedule' / 'bag'
    topics = {t for t, _, _, _ in read_messages(bag)}
    assert {'/flight_state', '/odom', '/desired_speed', '/active_kinematics',
            '/model_speed'} <= topics
    periods = [m.period for t, _, _, m in read_messages(bag) if t == '/active_kinematics']
    assert len(set(periods)) == 2, periods  # the switch to the 15 m/s gait happened in flight
    a = _joint_motion(bag)
    assert a[-1, 0] >= 2.4
    a = a[a[:, 0] > 0.05]  # the first command sets the joints at t = 0 (the sim's reset pose)
    step = np.abs(np.diff(a[:, 1:4], axis=0))
    rate = np.maximum(np.abs(a[1:, 4:7]), np.abs(a[:-1, 4:7]))
    dt = np.diff(a[:, 0])[:, None]
    assert np.all(step <= rate * dt * 1.05 + 5e-3), step.max(axis=0)  # continuous motion
    again = tmp_path / 'again'
    assert flap_main(['bag-analyze', str(bag), '--out', str(again), '--window', '0.5']) == 0
    with open(again / 'transitions.csv') as fh:
        rows2 = list(csv.DictReader(fh))
    # bag-analyze takes the command times recorded in the bag (>= the nominal schedule times,
    # less a few /clock periods by which the recorder's clock may lag the publisher's)
    assert [r['desired_mps'] for r in rows2] == [r['desired_mps'] for r in rows]
    for a, b in zip(rows, rows2, strict=True):
        assert float(b['t_command_s']) >= float(a['t_command_s']) - 0.05
        assert abs(float(a['mean_mps']) - float(b['mean_mps'])) < 1.0


def test_fly_speed_table_parallel(tmp_path, model_path):
    out = tmp_path / 'table'
    rc = flap_main(['fly', '--model', str(model_path), '--speeds', '11,20', '--duration', '2',
                    '--window', '1', '--out', str(out), '--closed-loop', '--jobs', '2'])
    assert rc == 0
    with open(out / 'speed_table.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r['desired_mps']) for r in rows] == [11.0, 20.0]
    for r in rows:
        desired, mean = float(r['desired_mps']), float(r['mean_mps'])
        # the table's speed is what the bag holds: delta x / delta t of /flight_state over
        # the window that ends at the duration, recomputed here without the analysis code
        t, x = _positions(out / 'flights' / f'v{desired:g}' / 'bag')
        window = float(r['window_s'])
        assert 0.5 < window <= 1.0, window  # whole wingbeats within --window
        x0, x1 = np.interp([2.0 - window, 2.0], t, x)
        assert mean == pytest.approx((x1 - x0) / window, abs=2e-3)
        assert float(r['abs_error_pct']) == pytest.approx(
            abs(mean - desired) / desired * 100.0, abs=0.01)
    md = (out / 'speed_table.md').read_text()
    assert '17.61' in md and '11.23' in md
    assert (out / 'speed_traces.png').stat().st_size > 0
    one = tmp_path / 'one'
    bag = out / 'flights' / 'v20' / 'bag'
    assert flap_main(['bag-analyze', str(bag), '--out', str(one), '--window', '1',
                      '--end', '2']) == 0  # fly's window ends at the duration
    assert (one / 'speed_table.csv').read_text().splitlines()[1] == \
        (out / 'speed_table.csv').read_text().splitlines()[2]


def test_fly_rejects_bad_arguments(tmp_path, model_path, capsys):
    assert flap_main(['fly', '--model', str(tmp_path / 'none.yaml'), '--out',
                      str(tmp_path)]) == 2
    assert flap_main(['fly', '--model', str(model_path), '--schedule', '5:11', '--out',
                      str(tmp_path)]) == 2
    assert 'first step must be at time 0' in capsys.readouterr().err


def test_flap_fly_spins_its_node_on_the_events_executor(tmp_path):
    """`flap fly`'s own node takes every /clock and /flight_state message of its flights:
    it spins on rclpy's EventsExecutor (flap_sim.ros_util.events_executor)."""
    import threading

    import rclpy

    from flap_controller.fly import Flight, FlightSpec

    spec = FlightSpec('probe', tmp_path, tmp_path / 'model.yaml', [(0.0, 11.0)], 1.0,
                      domain_id=int(ros_environment()['ROS_DOMAIN_ID']))
    flight = Flight(spec, threading.Event())
    flight._open()
    try:
        assert type(flight.executor).__name__ == 'EventsExecutor'
    finally:
        flight.node.destroy_node()
        flight.executor.shutdown()
        rclpy.try_shutdown(context=flight.ctx)
