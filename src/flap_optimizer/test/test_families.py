"""The gait-family probe (core.families) and seed gaits in the initial population."""

import csv
import json

import numpy as np
import pytest

from flap_optimizer.core.families import (
    STRATA,
    FamilySettings,
    Stratum,
    latin_hypercube,
    load_seed_gaits,
    probe_families,
    run_families,
)
from flap_optimizer.core.seeding import SEED_GAIT_SHARE, seeded_population
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import EvaluationResult


def _result(status, violation=0.0, speed=10.0):
    return EvaluationResult(speed_mps=speed, power_w=100.0, net_power_w=90.0,
                            altitude_change_m=0.0, altitude_band_m=0.5 + violation,
                            window_s=20.0, violation=violation, status=status)


class SlowFamily:
    """Level only with a dihedral amplitude above 0.7 rad and a period below 0.23 s (a corner
    only the slow-flight stratum samples densely); elsewhere violation grows with distance
    from that corner, and a gait with a negative inner twist offset crashes."""

    def __init__(self):
        self.calls = 0

    def __call__(self, genes):
        out = []
        for g in np.atleast_2d(genes):
            self.calls += 1
            if g[2] < -0.2:
                out.append(_result('invalid', 100.0, 4.0))
                continue
            miss = max(0.0, 0.7 - g[0]) + max(0.0, g[1] - 0.23)
            out.append(_result('ok', 0.0, 8.0) if miss == 0.0
                       else _result('not_level', 10.0 * miss, 10.0 + miss))
        return out


def test_strata_lie_in_the_design_box_and_the_latin_hypercube_covers_each_row():
    assert [s.name for s in STRATA] == ['box', 'glide_trim', 'slow_flight']
    rng = np.random.default_rng(0)
    for s in STRATA:
        x = latin_hypercube(s, 50, rng)
        lo, hi = np.array(s.lower), np.array(s.upper)
        assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
        # one sample in each of the 50 rows of every gene (where the gene has a range)
        for j in np.flatnonzero(hi > lo):
            rows = np.floor((x[:, j] - lo[j]) / (hi[j] - lo[j]) * 50).clip(0, 49)
            assert sorted(rows.astype(int)) == list(range(50))
    with pytest.raises(ValueError, match='outside the design box'):
        Stratum('bad', tuple(DESIGN_LOWER - 1.0), tuple(DESIGN_UPPER))


def test_level_gaits_come_first_then_the_strata_share_the_rest():
    evaluator = SlowFamily()
    outcomes = probe_families(evaluator, FamilySettings(samples_per_stratum=300, seeds=12,
                                                        seed=5))
    assert evaluator.calls == 900
    by = {o.stratum: o for o in outcomes}
    level = {k: sum(r.status == 'ok' for r in o.results) for k, o in by.items()}
    assert level['slow_flight'] > level['box'] >= 0
    chosen = [o.results[i] for o in outcomes for i in o.chosen]
    assert len(chosen) == 12
    assert all(r.status != 'invalid' for r in chosen)
    n_level = sum(level.values())
    assert sum(r.status == 'ok' for r in chosen) == min(n_level, 12)
    # the same seed gives the same probe; another seed another one
    again = probe_families(SlowFamily(), FamilySettings(samples_per_stratum=300, seeds=12,
                                                        seed=5))
    other = probe_families(SlowFamily(), FamilySettings(samples_per_stratum=300, seeds=12,
                                                        seed=6))
    assert np.array_equal(again[2].genes, by['slow_flight'].genes)
    assert not np.array_equal(other[2].genes, by['slow_flight'].genes)


def test_run_families_records_everything_and_its_seeds_open_a_population(tmp_path):
    meta = run_families(SlowFamily(), FamilySettings(samples_per_stratum=200, seeds=10,
                                                     seed=1), tmp_path)
    assert meta['evaluations'] == 600 and meta['seeds'] == 10
    assert json.loads((tmp_path / 'families.json').read_text())['seeds'] == 10
    probe = list(csv.DictReader((tmp_path / 'probe.csv').open()))
    assert len(probe) == 600 and sum(r['seed'] == 'True' for r in probe) == 10
    assert 'nan' not in (tmp_path / 'probe.csv').read_text().lower()
    seeds = load_seed_gaits(tmp_path / 'families.csv')
    assert seeds.shape == (10, 8)
    pop = seeded_population(40, 3, seed_gaits=seeds)
    k = int(SEED_GAIT_SHARE * 40)
    assert pop.shape == (40, 8)
    assert np.array_equal(pop[:k], seeds[:k])
    plain = seeded_population(40, 3)
    assert not np.array_equal(pop[:k], plain[:k])


def test_unusable_seed_files_are_refused_naming_the_file(tmp_path):
    bad = tmp_path / 'seeds.csv'
    bad.write_text('a,b\n1,2\n')
    with pytest.raises(ValueError, match='algorithm.seed_gaits: cannot read .*seeds.csv'):
        load_seed_gaits(bad)
    with pytest.raises(ValueError, match='cannot read'):
        load_seed_gaits(tmp_path / 'missing.csv')
    with pytest.raises(ValueError, match='samples_per_stratum=0'):
        FamilySettings(samples_per_stratum=0)


def test_seed_gaits_open_only_the_named_experiments_populations(tmp_path):
    from flap_optimizer.core.config import ExperimentConfig
    from flap_optimizer.core.runner import build_algorithm

    run_families(SlowFamily(), FamilySettings(samples_per_stratum=100, seeds=8, seed=2), tmp_path)
    seeds = load_seed_gaits(tmp_path / 'families.csv')
    config = ExperimentConfig().with_overrides(
        algorithm__population=40, algorithm__initial_population='seeded',
        algorithm__seed_gaits=str(tmp_path / 'families.csv'),
        algorithm__seed_experiments=['min_speed'])
    slow = build_algorithm(config, 7, 'min_speed').initialization.sampling
    fast = build_algorithm(config, 7, 'max_speed').initialization.sampling
    assert np.array_equal(slow[:8], seeds)
    assert np.array_equal(fast, seeded_population(40, 7))  # no seed gaits for max_speed


def test_extra_run_seed_mode_adds_a_seeded_run_beside_unseeded_ones(tmp_path):
    from flap_optimizer.core.backend import LocalBackend
    from flap_optimizer.core.config import ExperimentConfig
    from flap_optimizer.core.experiment import run_all
    from flap_optimizer.core.runner import build_algorithm

    run_families(SlowFamily(), FamilySettings(samples_per_stratum=100, seeds=8, seed=2), tmp_path)
    seeds = load_seed_gaits(tmp_path / 'families.csv')
    config = ExperimentConfig().with_overrides(
        algorithm__population=8, algorithm__generations=1, algorithm__initial_population='seeded',
        algorithm__seed_gaits=str(tmp_path / 'families.csv'),
        algorithm__seed_experiments=['min_speed'], algorithm__seed_mode='extra_run',
        protocol__duration_s=2.0, protocol__window_s=0.5, runs__runs=1,
        evaluation__backend='local', evaluation__threads=1)
    assert list(config.run_indices('min_speed')) == [0, 1]
    assert list(config.run_indices('max_speed')) == [0]
    ordinary = build_algorithm(config, 7, 'min_speed', 0).initialization.sampling
    extra = build_algorithm(config, 7, 'min_speed', 1).initialization.sampling
    assert np.array_equal(ordinary, seeded_population(8, 7))  # the ordinary run never sees them
    assert np.array_equal(extra[:2], seeds[:2])  # SEED_GAIT_SHARE of 8 gaits
    # the join mode (the default) keeps one run, opened by the seeds
    join = config.with_overrides(algorithm__seed_mode='join')
    assert list(join.run_indices('min_speed')) == [0]
    assert np.array_equal(build_algorithm(join, 7, 'min_speed', 0).initialization.sampling[:2],
                          seeds[:2])
    out = tmp_path / 'out'
    run_all(config, out, LocalBackend(1))
    runs = sorted(str(p.relative_to(out)) for p in out.glob('*/run*'))
    assert runs == ['max_speed/run0', 'min_speed/run0', 'min_speed/run1']
    meta = [json.loads((out / r / 'run.json').read_text()) for r in runs]
    assert [m['seed_gaits_sha256'] is not None for m in meta] == [False, False, True]
    with pytest.raises(ValueError, match="algorithm.seed_mode='both' not one of"):
        config.with_overrides(algorithm__seed_mode='both')
