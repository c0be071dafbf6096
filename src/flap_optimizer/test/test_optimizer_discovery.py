"""Discovery defaults of the optimizer's participants, and instances that cannot be found.

The suite's conftest sets LOCALHOST discovery and a domain for every test, so these tests take
those settings away from a child process (or the process) and look at what the project's own
code sets.
"""

import json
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
        'evaluation': {'backend': 'ros', 'instances': 1}}
#: Prints, as JSON, what prepare_ros_environment leaves for the optimizer's own participant and
#: for the sim instances it starts, and the domain an rclpy context then really joins.
PROBE = """
import json, os, rclpy
from flap_optimizer.ros_environment import instance_environment, prepare_ros_environment
note = prepare_ros_environment()
rclpy.init()
domain = rclpy.get_default_context().get_domain_id()
rclpy.try_shutdown()
inst = instance_environment(domain)
print(json.dumps({'note': note, 'context_domain': domain,
                  'range': os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'),
                  'domain': os.environ.get('ROS_DOMAIN_ID'),
                  'instance_range': inst.get('ROS_AUTOMATIC_DISCOVERY_RANGE'),
                  'instance_domain': inst.get('ROS_DOMAIN_ID')}))
"""


def _env_without(*names, **values):
    env = {k: v for k, v in os.environ.items() if k not in names}
    env.update(values)
    return env


def _probe(env):
    out = subprocess.run([sys.executable, '-c', PROBE], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.ros
def test_unset_range_and_domain_become_localhost_and_the_logged_default():
    from flap_optimizer.ros_environment import DEFAULT_DOMAIN_ID

    assert 1 <= DEFAULT_DOMAIN_ID <= 101
    got = _probe(_env_without('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                              'ROS_LOCALHOST_ONLY'))
    assert got['range'] == got['instance_range'] == 'LOCALHOST'
    assert got['domain'] == got['instance_domain'] == str(DEFAULT_DOMAIN_ID)
    assert got['context_domain'] == DEFAULT_DOMAIN_ID  # not a silent 0
    assert f'using ROS domain {DEFAULT_DOMAIN_ID}' in got['note']
    # an empty variable counts as unset, as it does for ROS
    got = _probe(_env_without(ROS_AUTOMATIC_DISCOVERY_RANGE='', ROS_DOMAIN_ID=''))
    assert got['range'] == got['instance_range'] == 'LOCALHOST'
    assert got['context_domain'] == DEFAULT_DOMAIN_ID


@pytest.mark.ros
def test_a_range_and_domain_the_user_set_are_kept():
    got = _probe(_env_without(ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', ROS_DOMAIN_ID='0'))
    assert got['range'] == got['instance_range'] == 'SUBNET'
    assert got['domain'] == got['instance_domain'] == '0'
    assert got['context_domain'] == 0
    assert got['note'] is None


@pytest.mark.parametrize('value', ['abc', '102', '-1'])
def test_a_malformed_domain_is_refused_naming_the_variable_and_range(monkeypatch, value):
    from flap_optimizer.ros_environment import domain_id

    monkeypatch.setenv('ROS_DOMAIN_ID', value)
    with pytest.raises(ValueError, match=r'ROS_DOMAIN_ID.*\[0, 101\]'):
        domain_id()


@pytest.mark.ros
@pytest.mark.slow
def test_flap_optimize_starts_its_sim_instances_with_localhost_discovery(tmp_path):
    """``flap optimize`` with no discovery range set: its managed sim process gets LOCALHOST
    (read from /proc/PID/environ while it runs) and the run completes."""
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC))
    env = _env_without('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOCALHOST_ONLY')
    proc = subprocess.Popen([*FLAP, 'optimize', '--config', str(spec), '--out',
                             str(tmp_path / 'out')], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    seen: dict[str, str] = {}
    try:
        deadline = time.monotonic() + 120
        while not seen and proc.poll() is None and time.monotonic() < deadline:
            found = subprocess.run(['pgrep', '-f', f'__ns:=/flap_{proc.pid}/'],
                                   capture_output=True, text=True).stdout.split()
            for pid in found:
                try:
                    raw = open(f'/proc/{pid}/environ', 'rb').read()  # noqa: SIM115
                except OSError:
                    continue
                seen = dict(item.split('=', 1) for item in raw.decode().split('\0')
                            if '=' in item)
            time.sleep(0.05)
        text, _ = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert seen, 'no managed sim process seen'
    assert seen.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
    assert seen.get('ROS_DOMAIN_ID') == os.environ['ROS_DOMAIN_ID']
    assert proc.returncode == 0, text


@pytest.mark.ros
def test_an_instance_that_is_not_found_is_one_line_within_the_wait(tmp_path):
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC))
    missing = f'/nothing_here_{os.getpid()}/sim0'
    start = time.monotonic()
    out = subprocess.run([*FLAP, 'optimize', '--config', str(spec), '--out',
                          str(tmp_path / 'out'), '--instances-namespaces', missing,
                          '--server-wait', '1.5'],
                         capture_output=True, text=True, timeout=120)
    elapsed = time.monotonic() - start
    assert out.returncode == 1, out.stderr
    assert 'Traceback' not in out.stderr + out.stdout
    errors = [line for line in out.stderr.splitlines() if 'error' in line]
    assert len(errors) == 1, out.stderr
    line = errors[0]
    for what in (missing, 'within 1.5 s', 'ROS_DOMAIN_ID', os.environ['ROS_DOMAIN_ID'],
                 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'namespace', 'server_wait_s'):
        assert what in line, (what, line)
    assert elapsed < 30.0  # python and rclpy start-up, then 1.5 s: not 120 silent seconds


@pytest.mark.parametrize('value', [0.0, -1.0, 4000.0])
def test_server_wait_is_validated_naming_the_field_and_range(value):
    from flap_optimizer.core.config import config_from_mapping

    with pytest.raises(ValueError, match=r'evaluation\.server_wait_s.*\[0\.1, 3600\]'):
        config_from_mapping({'evaluation': {'server_wait_s': value}})


def test_server_wait_flag_out_of_range_is_one_line_exit_2(tmp_path):
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC))
    out = subprocess.run([*FLAP, 'optimize', '--config', str(spec), '--out',
                          str(tmp_path / 'out'), '--server-wait', '0'],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert 'evaluation.server_wait_s' in out.stderr and '[0.1, 3600]' in out.stderr
    assert 'Traceback' not in out.stderr
