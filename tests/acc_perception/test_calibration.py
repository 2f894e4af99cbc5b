"""The distance-dependent variance calibration, on synthetic predictions whose
miscalibration is known per distance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acc_perception.calibration import (
    VarianceCalibration,
    calibration_edges,
    distance_bins,
    fit_per_distance,
)
from acc_perception.errors import CheckpointError


def true_factor(d: np.ndarray) -> np.ndarray:
    """How many times too small the members' variance is at distance d (smooth in d:
    2x too wide near, 3x too narrow at 20 m, 6x too narrow far)."""
    return np.interp(d, [1, 10, 20, 25, 40, 75], [0.5, 1.0, 3.0, 4.0, 6.0, 6.0])


def synthetic(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Four members predicting truth + shared error of std sigma(d), each claiming a
    variance sigma(d)^2 / true_factor(d); empty frames (+inf truth) mixed in."""
    rng = np.random.default_rng(seed)
    truth = rng.uniform(1, 75, n)
    sigma = 0.03 * truth + 0.2
    means = truth + sigma * rng.standard_normal(n) + 0.01 * rng.standard_normal((4, n))
    variances = np.repeat((sigma ** 2 / true_factor(truth))[None], 4, 0)
    truth[rng.uniform(size=n) < 0.1] = np.inf
    return truth, means, variances


def test_bins_follow_the_range() -> None:
    """5 m bins for the default camera, 10 m for a 100 m one; calibration edges add
    the beyond-range bins."""
    assert distance_bins(1, 25) == ((1, 5), (5, 10), (10, 15), (15, 20), (20, 25))
    assert distance_bins(1, 100)[:2] == ((1, 10), (10, 20)) and len(distance_bins(1, 100)) == 10
    assert calibration_edges(1, 25) == (-math.inf, 5, 10, 15, 20, 25, 37.5, 50, 75, math.inf)


def test_fit_recovers_the_known_factor_per_bin_and_fixes_coverage() -> None:
    """Fitted on one synthetic set, s(p) is the true factor within 20 % in every bin,
    and on a second set the calibrated 1 sigma coverage lies in [0.60, 0.76] in every
    5 m bin (uncalibrated, it is far outside at both ends)."""
    truth, means, variances = synthetic(40000, 1)
    cal, rows = fit_per_distance(truth, means, variances, calibration_edges(1, 25))
    assert len(rows) == 9
    for r in rows[1:-1]:      # the open end bins mix distances; their scale is checked below
        assert r['raw_scale'] == pytest.approx(float(true_factor(np.array([r['node_m']]))[0]),
                                               rel=0.2), r
    truth2, means2, variances2 = synthetic(40000, 2)
    p = means2.mean(0)
    known = np.isfinite(truth2)
    for lo, hi in distance_bins(1, 25):
        sel = known & (truth2 >= lo) & (truth2 < hi)
        raw = np.abs(truth2[sel] - p[sel]) <= np.sqrt(variances2[0, sel])
        fixed = np.abs(truth2[sel] - p[sel]) <= np.sqrt(variances2[0, sel] * cal.scale(p[sel]))
        assert 0.60 <= fixed.mean() <= 0.76, (lo, hi, fixed.mean())
        if lo in (1, 20):
            assert not 0.60 <= raw.mean() <= 0.76


def test_scale_interpolates_and_holds_flat() -> None:
    """Log-linear between nodes, the end values outside."""
    cal = VarianceCalibration((10.0, 20.0), (1.0, 4.0))
    assert cal.scale([0.0, 10.0, 15.0, 20.0, 90.0]) == pytest.approx([1, 1, 2, 4, 4])


def test_manifest_round_trip_and_legacy_entry() -> None:
    """The stored form loads back; a manifest with only the former global
    variance_scale is that constant; no entry is scale 1; a bad entry is named."""
    cal = VarianceCalibration((3.0, 12.0, 40.0), (0.5, 1.5, 9.0))
    assert VarianceCalibration.from_manifest(cal.to_manifest()) == cal
    assert VarianceCalibration.from_manifest({'variance_scale': 0.19}).scale([5, 50]) == \
        pytest.approx([0.19, 0.19])
    assert VarianceCalibration.from_manifest(None).scale([7.0]) == pytest.approx([1.0])
    for bad in ({'nodes_m': [2, 1], 'scales': [1, 1]}, {'nodes_m': [1], 'scales': [-1]},
                {'nodes_m': [1, 2], 'scales': [1]}, {'scales': [1]}, [1, 2]):
        with pytest.raises(CheckpointError):
            VarianceCalibration.from_manifest(bad)  # type: ignore[arg-type]


def test_epistemic_scale_narrows_members_that_disagree_more_than_they_err() -> None:
    """Members spread 1 m around a mean that errs by 0.3 m: no aleatoric scale can
    narrow that, the pair fit finds e near (0.3 / 1)^2, and the calibrated coverage is
    Gaussian again; apply() keeps the mixture mean and gives s alea + e epi."""
    from acc_perception.model import mixture

    rng = np.random.default_rng(4)
    n = 20000
    truth = rng.uniform(1, 25, n)
    p = truth + 0.3 * rng.standard_normal(n)
    offsets = np.array([-1.0, -0.5, 0.5, 1.0]) / np.sqrt(0.625)   # population std 1 m
    means = p[None, :] + offsets[:, None]
    variances = np.full((4, n), 0.01)
    cal, rows = fit_per_distance(truth, means, variances, calibration_edges(1, 25))
    for r in rows:
        if r['hi_m'] <= 25:      # above, the few samples are those that err upwards
            assert r['raw_epistemic_scale'] == pytest.approx(0.09, rel=0.25), r
    m2, v2 = cal.apply(means, variances)
    np.testing.assert_allclose(m2.mean(0), p, atol=1e-9)
    import torch
    mix = mixture(torch.from_numpy(m2), torch.from_numpy(v2))
    s, e = cal.scale(p), cal.epistemic_scale(p)
    np.testing.assert_allclose(mix.var_m2.numpy(), s * 0.01 + e * 1.0, rtol=1e-6)
    inside = np.abs(truth - p) <= np.sqrt(mix.var_m2.numpy())
    assert 0.64 <= inside.mean() <= 0.72


def test_no_smoothing_or_interpolation_across_the_range() -> None:
    """With the range given, the last in-range bin keeps its own scale up to R and the
    first beyond-range bin's applies just past it."""
    truth, means, variances = synthetic(40000, 3)
    cal, rows = fit_per_distance(truth, means, variances, calibration_edges(1, 25),
                                 range_m=25.0)
    inside = [r for r in rows if r['hi_m'] <= 25]
    beyond = [r for r in rows if r['hi_m'] > 25]
    assert cal.scale([24.99])[0] == pytest.approx(inside[-1]['scale'])
    assert cal.scale([25.01])[0] == pytest.approx(beyond[0]['scale'])
    assert inside[-1]['scale'] == pytest.approx(
        math.exp((0.2 * math.log(inside[-2]['raw_scale'])
                  + 0.6 * math.log(inside[-1]['raw_scale'])) / 0.8))
