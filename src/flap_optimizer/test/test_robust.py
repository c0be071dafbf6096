"""Gaits robust to their start (robustness.initial_speeds_mps): the scoring rule and a real run."""

import dataclasses

import numpy as np
import pytest

from flap_optimizer.core.archive import read_csv_columns
from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.config import RobustnessConfig, config_from_mapping
from flap_optimizer.core.experiment import run_all
from flap_optimizer.core.robust import combine, start_protocol
from flap_sim.core.batch import evaluate_batch
from flap_sim.core.kinematics import GENE_NAMES
from flap_sim.core.protocol import EvaluationResult


def _result(speed, power, status='ok', violation=0.0, reason=''):
    return EvaluationResult(speed_mps=speed, power_w=power, net_power_w=power - 1.0,
                            altitude_change_m=0.1 * speed, altitude_band_m=0.5, window_s=20.0,
                            violation=violation, status=status, reason=reason,
                            sim_time_s=60.0, wall_time_s=0.01)


STARTS = (8.0, 11.0, 16.0)


def test_level_only_when_level_from_every_start_at_one_speed():
    ok = combine([_result(11.0, 20.0), _result(11.1, 22.0), _result(10.9, 21.0)], STARTS, 0.03)
    assert ok.status == 'ok' and ok.violation == 0.0
    assert ok.speed_mps == pytest.approx(11.0) and ok.power_w == 22.0  # mean speed, worst power
    assert ok.sim_time_s == 180.0 and ok.altitude_change_m == pytest.approx(1.11)
    # one start not level: infeasible, graded by that start's violation, the start named
    one = combine([_result(11.0, 20.0), _result(11.0, 20.0, 'not_level', 2.5, 'band'),
                   _result(11.0, 20.0)], STARTS, 0.03)
    assert one.status == 'not_level' and one.violation == pytest.approx(2.5)
    assert 'from 11 m/s: band' in one.reason
    # level from every start, but at speeds 0.9 m/s apart (> 3 % of 11): infeasible, the excess
    # in m/s is the violation
    apart = combine([_result(10.6, 20.0), _result(11.0, 20.0), _result(11.5, 20.0)], STARTS,
                    0.03)
    assert apart.status == 'not_level'
    assert apart.violation == pytest.approx(0.9 - 0.03 * (33.1 / 3))
    assert 'differ by more than 3.0%' in apart.reason
    # the same speeds inside a 10 % tolerance are level
    assert combine([_result(10.6, 20.0), _result(11.0, 20.0), _result(11.5, 20.0)], STARTS,
                   0.10).status == 'ok'
    # an invalid start makes the gait invalid
    bad = combine([_result(11.0, 20.0), _result(3.0, 99.0, 'invalid', 40.0, 'stall'),
                   _result(11.0, 20.0)], STARTS, 0.03)
    assert bad.status == 'invalid' and bad.violation > 40.0 and 'stall' in bad.reason
    with pytest.raises(ValueError, match='2 results for 3 initial speeds'):
        combine([_result(11.0, 20.0)] * 2, STARTS, 0.03)


@pytest.mark.parametrize(('value', 'match'), [
    ([11.0], 'at least two different'),
    ([11.0, 11.0], 'at least two different'),
    ([8.0, 50.0], r'robustness.initial_speeds_mps=50.0 outside the allowed range \[3, 40\]'),
    ([8.0, float('nan')], 'robustness.initial_speeds_mps=nan must be a finite number'),
    ('8,11', 'must be a list of speeds'),
])
def test_bad_starts_are_refused_naming_the_field(value, match):
    with pytest.raises(ValueError, match=match):
        config_from_mapping({'robustness': {'initial_speeds_mps': value}})


def test_spec_round_trip_and_off_by_default():
    cfg = config_from_mapping({'robustness': {'initial_speeds_mps': [8, 11, 16],
                                              'speed_tolerance': 0.05}})
    assert cfg.robustness == RobustnessConfig((8.0, 11.0, 16.0), 0.05)
    assert config_from_mapping(cfg.to_dict()) == cfg
    assert not config_from_mapping({}).robustness.enabled
    with pytest.raises(ValueError, match='robustness.speed_tolerance=2'):
        config_from_mapping({'robustness': {'speed_tolerance': 2}})


ROBUST = {'algorithm': {'population': 12, 'generations': 3, 'initial_population': 'seeded'},
          'protocol': {'duration_s': 4.0, 'window_s': 1.0, 'altitude_band_m': 2.0},
          'runs': {'experiments': ['max_speed'], 'runs': 1, 'master_seed': 11},
          'evaluation': {'backend': 'local', 'threads': 2},
          'robustness': {'initial_speeds_mps': [9.0, 11.0, 14.0], 'speed_tolerance': 0.05}}


def test_a_robust_run_archives_the_combined_score_of_every_start(tmp_path):
    cfg = config_from_mapping(ROBUST)
    run_all(cfg, tmp_path, LocalBackend(2))
    archive = read_csv_columns(tmp_path / 'max_speed' / 'run0' / 'archive.csv')
    assert len(archive['status']) == 12 * 3
    genes = np.array([[float(v) for v in archive[n]] for n in GENE_NAMES]).T
    pick = np.arange(0, genes.shape[0], 5)
    flights = [evaluate_batch(genes[pick], dataclasses.replace(cfg.protocol,
                                                               initial_speed_mps=v))
               for v in cfg.robustness.initial_speeds_mps]
    single = evaluate_batch(genes[pick], cfg.protocol)  # the protocol's own 11 m/s start only
    differs = 0
    for j, i in enumerate(pick):
        want = combine([f[j] for f in flights], cfg.robustness.initial_speeds_mps, 0.05)
        assert float(archive['speed_mps'][i]) == pytest.approx(want.speed_mps, rel=1e-9)
        assert float(archive['power_w'][i]) == pytest.approx(want.power_w, rel=1e-9)
        assert archive['status'][i] == want.status
        differs += abs(single[j].speed_mps - want.speed_mps) > 1e-6
    assert differs > 0  # the score is not the one-start score



def test_the_other_starts_may_have_a_wider_band():
    cfg = config_from_mapping({'robustness': {'initial_speeds_mps': [8, 11],
                                              'altitude_band_m': 5}})
    own = start_protocol(cfg.protocol, cfg.robustness, 11.0)
    other = start_protocol(cfg.protocol, cfg.robustness, 8.0)
    assert own == cfg.protocol and own.altitude_band_m == 1.0
    assert other.altitude_band_m == 5.0 and other.initial_speed_mps == 8.0
    off = dataclasses.replace(cfg.robustness, altitude_band_m=0.0)
    assert start_protocol(cfg.protocol, off, 8.0).altitude_band_m == 1.0
