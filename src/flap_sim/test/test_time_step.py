"""The default time step meets the convergence criterion of ``flap_sim.core.convergence``."""

from __future__ import annotations

import numpy as np
import pytest

from flap_sim.core.convergence import (
    BAND_MARGIN_M,
    POWER_TOL_REL,
    SPEED_TOL_MPS,
    compare,
    load_gaits,
    study,
)
from flap_sim.core.protocol import EvaluationProtocol, EvaluationResult


def test_gait_set_is_large_and_mixed():
    genes, kinds = load_gaits()
    assert genes.shape[0] >= 300 and genes.shape[1] == 8
    counts = {k: kinds.count(k) for k in set(kinds)}
    assert set(counts) == {'front', 'near_front', 'random'}
    assert min(counts.values()) >= 60, counts
    assert np.all(np.isfinite(genes))


@pytest.mark.slow
def test_default_step_agrees_with_a_step_four_times_finer():
    genes, _ = load_gaits()
    protocol = EvaluationProtocol()
    result = study(genes, protocol.dt_s, protocol)
    assert result.completed >= 150, result  # the set exercises flights that complete
    assert result.status_flips_elsewhere == 0, result
    assert result.max_speed_diff_mps <= SPEED_TOL_MPS, result
    assert result.max_power_diff_rel <= POWER_TOL_REL, result
    assert result.passes


def _result(speed: float, power: float, band: float, status: str) -> EvaluationResult:
    return EvaluationResult(speed, power, power, 0.0, band, 20.0, 0.0, status)


def test_criterion_bites():
    p = EvaluationProtocol()
    ok = _result(11.0, 20.0, 0.5, 'ok')
    assert compare([ok], [ok], p, p.dt_s).passes
    # speed, power and a status flip away from the band limit each fail it
    assert not compare([_result(11.02, 20.0, 0.5, 'ok')], [ok], p, p.dt_s).passes
    assert not compare([_result(11.0, 20.2, 0.5, 'ok')], [ok], p, p.dt_s).passes
    flip = compare([_result(11.0, 20.0, 3.0, 'not_level')], [ok], p, p.dt_s)
    assert flip.status_flips_elsewhere == 1 and not flip.passes
    # a flip of a gait whose band sits at the limit is tolerated and counted
    edge = p.altitude_band_m + 0.5 * BAND_MARGIN_M
    near = compare([_result(11.0, 20.0, edge, 'not_level')],
                   [_result(11.0, 20.0, p.altitude_band_m - 0.01, 'ok')], p, p.dt_s)
    assert near.status_flips_near_band == 1 and near.passes


@pytest.mark.slow
def test_too_coarse_a_step_fails_the_criterion():
    """The criterion can fail on real flights: 10 ms is too coarse for this gait set."""
    genes, _ = load_gaits()
    assert not study(genes, 1e-2).passes
