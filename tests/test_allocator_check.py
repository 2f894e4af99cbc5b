"""scripts/allocator_check.py: alternating rounds, each side in its own process, the side
that goes first alternating by round, and the ratios worked out from canned timings."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'scripts' / 'allocator_check.py'


def _timed(step_s: float, faults: float) -> dict[str, Any]:
    members = {a: {'step_s': step_s * k, 'minor_faults_per_step': faults}
               for a, k in (('a_net', 1.0), ('b_net', 2.0))}
    return {'train_takes': 'fp32', 'peak_rss_mib': 100.0,
            'fp32': {'members': members, 'epoch_min': 3 * step_s}}


def test_rounds_alternate_and_ratios_are_baseline_over_setting(
        script_module: ModuleType, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    mod = script_module
    calls: list[tuple[str, bool]] = []
    # round 1: the setting halves the step; round 2: 1.25x
    kept_steps = iter([0.5, 0.8])

    def fake(fn: Any, preset: str, *, only_taken: bool,
             retain_memory: bool = False) -> dict[str, Any]:
        assert only_taken
        calls.append((preset, retain_memory))
        if retain_memory:
            return {**_timed(next(kept_steps), 10.0), 'allocator': 'retained'}
        return {**_timed(1.0, 5000.0), 'allocator': 'glibc'}

    monkeypatch.setattr(mod, 'in_fresh_process', fake)
    out = tmp_path / 'check.json'
    monkeypatch.setattr(sys, 'argv', ['allocator_check.py', '--presets', 'compact',
                                      '--rounds', '2', '--out', str(out)])
    assert mod.main() == 0
    # the baseline first in round 1, second in round 2
    assert calls == [('compact', False), ('compact', True),
                     ('compact', True), ('compact', False)]
    r = json.loads(out.read_text())['presets']['compact']
    assert [x['baseline_first'] for x in r['rounds']] == [True, False]
    assert [x['epoch_speedup'] for x in r['rounds']] == pytest.approx([2.0, 1.25])
    assert r['epoch_speedup_median'] == pytest.approx(1.625)
    assert r['epoch_speedup_range'] == pytest.approx([1.25, 2.0])
    assert r['member_speedup_median'] == pytest.approx({'a_net': 1.625, 'b_net': 1.625})
    assert r['rounds'][0]['members']['b_net']['step_s'] == pytest.approx([2.0, 1.0])
    assert r['rounds'][0]['members']['a_net']['minor_faults_per_step'] == [5000.0, 10.0]


def test_rounds_below_one_are_refused(script_module: ModuleType,
                                      monkeypatch: pytest.MonkeyPatch,
                                      tmp_path: Path) -> None:
    mod = script_module
    monkeypatch.setattr(sys, 'argv', ['allocator_check.py', '--rounds', '0',
                                      '--out', str(tmp_path / 'x.json')])
    with pytest.raises(SystemExit) as exc:
        mod.main()
    assert exc.value.code == 2


def test_inference_rounds_per_batch_and_ratios_are_setting_over_baseline(
        script_module: ModuleType, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    mod = script_module
    calls: list[tuple[str, int, bool]] = []
    # pairs per second with the setting, in call order: batch 1 (rounds 1, 2), batch 64
    kept_rates = iter([100.0, 110.0, 150.0, 200.0])

    def fake(fn: Any, checkpoint: Path, rig: str, batch: int, *, seconds: float,
             retain_memory: bool) -> dict[str, Any]:
        assert fn is mod.bench_batches and seconds == mod.INFERENCE_SECONDS
        calls.append((rig, batch, retain_memory))
        rate = next(kept_rates) if retain_memory else 100.0
        return {'path': 'fp32 frozen', 'allocator': 'retained' if retain_memory else 'glibc',
                'pairs_per_s': rate, 'minor_faults_per_batch': 5.0 if retain_memory else 900.0,
                'peak_rss_mib': 200.0}

    monkeypatch.setattr(mod, 'in_fresh_process', fake)
    out = tmp_path / 'check.json'
    monkeypatch.setattr(sys, 'argv', ['allocator_check.py', '--presets', '',
                                      '--inference', 'long_range', '--batches', '1,64',
                                      '--rounds', '2', '--out', str(out)])
    assert mod.main() == 0
    assert calls == [('long_range', 1, False), ('long_range', 1, True),
                     ('long_range', 1, True), ('long_range', 1, False),
                     ('long_range', 64, False), ('long_range', 64, True),
                     ('long_range', 64, True), ('long_range', 64, False)]
    r = json.loads(out.read_text())
    assert r['presets'] == {}
    one, big = r['inference']['long_range']['batch_1'], r['inference']['long_range']['batch_64']
    assert [x['speedup'] for x in one['rounds']] == pytest.approx([1.0, 1.1])
    assert one['speedup_median'] == pytest.approx(1.05)
    assert big['speedup_range'] == pytest.approx([1.5, 2.0])
    assert big['rounds'][1]['pairs_per_s'] == pytest.approx([100.0, 200.0])
    assert big['rounds'][0]['minor_faults_per_batch'] == [900.0, 5.0]


@pytest.mark.parametrize('argv, message', [
    (['--presets', '', '--inference', 'paper'], 'unknown model(s) paper'),
    (['--inference', 'long_range', '--batches', '1,x'], 'not a comma-separated list'),
    (['--inference', 'long_range', '--batches', '0'], 'every batch size must be at least 1'),
    (['--presets', ''], 'nothing to measure'),
])
def test_bad_arguments_are_refused_by_name(script_module: ModuleType,
                                           monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                           argv: list[str], message: str) -> None:
    monkeypatch.setattr(sys, 'argv', ['allocator_check.py', *argv,
                                      '--out', str(tmp_path / 'x.json')])
    with pytest.raises(SystemExit) as exc:
        script_module.main()
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / 'x.json').exists()
