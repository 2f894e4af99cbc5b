"""``acc cases``: the paper's studies on top of ``acc batch``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from acc_bringup.batch import full_braking_collision, generated_scenarios
from acc_sim.simcore import SimParams


def test_cases_batch_is_an_acc_batch_and_counts_avoidable_collisions(tmp_path: Path) -> None:
    """``acc cases batch`` (oracle only, short cases) runs an ``acc batch`` into
    OUT/batch: the unavoidable cases are exactly those where full braking collides,
    every oracle collision outside them is counted as avoidable, in cases.json, the
    batch's own results.json and RESULTS.md."""
    out = tmp_path / 'cases'
    proc = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'cases', 'batch',
                           '--count', '6', '--duration', '4', '--min-std', '0',
                           '--controllers', 'oracle',
                           '--workers', '1', '--out', str(out)], capture_output=True,
                          text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = json.loads((out / 'cases.json').read_text())['batch']
    assert report == json.loads((out / 'batch' / 'results.json').read_text())
    scenarios, _ = generated_scenarios(6, source='synthetic', seed=1, duration_s=4.0,
                                       min_std_mps=0.0)
    expected = [sc.name for sc in scenarios if full_braking_collision(sc, SimParams()) is not None]
    assert report['batch']['unavoidable_case_names'] == expected
    for condition in ('in_distribution', 'ood'):
        agg = report['aggregate'][f'oracle/{condition}']
        collided = [r['scenario'] for r in report['cases']
                    if r['condition'] == condition and r['collision']]
        assert agg['collisions'] == len(collided)
        assert agg['avoidable_collision_cases'] == [c for c in collided if c not in expected]
        assert set(expected) <= set(collided)       # nothing beats full braking
    table = (out / 'RESULTS.md').read_text()
    assert 'in avoidable cases' in table and f'{len(expected)} of the 6 cases' in table


def test_cases_rejects_unknown_names(tmp_path: Path) -> None:
    """An unknown controller or condition is a one-line named error, exit status 2."""
    for flag, value in (('--controllers', 'safe,ensemble'), ('--conditions', 'snow')):
        proc = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'cases', 'batch',
                               flag, value, '--out', str(tmp_path)], capture_output=True,
                              text=True, timeout=120, check=False)
        assert proc.returncode == 2
        assert 'BatchError' in proc.stderr and 'known:' in proc.stderr
        assert 'Traceback' not in proc.stderr
