"""Tests of polynomial fitting and automatic degree selection (innovization.polyfit)."""

import logging

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from flap_optimizer.innovization.polyfit import cap_degree, fit_polynomial, select_degree


def _noisy(true_coef, n=150, noise=0.02, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.uniform(5.0, 30.0, n)
    t = (v - 17.5) / 12.5  # a well-scaled truth, so every term matters
    y = P.polyval(t, true_coef) + rng.normal(0.0, noise, n)
    return v, y


TRUTHS = {
    0: [0.4],
    1: [0.4, 0.2],
    2: [0.4, 0.2, -0.3],
    3: [0.4, 0.0, 0.2, 0.3],
    4: [0.4, 0.1, -0.3, 0.0, 0.4],
}


@pytest.mark.parametrize('degree', sorted(TRUTHS))
@pytest.mark.parametrize('method', ['cv', 'aicc'])
def test_selection_recovers_the_true_degree(degree, method):
    hits = 0
    for seed in range(3):
        v, y = _noisy(TRUTHS[degree], seed=seed)
        hits += select_degree(v, y, method=method, seed=seed).degree == degree
    assert hits >= 2  # model selection is statistical: the right answer on most draws


def test_one_standard_error_rule_prefers_the_simpler_model():
    v, y = _noisy(TRUTHS[2], noise=0.05, seed=4)
    sel = select_degree(v, y, method='cv')
    i_best = int(np.argmin(sel.scores))
    assert sel.degree <= sel.degrees[i_best]
    assert sel.scores[sel.degrees.index(sel.degree)] <= sel.scores[i_best] + sel.score_se[i_best]


@pytest.mark.parametrize('degree', [0, 1, 3, 5, 7, 9, 10])
def test_ascending_power_coefficients_reproduce_the_fit(degree):
    rng = np.random.default_rng(degree)
    v = rng.uniform(5.0, 30.0, 200)
    y = np.sin(v / 5.0) + rng.normal(0.0, 0.01, v.size)
    fit = fit_polynomial(v, y, degree)
    grid = np.linspace(5.0, 30.0, 400)
    assert fit.power_coefficients.shape == (degree + 1,)
    np.testing.assert_allclose(P.polyval(grid, fit.power_coefficients), fit(grid), rtol=0,
                               atol=1e-9)


def test_degree_above_points_is_capped_with_a_warning(caplog):
    v = np.array([5.0, 8.0, 12.0])
    y = np.array([0.1, 0.3, 0.2])
    with caplog.at_level(logging.WARNING):
        fit = fit_polynomial(v, y, 9, label='a_di')
    assert fit.degree == 2 and fit.requested_degree == 9
    assert 'capped' in caplog.text and 'a_di' in caplog.text
    np.testing.assert_allclose(fit(v), y, atol=1e-12)  # interpolates exactly
    assert cap_degree(3, 10) == 3


def test_single_point_and_constant_data_fit_degree_zero():
    fit = fit_polynomial(np.array([10.0]), np.array([0.3]), 5)
    assert fit.degree == 0 and fit(10.0) == pytest.approx(0.3)
    assert select_degree(np.array([10.0]), np.array([0.3])).degree == 0
    v = np.linspace(5, 30, 40)
    const = fit_polynomial(v, np.full(40, 0.2), 2)
    assert np.isnan(const.r2)
    with pytest.raises(ValueError, match='no data'):
        fit_polynomial(np.array([]), np.array([]), 1)


def test_band_brackets_the_curve_and_narrows_with_data():
    v, y = _noisy(TRUTHS[2], n=40, seed=1)
    small = fit_polynomial(v, y, 2)
    v2, y2 = _noisy(TRUTHS[2], n=400, seed=1)
    large = fit_polynomial(v2, y2, 2)
    grid = np.linspace(6, 29, 50)
    lo, hi = small.band(grid)
    assert np.all(lo < small(grid)) and np.all(hi > small(grid))
    lo2, hi2 = large.band(grid)
    assert np.mean(hi2 - lo2) < np.mean(hi - lo)
    assert 0.9 < small.r2 <= 1.0 and np.isfinite(small.cv_rmse)


def test_bad_method_rejected():
    with pytest.raises(ValueError, match='selection method'):
        select_degree(np.arange(5.0), np.arange(5.0), method='bic')
