"""The code version recorded in manifests and checkpoints."""

from __future__ import annotations

import subprocess
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path


@lru_cache(maxsize=1)
def code_version() -> str:
    """Return ``<package version>+g<commit>`` when in a git checkout, else the version."""
    try:
        base = version('acc_msgs_py')
    except PackageNotFoundError:
        base = '0.0.0'
    try:
        out = subprocess.run(['git', 'rev-parse', '--short=12', 'HEAD'], capture_output=True,
                             text=True, timeout=5, cwd=Path(__file__).resolve().parent,
                             check=False)
    except (OSError, subprocess.SubprocessError):
        return base
    commit = out.stdout.strip()
    return f'{base}+g{commit}' if out.returncode == 0 and commit else base
