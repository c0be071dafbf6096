"""``flap publish``: the compact, committable copy of finished optimizer runs.

A run directory of ``flap optimize`` holds, beside the small files, ``archive.csv`` (every
evaluation: hundreds of MB at the paper's scale), its checkpoint, journal and bag; ``results/``
is not kept in the repository. Publishing copies what the later stages and the report read
(``front.csv``, ``hypervolume.csv``, ``hypervolume.png``, ``run.json``) into
``TO/<experiment>/run<k>/`` and writes there ``evaluations.json``: the evaluation counts, total
and distinct, and the archive's size, row count and sha256, so that the compact copy names the
full record it came from. ``flap analyze``, ``flap extend`` and ``flap report`` read a published
directory like the run directory itself (``flap_optimizer.innovization.runs.discover``).

Only a complete run (``run.json`` ``status: complete``) is published; its files are checked
before anything is written (columns present, every number finite, the archive's row count and
the hypervolume history agreeing with ``run.json``). Publishing again gives the same files, and a
file whose content is unchanged is not rewritten.

*Distinct* evaluations: two rows of ``archive.csv`` are the same evaluation when their eight
gene values parse to equal floats. The optimizer writes each gene in its shortest exact
round-trip form, so this is exact equality of the written values (with ``-0.0`` equal to
``0.0``); two gaits a rounding error apart are two evaluations. The count is exact and the
archive is streamed twice: the first pass keeps a 64-bit hash per row, the second compares the
full gene vectors of only the rows whose hash is shared.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import struct
from array import array
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from flap_optimizer.core.archive import ARCHIVE_COLUMNS, FRONT_COLUMNS
from flap_sim.core.kinematics import GENE_NAMES

#: Files copied verbatim from a run directory (``evaluations.json`` is written beside them).
PUBLISHED_FILES = ('front.csv', 'hypervolume.csv', 'hypervolume.png', 'run.json')
EVALUATIONS_FILE = 'evaluations.json'
EXPERIMENTS = ('max_speed', 'min_speed')
HISTORY_COLUMNS = ('generation', 'evaluations', 'hypervolume')
DISTINCT_DEFINITION = (
    'rows of archive.csv whose eight gene values parse to equal floats (exact equality of the '
    'written shortest round-trip values; -0.0 equals 0.0)')
_KEY = struct.Struct('<8d')


@dataclass(frozen=True)
class ArchiveCount:
    """What ``count_archive`` measured of one ``archive.csv``."""

    rows: int
    distinct: int
    sha256: str
    bytes: int
    statuses: dict[str, int]


class IncompleteRun(ValueError):
    """A run directory whose ``run.json`` status is not ``complete``."""


@dataclass(frozen=True)
class RunToPublish:
    """A checked run directory and where it goes."""

    source: Path
    experiment: str
    run: int
    meta: dict[str, Any]

    @property
    def label(self) -> str:
        """E.g. ``max_speed/run0``."""
        return f'{self.experiment}/run{self.run}'


# ---------------------------------------------------------------- archive.csv


def _hashed_lines(handle: IO[bytes], sha: Any) -> Iterator[str]:
    for raw in handle:
        sha.update(raw)
        yield raw.decode('utf-8')


def _gene_key(row: list[str], columns: Sequence[int], path: Path, line: int) -> bytes:
    values = []
    for name, i in zip(GENE_NAMES, columns, strict=True):
        try:
            v = float(row[i])
        except (IndexError, ValueError):
            raise ValueError(f'{path}:{line}: {name} is not a number: '
                             f'{row[i] if i < len(row) else ""!r}') from None
        if not math.isfinite(v):
            raise ValueError(f'{path}:{line}: {name} is not finite: {row[i]!r}')
        values.append(v + 0.0)  # -0.0 + 0.0 == +0.0: one key for both zeros
    return _KEY.pack(*values)


def _rows(lines: Iterable[str]) -> Iterator[tuple[int, list[str]]]:
    reader = csv.reader(lines)
    for row in reader:
        if row:
            yield reader.line_num, row


def count_archive(path: Path, key_hash: Callable[[bytes], int] = hash) -> ArchiveCount:
    """Count the evaluations of ``archive.csv``, total and distinct, streaming the file.

    ``key_hash`` maps a packed gene vector to an int (the first pass keeps one per row); any
    function gives the exact count, a poor one only makes the second pass keep more vectors.

    Raises
    ------
    ValueError
        If the file is missing, lacks a column of ``ARCHIVE_COLUMNS``, or a row has a gene that
        is not a finite number or a wrong number of fields (the message names file, line, field).
    """
    if not path.is_file():
        raise ValueError(f'{path}: missing (the full archive is needed to count evaluations)')
    sha = hashlib.sha256()
    hashes = array('q')
    statuses: Counter[str] = Counter()
    with path.open('rb') as handle:
        rows = _rows(_hashed_lines(handle, sha))
        try:
            _, header = next(rows)
        except StopIteration:
            raise ValueError(f'{path}: empty (no header)') from None
        missing = [c for c in ARCHIVE_COLUMNS if c not in header]
        if missing:
            raise ValueError(f'{path}: missing column(s) {", ".join(missing)}')
        genes = [header.index(n) for n in GENE_NAMES]
        status = header.index('status')
        for line, row in rows:
            if len(row) != len(header):
                raise ValueError(f'{path}:{line}: {len(row)} fields, the header has '
                                 f'{len(header)}')
            hashes.append(_signed64(key_hash(_gene_key(row, genes, path, line))))
            statuses[row[status]] += 1
        size = os.fstat(handle.fileno()).st_size
    values, counts = np.unique(np.frombuffer(hashes, dtype=np.int64), return_counts=True)
    distinct = int(np.sum(counts == 1))
    shared = set(values[counts > 1].tolist())
    if shared:  # exact: compare whole gene vectors where hashes coincide
        seen: set[bytes] = set()
        with path.open('r', newline='', encoding='utf-8') as text:
            rows = _rows(text)
            next(rows)
            for line, row in rows:
                key = _gene_key(row, genes, path, line)
                if _signed64(key_hash(key)) in shared:
                    seen.add(key)
        distinct += len(seen)
    return ArchiveCount(rows=len(hashes), distinct=distinct, sha256=sha.hexdigest(),
                        bytes=size, statuses=dict(sorted(statuses.items())))


def _signed64(value: int) -> int:
    return (value + 2 ** 63) % 2 ** 64 - 2 ** 63


# ---------------------------------------------------------------- checks of the small files


def _non_finite(value: Any, where: str) -> str | None:
    """The dotted path of the first non-finite float inside ``value``, or None."""
    if isinstance(value, float) and not math.isfinite(value):
        return where
    if isinstance(value, dict):
        for k, v in value.items():
            found = _non_finite(v, f'{where}.{k}' if where else str(k))
            if found:
                return found
    if isinstance(value, list):
        for i, v in enumerate(value):
            found = _non_finite(v, f'{where}[{i}]')
            if found:
                return found
    return None


def _integer(meta: dict[str, Any], field: str, path: Path, minimum: int = 0) -> int:
    value = meta.get(field)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f'{path}: field {field!r} must be an integer >= {minimum}, '
                         f'got {value!r}')
    return value


def read_run(directory: Path) -> RunToPublish:
    """Check ``directory`` as a complete run and return what to publish.

    Raises
    ------
    ValueError
        If ``run.json`` is unreadable, names no valid experiment or run, holds a NaN, or the run
        is not complete (the message names the run and its status).
    """
    path = directory / 'run.json'
    try:
        meta = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError) as err:
        raise ValueError(f'{path}: cannot read run metadata: {err}') from None
    if not isinstance(meta, dict):
        raise ValueError(f'{path}: run metadata must be a JSON object')
    bad = _non_finite(meta, '')
    if bad:
        raise ValueError(f'{path}: field {bad!r} is not a finite number')
    experiment = meta.get('experiment')
    if experiment not in EXPERIMENTS:
        raise ValueError(f"{path}: field 'experiment' must be one of {EXPERIMENTS}, "
                         f'got {experiment!r}')
    run = _integer(meta, 'run', path)
    label = f'{experiment}/run{run}'
    if meta.get('status') != 'complete':
        raise IncompleteRun(f'{label} ({directory}) is not complete: status '
                         f'{meta.get("status")!r}; finish it first (flap resume) or leave it out')
    _integer(meta, 'evaluations', path)
    _integer(meta, 'generations', path, minimum=1)
    return RunToPublish(directory, str(experiment), run, meta)


def _check_numeric_csv(path: Path, columns: Sequence[str]) -> list[dict[str, float]]:
    """Rows of ``path`` with ``columns`` as floats; ``ValueError`` naming line and column."""
    try:
        handle = path.open(newline='', encoding='utf-8')
    except OSError as err:
        raise ValueError(f'{path}: cannot read: {err}') from None
    with handle:
        reader = csv.DictReader(handle)
        missing = [c for c in columns if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f'{path}: missing column(s) {", ".join(missing)}')
        rows = []
        for row in reader:
            values = {}
            for c in columns:
                try:
                    v = float(row[c])
                except (TypeError, ValueError):
                    v = math.nan
                if not math.isfinite(v):
                    raise ValueError(f'{path}:{reader.line_num}: {c} is not a finite number: '
                                     f'{row[c]!r}')
                values[c] = v
            rows.append(values)
    return rows


def check_run_files(run: RunToPublish) -> None:
    """Check the files to copy: present, the CSVs numeric, the history agreeing with run.json."""
    for name in PUBLISHED_FILES:
        p = run.source / name
        if not p.is_file() or p.stat().st_size == 0:
            raise ValueError(f'{run.label}: {p} is missing or empty')
    _check_numeric_csv(run.source / 'front.csv', FRONT_COLUMNS)
    history = _check_numeric_csv(run.source / 'hypervolume.csv', HISTORY_COLUMNS)
    if not history:
        raise ValueError(f'{run.label}: {run.source / "hypervolume.csv"} has no generation')
    last = history[-1]
    for column, field in (('generation', 'generations'), ('evaluations', 'evaluations')):
        if last[column] != run.meta[field]:
            raise ValueError(f'{run.label}: the last row of hypervolume.csv has {column} '
                             f'{last[column]:g}, run.json field {field!r} says '
                             f'{run.meta[field]}')


# ---------------------------------------------------------------- publishing


def find_runs(paths: Sequence[Path]) -> list[Path]:
    """Run directories (holding ``run.json``) given or found under ``paths``."""
    found: list[Path] = []
    for path in paths:
        path = Path(path)
        if not path.exists():
            raise ValueError(f'{path}: no such file or directory')
        if (path / 'run.json').is_file():
            found.append(path)
        elif path.is_dir():
            found += sorted(p.parent for p in path.rglob('run.json'))
        else:
            raise ValueError(f'{path}: not a run directory (no run.json)')
    unique = list(dict.fromkeys(p.resolve() for p in found))
    if not unique:
        raise ValueError('no run directory (run.json) under: ' + ', '.join(map(str, paths)))
    return unique


def evaluations_record(run: RunToPublish, count: ArchiveCount) -> dict[str, Any]:
    """The content of ``evaluations.json`` (no NaN, no time stamp: publishing is repeatable)."""
    config = run.meta.get('config')
    algorithm = config.get('algorithm') if isinstance(config, dict) else None
    algorithm = algorithm if isinstance(algorithm, dict) else {}
    return {'experiment': run.experiment, 'run': run.run, 'seed': run.meta.get('seed'),
            'generations': run.meta['generations'],
            'population': algorithm.get('population'),
            'evaluations_total': count.rows, 'evaluations_distinct': count.distinct,
            'distinct_definition': DISTINCT_DEFINITION,
            'statuses': count.statuses,
            'archive': {'file': 'archive.csv', 'rows': count.rows, 'bytes': count.bytes,
                        'sha256': count.sha256}}


def _write_if_changed(path: Path, data: bytes) -> bool:
    if path.is_file() and path.read_bytes() == data:
        return False
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_bytes(data)
    os.replace(tmp, path)
    return True


def publish_runs(paths: Sequence[Path], to: Path, skip_incomplete: bool = False,
                 key_hash: Callable[[bytes], int] = hash
                 ) -> list[tuple[RunToPublish, dict[str, Any]]]:
    """Publish every complete run under ``paths`` into ``to``; return (run, evaluations.json).

    Everything is checked before the first file is written: one incomplete run (unless
    ``skip_incomplete``, which leaves it out with a note), one bad file or two sources of one
    ``<experiment>/run<k>`` and nothing is published.
    """
    to = Path(to)
    runs: list[RunToPublish] = []
    for directory in find_runs(paths):
        try:
            run = read_run(directory)
        except IncompleteRun as err:
            if not skip_incomplete:
                raise
            print(f'skipped: {err}')
            continue
        runs.append(run)
    if not runs:
        raise ValueError('no complete run to publish')
    by_label: dict[str, Path] = {}
    for run in runs:
        if run.label in by_label:
            raise ValueError(f'{run.label}: two sources, {by_label[run.label]} and {run.source}')
        by_label[run.label] = run.source
        if (to / run.experiment / f'run{run.run}').resolve() == run.source:
            raise ValueError(f'{run.label}: {run.source} is already the published copy')
        check_run_files(run)
    counted = []
    for run in runs:
        count = count_archive(run.source / 'archive.csv', key_hash)
        if count.rows != run.meta['evaluations']:
            claimed = run.meta['evaluations']
            raise ValueError(f'{run.label}: archive.csv has {count.rows} evaluations, run.json '
                             f"field 'evaluations' says {claimed}")
        counted.append((run, evaluations_record(run, count)))
    for run, record in counted:
        dest = to / run.experiment / f'run{run.run}'
        dest.mkdir(parents=True, exist_ok=True)
        for name in PUBLISHED_FILES:
            _write_if_changed(dest / name, (run.source / name).read_bytes())
        text = json.dumps(record, indent=2, allow_nan=False) + '\n'
        _write_if_changed(dest / EVALUATIONS_FILE, text.encode('utf-8'))
    return counted


def register_publish(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``flap publish RUN_DIR... --to DIR [--skip-incomplete]``."""
    p = sub.add_parser(
        'publish', help="copy finished runs' compact output (not the archive) for committing",
        description='For each complete run directory (given, or found under a directory such '
        'as a flap optimize output), copy front.csv, hypervolume.csv, hypervolume.png and '
        'run.json into TO/<experiment>/run<k>/ and write evaluations.json there: evaluations '
        'total and distinct (gene vectors equal as written in archive.csv), archive rows, '
        'bytes and sha256. flap analyze, extend and report read the published directories. '
        'Repeatable; an incomplete run is refused by name.')
    p.add_argument('runs', type=Path, nargs='+', metavar='RUN_DIR',
                   help='run directories or directories containing them')
    p.add_argument('--to', required=True, type=Path, help='e.g. docs/results/paper')
    p.add_argument('--skip-incomplete', action='store_true',
                   help='leave out runs that are not complete (named) instead of refusing all')
    p.set_defaults(func=_run_publish)


def _run_publish(args: argparse.Namespace) -> int:
    for run, record in publish_runs(args.runs, args.to, args.skip_incomplete):
        total, distinct = record['evaluations_total'], record['evaluations_distinct']
        print(f'published {run.label}: {total:,} evaluations, {distinct:,} distinct -> '
              f'{args.to / run.experiment / f"run{run.run}"}')
    return 0
