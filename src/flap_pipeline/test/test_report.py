"""flap report: REPORT.md from a pipeline directory, beside the paper's numbers."""

import json

import pytest

from flap_pipeline.report import write_report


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


def test_report_shows_the_search_stages(tmp_path):
    _pipeline(tmp_path)
    seeded = tmp_path / 'optimize' / 'min_speed' / 'run1'
    seeded.mkdir(parents=True)
    (seeded / 'run.json').write_text(json.dumps({'experiment': 'min_speed', 'run': 1,
                                                 'seed_gaits_sha256': 'ab' * 32}))
    (tmp_path / 'families').mkdir()
    (tmp_path / 'families' / 'families.json').write_text(json.dumps({
        'evaluations': 9000, 'wall_s': 30.0, 'outcomes': [
            {'stratum': 'slow_flight', 'samples': 3000, 'flew_whole_flight': 1200, 'level': 6,
             'level_speed_range_mps': [8.7, 15.1], 'seeds': 6, 'seeds_level': 6},
            {'stratum': 'box', 'samples': 3000, 'flew_whole_flight': 700, 'level': 0,
             'level_speed_range_mps': None, 'seeds': 9, 'seeds_level': 0}]}))
    ext = tmp_path / 'extend'
    ext.mkdir()
    (ext / 'extension.json').write_text(json.dumps({
        'start_front_mps': [7.1, 28.8], 'step_mps': 0.5, 'evaluations_per_target': 960,
        'sides': {'max_speed': {'targets': 3, 'reached': 2, 'furthest_speed_mps': 29.9,
                                'stopped_at_target_mps': 30.5,
                                'stop_reason': 'no level gait at 30.5 m/s', 'evaluations': 2880},
                  'min_speed': {'targets': 1, 'reached': 0, 'furthest_speed_mps': None,
                                'stopped_at_target_mps': 6.5,
                                'stop_reason': 'no level gait at 6.5 m/s', 'evaluations': 960}}}))
    summary = json.loads((tmp_path / 'analysis' / 'summary.json').read_text())
    summary.update(evaluations={'nsga2_total': 700}, branches=[
        {'branch': 0, 'points': 2, 'speed_mps': [9.0, 9.5], 'power_w': [150.0, 200.0],
         'median_dihedral_amplitude_deg': 37.0, 'median_period_s': 0.22, 'cut_below': None},
        {'branch': 1, 'points': 2, 'speed_mps': [10.8, 12.0], 'power_w': [15.5, 20.0],
         'median_dihedral_amplitude_deg': 14.0, 'median_period_s': 0.25,
         'cut_below': 'speed gap 9.50-10.80 m/s'}],
        model_choice={'chosen': 'piecewise', 'reason': 'the branch fits fly 90 %'},
        model_runs={'chosen': ['max_speed/run0', 'min_speed/run1'],
                    'reason': 'the model of max_speed/run0, min_speed/run1: it flies more'},
        degree_cap={'chosen': 5, 'reason': 'degree cap 5: it flies more of them'})
    (tmp_path / 'analysis' / 'summary.json').write_text(json.dumps(summary))
    (tmp_path / 'analysis' / 'merged_front.csv').write_text(
        'speed_mps,power_w\n9.0,200\n9.5,150\n10.8,15.5\n12,20\n')
    check = tmp_path / 'front_check'
    check.mkdir()
    (check / 'baseline.csv').write_text(
        'target_mps,found,speed_mps,power_w,evaluations,feasible_evaluations,verdict,'
        'front_power_near_speed_w\n10.0,True,10.1,15.0,6000,40,dominated,15.3\n'
        '13.0,True,13.0,20.0,6000,40,not dominated,22.0\n20.0,False,,,6000,0,none feasible,\n')
    closed = tmp_path / 'fly_closed'
    closed.mkdir()
    (closed / 'speed_table.csv').write_text(
        'desired_mps,mean_mps,abs_error_pct,altitude_change_m,window_s,sim_time_s\n'
        '8,8.02,0.25,-0.5,19.9,60.0\n')
    text = write_report(tmp_path).read_text()
    assert 'speed loop on, 60 s flights, the error over the last 20 s.' in text
    assert '| slow_flight | 3000 | 1200 | 6 | 8.70 – 15.10 | 6 (6) |' in text
    assert 'gaits found open the initial population of min_speed/run1.' in text
    assert '| fast | 3 | 2 | 29.90 | no level gait at 30.5 m/s | 2880 |' in text
    assert '| slow | 1 | 0 | – | no level gait at 6.5 m/s | 960 |' in text
    assert '4 points from 9.00 to 12.00 m/s; 2 slower than the minimum-power speed' in text
    assert 'Model: **piecewise** — the branch fits fly 90 %.' in text
    assert '| 0.22 | – |' in text and '| 0.25 | speed gap 9.50-10.80 m/s |' in text
    assert ('Runs the model is fitted on: **max_speed/run0, min_speed/run1** — the model of '
            'max_speed/run0, min_speed/run1: it flies more.') in text
    assert 'Polynomial degrees: **at most 5** — degree cap 5: it flies more of them.' in text
    assert '| 10.0 | 10.10 | 15.00 | 15.30 | 1.020 | 6000 | pass |' in text
    assert '| 13.0 | 13.00 | 20.00 | 22.00 | 1.100 | 6000 | FAIL |' in text
    assert 'the search found nothing level' in text
    assert 'got the 700 evaluations NSGA-II spent, shared by its 1 targets (90 spent)' in text
    assert '| 8 | 8.02 | 0.2 | -0.50 | 13.8 | 27.0 |' in text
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
    (tmp_path / 'fly' / 'speed_table.csv').write_text(
        'desired_mps,mean_mps,abs_error_pct,altitude_change_m,note\n8,9.1,13.75,-2,\n'
        '11,11.05,0.45,0.1,no steady calibration flight between 10.00 and 12.00 m/s\n')
    text = write_report(tmp_path).read_text()
    assert '10.70 – 17.10 m/s' in text and 'calibration.png missing' in text
    assert ('Notes of the flights (`fly/speed_table.csv`): 11 m/s: no steady calibration '
            'flight between 10.00 and 12.00 m/s.') in text
    assert '| 8 | 9.10 | 13.8 | -2.00 | 35.0 | 10.15 | 27.0 |' in text
    assert '| 11 | 11.05 | 0.5 | 0.10 | – | 11.23 | 2.0 |' in text
    assert 'nan' not in text.lower()


def test_report_shows_each_calibrated_piece_and_the_pieces_left_out(tmp_path):
    import json

    _pipeline(tmp_path)
    cal = tmp_path / 'calibration'
    (cal / 'piece1').mkdir(parents=True)
    (cal / 'model.yaml').write_text('speed_domain_mps: [10.2, 26.5]\n')
    (cal / 'piece1' / 'calibration.png').write_bytes(b'png')
    (cal / 'calibration.json').write_text(json.dumps({'pieces': [
        {'piece': 0, 'kept': False, 'fit_speed_domain_mps': [6.57, 7.67],
         'reason': 'only 0 of 81 model gaits fly a valid flight'},
        {'piece': 1, 'kept': True, 'fit_speed_domain_mps': [9.83, 28.0],
         'speed_domain_mps': [10.2, 26.5]}]}))
    text = write_report(tmp_path).read_text()
    assert ('Piece 0 of the model (fitted on 6.57 – 7.67 m/s) is left out of the calibrated '
            'model: only 0 of 81 model gaits fly a valid flight (its flights: '
            '`calibration/piece0/calibration.csv`).') in text
    assert '![Calibration of piece 1 (fitted on 9.83 – 28.00 m/s)](calibration/piece1/' in text
    assert 'calibration.png missing' not in text
