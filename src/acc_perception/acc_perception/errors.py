"""Named errors of the perception package."""

from __future__ import annotations


class PerceptionError(Exception):
    """Base class of every error raised by acc_perception."""


class ModelConfigError(PerceptionError):
    """An unknown architecture or preset, or an inconsistent model configuration."""


class CheckpointError(PerceptionError):
    """A checkpoint is missing, corrupted, or does not match its manifest."""


class TrainingError(PerceptionError):
    """Training cannot start or resume (bad data, mismatched resume state)."""


class MemberCollapsedError(TrainingError):
    """An ensemble member collapsed in every initialisation it was given."""
