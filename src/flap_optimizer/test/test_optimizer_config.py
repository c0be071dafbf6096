"""Experiment specs: shipped files load, malformed ones fail with the field named."""

import re
from pathlib import Path

import pytest

from flap_optimizer.core.config import ExperimentConfig, config_from_mapping, load_config
from flap_optimizer.core.seeding import run_seed

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_paper_spec_is_the_paper_protocol():
    cfg = load_config(CONFIG / 'paper.yaml')
    assert cfg.algorithm.population == 500 and cfg.algorithm.generations == 1000
    assert cfg.runs.runs == 3 and cfg.runs.experiments == ('max_speed', 'min_speed')
    assert (cfg.algorithm.crossover_eta, cfg.algorithm.mutation_eta) == (10.0, 15.0)
    assert cfg.algorithm.mutation_prob_var == 0.1
    assert cfg.protocol.duration_s == 60.0 and cfg.protocol.window_s == 20.0
    assert cfg == ExperimentConfig()  # the dataclass defaults are the paper's


def test_demo_spec_loads():
    cfg = load_config(CONFIG / 'demo.yaml')
    # a demo: each experiment well under the paper's 500,000 evaluations per run
    assert cfg.algorithm.population * cfg.algorithm.generations <= 20_000
    assert cfg.algorithm.initial_population == 'seeded' and not cfg.algorithm.seed_gaits


def test_seed_gaits_need_a_seeded_population_and_a_path():
    ok = ExperimentConfig().with_overrides(algorithm__initial_population='seeded',
                                           algorithm__seed_gaits='families.csv')
    assert ok.algorithm.seed_gaits == 'families.csv'
    with pytest.raises(ValueError, match='seed_gaits needs algorithm.initial_population: '
                                         'seeded'):
        ExperimentConfig().with_overrides(algorithm__seed_gaits='families.csv')
    only = ok.with_overrides(algorithm__seed_experiments=['min_speed'])
    assert only.algorithm.seed_experiments == ('min_speed',)
    assert config_from_mapping(only.to_dict()) == only  # round trip through plain data
    with pytest.raises(ValueError, match="algorithm.seed_experiments='fast' not one of"):
        ok.with_overrides(algorithm__seed_experiments=['fast'])
    with pytest.raises(ValueError, match='algorithm.seed_gaits=3 must be a file path'):
        ExperimentConfig().with_overrides(algorithm__initial_population='seeded',
                                          algorithm__seed_gaits=3)


@pytest.mark.parametrize('data, words', [
    ({'algorithm': {'population': 2}}, 'algorithm.population'),
    ({'algorithm': {'popsize': 2}}, 'algorithm: unknown key(s) popsize; allowed: '),
    ({'algorithms': {}}, 'experiment spec: unknown key(s) algorithms; allowed: aircraft, '),
    ({'runs': {'experiments': ['fast']}}, 'runs.experiments'),
    ({'protocol': {'window_s': 100.0}}, 'window_s'),
    ({'evaluation': {'backend': 'mpi'}}, 'evaluation.backend'),
    ({'algorithm': {'crossover_prob': 1.5}}, 'algorithm.crossover_prob'),
    ([1, 2], 'mapping'),
])
def test_malformed_spec_names_the_field(data, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        config_from_mapping(data)


def test_bad_yaml_file_is_a_clear_error(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('algorithm: [population: 3\n')
    with pytest.raises(ValueError, match='not valid YAML'):
        load_config(path)
    with pytest.raises(ValueError, match='does not exist'):
        load_config(tmp_path / 'missing.yaml')


def test_run_seeds_are_spawned_from_the_master_seed():
    seeds = {run_seed(1, e, k) for e in ('max_speed', 'min_speed') for k in range(3)}
    assert len(seeds) == 6
    assert run_seed(1, 'min_speed', 2) == run_seed(1, 'min_speed', 2)
    assert run_seed(1, 'min_speed', 2) != run_seed(2, 'min_speed', 2)


@pytest.mark.parametrize('section, key, bad, words', [
    ('algorithm', 'crossover_prob', float('nan'), 'algorithm.crossover_prob=nan must be a finite '
     'number in [0, 1]'),
    ('algorithm', 'mutation_eta', float('inf'), 'algorithm.mutation_eta=inf must be a finite'),
    ('algorithm', 'crossover_prob', True, 'algorithm.crossover_prob=True must be a finite'),
    ('algorithm', 'population', True, 'algorithm.population=True must be an integer in '
     '[4, 100000]'),
    ('algorithm', 'population', 12.5, 'algorithm.population=12.5 must be an integer'),
    ('runs', 'runs', 0, 'runs.runs=0 outside the allowed range [1, 1000]'),
    ('evaluation', 'goal_timeout_s', 0.5, 'evaluation.goal_timeout_s=0.5 outside the allowed '
     'range [1, 86400]'),
    ('hypervolume', 'power_ref_w', float('nan'), 'hypervolume.power_ref_w=nan must be a finite'),
    ('protocol', 'dt_s', True, 'protocol.dt_s=True must be a finite number'),
    ('protocol', 'duration_s', float('inf'), 'protocol.duration_s=inf must be a finite number'),
])
def test_nan_inf_and_bools_are_refused_naming_field_and_range(section, key, bad, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        config_from_mapping({section: {key: bad}})


def test_integer_fields_accept_whole_floats_and_store_ints():
    cfg = config_from_mapping({'algorithm': {'population': 12.0}, 'runs': {'runs': 2.0}})
    assert cfg.algorithm.population == 12 and type(cfg.algorithm.population) is int
    assert type(cfg.runs.runs) is int
