"""Append-only records of a run: every evaluation (archive.csv), the generation journal, front."""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flap_optimizer.core.backend import Evaluated
from flap_sim.core.kinematics import GENE_NAMES

ARCHIVE_COLUMNS: tuple[str, ...] = (*GENE_NAMES, 'speed_mps', 'power_w', 'net_power_w',
                                    'altitude_change_m', 'violation', 'status', 'generation',
                                    'instance')
FRONT_COLUMNS: tuple[str, ...] = (*GENE_NAMES, 'speed_mps', 'power_w')


def _fmt(value: float) -> str:
    return repr(float(value))  # shortest exact round-trip form


class ArchiveWriter:
    """Appends one CSV row per evaluation, flushed each generation; never holds the archive.

    ``position()`` (bytes, rows) goes into each checkpoint; reopening with ``truncate_to``
    cuts a file written past the last checkpoint back to it, so a resumed run appends exactly
    the rows an uninterrupted run would have.
    """

    def __init__(self, path: Path, truncate_to: tuple[int, int] | None = None) -> None:
        self.path = path
        if truncate_to is None or not path.exists():
            if truncate_to is not None and truncate_to[1] > 0:
                raise ValueError(f'{path} is missing but the checkpoint records '
                                 f'{truncate_to[1]} rows')
            self._file = open(path, 'w', newline='')
            self._file.write(','.join(ARCHIVE_COLUMNS) + '\n')
            self.rows = 0
        else:
            size, rows = truncate_to
            if path.stat().st_size < size:
                raise ValueError(f'{path} is shorter ({path.stat().st_size} bytes) than the '
                                 f'checkpoint records ({size} bytes)')
            self._file = open(path, 'r+', newline='')
            self._file.truncate(size)
            self._file.seek(size)
            self.rows = rows
        self._file.flush()

    def append(self, genes: np.ndarray, evaluated: Sequence[Evaluated], generation: int) -> None:
        """Append one row per individual of ``genes`` (N, 8) with its evaluation."""
        lines = []
        for x, ev in zip(genes, evaluated, strict=False):
            r = ev.result
            vals = [_fmt(v) for v in x]
            vals += [_fmt(r.speed_mps), _fmt(r.power_w), _fmt(r.net_power_w),
                     _fmt(r.altitude_change_m), _fmt(r.violation), r.status, str(generation),
                     ev.instance]
            lines.append(','.join(vals) + '\n')
        self._file.write(''.join(lines))
        self.rows += len(lines)

    def flush(self) -> tuple[int, int]:
        """Flush to disk (fsync) and return (bytes, rows) for the checkpoint."""
        self._file.flush()
        os.fsync(self._file.fileno())
        return self._file.tell(), self.rows

    def close(self) -> None:
        """Close the file."""
        self._file.close()


JOURNAL_NAME = 'generations.journal'
#: The run's bag: a rosbag2 bag directory (``bag/bag_0.mcap`` and ``bag/metadata.yaml``).
BAG_NAME = 'bag'
#: First line of every journal file: names the format and its version.
JOURNAL_HEADER = {'flap_journal': 2}
#: Keys of a generation record and their kinds: 'int', 'str', 'float', 'genes' (N x 8 floats)
#: or 'vector' (N floats).
RECORD_FIELDS: dict[str, str] = {
    'generation': 'int', 'experiment': 'str', 'run': 'int', 'evaluations': 'int',
    'genes': 'genes', 'speed': 'vector', 'power': 'vector', 'violation': 'vector',
    'hypervolume': 'float', 'stamp_ns': 'int'}


def _header_line() -> bytes:
    return (json.dumps(JOURNAL_HEADER) + '\n').encode('ascii')


class GenerationJournal:
    """Append-only JSON lines, one per generation (the source of the run's bag).

    Plain data only (no pickle): a journal received from someone else cannot run code when
    read. The first line is ``JOURNAL_HEADER``; each further line is one record of
    ``RECORD_FIELDS`` (floats in their shortest exact form, so arrays round-trip bit for bit).
    """

    def __init__(self, path: Path, truncate_to: int | None = None) -> None:
        self.path = path
        self._file: Any
        if truncate_to is None or not path.exists():
            self._file = open(path, 'wb')
            self._file.write(_header_line())
        else:
            if truncate_to < len(_header_line()) or path.stat().st_size < truncate_to:
                raise ValueError(f'journal {path} does not match its checkpoint (expected at '
                                 f'least {truncate_to} bytes, found {path.stat().st_size})')
            self._file = open(path, 'r+b')
            self._file.truncate(truncate_to)
            self._file.seek(truncate_to)

    def append(self, record: dict[str, Any]) -> None:
        """Append one generation record."""
        self._file.write(encode_record(record))

    def flush(self) -> int:
        """Flush to disk and return the byte offset for the checkpoint."""
        self._file.flush()
        os.fsync(self._file.fileno())
        return int(self._file.tell())

    def close(self) -> None:
        """Close the file."""
        self._file.close()


def encode_record(record: dict[str, Any]) -> bytes:
    """One journal line (JSON, newline-terminated) of a generation record."""
    data: dict[str, Any] = {}
    for key, kind in RECORD_FIELDS.items():
        value = record[key]
        if kind == 'int':
            data[key] = int(value)
        elif kind == 'str':
            data[key] = str(value)
        elif kind == 'float':
            data[key] = float(value)
        else:
            data[key] = np.asarray(value, dtype=np.float64).tolist()
    return (json.dumps(data, separators=(',', ':')) + '\n').encode('ascii')


def _decode_record(line: bytes) -> dict[str, Any]:
    """A record from one journal line; ``ValueError`` saying what is wrong."""
    try:
        data = json.loads(line)
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f'not JSON ({err})') from None
    if not isinstance(data, dict):
        raise ValueError(f'a {type(data).__name__}, not a record')
    if set(data) != set(RECORD_FIELDS):
        missing = sorted(set(RECORD_FIELDS) - set(data))
        extra = sorted(set(data) - set(RECORD_FIELDS))
        raise ValueError(f'keys differ from a generation record (missing {missing}, '
                         f'unknown {extra})')
    record: dict[str, Any] = {}
    rows = None
    for key, kind in RECORD_FIELDS.items():
        value = data[key]
        if kind == 'int':
            if type(value) is not int:
                raise ValueError(f'{key} is not an integer')
            record[key] = value
        elif kind == 'str':
            if not isinstance(value, str):
                raise ValueError(f'{key} is not a string')
            record[key] = value
        elif kind == 'float':
            if type(value) not in (int, float):
                raise ValueError(f'{key} is not a number')
            record[key] = float(value)
        else:
            try:
                arr = np.array(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f'{key} is not an array of numbers') from None
            if kind == 'genes' and not ((arr.ndim == 2 and arr.shape[1] == len(GENE_NAMES))
                                        or arr.shape == (0,)):
                raise ValueError(f'{key} has shape {arr.shape}, not (N, {len(GENE_NAMES)})')
            if kind == 'vector' and arr.ndim != 1:
                raise ValueError(f'{key} has shape {arr.shape}, not (N,)')
            n = arr.shape[0]
            if rows is not None and n != rows:
                raise ValueError(f'{key} has {n} rows, genes have {rows}')
            rows = n
            record[key] = arr.reshape(-1, len(GENE_NAMES)) if kind == 'genes' else arr
    return record


def read_journal(path: Path, limit: int | None = None) -> list[dict[str, Any]]:
    """The generation records of a journal file (its first ``limit`` bytes), in order.

    Every line is checked before any record is returned: a missing, foreign, corrupt or
    truncated journal raises one-line ``ValueError`` naming the file, the line and what is
    wrong; nothing in it is ever executed.
    """
    if not path.is_file():
        raise ValueError(f'journal {path} is missing')
    with open(path, 'rb') as f:
        data = f.read() if limit is None else f.read(limit)
    if limit is not None and len(data) < limit:
        raise ValueError(f'journal {path} is truncated ({len(data)} bytes, its checkpoint '
                         f'records {limit})')
    header = _header_line()
    if not data.startswith(header):
        raise ValueError(f'journal {path} is not a flap journal of version '
                         f'{JOURNAL_HEADER["flap_journal"]} (first line is not {header!r})')
    if not data.endswith(b'\n'):
        raise ValueError(f'journal {path} is truncated (its last line is incomplete)')
    records = []
    for number, line in enumerate(data[len(header):].split(b'\n')[:-1], start=2):
        try:
            records.append(_decode_record(line))
        except ValueError as err:
            raise ValueError(f'journal {path} line {number} is corrupt: {err}') from None
    return records


def write_front(path: Path, genes: np.ndarray, speed: np.ndarray, power: np.ndarray) -> None:
    """Write the final front (genes, speed, power), sorted by speed."""
    order = np.argsort(speed, kind='stable')
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(FRONT_COLUMNS)
        for i in order:
            w.writerow([_fmt(v) for v in genes[i]] + [_fmt(speed[i]), _fmt(power[i])])


def read_csv_columns(path: Path) -> dict[str, list[str]]:
    """Columns of a CSV file as lists of strings (small files and tests)."""
    with open(path, newline='') as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {name: [r[i] for r in body] for i, name in enumerate(header)}
