"""SIGTERM/SIGINT stop ``flap optimize`` through the stop flag (``stop_on_signals``), on the
local backend too: the run ends after a finished, checkpointed generation, exit code 130 with
the resume command, no traceback, and ``flap resume`` continues from that generation."""

import signal
import subprocess
import sys
import time

import yaml

from flap_optimizer.core.checkpoint import load_checkpoint

SPEC = {'algorithm': {'population': 8, 'generations': 400, 'initial_population': 'seeded'},
        'protocol': {'duration_s': 2.0, 'window_s': 0.5},
        'runs': {'experiments': ['min_speed'], 'runs': 1, 'master_seed': 3},
        'evaluation': {'backend': 'local', 'threads': 1}}


def test_sigterm_stops_a_local_run_after_a_checkpointed_generation(tmp_path):
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC))
    out = tmp_path / 'out'
    hv = out / 'min_speed' / 'run0' / 'hypervolume.csv'
    proc = subprocess.Popen([sys.executable, '-m', 'flap_pipeline.cli', 'optimize', '--config',
                             str(spec), '--out', str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (hv.exists() and len(hv.read_text().splitlines()) > 3):
            assert proc.poll() is None and time.monotonic() < deadline, 'no progress'
            time.sleep(0.01)
        proc.send_signal(signal.SIGTERM)
        text, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, text[-2000:]
    assert f'continue with: flap resume {out}' in text and 'Traceback' not in text, text
    state = load_checkpoint(out / 'min_speed' / 'run0' / 'checkpoint.pkl')
    stopped = state['generation']
    assert 3 <= stopped < 400 and not state['complete']
    assert f'min_speed run0 stopping after generation {stopped}' in text, text[-2000:]
    # the records end exactly at the checkpoint: the stop came between generations
    rows = len((out / 'min_speed' / 'run0' / 'archive.csv').read_text().splitlines()) - 1
    assert rows == state['archive'][1] == 8 * stopped
