"""kill -9 at every point of a generation's records, then ``flap resume``: the resumed run equals
the uninterrupted one, and it was a resume (from the checkpointed generation), not a restart.

Each killed run is the real ``flap optimize`` in a child process (``helpers/kill_at.py`` wraps
the function at the kill point so that the process SIGKILLs itself there; no test hook in the
optimizer); the resume is the real ``flap resume``. Compared byte for byte with an uninterrupted
run of the same seed: ``archive.csv``, ``front.csv``, ``hypervolume.csv``; the journal with each
record's ``stamp_ns`` left out and the bag's messages (serialized payloads, in order) without
their log times: both are the wall clock at the end of each generation. From ``run.json`` the
fields that are results (status, generations, evaluations, final hypervolume, seed, config);
its ``timing`` and provenance are wall clock and host. The ros case leaves out the archive's
``instance`` column (the namespaces hold the optimizer's pid).
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from helpers.procs import processes_with

from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.checkpoint import load_checkpoint
from flap_optimizer.core.config import config_from_mapping
from flap_optimizer.core.experiment import run_all

HELPER = Path(__file__).resolve().parent / 'helpers' / 'kill_at.py'
POP, GENS = 8, 4
SPEC = {'algorithm': {'population': POP, 'generations': GENS, 'initial_population': 'seeded'},
        'protocol': {'duration_s': 2.0, 'window_s': 0.5},
        'runs': {'experiments': ['min_speed'], 'runs': 1, 'master_seed': 11},
        'evaluation': {'backend': 'local', 'threads': 1}}
ROS_EVALUATION = {'backend': 'ros', 'instances': 1, 'chunk_size': 4, 'goal_timeout_s': 120.0}
BYTES = ('archive.csv', 'front.csv', 'hypervolume.csv')
RUN_JSON_KEYS = ('status', 'generations', 'evaluations', 'final_hypervolume', 'seed', 'config')
RUN = Path('min_speed') / 'run0'

#: (kill point, count, the generation the checkpoint left on disk holds)
KILL_POINTS = {
    # generation 2's archive and journal rows are on disk, its checkpoint is not
    'between_archive_flush_and_checkpoint': ('journal_flush', 2, 1),
    # generation 2's checkpoint is written to checkpoint.pkl.tmp, not yet renamed
    'during_atomic_replace_before': ('before_replace', 2, 1),
    # generation 3's checkpoint renamed into place; hypervolume.csv not rewritten yet
    'during_atomic_replace_after': ('after_replace', 3, 3),
    # the final (complete) checkpoint written; front, bag and run.json not yet
    'after_final_checkpoint': ('after_replace', GENS + 1, GENS),
    # inside the final bag writing, two messages written
    'inside_bag_writing': ('bag_write', 2, GENS),
}


def _kill_at(point, count, eval_log, *flap_args, timeout=180):
    return subprocess.run([sys.executable, str(HELPER), point, str(count), str(eval_log), '--',
                           *flap_args], capture_output=True, text=True, timeout=timeout)


def _journal_without_stamps(path):
    return re.sub(rb',"stamp_ns":\d+', b'', path.read_bytes())


def _bag_messages(path):
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        return [(c.topic, c.msgtype, bytes(raw)) for c, _, raw in reader.messages()]


def _bag(run):
    """The run's bag directory (``archive.BAG_NAME`` where the runner names it so)."""
    from flap_optimizer.core import archive

    named = run / getattr(archive, 'BAG_NAME', 'run.mcap')
    return named if named.exists() else run / 'run.mcap'


def _without_instance(path):
    lines = path.read_text().splitlines()
    cut = lines[0].split(',').index('instance')
    return [','.join(v for i, v in enumerate(line.split(',')) if i != cut) for line in lines]


def assert_same_run(run, ref, *, instance_column=True):
    """``run`` equals the uninterrupted ``ref`` in every field that is a result."""
    for name in BYTES:
        if name == 'archive.csv' and not instance_column:
            assert _without_instance(run / name) == _without_instance(ref / name), name
        else:
            assert (run / name).read_bytes() == (ref / name).read_bytes(), name
    assert _journal_without_stamps(run / 'generations.journal') == _journal_without_stamps(
        ref / 'generations.journal')
    assert _bag_messages(_bag(run)) == _bag_messages(_bag(ref))
    got, want = (json.loads((d / 'run.json').read_text()) for d in (run, ref))
    assert {k: got[k] for k in RUN_JSON_KEYS if k != 'config'} == {
        k: want[k] for k in RUN_JSON_KEYS if k != 'config'}
    assert got['status'] == 'complete'
    assert not (run / 'checkpoint.pkl.tmp').exists()


def assert_resumed(before, done, eval_log, run):
    """The resume continued from the checkpoint ``before`` (generation, evaluations) and
    evaluated only the generations after it."""
    generation, evaluations = before
    assert evaluations == generation * POP
    assert f'min_speed run0 resumed after generation {generation}/{GENS}' in done.stderr, \
        done.stderr[-2000:]
    batches = [int(n) for n in eval_log.read_text().split()] if eval_log.exists() else []
    assert batches == [POP] * (GENS - generation), batches  # no generation evaluated twice
    assert load_checkpoint(run / 'checkpoint.pkl')['evaluations'] == GENS * POP


@pytest.fixture(scope='module')
def reference(tmp_path_factory):
    """The uninterrupted run of SPEC (in this process: the same code as the CLI's)."""
    from flap_optimizer.bag import write_generation_bag

    out = tmp_path_factory.mktemp('uninterrupted')
    run_all(config_from_mapping(SPEC), out, LocalBackend(1), bag_writer=write_generation_bag)
    return out / RUN


@pytest.mark.parametrize('name', list(KILL_POINTS))
def test_kill9_at_point_then_resume_equals_uninterrupted(tmp_path, reference, name):
    point, count, checkpointed = KILL_POINTS[name]
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC))
    out = tmp_path / 'out'
    killed = _kill_at(point, count, tmp_path / 'killed.evals', 'optimize', '--config',
                      str(spec), '--out', str(out))
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    run = out / RUN
    state = load_checkpoint(run / 'checkpoint.pkl')
    before = (state['generation'], state['evaluations'])
    assert before[0] == checkpointed, before
    assert state['complete'] == (checkpointed == GENS)
    if point == 'before_replace':
        assert (run / 'checkpoint.pkl.tmp').exists()
    if name == 'between_archive_flush_and_checkpoint':  # rows past the checkpoint on disk
        rows = len((run / 'archive.csv').read_text().splitlines()) - 1
        assert rows == 2 * POP and state['archive'][1] == POP, (rows, state['archive'])
    eval_log = tmp_path / 'resume.evals'
    done = _kill_at('none', 0, eval_log, 'resume', str(out))
    assert done.returncode == 0, done.stderr[-2000:]
    assert_resumed(before, done, eval_log, run)
    assert_same_run(run, reference)


def test_kill9_of_a_ros_backend_run_with_managed_sims_then_resume(tmp_path, reference):
    """``flap optimize --backend ros`` (one managed ``sim`` process over DDS) SIGKILLed
    between generation 2's records and its checkpoint; its sim dies with it (parent-death
    signal); ``flap resume`` (the ros backend again, a new sim) equals the uninterrupted run."""
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(dict(SPEC, evaluation=ROS_EVALUATION)))
    out = tmp_path / 'out'
    proc = subprocess.Popen([sys.executable, str(HELPER), 'journal_flush', '2',
                             str(tmp_path / 'killed.evals'), '--', 'optimize', '--config',
                             str(spec), '--out', str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    leftovers: list[int] = []
    try:
        text, _ = proc.communicate(timeout=180)
        assert proc.returncode == -signal.SIGKILL, text[-3000:]
        assert 'sim instances ready' in text, text[-3000:]
        marker = f'__ns:=/flap_{proc.pid}/'
        deadline = time.monotonic() + 15
        while processes_with(marker) and time.monotonic() < deadline:
            time.sleep(0.1)
        leftovers = processes_with(marker)
        assert leftovers == [], 'a managed sim outlived the killed optimizer'
        run = out / RUN
        state = load_checkpoint(run / 'checkpoint.pkl')
        before = (state['generation'], state['evaluations'])
        assert before == (1, POP), before
        eval_log = tmp_path / 'resume.evals'
        done = _kill_at('none', 0, eval_log, 'resume', str(out))
        assert done.returncode == 0, done.stderr[-3000:]
        assert 'sim instances ready' in done.stderr, done.stderr[-3000:]
        assert_resumed(before, done, eval_log, run)
        assert_same_run(run, reference, instance_column=False)
        instances = set(_without_instance_values(run / 'archive.csv'))
        assert len(instances) == 2 and all(i.startswith('flap_') for i in instances), instances
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in leftovers:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _without_instance_values(path):
    lines = path.read_text().splitlines()
    cut = lines[0].split(',').index('instance')
    return [line.split(',')[cut] for line in lines[1:]]
