"""Never lose a run: kill -9 then resume == uninterrupted; bad checkpoints fail cleanly."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.config import config_from_mapping
from flap_optimizer.core.experiment import run_all

SPEC = {'algorithm': {'population': 16, 'generations': 30, 'initial_population': 'seeded'},
        'protocol': {'duration_s': 4.0, 'window_s': 1.0},
        'runs': {'experiments': ['min_speed'], 'runs': 1, 'master_seed': 11},
        'evaluation': {'backend': 'local', 'threads': 1}}
RESULTS = ('archive.csv', 'front.csv', 'hypervolume.csv')


def _flap(*args: str) -> list[str]:
    return [sys.executable, '-m', 'flap_pipeline.cli', *args]


def _generations_done(run: Path) -> int:
    hv = run / 'hypervolume.csv'
    return max(0, len(hv.read_text().splitlines()) - 1) if hv.exists() else 0


@pytest.mark.slow
def test_kill9_then_resume_equals_uninterrupted(tmp_path):
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC))
    out = tmp_path / 'killed'
    run = out / 'min_speed' / 'run0'
    proc = subprocess.Popen(_flap('optimize', '--config', str(spec), '--out', str(out)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while _generations_done(run) < 4 and proc.poll() is None:
            assert time.monotonic() < deadline, 'the run did not progress'
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    killed_at = _generations_done(run)
    assert 0 < killed_at < 30, f'killed at generation {killed_at}'
    done = subprocess.run(_flap('resume', str(out)), capture_output=True, text=True,
                          timeout=240)
    assert done.returncode == 0, done.stderr[-2000:]

    ref = tmp_path / 'ref'
    run_all(config_from_mapping(SPEC), ref, LocalBackend(1))
    for name in RESULTS:
        assert (run / name).read_text() == (ref / 'min_speed/run0' / name).read_text(), name


def test_corrupt_or_missing_checkpoint_is_a_clear_error_and_touches_nothing(tmp_path):
    spec = dict(SPEC, algorithm=dict(SPEC['algorithm'], generations=2, population=8),
                protocol={'duration_s': 2.0, 'window_s': 0.5})
    out = tmp_path / 'out'
    run_all(config_from_mapping(spec), out, LocalBackend(1))
    run = out / 'min_speed' / 'run0'
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    (run / 'checkpoint.pkl').write_bytes(b'not a pickle at all')
    before['checkpoint.pkl'] = b'not a pickle at all'
    done = subprocess.run(_flap('resume', str(out), '--backend', 'local'), capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2 and 'corrupt' in done.stderr, done.stderr
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before
    (run / 'checkpoint.pkl').unlink()
    done = subprocess.run(_flap('resume', str(out)), capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and 'missing' in done.stderr, done.stderr
    done = subprocess.run(_flap('resume', str(tmp_path / 'nothing')), capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2 and 'experiment.json' in done.stderr, done.stderr


def test_malformed_config_on_the_command_line(tmp_path):
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump({'algorithm': {'population': -3}}))
    done = subprocess.run(_flap('optimize', '--config', str(spec), '--out', str(tmp_path / 'o')),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and 'algorithm.population' in done.stderr, done.stderr
    assert not (tmp_path / 'o').exists()
