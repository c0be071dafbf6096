"""``flap memory``: constant-speed flights from several starts, open loop and closed loop."""

import dataclasses

import numpy as np
import pytest

from flap_controller.core.gait_model_file import save_gait_model
from flap_controller.memory import MemoryRow, closed_loop, open_loop, write_tables
from flap_pipeline.cli import main
from flap_pipeline.readers import read_csv
from flap_sim.core.batch import evaluate_batch
from flap_sim.core.protocol import EvaluationProtocol

PROTOCOL = EvaluationProtocol(duration_s=20.0, window_s=6.0)


def test_open_loop_flies_the_model_gait_from_each_start(demo_model):
    model = demo_model
    rows = open_loop(model, [11.0, 15.0, 18.0], [8.0, 11.0], PROTOCOL)
    assert [(r.desired_mps, r.initial_mps) for r in rows] == [
        (11.0, 8.0), (15.0, 8.0), (18.0, 8.0), (11.0, 11.0), (15.0, 11.0), (18.0, 11.0)]
    # each row is the batch engine's flight of the model's gait (18 m/s is clamped to 15)
    gaits = np.array([model.kinematics(v) for v in (11.0, 15.0, 15.0)])
    for k, v0 in enumerate((8.0, 11.0)):
        want = evaluate_batch(gaits, dataclasses.replace(PROTOCOL, initial_speed_mps=v0))
        for r, w in zip(rows[3 * k:3 * k + 3], want, strict=True):
            assert r.mean_mps == w.speed_mps and r.altitude_change_m == w.altitude_change_m
    # the start matters: the same gait from 8 and 11 m/s does not fly the same window
    assert rows[0].altitude_change_m != rows[3].altitude_change_m


def test_tables_in_the_flight_layout_and_never_nan(tmp_path):
    rows = [MemoryRow(11.0, 8.0, 10.5, -1.25, 19.9, 60.0, 'a, b'),
            MemoryRow(11.0, 16.0, 11.0, 0.5, 19.9, 60.0)]
    paths = write_tables(rows, tmp_path)
    assert [p.parent.name for p in paths] == ['init8', 'init16']
    row = read_csv(tmp_path / 'init8' / 'speed_table.csv')[0]
    assert row['abs_error_pct'] == '4.55' and row['note'] == 'a; b'
    with pytest.raises(ValueError, match='non-finite result at 11 m/s from 8 m/s'):
        write_tables([MemoryRow(11.0, 8.0, float('nan'), 0.0, 1.0, 1.0)], tmp_path / 'x')


def test_closed_loop_holds_speed_from_another_start_better_than_open_loop(tmp_path, demo_model):
    path = tmp_path / 'model.yaml'
    save_gait_model(demo_model, path)
    closed = closed_loop(str(path), [13.0], [9.0], 30.0, 6.0, jobs=1)[0]
    opened = open_loop(demo_model, [13.0], [9.0], EvaluationProtocol(duration_s=30.0,
                                                                   window_s=6.0))[0]
    assert closed.sim_time_s == pytest.approx(30.0) and closed.note == ''
    # issue 14's targets from another start: within 3 % and 5 m over the window; the open loop
    # misses the speed (3.6 % on 2026-12-18). The altitude is no longer compared with the open
    # loop's (0.88 against 0.64 m then): the loop's altitude reference moves with the speed
    # (docs/sim_node.md, "Height for speed") and is still being reached in this short window.
    assert closed.abs_error_pct < 3.0 < opened.abs_error_pct, (closed, opened)
    assert abs(closed.altitude_change_m) < 5.0, closed


def test_command_writes_tables_and_refuses_bad_speeds(tmp_path, capsys, demo_model):
    path = tmp_path / 'model.yaml'
    save_gait_model(demo_model, path)
    out = tmp_path / 'memory'
    assert main(['memory', '--model', str(path), '--speeds', '11,13', '--starts', '9,14',
                 '--duration', '12', '--window', '4', '--out', str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ['init14', 'init9']
    assert 'from 9 | from 14' in capsys.readouterr().out
    assert main(['memory', '--model', str(path), '--starts', '2', '--out', str(out)]) == 2
    assert '--starts=2.0 outside the allowed range [3, 40]' in capsys.readouterr().err
