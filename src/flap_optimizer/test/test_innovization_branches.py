"""Branches of the merged front (gait families) and the flown choice of one fit or one each."""

import numpy as np

from flap_controller.core.gait_model import PiecewiseGaitModel
from flap_optimizer.innovization.branches import (
    MIN_BRANCH_POINTS,
    check_speeds,
    choose_model,
    describe,
    split_branches,
    sub_front,
)
from flap_optimizer.innovization.front import merge_fronts
from flap_optimizer.innovization.models import fit_parameters, gait_model_from_fits
from flap_optimizer.innovization.runs import RunFront
from flap_sim.core.protocol import EvaluationResult


def slow_genes(v):
    """The slow family: large dihedral amplitude, short period; outer offset sets the speed."""
    v = np.atleast_1d(v)
    one = np.ones_like(v)
    return np.stack([0.65 * one, 0.22 * one, 0.15 * one, 0.3 * one, 0.2 * one,
                     0.02 * (v - 8.0), 0.3 * one, 0.25 * one], axis=1)


def fast_genes(v):
    """The cruise family: small flapping, longer period, offset falling with speed."""
    v = np.atleast_1d(v)
    one = np.ones_like(v)
    return np.stack([0.2 * one + 0.01 * (v - 10.0), 0.3 * one, -0.01 * (v - 10.0),
                     0.1 * one, 0.5 * one, -0.012 * (v - 10.0), 0.1 * one, 0.5 * one], axis=1)


def _front(rng, noise=0.002):
    v_slow = np.sort(rng.uniform(7.0, 9.8, 30))
    v_fast = np.sort(rng.uniform(10.0, 20.0, 40))
    runs = [RunFront('min_speed', 0, slow_genes(v_slow) + rng.normal(0, noise, (30, 8)),
                     v_slow, 300.0 - 18.0 * v_slow, 1000, 'synthetic', 1),
            RunFront('max_speed', 0, fast_genes(v_fast) + rng.normal(0, noise, (40, 8)),
                     v_fast, 14.0 + 0.5 * (v_fast - 10.0) ** 2, 1000, 'synthetic', 2)]
    return merge_fronts(runs)


class TwoFamilies:
    """Level, at the speed its genes encode, only within 0.03 of one family's law."""

    def __call__(self, genes):
        out = []
        for g in np.atleast_2d(genes):
            if g[0] > 0.45:
                v = 8.0 + g[5] / 0.02
                law = slow_genes(v)[0]
            else:
                v = 10.0 - g[5] / 0.012
                law = fast_genes(v)[0]
            ok = np.max(np.abs(np.delete(g - law, [4, 7]))) < 0.03
            out.append(EvaluationResult(
                speed_mps=float(v), power_w=50.0, net_power_w=50.0, altitude_change_m=0.0,
                altitude_band_m=0.5 if ok else 3.0, window_s=20.0,
                violation=0.0 if ok else 2.0, status='ok' if ok else 'not_level'))
        return out


def test_two_families_are_split_where_the_genes_jump():
    front = _front(np.random.default_rng(0))
    parts = split_branches(front)
    assert len(parts) == 2
    assert front.speed_mps[parts[0]].max() < 9.9 < front.speed_mps[parts[1]].min()
    assert sum(p.size for p in parts) == front.n_points
    cuts = [b['cut_below'] for b in describe(front, parts)]
    assert cuts[0] is None and cuts[1].startswith('gene jump ')


def test_one_family_with_noise_stays_one_branch():
    rng = np.random.default_rng(1)
    v = np.sort(rng.uniform(10.0, 20.0, 60))
    front = merge_fronts([RunFront('max_speed', 0, fast_genes(v) + rng.normal(0, 0.01, (60, 8)),
                                   v, 14.0 + 0.5 * (v - 10.0) ** 2, 1000, 'synthetic', 2)])
    assert len(split_branches(front)) == 1


def test_a_small_cluster_does_not_make_a_branch():
    rng = np.random.default_rng(2)
    v_fast = np.sort(rng.uniform(10.0, 20.0, 40))
    v_slow = np.sort(rng.uniform(9.0, 9.8, MIN_BRANCH_POINTS - 1))
    front = merge_fronts([
        RunFront('min_speed', 0, slow_genes(v_slow), v_slow, 300.0 - 18.0 * v_slow, 10, 's', 1),
        RunFront('max_speed', 0, fast_genes(v_fast), v_fast,
                 14.0 + 0.5 * (v_fast - 10.0) ** 2, 10, 's', 2)])
    assert len(split_branches(front)) == 1


def test_the_flight_check_chooses_the_pieces_only_when_they_fly_better():
    front = _front(np.random.default_rng(3))
    parts = split_branches(front)
    single = gait_model_from_fits(front, fit_parameters(front))
    pieces = [gait_model_from_fits(sub, fit_parameters(sub))
              for sub in (sub_front(front, p) for p in parts)]
    speeds = check_speeds(front, parts)
    model, info = choose_model(single, pieces, speeds, TwoFamilies())
    assert isinstance(model, PiecewiseGaitModel) and info['chosen'] == 'piecewise'
    assert info['score_piecewise'] >= 0.9 > info['score_single'] + 0.1
    # an evaluator under which every gait flies: the single fit is kept (the paper's method)
    everything = lambda g: [r.__class__(**{**r.__dict__, 'status': 'ok', 'violation': 0.0,  # noqa: E731
                                           'speed_mps': float(v)})
                            for r, v in zip(TwoFamilies()(g), speeds, strict=True)]
    model, info = choose_model(single, pieces, speeds, everything)
    assert model is single and info['chosen'] == 'single'
    assert choose_model(single, pieces, speeds, None)[1]['reason'].endswith('no flight check '
                                                                            'was run')


def test_a_gap_in_the_front_splits_it_even_where_the_genes_run_on():
    # one family whose genes change smoothly with speed, but no point between 14 and 17 m/s:
    # the search kept no gait there, so a fit across it would interpolate an unflown gait
    rng = np.random.default_rng(4)
    v = np.concatenate([np.sort(rng.uniform(10.0, 14.0, 30)), np.sort(rng.uniform(17.0, 20.0,
                                                                                    20))])
    front = merge_fronts([RunFront('max_speed', 0, fast_genes(v), v, 14.0 + 0.5 * (v - 10.0) ** 2,
                                   1000, 'synthetic', 2)])
    assert len(front.gaps) == 1
    parts = split_branches(front)
    assert [p.size for p in parts] == [30, 20]
    assert front.speed_mps[parts[0]].max() < 14.0 and front.speed_mps[parts[1]].min() > 17.0
    lo, hi = front.gaps[0]
    assert describe(front, parts)[1]['cut_below'] == f'speed gap {lo:.2f}-{hi:.2f} m/s'
    # a gap that would leave a branch of fewer than MIN_BRANCH_POINTS points cuts nothing
    v = np.concatenate([np.sort(rng.uniform(10.0, 14.0, 40)),
                        np.sort(rng.uniform(17.0, 18.0, MIN_BRANCH_POINTS - 1))])
    front = merge_fronts([RunFront('max_speed', 0, fast_genes(v), v, 14.0 + 0.5 * (v - 10.0) ** 2,
                                   1000, 'synthetic', 2)])
    assert len(front.gaps) == 1 and len(split_branches(front)) == 1
