"""Child process for the kill-point tests: the real ``flap`` CLI, SIGKILLed at a chosen point.

``kill_at.py POINT COUNT EVAL_LOG -- FLAP_ARGS...`` runs ``flap_pipeline.cli.main(FLAP_ARGS)`` in
this process after wrapping one function of the run loop so that its COUNT-th call (counted in
this process) SIGKILLs the process itself. No production code carries a test hook; the wrappers
call the real functions. POINT is one of:

* ``none``: no kill (a plain ``flap optimize``/``flap resume``, observed as below);
* ``journal_flush``: after the archive and the journal of a generation are flushed, before its
  checkpoint is written (both files hold rows past the last checkpoint);
* ``before_replace``: the new checkpoint is written and fsynced to ``checkpoint.pkl.tmp``, the
  ``os.replace`` onto ``checkpoint.pkl`` not yet made;
* ``after_replace``: just after that ``os.replace`` (before the directory fsync and the
  ``hypervolume.csv`` rewrite); COUNT = generations + 1 is the final ``complete`` checkpoint,
  before ``front.csv``, the bag and ``run.json`` are written;
* ``bag_write``: inside the final bag writing, after COUNT messages went into ``run.mcap``.

Every generation this process evaluates appends its batch size to EVAL_LOG (one line per
generation), so a test sees how many individuals a resume evaluated.
"""

import os
import signal
import sys
from pathlib import Path

POINTS = ('none', 'journal_flush', 'before_replace', 'after_replace', 'bag_write')


def _die() -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os.kill(os.getpid(), signal.SIGKILL)


def _counted(fn, count: int, before: bool = False, when=lambda *a, **k: True):  # noqa: ANN001, ANN202
    """``fn`` wrapped: its ``count``-th call (among those where ``when`` holds) kills."""
    calls = [0]

    def wrapper(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        if not when(*args, **kwargs):
            return fn(*args, **kwargs)
        calls[0] += 1
        if before and calls[0] == count:
            _die()
        result = fn(*args, **kwargs)
        if not before and calls[0] == count:
            _die()
        return result

    return wrapper


def main() -> int:
    """Install the kill point and the evaluation log, then run the flap CLI."""
    point, count, eval_log = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3])
    if point not in POINTS or sys.argv[4] != '--':
        print(f'usage: kill_at.py {{{"|".join(POINTS)}}} COUNT EVAL_LOG -- FLAP_ARGS...',
              file=sys.stderr)
        return 2
    from flap_optimizer.core import archive, runner

    objectives = runner.objectives

    def observed(experiment, results):  # noqa: ANN001, ANN202
        with eval_log.open('a') as out:
            out.write(f'{len(results)}\n')
        return objectives(experiment, results)

    runner.objectives = observed

    def is_checkpoint(src, dst, *a, **k):  # noqa: ANN001, ANN002, ANN003, ANN202
        return Path(dst).name == 'checkpoint.pkl'

    if point == 'journal_flush':
        journal = archive.GenerationJournal
        journal.flush = _counted(journal.flush, count)
    elif point in ('before_replace', 'after_replace'):
        os.replace = _counted(os.replace, count, before=point == 'before_replace',
                              when=is_checkpoint)
    elif point == 'bag_write':
        from rosbags.rosbag2 import Writer

        Writer.write = _counted(Writer.write, count)
    from flap_pipeline.cli import main as flap_main

    return flap_main(sys.argv[5:])


if __name__ == '__main__':
    sys.exit(main())
