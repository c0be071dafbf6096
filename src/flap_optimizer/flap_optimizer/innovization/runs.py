"""Loading optimizer results: run directories (run.json + front.csv + archive.csv) and bags.

A *run directory* holds ``run.json`` (``experiment``, ``run``, ``seed``...), ``front.csv`` (the
8 genes then ``speed_mps``, ``power_w``: the final non-dominated feasible individuals),
``archive.csv`` (every evaluation) and ``bag/``, a rosbag2 MCAP bag of
``/optimizer/generation`` messages. ``discover`` turns command-line paths (run directories,
parents of run directories, bag directories) into ``RunFront`` objects.
"""

from __future__ import annotations

import csv
import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flap_optimizer.core.archive import BAG_NAME
from flap_sim.core.kinematics import GENE_NAMES

LOG = logging.getLogger(__name__)

#: The two experiments of the paper and the sense of their speed objective.
EXPERIMENTS = ('max_speed', 'min_speed')
GENERATION_TOPIC = '/optimizer/generation'
FRONT_COLUMNS = (*GENE_NAMES, 'speed_mps', 'power_w')


@dataclass(frozen=True)
class RunFront:
    """The final front of one optimizer run.

    Attributes
    ----------
    experiment : str
        ``'max_speed'`` or ``'min_speed'``.
    run : int
        Run index within the experiment.
    genes : numpy.ndarray
        (n, 8) genes in ``GENE_NAMES`` order, SI.
    speed_mps, power_w : numpy.ndarray
        (n,) objectives of each individual.
    evaluations : int or None
        Evaluations the run spent (archive rows, else the bag's count), when known.
    source : str
        Where the data came from.
    seed : int or None
        The run's seed, when known.
    """

    experiment: str
    run: int
    genes: np.ndarray
    speed_mps: np.ndarray
    power_w: np.ndarray
    evaluations: int | None
    source: str
    seed: int | None = None

    @property
    def label(self) -> str:
        """Short name, e.g. ``max_speed/run0``."""
        return f'{self.experiment}/run{self.run}'

    @property
    def n_points(self) -> int:
        """Number of front points."""
        return int(self.speed_mps.size)


def discover(paths: Sequence[str | Path]) -> list[RunFront]:
    """Load every run found under ``paths`` (run dirs, their parents, or bag dirs).

    Raises
    ------
    ValueError
        If a path does not exist or nothing loadable is found.
    """
    fronts: list[RunFront] = []
    seen: set[Path] = set()
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise ValueError(f'{path}: no such file or directory')
        for item in _candidates(path):
            resolved = item.resolve()
            if resolved in seen:
                continue
            seen.add(resolved)
            fronts.append(load_run_dir(item) if (item / 'run.json').is_file()
                          else load_bag(item))
    if not fronts:
        raise ValueError('no run directory (run.json) or bag found under: '
                         + ', '.join(str(p) for p in paths))
    return sorted(fronts, key=lambda f: (f.experiment, f.run, f.source))


def _candidates(path: Path) -> list[Path]:
    if (path / 'run.json').is_file() or _is_bag(path):
        return [path]
    if path.is_file():
        if path.name == 'run.json':
            return [path.parent]
        if path.suffix == '.mcap':
            return [path]
        raise ValueError(f'{path}: neither a run directory, a run.json nor a bag')
    runs = sorted(p.parent for p in path.rglob('run.json'))
    if runs:
        return runs
    return sorted(p.parent for p in path.rglob('metadata.yaml') if _is_bag(p.parent))


def _is_bag(path: Path) -> bool:
    return path.is_dir() and (path / 'metadata.yaml').is_file()


def load_run_dir(path: str | Path) -> RunFront:
    """Load one run directory from ``run.json`` and ``front.csv`` (falling back to its bag)."""
    path = Path(path)
    meta = read_run_json(path / 'run.json')
    experiment = _experiment(meta.get('experiment'), path / 'run.json')
    evaluations = count_archive(path / 'archive.csv')
    if evaluations is None and isinstance(meta.get('evaluations'), int):
        evaluations = int(meta['evaluations'])
    front_csv = path / 'front.csv'
    if front_csv.is_file():
        genes, speed, power = read_front_csv(front_csv)
        source = str(front_csv)
    elif (path / BAG_NAME).exists():
        bag = load_bag(path / BAG_NAME)
        genes, speed, power = bag.genes, bag.speed_mps, bag.power_w
        evaluations = evaluations if evaluations is not None else bag.evaluations
        source = bag.source
    else:
        raise ValueError(f'{path}: has run.json but neither front.csv nor {BAG_NAME}/')
    return RunFront(experiment=experiment, run=int(meta.get('run', 0)), genes=genes,
                    speed_mps=speed, power_w=power, evaluations=evaluations, source=source,
                    seed=int(meta['seed']) if isinstance(meta.get('seed'), int) else None)


def read_run_json(path: Path) -> dict[str, Any]:
    """Parse ``run.json``; ``ValueError`` if unreadable or not an object."""
    try:
        meta = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f'{path}: cannot read run metadata: {err}') from None
    if not isinstance(meta, dict):
        raise ValueError(f'{path}: run metadata must be a JSON object')
    return meta


def _experiment(value: Any, where: Path | str) -> str:
    if value not in EXPERIMENTS:
        raise ValueError(f'{where}: experiment must be one of {EXPERIMENTS}, got {value!r}')
    return str(value)


def read_front_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read ``front.csv``: return (genes (n, 8), speed_mps (n,), power_w (n,)).

    Rows with a non-finite value are dropped with a warning.
    """
    with path.open(newline='', encoding='utf-8') as handle:
        reader = csv.DictReader(handle)
        header = reader.fieldnames or []
        missing = [c for c in FRONT_COLUMNS if c not in header]
        if missing:
            raise ValueError(f'{path}: missing column(s) {", ".join(missing)}')
        rows = []
        for line, row in enumerate(reader, start=2):
            try:
                rows.append([float(row[c]) for c in FRONT_COLUMNS])
            except (TypeError, ValueError):
                raise ValueError(f'{path}:{line}: non-numeric value') from None
    data = np.array(rows, dtype=np.float64).reshape(-1, len(FRONT_COLUMNS))
    finite = np.all(np.isfinite(data), axis=1)
    if not np.all(finite):
        LOG.warning('%s: dropped %d row(s) with non-finite values', path, int(np.sum(~finite)))
        data = data[finite]
    return data[:, :8], data[:, 8], data[:, 9]


def count_archive(path: Path) -> int | None:
    """Number of evaluations recorded in ``archive.csv`` (None when absent)."""
    if not path.is_file():
        return None
    with path.open(newline='', encoding='utf-8') as handle:
        return max(sum(1 for _ in handle) - 1, 0)


def load_bag(path: str | Path) -> RunFront:
    """Load the last ``/optimizer/generation`` message of a bag as a run front.

    The feasible individuals (``violation == 0``) of the last generation are kept; the caller
    extracts the non-dominated ones. Message definitions come from the bag itself.
    """
    from rosbags.highlevel import AnyReader  # deferred: only bag inputs need rosbags

    path = Path(path)
    last: Any = None
    try:
        with AnyReader([path]) as reader:
            connections = [c for c in reader.connections if c.topic == GENERATION_TOPIC]
            if not connections:
                raise ValueError(f'{path}: bag has no {GENERATION_TOPIC} topic')
            for conn, _, raw in reader.messages(connections=connections):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                if last is None or int(msg.generation) >= int(last.generation):
                    last = msg
    except ValueError:
        raise
    except Exception as err:  # rosbags raises its own types for damaged bags
        raise ValueError(f'{path}: cannot read bag: {err}') from None
    if last is None:
        raise ValueError(f'{path}: bag has no {GENERATION_TOPIC} messages')
    genes = np.asarray(last.genes, dtype=np.float64)
    speed = np.asarray(last.speed, dtype=np.float64)
    power = np.asarray(last.power, dtype=np.float64)
    violation = np.asarray(last.violation, dtype=np.float64)
    n = speed.size
    if genes.size != 8 * n or power.size != n or violation.size != n:
        raise ValueError(f'{path}: generation {last.generation}: inconsistent array sizes')
    genes = genes.reshape(n, 8)
    keep = (violation == 0.0) & np.isfinite(speed) & np.isfinite(power)
    keep &= np.all(np.isfinite(genes), axis=1)
    return RunFront(experiment=_experiment(str(last.experiment), path), run=int(last.run),
                    genes=genes[keep], speed_mps=speed[keep], power_w=power[keep],
                    evaluations=int(last.evaluations), source=str(path))
