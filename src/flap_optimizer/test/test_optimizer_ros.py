"""The ros backend: same seed -> same results as local; a killed instance loses nothing."""

import os
import subprocess
import sys
import time

import pytest

from flap_optimizer.core.archive import read_csv_columns
from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.config import config_from_mapping
from flap_optimizer.core.experiment import run_all

SPEC = {'algorithm': {'population': 12, 'generations': 3, 'initial_population': 'seeded'},
        'protocol': {'duration_s': 3.0, 'window_s': 1.0},
        'runs': {'experiments': ['max_speed'], 'runs': 1, 'master_seed': 5},
        'evaluation': {'backend': 'ros', 'chunk_size': 2, 'goal_timeout_s': 60.0}}

#: A stand-in EvaluateKinematics server (evaluate_batch behind the action), for testing the
#: backend independently of the sim node. ``delay`` slows each goal (to kill it mid-run).
FAKE_SERVER = """
import sys, time
import numpy as np
import rclpy
from rclpy.action import ActionServer
from flap_msgs.action import EvaluateKinematics
from flap_msgs.msg import EvaluationResult
from flap_sim.core.batch import evaluate_batch
from flap_sim.core.protocol import EvaluationProtocol
from flap_optimizer.convert import MSG_FIELDS
STATUS = {'ok': 0, 'not_level': 1, 'invalid': 2}
def execute(handle):
    g = handle.request
    genes = np.array([[getattr(k, f) for f in MSG_FIELDS] for k in g.individuals]).reshape(-1, 8)
    p = g.protocol
    proto = EvaluationProtocol(p.duration, p.window, p.dt, p.initial_speed, p.altitude_band)
    time.sleep(float(sys.argv[2]))
    res = evaluate_batch(genes, proto, threads=1)
    handle.succeed()
    return EvaluateKinematics.Result(results=[EvaluationResult(
        speed=r.speed_mps, power=r.power_w, net_power=r.net_power_w,
        altitude_change=r.altitude_change_m, altitude_band=r.altitude_band_m, window=r.window_s,
        violation=float(r.violation), status=STATUS[r.status], reason=r.reason,
        sim_time=r.sim_time_s, wall_time=r.wall_time_s) for r in res])
rclpy.init()
node = rclpy.create_node('fake_sim', namespace=sys.argv[1])
server = ActionServer(node, EvaluateKinematics, 'evaluate', execute)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


def _start_fakes(tmp_path, names, delay):
    script = tmp_path / 'fake_sim.py'
    script.write_text(FAKE_SERVER)
    return [subprocess.Popen([sys.executable, str(script), ns, str(delay)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for ns in names]


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _local_reference(tmp_path):
    cfg = config_from_mapping(dict(SPEC, evaluation={'backend': 'local'}))
    run_all(cfg, tmp_path / 'local', LocalBackend(1))
    return tmp_path / 'local' / 'max_speed' / 'run0'


def _strip_instance(path):
    cols = read_csv_columns(path)
    cols.pop('instance')
    return cols


@pytest.mark.ros
def test_ros_backend_equals_local_and_survives_a_killed_instance(tmp_path):
    from flap_optimizer.ros_session import run_with_ros

    ns = [f'/t{os.getpid()}/a', f'/t{os.getpid()}/b']
    procs = _start_fakes(tmp_path, ns, delay=0.15)
    try:
        import threading

        def killer():  # kill the first instance once the run is under way
            archive = tmp_path / 'ros' / 'max_speed' / 'run0' / 'archive.csv'
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                if archive.exists() and len(archive.read_text().splitlines()) > 13:
                    procs[0].kill()
                    return
                time.sleep(0.01)

        t = threading.Thread(target=killer, daemon=True)
        t.start()
        run_with_ros(config_from_mapping(SPEC), tmp_path / 'ros', resume=False, namespaces=ns)
        t.join()
    finally:
        _stop(procs)
    assert procs[0].returncode is not None
    ref = _local_reference(tmp_path)
    run = tmp_path / 'ros' / 'max_speed' / 'run0'
    assert (run / 'front.csv').read_text() == (ref / 'front.csv').read_text()
    assert _strip_instance(run / 'archive.csv') == _strip_instance(ref / 'archive.csv')
    instances = read_csv_columns(run / 'archive.csv')['instance']
    assert len(instances) == 36  # each individual exactly once
    assert set(instances) == {n.strip('/') for n in ns}
    late = instances[24:]  # generation 3: only the surviving instance
    assert set(late) == {ns[1].strip('/')}


@pytest.mark.ros
@pytest.mark.slow
def test_managed_sim_instances_equal_local(tmp_path):
    from flap_optimizer.ros_session import run_with_ros

    cfg = config_from_mapping(dict(SPEC, evaluation={'backend': 'ros', 'instances': 2}))
    run_with_ros(cfg, tmp_path / 'ros', resume=False)
    ref = _local_reference(tmp_path)
    run = tmp_path / 'ros' / 'max_speed' / 'run0'
    assert (run / 'front.csv').read_text() == (ref / 'front.csv').read_text()
    assert _strip_instance(run / 'archive.csv') == _strip_instance(ref / 'archive.csv')


@pytest.mark.ros
@pytest.mark.slow
def test_optimizer_executable_publishes_generations_and_writes_the_run(tmp_path):
    """The ``optimizer`` node as its own process: it starts its sim instance, publishes each
    generation on /optimizer/generation, writes the run (= the local backend's) and exits 0."""
    import rclpy
    import yaml
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from flap_msgs.msg import Generation
    from flap_sim.orchestrator import NodeProcess, ros_environment

    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(dict(SPEC, evaluation={'backend': 'ros', 'chunk_size': 2})))
    env = ros_environment(log_dir=tmp_path / 'ros_log')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('optimizer_watcher', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    seen = []
    node.create_subscription(Generation, '/optimizer/generation', seen.append, 10)
    optimizer = NodeProcess('optimizer', [
        '--ros-args', '-p', f'config_file:={spec}', '-p', f'out_dir:={tmp_path / "out"}',
        '-p', 'instances:=1'], env=env, log_path=tmp_path / 'optimizer.log')
    try:
        optimizer.start()
        deadline = time.monotonic() + 180
        while optimizer.running() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(20):  # messages still in flight when it exited
            executor.spin_once(timeout_sec=0.01)
        # the code it exited with by itself; None if it still runs (stop() would answer for
        # it: the code of its SIGINT handling)
        rc = optimizer.process.poll() if optimizer.process is not None else None
    finally:
        optimizer.stop(timeout_s=10)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
    assert rc is not None, 'the optimizer did not exit by itself within 180 s'
    assert rc == 0, optimizer.log_text()[-3000:]
    assert [m.generation for m in seen] == [1, 2, 3], optimizer.log_text()[-3000:]
    assert all(len(m.genes) == 12 * 8 for m in seen)
    ref = _local_reference(tmp_path)
    run = tmp_path / 'out' / 'max_speed' / 'run0'
    assert (run / 'front.csv').read_text() == (ref / 'front.csv').read_text()
    assert len(read_csv_columns(run / 'archive.csv')['instance']) == 36


def test_optimizer_executable_without_out_dir_exits_2_naming_it(tmp_path):
    from flap_sim.orchestrator import NodeProcess, ros_environment

    proc = NodeProcess('optimizer', ['--ros-args', '-p', 'config_file:=x.yaml'],
                       env=ros_environment(log_dir=tmp_path / 'ros_log'),
                       log_path=tmp_path / 'optimizer.log').start()
    assert proc.process is not None
    assert proc.process.wait(timeout=60) == 2
    assert 'out_dir' in proc.log_text()


@pytest.mark.ros
@pytest.mark.slow
def test_ctrl_c_stops_cleanly(tmp_path):
    """SIGINT mid-run: exit 130 with the resume command, no traceback, no sim left running,
    the generations done so far recorded (resuming is tested in test_optimizer_resume)."""
    import signal

    import yaml

    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(dict(
        SPEC, algorithm=dict(SPEC['algorithm'], generations=400),
        evaluation={'backend': 'ros', 'instances': 1})))
    out = tmp_path / 'out'
    flap = [sys.executable, '-m', 'flap_pipeline.cli']
    proc = subprocess.Popen([*flap, 'optimize', '--config', str(spec), '--out', str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    archive = out / 'max_speed' / 'run0' / 'archive.csv'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (
            archive.exists() and len(archive.read_text().splitlines()) > 30):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    text, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, text
    assert f'flap resume {out}' in text and 'Traceback' not in text, text
    left = subprocess.run(['pgrep', '-f', f'__ns:=/flap_{proc.pid}/'], capture_output=True,
                          text=True)
    assert left.stdout.strip() == '', left.stdout  # the managed sim instance was stopped
    assert len(read_csv_columns(archive)['generation']) >= 24
