"""Hostile, foreign and corrupt checkpoints and journals are refused in one line; nothing runs.

Each hostile payload is first shown to do its harm under a plain ``pickle.loads`` (the control),
so these tests fail if the restricted unpickler or the plain-data journal were taken away.
"""

import builtins
import io
import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flap_optimizer.bag import write_generation_bag
from flap_optimizer.core import archive
from flap_optimizer.core import checkpoint as ck
from flap_optimizer.core.archive import BAG_NAME, JOURNAL_NAME, GenerationJournal, read_journal
from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.checkpoint import CHECKPOINT_NAME, MAGIC, load_checkpoint
from flap_optimizer.core.config import config_from_mapping
from flap_optimizer.core.experiment import run_all

SPEC = {'algorithm': {'population': 8, 'generations': 3, 'initial_population': 'seeded'},
        'protocol': {'duration_s': 2.0, 'window_s': 0.5},
        'runs': {'experiments': ['min_speed'], 'runs': 1, 'master_seed': 5},
        'evaluation': {'backend': 'local', 'threads': 1}}


class _Harm:
    """Pickles as a call of ``func(*args)``: what a hostile file would run on load."""

    def __init__(self, func, *args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _harms(marker: Path) -> list[tuple[str, _Harm]]:
    """Payloads that each create ``marker`` when unpickled without restriction."""
    return [
        ('os.system', _Harm(os.system, f'touch {marker}')),
        ('builtins.open', _Harm(builtins.open, str(marker), 'w')),
        ('builtins.exec', _Harm(builtins.exec, f'open({str(marker)!r}, "w").close()')),
        ('builtins.eval', _Harm(builtins.eval, f'open({str(marker)!r}, "w").close()')),
        ('subprocess.call', _Harm(subprocess.call, ['touch', str(marker)])),
    ]


def _flap(*args: str) -> list[str]:
    return [sys.executable, '-m', 'flap_pipeline.cli', *args]


@pytest.fixture(scope='module')
def stopped_run(tmp_path_factory):
    """An output dir whose one run stopped after generation 2 of 3 (resumable)."""
    out = tmp_path_factory.mktemp('stopped') / 'out'
    done = []
    run_all(config_from_mapping(SPEC), out, LocalBackend(1), on_generation=done.append,
            should_stop=lambda: len(done) >= 2)
    assert len(done) == 2
    return out


@pytest.fixture
def out(stopped_run, tmp_path):
    """A fresh copy of the stopped run's output dir."""
    copy = tmp_path / 'out'
    shutil.copytree(stopped_run, copy)
    return copy


def _run(out: Path) -> Path:
    return out / 'min_speed' / 'run0'


def _snapshot(run: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(run.iterdir()) if p.is_file()}


def _hostile_state(run: Path, harm: _Harm) -> bytes:
    """The pickled real checkpoint state with ``harm`` slipped into it."""
    state = load_checkpoint(run / CHECKPOINT_NAME)
    state['timing'] = harm
    return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)


def test_a_real_checkpoint_loads_and_holds_only_allowed_globals(out):
    seen = set()

    class Recording(ck._CheckpointUnpickler):
        def find_class(self, module, name):
            seen.add((module, name))
            return super().find_class(module, name)

    data = (_run(out) / CHECKPOINT_NAME).read_bytes()
    assert data.startswith(MAGIC + b' 2\n')
    payload = data.split(b'\n', 2)[2]
    state = Recording(io.BytesIO(payload)).load()
    assert state['generation'] == 2 and ('pymoo.algorithms.moo.nsga2', 'NSGA2') in seen
    assert seen <= ck.ALLOWED_GLOBALS
    assert load_checkpoint(_run(out) / CHECKPOINT_NAME)['generation'] == 2


@pytest.mark.parametrize('name', ['os.system', 'builtins.open', 'builtins.exec',
                                  'builtins.eval', 'subprocess.call'])
@pytest.mark.parametrize('protocol', [0, 2, pickle.HIGHEST_PROTOCOL])
def test_hostile_checkpoint_is_refused_and_runs_nothing(out, tmp_path, name, protocol):
    marker = tmp_path / 'pwned'
    harm = dict(_harms(marker))[name]
    payload = pickle.dumps({'version': 2, 'x': harm}, protocol=protocol)
    pickle.loads(payload)  # the control: unrestricted, the payload does its harm
    assert marker.exists(), name
    marker.unlink()
    for pickled in (payload, _hostile_state(_run(out), harm)):
        data = ck.encode_checkpoint(pickled)
        (_run(out) / CHECKPOINT_NAME).write_bytes(data)
        with pytest.raises(ValueError) as err:
            load_checkpoint(_run(out) / CHECKPOINT_NAME)
        msg = str(err.value)
        assert '\n' not in msg and 'refused' in msg and str(_run(out) / CHECKPOINT_NAME) in msg
        assert not marker.exists(), f'{name} ran'


@pytest.mark.parametrize('module,name', [
    ('builtins', 'eval'), ('builtins', 'exec'), ('builtins', 'getattr'),
    ('builtins', '__import__'), ('builtins', 'open'), ('builtins', 'compile'),
    ('os', 'system'), ('posix', 'system'), ('os', 'execv'), ('subprocess', 'Popen'),
    ('pickle', 'loads'), ('copyreg', '_reconstructor'), ('numpy', 'load'),
    ('numpy.testing', 'assert_'), ('functools', 'partial'), ('importlib', 'import_module'),
    ('flap_optimizer.core.checkpoint', 'load_checkpoint'), ('pymoo.core.problem', 'Problem')])
def test_unpickler_refuses_every_global_outside_the_allowlist(module, name):
    assert (module, name) not in ck.ALLOWED_GLOBALS
    with pytest.raises(pickle.UnpicklingError, match=f'{module}.{name}'):
        ck._CheckpointUnpickler(io.BytesIO(b'')).find_class(module, name)


def _checkpoint_error(run: Path, data: bytes) -> str:
    (run / CHECKPOINT_NAME).write_bytes(data)
    with pytest.raises(ValueError) as err:
        load_checkpoint(run / CHECKPOINT_NAME)
    msg = str(err.value)
    assert '\n' not in msg and str(run / CHECKPOINT_NAME) in msg
    return msg


def test_truncated_altered_foreign_and_wrong_version_checkpoints_are_refused(out):
    run = _run(out)
    good = (run / CHECKPOINT_NAME).read_bytes()
    header, payload = good[:good.index(b'\n', len(MAGIC) + 3) + 1], good.split(b'\n', 2)[2]
    for cut in (len(good) - 1, len(good) // 2, len(header) + 3, len(header) - 5, 12, 3, 0):
        msg = _checkpoint_error(run, good[:cut])
        assert 'corrupt' in msg or 'version' in msg, (cut, msg)
    assert 'truncated' in _checkpoint_error(run, good[:-100])
    flipped = bytearray(good)
    flipped[len(header) + len(payload) // 2] ^= 0x01
    assert 'sha256 mismatch' in _checkpoint_error(run, bytes(flipped))
    msg = _checkpoint_error(run, good.replace(MAGIC + b' 2\n', MAGIC + b' 1\n', 1))
    assert "version '1'" in msg
    msg = _checkpoint_error(run, good.replace(MAGIC + b' 2\n', MAGIC + b' 3\n', 1))
    assert "version '3'" in msg
    # version 1 (a bare pickle, as written before) and any other foreign file
    state = pickle.loads(payload)
    state['version'] = 1
    assert 'is a bare pickle' in _checkpoint_error(run, pickle.dumps(state))
    for foreign in (b'not a pickle at all', b'\x00' * 64):
        assert 'not a flap checkpoint (corrupt or foreign' in _checkpoint_error(run, foreign)
    assert 'not a flap checkpoint of version 2' in _checkpoint_error(
        run, ck.encode_checkpoint(pickle.dumps(state)))
    state['version'] = 2
    for key, value, text in (('algorithm', 'NSGA2', "holds a str as 'algorithm'"),
                             ('generation', 2.0, "holds a float as 'generation'"),
                             ('numpy_global_state', ('MT19937', 1), 'unusable RNG state')):
        bad = dict(state, **{key: value})
        assert text in _checkpoint_error(run, ck.encode_checkpoint(pickle.dumps(bad))), key
    del state['journal']
    assert "lacks 'journal'" in _checkpoint_error(run, ck.encode_checkpoint(pickle.dumps(state)))
    (run / CHECKPOINT_NAME).write_bytes(good)
    assert load_checkpoint(run / CHECKPOINT_NAME)['generation'] == 2


def test_hostile_journal_is_refused_and_runs_nothing(out, tmp_path):
    run = _run(out)
    journal = run / JOURNAL_NAME
    good = journal.read_bytes()
    for name, harm in _harms(tmp_path / 'pwned'):
        marker = tmp_path / 'pwned'
        frame = pickle.dumps({'generation': 1, 'genes': harm})
        pickle.loads(frame)  # the control: an unrestricted journal reader would run it
        assert marker.exists(), name
        marker.unlink()
        for data in (frame, good + frame + b'\n', good[:20] + frame):
            journal.write_bytes(data)
            with pytest.raises(ValueError) as err:
                read_journal(journal)
            msg = str(err.value)
            assert '\n' not in msg and str(journal) in msg, msg
            assert not marker.exists(), name


def _journal_error(journal: Path, data: bytes, limit: int | None = None) -> str:
    journal.write_bytes(data)
    with pytest.raises(ValueError) as err:
        read_journal(journal, limit)
    msg = str(err.value)
    assert '\n' not in msg and str(journal) in msg, msg
    return msg


def test_corrupt_truncated_and_foreign_journals_are_refused(out):
    journal = _run(out) / JOURNAL_NAME
    good = journal.read_bytes()
    lines = good.split(b'\n')
    assert json.loads(lines[0]) == {'flap_journal': 2} and len(lines) == 4  # header, 2, ''
    assert 'truncated' in _journal_error(journal, good[:-10])
    assert 'truncated' in _journal_error(journal, good, limit=len(good) + 1)
    assert 'not a flap journal of version 2' in _journal_error(
        journal, good.replace(b'{"flap_journal": 2}', b'{"flap_journal": 1}'))
    assert 'not a flap journal' in _journal_error(journal, b'')
    record = json.loads(lines[1])
    header = lines[0] + b'\n'
    for change, text in (({'genes': [[1.0, 2.0]]}, 'shape'),
                         ({'speed': [1.0]}, 'rows'),
                         ({'power': 'x'}, 'not an array of numbers'),
                         ({'generation': '1'}, 'not an integer'),
                         ({'hypervolume': True}, 'not a number'),
                         ({'extra': 1}, "unknown ['extra']")):
        bad = json.dumps(dict(record, **change)).encode() + b'\n'
        msg = _journal_error(journal, header + lines[1] + b'\n' + bad)
        assert 'line 3 is corrupt' in msg and text in msg, (change, msg)
    assert 'line 2 is corrupt' in _journal_error(journal, header + b'[1, 2]\n')
    assert 'line 2 is corrupt' in _journal_error(journal, header + b'\xff\xfe\n')
    journal.write_bytes(good)
    assert [r['generation'] for r in read_journal(journal)] == [1, 2]


def test_journal_records_round_trip_bit_for_bit(tmp_path):
    genes = np.array([[0.1, -0.0, 1e-300, np.pi, 2.0 / 3.0, -1.5, 7.0, 1e300]] * 3)
    record = {'generation': 4, 'experiment': 'max_speed', 'run': 1, 'evaluations': 96,
              'genes': genes, 'speed': np.array([np.nan, np.inf, -np.inf]),
              'power': np.array([1.0, 0.1 + 0.2, -0.0]), 'violation': np.zeros(3),
              'hypervolume': np.float64(0.123456789012345678), 'stamp_ns': 2 ** 62}
    journal = GenerationJournal(tmp_path / JOURNAL_NAME)
    journal.append(record)
    journal.append(dict(record, generation=5))
    end = journal.flush()
    journal.close()
    assert end == (tmp_path / JOURNAL_NAME).stat().st_size
    got = read_journal(tmp_path / JOURNAL_NAME)
    assert [r['generation'] for r in got] == [4, 5]
    for key in ('genes', 'speed', 'power', 'violation'):
        assert got[0][key].tobytes() == np.asarray(record[key], dtype=np.float64).tobytes(), key
    assert got[0]['hypervolume'] == record['hypervolume'] and got[0]['stamp_ns'] == 2 ** 62
    assert archive.encode_record(got[0]) == archive.encode_record(record)


def test_bag_writer_refuses_a_corrupt_journal_and_keeps_the_bag(out, tmp_path):
    journal = _run(out) / JOURNAL_NAME
    bag = tmp_path / BAG_NAME
    assert write_generation_bag(journal, bag) == 2
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    journal.write_bytes(journal.read_bytes()[:-3])
    with pytest.raises(ValueError, match='truncated'):
        write_generation_bag(journal, bag)
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


def _resume_refused(out: Path, marker: Path | None = None) -> str:
    """``flap resume`` of ``out``: exit 2, one stderr line, no file of the run changed."""
    before = _snapshot(_run(out))
    done = subprocess.run(_flap('resume', str(out), '--backend', 'local'), capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert 'Traceback' not in done.stderr and done.stdout == ''
    assert _snapshot(_run(out)) == before
    if marker is not None:
        assert not marker.exists(), 'the hostile payload ran'
    return done.stderr.strip()


def test_flap_resume_refuses_a_hostile_checkpoint_in_one_line(out, tmp_path):
    marker = tmp_path / 'pwned'
    checkpoint = _run(out) / CHECKPOINT_NAME
    harm = _Harm(os.system, f'touch {marker}')
    checkpoint.write_bytes(ck.encode_checkpoint(_hostile_state(_run(out), harm)))
    line = _resume_refused(out, marker)
    assert line.startswith('flap resume: error: checkpoint ') and str(checkpoint) in line
    assert 'posix.system' in line and 'refused' in line
    # a bare hostile pickle (the old format) is refused too, before any unpickling
    checkpoint.write_bytes(pickle.dumps(harm, protocol=pickle.HIGHEST_PROTOCOL))
    assert 'is a bare pickle' in _resume_refused(out, marker)
    checkpoint.write_bytes(pickle.dumps(harm, protocol=0))
    assert 'not a flap checkpoint' in _resume_refused(out, marker)


def test_flap_resume_refuses_a_hostile_or_corrupt_journal_in_one_line(out, tmp_path):
    marker = tmp_path / 'pwned'
    journal = _run(out) / JOURNAL_NAME
    good = journal.read_bytes()
    frame = pickle.dumps([_Harm(os.system, f'touch {marker}')])
    journal.write_bytes(frame + b'\x00' * max(0, len(good) - len(frame)))
    line = _resume_refused(out, marker)
    assert str(journal) in line and 'not a flap journal' in line
    journal.write_bytes(good[:-2] + b'x\n')
    assert 'line 3 is corrupt' in _resume_refused(out)
    journal.write_bytes(good[:-1])
    assert 'truncated' in _resume_refused(out)


def test_flap_resume_continues_a_good_stopped_run(out):
    done = subprocess.run(_flap('resume', str(out), '--backend', 'local'), capture_output=True,
                          text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    assert 'resumed after generation 2/3' in done.stderr
    assert [r['generation'] for r in read_journal(_run(out) / JOURNAL_NAME)] == [1, 2, 3]
