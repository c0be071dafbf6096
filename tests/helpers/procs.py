"""Process lookups the cross-process tests share (imported as ``helpers.procs``)."""

from __future__ import annotations

from pathlib import Path


def processes_with(text: str) -> list[int]:
    """PIDs whose command line holds ``text`` (e.g. the managed sims of a killed optimizer)."""
    pids = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
            except OSError:
                continue
            if text in cmdline:
                pids.append(int(entry.name))
    return pids
