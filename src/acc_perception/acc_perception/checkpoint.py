"""Ensemble checkpoints: safetensors weights plus a JSON manifest (never pickle).

A checkpoint is a directory holding ``weights.safetensors`` and ``manifest.json``. The
manifest records the preset, member architectures, input size, normalisation, the
training dataset's manifest, the seed, the code version, evaluation metrics, and the
SHA-256, tensor names and shapes of the weights. Loading recomputes the hash, rebuilds
the ensemble from the manifest and loads the tensors strictly, so a corrupted, swapped
or mismatched file is refused with :class:`CheckpointError`. safetensors files hold only
tensors, so loading an untrusted checkpoint cannot run code.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from acc_perception.errors import CheckpointError
from acc_perception.model import IMAGENET_MEAN, IMAGENET_STD, Ensemble, ImageSize
from acc_perception.shipped import DEFAULT_CHECKPOINT as DEFAULT_CHECKPOINT
from acc_perception.shipped import DEFAULT_CHECKPOINT_NAME as DEFAULT_CHECKPOINT_NAME
from acc_perception.shipped import MODELS_DIR as MODELS_DIR
from acc_perception.shipped import SHIPPED_CHECKPOINTS as SHIPPED_CHECKPOINTS
from acc_perception.shipped import checkpoint_help as checkpoint_help
from acc_perception.shipped import resolve_checkpoint as resolve_checkpoint

FORMAT = 'acc-ensemble/1'
WEIGHTS = 'weights.safetensors'
MANIFEST = 'manifest.json'
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open('rb') as f:
        for block in iter(lambda: f.read(1 << 20), b''):
            h.update(block)
    return h.hexdigest()


def save_checkpoint(ensemble: Ensemble, path: Path | str, *, info: dict[str, Any],
                    dtype: torch.dtype = torch.float32) -> Path:
    """Write ``ensemble`` to the checkpoint directory ``path``.

    Args:
        ensemble: the model.
        path: directory (created).
        info: extra manifest fields (preset, dataset manifest, seed, metrics, ...).
        dtype: storage dtype of floating tensors (float16 halves the file; loading
            always returns float32).
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    state = {k: (v.to(dtype) if v.is_floating_point() else v).contiguous().clone()
             for k, v in ensemble.state_dict().items()}
    save_file(state, str(path / WEIGHTS))
    manifest = {
        'format': FORMAT, 'archs': list(ensemble.archs), 'image_size': (
            ensemble.image_size if isinstance(ensemble.image_size, int)
            else list(ensemble.image_size)),
        'normalisation': {'mean': list(IMAGENET_MEAN), 'std': list(IMAGENET_STD)},
        'storage_dtype': str(dtype).replace('torch.', ''),
        'tensors': {k: list(v.shape) for k, v in state.items()},
        'sha256': _sha256(path / WEIGHTS), **info,
    }
    (path / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True))
    return path


def read_manifest(path: Path | str) -> dict[str, Any]:
    """Read and check a checkpoint's manifest.

    Raises:
        CheckpointError: if it is missing, unreadable or of another format.
    """
    mpath = Path(path) / MANIFEST
    try:
        manifest = json.loads(mpath.read_text())
    except FileNotFoundError as exc:
        raise CheckpointError(f'{path}: no {MANIFEST} (not a checkpoint directory)') from exc
    except (OSError, ValueError) as exc:
        raise CheckpointError(f'{mpath}: unreadable manifest ({exc})') from exc
    if not isinstance(manifest, dict) or manifest.get('format') != FORMAT:
        raise CheckpointError(f'{mpath}: format is not {FORMAT}')
    for key in ('archs', 'image_size', 'sha256', 'tensors'):
        if key not in manifest:
            raise CheckpointError(f'{mpath}: manifest lacks {key!r}')
    size = manifest['image_size']
    parse_image_size(size, mpath)
    # the weights do not record the input size they were trained at, but the training
    # configuration does: an edited image_size runs, and misreads every distance
    trained = manifest.get('train_config', {}).get('image_size') \
        if isinstance(manifest.get('train_config'), dict) else None
    if trained is not None and trained != size:
        raise CheckpointError(f'{mpath}: image_size {size} px differs from the '
                              f'{trained} px the ensemble was trained at '
                              '(train_config.image_size): an edited manifest')
    return manifest


def parse_image_size(size: Any, where: Path) -> ImageSize:
    """A manifest's ``image_size``: S (square) or [height, width], each an integer in
    [16, 1024] px.

    Raises:
        CheckpointError: for anything else.
    """
    def ok(v: Any) -> bool:
        return not isinstance(v, bool) and isinstance(v, int) and 16 <= v <= 1024
    if ok(size):
        return int(size)
    if isinstance(size, list) and len(size) == 2 and all(ok(v) for v in size):
        return int(size[0]), int(size[1])
    raise CheckpointError(f'{where}: image_size must be an integer in [16, 1024] px or '
                          f'[height, width] of two such integers, got {size!r}')


def load_checkpoint(path: Path | str | None = None, *, map_location: str = 'cpu'
                    ) -> tuple[Ensemble, dict[str, Any]]:
    """Load a checkpoint (default: the shipped compact ensemble).

    Raises:
        CheckpointError: if the manifest is bad, the weights' hash differs, or the
            tensors do not match the architectures the manifest names.
    """
    path = resolve_checkpoint(path)
    manifest = read_manifest(path)
    wpath = path / WEIGHTS
    if not wpath.exists():
        raise CheckpointError(f'{path}: missing {WEIGHTS}')
    digest = _sha256(wpath)
    if digest != manifest['sha256']:
        raise CheckpointError(f'{wpath}: SHA-256 {digest[:12]}... does not match the '
                              f'manifest ({str(manifest["sha256"])[:12]}...): corrupted or '
                              'replaced')
    try:
        state = load_file(str(wpath), device=map_location)
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f'{wpath}: unreadable safetensors file ({exc})') from exc
    shapes = {k: list(v.shape) for k, v in state.items()}
    if shapes != manifest['tensors']:
        raise CheckpointError(f'{wpath}: tensors differ from the manifest')
    try:
        ensemble = Ensemble(manifest['archs'], parse_image_size(manifest['image_size'], path))
        ensemble.load_state_dict({k: v.float() if v.is_floating_point() else v
                                  for k, v in state.items()}, strict=True)
    except (RuntimeError, ValueError) as exc:
        raise CheckpointError(f'{path}: weights do not fit architectures '
                              f'{manifest["archs"]}: {exc}') from exc
    return ensemble.eval(), manifest
