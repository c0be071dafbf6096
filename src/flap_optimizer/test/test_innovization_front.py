"""Tests of merging both experiments into the U-shaped front (innovization.front)."""

import logging

import numpy as np

from flap_optimizer.innovization.front import (
    dominated_by_front,
    find_gaps,
    merge_fronts,
    non_dominated,
)
from flap_optimizer.innovization.runs import RunFront


def _run(experiment, run, speeds, powers):
    speeds = np.asarray(speeds, dtype=float)
    genes = np.tile(np.linspace(0.1, 0.8, 8), (speeds.size, 1)) + speeds[:, None] * 1e-3
    return RunFront(experiment, run, genes, speeds, np.asarray(powers, dtype=float), 100,
                    f'synthetic {experiment} {run}')


def _brute(s, p, maximize):
    s = -s if maximize else s
    keep = []
    for i in range(s.size):
        dom = (s <= s[i]) & (p <= p[i]) & ((s < s[i]) | (p < p[i]))
        keep.append(not dom.any())
    return np.array(keep)


def test_non_dominated_matches_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(20):
        s = rng.integers(0, 6, 30).astype(float)  # ties on purpose
        p = rng.integers(0, 6, 30).astype(float)
        for maximize in (True, False):
            np.testing.assert_array_equal(non_dominated(s, p, maximize), _brute(s, p, maximize))


def test_merge_builds_the_u_from_both_branches():
    v = np.linspace(5, 30, 51)
    u = 24 + 0.3 * (v - 10.7) ** 2
    fast = _run('max_speed', 0, v[v >= 10], u[v >= 10])
    slow = _run('min_speed', 0, v[v <= 11], u[v <= 11])
    # dominated clutter: above the U on both sides
    clutter = _run('max_speed', 1, [8.0, 20.0, 11.0], [60.0, 200.0, 50.0])
    front = merge_fronts([fast, slow, clutter])
    assert front.speed_mps.min() == 5 and front.speed_mps.max() == 30
    assert front.power_w[front.argmin_power] == u.min()
    points = set(zip(front.speed_mps.tolist(), front.power_w.tolist(), strict=True))
    assert not points & {(8.0, 60.0), (20.0, 200.0), (11.0, 50.0)}
    assert front.n_points == 51  # the two branches overlap on 10-11 m/s without duplicates
    assert np.all(np.diff(front.speed_mps) >= 0)
    counts = front.branch_counts()
    assert counts['max_speed'] > 0 and counts['min_speed'] > 0
    assert front.gaps == ()


def test_single_run_and_gap_warn(caplog):
    v = np.concatenate([np.linspace(10, 14, 20), np.linspace(24, 30, 20)])
    with caplog.at_level(logging.WARNING):
        front = merge_fronts([_run('max_speed', 0, v, 20 + v ** 2 / 10)])
    assert front.n_points == 40  # faster costs more: every point is a trade-off
    assert front.gaps == ((14.0, 24.0),)
    text = caplog.text
    assert 'only one run' in text and 'no min_speed run' in text and 'gap' in text


def test_gap_detection():
    v = np.concatenate([np.linspace(10, 14, 20), np.linspace(24, 30, 20)])
    assert find_gaps(v) == [(14.0, 24.0)]
    assert find_gaps(np.linspace(5, 30, 50)) == []


def test_dominated_by_front_uses_the_side_of_the_u():
    s = np.array([6.0, 8.0, 10.0, 15.0, 20.0])
    p = np.array([30.0, 26.0, 24.0, 30.0, 50.0])
    assert dominated_by_front(14.0, 35.0, s, p)  # 15 m/s at 30 W beats it
    assert not dominated_by_front(21.0, 55.0, s, p)  # faster than anything on the front
    assert dominated_by_front(7.0, 31.0, s, p)  # 6 m/s at 30 W is slower and cheaper
    assert not dominated_by_front(5.0, 40.0, s, p)
    assert not dominated_by_front(10.0, 24.0, s, p)  # a front point itself
