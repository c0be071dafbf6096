"""Experiment specs: shipped files load, malformed ones fail with the field named."""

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
    assert cfg.algorithm.population * cfg.algorithm.generations < 5000


@pytest.mark.parametrize('data, words', [
    ({'algorithm': {'population': 2}}, 'algorithm.population'),
    ({'algorithm': {'popsize': 2}}, 'unknown key algorithm.popsize'),
    ({'algorithms': {}}, 'unknown key algorithms'),
    ({'runs': {'experiments': ['fast']}}, 'runs.experiments'),
    ({'protocol': {'window_s': 100.0}}, 'window_s'),
    ({'evaluation': {'backend': 'mpi'}}, 'evaluation.backend'),
    ({'algorithm': {'crossover_prob': 1.5}}, 'algorithm.crossover_prob'),
    ([1, 2], 'mapping'),
])
def test_malformed_spec_names_the_field(data, words):
    with pytest.raises(ValueError, match=words.replace('.', r'\.')):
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
