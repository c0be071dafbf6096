"""``NodeProcess.stop`` and ``stop_together``: SIGINT, then SIGTERM, then SIGKILL, and several
processes' shutdowns overlapping (``flap fly`` stops a flight's controller and sim at once)."""

import signal
import sys
import time

from flap_sim.orchestrator import NodeProcess, stop_together

# a child that writes when it is ready and when it got SIGINT, takes LINGER s to exit after it,
# and ignores the signals named in IGNORE
CHILD = r"""
import signal, sys, time
out, linger, ignore = sys.argv[1], float(sys.argv[2]), sys.argv[3].split(',')
def on_int(signum, frame):
    with open(out, 'a') as f:
        f.write(f'int {time.time()!r}\n')
    time.sleep(linger)
    with open(out, 'a') as f:
        f.write(f'exit {time.time()!r}\n')
    sys.exit(0)
signal.signal(signal.SIGINT, signal.SIG_IGN if 'INT' in ignore else on_int)
if 'TERM' in ignore:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
with open(out, 'a') as f:
    f.write('ready\n')
while True:
    time.sleep(0.05)
"""


def _start(tmp_path, name, linger=0.0, ignore=''):
    out = tmp_path / f'{name}.txt'
    node = NodeProcess(sys.executable, ['-c', CHILD, str(out), str(linger), ignore]).start()
    deadline = time.monotonic() + 30.0
    while not (out.exists() and 'ready' in out.read_text()):
        assert time.monotonic() < deadline, f'{name} never got ready'
        time.sleep(0.02)
    return node, out


def _times(out):
    return {line.split()[0]: float(line.split()[1])
            for line in out.read_text().splitlines() if ' ' in line}


def test_nodes_stopped_together_all_get_sigint_before_the_first_has_exited(tmp_path):
    a, a_out = _start(tmp_path, 'a', linger=1.0)
    b, b_out = _start(tmp_path, 'b', linger=1.0)
    assert stop_together([a, b], timeout_s=10.0) == [0, 0]
    a_t, b_t = _times(a_out), _times(b_out)
    # one after the other, b would get SIGINT only after a had exited
    assert b_t['int'] < a_t['exit'] and a_t['int'] < b_t['exit']


def test_a_node_that_ignores_sigint_gets_sigterm_then_sigkill(tmp_path):
    term, _ = _start(tmp_path, 'term', ignore='INT')
    kill, _ = _start(tmp_path, 'kill', ignore='INT,TERM')
    assert stop_together([term, kill], timeout_s=0.5) == [-signal.SIGTERM, -signal.SIGKILL]
    assert not term.running() and not kill.running()


def test_stop_of_a_node_never_started_or_already_gone(tmp_path):
    never = NodeProcess(sys.executable, ['-c', 'pass'])
    assert never.stop() is None
    done = NodeProcess(sys.executable, ['-c', 'raise SystemExit(3)']).start()
    done.process.wait()
    assert stop_together([never, done]) == [None, 3]
    assert done.stop() == 3
