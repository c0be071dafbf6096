"""Tests of the gait-model calibration (innovization.calibrate)."""

import argparse

import numpy as np
import pytest

from flap_controller.core.gait_model import GaitModel, ParameterModel
from flap_controller.core.gait_model_file import load_gait_model
from flap_optimizer.innovization.calibrate import calibrate_model, write_calibration_csv
from flap_optimizer.innovization.cli import register_calibrate
from flap_optimizer.innovization.figures import plot_calibration
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES
from flap_sim.core.protocol import EvaluationProtocol, EvaluationResult

PERIOD = GENE_NAMES.index('period_s')


def _model(lo=10.0, hi=20.0):
    """Every gene constant except the period, linear in the argument (0.3 s at lo, 0.5 at hi):
    a synthetic evaluator reads the argument back from the period."""
    mid = 0.5 * (DESIGN_LOWER + DESIGN_UPPER)
    params = {n: ParameterModel(0, (float(mid[i]),), 'rad') for i, n in enumerate(GENE_NAMES)}
    slope = 0.2 / (hi - lo)
    params['period_s'] = ParameterModel(1, (0.3 - slope * lo, slope), 's')
    return GaitModel((lo, hi), params)


def _argument(genes, lo=10.0, hi=20.0):
    return lo + (genes[PERIOD] - 0.3) / 0.2 * (hi - lo)


class Evaluator:
    """Flies 0.8 * argument + 1 m/s, a dip above 18, and crashes between 12 and 13."""

    def __call__(self, genes):
        out = []
        for g in np.atleast_2d(genes):
            a = _argument(g)
            v = 0.8 * a + 1.0 - (1.5 * (a - 18.0) if a > 18.0 else 0.0)
            crash = 12.0 < a < 13.0
            out.append(EvaluationResult(
                speed_mps=v, power_w=20.0, net_power_w=20.0, altitude_change_m=0.0,
                altitude_band_m=0.5, window_s=20.0, violation=5.0 if crash else 0.0,
                status='invalid' if crash else 'ok', reason='pitch' if crash else ''))
        return out


def test_calibration_inverts_the_flown_speed_without_crossing_a_crash(tmp_path):
    protocol = EvaluationProtocol()
    model, rows = calibrate_model(_model(), Evaluator(), protocol, points=41)
    assert len(rows) == 41 and sum(not r['valid'] for r in rows) == 3  # 12.25, 12.5, 12.75
    lo, hi = model.speed_domain_mps
    assert lo == pytest.approx(0.8 * 10.0 + 1.0) and hi == pytest.approx(0.8 * 18.0 + 1.0)
    for v in (9.5, 10.5, 12.0, 13.3, 15.0):
        a = _argument(model.kinematics(v))
        assert 0.8 * a + 1.0 == pytest.approx(v, abs=1e-9)
    # 10.6-11.4 m/s would need the crashed arguments: the nearest measured flight instead
    assert _argument(model.kinematics(10.7)) == pytest.approx(12.0)
    assert _argument(model.kinematics(11.3)) == pytest.approx(13.0)
    # above 18 the speed falls again (0.8 - 1.5 < 0): 15.4 is flown at ~17.5, not on the dip
    assert _argument(model.kinematics(15.4)) == pytest.approx(18.0)
    assert model.metadata['fit_speed_domain_mps'] == [10.0, 20.0]
    text = write_calibration_csv(rows, tmp_path / 'c.csv').read_text()
    assert 'nan' not in text.lower() and text.count('False') == 3
    assert plot_calibration(rows, model, tmp_path / 'c.png').stat().st_size > 0
    with pytest.raises(ValueError, match='already calibrated'):
        calibrate_model(model, Evaluator(), protocol)


def test_calibration_leaves_out_flights_that_climb_or_dive():
    class Wild(Evaluator):
        """Between arguments 15.4 and 16.6 the gaits dive through a 30 m band, 4 m/s slower."""

        def __call__(self, genes):
            out = []
            for g, r in zip(np.atleast_2d(genes), super().__call__(genes), strict=True):
                if 15.4 < _argument(g) < 16.6:
                    r = r.__class__(**{**r.__dict__, 'speed_mps': r.speed_mps - 4.0,
                                       'altitude_band_m': 30.0, 'status': 'not_level'})
                out.append(r)
            return out
    protocol = EvaluationProtocol()
    model, rows = calibrate_model(_model(), Wild(), protocol, points=41)
    wild = [r for r in rows if 15.4 < r['argument_mps'] < 16.6]
    assert len(wild) == 5 and not any(r['valid'] for r in wild)
    assert model.metadata['calibration_max_band_m'] == 5.0
    # 13.5 m/s lies in the dive's arguments: the nearest steady flight (13.2 m/s at 15.25)
    assert _argument(model.kinematics(13.5)) == pytest.approx(15.25)
    # counting the dive, the inverse would use the jump from it to 16.75 (flies 14.4 m/s)
    loose, _ = calibrate_model(_model(), Wild(), protocol, points=41, max_band_m=50.0)
    assert _argument(loose.kinematics(13.5)) == pytest.approx(16.5 + 3.3 / 4.2 * 0.25)
    with pytest.raises(ValueError, match=r'max_band_m=0\.0 must be a finite number'):
        calibrate_model(_model(), Wild(), protocol, max_band_m=0.0)


def test_calibration_refuses_a_model_that_flies_nothing():
    class Crash(Evaluator):
        def __call__(self, genes):
            return [EvaluationResult(5.0, 1.0, 1.0, -50.0, 50.0, 20.0, 9.0, 'invalid', 'pitch')
                    for _ in np.atleast_2d(genes)]
    with pytest.raises(ValueError, match='only 0 of 9 model gaits fly a valid flight'):
        calibrate_model(_model(), Crash(), EvaluationProtocol(), points=9)
    with pytest.raises(ValueError, match=r'points=1 outside the allowed range \[2, 10000\]'):
        calibrate_model(_model(), Crash(), EvaluationProtocol(), points=1)


def test_calibrate_command_with_the_real_engine(tmp_path):
    """A gait whose dihedral amplitude grows with the argument flies faster: the real batch
    engine (a 2 s protocol, so that it runs in a second) gives an increasing calibration."""
    import math

    from flap_controller.core.gait_model_file import save_gait_model

    gait = [math.radians(30.0), 0.25, math.radians(2.0), math.radians(10.0), 0.25,
            math.radians(1.0), math.radians(15.0), 0.3]
    params = {n: ParameterModel(0, (gait[i],), 'rad') for i, n in enumerate(GENE_NAMES)}
    params['dihedral_amplitude_rad'] = ParameterModel(1, (gait[0] - 0.05 - 11 * 0.05, 0.05),
                                                      'rad')
    save_gait_model(GaitModel((11.0, 13.0), params), tmp_path / 'model.yaml')
    parser = argparse.ArgumentParser()
    register_calibrate(parser.add_subparsers())
    args = parser.parse_args(['calibrate', str(tmp_path / 'model.yaml'), '--out',
                              str(tmp_path / 'cal'), '--points', '5', '--duration-s', '2',
                              '--window-s', '1'])
    assert args.func(args) == 0
    cal = load_gait_model(tmp_path / 'cal' / 'model.yaml')
    argument, speed, valid = cal.calibration
    assert argument == (11.0, 11.5, 12.0, 12.5, 13.0) and all(valid)
    assert 13.0 < speed[0] < speed[-1] < 15.0 and list(speed) == sorted(speed)
    assert (tmp_path / 'cal' / 'calibration.png').stat().st_size > 0


def test_cli_calibrates_several_models_into_one_piecewise_model(tmp_path):
    import math

    from flap_controller.core.gait_model import PiecewiseGaitModel
    from flap_controller.core.gait_model_file import save_gait_model

    gait = [math.radians(30.0), 0.25, math.radians(2.0), math.radians(10.0), 0.25,
            math.radians(1.0), math.radians(15.0), 0.3]
    for name, domain, period in (('slow', (11.0, 12.0), 0.25), ('fast', (12.5, 13.0), 0.22)):
        params = {n: ParameterModel(0, (gait[i],), 'rad') for i, n in enumerate(GENE_NAMES)}
        params['period_s'] = ParameterModel(0, (period,), 's')
        save_gait_model(GaitModel(domain, params), tmp_path / name / 'model.yaml')
    parser = argparse.ArgumentParser()
    register_calibrate(parser.add_subparsers())
    args = parser.parse_args(['calibrate', str(tmp_path / 'fast' / 'model.yaml'),
                              str(tmp_path / 'slow' / 'model.yaml'), '--out',
                              str(tmp_path / 'cal'), '--points', '3', '--duration-s', '2',
                              '--window-s', '1'])
    assert args.func(args) == 0
    for i in (0, 1):
        assert load_gait_model(tmp_path / 'cal' / f'piece{i}' / 'model.yaml').calibration
        assert (tmp_path / 'cal' / f'piece{i}' / 'calibration.png').stat().st_size > 0
    model = load_gait_model(tmp_path / 'cal' / 'model.yaml')
    assert isinstance(model, PiecewiseGaitModel) and len(model.pieces) == 2
    assert all(p.calibration is not None for p in model.pieces)
    lo, hi = model.speed_domain_mps
    assert model.piece(lo).speed_domain_mps[0] == lo and model.piece(hi).speed_domain_mps[1] == hi
    # the two pieces fly different periods: each speed gets its own piece's gait
    assert {round(float(model.kinematics(v)[1]), 3) for v in (lo, hi)} == {0.25, 0.22}
    args = parser.parse_args(['calibrate', str(tmp_path / 'cal' / 'model.yaml'), '--out',
                              str(tmp_path / 'again')])
    with pytest.raises(ValueError, match='piece 0: already calibrated'):
        args.func(args)
    # an uncalibrated piecewise model (flap analyze of a front with branches) is calibrated
    # piece by piece into the same layout
    pieces = tuple(load_gait_model(tmp_path / n / 'model.yaml') for n in ('slow', 'fast'))
    save_gait_model(PiecewiseGaitModel(pieces, {}), tmp_path / 'pw' / 'model.yaml')
    args = parser.parse_args(['calibrate', str(tmp_path / 'pw' / 'model.yaml'), '--out',
                              str(tmp_path / 'pwcal'), '--points', '3', '--duration-s', '2',
                              '--window-s', '1'])
    assert args.func(args) == 0
    combined = load_gait_model(tmp_path / 'pwcal' / 'model.yaml')
    assert isinstance(combined, PiecewiseGaitModel) and len(combined.pieces) == 2
    assert all(p.calibration is not None for p in combined.pieces)
    assert (tmp_path / 'pwcal' / 'piece1' / 'calibration.csv').is_file()


def test_a_piece_that_flies_nothing_is_left_out_and_said_so(tmp_path, monkeypatch):
    import json

    from flap_controller.core.gait_model import PiecewiseGaitModel
    from flap_controller.core.gait_model_file import save_gait_model
    from flap_optimizer.innovization import baseline

    monkeypatch.setattr(baseline, 'default_evaluator', lambda *a, **k: Evaluator())
    crash = GaitModel((12.2, 12.8), _model().parameters)  # all inside the crash band
    good = GaitModel((14.0, 16.0), _model().parameters)
    save_gait_model(PiecewiseGaitModel((crash, good), {}), tmp_path / 'pw.yaml')
    parser = argparse.ArgumentParser()
    register_calibrate(parser.add_subparsers())
    args = parser.parse_args(['calibrate', str(tmp_path / 'pw.yaml'), '--out',
                              str(tmp_path / 'cal'), '--points', '3'])
    assert args.func(args) == 0
    pieces = json.loads((tmp_path / 'cal' / 'calibration.json').read_text())['pieces']
    assert [p['kept'] for p in pieces] == [False, True]
    assert 'only 0 of 3 model gaits fly' in pieces[0]['reason']
    assert pieces[1]['speed_domain_mps'] == pytest.approx([0.8 * 14 + 1, 0.8 * 16 + 1])
    # the evidence is kept, no model is written for the piece, the others are calibrated
    assert len((tmp_path / 'cal' / 'piece0' / 'calibration.csv').read_text().splitlines()) == 4
    assert not (tmp_path / 'cal' / 'piece0' / 'model.yaml').exists()
    model = load_gait_model(tmp_path / 'cal' / 'model.yaml')
    assert not isinstance(model, PiecewiseGaitModel) and model.calibration is not None
    assert model.speed_domain_mps == pytest.approx((12.2, 13.8))
    # every piece flying nothing is an error naming each
    save_gait_model(PiecewiseGaitModel((crash, crash), {}), tmp_path / 'bad.yaml')
    args = parser.parse_args(['calibrate', str(tmp_path / 'bad.yaml'), '--out',
                              str(tmp_path / 'bad'), '--points', '3'])
    with pytest.raises(ValueError, match='no piece of the model could be calibrated: piece 0: '
                                         'only 0 of 3 .*; piece 1: only 0 of 3'):
        args.func(args)
