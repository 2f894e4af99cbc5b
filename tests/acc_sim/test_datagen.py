"""Dataset write, read, resume and corruption."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from acc_msgs_py.dataset import load_dataset
from acc_msgs_py.errors import DatasetError
from acc_sim import datagen
from acc_sim.datagen import DatasetSpec, generate


def test_write_and_read(tmp_path: Path) -> None:
    """A generated dataset loads with the right counts, shapes, dtypes and labels."""
    spec = DatasetSpec(count=40, seed=3)
    generate(tmp_path / 'd', spec, workers=1)
    ds = load_dataset(tmp_path / 'd')
    assert len(ds) == 40 and ds.left.shape == (40, 224, 224, 3) and ds.left.dtype == np.uint8
    assert np.all((ds.headway_m >= 1.0) & (ds.headway_m <= 25.0))
    assert ds.manifest['settings']['seed'] == 3 and 'code_version' in ds.manifest['settings']
    state, _speed, _rng = datagen.sample_scene(spec, 7)
    assert ds.headway_m[7] == pytest.approx(state.headway_m)


def test_resume_gives_the_same_dataset(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An interrupted generation resumes and ends identical to an uninterrupted one."""
    monkeypatch.setattr(datagen, 'BLOCK', 8)
    spec = DatasetSpec(count=30, seed=9)
    generate(tmp_path / 'full', spec, workers=1)

    calls = {'n': 0}

    def interrupt(_n: int, _total: int) -> None:
        calls['n'] += 1
        if calls['n'] == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate(tmp_path / 'part', spec, workers=1, progress=interrupt)
    with pytest.raises(DatasetError, match='partial'):
        load_dataset(tmp_path / 'part')
    done = json.loads((tmp_path / 'part' / 'progress.json').read_text())['done']
    assert 0 < done < 30
    generate(tmp_path / 'part', spec, workers=1)
    a, b = load_dataset(tmp_path / 'full'), load_dataset(tmp_path / 'part')
    np.testing.assert_array_equal(a.left, b.left)
    np.testing.assert_array_equal(a.labels, b.labels)


def test_corruption_is_reported(tmp_path: Path) -> None:
    """A truncated image file or a broken manifest raises DatasetError."""
    generate(tmp_path / 'd', DatasetSpec(count=4, seed=1), workers=1)
    with (tmp_path / 'd' / 'right.u8').open('r+b') as f:
        f.truncate(100)
    with pytest.raises(DatasetError, match='right.u8'):
        load_dataset(tmp_path / 'd')
    (tmp_path / 'd' / 'manifest.json').write_text('{')
    with pytest.raises(DatasetError, match='manifest'):
        load_dataset(tmp_path / 'd')
    with pytest.raises(DatasetError, match='not a dataset'):
        load_dataset(tmp_path / 'nothing')


def test_other_settings_refused(tmp_path: Path) -> None:
    """Resuming into a directory made with other settings is refused."""
    generate(tmp_path / 'd', DatasetSpec(count=4, seed=1), workers=1)
    with pytest.raises(DatasetError, match='other settings'):
        generate(tmp_path / 'd', DatasetSpec(count=4, seed=2), workers=1)


def test_trajectory_mode_sweeps_the_range(tmp_path: Path) -> None:
    """--trajectory gives a smooth 10 Hz sweep from min to max distance."""
    generate(tmp_path / 't', DatasetSpec(count=101, seed=0, trajectory=True), workers=1)
    d = load_dataset(tmp_path / 't').headway_m
    assert d[0] == pytest.approx(1.0) and d[100] == pytest.approx(25.0)
    assert np.all(np.abs(np.diff(d)) < 0.5)
