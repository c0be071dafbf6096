"""Batch engine == scalar reference; failures are values; determinism."""

import math

import numpy as np
import pytest

from flap_sim.core.batch import evaluate_batch
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import STATUSES, EvaluationProtocol
from flap_sim.core.reference import evaluate_reference

# short flights: the numpy reference runs ~2.5 s per simulated second
SHORT = EvaluationProtocol(duration_s=0.3, window_s=0.2)


def _random(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return DESIGN_LOWER + rng.random((n, 8)) * (DESIGN_UPPER - DESIGN_LOWER)


def _agree(genes: np.ndarray, protocol: EvaluationProtocol) -> None:
    batch = evaluate_batch(genes, protocol)
    for g, b in zip(genes, batch, strict=True):
        r = evaluate_reference(g, protocol)
        assert b.status == r.status
        assert b.speed_mps == pytest.approx(r.speed_mps, rel=1e-9, abs=1e-12)
        assert b.power_w == pytest.approx(r.power_w, rel=1e-9, abs=1e-12)
        assert b.net_power_w == pytest.approx(r.net_power_w, rel=1e-9, abs=1e-9)


def test_batch_equals_reference_10_vectors():
    _agree(_random(10, 0), SHORT)


@pytest.mark.slow
def test_batch_equals_reference_100_vectors():
    _agree(_random(100, 1), SHORT)


@pytest.mark.slow
def test_batch_equals_reference_longer_flight():
    _agree(_random(3, 2), EvaluationProtocol(duration_s=2.0, window_s=1.0))


def _check_values(results) -> None:
    for r in results:
        assert r.status in STATUSES
        for v in (r.speed_mps, r.power_w, r.net_power_w, r.altitude_change_m,
                  r.altitude_band_m, r.window_s, r.violation):
            assert math.isfinite(v)
        if r.status == 'invalid':
            assert r.reason
        if r.status == 'ok':
            assert r.violation == 0.0
        else:
            assert r.violation > 0.0


def test_failures_are_values_fuzz():
    protocol = EvaluationProtocol(duration_s=0.5, window_s=0.25)
    genes = _random(10_000, 3)
    _check_values(evaluate_batch(genes, protocol))


def test_outside_box_and_nonfinite_are_invalid():
    rng = np.random.default_rng(4)
    genes = _random(20, 5)
    idx = rng.integers(0, 8, 20)
    width = DESIGN_UPPER - DESIGN_LOWER
    genes[np.arange(20), idx] = np.where(rng.random(20) < 0.5,
                                         DESIGN_LOWER[idx] - 0.01 * width[idx],
                                         DESIGN_UPPER[idx] + 0.01 * width[idx])
    genes[0, 1] = math.nan
    genes[1, 0] = math.inf
    genes[2, 1] = 0.0
    results = evaluate_batch(genes, SHORT)
    _check_values(results)
    assert all(r.status == 'invalid' and 'outside' in r.reason for r in results)
    assert evaluate_reference(genes[0], SHORT).status == 'invalid'


def test_invalid_violation_grows_when_earlier():
    protocol = EvaluationProtocol(duration_s=5.0, window_s=1.0)
    results = [r for r in evaluate_batch(_random(200, 6), protocol) if r.status == 'invalid']
    results.sort(key=lambda r: r.sim_time_s)
    v = [r.violation for r in results]
    assert len(v) > 2 and all(a >= b for a, b in zip(v[:-1], v[1:], strict=True))
    assert min(v) > 999.0


def test_determinism_and_thread_independence():
    genes = _random(6, 7)
    a = evaluate_batch(genes, SHORT, threads=1)
    b = evaluate_batch(genes, SHORT, threads=2)
    c = evaluate_batch(genes, SHORT)
    for x, y, z in zip(a, b, c, strict=True):
        assert (x.speed_mps, x.power_w, x.status) == (y.speed_mps, y.power_w, y.status)
        assert (x.speed_mps, x.power_w, x.status) == (z.speed_mps, z.power_w, z.status)
