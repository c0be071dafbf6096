"""``flap fly``'s flight runner without DDS: its environment, its interruption, its errors."""

import os
import signal
import threading
import time

import pytest

pytest.importorskip('flap_msgs')

from flap_controller.fly import FlightsInterrupted, FlightSpec, run_flights  # noqa: E402
from flap_sim.orchestrator import prepare_own_environment  # noqa: E402

RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'


def specs(tmp_path, n):
    return [FlightSpec(name=f'f{i}', out_dir=tmp_path / f'f{i}', model=tmp_path / 'model.yaml',
                       schedule=[(0.0, 11.0)], duration_s=1.0) for i in range(n)]


def test_prepare_environment_defaults_to_localhost_and_keeps_the_users_choice():
    env = {}
    prepare_own_environment(env)
    assert env[RANGE] == 'LOCALHOST'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_fast_discovery.xml')
    mine = {RANGE: 'SUBNET', 'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}
    prepare_own_environment(mine)
    assert mine == {RANGE: 'SUBNET', 'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}


@pytest.mark.parametrize('user', [None, 'SUBNET'])
def test_flights_see_the_discovery_default_before_rclpy_init(tmp_path, monkeypatch, user):
    if user is None:
        monkeypatch.delenv(RANGE, raising=False)
    else:
        monkeypatch.setenv(RANGE, user)
    seen = []

    def fly(spec, stop):
        seen.append(os.environ.get(RANGE))
        return spec.bag

    assert run_flights(specs(tmp_path, 2), 2, fly) == [s.bag for s in specs(tmp_path, 2)]
    assert seen == [user or 'LOCALHOST'] * 2


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_every_running_flight_and_starts_no_other(tmp_path, sig):
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    started, cleaned = [], []

    def fly(spec, stop):  # like Flight: its wait loop checks the flag, finally stops nodes
        started.append(spec.name)
        try:
            while not stop.is_set():
                time.sleep(0.01)
            raise RuntimeError('interrupted')
        finally:
            time.sleep(0.2)  # stopping the nodes takes a while; a second signal meanwhile
            cleaned.append(spec.name)

    timer = threading.Timer(0.3, os.kill, (os.getpid(), sig))
    second = threading.Timer(0.4, os.kill, (os.getpid(), sig))
    timer.start()
    second.start()
    try:
        with pytest.raises(FlightsInterrupted, match='interrupted'):
            run_flights(specs(tmp_path, 4), 2, fly)
    finally:
        timer.cancel()
        second.cancel()
    assert sorted(started) == ['f0', 'f1'] and sorted(cleaned) == ['f0', 'f1']
    assert {s: signal.getsignal(s) for s in before} == before  # handlers restored


def test_a_failed_flight_is_raised_after_the_flights_beside_it_end(tmp_path):
    started, ended = [], []

    def fly(spec, stop):
        started.append(spec.name)
        if spec.name == 'f0':
            raise RuntimeError('sim did not start')
        time.sleep(0.3)
        ended.append(spec.name)
        return spec.bag

    with pytest.raises(RuntimeError, match='sim did not start'):
        run_flights(specs(tmp_path, 3), 2, fly)
    assert 'f1' in ended and sorted(ended) == sorted(set(started) - {'f0'})  # none left running
