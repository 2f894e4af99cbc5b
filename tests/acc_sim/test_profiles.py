"""Every lead speed profile, including the highD reader on a file in that format."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from acc_sim.errors import ProfileError
from acc_sim.profiles import (
    Constant,
    Sine,
    Step,
    build_profile,
    load_csv,
    load_highd,
    synthetic_batch,
    synthetic_trace,
)


def test_constant_step_sine() -> None:
    """Closed-form profiles give their defining values."""
    assert Constant(12.0).speed_at(99.0) == 12.0
    step = Step(15.0, 25.0, 30.0, 2.0)
    assert step.speed_at(10.0) == 15.0
    assert step.speed_at(32.5) == pytest.approx(20.0)
    assert step.speed_at(100.0) == 25.0
    assert Sine(20.0, 5.0, 8.0).speed_at(2.0) == pytest.approx(25.0)


def test_csv_interpolates_and_holds(tmp_path: Path) -> None:
    """A time_s,speed_mps file is linearly interpolated and held at its last value."""
    path = tmp_path / 'p.csv'
    path.write_text('time_s,speed_mps\n0,10\n10,20\n')
    trace = load_csv(path)
    assert trace.speed_at(5.0) == pytest.approx(15.0)
    assert trace.speed_at(50.0) == pytest.approx(20.0)


@pytest.mark.parametrize('text', ['time,speed\n0,1\n', 'time_s,speed_mps\n0,x\n',
                                  'time_s,speed_mps\n1,1\n0,1\n', 'time_s,speed_mps\n0,-1\n',
                                  # NaN or negative times, a speed in the wrong unit
                                  'time_s,speed_mps\nnan,1\n1,1\n',
                                  'time_s,speed_mps\n0,1\nnan,1\n',
                                  'time_s,speed_mps\n-1,1\n0,1\n',
                                  'time_s,speed_mps\n0,1e9\n'])
def test_csv_errors(tmp_path: Path, text: str) -> None:
    """Bad CSV files raise ProfileError."""
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(ProfileError):
        load_csv(path)


def _write_highd(directory: Path) -> None:
    cols = ['frame', 'id', 'x', 'y', 'width', 'height', 'xVelocity', 'yVelocity',
            'xAcceleration', 'yAcceleration', 'frontSightDistance', 'backSightDistance', 'dhw',
            'thw', 'ttc', 'precedingXVelocity', 'precedingId', 'followingId']
    rows = []
    for frame in range(250):
        t = frame / 25.0
        # vehicle 1 varies strongly (std > 4), vehicle 2 cruises, vehicle 3 drives leftwards
        for vid, v in ((1, 20 + 10 * np.sin(t)), (2, 30.0 + 0.1 * np.sin(t)),
                       (3, -(15 + 9 * np.cos(t / 2)))):
            rows.append([frame, vid, 0, 0, 4.5, 1.8, v, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    with (directory / '01_tracks.csv').open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(cols)
        w.writerows(rows)
    (directory / '01_tracksMeta.csv').write_text('id,width,height,initialFrame,finalFrame\n'
                                                 '1,4.5,1.8,0,249\n2,4.5,1.8,0,249\n')
    (directory / '01_recordingMeta.csv').write_text('id,frameRate,locationId\n1,25,2\n')


def test_highd_selects_varying_traces(tmp_path: Path) -> None:
    """|xVelocity| per vehicle at 25 Hz; only traces with std > 4 m/s are kept."""
    _write_highd(tmp_path)
    traces = load_highd(tmp_path)
    assert [t.label for t in traces] == ['highD:01:1', 'highD:01:3']
    assert traces[0].times_s[1] == pytest.approx(1 / 25)
    assert traces[1].speeds_mps.min() > 0   # leftward vehicles use |xVelocity|
    assert traces[0].speed_at(0.0) == pytest.approx(20.0)
    profile = build_profile({'profile': 'highd', 'directory': str(tmp_path), 'index': 1})
    assert profile.speed_at(0.0) == pytest.approx(24.0)


def test_highd_missing_files(tmp_path: Path) -> None:
    """No recordings, or missing columns, raise ProfileError."""
    with pytest.raises(ProfileError, match='no highD'):
        load_highd(tmp_path)
    (tmp_path / '01_tracks.csv').write_text('frame,id\n0,1\n')
    (tmp_path / '01_recordingMeta.csv').write_text('frameRate\n25\n')
    with pytest.raises(ProfileError, match='xVelocity'):
        load_highd(tmp_path)


def test_synthetic_traces_are_naturalistic_and_seeded() -> None:
    """Speeds in [0, 34], accelerations in [-6, 6], same seed same trace."""
    a = synthetic_trace(3)
    b = synthetic_trace(3)
    np.testing.assert_array_equal(a.speeds_mps, b.speeds_mps)
    assert a.speeds_mps.min() >= 0 and a.speeds_mps.max() <= 34
    acc = np.diff(a.speeds_mps) * 25
    assert np.all(np.abs(acc) <= 6 + 1e-6)
    assert 'synthetic' in a.label
    batch = synthetic_batch(5, seed=1)
    assert len(batch) == 5 and all(np.std(t.speeds_mps) > 4 for t in batch)


def test_synthetic_batch_resembles_naturalistic_traffic() -> None:
    """The batch's 56 traces of 30 s (std > 4 m/s): accelerations concentrated within
    +-2 m/s^2 (at least 95 % of samples), braking harder than 3 m/s^2 rare (at most 2 %),
    none beyond +-6 m/s^2; the statistics are those of the samples."""
    from acc_sim.profiles import trace_accels, trace_statistics

    traces = synthetic_batch(56, seed=1, duration_s=30.0)
    stats = trace_statistics(traces)
    acc = np.concatenate([trace_accels(t) for t in traces])
    assert stats.traces == 56 and stats.duration_s == pytest.approx(56 * 30.0)
    assert stats.accel_within_2_share == pytest.approx(float(np.mean(np.abs(acc) <= 2)))
    assert stats.accel_within_2_share >= 0.95
    assert stats.braking_below_3_share <= 0.02
    assert -6.0 <= stats.accel_min_mps2 and stats.accel_max_mps2 <= 6.0
    assert stats.speed_std_mean_mps > 4.0
    with pytest.raises(ProfileError, match='no traces'):
        trace_statistics([])


@pytest.mark.parametrize(('spec', 'match'), [
    ({'profile': 'warp'}, 'profile'), ({'profile': 'constant'}, 'speed_mps'),
    ({'profile': 'constant', 'speed_mps': 1, 'extra': 2}, 'extra'),
])
def test_build_profile_errors(spec: dict[str, object], match: str) -> None:
    """Unknown kinds, missing keys and unknown keys are named."""
    with pytest.raises(ProfileError, match=match):
        build_profile(spec)


def test_wltc_cycle_and_windows() -> None:
    """The WLTC class 3b cycle as shipped by wltp (1800 s, top speed 131.3 km/h), and the
    batch's windows: all with speed std > 4 m/s, reproducible by seed, distinct."""
    from acc_sim.errors import ProfileError
    from acc_sim.profiles import build_profile, wltc_batch, wltc_class3

    cycle = wltc_class3()
    assert cycle.duration_s == 1800.0
    assert float(cycle.speeds_mps.max()) * 3.6 == pytest.approx(131.3)
    a = wltc_batch(20, 4, duration_s=30.0)
    assert [t.label for t in a] == [t.label for t in wltc_batch(20, 4, duration_s=30.0)]
    assert len({t.label for t in a}) == 20
    assert all(float(np.std(t.speeds_mps)) > 4.0 and t.duration_s == 30.0 for t in a)
    window = build_profile({'profile': 'wltc', 'start_s': 1500.0, 'duration_s': 60.0})
    assert window.speed_at(10.0) == pytest.approx(cycle.speed_at(1510.0))
    with pytest.raises(ProfileError, match='outside'):
        build_profile({'profile': 'wltc', 'start_s': 1790.0, 'duration_s': 60.0})
    with pytest.raises(ProfileError, match='asked for'):
        wltc_batch(5000, 0, duration_s=30.0)
