"""Provenance of a run: package versions, git commit, host."""

from __future__ import annotations

import functools
import platform
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

PACKAGES = ('flap_optimizer', 'flap_sim', 'pymoo', 'numpy', 'numba', 'scipy', 'rosbags',
            'PyYAML')


@functools.lru_cache(maxsize=1)
def provenance() -> dict[str, Any]:
    """Package versions, the source tree's git commit (and whether it was dirty), the host."""
    versions: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = None
    here = Path(__file__).resolve().parent
    commit: str | None = None
    dirty: bool | None = None
    try:
        commit = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=here, capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        status = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                                cwd=here, capture_output=True, text=True, timeout=5).stdout
        dirty = bool(status.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return {'package_versions': versions, 'git_commit': commit, 'git_dirty': dirty,
            'python': sys.version.split()[0], 'host': platform.node()}
