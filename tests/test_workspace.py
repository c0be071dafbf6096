"""Workspace foundation: the flap CLI, messages across processes, and a colcon build."""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def test_flap_help_lists_subcommands():
    out = subprocess.run([str(BIN / 'flap'), '--help'], capture_output=True, text=True, check=True)
    for name in ('evaluate', 'bench', 'optimize', 'resume', 'analyze', 'fly', 'bag-analyze'):
        assert name in out.stdout, f'{name} missing from flap --help'


def test_node_executables_are_installed():
    for name in ('sim', 'optimizer', 'controller', 'recorder', 'flap'):
        assert (BIN / name).exists(), name


@pytest.mark.ros
def test_flight_state_crosses_processes():
    import rclpy

    from flap_msgs.msg import FlightState

    topic = f'/test_flight_state_{os.getpid()}'
    script = ROOT / 'tests' / 'helpers' / 'flight_state_publisher.py'
    child = subprocess.Popen([sys.executable, str(script), topic, '5'])
    rclpy.init()
    try:
        node = rclpy.create_node('flight_state_listener')
        got: list = []
        node.create_subscription(FlightState, topic, got.append, 10)
        deadline = time.monotonic() + 30.0
        while len(got) < 5 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        assert child.wait(timeout=30) == 0
    assert [m.x for m in got] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert all(m.z == -1.5 and m.vx == 11.0 for m in got)
    assert list(got[2].joint_angles) == [0.1, 0.2, 0.3]
    assert got[4].reason == 'message 4' and got[0].header.frame_id == 'world'


@pytest.mark.slow
def test_colcon_builds_the_workspace(tmp_path):
    colcon = BIN / 'colcon'
    venv = Path(sys.prefix)
    env = dict(os.environ)
    env['PATH'] = f'{BIN}{os.pathsep}{env["PATH"]}'
    env['AMENT_PREFIX_PATH'] = str(venv)
    env['CMAKE_PREFIX_PATH'] = str(venv)
    src = tmp_path / 'src'
    shutil.copytree(ROOT / 'src', src, ignore=shutil.ignore_patterns(
        '__pycache__', '*.egg-info', 'build', '*.nbi', '*.nbc'))
    result = subprocess.run(
        [str(colcon), '--log-base', str(tmp_path / 'log'), 'build', '--base-paths', str(src),
         '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install'),
         '--cmake-args', f'-DPython3_EXECUTABLE={sys.executable}', '-DBUILD_TESTING=OFF'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    install = tmp_path / 'install'
    assert (install / 'flap_sim' / 'lib' / 'flap_sim' / 'sim').exists()
    assert (install / 'flap_optimizer' / 'lib' / 'flap_optimizer' / 'optimizer').exists()
    assert (install / 'flap_controller' / 'lib' / 'flap_controller' / 'controller').exists()
    assert (install / 'flap_controller' / 'lib' / 'flap_controller' / 'recorder').exists()
    assert (install / 'flap_pipeline' / 'lib' / 'flap_pipeline' / 'flap').exists()
    for pkg in ('flap_msgs', 'flap_sim', 'flap_optimizer', 'flap_controller', 'flap_pipeline'):
        index = install / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
        assert index.exists(), index
        assert (install / pkg / 'share' / pkg / 'package.xml').exists()
    assert (install / 'flap_sim' / 'share' / 'flap_sim' / 'config' /
            'fastdds_fast_discovery.xml').exists()
    assert list((install / 'flap_msgs').rglob('_flight_state.py')), 'python messages missing'
