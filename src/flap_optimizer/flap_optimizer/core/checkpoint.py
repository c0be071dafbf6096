"""Atomic checkpoints of a run: the pymoo algorithm, RNG states, counters and file positions."""

from __future__ import annotations

import os
import pickle
import random
from pathlib import Path
from typing import Any

import numpy as np

CHECKPOINT_VERSION = 1
CHECKPOINT_NAME = 'checkpoint.pkl'


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write ``state`` (plus the global RNG states) atomically: tmp file, fsync, os.replace."""
    payload = dict(state)
    payload['version'] = CHECKPOINT_VERSION
    payload['numpy_global_state'] = np.random.get_state()
    payload['python_random_state'] = random.getstate()
    tmp = path.with_name(path.name + '.tmp')
    with open(tmp, 'wb') as f:
        pickle.dump(payload, f, protocol=pickle.HIGHEST_PROTOCOL)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read a checkpoint and restore the global RNG states; clear ``ValueError`` if unusable."""
    if not path.is_file():
        raise ValueError(f'checkpoint {path} is missing: nothing to resume in {path.parent}')
    try:
        with open(path, 'rb') as f:
            state = pickle.load(f)
    except Exception as err:  # truncated, garbage, incompatible classes
        raise ValueError(f'checkpoint {path} is corrupt ({type(err).__name__}: {err}); '
                         'results were left untouched') from None
    if not isinstance(state, dict) or state.get('version') != CHECKPOINT_VERSION:
        raise ValueError(f'checkpoint {path} is not a flap checkpoint of version '
                         f'{CHECKPOINT_VERSION}; results were left untouched')
    for key in ('algorithm', 'generation', 'archive', 'journal', 'experiment', 'run', 'seed'):
        if key not in state:
            raise ValueError(f'checkpoint {path} lacks {key!r}; results were left untouched')
    np.random.set_state(state['numpy_global_state'])
    random.setstate(state['python_random_state'])
    return state
