"""The shipped model names: importable without torch (the command line's help names
them), and the help text lists every name and the default."""

from __future__ import annotations

import subprocess
import sys

from acc_perception.shipped import DEFAULT_CHECKPOINT_NAME, SHIPPED_CHECKPOINTS, checkpoint_help


def test_names_without_torch() -> None:
    code = ('import sys, acc_perception.shipped as s; '
            'assert "torch" not in sys.modules, "torch imported"; '
            'print(len(s.SHIPPED_CHECKPOINTS))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(len(SHIPPED_CHECKPOINTS))


def test_help_names_every_model() -> None:
    text = checkpoint_help()
    assert all(name in text for name in SHIPPED_CHECKPOINTS)
    assert text.endswith(f'(default: {DEFAULT_CHECKPOINT_NAME})')
    assert checkpoint_help('x').endswith('(default: x)')
