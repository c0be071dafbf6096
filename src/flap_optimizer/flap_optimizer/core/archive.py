"""Append-only records of a run: every evaluation (archive.csv), the generation journal, front."""

from __future__ import annotations

import csv
import os
import pickle
from collections.abc import Iterator, Sequence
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


class GenerationJournal:
    """Append-only pickle frames, one per generation (the source of the run's bag)."""

    def __init__(self, path: Path, truncate_to: int | None = None) -> None:
        self.path = path
        self._file: Any
        if truncate_to is None or not path.exists():
            self._file = open(path, 'wb')
        else:
            self._file = open(path, 'r+b')
            self._file.truncate(truncate_to)
            self._file.seek(truncate_to)

    def append(self, record: dict[str, Any]) -> None:
        """Append one generation record."""
        pickle.dump(record, self._file, protocol=pickle.HIGHEST_PROTOCOL)

    def flush(self) -> int:
        """Flush to disk and return the byte offset for the checkpoint."""
        self._file.flush()
        os.fsync(self._file.fileno())
        return self._file.tell()

    def close(self) -> None:
        """Close the file."""
        self._file.close()


def read_journal(path: Path) -> Iterator[dict[str, Any]]:
    """Yield the generation records of a journal file, in order."""
    with open(path, 'rb') as f:
        while True:
            try:
                yield pickle.load(f)
            except EOFError:
                return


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
