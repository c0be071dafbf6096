"""Failover with the real sim node: a managed ``sim`` process SIGKILLed mid-run is replaced and
the run completes with every individual exactly once; a goal that never finishes is given up
after ``evaluation.goal_timeout_s`` and its chunk is evaluated by another instance.
"""

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from helpers.procs import processes_with

from flap_optimizer.core.archive import read_csv_columns
from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.config import config_from_mapping
from flap_optimizer.core.experiment import run_all

HELPERS = Path(__file__).resolve().parent / 'helpers'
POP = 12
SPEC = {'algorithm': {'population': POP, 'generations': 3, 'initial_population': 'seeded'},
        'protocol': {'duration_s': 3.0, 'window_s': 1.0},
        'runs': {'experiments': ['max_speed'], 'runs': 1, 'master_seed': 5},
        'evaluation': {'backend': 'ros', 'chunk_size': 2, 'goal_timeout_s': 120.0}}


def _local_reference(tmp_path, spec):
    cfg = config_from_mapping(dict(spec, evaluation={'backend': 'local'}))
    run_all(cfg, tmp_path / 'local', LocalBackend(1))
    run = tmp_path / 'local' / 'max_speed' / 'run0'
    cols = read_csv_columns(run / 'archive.csv')
    cols.pop('instance')
    return run, cols


def _messages(caplog):
    return [r.getMessage() for r in caplog.records]


@pytest.mark.ros
@pytest.mark.slow  # 10-16 s on an idle 2-core machine, 25-50 s under load
def test_killed_managed_sim_is_replaced_and_every_individual_evaluated_once(tmp_path, caplog):
    """One managed sim, SIGKILLed by its PID once generation 1 is archived: the run can only
    finish through a replacement instance (sim1), which the backend starts and admits."""
    from flap_optimizer.ros_session import run_with_ros

    root = f'/flap_{os.getpid()}/'
    archive = tmp_path / 'ros' / 'max_speed' / 'run0' / 'archive.csv'
    killed: list[int] = []

    def killer():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if archive.exists() and len(archive.read_text().splitlines()) > POP:
                pids = processes_with(f'__ns:={root}sim0')
                if pids:
                    for pid in pids:
                        os.kill(pid, signal.SIGKILL)
                    killed.extend(pids)
                    return
            time.sleep(0.005)

    caplog.set_level(logging.INFO, logger='flap_optimizer.ros_backend')
    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    cfg = config_from_mapping(dict(SPEC, evaluation=dict(SPEC['evaluation'], instances=1)))
    try:
        run_with_ros(cfg, tmp_path / 'ros', resume=False)
    finally:
        thread.join(timeout=5)
        left = processes_with(f'__ns:={root}')
        for pid in left:
            os.kill(pid, signal.SIGKILL)
    assert killed, 'sim0 was never killed'
    assert left == [], 'a managed sim outlived the run'
    messages = _messages(caplog)
    sim0, sim1 = f'{root}sim0', f'{root}sim1'
    assert any(f'sim instance {sim0} failed (process exited with code -9)' in m
               for m in messages), messages
    assert any(f'sim instance {sim1} started to replace {sim0}' in m for m in messages)
    assert any(f'sim instance {sim1} (replacement) is in service' in m for m in messages)
    cols = read_csv_columns(archive)
    instances = cols.pop('instance')
    assert len(instances) == 3 * POP  # each individual exactly once
    assert set(instances[:POP]) == {sim0.strip('/')}
    assert set(instances[POP:]) <= {sim0.strip('/'), sim1.strip('/')}
    assert instances[-1] == sim1.strip('/')  # the replacement evaluated the rest
    ref, ref_cols = _local_reference(tmp_path, SPEC)
    assert cols == ref_cols
    assert (archive.parent / 'front.csv').read_text() == (ref / 'front.csv').read_text()


@pytest.mark.ros
@pytest.mark.slow  # 10-16 s on an idle 2-core machine, 25-50 s under load
def test_a_goal_that_never_finishes_times_out_and_its_chunk_goes_elsewhere(tmp_path, caplog):
    """A stalled instance (goal accepted, never finished) and a real ``sim`` node: the backend
    gives the stalled goal up after goal_timeout_s and the real sim evaluates its chunk."""
    from flap_optimizer.ros_session import run_with_ros
    from flap_sim.orchestrator import NodeProcess, ros_environment

    timeout_s = 10.0
    root = f'/stall{os.getpid()}'
    stall_ns, real_ns = f'{root}/stalled', f'{root}/real'
    env = ros_environment(log_dir=tmp_path / 'ros_log')
    goals = tmp_path / 'stalled.goals'
    stalled = subprocess.Popen([sys.executable, str(HELPERS / 'stalling_sim.py'), stall_ns,
                                str(goals)], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    real = NodeProcess('sim', ['--ros-args', '-r', f'__ns:={real_ns}',
                               '-p', 'publish_state:=false', '-p', 'evaluation_threads:=1'],
                       env=env, log_path=tmp_path / 'real_sim.log')
    spec = dict(SPEC, algorithm=dict(SPEC['algorithm'], generations=2),
                evaluation=dict(SPEC['evaluation'], goal_timeout_s=timeout_s,
                                server_wait_s=120.0))
    caplog.set_level(logging.WARNING, logger='flap_optimizer.ros_backend')
    t0 = time.monotonic()
    try:
        real.start()
        run_with_ros(config_from_mapping(spec), tmp_path / 'ros', resume=False,
                     namespaces=[stall_ns, real_ns])
    finally:
        stalled.kill()
        stalled.wait()
        real.stop()
    elapsed = time.monotonic() - t0
    assert goals.read_text().split() == ['2']  # the stalled instance was sent one chunk
    failures = [m for m in _messages(caplog) if 'failed (' in m]
    assert failures == [f'sim instance {stall_ns} failed (goal timed out after '
                        f'{timeout_s:.0f} s); its chunk goes to another instance'], failures
    assert elapsed >= timeout_s
    cols = read_csv_columns(tmp_path / 'ros' / 'max_speed' / 'run0' / 'archive.csv')
    instances = cols.pop('instance')
    assert len(instances) == 2 * POP and set(instances) == {real_ns.strip('/')}
    _, ref_cols = _local_reference(tmp_path, spec)
    assert cols == ref_cols
