"""Evaluation metrics on synthetic predictions with known coverage, and the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from acc_perception.evaluate import binned, censored_rows, gaussian_metrics


def test_calibrated_predictions_have_gaussian_coverage() -> None:
    """Truth drawn from the predicted Gaussians covers 68/95/99.7 %."""
    rng = np.random.default_rng(0)
    mean = rng.uniform(1, 25, 200_000)
    var = rng.uniform(0.1, 2.0, mean.size)
    truth = rng.normal(mean, np.sqrt(var))
    m = gaussian_metrics(truth, mean, var)
    assert m['coverage_1sigma'] == pytest.approx(0.6827, abs=0.005)
    assert m['coverage_2sigma'] == pytest.approx(0.9545, abs=0.003)
    assert m['coverage_3sigma'] == pytest.approx(0.9973, abs=0.002)
    expected_nll = float(np.mean(0.5 * np.log(2 * math.pi * var))) + 0.5
    assert m['nll'] == pytest.approx(expected_nll, abs=0.01)


def test_overconfident_predictions_under_cover() -> None:
    """Variances 4x too small halve sigma: 1-sigma coverage drops to ~38 %."""
    rng = np.random.default_rng(1)
    truth = rng.normal(10.0, 1.0, 100_000)
    m = gaussian_metrics(truth, np.full(truth.size, 10.0), np.full(truth.size, 0.25))
    assert m['coverage_1sigma'] == pytest.approx(0.383, abs=0.01)
    assert m['rmse_m'] == pytest.approx(1.0, abs=0.01)


def test_bins() -> None:
    """Samples land in their distance bins."""
    truth = np.array([2.0, 7.0, 12.0, 17.0, 22.0, 25.0])
    out = binned(truth, truth + 0.5, np.ones(6))
    assert out['1-5m']['count'] == 1 and out['20-25m']['count'] == 2
    assert out['overall']['mae_m'] == pytest.approx(0.5)


def test_evaluate_cli(tiny_checkpoint: Path, tiny_dataset: Path, tmp_path: Path) -> None:
    """acc evaluate writes metrics, predictions and the plot."""
    cmd = [sys.executable, '-m', 'acc_bringup.cli', 'evaluate', '--checkpoint',
           str(tiny_checkpoint), '--data', str(tiny_dataset), '--json', str(tmp_path / 'm.json'),
           '--predictions', str(tmp_path / 'p.csv'), '--plot', str(tmp_path / 'p.png'),
           '--ood-data', str(tiny_dataset)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((tmp_path / 'm.json').read_text())
    assert set(metrics['members']) == {'resnet_compact', 'googlenet_compact', 'alexnet_compact',
                                       'mobilenet_v2_compact', 'efficientnet_compact',
                                       'vgg_compact'}
    assert metrics['ood_sigma_ratio'] == pytest.approx(1.0)
    rows = (tmp_path / 'p.csv').read_text().splitlines()
    assert len(rows) == 49
    assert rows[0].startswith('d_true_m,label,mean_m,var_m2,resnet_compact_mean_m')
    assert rows[1].split(',')[1] == 'in_range'
    assert (tmp_path / 'p.png').stat().st_size > 10_000


def test_variance_scale_fit_recovers_a_known_factor() -> None:
    """Members whose variances are 4x too large get s = 1/4 back."""
    from acc_perception.calibration import fit_variance_scale

    rng = np.random.default_rng(3)
    n = 50_000
    centre = rng.uniform(1, 25, n)
    means = np.stack([centre, centre])          # no disagreement: all aleatoric
    truth = rng.normal(centre, 0.5)
    variances = np.full((2, n), 4 * 0.25)
    assert fit_variance_scale(truth, means, variances) == pytest.approx(0.25, rel=0.03)


def test_censored_rows_by_hand() -> None:
    """Far-lead and no-lead rows: the share with P(d > 25) >= 0.9, what they read as,
    their sigma against the last in-range bin, and for far leads the k-sigma coverage
    of their true distance; in-range frames do not enter them."""
    truth = np.array([10.0, 30.0, 60.0, 40.0, np.inf, np.inf])
    mean = np.array([10.0, 40.0, 45.0, 26.0, 90.0, 50.0])
    var = np.array([0.25, 100.0, 100.0, 1.0, 400.0, 100.0])
    kind = np.array([0, 1, 1, 1, 2, 2])
    rows = censored_rows(truth, mean, var, kind, 25.0, 75.0, last_bin_sigma_m=2.0)
    far, empty = rows['beyond_range'], rows['no_lead']
    assert far['count'] == 3 and empty['count'] == 2
    # P(d > 25): 40 +- 10 -> 0.933, 45 +- 10 -> 0.977, 26 +- 1 -> 0.841
    assert far['share_p_beyond_ge_0.9'] == pytest.approx(2 / 3)
    assert far['coverage_1sigma'] == pytest.approx(1 / 3)       # |30-40|/10 = 1 only
    assert far['coverage_2sigma'] == pytest.approx(2 / 3)       # |60-45|/10 = 1.5 too
    assert far['coverage_3sigma'] == pytest.approx(2 / 3)       # |40-26|/1 = 14: never
    assert far['mean_sigma_m'] == pytest.approx(7.0)
    assert far['sigma_ratio_to_last_bin'] == pytest.approx(3.5)
    # P(d > 25) of 0.84 is below the 0.9 of "beyond": the 26 m reading stays in range
    assert far['read_as'] == pytest.approx({'in_range': 1 / 3, 'beyond_range': 2 / 3,
                                            'no_lead': 0.0})
    assert empty['read_as']['no_lead'] == 0.5 and empty['share_p_beyond_ge_0.9'] == 1.0
    assert 'coverage_1sigma' not in empty
    assert censored_rows(truth[:1], mean[:1], var[:1], kind[:1], 25, 75, 2.0)[
        'no_lead'] == {'count': 0}
