"""What every report section needs: read a stage's JSON or CSV, format a number, embed a figure.

Each reader returns an empty value for a missing or unreadable file, so a section can name the
missing stage instead of failing.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any


def read_json(path: Path) -> dict[str, Any] | None:
    """The JSON object in ``path``, or None (missing, unreadable, not an object)."""
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of the CSV file ``path`` (none when it is missing)."""
    try:
        with path.open(newline='', encoding='utf-8') as handle:
            return list(csv.DictReader(handle))
    except OSError:
        return []


def number(value: Any) -> float:
    """``value`` as a float; NaN when it is not a number (an empty cell)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def fmt(value: Any, digits: int = 2, missing: str = '–') -> str:
    """``value`` with ``digits`` decimals, or ``missing`` when it is not a finite number."""
    v = number(value)
    return f'{v:.{digits}f}' if math.isfinite(v) else missing


def image(lines: list[str], out: Path, path: Path, caption: str) -> None:
    """Embed ``path`` relative to the report ``out``, or say that it was not produced."""
    if path.is_file() and path.stat().st_size > 0:
        lines += [f'![{caption}]({os.path.relpath(path, out.parent)})', '']
    else:
        lines += [f'*{caption}: not produced ({path.name} missing).*', '']
