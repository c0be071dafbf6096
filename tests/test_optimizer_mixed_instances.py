"""One run mixing instances it starts (``--instances N``) with running ones
(``--instances-namespaces``): what the command passes on, and a running instance that is missing.

The run itself, managed and remote instances side by side on two network namespaces, is
tests/test_optimizer_netns.py.
"""

import argparse
import os
import subprocess
import sys
import time

import pytest
import yaml

FLAP = [sys.executable, '-m', 'flap_pipeline.cli']
SPEC = {'algorithm': {'population': 12, 'generations': 3, 'initial_population': 'seeded'},
        'protocol': {'duration_s': 3.0, 'window_s': 1.0},
        'runs': {'experiments': ['max_speed'], 'runs': 1, 'master_seed': 5},
        'evaluation': {'backend': 'ros', 'instances': 3}}


@pytest.mark.ros
@pytest.mark.parametrize(('extra', 'namespaces', 'expected'), [
    (['--instances', '2', '--instances-namespaces', '/a,/b'], ['/a', '/b'], 2),
    # namespaces alone: none started beside them, whatever the spec's evaluation.instances
    (['--instances-namespaces', '/a'], ['/a'], None),
    # no namespaces: the spec's (or --instances') count, as before
    (['--instances', '2'], None, None),
    ([], None, None),
])
def test_instances_beside_namespaces_reach_the_ros_backend(tmp_path, monkeypatch, extra,
                                                           namespaces, expected):
    import flap_optimizer.ros_session as ros_session
    from flap_optimizer.commands import register_optimize

    parser = argparse.ArgumentParser()
    register_optimize(parser.add_subparsers())
    calls = []
    monkeypatch.setattr(ros_session, 'run_with_ros',
                        lambda config, out, **kw: calls.append((config, kw)) or [])
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC))
    args = parser.parse_args(['optimize', '--config', str(spec), '--out',
                              str(tmp_path / 'out'), *extra])
    assert args.func(args) == 0
    (config, kw), = calls
    assert kw['namespaces'] == namespaces
    assert kw['instances'] == expected
    assert config.evaluation.instances == (2 if '--instances' in extra else 3)


@pytest.mark.ros
def test_a_missing_running_instance_is_reported_within_the_wait_and_the_started_one_stops(
        tmp_path):
    """``--instances 1`` beside a namespace nobody serves: the one-line error comes after
    ``--server-wait``, whether or not the started instance is up by then, and that instance
    is stopped with the run."""
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC))
    missing = f'/nothing_here_{os.getpid()}/sim0'
    start = time.monotonic()
    proc = subprocess.Popen([*FLAP, 'optimize', '--config', str(spec), '--out',
                             str(tmp_path / 'out'), '--instances', '1',
                             '--instances-namespaces', missing, '--server-wait', '1.5'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    elapsed = time.monotonic() - start
    left = subprocess.run(['pgrep', '-f', f'__ns:=/flap_{proc.pid}/'], capture_output=True,
                          text=True).stdout.split()
    for pid in left:
        os.kill(int(pid), 9)
    assert proc.returncode == 1, stderr
    assert 'Traceback' not in stderr + stdout
    errors = [line for line in stderr.splitlines() if 'error' in line]
    assert len(errors) == 1, stderr
    assert missing in errors[0] and 'within 1.5 s' in errors[0]
    assert 'given by --instances-namespaces' in errors[0]
    assert left == [], 'the sim instance started beside it outlived the run'
    assert elapsed < 30.0
