"""``acc calibrate --data CAL_DIR``: fit the distance-dependent variance scale s(p) of
:mod:`acc_perception.calibration` on a calibration set and store it in the checkpoint's
manifest (``calibration``), which the estimator applies on load."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from acc_msgs_py.dataset import load_dataset
from acc_perception.calibration import calibration_edges, fit_per_distance, fit_variance_scale
from acc_perception.checkpoint import MANIFEST, read_manifest, resolve_checkpoint
from acc_perception.evaluate import predict_dataset
from acc_perception.inference import HeadwayEstimator, trained_range


def calibrate_cli(args: Any) -> int:
    """Fit s(p) on ``--data`` and write it into the checkpoint's manifest."""
    ckpt = resolve_checkpoint(args.checkpoint)
    manifest = read_manifest(ckpt)
    manifest.pop('calibration', None)
    (ckpt / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True))
    estimator = HeadwayEstimator(ckpt)
    lo, hi = trained_range(manifest) or (1.0, 25.0)
    ds = load_dataset(args.data)
    means, variances = predict_dataset(estimator, ds)
    truth = np.asarray(ds.headway_m, np.float64)
    cal, rows = fit_per_distance(truth, means, variances, calibration_edges(lo, hi), range_m=hi)
    known = np.isfinite(truth)
    global_scale = fit_variance_scale(truth[known], means[:, known], variances[:, known])
    manifest['calibration'] = {
        **cal.to_manifest(), 'bins': rows, 'global_scale': global_scale,
        'dataset': ds.manifest, 'dataset_path': str(args.data),
        'method': 'per predicted-distance bin: max likelihood of N(p, s * mean sigma_i^2 '
                  '+ e * var p_i), log s and log e smoothed (0.2, 0.6, 0.2) on each side '
                  'of the range and interpolated in p'}
    (ckpt / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True))
    print(json.dumps({'checkpoint': str(ckpt), 'nodes_m': [round(n, 2) for n in cal.nodes_m],
                      'scales': [round(s, 4) for s in cal.scales],
                      'epistemic_scales': [round(e, 4) for e in cal.epistemic_scales or ()],
                      'global_scale': global_scale}))
    return 0
