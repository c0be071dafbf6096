"""Batch engine == scalar reference; failures are values; determinism."""

import math

import numpy as np
import pytest

from flap_sim.commands import parse_gait
from flap_sim.core import lanes, vecmath
from flap_sim.core.aircraft import Aircraft
from flap_sim.core.batch import MIN_LANE_POPULATION, evaluate_batch
from flap_sim.core.dynamics import model_params
from flap_sim.core.kernel_layout import C_CHORD, C_RHO, model_arrays
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES
from flap_sim.core.lanes import LANES, SLICE_STEPS
from flap_sim.core.protocol import STATUSES, EvaluationProtocol
from flap_sim.core.reference import evaluate_reference

# short flights: the numpy reference runs ~2.5 s per simulated second
SHORT = EvaluationProtocol(duration_s=0.3, window_s=0.2)


def _random(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return DESIGN_LOWER + rng.random((n, 8)) * (DESIGN_UPPER - DESIGN_LOWER)


def _agree(genes: np.ndarray, protocol: EvaluationProtocol) -> None:
    batch = evaluate_batch(genes, protocol, precision='float64')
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
    # rows inside the box but for one non-finite gene: only the non-finite guard refuses them
    inside = _random(3, 9)
    spoilt = [(0, 1, math.nan), (1, 0, math.inf), (2, 5, -math.inf)]
    for row, gene, value in spoilt:
        inside[row, gene] = value
    results = evaluate_batch(inside, SHORT)
    _check_values(results)
    for (row, gene, _), r in zip(spoilt, results, strict=True):
        for got in (r, evaluate_reference(inside[row], SHORT)):
            assert got.status == 'invalid' and got.sim_time_s == 0.0  # refused, not flown
            assert got.reason == f'{GENE_NAMES[gene]} outside the design box', got.reason
            assert math.isfinite(got.violation)


def test_the_altitude_band_decides_level_flight_and_grades_the_excess():
    """One flight, judged at bands just above and just below its own altitude deviation: level
    above, not level below with the excess as its violation, in the batch engine and in the
    reference alike."""
    from dataclasses import replace

    protocol = EvaluationProtocol(duration_s=4.0, window_s=2.0)
    genes = _random(64, 11)
    flown = [(g, r) for g, r in zip(genes, evaluate_batch(genes, protocol), strict=True)
             if r.status != 'invalid' and r.altitude_band_m > 0.05]
    assert flown, 'no gait flew the short protocol'
    gait, first = flown[0]
    dev = first.altitude_band_m
    for band, status in ((dev + 0.01, 'ok'), (dev - 0.01, 'not_level')):
        judged = replace(protocol, altitude_band_m=band)
        for r in (evaluate_batch(gait[None, :], judged)[0], evaluate_reference(gait, judged)):
            assert r.status == status, (band, dev, r)
            assert r.violation == (pytest.approx(dev - band, abs=1e-6) if status == 'not_level'
                                   else 0.0)
            assert r.altitude_band_m == pytest.approx(dev, rel=1e-6)  # mixed precision


def test_invalid_violation_grows_when_earlier():
    protocol = EvaluationProtocol(duration_s=5.0, window_s=1.0)
    results = [r for r in evaluate_batch(_random(200, 6), protocol) if r.status == 'invalid']
    results.sort(key=lambda r: r.sim_time_s)
    v = [r.violation for r in results]
    assert len(v) > 2 and all(a >= b for a, b in zip(v[:-1], v[1:], strict=True))
    assert min(v) > 999.0


def test_vecmath_matches_libm():
    rng = np.random.default_rng(8)
    y = rng.normal(size=20_000) * rng.choice([1e-6, 1.0, 1e6], 20_000)
    x = rng.normal(size=20_000)
    for a, b in list(zip(y, x, strict=True)) + [(0.0, -0.0), (-0.0, -1.0), (0.0, 0.0),
                                                (1.0, 0.0), (-1.0, 0.0), (-0.0, 2.0)]:
        ref = math.atan2(a, b)
        assert vecmath.atan2(a, b) == pytest.approx(ref, rel=4.5e-16, abs=1e-300)
        assert math.copysign(1.0, vecmath.atan2(a, b)) == math.copysign(1.0, ref)
    for v in np.concatenate([rng.uniform(-600.0, 600.0, 5000), rng.uniform(-40.0, 30.0, 5000)]):
        assert vecmath.exp(v) == pytest.approx(math.exp(v), rel=4.5e-16)
    for v in np.concatenate([rng.uniform(-4.0, 4.0, 5000), rng.uniform(0.0, 2000.0, 5000)]):
        s, c = vecmath.sin_cos(v)
        assert s == pytest.approx(math.sin(v), rel=1e-15, abs=3e-16)
        assert c == pytest.approx(math.cos(v), rel=1e-15, abs=3e-16)


def test_lane_kernel_equals_scalar_kernel_and_reference():
    genes = _random(40, 9)
    lanes = evaluate_batch(genes, SHORT, kernel='lanes', precision='float64')
    scalar = evaluate_batch(genes, SHORT, kernel='scalar')
    for a, b in zip(lanes, scalar, strict=True):
        assert a.status == b.status
        assert a.speed_mps == pytest.approx(b.speed_mps, rel=1e-12, abs=1e-12)
        assert a.power_w == pytest.approx(b.power_w, rel=1e-12, abs=1e-12)
    for g, a in zip(genes[:3], lanes[:3], strict=True):
        r = evaluate_reference(g, SHORT)
        assert a.speed_mps == pytest.approx(r.speed_mps, rel=1e-9, abs=1e-12)
        assert a.power_w == pytest.approx(r.power_w, rel=1e-9, abs=1e-12)


def test_lane_kernel_independent_of_threads_and_order():
    genes = _random(3 * MIN_LANE_POPULATION + 5, 10)
    protocol = EvaluationProtocol(duration_s=1.0, window_s=0.5)
    a = evaluate_batch(genes, protocol, threads=1)
    b = evaluate_batch(genes, protocol, threads=2)
    perm = np.random.default_rng(11).permutation(len(genes))
    c = evaluate_batch(genes[perm], protocol, threads=2)
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        z = c[int(np.flatnonzero(perm == i)[0])]
        assert (x.speed_mps, x.power_w, x.status, x.reason) == (
            y.speed_mps, y.power_w, y.status, y.reason)
        assert (x.speed_mps, x.power_w, x.status, x.reason) == (
            z.speed_mps, z.power_w, z.status, z.reason)


def test_a_parked_individual_resumes_with_the_values_it_left():
    """More individuals than lanes, flights of several slices: lanes are shared round robin
    (``lanes.SLICE_STEPS``), each flight parked and resumed many times, and every individual
    gives the bits it gives alone in a batch of its own (nothing parked)."""
    protocol = EvaluationProtocol(duration_s=6.0, window_s=2.0)
    assert protocol.duration_s / protocol.dt_s > 5 * SLICE_STEPS
    rng = np.random.default_rng(15)
    flying = np.repeat(parse_gait([])[None, :], 2 * LANES + 5, axis=0)
    flying[:, 1] = rng.uniform(0.5, 0.7, len(flying))
    genes = np.concatenate([flying, _random(9, 16)])[rng.permutation(len(flying) + 9)]
    fields = ('speed_mps', 'power_w', 'net_power_w', 'violation', 'status', 'reason',
              'sim_time_s', 'altitude_change_m')
    for precision in ('mixed', 'float64'):
        batch = evaluate_batch(genes, protocol, threads=1, precision=precision)
        assert sum(r.sim_time_s == protocol.duration_s for r in batch) > LANES  # some wait
        for g, r in zip(genes, batch, strict=True):
            alone = evaluate_batch(g[None, :], protocol, threads=1, precision=precision)[0]
            assert [getattr(r, f) for f in fields] == [getattr(alone, f) for f in fields]


def test_determinism_and_thread_independence():
    genes = _random(6, 7)
    a = evaluate_batch(genes, SHORT, threads=1)
    b = evaluate_batch(genes, SHORT, threads=2)
    c = evaluate_batch(genes, SHORT)
    for x, y, z in zip(a, b, c, strict=True):
        assert (x.speed_mps, x.power_w, x.status) == (y.speed_mps, y.power_w, y.status)
        assert (x.speed_mps, x.power_w, x.status) == (z.speed_mps, z.power_w, z.status)


def test_results_do_not_depend_on_batch_size_or_chunking():
    """The ROS backend evaluates chunks; a gait must give the same bits in any chunk."""
    genes = _random(20, 12)
    protocol = EvaluationProtocol(duration_s=1.0, window_s=0.5)
    whole = evaluate_batch(genes, protocol, threads=2)
    for size in (1, 3, 7):
        parts = [r for s in range(0, len(genes), size)
                 for r in evaluate_batch(genes[s:s + size], protocol, threads=1)]
        assert [(r.speed_mps, r.power_w, r.net_power_w, r.violation, r.status) for r in parts] == [
            (r.speed_mps, r.power_w, r.net_power_w, r.violation, r.status) for r in whole]


def test_mixed_precision_is_close_to_float64_and_deterministic():
    """float32 strips move results by parts in 1e6 on short flights, the same bits every time."""
    genes = _random(24, 13)
    protocol = EvaluationProtocol(duration_s=2.0, window_s=1.0)
    f64 = evaluate_batch(genes, protocol, precision='float64')
    mixed = evaluate_batch(genes, protocol, precision='mixed')
    again = evaluate_batch(genes[::-1], protocol, precision='mixed', threads=1)[::-1]
    assert any(a.speed_mps != b.speed_mps for a, b in zip(f64, mixed, strict=True))
    for a, b, c in zip(f64, mixed, again, strict=True):
        assert (b.speed_mps, b.power_w, b.status) == (c.speed_mps, c.power_w, c.status)
        if a.status != 'invalid':
            assert b.status == a.status
            assert b.speed_mps == pytest.approx(a.speed_mps, rel=1e-5, abs=1e-6)
            assert b.power_w == pytest.approx(a.power_w, rel=1e-5, abs=1e-6)


def test_vecmath_float32_matches_libm():
    rng = np.random.default_rng(14)
    y = (rng.normal(size=5000) * rng.choice([1e-3, 1.0, 1e3], 5000)).astype(np.float32)
    x = rng.normal(size=5000).astype(np.float32)
    for a, b in list(zip(y, x, strict=True)) + [(0.0, -1.0), (-0.0, -1.0), (0.0, 0.0),
                                                (1.0, 0.0), (-1.0, 0.0), (-0.0, 2.0)]:
        got = vecmath.atan2_f32(np.float32(a), np.float32(b))
        assert got == pytest.approx(math.atan2(float(a), float(b)), rel=3e-7, abs=1e-30)
    for v in rng.uniform(-80.0, 80.0, 5000).astype(np.float32):
        got = vecmath.exp_f32(v)
        assert got == pytest.approx(math.exp(float(v)), rel=3e-7)


@pytest.mark.parametrize('shape', [(8, 7), (7,), (2, 8, 1), (0,), (3, 9)])
def test_population_must_be_n_by_8(shape):
    with pytest.raises(ValueError, match=r'\(N, 8\) array.*got shape'):
        evaluate_batch(np.zeros(shape), SHORT)


def test_unknown_precision_is_refused():
    with pytest.raises(ValueError, match='precision=.*not one of mixed, float64'):
        evaluate_batch(_random(2, 15), SHORT, precision='half')


def test_float32_strips_agree_with_float64_and_stay_finite_in_still_air():
    """The float32 strips (compiled with FMA contraction) against the IEEE float64 ones on the
    same panel air: within 2e-5 of each panel sum's scale; lanes whose air is still (no force)
    or nearly so (squares that are subnormal or zero in float32) finite, never a NaN."""
    cst, st_s, st_w, _, n_in, *_ = model_arrays(model_params(Aircraft()))
    L = LANES
    rng = np.random.default_rng(21)
    pan = rng.uniform(-15.0, 15.0, (8, L))  # a_c, b_c, a_n, b_n of both panels, per lane
    still = {0: 0.0, 1: 5e-20, 2: 1e-19, 3: 1e-30}  # lane: air speed at every strip
    for ln, v in still.items():
        pan[:, ln] = 0.0
        pan[0, ln] = pan[4, ln] = v  # chordwise air v, no span gradient
    W = np.zeros(lanes.N_ROWS * L)
    W[lanes.R_PAN * L:(lanes.R_PAN + 8) * L] = pan.ravel()
    half_rho_c = 0.5 * cst[C_RHO] * cst[C_CHORD]
    W32, W64 = W.copy(), W.copy()
    lanes._strips_f32(W32, n_in, half_rho_c, cst, st_s, st_w, np.zeros((8, L), np.float32))
    lanes._strips_f64(W64, n_in, half_rho_c, cst, st_s, st_w, np.zeros((8, L)))
    s32 = W32[lanes.R_SUM * L:(lanes.R_SUM + 8) * L].reshape(8, L)
    s64 = W64[lanes.R_SUM * L:(lanes.R_SUM + 8) * L].reshape(8, L)
    assert np.all(np.isfinite(s32))
    assert np.all(s32[:, 0] == 0.0) and np.all(s64[:, 0] == 0.0)
    assert np.max(np.abs(s32[:, 1:4])) < 1e-30
    moving = [ln for ln in range(L) if ln not in still]
    scale = np.max(np.abs(s64[:, moving]), axis=1, keepdims=True)
    assert np.max(np.abs(s32[:, moving] - s64[:, moving]) / scale) < 2e-5
    assert not np.array_equal(s32[:, moving], s64[:, moving])  # float32 really ran
