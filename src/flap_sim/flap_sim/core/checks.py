"""Value checks shared by every configuration of the workspace: one dialect, one message.

Every check raises ``ValueError`` whose message names the field, the value and what is
allowed, in one form: ``name=value outside the allowed range [lo, hi]``. The rules are the same
everywhere: a bool is not a number (``True`` is not 1), NaN and infinities are never in a range,
an integer field refuses 2.5 (and accepts 3.0, which a YAML file may give); numpy scalars
count as the numbers they hold. Configuration mappings are strict: ``check_keys`` refuses a
key it does not know and names it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any


def _is_number(value: Any) -> bool:
    """A real number: int, float or a numpy scalar of either (a bool is not one)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_float(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf, *,
                open_lo: bool = False, open_hi: bool = False) -> float:
    """``value`` as a finite float within [lo, hi] (``open_lo``/``open_hi``: bound excluded)."""
    if not _is_number(value) or not math.isfinite(float(value)):
        raise ValueError(f'{name}={value!r} must be a finite number'
                         f'{_range_text(lo, hi, open_lo, open_hi)}')
    v = float(value)
    if v < lo or v > hi or (open_lo and v == lo) or (open_hi and v == hi):
        raise ValueError(f'{name}={value!r} outside the allowed range'
                         f'{_interval(lo, hi, open_lo, open_hi)}')
    return v


def check_int(name: str, value: Any, lo: int | None = None, hi: int | None = None) -> int:
    """``value`` as an int within [lo, hi]; a float with a fractional part is refused."""
    if not _is_number(value) or not math.isfinite(float(value)) or float(value) != int(value):
        raise ValueError(f'{name}={value!r} must be an integer'
                         f'{_range_text(lo, hi, False, False)}')
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ValueError(f'{name}={value!r} outside the allowed range'
                         f'{_interval(lo, hi, False, False)}')
    return v


def check_bool(name: str, value: Any) -> bool:
    """``value`` when it is a bool (not 0/1, not a string)."""
    if not isinstance(value, bool):
        raise ValueError(f'{name}={value!r} must be true or false')
    return value


def check_choice(name: str, value: Any, choices: Iterable[Any]) -> Any:
    """``value`` when it is one of ``choices``."""
    options = tuple(choices)
    if isinstance(value, bool) or value not in options:
        raise ValueError(f'{name}={value!r} not one of {", ".join(map(str, options))}')
    return value


def check_keys(where: str, mapping: Mapping[str, Any], allowed: Iterable[str]) -> None:
    """Refuse a key of ``mapping`` that is not in ``allowed``, naming it and ``where``."""
    known = set(allowed)
    unknown = sorted(str(k) for k in mapping if k not in known)
    if unknown:
        raise ValueError(f'{where}: unknown key(s) {", ".join(unknown)}; allowed: '
                         f'{", ".join(sorted(known))}')


def _fmt(bound: float | None) -> str:
    if bound is None:
        return ''
    return str(bound) if isinstance(bound, int) else f'{bound:g}'


def _interval(lo: float | None, hi: float | None, open_lo: bool, open_hi: bool) -> str:
    left = '(' if open_lo or lo is None or lo == -math.inf else '['
    right = ')' if open_hi or hi is None or hi == math.inf else ']'
    low = '-inf' if lo is None or lo == -math.inf else _fmt(lo)
    high = 'inf' if hi is None or hi == math.inf else _fmt(hi)
    return f' {left}{low}, {high}{right}'


def _range_text(lo: float | None, hi: float | None, open_lo: bool, open_hi: bool) -> str:
    unbounded = (lo is None or lo == -math.inf) and (hi is None or hi == math.inf)
    return '' if unbounded else f' in{_interval(lo, hi, open_lo, open_hi)}'
