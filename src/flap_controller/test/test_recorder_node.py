"""The recorder node against a publisher process: clean stop (SIGINT), SIGKILL recovery, and
a stop while behind a fast publisher."""

import signal
import subprocess
import sys
import textwrap
import time

import pytest
from rosbags.highlevel import AnyReader

from flap_controller.core.bagio import make_typestore, read_messages
from flap_sim.orchestrator import NodeProcess, ros_environment, wait_until

pytestmark = pytest.mark.ros

PUBLISHER = textwrap.dedent("""
    import rclpy
    from flap_msgs.msg import FlightState, WingKinematics
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('pub')
    fs = node.create_publisher(FlightState, 'flight_state', 100)
    od = node.create_publisher(Odometry, 'odom', 100)
    ds = node.create_publisher(Float64, '/desired_speed', 10)
    wk = node.create_publisher(WingKinematics, 'active_kinematics',
                               QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    wk.publish(WingKinematics(period=0.25, dihedral_amplitude=0.5))
    state = {'i': 0}
    def tick():
        i = state['i']
        m = FlightState()
        m.header.stamp.sec, m.header.stamp.nanosec = i // 100, (i % 100) * 10_000_000
        m.x, m.vx, m.z = 0.11 * i, 11.0, 100.0
        m.joint_angles = [0.1, 0.2, float(i)]
        m.reason = f'n{i}'
        fs.publish(m)
        o = Odometry()
        o.header.stamp = m.header.stamp
        o.twist.twist.linear.x = float(i)
        od.publish(o)
        if i % 50 == 0:
            ds.publish(Float64(data=11.0 + i))
        state['i'] = i + 1
    node.create_timer(0.005, tick)
    try:
        rclpy.spin(node)
    except BaseException:
        pass
""")

TOPICS = "topics:=['/flight_state','/odom','/desired_speed','/active_kinematics','/absent']"


@pytest.fixture
def publisher(tmp_path):
    env = ros_environment()
    proc = subprocess.Popen([sys.executable, '-c', PUBLISHER], env=env,
                            stdout=open(tmp_path / 'pub.log', 'wb'), stderr=subprocess.STDOUT)
    yield env
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _recorder(tmp_path, env, bag, split):
    # split_perod_s: a misspelt parameter, which must be named in a warning
    return NodeProcess('recorder', ['--ros-args', '-p', f'output:={bag}', '-p', TOPICS,
                                    '-p', f'split_period_s:={split}', '-p',
                                    'split_perod_s:=9.0'], env=env,
                       log_path=tmp_path / 'recorder.log')


def _bag_contents(bag):
    """Read the bag with rosbags' own AnyReader (not the project's reader): the per-topic
    counts listed in metadata.yaml and the odom and flight_state sequence numbers read."""
    listed, odom, state = {}, [], []
    with AnyReader([bag], default_typestore=make_typestore()) as reader:
        for conn in reader.connections:
            listed[conn.topic] = listed.get(conn.topic, 0) + conn.msgcount
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/odom':
                odom.append(msg.twist.twist.linear.x)
            elif conn.topic == '/flight_state':
                state.append(msg.joint_angles[2])
    return listed, odom, state


def _assert_holds_what_was_published(bag, at_least):
    """Every message published between the first and the last one recorded is in the bag,
    once, in order, and the counts listed in metadata.yaml are those of the messages read."""
    listed, odom, state = _bag_contents(bag)
    assert len(odom) >= at_least and len(state) >= at_least, (len(odom), len(state))
    for seq in (odom, state):  # the publisher numbers its messages 0, 1, 2, ...
        assert seq == [float(i) for i in range(int(seq[0]), int(seq[0]) + len(seq))]
    assert listed['/odom'] == len(odom) and listed['/flight_state'] == len(state)


def _wait_recording(rec, n_topics=4):
    ok = wait_until(lambda: rec.log_text().count('recording /') >= n_topics
                    or not rec.running(), 30.0)
    assert ok and rec.running(), rec.log_text()
    assert 'unknown parameter(s) ignored: split_perod_s (known: output,' in rec.log_text()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_closes_a_complete_bag(tmp_path, publisher, sig):
    bag = tmp_path / 'bag'
    rec = _recorder(tmp_path, publisher, bag, 0.5).start()
    try:
        _wait_recording(rec)
        time.sleep(1.5)
    finally:
        rec.process.send_signal(sig)
        assert rec.process.wait(timeout=15) == 0, rec.log_text()
    assert 'bag closed' in rec.log_text()
    types, counts, last = {}, {}, {}
    for topic, msgtype, _, msg in read_messages(bag):
        types[topic] = msgtype
        counts[topic] = counts.get(topic, 0) + 1
        last[topic] = msg
    assert types == {'/flight_state': 'flap_msgs/msg/FlightState',
                     '/odom': 'nav_msgs/msg/Odometry',
                     '/desired_speed': 'std_msgs/msg/Float64',
                     '/active_kinematics': 'flap_msgs/msg/WingKinematics'}
    assert counts['/flight_state'] > 50 and counts['/odom'] > 50
    assert counts['/active_kinematics'] == 1  # latched, received although published before
    fs = last['/flight_state']
    i = int(fs.joint_angles[2])
    assert fs.reason == f'n{i}' and fs.vx == 11.0 and fs.x == pytest.approx(0.11 * i)
    assert last['/active_kinematics'].period == 0.25
    assert not list(bag.glob('.open_*'))
    _assert_holds_what_was_published(bag, 150)  # 1.5 s at 200 Hz, less discovery


def test_sigkill_leaves_a_readable_bag(tmp_path, publisher):
    bag = tmp_path / 'bag'
    rec = _recorder(tmp_path, publisher, bag, 0.3).start()
    try:
        _wait_recording(rec)
        time.sleep(2.0)
    finally:
        rec.kill()
    values = [m.twist.twist.linear.x for topic, _, _, m in read_messages(bag)
              if topic == '/odom']
    assert len(values) > 100  # at least the closed files (all but the last 0.3 s)
    assert values == sorted(values)
    _assert_holds_what_was_published(bag, 100)


BURST = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.duration import Duration
    from flap_msgs.msg import FlightState
    n, marker, RATE = int(sys.argv[1]), sys.argv[2], float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node('burst')
    pub = node.create_publisher(FlightState, 'flight_state', n)
    while pub.get_subscription_count() < 1:
        time.sleep(0.05)
    time.sleep(1.0)  # the recorder's reader matches this writer too
    m = FlightState()
    start = time.monotonic()
    for i in range(n):  # RATE messages/s
        m.header.stamp.sec, m.header.stamp.nanosec = i // 100, (i % 100) * 10_000_000
        m.joint_angles = [0.0, 0.0, float(i)]
        pub.publish(m)
        if i % 70 == 69:
            time.sleep(max(0.0, start + (i + 1) / RATE - time.monotonic()))
    acked = pub.wait_for_all_acked(Duration(seconds=30))
    open(marker, 'w').write('acked' if acked else 'not acknowledged in 30 s')
    # Gone by itself, as a stopped sim is: a SIGTERM from the test could land in rclpy.spin's
    # start-up and be lost (once in CI the first one was, and the burst lingered past 10 s).
    node.destroy_node()
    rclpy.shutdown()
""")


#: Fast DDS writer profile: a heartbeat every 10 ms (default 3 s), so that the recorder's reader
#: acknowledges the burst as soon as it has received it, long before the recorder has written it.
QUICK_ACKS = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="quick_acks" is_default_profile="true">
    <times><heartbeatPeriod><sec>0</sec><nanosec>10000000</nanosec></heartbeatPeriod></times>
  </data_writer>
</profiles>
"""


def test_a_recorder_behind_its_publisher_writes_everything_before_closing(tmp_path):
    """A burst of 3000 messages at 20,000/s (a lockstep sim's state comes at ~7000/s; both
    faster than the recorder writes), acknowledged by the recorder's reader; the publisher gone
    (it leaves once acknowledged, as the sim is stopped before the recorder) and the recorder
    stopped at once: all of it is in the bag. With a 1000-deep history the oldest unread
    messages were dropped (1372 written); without the drain at shutdown, those received and not
    yet written (1589; 2652 on host D)."""
    n, env, bag, marker = 3_000, ros_environment(), tmp_path / 'bag', tmp_path / 'acked'
    rec = NodeProcess('recorder', ['--ros-args', '-p', f'output:={bag}', '-p',
                                   "topics:=['/flight_state']"], env=env,
                      log_path=tmp_path / 'recorder.log').start()
    (tmp_path / 'quick_acks.xml').write_text(QUICK_ACKS)
    pub_env = {**env, 'FASTRTPS_DEFAULT_PROFILES_FILE': str(tmp_path / 'quick_acks.xml')}
    pub = subprocess.Popen([sys.executable, '-c', BURST, str(n), str(marker), '20000'],
                           env=pub_env, stdout=open(tmp_path / 'pub.log', 'wb'),
                           stderr=subprocess.STDOUT)
    try:
        assert pub.wait(timeout=60) == 0, (tmp_path / 'pub.log').read_text()
        assert marker.read_text() == 'acked', (tmp_path / 'pub.log').read_text()
        rec.process.send_signal(signal.SIGINT)  # at once: the recorder is still writing
        assert rec.process.wait(timeout=15) == 0, rec.log_text()
    finally:
        rec.stop()
        pub.kill()  # a no-op once it has left
        pub.wait()
    seq = [m.joint_angles[2] for _, _, _, m in read_messages(bag)]
    assert seq == [float(i) for i in range(n)], (len(seq), seq[:1], seq[-1:])
    assert 'stopping: wrote ' in rec.log_text()


@pytest.mark.parametrize('setting,expected', [(None, 'EventsExecutor'),
                                              ('single', 'SingleThreadedExecutor')])
def test_the_recorder_spins_on_the_events_executor_unless_told_not_to(tmp_path, setting,
                                                                       expected):
    """The recorder takes every state message of a flight: it spins on rclpy's EventsExecutor
    (flap_sim.ros_util), and ``FLAP_EXECUTOR=single`` puts it back on the
    SingleThreadedExecutor; either way it stops on SIGINT and closes its bag."""
    env = ros_environment()
    if setting is not None:
        env = {**env, 'FLAP_EXECUTOR': setting}
    bag = tmp_path / 'bag'
    rec = NodeProcess('recorder', ['--ros-args', '-p', f'output:={bag}', '-p',
                                   "topics:=['/flight_state']"], env=env,
                      log_path=tmp_path / 'recorder.log').start()
    try:
        assert wait_until(lambda: 'spinning on ' in rec.log_text(), 30.0), rec.log_text()
        assert f'spinning on {expected}\n' in rec.log_text()
    finally:
        assert rec.stop() == 0, rec.log_text()
    assert (bag / 'metadata.yaml').exists()
