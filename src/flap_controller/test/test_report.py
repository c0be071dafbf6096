"""flap report: REPORT.md from a pipeline directory, beside the paper's numbers."""

import json

import pytest

from flap_controller.report import write_report


def _pipeline(root):
    run = root / 'optimize' / 'max_speed' / 'run0'
    run.mkdir(parents=True)
    (run / 'run.json').write_text(json.dumps({
        'experiment': 'max_speed', 'run': 0, 'seed': 7, 'generations': 3,
        'config': {'algorithm': {'population': 4}},
        'timing': {'evaluation_s': 1.5, 'algorithm_s': 0.01}}))
    (run / 'archive.csv').write_text('speed_mps,power_w\n' + '11,20\n' * 12)
    analysis = root / 'analysis'
    analysis.mkdir()
    (analysis / 'summary.json').write_text(json.dumps({
        'min_power_w': 15.5, 'min_power_speed_mps': 10.8, 'speed_min_mps': 9.0,
        'speed_max_mps': 17.0, 'n_points': 40}))
    (analysis / 'model.yaml').write_text('speed_domain_mps: [9.0, 17.0]\n')
    fly = root / 'fly'
    fly.mkdir()
    (fly / 'speed_table.csv').write_text(
        'desired_mps,mean_mps,abs_error_pct,altitude_change_m\n8,9.1,13.75,-2\n11,11.05,0.45,0.1\n')
    baseline = root / 'baseline'
    baseline.mkdir()
    (baseline / 'baseline.csv').write_text(
        'target_mps,found,speed_mps,power_w,evaluations,feasible_evaluations,verdict\n'
        '25.0,False,,,90,0,none feasible\n')


def test_report_puts_every_table_beside_the_paper(tmp_path):
    _pipeline(tmp_path)
    text = write_report(tmp_path).read_text()
    assert '| max_speed | 0 | 7 | 3 | 4 | 12 |' in text
    assert '| minimum power [W] | 15.50 | 24 |' in text
    assert '| 8 | 9.10 | 13.8 | -2.00 | 10.15 | 27.0 |' in text
    assert '9.00 – 17.00 m/s' in text  # the model domain and the clamping note
    assert 'none feasible' in text and 'nan' not in text.lower()
    assert 'transitions.png missing' in text  # a missing stage is named, not skipped


def test_report_of_a_missing_directory_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match='does not exist'):
        write_report(tmp_path / 'nope')


def test_report_shows_the_front_extension(tmp_path):
    _pipeline(tmp_path)
    ext = tmp_path / 'extend'
    ext.mkdir()
    (ext / 'extension.csv').write_text(
        'experiment,target_mps,found,speed_mps,power_w,evaluations,feasible_evaluations\n'
        'max_speed,25.0,True,24.9,330.5,960,12\nmin_speed,8.0,False,,,960,0\n')
    model = tmp_path / 'model'
    model.mkdir()
    (model / 'summary.json').write_text(json.dumps({'n_points': 52, 'speed_min_mps': 8.1,
                                                    'speed_max_mps': 24.9}))
    (model / 'model.yaml').write_text('speed_domain_mps: [8.1, 24.9]\n')
    text = write_report(tmp_path).read_text()
    assert '| max_speed | 25.00 | True | 24.90 | 330.50 | 960 |' in text
    assert '| min_speed | 8.00 | False | – | – | 960 |' in text
    assert 'Extended front: 52 points, 8.10 – 24.90 m/s.' in text
    assert 'nan' not in text.lower()


def test_report_of_calibrated_flights_shows_the_uncalibrated_column(tmp_path):
    _pipeline(tmp_path)
    cal = tmp_path / 'calibration'
    cal.mkdir()
    (cal / 'model.yaml').write_text('speed_domain_mps: [10.7, 17.1]\n')
    unc = tmp_path / 'fly_uncalibrated'
    unc.mkdir()
    (unc / 'speed_table.csv').write_text(
        'desired_mps,mean_mps,abs_error_pct,altitude_change_m\n8,10.8,35.0,-1\n')
    text = write_report(tmp_path).read_text()
    assert '10.70 – 17.10 m/s' in text and 'calibration.png missing' in text
    assert '| 8 | 9.10 | 13.8 | -2.00 | 35.0 | 10.15 | 27.0 |' in text
    assert '| 11 | 11.05 | 0.5 | 0.10 | – | 11.23 | 2.0 |' in text
    assert 'nan' not in text.lower()
