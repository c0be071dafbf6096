"""A bag read error is one line naming the bag, the topic and the message index; no traceback."""

import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from flap_controller.core.analysis import load_flight, read_flight, stamp_gaps
from flap_controller.core.bagio import make_typestore, read_messages

STATE = 'flap_msgs/msg/FlightState'
FLOAT = 'std_msgs/msg/Float64'


def _state(ts, t_s: float, vx: float):
    cls = ts.types[STATE]
    time_cls = ts.types['builtin_interfaces/msg/Time']
    header = ts.types['std_msgs/msg/Header'](
        stamp=time_cls(sec=int(t_s), nanosec=int(round((t_s % 1) * 1e9))), frame_id='world')
    return cls(header=header, x=vx * t_s, z=0.0, vx=vx, vz=0.0, pitch=0.0, pitch_rate=0.0,
               airspeed=vx, angle_of_attack=0.0, joint_angles=np.zeros(3),
               joint_rates=np.zeros(3), positive_power=1.0, net_power=1.0, energy=0.0,
               status=0, reason='')


def _write_bag(path, corrupt_at: int | None, n: int = 4):
    """An MCAP bag: /desired_speed once, then ``n`` FlightState messages, one truncated."""
    ts = make_typestore()
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        speed = writer.add_connection('/desired_speed', FLOAT, typestore=ts)
        state = writer.add_connection('/flight_state', STATE, typestore=ts)
        writer.write(speed, 1, ts.serialize_cdr(ts.types[FLOAT](data=11.0), FLOAT))
        for i in range(n):
            raw = bytes(ts.serialize_cdr(_state(ts, 0.5 * i, 11.0), STATE))
            if i == corrupt_at:
                raw = raw[:len(raw) // 3]  # truncated CDR
            writer.write(state, 1000 + i, raw)
    return path


def test_a_good_bag_reads_whole(tmp_path):
    bag = _write_bag(tmp_path / 'good', corrupt_at=None)
    got = [(topic, getattr(m, 'vx', None)) for topic, _, _, m in read_messages(bag)]
    assert got == [('/desired_speed', None)] + [('/flight_state', 11.0)] * 4
    assert load_flight(bag).vx_mps.tolist() == [11.0] * 4


def test_a_corrupt_message_is_one_line_naming_bag_topic_and_index(tmp_path):
    bag = _write_bag(tmp_path / 'bad', corrupt_at=2)
    seen = []
    with pytest.raises(ValueError) as err:
        for topic, _, _, _ in read_messages(bag):
            seen.append(topic)
    assert seen == ['/desired_speed', '/flight_state', '/flight_state']  # those before it
    msg = str(err.value)
    assert '\n' not in msg
    assert str(bag) in msg and 'message 2 on topic /flight_state' in msg, msg
    assert 'does not decode' in msg and STATE in msg


def test_bag_analyze_on_a_corrupt_message_exits_2_with_one_line(tmp_path):
    bag = _write_bag(tmp_path / 'bad', corrupt_at=1)
    done = subprocess.run([sys.executable, '-m', 'flap_pipeline.cli', 'bag-analyze', str(bag),
                           '--out', str(tmp_path / 'out'), '--window', '0.5'],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in done.stderr, done.stderr
    assert lines[0].startswith(f"flap bag-analyze: error: bag '{bag}': message 1 on topic "
                               '/flight_state'), lines[0]
    assert not (tmp_path / 'out' / 'speed_table.md').exists()


def test_a_damaged_bag_file_is_one_line(tmp_path):
    bag = _write_bag(tmp_path / 'damaged', corrupt_at=None)
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])  # no footer, no summary: cut mid-chunk
    with pytest.raises(ValueError) as err:
        list(read_messages(bag))
    msg = str(err.value)
    assert '\n' not in msg and str(bag) in msg, msg


KIN = 'flap_msgs/msg/WingKinematics'


def _report(ts, period: float, since_s: float):
    """An ``active_kinematics`` report of a gait flown from ``since_s`` (0: unstamped)."""
    stamp = ts.types['builtin_interfaces/msg/Time'](sec=int(since_s),
                                                     nanosec=int(round((since_s % 1) * 1e9)))
    return ts.types[KIN](
        dihedral_amplitude=0.2, period=period, inner_twist_offset=0.0, inner_twist_amplitude=0.0,
        inner_twist_phase=0.0, outer_twist_offset=0.0, outer_twist_amplitude=0.0,
        outer_twist_phase=0.0, stamp=stamp)


def _gait_bag(path, reports):
    """Four FlightStates 0.5 s apart, and gait reports ``(log time ns, period, since_s)``."""
    ts = make_typestore()
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        state = writer.add_connection('/flight_state', STATE, typestore=ts)
        gait = writer.add_connection('/active_kinematics', KIN, typestore=ts)
        for i in range(4):
            writer.write(state, int(0.5e9) * i, ts.serialize_cdr(_state(ts, 0.5 * i, 11.0), STATE))
        for t_ns, period, since_s in reports:
            writer.write(gait, t_ns, ts.serialize_cdr(_report(ts, period, since_s), KIN))
    return path


def test_gait_reports_logged_at_one_time_keep_their_order(tmp_path):
    """The controller can report the gait it leaves and the new one at one sim time (the
    recorder logs on the sim clock): the new one is what flies from then on."""
    # unstamped (a bag from before the stamp): the log times; the last two tie
    path = _gait_bag(tmp_path / 'tie', [(0, 0.3, 0.0), (int(1e9), 0.3, 0.0),
                                        (int(1e9), 0.23, 0.0)])
    series = load_flight(path)
    assert series.periods == [(0.0, 0.3), (1.0, 0.3), (1.0, 0.23)]  # (sorted pairs: 0.23 first)
    assert series.period_at(1.2) == 0.23


def test_a_gait_change_is_placed_at_its_stamp_not_where_the_recorder_logged_it(tmp_path):
    """The controller stamps each gait report with the sim time the gait is flown from; the
    recorder logs it on the sim clock as it last read it, which depends on scheduling (one
    flight's settling time came out 3.65 or 3.67 s)."""
    path = _gait_bag(tmp_path / 'stamped', [(0, 0.3, 0.0), (int(1.03e9), 0.23, 0.985)])
    series = load_flight(path)
    assert [p for _, p in series.periods] == [0.3, 0.23]
    assert series.periods[1][0] == pytest.approx(0.985, abs=1e-12)  # not 1.03
    assert series.period_at(1.0) == 0.23


ODOM = 'nav_msgs/msg/Odometry'


def _odom(ts, t_s: float, vx: float):
    T = ts.types
    header = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=int(t_s), nanosec=int(round((t_s % 1) * 1e9))), frame_id='world')
    pose = T['geometry_msgs/msg/PoseWithCovariance'](
        pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=vx * t_s, y=0.0, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
        covariance=np.zeros(36))
    v3 = T['geometry_msgs/msg/Vector3']
    twist = T['geometry_msgs/msg/TwistWithCovariance'](
        twist=T['geometry_msgs/msg/Twist'](linear=v3(x=vx, y=0.0, z=0.0),
                                           angular=v3(x=0.0, y=0.0, z=0.0)),
        covariance=np.zeros(36))
    return T[ODOM](header=header, child_frame_id='base_link', pose=pose, twist=twist)


def _state_and_odom_bag(path, state_status: int, corrupt_odom: bool):
    """Four FlightStates (vx 11, ``state_status``) and four Odometry (vx 9), 0.5 s apart; the
    third odometry truncated when ``corrupt_odom``."""
    ts = make_typestore()
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        state = writer.add_connection('/flight_state', STATE, typestore=ts)
        odom = writer.add_connection('/odom', ODOM, typestore=ts)
        for i in range(4):
            s = _state(ts, 0.5 * i, 11.0)
            s.status = state_status
            writer.write(state, 1000 + 2 * i, ts.serialize_cdr(s, STATE))
            raw = bytes(ts.serialize_cdr(_odom(ts, 0.5 * i, 9.0), ODOM))
            writer.write(odom, 1001 + 2 * i, raw[:len(raw) // 3] if corrupt_odom and i == 2
                         else raw)
    return path


def test_odometry_is_decoded_only_when_no_flight_state_is_ok(tmp_path):
    """The analysis reads the states; the odometry beside them (half of a flight's bag) is not
    even decoded then: a broken one does not stop the analysis of a whole flight_state."""
    series = load_flight(_state_and_odom_bag(tmp_path / 'ok', 0, corrupt_odom=True))
    assert series.source == 'flight_state' and series.vx_mps.tolist() == [11.0] * 4
    # no state OK (an invalid flight's bag): the odometry is what there is, read whole
    series = load_flight(_state_and_odom_bag(tmp_path / 'invalid', 2, corrupt_odom=False))
    assert series.source == 'odom' and series.vx_mps.tolist() == [9.0] * 4
    with pytest.raises(ValueError, match='message 2 on topic /odom'):
        load_flight(_state_and_odom_bag(tmp_path / 'both', 2, corrupt_odom=True))


def test_read_flight_gives_every_state_stamp_and_the_series_of_the_ok_ones(tmp_path):
    """``flap fly`` checks a flight's recording for gaps and takes its series from one read:
    the stamps are of every state, whatever its status (a gap is a gap), the series of the OK
    ones, as ``load_flight`` gives it."""
    ts = make_typestore()
    path = tmp_path / 'mixed'
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        state = writer.add_connection('/flight_state', STATE, typestore=ts)
        for i in range(5):
            s = _state(ts, 0.5 * i, 11.0)
            s.status = 2 if i == 4 else 0
            writer.write(state, 1000 + i, ts.serialize_cdr(s, STATE))
    stamps, series = read_flight(path)
    assert stamps.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert series is not None and series.t_s.tolist() == [0.0, 0.5, 1.0, 1.5]
    assert series.t_s.tolist() == load_flight(path).t_s.tolist()
    assert stamp_gaps(stamps, 2.0) == [] and stamp_gaps(stamps, 3.0) == [(2.0, 3.0)]
    # fewer than two samples to analyse: no series, the stamps still there
    stamps, series = read_flight(_write_bag(tmp_path / 'one', corrupt_at=None, n=1))
    assert stamps.tolist() == [0.0] and series is None
