"""Post-hoc variance calibration: ``acc calibrate --data CAL_DIR``.

The members' predicted variances can be systematically too large or too small (short
training leaves the variance head behind the mean head). One scalar s multiplies every
member's sigma_i^2 before the mixture of Eq. (8) (so the epistemic part, the members'
disagreement, is untouched); s maximises the mixture's Gaussian likelihood on a
calibration set that is neither the training data nor the test set, and is stored in
the checkpoint's manifest (``calibration``), which the estimator applies on load.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from acc_msgs_py.dataset import load_dataset
from acc_perception.checkpoint import DEFAULT_CHECKPOINT, MANIFEST, read_manifest
from acc_perception.evaluate import predict_dataset
from acc_perception.inference import HeadwayEstimator


def fit_variance_scale(truth: np.ndarray, means: np.ndarray, variances: np.ndarray) -> float:
    """The s that maximises the likelihood of N(p, s * aleatoric + epistemic)."""
    p = means.mean(0)
    alea = variances.mean(0)
    epi = ((means - p) ** 2).mean(0)
    err2 = (truth - p) ** 2
    grid = np.exp(np.linspace(np.log(0.02), np.log(20.0), 2001))
    nll = [float(np.mean(np.log(s * alea + epi) + err2 / (s * alea + epi))) for s in grid]
    return float(grid[int(np.argmin(nll))])


def calibrate_cli(args: Any) -> int:
    """Fit s on ``--data`` and write it into the checkpoint's manifest."""
    ckpt = Path(args.checkpoint) if args.checkpoint else DEFAULT_CHECKPOINT
    manifest = read_manifest(ckpt)
    manifest.pop('calibration', None)
    (ckpt / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True))
    estimator = HeadwayEstimator(ckpt)
    ds = load_dataset(args.data)
    means, variances = predict_dataset(estimator, ds)
    s = fit_variance_scale(np.asarray(ds.headway_m, np.float64), means, variances)
    manifest['calibration'] = {'variance_scale': s, 'dataset': ds.manifest,
                               'dataset_path': str(args.data), 'method': 'max likelihood of '
                               'N(p, s * mean sigma_i^2 + var p_i) on the calibration set'}
    (ckpt / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True))
    print(json.dumps({'checkpoint': str(ckpt), 'variance_scale': s}))
    return 0
