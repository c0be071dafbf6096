"""Tests of the gait model file (model.yaml): round trip, every malformed case, safe outputs."""

import math

import numpy as np
import pytest
import yaml

from flap_controller.core.gait_model import (
    MODEL_FORMAT,
    GaitModel,
    ParameterModel,
    PiecewiseGaitModel,
)
from flap_controller.core.gait_model_file import load_gait_model, model_to_dict, save_gait_model
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES


def _model() -> GaitModel:
    mid = 0.5 * (DESIGN_LOWER + DESIGN_UPPER)
    params = {}
    for i, name in enumerate(GENE_NAMES):
        # a steep cubic so that outputs leave the box outside the domain and near its ends
        params[name] = ParameterModel(degree=3, coefficients=(mid[i], 0.01, -0.002, 1e-4),
                                      unit='rad', r2=0.9, cv_rmse=0.01)
    return GaitModel(speed_domain_mps=(6.0, 28.0), parameters=params,
                     metadata={'selection': {'method': 'cv'}})


def _write(tmp_path, data):
    path = tmp_path / 'model.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return path


def test_round_trip_preserves_every_number(tmp_path):
    model = _model()
    save_gait_model(model, tmp_path / 'm.yaml')
    loaded = load_gait_model(tmp_path / 'm.yaml')
    assert loaded.speed_domain_mps == model.speed_domain_mps
    assert loaded.parameters == model.parameters
    assert loaded.metadata['selection'] == {'method': 'cv'}
    for v in (6.0, 10.3, 27.9):
        np.testing.assert_array_equal(loaded.kinematics(v), model.kinematics(v))


def test_undefined_fit_stats_round_trip_as_nan(tmp_path):
    model = _model()
    params = dict(model.parameters)
    params['period_s'] = ParameterModel(degree=0, coefficients=(0.5,), unit='s')
    save_gait_model(GaitModel((6.0, 28.0), params), tmp_path / 'm.yaml')
    loaded = load_gait_model(tmp_path / 'm.yaml').parameters['period_s']
    assert math.isnan(loaded.r2) and math.isnan(loaded.cv_rmse)


def _mutations():
    def drop_gene(d):
        del d['parameters']['period_s']

    def bad_format(d):
        d['format'] = 'flap-gait-model/0'

    def no_format(d):
        del d['format']

    def count(d):
        d['parameters']['period_s']['coefficients'] = [0.5, 0.1]

    def nan_coef(d):
        d['parameters']['period_s']['coefficients'][1] = float('nan')

    def inf_coef(d):
        d['parameters']['period_s']['coefficients'][1] = float('inf')

    def text_coef(d):
        d['parameters']['period_s']['coefficients'][1] = 'x'

    def float_degree(d):
        d['parameters']['period_s']['degree'] = 3.0

    def negative_degree(d):
        d['parameters']['period_s']['degree'] = -1

    def no_degree(d):
        del d['parameters']['period_s']['degree']

    def reversed_domain(d):
        d['speed_domain_mps'] = [20.0, 10.0]

    def nan_domain(d):
        d['speed_domain_mps'] = [float('nan'), 10.0]

    def short_domain(d):
        d['speed_domain_mps'] = [10.0]

    def negative_domain(d):
        d['speed_domain_mps'] = [-1.0, 10.0]

    def unknown_gene(d):
        d['parameters']['wing_colour'] = dict(d['parameters']['period_s'])

    def params_not_mapping(d):
        d['parameters'] = [1, 2]

    return {
        'missing gene': (drop_gene, 'period_s'),
        'wrong format': (bad_format, 'format'),
        'no format': (no_format, 'format'),
        'coefficient count': (count, 'coefficients'),
        'nan coefficient': (nan_coef, 'finite'),
        'inf coefficient': (inf_coef, 'finite'),
        'text coefficient': (text_coef, 'number'),
        'float degree': (float_degree, 'degree'),
        'negative degree': (negative_degree, 'degree'),
        'missing degree': (no_degree, 'degree'),
        'reversed domain': (reversed_domain, 'speed_domain_mps'),
        'nan domain': (nan_domain, 'speed_domain_mps'),
        'short domain': (short_domain, 'speed_domain_mps'),
        'negative domain': (negative_domain, 'speed_domain_mps'),
        'unknown gene': (unknown_gene, 'wing_colour'),
        'parameters not a mapping': (params_not_mapping, 'parameters'),
    }


@pytest.mark.parametrize('case', sorted(_mutations()))
def test_malformed_file_raises_naming_the_problem(tmp_path, case):
    mutate, needle = _mutations()[case]
    data = model_to_dict(_model())
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ValueError, match=needle):
        load_gait_model(path)


def test_not_yaml_or_missing_file_raise_value_error(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('format: [unclosed', encoding='utf-8')
    with pytest.raises(ValueError, match='YAML'):
        load_gait_model(bad)
    with pytest.raises(ValueError, match='cannot read'):
        load_gait_model(tmp_path / 'absent.yaml')
    (tmp_path / 'list.yaml').write_text('- 1\n', encoding='utf-8')
    with pytest.raises(ValueError, match='mapping'):
        load_gait_model(tmp_path / 'list.yaml')


def test_a_model_file_cannot_run_code(tmp_path):
    """A model.yaml is a file users pass around: a Python tag in it is refused as YAML, with
    the file named, before anything is built (the loader is PyYAML's safe one, in C here)."""
    marker = tmp_path / 'ran'
    data = model_to_dict(_model())
    data['fitted_by'] = 'PLACEHOLDER'
    text = yaml.safe_dump(data, sort_keys=False).replace(
        'PLACEHOLDER', f"!!python/object/apply:os.system ['touch {marker}']")
    path = tmp_path / 'model.yaml'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(ValueError, match='not valid YAML') as err:
        load_gait_model(path)
    assert str(path) in str(err.value)
    assert not marker.exists()
    # the model itself, without the tag, loads: the refusal is the tag's
    path.write_text(text.replace(f"!!python/object/apply:os.system ['touch {marker}']", 'x'),
                    encoding='utf-8')
    assert load_gait_model(path).speed_domain_mps == _model().speed_domain_mps


def test_format_tag_is_written():
    assert model_to_dict(_model())['format'] == MODEL_FORMAT


@pytest.mark.parametrize('speed', [-1e300, -5.0, 0.0, 6.0, 13.7, 28.0, 40.0, 1e300,
                                   math.inf, -math.inf])
def test_kinematics_always_finite_and_inside_the_box(speed):
    genes = _model().kinematics(speed)
    assert genes.shape == (8,)
    assert np.all(np.isfinite(genes))
    assert np.all(genes >= DESIGN_LOWER) and np.all(genes <= DESIGN_UPPER)


def test_kinematics_clips_an_out_of_box_polynomial():
    params = {n: ParameterModel(1, (100.0, 10.0), 'rad') for n in GENE_NAMES}
    model = GaitModel((5.0, 10.0), params)
    np.testing.assert_array_equal(model.kinematics(7.0), DESIGN_UPPER)


def test_kinematics_evaluates_ascending_powers_at_the_clamped_speed():
    model = _model()
    c = model.parameters['period_s'].coefficients
    v = 12.0
    expected = c[0] + c[1] * v + c[2] * v ** 2 + c[3] * v ** 3
    assert model.kinematics(v)[GENE_NAMES.index('period_s')] == pytest.approx(expected)
    np.testing.assert_array_equal(model.kinematics(100.0), model.kinematics(28.0))
    np.testing.assert_array_equal(model.kinematics(1.0), model.kinematics(6.0))


def test_clamp_speed_reports_clamping_and_rejects_nan():
    model = _model()
    assert model.clamp_speed(10.0) == (10.0, False)
    assert model.clamp_speed(3.0) == (6.0, True)
    assert model.clamp_speed(math.inf) == (28.0, True)
    with pytest.raises(ValueError, match='NaN'):
        model.clamp_speed(math.nan)
    with pytest.raises(ValueError, match='NaN'):
        model.kinematics(math.nan)


def test_dataclass_validation():
    with pytest.raises(ValueError, match='coefficients'):
        ParameterModel(2, (1.0,), 'rad')
    with pytest.raises(ValueError, match='missing'):
        GaitModel((1.0, 2.0), {})
    with pytest.raises(ValueError, match='speed_domain_mps'):
        GaitModel((3.0, 2.0), dict(_model().parameters))


def _calibrated() -> GaitModel:
    """Measured: arguments 6..14 fly 7, 9, 11, 10, crash, 12, 15, 13, 16 m/s."""
    base = _model()
    argument = (6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0)
    speed = (7.0, 9.0, 11.0, 10.0, 0.0, 12.0, 15.0, 13.0, 16.0)
    valid = (True, True, True, True, False, True, True, True, True)
    return GaitModel((7.0, 16.0), base.parameters, base.metadata, (argument, speed, valid))


def test_calibrated_model_interpolates_adjacent_valid_measurements_only(tmp_path):
    model = _calibrated()
    assert model.argument(8.0) == pytest.approx(6.5)
    # 10.5 is bracketed by (7, 8) -> 7.75 and by (8, 9) -> 8.5: the one nearer 10.5 wins
    assert model.argument(10.5) == pytest.approx(8.5)
    # 11.5 lies between 11 (arg 8) and 12 (arg 11) but no adjacent valid pair brackets it
    # (argument 10 crashed): the nearest measured speed's argument, never one in between
    assert model.argument(11.4) == 8.0 and model.argument(11.6) == 11.0
    # 14 is bracketed by (11, 12), (12, 13) and (13, 14): 11.67, 12.5, 13.33; nearest: 13.33
    assert model.argument(14.0) == pytest.approx(13.0 + 1.0 / 3.0)
    assert model.argument(3.0) == 6.0 and model.argument(30.0) == 14.0  # clamped first
    np.testing.assert_array_equal(model.kinematics(16.0), _model().kinematics(14.0))
    save_gait_model(model, tmp_path / 'm.yaml')
    loaded = load_gait_model(tmp_path / 'm.yaml')
    assert loaded.calibration == model.calibration and 'calibration' not in loaded.metadata
    for v in (7.3, 10.5, 11.6, 15.9):
        np.testing.assert_array_equal(loaded.kinematics(v), model.kinematics(v))


def test_steady_gap_names_the_steady_flights_around_an_unbracketed_speed():
    model = _calibrated()
    # 11.4 lies between the steady 11 and 12 m/s flights, which are not adjacent (argument 10
    # crashed between them): no gait of the model was measured to fly it
    assert model.steady_gap(11.4) == (11.0, 12.0)
    assert model.steady_gap(11.0) is None and model.steady_gap(10.5) is None  # bracketed
    assert model.steady_gap(3.0) is None  # clamped to 7, a measured speed
    assert _model().steady_gap(11.4) is None  # uncalibrated: nothing measured
    pieces = PiecewiseGaitModel((model, GaitModel((20.0, 25.0), _model().parameters)))
    assert pieces.steady_gap(11.4) == (11.0, 12.0) and pieces.steady_gap(22.0) is None


@pytest.mark.parametrize('calibration, text', [
    (((7.0, 8.0), (7.0, 20.0), (True, False)), 'at least 2 valid points'),
    (((7.0, 7.0), (7.0, 20.0), (True, True)), 'argument_mps must be strictly increasing'),
    (((7.0, 8.0, 9.0), (7.0, math.nan, 20.0), (True, True, True)), 'every number finite'),
    (((7.0, 8.0), (7.0, 19.0), (True, True)), r'range of its valid speeds \[7.0, 19.0\]'),
])
def test_bad_calibration_is_named(calibration, text):
    with pytest.raises(ValueError, match=text):
        GaitModel((7.0, 20.0), _model().parameters, calibration=calibration)


def test_malformed_calibration_in_yaml_is_named(tmp_path):
    data = model_to_dict(_model())
    data['calibration'] = {'speed_mps': [6.0, 28.0]}
    with pytest.raises(ValueError, match='calibration must be a mapping with lists'):
        load_gait_model(_write(tmp_path, data))
    data['calibration'] = {'argument_mps': [1.0, 'x'], 'speed_mps': [6.0, 28.0],
                           'valid': [True, True]}
    with pytest.raises(ValueError, match='calibration.argument_mps must be a number'):
        load_gait_model(_write(tmp_path, data))
    data['calibration'] = {'argument_mps': [1.0, 2.0], 'speed_mps': [6.0, 28.0],
                           'valid': [1, 0]}
    with pytest.raises(ValueError, match='calibration.valid must be a list of booleans'):
        load_gait_model(_write(tmp_path, data))


def _constant(domain, genes) -> GaitModel:
    return GaitModel(speed_domain_mps=domain, parameters={
        n: ParameterModel(degree=0, coefficients=(float(g),), unit='rad')
        for n, g in zip(GENE_NAMES, genes, strict=True)})


def test_piecewise_model_flies_each_speed_with_its_piece_and_round_trips(tmp_path):
    slow_genes = 0.25 * DESIGN_LOWER + 0.75 * DESIGN_UPPER
    fast_genes = 0.75 * DESIGN_LOWER + 0.25 * DESIGN_UPPER
    fast, slow = _constant((10.9, 23.5), fast_genes), _constant((7.7, 9.8), slow_genes)
    model = PiecewiseGaitModel((fast, slow), {'sources': ['a', 'b']})
    assert model.pieces == (slow, fast)  # sorted by domain
    assert model.speed_domain_mps == (7.7, 23.5)
    for v, genes in ((8.0, slow_genes), (9.8, slow_genes), (10.2, slow_genes),
                     (10.5, fast_genes), (15.0, fast_genes), (30.0, fast_genes),
                     (2.0, slow_genes)):
        np.testing.assert_array_equal(model.kinematics(v), genes, err_msg=str(v))
    assert model.clamp_speed(10.2) == (9.8, True)  # between pieces: the nearer edge
    assert model.clamp_speed(10.5) == (10.9, True)
    assert model.clamp_speed(12.0) == (12.0, False)
    assert model.edge_toward(15.0, 8.0) == 10.9 and model.edge_toward(8.0, 20.0) == 9.8
    assert model.edge_toward(15.0, 11.0) is None and model.edge_toward(10.9, 9.0) == 10.9
    with pytest.raises(ValueError, match='NaN'):
        model.kinematics(math.nan)
    path = tmp_path / 'model.yaml'
    save_gait_model(model, path)
    again = load_gait_model(path)
    assert isinstance(again, PiecewiseGaitModel) and again == model
    assert yaml.safe_load(path.read_text())['speed_domain_mps'] == [7.7, 23.5]


def test_piecewise_model_rejects_what_it_cannot_fly(tmp_path):
    one = _constant((8.0, 9.0), 0.5 * (DESIGN_LOWER + DESIGN_UPPER))
    with pytest.raises(ValueError, match='at least 2 gait models, got 1'):
        PiecewiseGaitModel((one,))
    data = model_to_dict(PiecewiseGaitModel((one, one)))
    data['pieces'][1]['parameters'].pop('period_s')
    with pytest.raises(ValueError, match=r'pieces\[1\]: parameters missing gene\(s\): period_s'):
        load_gait_model(_write(tmp_path, data))
    data['pieces'][1] = model_to_dict(PiecewiseGaitModel((one, one)))
    with pytest.raises(ValueError, match='must not itself have pieces'):
        load_gait_model(_write(tmp_path, data))


def test_flap_fly_notes_a_speed_no_steady_calibration_flight_brackets():
    from flap_controller.commands import steady_gap_note

    assert steady_gap_note(_calibrated(), 11.4) == (
        'no steady calibration flight between 11.00 and 12.00 m/s: the nearest is flown')
    assert steady_gap_note(_calibrated(), 10.5) == '' and steady_gap_note(_model(), 11.4) == ''
