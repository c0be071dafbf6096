"""Atomic checkpoints of a run: the pymoo algorithm, RNG states, counters and file positions.

File format (version 2)::

    FLAPCKPT 2\\n
    {"size": N, "sha256": "<hex digest of the payload>"}\\n
    <payload: N bytes of pickle>

The payload is a pickle because the pymoo NSGA-II object (population, operators, termination,
random generator) must come back exactly for a resumed run to equal an uninterrupted one. It is
read by ``_CheckpointUnpickler``, which resolves only the globals of ``ALLOWED_GLOBALS`` - the
classes and functions a checkpoint actually holds (listed from real checkpoints) - and refuses
every other one (``os.system``, ``builtins.eval``, ``subprocess.Popen``...): a checkpoint from
someone else cannot run code on ``flap resume``. The header is checked before any byte is
unpickled: a foreign, truncated or altered file is refused by its magic, size or digest.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import random
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2

from flap_optimizer.core.progress import Timing

CHECKPOINT_VERSION = 2
CHECKPOINT_NAME = 'checkpoint.pkl'
MAGIC = b'FLAPCKPT'

#: The only (module, name) globals a checkpoint may reference. Listed from checkpoints of real
#: runs (both experiments, seeded and random initial populations, mid-run and complete) by
#: recording ``find_class``; numpy.ndarray is added for object arrays, which reference it.
ALLOWED_GLOBALS: frozenset[tuple[str, str]] = frozenset({
    ('flap_optimizer.core.problem', 'GaitProblem'),
    ('flap_optimizer.core.progress', 'Timing'),
    ('numpy', 'dtype'),
    ('numpy', 'ndarray'),
    ('numpy', 'sum'),
    ('numpy._core.multiarray', '_reconstruct'),
    ('numpy._core.multiarray', 'scalar'),
    ('numpy._core.numeric', '_frombuffer'),
    ('numpy.random._pcg64', 'PCG64'),
    ('numpy.random._pickle', '__bit_generator_ctor'),
    ('numpy.random._pickle', '__generator_ctor'),
    ('numpy.random.bit_generator', 'SeedSequence'),
    ('numpy.random.bit_generator', '__pyx_unpickle_SeedSequence'),
    ('pymoo.algorithms.moo.nsga2', 'NSGA2'),
    ('pymoo.algorithms.moo.nsga2', 'binary_tournament'),
    ('pymoo.core.callback', 'Callback'),
    ('pymoo.core.duplicate', 'DefaultDuplicateElimination'),
    ('pymoo.core.duplicate', 'default_attr'),
    ('pymoo.core.evaluator', 'Evaluator'),
    ('pymoo.core.individual', 'Individual'),
    ('pymoo.core.initialization', 'Initialization'),
    ('pymoo.core.mating', 'Mating'),
    ('pymoo.core.population', 'Population'),
    ('pymoo.core.problem', 'ElementwiseEvaluationFunction'),
    ('pymoo.core.problem', 'LoopedElementwiseEvaluation'),
    ('pymoo.core.repair', 'NoRepair'),
    ('pymoo.core.variable', 'Real'),
    ('pymoo.operators.crossover.sbx', 'SBX'),
    ('pymoo.operators.mutation.pm', 'PM'),
    ('pymoo.operators.sampling.rnd', 'FloatRandomSampling'),
    ('pymoo.operators.selection.tournament', 'TournamentSelection'),
    ('pymoo.operators.survival.rank_and_crowding.classes', 'RankAndCrowding'),
    ('pymoo.operators.survival.rank_and_crowding.metrics', 'FunctionalDiversity'),
    ('pymoo.operators.survival.rank_and_crowding.metrics', 'calc_crowding_distance'),
    ('pymoo.termination.cv', 'ConstraintViolationTermination'),
    ('pymoo.termination.default', 'DefaultMultiObjectiveTermination'),
    ('pymoo.termination.ftol', 'MultiObjectiveSpaceTermination'),
    ('pymoo.termination.max_eval', 'MaximumFunctionCallTermination'),
    ('pymoo.termination.max_gen', 'MaximumGenerationTermination'),
    ('pymoo.termination.robust', 'RobustTermination'),
    ('pymoo.termination.xtol', 'DesignSpaceTermination'),
    ('pymoo.util.display.column', 'Column'),
    ('pymoo.util.display.display', 'Display'),
    ('pymoo.util.display.multi', 'MultiObjectiveOutput'),
    ('pymoo.util.display.multi', 'NumberOfNondominatedSolutions'),
    ('pymoo.util.display.output', 'NumberOfEvaluations'),
    ('pymoo.util.display.output', 'NumberOfGenerations'),
    ('pymoo.util.display.single', 'AverageConstraintViolation'),
    ('pymoo.util.display.single', 'MinimumConstraintViolation'),
    ('pymoo.util.nds.non_dominated_sorting', 'NonDominatedSorting'),
    ('pymoo.util.sliding_window', 'SlidingWindow'),
})

#: Keys every checkpoint holds, with the type each must have.
REQUIRED: dict[str, type | tuple[type, ...]] = {
    'experiment': str, 'run': int, 'seed': int, 'generation': int, 'evaluations': int,
    'archive': tuple, 'journal': int, 'config': dict, 'hv_history': list, 'complete': bool,
    'numpy_global_state': tuple, 'python_random_state': tuple}


class RefusedGlobal(pickle.UnpicklingError):
    """A checkpoint referenced a global outside ``ALLOWED_GLOBALS`` (or a persistent id)."""


class _CheckpointUnpickler(pickle.Unpickler):
    """An unpickler that resolves only ``ALLOWED_GLOBALS`` and no persistent ids."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in ALLOWED_GLOBALS:
            raise RefusedGlobal(f'it references {module}.{name}, which no flap '
                                         'checkpoint holds (refused, nothing was run)')
        return super().find_class(module, name)

    def persistent_load(self, pid: Any) -> Any:
        raise RefusedGlobal('it holds a persistent id (refused)')


def restricted_loads(payload: bytes) -> Any:
    """Unpickle ``payload`` admitting only ``ALLOWED_GLOBALS``; ``RefusedGlobal`` else."""
    return _CheckpointUnpickler(io.BytesIO(payload)).load()


def encode_checkpoint(payload: bytes) -> bytes:
    """The checkpoint file bytes (header + payload) of a pickled payload."""
    meta = {'size': len(payload), 'sha256': hashlib.sha256(payload).hexdigest()}
    header = MAGIC + b' %d\n' % CHECKPOINT_VERSION + json.dumps(meta).encode('ascii') + b'\n'
    return header + payload


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write ``state`` (plus the global RNG states) atomically: tmp file, fsync, os.replace."""
    payload = dict(state)
    payload['version'] = CHECKPOINT_VERSION
    payload['numpy_global_state'] = np.random.get_state()
    payload['python_random_state'] = random.getstate()
    data = encode_checkpoint(pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL))
    tmp = path.with_name(path.name + '.tmp')
    with open(tmp, 'wb') as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def _payload(path: Path, data: bytes) -> bytes:
    """The verified payload of checkpoint bytes; ``ValueError`` (one line) if unusable."""
    untouched = 'results were left untouched'
    first, _, rest = data.partition(b'\n')
    if data.startswith(b'\x80') and not data.startswith(MAGIC):
        raise ValueError(f'checkpoint {path} is a bare pickle (a foreign file, or written by a '
                         f'flap before checkpoint version {CHECKPOINT_VERSION}); it is not '
                         f'loaded, since it could run code; {untouched}')
    if not first.startswith(MAGIC + b' '):
        raise ValueError(f'checkpoint {path} is not a flap checkpoint (corrupt or foreign: it '
                         f'does not start with {MAGIC.decode()}); {untouched}')
    version = first[len(MAGIC) + 1:].decode('ascii', 'replace')
    if version != str(CHECKPOINT_VERSION):
        raise ValueError(f'checkpoint {path} has format version {version[:20]!r}; this flap '
                         f'reads version {CHECKPOINT_VERSION} only; {untouched}')
    line, _, payload = rest.partition(b'\n')
    try:
        meta = json.loads(line)
        size, digest = int(meta['size']), str(meta['sha256'])
    except (ValueError, TypeError, KeyError):
        raise ValueError(f'checkpoint {path} is corrupt (unreadable header); '
                         f'{untouched}') from None
    if len(payload) != size:
        raise ValueError(f'checkpoint {path} is corrupt (truncated or padded: {len(payload)} '
                         f'payload bytes, its header says {size}); {untouched}')
    if hashlib.sha256(payload).hexdigest() != digest:
        raise ValueError(f'checkpoint {path} is corrupt (sha256 mismatch); {untouched}')
    return payload


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read a checkpoint and restore the global RNG states; one-line ``ValueError`` if unusable.

    Nothing of a hostile checkpoint is executed: it is refused by ``_CheckpointUnpickler``."""
    untouched = 'results were left untouched'
    if not path.is_file():
        raise ValueError(f'checkpoint {path} is missing: nothing to resume in {path.parent}')
    payload = _payload(path, path.read_bytes())
    try:
        state = restricted_loads(payload)
    except RefusedGlobal as err:
        raise ValueError(f'checkpoint {path} is refused: {err}; {untouched}') from None
    except Exception as err:  # noqa: BLE001 - garbage that passed the digest: any error type
        raise ValueError(f'checkpoint {path} is corrupt ({type(err).__name__}: {err}); '
                         f'{untouched}') from None
    if not isinstance(state, dict) or state.get('version') != CHECKPOINT_VERSION:
        raise ValueError(f'checkpoint {path} is not a flap checkpoint of version '
                         f'{CHECKPOINT_VERSION}; {untouched}')
    for key, kind in (*REQUIRED.items(), ('algorithm', NSGA2), ('timing', Timing)):
        if key not in state:
            raise ValueError(f'checkpoint {path} lacks {key!r}; {untouched}')
        if not isinstance(state[key], kind) or (kind is int and isinstance(state[key], bool)):
            raise ValueError(f'checkpoint {path} holds a {type(state[key]).__name__} as '
                             f'{key!r}; {untouched}')
    try:  # on scratch generators first: the global ones change only if both states are good
        np.random.RandomState().set_state(state['numpy_global_state'])
        random.Random().setstate(state['python_random_state'])
    except Exception as err:  # noqa: BLE001 - numpy raises Index/Type/ValueError
        raise ValueError(f'checkpoint {path} holds an unusable RNG state '
                         f'({type(err).__name__}: {err}); {untouched}') from None
    np.random.set_state(state['numpy_global_state'])
    random.setstate(state['python_random_state'])
    return state
