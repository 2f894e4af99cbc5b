"""Named errors of the application layer."""

from __future__ import annotations


class BringupError(Exception):
    """Base class of every error raised by acc_bringup."""


class RunError(BringupError):
    """A closed-loop run could not start or one of its processes died."""


class BenchError(BringupError):
    """A benchmark could not be measured (e.g. its process died)."""
