"""The shipped models by name, without importing torch (the command line's help and
the nodes' parameter descriptions name them; :mod:`acc_perception.checkpoint` loads
them)."""

from __future__ import annotations

from pathlib import Path

from acc_perception.errors import CheckpointError

MODELS_DIR = Path(__file__).resolve().parent / 'models'
SHIPPED_CHECKPOINTS: dict[str, Path] = {
    # the previous default: the default rig's ensemble trained with censored far and
    # empty frames, calibrated per distance (docs/perception_range.md)
    'compact_censored': MODELS_DIR / 'compact_censored',
    # the default: the same ensemble, labels and calibration trained on twice the
    # pairs for 10 epochs, more accurate in range (README, "compact_censored_v2")
    'compact_censored_v2': MODELS_DIR / 'compact_censored_v2',
    # the default rig's ensemble on the paper's labels only (1-25 m), one global
    # variance scale: the paper's training, confidently wrong beyond 25 m
    'compact': MODELS_DIR / 'compact',
    # the long-range rig's ensemble (acc_sim.camera.RIGS['long_range'])
    'long_range': MODELS_DIR / 'long_range',
}
"""The shipped models by name: every ``--checkpoint`` option and ``checkpoint`` node
parameter takes one of these names or a checkpoint directory."""
DEFAULT_CHECKPOINT_NAME = 'compact_censored_v2'
DEFAULT_CHECKPOINT = SHIPPED_CHECKPOINTS[DEFAULT_CHECKPOINT_NAME]


def checkpoint_help(default: str = DEFAULT_CHECKPOINT_NAME) -> str:
    """The help text of every ``--checkpoint`` option (``default`` says what an
    omitted one means)."""
    return (f'shipped model ({", ".join(SHIPPED_CHECKPOINTS)}) or checkpoint folder '
            f'(default: {default})')


def resolve_checkpoint(name_or_path: str | Path | None) -> Path:
    """The checkpoint directory a ``--checkpoint`` value names: a shipped model's name
    (:data:`SHIPPED_CHECKPOINTS`), a path, or None/'' for the default.

    A path that does not exist is returned as it is (loading then says what is
    missing); a bare word that is neither a shipped name nor an existing path is an
    error that lists the names.

    Raises:
        CheckpointError: for an unknown bare name.
    """
    if name_or_path is None or str(name_or_path) == '':
        return DEFAULT_CHECKPOINT
    text = str(name_or_path)
    if text in SHIPPED_CHECKPOINTS:
        return SHIPPED_CHECKPOINTS[text]
    path = Path(text)
    if not path.exists() and '/' not in text and not text.startswith('.'):
        raise CheckpointError(f'unknown checkpoint {text!r}: neither a shipped model '
                              f'({", ".join(SHIPPED_CHECKPOINTS)}) nor an existing directory')
    return path


