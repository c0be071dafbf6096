"""What crosses the wire is checked: bad answers from sim instances are instance failures.

Four hostile EvaluateKinematics servers (NaN speed, infinite power, an unknown status, one
result short) and one real ``sim`` node serve one ros-backend run. Each hostile server gets a
chunk, is retired, and its chunk is evaluated again by the real sim: the archive holds every
individual exactly once, all finite, all from the real sim, equal to the local backend's.
"""

import logging
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from flap_optimizer.core.archive import read_csv_columns
from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.config import config_from_mapping
from flap_optimizer.core.experiment import run_all

HELPER = Path(__file__).resolve().parent / 'helpers' / 'hostile_sim.py'
SPEC = {'algorithm': {'population': 12, 'generations': 3, 'initial_population': 'seeded'},
        'protocol': {'duration_s': 3.0, 'window_s': 1.0},
        'runs': {'experiments': ['max_speed'], 'runs': 1, 'master_seed': 5},
        # the real sim is "already running" to the backend: allow for its start-up
        'evaluation': {'backend': 'ros', 'chunk_size': 2, 'goal_timeout_s': 240.0,
                       'server_wait_s': 120.0}}
#: Each hostile mode and the failure the optimizer must log for it.
HOSTILE = {'nan_speed': 'speed is nan', 'inf_power': 'power is inf',
           'unknown_status': 'status 7 is not one of', 'short': '1 results for 2 individuals'}
FLOAT_COLUMNS = ('speed_mps', 'power_w', 'net_power_w', 'altitude_change_m', 'violation')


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


@pytest.mark.ros
@pytest.mark.slow
def test_bad_answers_are_instance_failures_and_their_chunks_are_redispatched(tmp_path, caplog):
    from flap_optimizer.ros_session import run_with_ros
    from flap_sim.orchestrator import NodeProcess, ros_environment

    root = f'/wire{os.getpid()}'
    hostile_ns = {mode: f'{root}/{mode}' for mode in HOSTILE}
    real_ns = f'{root}/real'
    env = ros_environment(log_dir=tmp_path / 'ros_log')
    procs = [subprocess.Popen([sys.executable, str(HELPER), ns, mode,
                               str(tmp_path / f'{mode}.goals')],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for mode, ns in hostile_ns.items()]
    real = NodeProcess('sim', ['--ros-args', '-r', f'__ns:={real_ns}',
                               '-p', 'publish_state:=false', '-p', 'evaluation_threads:=1'],
                       env=env, log_path=tmp_path / 'real_sim.log')
    caplog.set_level(logging.WARNING, logger='flap_optimizer.ros_backend')
    try:
        real.start()
        # hostile instances first: each gets one of the first chunks
        run_with_ros(config_from_mapping(SPEC), tmp_path / 'ros', resume=False,
                     namespaces=[*hostile_ns.values(), real_ns])
    finally:
        _stop(procs)
        real.stop()
    # every hostile server was sent a real chunk ...
    for mode in HOSTILE:
        assert (tmp_path / f'{mode}.goals').read_text().split() == ['2'], mode
    # ... answered it badly, was retired for it, and its chunk went elsewhere
    failures = [r.getMessage() for r in caplog.records if 'failed (' in r.getMessage()]
    assert len(failures) == len(HOSTILE), failures
    for mode, text in HOSTILE.items():
        assert any(hostile_ns[mode] in f and 'bad answer' in f and text in f
                   for f in failures), (mode, failures)
    run = tmp_path / 'ros' / 'max_speed' / 'run0'
    archive = read_csv_columns(run / 'archive.csv')
    assert len(archive['instance']) == 36  # 3 generations of 12, each individual exactly once
    assert set(archive['instance']) == {real_ns.strip('/')}
    for name in FLOAT_COLUMNS:
        assert all(math.isfinite(float(v)) for v in archive[name]), name
    cfg = config_from_mapping(dict(SPEC, evaluation={'backend': 'local'}))
    run_all(cfg, tmp_path / 'local', LocalBackend(1))
    ref = read_csv_columns(tmp_path / 'local' / 'max_speed' / 'run0' / 'archive.csv')
    archive.pop('instance')
    ref.pop('instance')
    assert archive == ref
    assert (run / 'front.csv').read_text() == (
        tmp_path / 'local' / 'max_speed' / 'run0' / 'front.csv').read_text()
