"""flap publish: a real tiny run of the paper's config (conftest.py), published, counted and
read back by flap analyze."""

import csv
import hashlib
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from flap_optimizer.innovization.front import merge_fronts
from flap_optimizer.innovization.runs import discover
from flap_pipeline.cli import main
from flap_pipeline.publish import (
    EVALUATIONS_FILE,
    PUBLISHED_FILES,
    count_archive,
    publish_runs,
)
from flap_sim.core.kinematics import GENE_NAMES

LABELS = ('max_speed/run0', 'max_speed/run1', 'min_speed/run0', 'min_speed/run1')


def _no_nan(text):
    def refuse(token):
        raise AssertionError(f'{token} written')
    return json.loads(text, parse_constant=refuse)


def _independent_counts(archive: Path):
    """Rows, and distinct gene vectors as Python floats: the plain in-memory way."""
    with archive.open(newline='') as handle:
        rows = list(csv.DictReader(handle))
    return len(rows), len({tuple(float(r[n]) for n in GENE_NAMES) for r in rows})


def test_published_runs_hold_the_compact_files_and_nothing_else(published):
    source, to = published
    for label in LABELS:
        src, dest = source / label, to / label
        assert sorted(p.name for p in dest.iterdir()) == sorted(
            (*PUBLISHED_FILES, EVALUATIONS_FILE))
        for name in PUBLISHED_FILES:  # verbatim copies
            assert (dest / name).read_bytes() == (src / name).read_bytes(), (label, name)
        assert (src / 'archive.csv').is_file() and not (dest / 'archive.csv').exists()


def test_evaluation_counts_equal_an_independent_count(published):
    source, to = published
    for label in LABELS:
        archive = source / label / 'archive.csv'
        record = _no_nan((to / label / EVALUATIONS_FILE).read_text())
        rows, distinct = _independent_counts(archive)
        assert rows == 36 == json.loads((source / label / 'run.json').read_text())['evaluations']
        assert record['evaluations_total'] == rows
        assert record['evaluations_distinct'] == distinct <= rows
        assert record['archive'] == {
            'file': 'archive.csv', 'rows': rows, 'bytes': archive.stat().st_size,
            'sha256': hashlib.sha256(archive.read_bytes()).hexdigest()}
        assert sum(record['statuses'].values()) == rows
        assert (record['experiment'], f"run{record['run']}") == tuple(label.split('/'))


def test_distinct_means_equal_written_values_even_when_every_hash_collides(published, tmp_path):
    source, _ = published
    original = source / 'max_speed' / 'run0' / 'archive.csv'
    _, base = _independent_counts(original)
    lines = original.read_text().splitlines()
    header, rows = lines[0], lines[1:]
    first = rows[0].split(',')
    spelt = format(float(first[0]), '.17e')  # another spelling of the same float
    assert spelt != first[0] and float(spelt) == float(first[0])
    variants = [[spelt], ['0.0'], ['-0.0'], [repr(math.nextafter(float(first[0]), 1.0))]]
    extra = [rows[0], rows[5], *(','.join(v + first[1:]) for v in variants)]
    archive = tmp_path / 'archive.csv'
    archive.write_text('\n'.join([header, *rows, *extra]) + '\n')
    # added: three repeats of existing vectors (two verbatim, one spelt differently), +0.0
    # and -0.0 (one new vector), one a ulp away from an existing one (another new vector)
    expected = base + 2
    assert _independent_counts(archive)[1] == expected
    for key_hash in (hash, lambda key: 0, lambda key: key[0]):
        count = count_archive(archive, key_hash)
        assert (count.rows, count.distinct) == (len(rows) + 6, expected)


def test_publishing_again_changes_nothing(published):
    source, to = published
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in to.rglob('*') if p.is_file()}
    publish_runs([source], to)
    after = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in to.rglob('*') if p.is_file()}
    assert after == before


def _copy_runs(source: Path, dest: Path) -> Path:
    shutil.copytree(source, dest, ignore=shutil.ignore_patterns('bag', '*.pkl', '*.journal'))
    return dest


def _edit_json(path: Path, **changes):
    meta = json.loads(path.read_text())
    meta.update(changes)
    path.write_text(json.dumps(meta))


def test_an_incomplete_run_is_refused_by_name_and_nothing_is_written(published, tmp_path):
    source, _ = published
    runs = _copy_runs(source, tmp_path / 'optimize')
    _edit_json(runs / 'min_speed' / 'run1' / 'run.json', status='running')
    to = tmp_path / 'to'
    with pytest.raises(ValueError, match=r"min_speed/run1 .* not complete: status 'running'"):
        publish_runs([runs], to)
    assert not to.exists()  # checked before the first file is written
    assert main(['publish', str(runs), '--to', str(to)]) == 2
    assert not to.exists()
    published_now = publish_runs([runs], to, skip_incomplete=True)
    assert sorted(r.label for r, _ in published_now) == sorted(set(LABELS) - {'min_speed/run1'})
    assert not (to / 'min_speed' / 'run1').exists()


@pytest.mark.parametrize(('edit', 'message'), [
    (lambda d: _edit_json(d / 'run.json', timing={'total_s': float('nan')}),
     r"field 'timing.total_s' is not a finite number"),
    (lambda d: _edit_json(d / 'run.json', experiment='hover'), r"field 'experiment'"),
    (lambda d: _edit_json(d / 'run.json', evaluations=35),
     r"hypervolume.csv has evaluations 36, run.json field 'evaluations' says 35"),
    (lambda d: (d / 'archive.csv').write_text(
        ''.join((d / 'archive.csv').read_text().splitlines(keepends=True)[:-1])),
     r"archive.csv has 35 evaluations, run.json field 'evaluations' says 36"),
    (lambda d: (d / 'front.csv').write_text(
        (d / 'front.csv').read_text().replace('\n', '\n' + ','.join(['0.1'] * 9) + ',nan\n', 1)),
     r'front.csv:2: power_w is not a finite number'),
    (lambda d: (d / 'archive.csv').write_text(
        (d / 'archive.csv').read_text() + ','.join(['0.1'] * 3 + ['x'] + ['1'] * 12) + '\n'),
     r'archive.csv:38: inner_twist_amplitude_rad is not a number'),
    (lambda d: (d / 'hypervolume.png').unlink(), r'hypervolume.png is missing'),
])
def test_bad_input_is_a_clear_error_naming_the_field(published, tmp_path, edit, message):
    source, _ = published
    runs = _copy_runs(source, tmp_path / 'optimize')
    edit(runs / 'max_speed' / 'run0')
    with pytest.raises(ValueError, match=message):
        publish_runs([runs], tmp_path / 'to')
    assert not (tmp_path / 'to').exists()


def test_analyze_reads_the_published_directories(published, tmp_path):
    source, to = published
    out = tmp_path / 'analysis'
    assert main(['analyze', str(to), '--out', str(out), '--no-flight-check',
                 '--threads', '2']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    # the same front as the full run directories give, and their evaluation counts
    full = merge_fronts(discover([source]))
    assert summary['n_points'] == full.n_points > 0
    assert summary['min_power_w'] == pytest.approx(float(np.min(full.power_w)))
    assert summary['evaluations']['per_run'] == dict.fromkeys(LABELS, 36)
    assert {r['source'] for r in summary['runs']} == {str(to / lb / 'front.csv') for lb in LABELS}
