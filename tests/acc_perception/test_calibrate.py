"""``acc calibrate``: the fit lands in the checkpoint's manifest, the estimator applies it,
and the job logs which allocator it runs with."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from acc_perception.checkpoint import MANIFEST


def test_calibrate_cli_writes_the_fit_into_the_manifest(tiny_checkpoint: Path,
                                                        tiny_dataset: Path,
                                                        tmp_path: Path) -> None:
    ckpt = tmp_path / 'ckpt'
    shutil.copytree(tiny_checkpoint, ckpt)      # the job rewrites the manifest in place
    run = subprocess.run(
        [sys.executable, '-m', 'acc_bringup.cli', 'calibrate', '--checkpoint', str(ckpt),
         '--data', str(tiny_dataset), '--allocator', 'default'],
        capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert 'allocator: glibc default' in run.stderr
    printed = json.loads(run.stdout.strip().splitlines()[-1])
    assert printed['checkpoint'] == str(ckpt)
    cal = json.loads((ckpt / MANIFEST).read_text())['calibration']
    assert cal['dataset_path'] == str(tiny_dataset)
    assert cal['global_scale'] > 0 and cal['bins']

    from acc_perception.inference import HeadwayEstimator

    assert HeadwayEstimator(ckpt).calibration.to_manifest()['nodes_m'] == cal['nodes_m']
