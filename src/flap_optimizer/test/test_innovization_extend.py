"""Tests of the front extension (innovization.extend): targets, continuation, run directories."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from flap_optimizer.innovization.extend import (
    EXTENSION_RUN,
    ExtendSettings,
    extend_front,
    targets_beyond,
)
from flap_optimizer.innovization.front import merge_fronts
from flap_optimizer.innovization.runs import FRONT_COLUMNS, load_run_dir
from flap_optimizer.innovization.walks import extend_branch_ends
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import EvaluationResult

SPAN = DESIGN_UPPER[0] - DESIGN_LOWER[0]


class SyntheticEvaluator:
    """Speed set by the dihedral amplitude (5-30 m/s over its range), power a U in speed plus
    a period penalty; level flight only with a small inner twist offset and below ``v_max``."""

    def __init__(self, v_max=40.0):
        self.v_max = v_max
        self.calls = 0

    def speed(self, g):
        return 5.0 + 25.0 * (g[0] - DESIGN_LOWER[0]) / SPAN

    def __call__(self, genes):
        out = []
        for g in np.atleast_2d(genes):
            self.calls += 1
            v = self.speed(g)
            p = 24.0 + 0.3 * (v - 10.7) ** 2 + 40.0 * (g[1] - 0.5) ** 2
            bad = abs(g[2]) > 0.05 or v > self.v_max
            out.append(EvaluationResult(
                speed_mps=v, power_w=p, net_power_w=p, altitude_change_m=2.0 if bad else 0.0,
                altitude_band_m=2.0 if bad else 0.5, window_s=20.0,
                violation=1.0 if bad else 0.0, status='not_level' if bad else 'ok'))
        return out


def _front_csv(tmp_path, v_lo=12.0, v_hi=16.0, n=20):
    """A merged_front.csv whose gaits fly (synthetically) from v_lo to v_hi."""
    v = np.linspace(v_lo, v_hi, n)
    genes = np.tile((DESIGN_LOWER + DESIGN_UPPER) / 2.0, (n, 1))
    genes[:, 0] = DESIGN_LOWER[0] + (v - 5.0) / 25.0 * SPAN
    genes[:, 1], genes[:, 2] = 0.5, 0.0
    path = tmp_path / 'merged_front.csv'
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow([*FRONT_COLUMNS, 'run'])
        for g, s in zip(genes, v, strict=True):
            writer.writerow([*g, s, 24.0 + 0.3 * (s - 10.7) ** 2, 'max_speed/run0'])
    return path


def test_targets_beyond_the_front_on_the_step_grid():
    s = ExtendSettings()
    up, down = targets_beyond(10.19, 16.77, s)
    assert up == [17.0, 18.0, 19.0, 20.0, 21.0, 22.0, 23.0, 24.0, 25.0]
    assert down == [10.0, 9.0, 8.0]
    assert targets_beyond(7.5, 26.0, s) == ([], [])
    up, down = targets_beyond(8.2, 24.5, ExtendSettings(step_mps=0.5))
    assert up == [25.0] and down == [8.0]


@pytest.mark.parametrize('field, value, text', [
    ('step_mps', 0.0, 'step_mps=0.0 outside the allowed range [0.05, 10]'),
    ('low_mps', float('nan'), 'low_mps=nan outside'),
    ('population', 2, 'population=2 outside the allowed range [4, 10000]'),
    ('evaluations', 10, 'evaluations=10 outside the allowed range [population=48'),
])
def test_settings_name_the_field_and_range(field, value, text):
    with pytest.raises(ValueError, match=text.replace('[', r'\[').replace('(', r'\(')):
        ExtendSettings(**{field: value})
    with pytest.raises(ValueError, match='low_mps=20 must be below high_mps=10'):
        ExtendSettings(low_mps=20.0, high_mps=10.0)


def test_continuation_reaches_every_target_and_merges_as_runs(tmp_path):
    evaluator = SyntheticEvaluator()
    settings = ExtendSettings(low_mps=9.0, high_mps=20.0, evaluations=240, population=24)
    sides = extend_front(_front_csv(tmp_path), tmp_path / 'ext', evaluator, settings)
    assert evaluator.calls == sum(r.evaluations for rs in sides.values() for r in rs)
    up, down = sides['max_speed'], sides['min_speed']
    assert [r.target_mps for r in up] == [17.0, 18.0, 19.0, 20.0]
    assert [r.target_mps for r in down] == [11.0, 10.0, 9.0]
    for r in up + down:
        assert r.found and abs(r.speed_mps - r.target_mps) <= settings.tolerance_mps
        assert abs(r.genes[2]) <= 0.05  # only level gaits are kept
    fast = load_run_dir(tmp_path / 'ext' / 'max_speed' / f'run{EXTENSION_RUN}')
    slow = load_run_dir(tmp_path / 'ext' / 'min_speed' / f'run{EXTENSION_RUN}')
    assert (fast.experiment, fast.run, fast.n_points) == ('max_speed', EXTENSION_RUN, 4)
    assert slow.experiment == 'min_speed' and slow.n_points == 3
    assert fast.evaluations == sum(r.evaluations for r in up)
    merged = merge_fronts([fast, slow])
    assert merged.speed_mps.min() <= 9.25 and merged.speed_mps.max() >= 19.75


def test_a_side_stops_at_its_first_infeasible_target_and_writes_no_nan(tmp_path):
    evaluator = SyntheticEvaluator(v_max=18.2)
    settings = ExtendSettings(low_mps=11.5, high_mps=21.0, evaluations=96, population=24)
    sides = extend_front(_front_csv(tmp_path), tmp_path / 'ext', evaluator, settings)
    assert [(r.target_mps, r.found) for r in sides['max_speed']] == [
        (17.0, True), (18.0, True), (19.0, False)]
    text = (tmp_path / 'ext' / 'extension.csv').read_text()
    assert 'nan' not in text.lower()
    rows = list(csv.DictReader(text.splitlines()))
    assert [r['found'] for r in rows if r['experiment'] == 'max_speed'] == ['True', 'True',
                                                                             'False']
    assert load_run_dir(tmp_path / 'ext' / 'max_speed' / f'run{EXTENSION_RUN}').n_points == 2
    stops = json.loads((tmp_path / 'ext' / 'extension.json').read_text())['sides']
    fast = stops['max_speed']
    assert fast['stopped_at_target_mps'] == 19.0 and fast['reached'] == 2
    assert fast['stop_reason'] == 'no level gait at 19 m/s'
    assert fast['furthest_speed_mps'] == pytest.approx(18.0, abs=0.25)
    assert fast['evaluations'] == sum(r.evaluations for r in sides['max_speed'])
    slow = stops['min_speed']  # 11.5 reached: the walk ended at its bound, not at a failure
    assert slow['stopped_at_target_mps'] is None and 'bound' in slow['stop_reason']


class TwoFamilyEvaluator(SyntheticEvaluator):
    """Below 10.5 m/s only another family flies level: inner twist amplitude above 0.6 rad,
    which the front's gaits (0.39 rad) and their perturbations never reach."""

    def __call__(self, genes):
        out = super().__call__(genes)
        return [replace(r, violation=1.0, status='not_level', altitude_band_m=2.0)
                if r.speed_mps < 10.5 and g[3] < 0.6 else r
                for g, r in zip(np.atleast_2d(genes), out, strict=True)]


def test_seed_gaits_of_another_family_carry_the_slow_side_on(tmp_path):
    settings = ExtendSettings(low_mps=9.0, high_mps=16.0, evaluations=240, population=24)
    front = _front_csv(tmp_path)
    alone = extend_front(front, tmp_path / 'alone', TwoFamilyEvaluator(), settings)
    assert [(r.target_mps, r.found) for r in alone['min_speed']] == [(11.0, True),
                                                                     (10.0, False)]
    seed = np.tile((DESIGN_LOWER + DESIGN_UPPER) / 2.0, (1, 1))
    seed[0, 0] = DESIGN_LOWER[0] + (9.6 - 5.0) / 25.0 * SPAN  # a 9.6 m/s gait, not level here
    seed[0, 1], seed[0, 2], seed[0, 3] = 0.5, 0.0, 0.7
    seeds = tmp_path / 'seeds.csv'
    with seeds.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(FRONT_COLUMNS)
        writer.writerow([*seed[0], 9.6, 400.0])
    sides = extend_front(front, tmp_path / 'seeded', TwoFamilyEvaluator(), settings,
                         seeds=[seeds])
    assert [(r.target_mps, r.found) for r in sides['min_speed']] == [
        (11.0, True), (10.0, True), (9.0, True)]
    assert all(r.genes[3] >= 0.6 for r in sides['min_speed'][1:])
    with pytest.raises(ValueError, match='no seeds points|cannot read the seeds'):
        extend_front(front, tmp_path / 'bad', TwoFamilyEvaluator(), settings,
                     seeds=[tmp_path / 'missing.csv'])


def test_a_walk_searches_its_targets_in_order_as_one_experiment(tmp_path):
    settings = ExtendSettings(low_mps=9.0, high_mps=20.0, evaluations=96, population=24)
    front = _front_csv(tmp_path)
    sides = extend_front(front, tmp_path / 'walk', SyntheticEvaluator(), settings,
                         walk=('min_speed', [11.5, 13.0, 14.5]))
    assert list(sides) == ['min_speed']
    assert [(r.target_mps, r.found) for r in sides['min_speed']] == [
        (11.5, True), (13.0, True), (14.5, True)]
    assert not (tmp_path / 'walk' / 'max_speed').exists()
    assert load_run_dir(tmp_path / 'walk' / 'min_speed' / f'run{EXTENSION_RUN}').n_points == 3
    with pytest.raises(ValueError, match="experiment='fastest' not one of"):
        extend_front(front, tmp_path / 'bad', SyntheticEvaluator(), settings,
                     walk=('fastest', [11.0]))
    with pytest.raises(ValueError, match=r'allowed range \[3, 40\] m/s'):
        extend_front(front, tmp_path / 'bad', SyntheticEvaluator(), settings,
                     walk=('min_speed', [11.0, float('nan')]))


def test_refinement_halves_the_step_before_a_side_ends(tmp_path):
    evaluator = SyntheticEvaluator(v_max=18.2)
    settings = ExtendSettings(low_mps=11.5, high_mps=19.0, evaluations=96, population=24,
                              refinements=2)
    sides = extend_front(_front_csv(tmp_path), tmp_path / 'ext', evaluator, settings)
    assert [(r.target_mps, r.found) for r in sides['max_speed']] == [
        (17.0, True), (18.0, True), (19.0, False), (18.5, False), (18.25, True), (18.5, False)]
    stops = json.loads((tmp_path / 'ext' / 'extension.json').read_text())['sides']
    assert stops['max_speed']['stopped_at_target_mps'] == 18.5
    assert stops['max_speed']['reached'] == 3
    with pytest.raises(ValueError, match=r'refinements=21 outside the allowed range \[0, 20\]'):
        ExtendSettings(refinements=21)


def _law(family, v):
    v = np.atleast_1d(np.asarray(v, float))
    one = np.ones_like(v)
    if family == 'slow':
        return np.stack([0.65 * one, 0.22 * one, 0.15 * one, 0.3 * one, 0.2 * one,
                         0.02 * (v - 8.0), 0.3 * one, 0.25 * one], axis=1)
    return np.stack([0.2 * one, 0.3 * one, 0.0 * one, 0.1 * one, 0.5 * one,
                     -0.012 * (v - 10.0), 0.1 * one, 0.5 * one], axis=1)


class Families:
    """Two families, each level only near its own law and in its own speed range: the slow one
    at 7.5-12 m/s for 300 - 18 v W, the cruise one at 9.8-17 m/s for 14 + 0.5 (v - 10)^2 W."""

    def __call__(self, genes):
        out = []
        for g in np.atleast_2d(genes):
            family = 'slow' if g[0] > 0.45 else 'fast'
            v = 8.0 + g[5] / 0.02 if family == 'slow' else 10.0 - g[5] / 0.012
            lo, hi, p = ((7.5, 12.0, 300.0 - 18.0 * v) if family == 'slow'
                         else (9.8, 17.0, 14.0 + 0.5 * (v - 10.0) ** 2))
            near = np.max(np.abs(np.delete(g - _law(family, v)[0], [4, 5, 7]))) < 0.15
            ok = near and lo <= v <= hi
            out.append(EvaluationResult(
                speed_mps=float(v), power_w=float(p), net_power_w=float(p),
                altitude_change_m=0.0, altitude_band_m=0.5 if ok else 3.0, window_s=20.0,
                violation=0.0 if ok else 2.0, status='ok' if ok else 'not_level'))
        return out


def test_branch_ends_walk_the_interior_ends_too_and_stop_inside_the_u(tmp_path):
    v_slow, v_fast = np.linspace(8.0, 9.0, 10), np.linspace(11.0, 15.0, 12)
    path = tmp_path / 'merged_front.csv'
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow([*FRONT_COLUMNS, 'run'])
        for family, speeds in (('slow', v_slow), ('fast', v_fast)):
            for g, v, r in zip(_law(family, speeds), speeds, Families()(_law(family, speeds)),
                               strict=True):
                writer.writerow([*g, v, r.power_w, 'x/run0'])
    settings = ExtendSettings(low_mps=7.0, high_mps=18.0, step_mps=0.5, evaluations=960,
                              population=48)
    walks = extend_branch_ends(path, tmp_path / 'ext', Families(), settings)
    assert list(walks) == ['branch1 down', 'branch0 up', 'branch0 down', 'branch1 up']
    down = [(r.target_mps, r.found) for r in walks['branch1 down'][1]]
    assert down[:2] == [(10.5, True), (10.0, True)] and down[-1] == (9.5, False)
    up = walks['branch0 up'][1]  # the slow family flies 10 m/s, but the cruise one cheaper
    assert up[-1].found and up[-1].extra['inside_u']
    assert [(r.target_mps, r.found) for r in walks['branch1 up'][1]][-2:] == [(17.0, True),
                                                                               (17.5, False)]
    info = json.loads((tmp_path / 'ext' / 'extension.json').read_text())['sides']
    assert 'inside the U' in info['branch0 up']['stop_reason']
    assert info['branch1 down']['furthest_speed_mps'] == pytest.approx(10.0, abs=0.25)
    merged = merge_fronts([load_run_dir(tmp_path / 'ext' / e / f'run{EXTENSION_RUN}')
                           for e in ('max_speed', 'min_speed')])
    assert merged.speed_mps.min() < 7.8 and merged.speed_mps.max() > 16.0
    assert 'nan' not in (tmp_path / 'ext' / 'extension.csv').read_text().lower()
