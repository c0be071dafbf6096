"""A small real run: records complete and consistent, front non-dominated and in the box."""

import json

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from flap_optimizer.bag import write_generation_bag
from flap_optimizer.core.archive import ARCHIVE_COLUMNS, BAG_NAME, read_csv_columns
from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.config import config_from_mapping
from flap_optimizer.core.experiment import run_all
from flap_optimizer.core.hypervolume import hypervolume_2d
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES

TINY = {'algorithm': {'population': 12, 'generations': 4, 'initial_population': 'seeded'},
        # a 2 m band: 3 s flights that are not yet trimmed still give both experiments a front
        'protocol': {'duration_s': 3.0, 'window_s': 1.0, 'altitude_band_m': 2.0},
        'runs': {'experiments': ['max_speed', 'min_speed'], 'runs': 1, 'master_seed': 7},
        'evaluation': {'backend': 'local', 'threads': 2}}


@pytest.fixture(scope='module')
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('run')
    cfg = config_from_mapping(TINY)
    summaries = run_all(cfg, out, LocalBackend(2), bag_writer=write_generation_bag)
    return out, cfg, summaries


def test_layout_and_archive(tiny_run):
    out, cfg, _ = tiny_run
    for exp in ('max_speed', 'min_speed'):
        d = out / exp / 'run0'
        for name in ('run.json', 'archive.csv', 'front.csv', 'hypervolume.csv',
                     'hypervolume.png', BAG_NAME):
            assert (d / name).exists(), name
        archive = read_csv_columns(d / 'archive.csv')
        assert tuple(archive) == ARCHIVE_COLUMNS
        assert len(archive['status']) == 12 * 4  # every evaluation, exactly once
        assert sorted(set(archive['generation'])) == ['1', '2', '3', '4']
        assert set(archive['instance']) == {'local'}
        info = json.loads((d / 'run.json').read_text())
        assert info['status'] == 'complete' and info['master_seed'] == 7
        assert info['timing']['evaluation_s'] > 0 and 'algorithm_s' in info['timing']
        assert info['package_versions']['pymoo']
        hv = (d / 'hypervolume.csv').read_text().splitlines()
        assert len(hv) == 1 + 4


def test_front_is_feasible_non_dominated_and_in_box(tiny_run):
    out, _, _ = tiny_run
    for exp, sign in (('max_speed', -1.0), ('min_speed', 1.0)):
        front = read_csv_columns(out / exp / 'run0' / 'front.csv')
        genes = np.array([[float(v) for v in front[n]] for n in GENE_NAMES]).T
        speed = np.array(front['speed_mps'], dtype=float)
        power = np.array(front['power_w'], dtype=float)
        # an empty front would pass every check below
        assert genes.shape == (len(speed), 8) and len(speed) > 0, exp
        assert np.all(genes >= DESIGN_LOWER - 1e-12) and np.all(genes <= DESIGN_UPPER + 1e-12)
        f = np.column_stack([sign * speed, power])
        for i in range(len(f)):
            dominated = np.all(f <= f[i], axis=1) & np.any(f < f[i], axis=1)
            assert not dominated.any()
        # every front point is an archived, feasible (status ok) evaluation
        archive = read_csv_columns(out / exp / 'run0' / 'archive.csv')
        ok = {(a, b) for a, b, s in zip(archive['speed_mps'], archive['power_w'],
                                        archive['status'], strict=False) if s == 'ok'}
        assert {(a, b) for a, b in zip(front['speed_mps'], front['power_w'], strict=False)} <= ok


def test_bag_has_one_generation_message_per_generation(tiny_run):
    out, _, _ = tiny_run
    bag = out / 'max_speed' / 'run0' / BAG_NAME
    assert {p.name for p in bag.iterdir()} == {f'{bag.name}_0.mcap', 'metadata.yaml'}
    with AnyReader([bag]) as reader:
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
        assert {c.topic for c in reader.connections} == {'/optimizer/generation'}
    assert [m.generation for m in msgs] == [1, 2, 3, 4]
    assert msgs[-1].evaluations == 48 and len(msgs[-1].genes) == 8 * len(msgs[-1].speed)


def test_same_seed_same_results(tiny_run, tmp_path):
    """Each run alone gives the bits it gives in lockstep with the other (run_together)."""
    out, cfg, _ = tiny_run
    for exp in ('max_speed', 'min_speed'):
        run_all(cfg.with_overrides(runs__experiments=(exp,)), tmp_path / exp, LocalBackend(1))
        for name in ('front.csv', 'archive.csv', 'hypervolume.csv'):
            assert ((tmp_path / exp / exp / 'run0' / name).read_text()
                    == (out / exp / 'run0' / name).read_text()), (exp, name)


class _Batches(LocalBackend):
    """The local backend, noting the size of every batch it is given."""

    def __init__(self) -> None:
        super().__init__(1)
        self.sizes: list[int] = []

    def evaluate(self, genes, protocol):  # noqa: ANN001, ANN201
        self.sizes.append(len(genes))
        return super().evaluate(genes, protocol)


def test_runs_share_one_batch_per_generation(tmp_path):
    backend = _Batches()
    run_all(config_from_mapping(TINY), tmp_path, backend)
    assert backend.sizes == [2 * 12] * 4  # both runs' offspring, each generation


class _Killed(Exception):
    pass


def test_resume_after_a_kill_between_the_runs_of_a_generation(tiny_run, tmp_path):
    """A kill after max_speed's generation 2 is saved and before min_speed's: resumed, the runs
    go on from different generations in one batch and end as the uninterrupted pair did."""
    out, cfg, _ = tiny_run

    def kill(record):  # noqa: ANN001, ANN202
        if record['experiment'] == 'max_speed' and record['generation'] == 2:
            raise _Killed

    with pytest.raises(_Killed):
        run_all(cfg, tmp_path, LocalBackend(1), on_generation=kill)
    done = {exp: len((tmp_path / exp / 'run0' / 'hypervolume.csv').read_text().splitlines()) - 1
            for exp in ('max_speed', 'min_speed')}
    assert done == {'max_speed': 2, 'min_speed': 1}
    backend = _Batches()
    run_all(cfg, tmp_path, backend, resume=True, bag_writer=write_generation_bag)
    assert backend.sizes == [2 * 12, 2 * 12, 12]  # max_speed 3 + min_speed 2, 4 + 3, min_speed 4
    for exp in ('max_speed', 'min_speed'):
        for name in ('front.csv', 'archive.csv', 'hypervolume.csv'):
            assert ((tmp_path / exp / 'run0' / name).read_text()
                    == (out / exp / 'run0' / name).read_text()), (exp, name)


def test_hypervolume_2d():
    f = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [2.5, 2.5]])
    assert hypervolume_2d(f, (4.0, 4.0)) == pytest.approx(3 + 2 + 1)
    assert hypervolume_2d(np.empty((0, 2)), (1.0, 1.0)) == 0.0
