"""scripts/dds_ab.py: lockstep runs of two trees in alternation, their figures and the
bit-for-bit comparison of their commands."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from procs import domain_processes

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'scripts' / 'dds_ab.py'


def _row(estimate_ms: float, command_ms: float, tick_wait_ms: float,
         commands: list[str]) -> dict[str, Any]:
    return {'estimate_published_above_inference_ms': {'median': estimate_ms,
                                                      'p99': 2 * estimate_ms},
            'command_published_above_inference_ms': {'median': command_ms,
                                                     'p99': 2 * command_ms},
            'inference_median_ms': 10.0, 'stages_median_ms': {'tick wait': tick_wait_ms},
            'commands': commands}


def test_trees_alternate_and_commands_are_compared(
        script_module: ModuleType, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    mod = script_module
    calls: list[tuple[str, str]] = []

    def fake(tree: Path, executor: str, scenario: str, out: Path,
             realtime_priority: int = 0) -> dict[str, Any]:
        name = 'this' if tree == mod.ROOT else 'base'
        calls.append((name, executor))
        assert scenario == 'short'
        assert realtime_priority == (7 if name == 'this' else 0)
        if name == 'base':
            return _row(2.0, 4.0, 0.5, ['1 0x1p+0'])
        # the second pair of events commands something else
        differs = executor == 'events' and calls.count(('this', 'events')) == 2
        return _row(2.0, 3.0, 0.2, ['1 0x1.8p+0' if differs else '1 0x1p+0'])

    monkeypatch.setattr(mod, '_run', fake)
    monkeypatch.setattr(mod.tick_ab, '_run', lambda *a, **k: '')
    out = tmp_path / 'ab.json'
    code = mod.main(['--base', 'HEAD', '--pairs', '2', '--scenario', 'short',
                     '--realtime-priority', '7', '--out', str(out)])
    assert code == 1                                   # one pair's commands differed
    assert calls == [('base', 'single_threaded'), ('this', 'single_threaded'),
                     ('base', 'events'), ('this', 'events'),
                     ('this', 'single_threaded'), ('base', 'single_threaded'),
                     ('this', 'events'), ('base', 'events')]
    r = json.loads(out.read_text())
    assert r['this_realtime_priority'] == 7
    single, events = r['summary']['single_threaded'], r['summary']['events']
    assert single['commands_identical'] and not events['commands_identical']
    assert single['median_ratio_this_over_base'] == {
        'estimate_published_above_inference_ms': 1.0,
        'command_published_above_inference_ms': 0.75}
    assert single['means_of_pairs_ms']['this']['command_published_above_inference_ms'] == {
        'median': 3.0, 'p99': 6.0}
    assert single['stage_medians_mean_ms'] == {'base': {'tick wait': 0.5},
                                               'this': {'tick wait': 0.2}}
    assert [p['first'] for p in r['runs']['events']] == ['base', 'this']
    assert 'dds_ab_' not in subprocess.run(['git', '-C', str(ROOT), 'worktree', 'list'],
                                            check=True, capture_output=True, text=True).stdout


def test_refuses_an_unknown_executor(script_module: ModuleType) -> None:
    with pytest.raises(SystemExit) as exc:
        script_module.main(['--base', 'HEAD', '--executors', 'multi'])
    assert exc.value.code == 2


def test_head_against_itself_over_dds(tmp_path: Path) -> None:
    """HEAD in a worktree against the checkout, one pair of real lockstep runs of the
    short scenario with the events executor: every figure measured, the same commands
    (where the checkout holds uncommitted changes to the nodes this may differ, as it
    should), and neither the worktree nor a node left behind."""
    out = tmp_path / 'ab.json'
    env = {**os.environ, 'ACC_RUN_DOMAIN_ID': '217',
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    proc = subprocess.run([sys.executable, str(SCRIPT), '--base', 'HEAD', '--pairs', '1',
                           '--executors', 'events', '--scenario', 'short', '--out', str(out)],
                          env=env, capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads(out.read_text())
    (pair,) = r['runs']['events']
    assert pair['commands_identical']
    for name in ('base', 'this'):
        assert pair[name]['command_published_above_inference_ms']['median'] > 0
        assert set(pair[name]['stages_median_ms']) >= {'image delivery', 'tick wait', 'tick'}
    listed = subprocess.run(['git', '-C', str(ROOT), 'worktree', 'list'], check=True,
                            capture_output=True, text=True).stdout
    assert 'dds_ab_' not in listed
    assert not domain_processes(217)
