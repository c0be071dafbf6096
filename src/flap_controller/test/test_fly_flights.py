"""``flap fly``'s flight runner without DDS: its environment, its interruption, its errors,
its disturbances' parsing and checks."""

import os
import re
import signal
import threading
import time

import pytest

pytest.importorskip('flap_msgs')

from flap_controller import fly  # noqa: E402
from flap_controller.fly import (  # noqa: E402
    FlightsInterrupted,
    FlightSpec,
    describe,
    parse_disturbances,
    run_flights,
)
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


def _disturbed(tmp_path, texts, duration_s=26.0):
    return FlightSpec(name='d', out_dir=tmp_path / 'd', model=tmp_path / 'model.yaml',
                      schedule=[(0.0, 13.0)], duration_s=duration_s,
                      disturbances=parse_disturbances(texts))


def test_disturbances_parse_in_time_order_with_the_missing_values_zero(tmp_path):
    spec = _disturbed(tmp_path, ['12:-2,', '8:3:0:0.3', '0:0:1.5'])
    assert [(d.t_s, d.headwind_mps, d.updraft_mps, d.pitch_rate_kick_radps)
            for d in spec.disturbances] == [(0.0, 0.0, 1.5, 0.0), (8.0, 3.0, 0.0, 0.3),
                                            (12.0, -2.0, 0.0, 0.0)]
    assert [describe(d) for d in spec.disturbances] == [
        't=0 s: updraft 1.5 m/s', 't=8 s: headwind 3 m/s, pitch-rate kick 0.3 rad/s',
        't=12 s: headwind -2 m/s']
    assert _disturbed(tmp_path, []).disturbances == []
    for text in ('8', '8:x', '1:2:3:4:5', '8:3;9:1'):
        with pytest.raises(ValueError, match=r'T:HEADWIND\[:UPDRAFT\[:KICK\]\]'):
            parse_disturbances([text])


@pytest.mark.parametrize('text, message', [
    ('26:1', 't_s=26.0 outside the allowed range [0, 26) s (the flight lasts 26 s)'),
    ('-0.5:1', 't_s=-0.5 outside the allowed range [0, 26)'),
    ('nan:1', 't_s=nan must be a finite number in [0, 26)'),
    ('8:10.5', 'at t_s=8: headwind_mps=10.5 outside the allowed range [-10, 10]'),
    ('8:0:-5.5', 'at t_s=8: updraft_mps=-5.5 outside the allowed range [-5, 5]'),
    ('8:0:0:inf', 'at t_s=8: pitch_rate_kick_radps=inf must be a finite number in [-3, 3]'),
    ('8:-inf', 'headwind_mps=-inf must be a finite number in [-10, 10]'),
])
def test_a_bad_disturbance_is_refused_naming_the_field_and_the_range(tmp_path, text, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        _disturbed(tmp_path, ['4:1', text])


def _constant_model(tmp_path):
    """A model.yaml that flies one gait at every speed (11-15 m/s)."""
    from flap_controller.core.gait_model import GaitModel, ParameterModel
    from flap_controller.core.gait_model_file import save_gait_model

    genes = {'dihedral_amplitude_rad': 0.22, 'period_s': 0.26, 'inner_twist_offset_rad': 0.0,
             'inner_twist_amplitude_rad': 0.0, 'inner_twist_phase': 0.7,
             'outer_twist_offset_rad': 0.0, 'outer_twist_amplitude_rad': 0.13,
             'outer_twist_phase': 0.38}
    units = {'period_s': 's', 'inner_twist_phase': '1', 'outer_twist_phase': '1'}
    model = tmp_path / 'model.yaml'
    save_gait_model(GaitModel((11.0, 15.0), {n: ParameterModel(0, (v,), units.get(n, 'rad'))
                                             for n, v in genes.items()}), model)
    return model


def test_flap_fly_refuses_a_bad_disturbance_before_any_node_starts(tmp_path, monkeypatch,
                                                                  capsys):
    from flap_pipeline.cli import main as flap_main

    model = _constant_model(tmp_path)

    def no_flights(*args, **kwargs):
        raise AssertionError('nodes started')

    monkeypatch.setattr(fly, 'run_flights', no_flights)
    base = ['fly', '--model', str(model), '--out', str(tmp_path / 'out')]
    for extra, message in (
            (['--speeds', '13', '--duration', '26', '--disturb', '8:3', '--disturb', '26:1'],
             't_s=26.0 outside the allowed range [0, 26)'),
            (['--schedule', '0:11,5:13', '--disturb', '8:3:0:0.3,25:1'],  # lasts 5 + 20 s
             't_s=25.0 outside the allowed range [0, 25)'),
            (['--speeds', '13', '--disturb', '8:0:6'],
             'updraft_mps=6.0 outside the allowed range [-5, 5]'),
            (['--speeds', '13', '--disturb', '8:three'], "--disturb item '8:three'")):
        assert flap_main(base + extra) == 2, extra
        assert message in capsys.readouterr().err, extra


def test_flap_fly_puts_its_flights_in_the_domains_asked_for(tmp_path, monkeypatch, capsys):
    """``--domain-id N``: the flights fly in N, N+1, ...; a block that does not fit in 1-101 is
    refused naming the option and its range, before any node starts."""
    from flap_pipeline.cli import main as flap_main

    model = _constant_model(tmp_path)
    flown = []

    def record(specs, jobs):
        flown.append([s.domain_id for s in specs])
        raise ValueError('recorded')  # no nodes: the command reports it and exits 2

    monkeypatch.setattr(fly, 'run_flights', record)
    base = ['fly', '--model', str(model), '--out', str(tmp_path / 'out')]
    assert flap_main(base + ['--speeds', '11,13,15', '--domain-id', '40']) == 2
    assert flap_main(base + ['--schedule', '0:11,5:13', '--domain-id', '101']) == 2
    assert flown == [[40, 41, 42], [101]]
    capsys.readouterr()
    assert flap_main(base + ['--speeds', '11,13,15', '--domain-id', '100']) == 2
    assert flap_main(base + ['--schedule', '0:11,5:13', '--domain-id', '0']) == 2
    err = capsys.readouterr().err
    assert '--domain-id=100 outside the allowed range [1, 99] for 3 flights' in err
    assert '--domain-id=0 outside the allowed range [1, 101] for 1 flight ' in err
    assert len(flown) == 2
    assert flap_main(base + ['--speeds', '11,13']) == 2  # default: a block at random
    assert len(flown[-1]) == 2 and flown[-1][1] == flown[-1][0] + 1
