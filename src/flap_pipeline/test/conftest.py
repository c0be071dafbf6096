"""A real tiny run of the paper's protocol, published: shared by the publish and report tests.

The run is ``flap optimize --config <paper.yaml with 3 s flights> --backend local --population
12 --generations 3 --runs 2``: the paper's operators and both experiments, with a seeded
initial population and flights short enough (and an altitude band wide enough, as in
test_optimizer_run) that both experiments have a front after three generations, which the
analysis needs.
"""

from pathlib import Path

import pytest
import yaml

from flap_pipeline.cli import main

PAPER_YAML = Path(__file__).resolve().parents[2] / 'flap_optimizer' / 'config' / 'paper.yaml'


def tiny_paper_run(root: Path) -> Path:
    """``flap optimize`` on the paper's config with 3 s flights; return its output dir."""
    cfg = yaml.safe_load(PAPER_YAML.read_text())
    cfg['protocol'].update(duration_s=3.0, window_s=1.0, altitude_band_m=2.0)
    cfg['algorithm']['initial_population'] = 'seeded'
    spec = root / 'tiny_paper.yaml'
    spec.write_text(yaml.safe_dump(cfg))
    out = root / 'optimize'
    assert main(['optimize', '--config', str(spec), '--backend', 'local', '--instances', '2',
                 '--population', '12', '--generations', '3', '--runs', '2',
                 '--out', str(out)]) == 0
    return out


@pytest.fixture(scope='session')
def published(tmp_path_factory):
    """(the run's output directory, the directory ``flap publish`` wrote)."""
    root = tmp_path_factory.mktemp('paper')
    source = tiny_paper_run(root)
    to = root / 'docs' / 'results' / 'paper'
    assert main(['publish', str(source), '--to', str(to)]) == 0
    return source, to
