"""``acc bench``'s training entries: the epoch estimate's arithmetic (against figures
worked out by hand), a quick run's scaling to the preset's batch, both precisions where
bf16 is native, one member really timed, the allocator baseline, and the page's
table."""

from __future__ import annotations

from typing import Any

import pytest
import torch

from acc_bringup.benchmarks import training
from acc_bringup.benchmarks.markdown import section
from acc_bringup.benchmarks.training import Recipe, bench_preset
from acc_perception.train import PRESETS


def _fixed(step_s: float, val_ms: float, calls: list[tuple[Any, ...]]) -> Any:
    def fake(arch: str, preset: str, batch: int, bf16: bool, device: Any,
             min_seconds: float) -> dict[str, Any]:
        calls.append((arch, batch, bf16, min_seconds))
        # a bf16 step twice as fast, to tell the precisions apart
        step = step_s / 2 if bf16 else step_s
        return {'batch': batch, 'steps_timed': 3, 'step_s': step, 'samples_per_s': batch / step,
                'val_ms_per_sample': val_ms}
    return fake


def test_epoch_estimate_is_the_steps_and_validation_of_each_member(
        monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[Any, ...]] = []
    monkeypatch.setattr(training, '_time_member', _fixed(0.5, 2.0, calls))
    monkeypatch.setattr('acc_perception.inference.native_bf16', lambda device: False)
    r = bench_preset('compact', recipe=Recipe(41_412, 10, 'test'))
    # by hand: 8,282 validation pairs (20 %, rounded), 33,130 training pairs, 518 steps
    # of 64; per member 518 * 0.5 s + 8,282 * 2 ms = 275.564 s
    assert r['recipe']['val_pairs_per_member'] == 8282
    assert r['recipe']['train_pairs_per_member'] == 33130
    members = r['fp32']['members']
    assert list(members) == list(PRESETS['compact'].members)
    for m in members.values():
        assert m['epoch_min'] == pytest.approx(275.564 / 60)
    assert r['fp32']['epoch_min'] == pytest.approx(6 * 275.564 / 60)
    assert r['fp32']['training_h'] == pytest.approx(10 * 6 * 275.564 / 3600)
    # fp32 only without native bf16, at the preset's batch, for at least MIN_SECONDS
    assert 'bf16' not in r and r['train_takes'] == 'fp32'
    assert r['bf16_status'].startswith('not timed')
    assert {c[1:] for c in calls} == {(64, False, training.MIN_SECONDS)}
    # the dataset training holds: 41,412 pairs x 2 images x 128 x 128 x 3 bytes
    assert r['dataset_in_memory_mib'] == pytest.approx(41_412 * 2 * 128 * 128 * 3 / 2**20)
    assert r['training_memory_mib'] == pytest.approx(
        r['peak_rss_mib'] + r['dataset_in_memory_mib'])


def test_quick_run_scales_its_small_batch_to_the_presets(
        monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[Any, ...]] = []
    monkeypatch.setattr(training, '_time_member', _fixed(0.1, 1.0, calls))
    monkeypatch.setattr('acc_perception.inference.native_bf16', lambda device: False)
    r = bench_preset('compact', quick=True, recipe=Recipe(1280, 1, 'test'))
    assert {c[1:] for c in calls} == {(training.QUICK_BATCH, False, 0.0)}
    for m in r['fp32']['members'].values():
        # 0.1 s for 8 pairs is 0.8 s for 64; 1,024 training pairs = 16 steps, 256 validation
        assert m['batch'] == 64 and m['scaled_from_batch'] == training.QUICK_BATCH
        assert m['step_s'] == pytest.approx(0.8)
        assert m['epoch_min'] == pytest.approx((16 * 0.8 + 256 * 1e-3) / 60)


def test_native_bf16_times_both_precisions(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[Any, ...]] = []
    monkeypatch.setattr(training, '_time_member', _fixed(0.4, 0.0, calls))
    monkeypatch.setattr('acc_perception.inference.native_bf16', lambda device: True)
    r = bench_preset('paper', recipe=Recipe(20_706, 100, 'test'))
    assert r['train_takes'] == 'bf16'           # the paper preset's precision: auto
    assert {c[2] for c in calls} == {False, True}
    assert r['bf16_speedup'] == pytest.approx(2.0)
    # each member at its own batch (the paper's batch sizes)
    assert {c[0]: c[1] for c in calls} == dict(PRESETS['paper'].batch_sizes)
    text = '\n'.join(section('training', {'threads': 2, 'paper': r, 'compact':
                                          'skipped with --quick', 'section_wall_s': 1.0}))
    assert '| paper | test: 20706, 100 | bf16 (training takes it) |' in text
    assert 'bf16 makes an epoch 2.00x as fast as fp32' in text
    assert '| compact | skipped with --quick |' in text
    assert '| paper | vgg16 | fp32 | 75 |' in text


def test_only_taken_times_the_precision_training_takes(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``only_taken`` (the estimate check's): one precision, the one ``acc train`` runs."""
    calls: list[tuple[Any, ...]] = []
    monkeypatch.setattr(training, '_time_member', _fixed(0.4, 0.0, calls))
    monkeypatch.setattr('acc_perception.inference.native_bf16', lambda device: True)
    paper = bench_preset('paper', recipe=Recipe(1024, 1, 'test'), only_taken=True)
    assert {c[2] for c in calls} == {True} and 'fp32' not in paper
    assert paper['train_takes'] == 'bf16' and 'bf16_speedup' not in paper
    calls.clear()
    compact = bench_preset('compact', recipe=Recipe(1024, 1, 'test'), only_taken=True)
    # the compact preset trains in fp32 even where bf16 is native
    assert {c[2] for c in calls} == {False} and 'bf16' not in compact
    assert compact['bf16_status'] == 'not timed: training takes fp32 here'


def test_one_member_really_timed() -> None:
    """The timing itself, on the smallest compact member: steps at the batch asked, a
    positive rate, and the validation pass."""
    r = training._time_member('alexnet_compact', 'compact', 4, False, torch.device('cpu'), 0.0)
    assert r['batch'] == 4 and r['steps_timed'] == 1
    assert r['minor_faults_per_step'] >= 0
    assert r['step_s'] > 0 and r['samples_per_s'] == pytest.approx(4 / r['step_s'])
    assert r['val_ms_per_sample'] > 0


def test_a_preset_whose_process_dies_fails_the_section_but_not_the_others(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from acc_bringup.errors import BenchError

    measured = {'recipe': {'pairs': 8, 'epochs': 1, 'what': 'canned'}, 'device': 'cpu',
                'train_takes': 'fp32', 'bf16_status': 'not timed', 'peak_rss_mib': 1.0,
                'training_memory_mib': 2.0,
                'fp32': {'members': {}, 'epoch_min': 1.5, 'training_h': 0.025}}

    def fake(fn: Any, preset: str, *, quick: bool = False, retain_memory: bool | None = None,
             only_taken: bool = False) -> dict[str, Any]:
        if preset == 'paper':
            raise BenchError('bench_preset: its process died before it returned')
        # the baseline: glibc's allocator, the precision training takes, twice as slow;
        # every preset else with the allocator acc train takes for it (None)
        if retain_memory is False:
            assert preset == 'compact' and only_taken
            return {**measured, 'fp32': {**measured['fp32'], 'epoch_min': 3.0}}
        assert retain_memory is None
        return measured

    monkeypatch.setattr('acc_bringup.benchmarks.fresh.in_fresh_process', fake)
    r = training.run()
    assert r['compact'] == r['long_range'] == measured
    assert r[training.BASELINE]['fp32']['epoch_min'] == 3.0
    assert r['allocator_speedup'] == pytest.approx(2.0)
    assert r['paper'].startswith('failed: bench_preset: its process died')
    assert r['error'].startswith('paper: bench_preset: its process died') and r['partial']
    text = '\n'.join(section('training', r))
    assert text.startswith('Failed: `paper: bench_preset')
    assert '| compact | canned: 8, 1 | fp32 (training takes it) | 1.5 |' in text
    assert '| paper | failed: bench_preset' in text
    assert ("| compact, glibc's allocator as it comes (baseline) | canned: 8, 1 | "
            'fp32 (training takes it) | 3.0 |') in text
    assert 'Keeping it makes the compact epoch 2.00x as fast as' in text


def test_the_page_names_which_presets_kept_freed_memory() -> None:
    """The allocator note lists the presets by the allocator their process reports."""
    def measured(allocator: str, epoch_min: float) -> dict[str, Any]:
        return {'recipe': {'pairs': 8, 'epochs': 1, 'what': 'canned'}, 'device': 'cpu',
                'train_takes': 'fp32', 'bf16_status': 'not timed', 'peak_rss_mib': 1.0,
                'training_memory_mib': 2.0, 'allocator': allocator,
                'fp32': {'members': {}, 'epoch_min': epoch_min, 'training_h': 0.025}}

    glibc = 'as the process had it (glibc as it comes, unless set before)'
    r = {'threads': 2, 'compact': measured('retained', 1.0),
         'long_range': measured('retained', 1.0), 'paper': measured(glibc, 9.0),
         training.BASELINE: measured(glibc, 1.5), 'allocator_speedup': 1.5}
    text = '\n'.join(section('training', r))
    assert ('freed memory kept for the next step (`acc_perception.allocator`) for compact, '
            "long_range; glibc's allocator as it comes for paper. Keeping it makes the "
            'compact epoch 1.50x as fast') in text
