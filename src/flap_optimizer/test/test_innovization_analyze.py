"""End-to-end tests of ``flap analyze`` on synthetic run directories and a synthetic bag."""

import argparse
import csv
import json
import logging

import numpy as np
import pytest

from flap_controller.core.gait_model_file import load_gait_model
from flap_optimizer.innovization.analyze import OUTPUT_FILES, analyze, analyze_runs, run_subsets
from flap_optimizer.innovization.cli import register_analyze
from flap_optimizer.innovization.extend import EXTENSION_RUN
from flap_optimizer.innovization.paper import PAPER_DEGREES
from flap_optimizer.innovization.runs import RunFront
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES
from flap_sim.core.protocol import EvaluationResult

#: Degree of each gene's synthetic law (in gene order).
TRUE_DEGREES = (1, 2, 0, 3, 1, 1, 0, 2)


def _genes(v):
    t = (v - 5.0) / 25.0
    one = np.ones_like(t)
    g = np.stack([0.3 + 0.3 * t, 0.6 - 0.3 * t + 0.2 * t ** 2, 0.1 * one,
                  0.4 - 0.2 * t ** 3, 0.3 + 0.1 * t, -0.1 + 0.2 * t, 0.3 * one,
                  0.5 + 0.2 * t - 0.1 * t ** 2], axis=1)
    return np.clip(g, DESIGN_LOWER, DESIGN_UPPER)


def _power(v):
    return 24.0 + 0.3 * (v - 10.7) ** 2


def write_run(root, experiment, run, speeds, rng, noise=0.004, archive_rows=500):
    """Write one synthetic run directory like the optimizer's; return its path."""
    d = root / experiment / f'run{run}'
    d.mkdir(parents=True)
    (d / 'run.json').write_text(json.dumps({'experiment': experiment, 'run': run,
                                            'seed': 10 + run}), encoding='utf-8')
    genes = np.clip(_genes(speeds) + rng.normal(0.0, noise, (speeds.size, 8)),
                    DESIGN_LOWER, DESIGN_UPPER)
    with (d / 'front.csv').open('w', newline='') as handle:
        w = csv.writer(handle)
        w.writerow([*GENE_NAMES, 'speed_mps', 'power_w'])
        for g, v in zip(genes, speeds, strict=True):
            w.writerow([*g, v, _power(v)])
    with (d / 'archive.csv').open('w', newline='') as handle:
        w = csv.writer(handle)
        w.writerow([*GENE_NAMES, 'speed_mps', 'power_w', 'net_power_w', 'altitude_change_m',
                    'violation', 'status', 'generation', 'instance'])
        for i in range(archive_rows):
            w.writerow([0.1] * 8 + [10.0, 30.0, 30.0, 0.0, 0.0, 'ok', i // 50, 0])
    return d


@pytest.fixture(scope='module')
def experiment_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp('experiment')
    rng = np.random.default_rng(0)
    for run in range(3):
        write_run(root, 'max_speed', run, rng.uniform(10.0, 30.0, 60), rng)
        write_run(root, 'min_speed', run, rng.uniform(5.0, 11.0, 40), rng)
    return root


@pytest.fixture(scope='module')
def analysis(experiment_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp('analysis')
    return analyze([experiment_dir], out), out


def test_all_outputs_written_and_figures_not_empty(analysis):
    result, out = analysis
    for name in OUTPUT_FILES:
        assert (out / name).is_file(), name
    assert (out / 'front.png').stat().st_size > 20_000
    assert (out / 'parameters.png').stat().st_size > 50_000


def test_summary_reports_the_u_and_evaluation_counts(analysis):
    _, out = analysis
    s = json.loads((out / 'summary.json').read_text())
    assert s['n_points'] > 100
    assert s['speed_min_mps'] < 6.0 and s['speed_max_mps'] > 29.0
    assert abs(s['min_power_speed_mps'] - 10.7) < 0.5
    assert s['min_power_w'] == pytest.approx(24.0, abs=0.1)
    assert s['paper'] == {'min_power_w': 24.0, 'min_power_speed_mps': 10.7,
                          'evaluations_total': 1_200_000}
    ev = s['evaluations']
    assert ev['total'] == 6 * 500 and ev['grid_evaluations'] == 10 ** 8
    assert ev['per_front_point'] == pytest.approx(3000 / s['n_points'])
    assert s['branch_points']['min_speed'] > 0 and s['branch_points']['max_speed'] > 0


def test_automatic_degrees_and_paper_degrees(analysis):
    result, out = analysis
    chosen = tuple(result.fits[n].auto.degree for n in GENE_NAMES)
    assert sum(c == t for c, t in zip(chosen, TRUE_DEGREES, strict=True)) >= 7
    for name in GENE_NAMES:
        assert result.fits[name].paper.degree == PAPER_DEGREES[name]
    with (out / 'coefficients.csv').open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 16
    assert {r['fit'] for r in rows} == {'auto', 'paper_degree'}
    md = (out / 'coefficients.md').read_text()
    assert "paper's table" in md and '5.83e+03' in md and '100,000,000' in md


def test_model_yaml_loads_and_follows_the_law(analysis):
    result, out = analysis
    model = load_gait_model(out / 'model.yaml')
    lo, hi = model.speed_domain_mps
    assert lo < 6.0 and hi > 29.0
    for v in (6.0, 12.0, 25.0):
        np.testing.assert_allclose(model.kinematics(v), _genes(np.array([v]))[0], atol=0.01)
    np.testing.assert_allclose(model.kinematics(15.0), result.model.kinematics(15.0))


def test_single_run_with_a_gap_still_analyses_with_warnings(tmp_path, caplog):
    rng = np.random.default_rng(5)
    speeds = np.concatenate([rng.uniform(10.0, 14.0, 25), rng.uniform(24.0, 30.0, 25)])
    run = write_run(tmp_path / 'runs', 'max_speed', 0, speeds, rng)
    with caplog.at_level(logging.WARNING):
        result = analyze([run], tmp_path / 'out')
    assert result.front.gaps
    assert 'gap' in caplog.text and 'only one run' in caplog.text
    assert (tmp_path / 'out' / 'model.yaml').is_file()


def test_tiny_front_caps_paper_degrees(tmp_path, caplog):
    rng = np.random.default_rng(6)
    run = write_run(tmp_path / 'runs', 'min_speed', 0, np.array([6.0, 8.0, 10.0]), rng)
    with caplog.at_level(logging.WARNING):
        result = analyze([run], tmp_path / 'out')
    assert result.front.n_points == 3
    assert all(f.paper.degree <= 2 for f in result.fits.values())
    assert 'capped' in caplog.text


def test_cli_analyze_and_its_errors(experiment_dir, tmp_path, capsys):
    parser = argparse.ArgumentParser()
    register_analyze(parser.add_subparsers())
    args = parser.parse_args(['analyze', str(experiment_dir / 'max_speed' / 'run0'),
                              str(experiment_dir / 'min_speed'), '--out', str(tmp_path / 'o'),
                              '--selection', 'aicc'])
    assert args.func(args) == 0
    assert 'Pareto points' in capsys.readouterr().out
    summary = json.loads((tmp_path / 'o' / 'summary.json').read_text())
    assert len(summary['runs']) == 4 and summary['selection']['method'] == 'aicc'
    args = parser.parse_args(['analyze', str(tmp_path / 'nowhere'), '--out', str(tmp_path)])
    with pytest.raises(ValueError, match='no such file'):
        args.func(args)
    (tmp_path / 'empty').mkdir()
    args = parser.parse_args(['analyze', str(tmp_path / 'empty'), '--out', str(tmp_path)])
    with pytest.raises(ValueError, match='no run directory'):
        args.func(args)


def test_bad_run_json_is_a_value_error(tmp_path):
    rng = np.random.default_rng(7)
    run = write_run(tmp_path, 'max_speed', 0, np.linspace(10, 20, 10), rng)
    (run / 'run.json').write_text('{"experiment": "sideways", "run": 0}')
    with pytest.raises(ValueError, match='experiment'):
        analyze([run], tmp_path / 'out')


GENERATION_MSG = """uint32 generation
string experiment
uint32 run
uint32 evaluations
float64[] genes
float64[] speed
float64[] power
float64[] violation
float64 hypervolume
"""


def _write_bag(path, experiment, run, speeds, rng):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(GENERATION_MSG, 'flap_msgs/msg/Generation'))
    msg_type = store.types['flap_msgs/msg/Generation']
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/optimizer/generation', 'flap_msgs/msg/Generation',
                                     typestore=store)
        for gen in range(3):
            genes = _genes(speeds) + rng.normal(0, 0.004, (speeds.size, 8))
            violation = np.zeros(speeds.size)
            violation[::5] = 1.0  # infeasible individuals must be dropped
            msg = msg_type(generation=gen, experiment=experiment, run=run,
                           evaluations=100 * (gen + 1), genes=genes.ravel(),
                           speed=speeds.astype(float), power=_power(speeds) + gen,
                           violation=violation, hypervolume=0.0)
            writer.write(conn, 1000 + gen, store.serialize_cdr(msg, msg_type.__msgtype__))


def test_bag_input(tmp_path):
    rng = np.random.default_rng(8)
    _write_bag(tmp_path / 'bags' / 'fast', 'max_speed', 0, np.linspace(10, 30, 40), rng)
    _write_bag(tmp_path / 'bags' / 'slow', 'min_speed', 1, np.linspace(5, 11, 30), rng)
    result = analyze([tmp_path / 'bags'], tmp_path / 'out')
    labels = sorted(r.label for r in result.front.runs)
    assert labels == ['max_speed/run0', 'min_speed/run1']
    assert all(r.evaluations == 300 for r in result.front.runs)
    assert result.front.runs[0].n_points == 32  # 40 minus every fifth infeasible
    assert result.summary['min_power_w'] == pytest.approx(_power(10.7) + 2, abs=0.1)


def test_speed_range_fits_one_stretch_of_the_front(experiment_dir, tmp_path):
    parser = argparse.ArgumentParser()
    register_analyze(parser.add_subparsers())
    args = parser.parse_args(['analyze', str(experiment_dir), '--out', str(tmp_path / 'piece'),
                              '--speed-range', '12', '20'])
    assert args.func(args) == 0
    model = load_gait_model(tmp_path / 'piece' / 'model.yaml')
    lo, hi = model.speed_domain_mps
    assert 12.0 <= lo < 12.5 and 19.5 < hi <= 20.0
    with open(tmp_path / 'piece' / 'merged_front.csv') as fh:
        speeds = [float(r['speed_mps']) for r in csv.DictReader(fh)]
    assert speeds and all(12.0 <= v <= 20.0 for v in speeds)
    for bad, text in ((['40', '50'], r'no front point inside speed \[40, 50\]'),
                      (['20', '12'], 'speed range .* must be finite with 0 <= lo < hi')):
        args = parser.parse_args(['analyze', str(experiment_dir), '--out', str(tmp_path / 'x'),
                                  '--speed-range', *bad])
        with pytest.raises(ValueError, match=text):
            args.func(args)
    # a box in objective space: the synthetic U needs 24 + 0.3 (v - 10.7)^2 W
    args = parser.parse_args(['analyze', str(experiment_dir), '--out', str(tmp_path / 'box'),
                              '--speed-range', '12', '30', '--power-range', '30', '200'])
    assert args.func(args) == 0
    with open(tmp_path / 'box' / 'merged_front.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert rows and all(float(r['power_w']) >= 30.0 and float(r['speed_mps']) >= 12.0
                        for r in rows)
    assert min(float(r['speed_mps']) for r in rows) > 15.0  # 30 W is reached at 15.2 m/s


def test_nsga2_total_leaves_out_the_front_extensions(tmp_path):
    """The baseline's budget is what NSGA-II spent: an extension run (run100) is not counted."""
    rng = np.random.default_rng(3)
    write_run(tmp_path, 'max_speed', 0, np.linspace(10.7, 20.0, 30), rng, archive_rows=500)
    write_run(tmp_path, 'max_speed', 100, np.linspace(20.5, 22.0, 4), rng, archive_rows=40)
    summary = analyze([tmp_path], tmp_path / 'out').summary
    assert summary['evaluations']['total'] == 540
    assert summary['evaluations']['nsga2_total'] == 500


def _wiggle_runs(root):
    """One run whose inner twist amplitude wiggles (three periods over the front) about 0.4."""
    rng = np.random.default_rng(5)
    v = np.sort(rng.uniform(5.0, 30.0, 120))
    genes = _genes(v)
    genes[:, 3] = 0.4 + 0.05 * np.sin(2.0 * np.pi * 3.0 * (v - 5.0) / 25.0)
    d = root / 'max_speed' / 'run0'
    d.mkdir(parents=True)
    (d / 'run.json').write_text(json.dumps({'experiment': 'max_speed', 'run': 0, 'seed': 1}),
                                encoding='utf-8')
    with (d / 'front.csv').open('w', newline='') as handle:
        w = csv.writer(handle)
        w.writerow([*GENE_NAMES, 'speed_mps', 'power_w'])
        for g, s in zip(genes + rng.normal(0.0, 0.002, genes.shape), v, strict=True):
            w.writerow([*g, s, _power(s)])
    return root


def _flies_without_the_wiggle(genes):
    """Level at the speed gene 5 encodes only where the inner twist amplitude is 0.4 +- 0.01."""
    from flap_sim.core.protocol import EvaluationResult
    out = []
    for g in np.atleast_2d(genes):
        ok = abs(g[3] - 0.4) <= 0.01
        out.append(EvaluationResult(
            speed_mps=5.0 + 25.0 * (g[5] + 0.1) / 0.2, power_w=30.0, net_power_w=30.0,
            altitude_change_m=0.0, altitude_band_m=0.5 if ok else 3.0, window_s=20.0,
            violation=0.0 if ok else 2.0, status='ok' if ok else 'not_level'))
    return out


def test_a_lower_degree_cap_replaces_the_cv_degrees_only_when_it_flies_better(tmp_path):
    runs = _wiggle_runs(tmp_path / 'runs')
    plain = analyze([runs], tmp_path / 'plain')
    assert plain.fits['inner_twist_amplitude_rad'].auto.degree >= 7  # CV follows the wiggle
    assert plain.summary['degree_cap']['chosen'] == 10
    assert 'no flight check' in plain.summary['degree_cap']['reason']

    flown = analyze([runs], tmp_path / 'flown', evaluator=_flies_without_the_wiggle)
    cap = flown.summary['degree_cap']
    scores = {c['max_degree']: c['score'] for c in cap['candidates']}
    assert list(scores) == [10, 7, 5, 3]
    assert cap['chosen'] < 10 and scores[cap['chosen']] == max(scores.values()) > scores[10]
    assert all(f.auto.degree <= cap['chosen'] for f in flown.fits.values())
    model = load_gait_model(tmp_path / 'flown' / 'model.yaml')
    assert model.metadata['selection']['max_degree'] == cap['chosen']
    summary = json.loads((tmp_path / 'flown' / 'summary.json').read_text(encoding='utf-8'))
    assert summary['degree_cap']['chosen'] == cap['chosen']
    assert summary['selection']['max_degree'] == cap['chosen']

    # every gait flies: no cap flies better, the cross-validated degrees stay
    def everything(genes):
        return [r.__class__(**{**r.__dict__, 'status': 'ok', 'violation': 0.0})
                for r in _flies_without_the_wiggle(genes)]
    kept = analyze([runs], tmp_path / 'kept', evaluator=everything)
    assert kept.summary['degree_cap']['chosen'] == 10
    assert kept.fits['inner_twist_amplitude_rad'].auto.degree >= 7


def _other_genes(v):
    """A second cruise family at the same speeds: larger dihedral amplitude, its own laws."""
    one = np.ones_like(v)
    return np.stack([0.4 * one, 0.26 * one, 0.05 * one, 0.2 * one, 0.3 * one,
                     0.015 * (v - 10.0), 0.2 * one, 0.4 * one], axis=1)


def _cruise_genes(v):
    one = np.ones_like(v)
    return np.stack([0.2 + 0.01 * (v - 10.0), 0.3 * one, -0.01 * (v - 10.0), 0.1 * one,
                     0.5 * one, -0.012 * (v - 10.0), 0.1 * one, 0.5 * one], axis=1)


def _two_cruise_families(genes):
    """Level at the speed a gait's genes encode only within 0.03 of one family's law (the
    family told by the dihedral amplitude)."""
    out = []
    for g in np.atleast_2d(genes):
        if g[0] > 0.33:
            v, law = 10.0 + g[5] / 0.015, _other_genes
        else:
            v, law = 10.0 - g[5] / 0.012, _cruise_genes
        ok = bool(np.max(np.abs(g - law(np.array([v]))[0])) < 0.03)
        out.append(EvaluationResult(
            speed_mps=float(v), power_w=50.0, net_power_w=50.0, altitude_change_m=0.0,
            altitude_band_m=0.5 if ok else 3.0, window_s=20.0, violation=0.0 if ok else 2.0,
            status='ok' if ok else 'not_level'))
    return out


def test_the_model_of_one_run_replaces_that_of_all_only_when_it_flies_better(tmp_path):
    """Two runs of one experiment on different gait families at the same speeds: the fit
    through both flies neither family's gaits; the model of one run flies its own."""
    rng = np.random.default_rng(5)
    v0, v1 = np.sort(rng.uniform(10.0, 20.0, 60)), np.sort(rng.uniform(10.0, 20.0, 60))
    runs = [RunFront('max_speed', 0, _cruise_genes(v0), v0, _power(v0), 1000, 'a', 1),
            RunFront('max_speed', 1, _other_genes(v1), v1, _power(v1), 1000, 'b', 2),
            RunFront('max_speed', EXTENSION_RUN, _cruise_genes(np.array([20.5, 21.0])),
                     np.array([20.5, 21.0]), _power(np.array([20.5, 21.0])), 100, 'c', 3)]
    assert [[r.label for r in s] for s in run_subsets(runs)] == [
        ['max_speed/run0', 'max_speed/run100'], ['max_speed/run1', 'max_speed/run100']]
    result = analyze_runs(runs, tmp_path / 'a', evaluator=_two_cruise_families)
    chosen = result.summary['model_runs']
    scores = {'+'.join(c['runs']) if c['runs'] != 'all' else 'all': c['score']
              for c in chosen['candidates']}
    assert chosen['chosen'] == ['max_speed/run0', 'max_speed/run100'], chosen
    assert scores['max_speed/run0+max_speed/run100'] > 0.9 > 0.5 > scores['all'], scores
    assert 'it flies more' in chosen['reason']
    assert set(result.front.run_index.tolist()) == {0, 1, 2}  # the front files: every run
    model = load_gait_model(tmp_path / 'a' / 'model.yaml')
    assert model.kinematics(15.0)[0] == pytest.approx(0.25, abs=0.01)  # run 0's family
    # one run per experiment: nothing to choose, no model_runs
    one = analyze_runs([runs[0], runs[2]], tmp_path / 'b', evaluator=_two_cruise_families)
    assert 'model_runs' not in one.summary and run_subsets([runs[0], runs[2]]) == []
