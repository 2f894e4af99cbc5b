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
    state, _speed, _rng, _kind = datagen.sample_scene(spec, 7)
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


def test_far_and_empty_frames_carry_censored_labels(tmp_path: Path) -> None:
    """With beyond-range and no-lead fractions, far leads lie in (R, 3R] with kind
    "beyond range", empty frames have headway +inf and kind "no lead" and show no lead,
    and every in-range sample is the one the same seed draws without them."""
    from acc_msgs_py.dataset import LABEL_BEYOND_RANGE, LABEL_IN_RANGE, LABEL_NO_LEAD
    from acc_sim.render import StereoRenderer

    spec = DatasetSpec(count=60, seed=5, beyond_range_fraction=0.3, no_lead_fraction=0.2)
    generate(tmp_path / 'c', spec, workers=1)
    generate(tmp_path / 'plain', DatasetSpec(count=60, seed=5), workers=1)
    ds, plain = load_dataset(tmp_path / 'c'), load_dataset(tmp_path / 'plain')
    kind = ds.label_kind
    counts = np.bincount(kind, minlength=3)
    assert counts[LABEL_BEYOND_RANGE] >= 8 and counts[LABEL_NO_LEAD] >= 5
    far = ds.headway_m[kind == LABEL_BEYOND_RANGE]
    assert np.all((far > 25.0) & (far <= 75.0))
    assert np.all(np.isposinf(ds.headway_m[kind == LABEL_NO_LEAD]))
    inr = kind == LABEL_IN_RANGE
    np.testing.assert_array_equal(ds.headway_m[inr], plain.headway_m[inr])
    np.testing.assert_array_equal(ds.left[inr], plain.left[inr])
    assert ds.range_m == 25.0 and ds.no_lead_threshold_m == 75.0
    i = int(np.flatnonzero(kind == LABEL_NO_LEAD)[0])
    state, _speed, rng, _kind = datagen.sample_scene(spec, i)
    empty, _ = StereoRenderer().render(state._replace(lead_present=False), rng)
    np.testing.assert_array_equal(ds.left[i], empty)


def test_format_1_datasets_still_load(tmp_path: Path) -> None:
    """A dataset written before label kinds existed (four label columns) loads with
    every frame in range."""
    generate(tmp_path / 'd', DatasetSpec(count=6, seed=2), workers=1)
    labels = np.fromfile(tmp_path / 'd' / 'labels.f32', np.float32).reshape(6, 5)
    labels[:, :4].copy().tofile(tmp_path / 'd' / 'labels.f32')
    manifest = json.loads((tmp_path / 'd' / 'manifest.json').read_text())
    manifest['format_version'] = 1
    (tmp_path / 'd' / 'manifest.json').write_text(json.dumps(manifest))
    ds = load_dataset(tmp_path / 'd')
    assert ds.labels.shape == (6, 4) and not ds.label_kind.any()


def test_non_finite_headway_only_on_empty_frames(tmp_path: Path) -> None:
    """An infinite headway on a frame labelled in range is corruption, named."""
    generate(tmp_path / 'd', DatasetSpec(count=4, seed=2), workers=1)
    labels = np.fromfile(tmp_path / 'd' / 'labels.f32', np.float32).reshape(4, 5)
    labels[1, 0] = np.inf
    labels.tofile(tmp_path / 'd' / 'labels.f32')
    with pytest.raises(DatasetError, match='non-finite'):
        load_dataset(tmp_path / 'd')


def test_long_range_rig_dataset(tmp_path: Path) -> None:
    """``--rig long_range`` writes 448 x 224 images and records the rig."""
    from acc_sim.camera import RIGS

    generate(tmp_path / 'lr', DatasetSpec(count=3, seed=4, max_distance_m=100.0),
             rig=RIGS['long_range'], workers=1)
    ds = load_dataset(tmp_path / 'lr')
    assert ds.left.shape == (3, 224, 448, 3)
    assert ds.manifest['settings']['rig']['hfov_deg'] == 60.0


def test_bad_fractions_are_refused() -> None:
    """Fractions outside [0, 1], summing above 1, or with a trajectory are errors."""
    from acc_sim.errors import SimError

    for kwargs in ({'no_lead_fraction': -0.1}, {'beyond_range_fraction': 0.7,
                                                'no_lead_fraction': 0.5},
                   {'trajectory': True, 'no_lead_fraction': 0.1},
                   {'beyond_max_distance_m': 20.0}):
        with pytest.raises(SimError):
            DatasetSpec(count=5, seed=0, **kwargs)  # type: ignore[arg-type]


def test_a_finished_dataset_is_reused_by_later_code(tmp_path: Path) -> None:
    """Rerunning the command of a finished dataset after the code version changed skips
    it (its manifest keeps the version that wrote it); a partial one does not resume
    under other code."""
    generate(tmp_path / 'd', DatasetSpec(count=4, seed=1), workers=1)
    mpath = tmp_path / 'd' / 'manifest.json'
    manifest = json.loads(mpath.read_text())
    manifest['settings']['code_version'] = '0.0.1+gold'
    mpath.write_text(json.dumps(manifest))
    generate(tmp_path / 'd', DatasetSpec(count=4, seed=1), workers=1)
    assert load_dataset(tmp_path / 'd').manifest['settings']['code_version'] == '0.0.1+gold'
    manifest['complete'] = False
    mpath.write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match='other settings'):
        generate(tmp_path / 'd', DatasetSpec(count=4, seed=1), workers=1)
