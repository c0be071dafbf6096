"""Tests of the single-objective baselines at fixed target speeds (innovization.baseline)."""

import argparse
import csv
import json

import numpy as np
import pytest

from flap_optimizer.innovization.baseline import (
    BaselineSettings,
    default_evaluator,
    optimize_target,
    run_baselines,
    write_baseline_csv,
)
from flap_optimizer.innovization.cli import parse_targets, register_baseline
from flap_optimizer.innovization.figures import plot_baseline
from flap_sim.core.kinematics import DESIGN_UPPER
from flap_sim.core.protocol import EvaluationProtocol, EvaluationResult


class SyntheticEvaluator:
    """Speed from the dihedral amplitude; power a U in speed plus a penalty on the period."""

    def __init__(self):
        self.calls = 0

    def __call__(self, genes):
        out = []
        for g in np.atleast_2d(genes):
            self.calls += 1
            v = 5.0 + 25.0 * g[0] / DESIGN_UPPER[0]
            p = 24.0 + 0.3 * (v - 10.7) ** 2 + 40.0 * (g[1] - 0.5) ** 2
            level = g[2] > 0.3  # part of the box does not fly level
            out.append(EvaluationResult(
                speed_mps=v, power_w=p, net_power_w=p, altitude_change_m=2.0 if level else 0.0,
                altitude_band_m=1.0, window_s=20.0, violation=1.0 if level else 0.0,
                status='not_level' if level else 'ok'))
        return out


def _front():
    v = np.linspace(5.0, 30.0, 60)
    return v, 24.0 + 0.3 * (v - 10.7) ** 2


def test_baseline_finds_feasible_gaits_within_budget_and_judges_them():
    evaluator = SyntheticEvaluator()
    settings = BaselineSettings(evaluations=300, seed=1)
    targets = [8.0, 13.0, 40.0]
    results = run_baselines(targets, evaluator, settings, *_front())
    assert evaluator.calls == sum(r.evaluations for r in results)
    for r in results:
        assert r.evaluations <= 300
    fast, mid, impossible = results
    for r in (fast, mid):
        assert r.found and abs(r.speed_mps - r.target_mps) <= 0.25
        assert r.genes[2] <= 0.3  # level flight only
        assert r.verdict in ('dominated', 'not dominated')
        assert r.power_w >= 24.0 + 0.3 * (r.speed_mps - 10.7) ** 2 - 1e-9
    assert not impossible.found and impossible.verdict == 'none feasible'


class BatchLog(SyntheticEvaluator):
    """The synthetic evaluator, remembering the size of every call."""

    def __init__(self):
        super().__init__()
        self.batches = []

    def __call__(self, genes):
        self.batches.append(len(np.atleast_2d(genes)))
        return super().__call__(genes)


def test_the_targets_are_evaluated_together_with_the_results_of_separate_runs():
    targets, settings = [8.0, 13.0, 20.0], BaselineSettings(evaluations=256, seed=3)
    together = BatchLog()
    joint = run_baselines(targets, together, settings, *_front(), seeded=True)
    # one call per generation holds every target's gaits (16 each: population sqrt(256))
    assert together.batches[0] == 3 * 16 and max(together.batches) == 3 * 16
    assert len(together.batches) == 256 // 16
    from flap_optimizer.core.seeding import seeded_population
    for k, (target, result) in enumerate(zip(targets, joint, strict=True)):
        one = BaselineSettings(evaluations=256, seed=3 + k)
        alone = BatchLog()
        separate = optimize_target(target, alone, one,
                                   initial=seeded_population(one.population_size, one.seed))
        assert max(alone.batches) == 16
        assert (result.found, result.evaluations, result.feasible_evaluations) == (
            separate.found, separate.evaluations, separate.feasible_evaluations)
        assert result.speed_mps == separate.speed_mps and result.power_w == separate.power_w
        np.testing.assert_array_equal(result.genes, separate.genes)
        np.testing.assert_array_equal(result.population, separate.population)


def test_baseline_csv_never_holds_nan(tmp_path):
    results = run_baselines([40.0], SyntheticEvaluator(), BaselineSettings(evaluations=50),
                            *_front())
    assert not results[0].found
    text = write_baseline_csv(results, tmp_path / 'baseline.csv').read_text()
    assert 'nan' not in text.lower() and 'none feasible' in text


def test_baseline_outputs(tmp_path):
    results = run_baselines([10.0, 15.0], SyntheticEvaluator(),
                            BaselineSettings(evaluations=300), *_front())
    write_baseline_csv(results, tmp_path / 'baseline.csv')
    plot_baseline([r.as_row() for r in results], tmp_path / 'baseline.png', *_front())
    with (tmp_path / 'baseline.csv').open() as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r['target_mps']) for r in rows] == [10.0, 15.0]
    assert all(r['verdict'] in ('dominated', 'not dominated') for r in rows)
    assert (tmp_path / 'baseline.png').stat().st_size > 10_000


def test_settings_and_targets_validation():
    with pytest.raises(ValueError, match='evaluations'):
        BaselineSettings(evaluations=1)
    with pytest.raises(ValueError, match='tolerance_mps'):
        BaselineSettings(evaluations=10, tolerance_mps=0.0)
    with pytest.raises(ValueError, match='population'):
        BaselineSettings(evaluations=10, population=50)
    assert BaselineSettings(evaluations=400).population_size == 20
    assert parse_targets('8, 10,25') == [8.0, 10.0, 25.0]
    for bad in ('', 'a,b', '-3', 'nan'):
        with pytest.raises(ValueError, match='targets'):
            parse_targets(bad)


def test_cli_needs_a_budget(tmp_path):
    parser = argparse.ArgumentParser()
    register_baseline(parser.add_subparsers())
    args = parser.parse_args(['baseline', '--out', str(tmp_path)])
    with pytest.raises(ValueError, match='evaluations'):
        args.func(args)
    front = tmp_path / 'front'
    front.mkdir()
    (front / 'summary.json').write_text(json.dumps({'evaluations': {'per_front_point': 7}}))
    args = parser.parse_args(['baseline', '--out', str(tmp_path), '--front', str(front)])
    with pytest.raises(ValueError, match='analyze output'):
        args.func(args)  # merged_front.csv missing


def test_baseline_with_the_simulator_on_a_short_protocol():
    evaluator = default_evaluator(EvaluationProtocol(duration_s=3.0, window_s=1.0), threads=1)
    (result,) = run_baselines([11.0], evaluator, BaselineSettings(evaluations=8,
                                                                  population=4))
    assert result.evaluations <= 8
    assert result.found or result.verdict == 'none feasible'

