"""On-disk format of (d_k, I_left, I_right) triplets shared by the generator and training.

A dataset directory holds:

* ``left.u8`` and ``right.u8``: raw uint8 arrays of shape (capacity, H, W, 3), memory
  mapped, written in place;
* ``labels.f32``: float32 array (capacity, 5) = headway d [m], ego speed [m/s],
  lateral offset [m], frame time [s], label kind (:data:`LABEL_IN_RANGE`,
  :data:`LABEL_BEYOND_RANGE` or :data:`LABEL_NO_LEAD`). A beyond-range frame keeps its
  true headway in column 0 (for evaluation; training sees only "d > R"), a no-lead
  frame has headway +inf. Format 1 datasets (four columns, every frame in range) still
  load;
* ``progress.json``: how many samples are complete (updated after every block, so an
  interrupted generation resumes where it stopped);
* ``manifest.json``: format version, count, image size, every generator setting, the
  seed and the code version. Written first with ``"complete": false`` and finalised
  at the end.

Loading checks the manifest, the files' sizes against count x shape x dtype, and the
completion flag, and raises :class:`~acc_msgs_py.errors.DatasetError` naming the problem.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from acc_msgs_py.errors import DatasetError

FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
LABEL_COLUMNS = ('headway_m', 'ego_speed_mps', 'lateral_offset_m', 'time_s', 'label_kind')
_V1_COLUMNS = 4

LABEL_IN_RANGE = 0
"""The lead lies inside the camera's trained range [min, R]: an exact headway label."""
LABEL_BEYOND_RANGE = 1
"""The lead lies beyond R: a right-censored label "d > R"."""
LABEL_NO_LEAD = 2
"""No lead in the frame: right-censored at the dataset's farthest lead distance."""
LABEL_KINDS = {LABEL_IN_RANGE: 'in_range', LABEL_BEYOND_RANGE: 'beyond_range',
               LABEL_NO_LEAD: 'no_lead'}


@dataclass(frozen=True)
class Dataset:
    """A loaded dataset: memory-mapped images and labels."""

    path: Path
    manifest: dict[str, Any]
    left: npt.NDArray[np.uint8]
    right: npt.NDArray[np.uint8]
    labels: npt.NDArray[np.float32]

    def __len__(self) -> int:
        """Return the number of samples."""
        return int(self.labels.shape[0])

    @property
    def headway_m(self) -> npt.NDArray[np.float32]:
        """True headways d_k [m] (+inf where there is no lead)."""
        return self.labels[:, 0]

    @property
    def label_kind(self) -> npt.NDArray[np.int64]:
        """Per-sample label kind (:data:`LABEL_KINDS`)."""
        if self.labels.shape[1] == _V1_COLUMNS:
            return np.zeros(len(self), np.int64)
        return self.labels[:, 4].astype(np.int64)

    @property
    def range_m(self) -> float:
        """R: the upper end of the exact labels; farther leads are labelled "d > R"."""
        return float(self.manifest['settings']['max_distance_m'])

    @property
    def no_lead_threshold_m(self) -> float:
        """The distance an empty frame's label says the lead is beyond [m]: the farthest
        lead the dataset can hold (3 R unless set)."""
        settings = self.manifest['settings']
        return float(settings.get('beyond_max_distance_m') or 3.0 * self.range_m)


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True))
    os.replace(tmp, path)


def _comparable(manifest: dict[str, Any], *, code: bool = True) -> dict[str, Any]:
    """The manifest fields two generations must share to be the same dataset (without
    the completion flag, and without the code version when ``code`` is False)."""
    out = {k: v for k, v in manifest.items() if k != 'complete'}
    if not code:
        out['settings'] = {k: v for k, v in out.get('settings', {}).items()
                           if k != 'code_version'}
    return out


class DatasetWriter:
    """Create or resume a dataset of ``capacity`` samples of size (height, width)."""

    def __init__(self, path: Path | str, *, capacity: int, height: int, width: int,
                 settings: dict[str, Any]) -> None:
        """Open ``path``; resume if it holds an unfinished dataset with the same settings.

        Raises:
            DatasetError: if ``path`` holds a dataset with other settings.
        """
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.capacity, self.height, self.width = capacity, height, width
        manifest = {'format_version': FORMAT_VERSION, 'count': capacity, 'height': height,
                    'width': width, 'label_columns': list(LABEL_COLUMNS),
                    'settings': settings, 'complete': False}
        mpath = self.path / 'manifest.json'
        if mpath.exists():
            old = json.loads(mpath.read_text())
            if _comparable(old) != _comparable(manifest) and not (
                    old.get('complete') and _comparable(old, code=False)
                    == _comparable(manifest, code=False)):
                # a finished dataset is reused by later code versions as it is (its
                # manifest keeps the version that wrote it); a partial one resumes only
                # with the code that started it
                raise DatasetError(
                    f'{self.path} holds a dataset generated with other settings; '
                    'choose another directory or delete it')
            if old.get('complete'):
                manifest = old
            self.done = int(json.loads((self.path / 'progress.json').read_text())['done'])
            mode: Literal['r+', 'w+'] = 'r+'
        else:
            _write_json(mpath, manifest)
            self.done = 0
            mode = 'w+'
        self.manifest = manifest
        shape = (capacity, height, width, 3)
        self.left = np.memmap(self.path / 'left.u8', np.uint8, mode, shape=shape)
        self.right = np.memmap(self.path / 'right.u8', np.uint8, mode, shape=shape)
        self.labels = np.memmap(self.path / 'labels.f32', np.float32, mode,
                                shape=(capacity, len(LABEL_COLUMNS)))
        if mode == 'w+':
            _write_json(self.path / 'progress.json', {'done': 0})

    def commit(self, done: int) -> None:
        """Flush and record that the first ``done`` samples are complete."""
        self.left.flush()
        self.right.flush()
        self.labels.flush()
        self.done = done
        _write_json(self.path / 'progress.json', {'done': done})

    def finish(self) -> None:
        """Mark the dataset complete."""
        self.commit(self.capacity)
        self.manifest['complete'] = True
        _write_json(self.path / 'manifest.json', self.manifest)


def _check_labels(path: Path, labels: npt.NDArray[np.float32]) -> None:
    """Raise :class:`DatasetError` unless every label is finite and of a known kind, the
    headway alone being +inf on no-lead frames."""
    if labels.shape[1] == _V1_COLUMNS:
        kinds = np.zeros(len(labels))
    else:
        kinds = np.asarray(labels[:, 4], np.float64)
        if not np.all(np.isin(kinds, list(LABEL_KINDS))):
            raise DatasetError(f'{path}: unknown label kinds (corrupted)')
    finite = np.isfinite(labels)
    no_lead = kinds == LABEL_NO_LEAD
    if not (np.all(finite[:, 1:]) and np.all(finite[~no_lead, 0])
            and np.all(np.isposinf(labels[no_lead, 0]))):
        raise DatasetError(f'{path}: labels contain non-finite values (corrupted)')


def load_dataset(path: Path | str) -> Dataset:
    """Open a dataset read-only after checking it is complete and consistent.

    Raises:
        DatasetError: if the manifest is missing or unreadable, the dataset is partial,
            or a file's size does not match the manifest.
    """
    path = Path(path)
    mpath = path / 'manifest.json'
    if not mpath.exists():
        raise DatasetError(f'{path}: no manifest.json (not a dataset directory)')
    try:
        manifest = json.loads(mpath.read_text())
        count = int(manifest['count'])
        height, width = int(manifest['height']), int(manifest['width'])
    except (ValueError, KeyError, TypeError) as exc:
        raise DatasetError(f'{mpath}: unreadable manifest ({exc})') from exc
    version = manifest.get('format_version')
    if version not in READABLE_VERSIONS:
        raise DatasetError(f'{path}: format version {version} is not one of '
                           f'{READABLE_VERSIONS}')
    columns = _V1_COLUMNS if version == 1 else len(LABEL_COLUMNS)
    if not manifest.get('complete'):
        done = json.loads((path / 'progress.json').read_text()).get('done', 0) \
            if (path / 'progress.json').exists() else 0
        raise DatasetError(f'{path}: partial dataset ({done} of {count} samples); '
                           'rerun the same `acc dataset` command to resume it')
    expect = {'left.u8': count * height * width * 3, 'right.u8': count * height * width * 3,
              'labels.f32': count * columns * 4}
    for name, size in expect.items():
        fpath = path / name
        if not fpath.exists():
            raise DatasetError(f'{path}: missing {name}')
        if fpath.stat().st_size != size:
            raise DatasetError(f'{path}: {name} has {fpath.stat().st_size} bytes, '
                               f'the manifest implies {size} (corrupted or truncated)')
    shape = (count, height, width, 3)
    labels = np.memmap(path / 'labels.f32', np.float32, 'r', shape=(count, columns))
    _check_labels(path, labels)
    return Dataset(path, manifest,
                   np.memmap(path / 'left.u8', np.uint8, 'r', shape=shape),
                   np.memmap(path / 'right.u8', np.uint8, 'r', shape=shape), labels)
