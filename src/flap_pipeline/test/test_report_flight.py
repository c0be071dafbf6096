"""The report's sections on in-flight speed changes and the memory effect."""

import csv

from flap_pipeline.report import write_report

STEP_HEADER = ['t_command_s', 'desired_mps', 'mean_mps', 'abs_error_pct', 'settling_time_s',
               'altitude_change_m', 'residual_ptp_mps', 'last_error_pct',
               'step_altitude_change_m', 'max_altitude_excursion_m']


def _write(path, header, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def test_report_shows_step_metrics_and_memory_table(tmp_path):
    _write(tmp_path / 'transitions' / 'transitions.csv', STEP_HEADER,
           [[0, 11, 11.0, 0.1, 0.0, -1.7, 0.40, 0.1, -1.7, 69.1],
            [20, 15, 15.0, 0.3, 'n/a', -8.8, 9.68, 4.6, -8.8, 69.1]])
    _write(tmp_path / 'transitions_closed' / 'transitions.csv', STEP_HEADER,
           [[0, 11, 11.0, 0.1, 4.8, -0.8, 0.01, 0.2, -0.8, 7.5],
            [20, 15, 14.9, 0.8, 2.6, 1.4, 0.20, 1.1, 1.4, 7.5]])
    header = ['desired_mps', 'mean_mps', 'abs_error_pct', 'altitude_change_m', 'window_s',
              'sim_time_s', 'note']
    for v0, dz in ((8, -17.7), (11, 0.3), (16, -10.4)):
        _write(tmp_path / 'memory' / f'init{v0}' / 'speed_table.csv', header,
               [[11, 11.0, 0.1 if v0 == 11 else 2.4, dz, 19.8, 60, '']])
    text = write_report(tmp_path).read_text()
    assert '| open | 20.0 | 15.0 | n/a | 9.68 | 4.6 | -8.8 | no |' in text
    assert '| closed (phugoid) | 20.0 | 15.0 | 2.6 | 0.20 | 1.1 | 1.4 | yes |' in text
    assert 'transitions: largest altitude excursion 69.1 m (outside' in text
    assert 'transitions_closed: largest altitude excursion 7.5 m (within' in text
    assert '| open | 11 | 2.4 / -17.7 | 0.1 / 0.3 | 2.4 / -10.4 |' in text
    assert (tmp_path / 'memory' / 'memory.png').stat().st_size > 0
    assert '](memory/memory.png)' in text


def test_a_step_the_flight_did_not_finish_says_so(tmp_path):
    _write(tmp_path / 'transitions_closed' / 'transitions.csv', [*STEP_HEADER, 'complete'],
           [[0, 11, 11.0, 0.1, 4.8, -0.8, 0.01, 0.2, -0.8, 9.8, True],
            [20, 15, 'n/a', 'n/a', 'n/a', 'n/a', 'n/a', 'n/a', 9.8, 9.8, False]])
    text = write_report(tmp_path).read_text()
    assert ('| closed (phugoid) | 20.0 | 15.0 | n/a | n/a | n/a | 9.8 | no: the flight ended '
            'before this step did |') in text
    assert '| closed (phugoid) | 0.0 | 11.0 | 4.8 | 0.01 | 0.2 | -0.8 | yes |' in text
