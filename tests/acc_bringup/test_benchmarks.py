"""``acc bench --quick`` once: every section ran and its JSON is complete (never the
figures), and the page names the machine and every section; the page and the target
verdicts are also checked on hand-made results."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from acc_bringup.benchmarks import SECTIONS
from acc_bringup.benchmarks.markdown import page, section, targets
from acc_bringup.latency import BUDGET_STAGES
from acc_controller import NATIVE
from acc_perception.train import PRESETS

ACC = [sys.executable, '-m', 'acc_bringup.cli']


@pytest.fixture(scope='module')
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], str]:
    out = tmp_path_factory.mktemp('bench')
    proc = subprocess.run([*ACC, 'bench', '--quick', '--out', str(out / 'b.json'),
                           '--docs', str(out / 'b.md')], capture_output=True, text=True,
                          timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads((out / 'b.json').read_text()), (out / 'b.md').read_text()


def test_quick_json_is_complete(quick: tuple[dict[str, Any], str]) -> None:
    results, _page = quick
    assert results['quick'] is True and set(results['sections']) == set(SECTIONS)
    m = results['machine']
    assert m['cpu'] and set(m['isa']) >= {'avx2', 'avx512f', 'avx512_bf16', 'amx_bf16'}
    assert m['torch_threads'] >= 1 and 'torch' in m['libraries']
    s = results['sections']
    assert not [k for k, v in s.items() if 'error' in v]
    assert {'tick_safe', 'tick_safe_with_update', 'filter_update_safe', 'tick_safe_single_model',
            'tick_paper', 'tick_safe_public_osqp', 'tick_paper_public_osqp',
            'osqp_update_solve', 'cvxpy_rebuild', 'cvxpy_dpp', 'pydrake'} <= set(s['mpc'])
    # each case's first tick apart from the steady ones: together they are all the ticks
    first = s['mpc']['tick_safe_with_update_first']
    steady = s['mpc']['tick_safe_with_update_steady']
    assert first['n'] == s['mpc']['tick_cases']
    assert first['n'] + steady['n'] == s['mpc']['tick_safe_with_update']['n']
    # and the same ticks, with their fusion: the two means weigh up to the whole one
    whole = s['mpc']['tick_safe_with_update']
    assert (first['mean_us'] * first['n'] + steady['mean_us'] * steady['n']) / whole['n'] \
        == pytest.approx(whole['mean_us'], rel=1e-9)
    # the compiled core's baseline, measured interpreted, wherever the core ran compiled
    assert s['mpc']['controller_core'] == NATIVE.reason
    assert ({'tick_safe_pure_python', 'tick_safe_with_update_pure_python',
             'tick_paper_pure_python'} <= set(s['mpc'])) if NATIVE.active else (
        s['mpc']['pure_python'].startswith('not measured'))
    for model in ('compact_censored', 'compact', 'long_range'):
        paths = s['inference'][model]['pairs_per_s']
        assert set(paths) >= {'fp32_eager', 'fp32_frozen_unfolded', 'fp32_frozen',
                              'bf16_frozen', 'bf16_eager', 'int8_eager'}
        # the folding's same-run baseline and its effect on the outputs (float rounding)
        entry = s['inference'][model]
        assert entry['folded_vs_unfolded'] == pytest.approx(
            paths['fp32_frozen'] / paths['fp32_frozen_unfolded'])
        assert 0 <= entry['folded_max_rel_mean_diff'] < 1e-4
        # int8's accuracy, emulated on every CPU for the trained models: rounded to int8,
        # so not equal to fp32, and within the worst the native kernels ever gave
        assert 0 < entry['int8_emulated_mean_rel_mean_diff'] < 0.2
        assert entry['int8_emulated_max_rel_sigma_diff'] > 0
        # the path precision: auto takes, and why (the reason depends on the CPU: the
        # model's size where bf16 is native, the missing bf16 units elsewhere)
        # one round with --quick, each rate that round's
        assert s['inference'][model]['pairs_per_s_rounds']['fp32_frozen'] == [
            paths['fp32_frozen']]
        assert paths['fp32_frozen'] > 0 and re.fullmatch(
            r'(frozen|eager|compiled) (fp32|bf16)(, folded)? \(.+\)',
            s['inference'][model]['auto_path'])
    assert s['inference']['paper'] == 'skipped with --quick'
    assert 'the folded ensemble against the unfolded one' in _page
    assert 'compact: int8 emulated (fp32 arithmetic on int8-rounded tensors)' in _page
    assert 'its accuracy is also emulated on every CPU' in _page
    assert s['inference']['rounds'] == 1
    assert s['render']['default'] and s['render']['long_range']
    assert s['dataset']['samples_per_s'] > 0
    assert s['bag']['bag_mb_per_s'] > 0 and s['bag']['raw_file_mb_per_s'] > 0
    assert s['dds']['estimate_above_inference_ms']['count'] > 0
    assert s['dds']['command_above_inference_ms']['count'] > 0
    assert s['dds']['executor'] == 'single_threaded' and s['dds']['scenario'] == 'short'
    # the latency budget: every stage measured, on the frames (ticks) that have it
    budget = s['dds']['budget']['stages']
    assert [row['stage'] for row in budget] == [stage.label for stage in BUDGET_STAGES]
    assert all(row['count'] > 0 for row in budget)
    assert s['dds']['events'] == 'skipped with --quick'     # a second graph run
    assert s['dds']['realtime'] == {'priority': 10, 'skipped': 'skipped with --quick'}
    for executor in ('single_threaded', 'events'):     # the bare-process baseline
        floor = s['dds']['floor'][executor]
        # no timed frame's reply lost (the warm-up's are counted apart)
        assert floor['round_trip_ms']['count'] > 0 and floor['lost'] == 0
        assert floor['warmup_lost'] >= 0
    assert s['batch']['cases'] == 2 and s['batch']['wall_s'] > 0
    # training: the compact preset only, every member timed at a small batch and scaled
    # to the preset's, the epoch their sum
    train = s['training']['compact']
    assert s['training']['long_range'] == s['training']['paper'] == 'skipped with --quick'
    members = train['fp32']['members']
    assert set(members) == set(PRESETS['compact'].members)      # the JSON's keys are sorted
    assert all(m['batch'] == 64 and m['scaled_from_batch'] == 8 and m['epoch_min'] > 0
               for m in members.values())
    assert train['fp32']['epoch_min'] == pytest.approx(
        sum(m['epoch_min'] for m in members.values()))
    assert train['peak_rss_mib'] > 0 and train['recipe']['pairs'] == 41_412
    assert ('bf16' in train) == train['bf16_status'].startswith('timed')
    # acc train's allocator setting, and the same preset without it as the baseline
    assert train['allocator'] in ('retained', 'not applied: the C library is not glibc')
    # (the baseline is a full run's: at the quick batch the blocks are small)
    assert s['training']['compact_glibc_allocator'] == 'skipped with --quick'
    assert 'allocator_speedup' not in s['training']


def test_quick_page_names_machine_and_sections(quick: tuple[dict[str, Any], str]) -> None:
    results, text = quick
    assert results['machine']['cpu'] in text and 'Quick run' in text
    for title in ('## MPC', '## Inference', '## Renderer', '## Dataset generation',
                  '## Training', '## Bag writing', '## DDS latency', '## Batch', '## Targets'):
        assert title in text
    assert 'Latency budget' in text and f'| {BUDGET_STAGES[-1].label} |' in text
    # the first ticks' share of the safe ticks, computed from the counts
    mpc = results['sections']['mpc']
    share = mpc['tick_safe_with_update_first']['n'] / mpc['tick_safe_with_update']['n']
    assert '| tick_safe_with_update_first |' in text
    assert f"{share * 100:.1f} % of the bench's ticks" in text


def _fake(amx: bool, paper_rate: float) -> dict[str, Any]:
    rates = {'fp32_eager': 1.0, 'fp32_frozen': paper_rate, 'bf16_frozen': 'n/a',
             'bf16_eager': 'n/a', 'int8_eager': 'n/a'}
    model = {'pairs_per_s': rates, 'image_hw': [224, 224], 'members': 6,
             'auto_path': 'frozen fp32 (x)'}
    return {'quick': False, 'started': 'now',
            'machine': {'cpu': 'Test CPU', 'isa': {'amx_bf16': amx, 'avx2': True},
                        'cores': 2, 'torch_threads': 2, 'cuda': None, 'python': '3.11',
                        'libraries': {'torch': '2'}},
            'sections': {'inference': {'threads': 2, 'seconds_per_path': 1.0,
                                       'paper': model, 'section_wall_s': 1.0},
                         'dds': {'command_above_inference_ms': {'count': 3, 'median': 1.5,
                                                                'p99': 6.0},
                                 'estimate_above_inference_ms': {'count': 3, 'median': 4.0,
                                                                 'p99': 5.0, 'max': 5.0},
                                 'inference_ms': {'count': 3, 'median': 9.0, 'p99': 9.5,
                                                  'max': 9.5},
                                 'scenario': 'short', 'processes': ['a', 'b'],
                                 'executor': 'single_threaded',
                                 'floor': {'single_threaded': {'round_trip_ms': {
                                     'count': 5, 'median': 2.75, 'p99': 3.0}, 'lost': 0},
                                           'events': {'error': 'RunError: echo\ngone'}},
                                 'section_wall_s': 1.0},
                         'batch': {'error': 'BatchError: boom', 'section_wall_s': 0.0}}}


def test_target_verdicts_and_failed_sections() -> None:
    """The paper preset's 8 pairs/s is a target only on AMX CPUs; the DDS target needs
    both the median and the p99; a failed section is shown as failed."""
    on_amx = {t[0]: t[2] for t in targets(_fake(True, 6.0))}
    assert any(v == '**missed**' for k, v in on_amx.items() if k.startswith('paper'))
    assert any(v == '**missed**' for k, v in on_amx.items() if k.startswith('DDS'))
    elsewhere = {t[0]: t[2] for t in targets(_fake(False, 6.0))}
    assert any(v == 'reported' for k, v in elsewhere.items() if k.startswith('paper'))
    text = page(_fake(True, 9.0))
    assert 'Failed: `BatchError: boom`' in text and '| 9.00 (9.00x)' in text
    # the bare-process baseline: its round trip, and the graph's excess above it
    assert '| single_threaded | 2.75 | 3.00 | 0 | 1.25 |' in text
    assert 'bare rclpy processes, image -> reply: 2.75 ms median round trip' in text
    assert '| events | failed: `RunError: echo gone` |' in text    # a failed baseline
    assert 'Test CPU' in text
    # a run without emulated int8 (the runs before it existed) does not claim it
    assert 'int8_eager: the encoders in int8' in text and 'also emulated' not in text
    # replies lost in the warm-up are shown apart from the timed frames'
    fake = _fake(True, 9.0)
    fake['sections']['dds']['floor']['single_threaded']['warmup_lost'] = 1
    assert '| single_threaded | 2.75 | 3.00 | 0 (+1 in the warm-up) | 1.25 |' in page(fake)
    # with the nodes' publication times the verdict is on the command's publication (the
    # issue's "image -> command publish"), the wait back at the simulator shown beside it
    dds = fake['sections']['dds']
    dds['command_published_above_inference_ms'] = {'count': 3, 'median': 1.2, 'p99': 4.5,
                                                   'max': 4.5}
    dds['command_above_inference_ms'] = {'count': 3, 'median': 3.0, 'p99': 6.0, 'max': 6.0}
    rows = {t[0]: t[1:] for t in targets(fake)}
    measured, verdict = rows['DDS + nodes above inference: <= 2 ms median, <= 5 ms p99 '
                             '(image -> command)']
    assert verdict == 'met' and measured.startswith(
        '1.20 / 4.50 ms (to its publication; back at the simulator 3.00 / 6.00 ms')
    assert '| single_threaded (default) | image -> command published, above inference | ' \
        '1.20 | 4.50 | 4.50 |' in page(fake)
    # and it is the publication that counts, not the better of the two figures
    dds['command_published_above_inference_ms'] = {'count': 3, 'median': 2.5, 'p99': 4.5,
                                                   'max': 4.5}
    dds['command_above_inference_ms'] = {'count': 3, 'median': 1.5, 'p99': 4.0, 'max': 4.0}
    assert [t[2] for t in targets(fake) if t[0].endswith('(image -> command)')] == \
        ['**missed**']
    # a publication figure without the one back at the simulator is still labelled as one
    dds['command_above_inference_ms'] = {'count': 0}
    assert [t[1] for t in targets(fake) if t[0].endswith('(image -> command)')] == \
        ['2.50 / 4.50 ms (to its publication; bare rclpy processes, image -> reply: '
         '2.75 ms median round trip)']


def test_realtime_runs_get_their_own_rows_and_verdicts() -> None:
    """The SCHED_FIFO runs are rows, budget columns and target verdicts of their own,
    without the baseline (which runs on the normal scheduler); a skipped pair says why,
    and results from before them say nothing of them."""
    fake = _fake(True, 9.0)
    dds = fake['sections']['dds']
    assert 'SCHED_FIFO' not in page(fake)
    fifo = dict(dds, command_published_above_inference_ms={
        'count': 3, 'median': 1.8, 'p99': 4.9, 'max': 4.9})
    dds['realtime'] = {'priority': 10, 'runs': {'single_threaded': fifo}}
    rows = {t[0]: t[1:] for t in targets(fake)}
    measured, verdict = rows['DDS + nodes above inference: <= 2 ms median, <= 5 ms p99 '
                             '(image -> command, single_threaded executor, SCHED_FIFO 10)']
    assert verdict == 'met' and measured == '1.80 / 4.90 ms (to its publication; back at ' \
        'the simulator 1.50 / 6.00 ms)'
    text = page(fake)
    assert '| single_threaded, SCHED_FIFO 10 | image -> command published, above ' \
        'inference | 1.80 | 4.90 | 4.90 |' in text
    assert 'start every node, the recorder included, under Linux\'s real-time policy' in text
    dds['realtime'] = {'priority': 10, 'skipped': 'real-time priority 10 refused here (x)'}
    text = page(fake)
    assert 'not run in this call (real-time priority 10 refused here (x)).' in text
    assert 'single_threaded, SCHED_FIFO' not in text


def test_budget_table_matches_stages_by_name() -> None:
    """The latency budget's table puts each stage on its own row for every run, by name:
    runs of different releases may hold different stages (a dash where one has none)."""
    fake = _fake(True, 9.0)
    dds = fake['sections']['dds']
    dds['budget'] = {'stages': [{'stage': 'a', 'count': 2, 'median': 1.0, 'p99': 2.0},
                                {'stage': 'b', 'count': 0}],
                     'inference_mark_minus_reported_ms': {'count': 2, 'median': 0.01}}
    dds['events'] = dict(dds, budget={'stages': [
        {'stage': 'b', 'count': 1, 'median': 3.0, 'p99': 3.0},
        {'stage': 'c', 'count': 1, 'median': 4.0, 'p99': 5.0}]})
    text = page(fake)
    assert '| stage | single_threaded median [ms] | p99 | events median [ms] | p99 |' in text
    assert '| a | 1.00 | 2.00 | - | - |' in text
    assert '| b | - | - | 3.00 | 3.00 |' in text
    assert '| c | - | - | 4.00 | 5.00 |' in text
    assert 'single_threaded: +0.010 ms median.' in text


def test_mpc_page_with_and_without_the_first_tick_split() -> None:
    """Results of releases before the split render as before (no note, no rows); with
    it, the first ticks' share comes from the counts."""
    tick = {'median_us': 50.0, 'p99_us': 200.0, 'mean_us': 60.0, 'n': 40}
    old = {'states': 10, 'baseline_states': 5, 'tick_cases': 2, 'osqp_update_solve': tick,
           'tick_safe': tick, 'tick_safe_with_update': tick}
    text = '\n'.join(section('mpc', old))
    assert 'tick_safe_with_update_first' not in text and '| tick_safe |' in text
    new = {**old, 'tick_safe_with_update_first': {**tick, 'n': 2},
           'tick_safe_with_update_steady': {**tick, 'n': 38}}
    text = '\n'.join(section('mpc', new))
    assert "5.0 % of the bench's ticks" in text
    assert '| tick_safe_with_update_first | 50.0 | 200.0 |' in text


def test_unknown_section_is_a_named_error(tmp_path: Path) -> None:
    proc = subprocess.run([*ACC, 'bench', '--only', 'mpc,gpu', '--out', str(tmp_path / 'x'),
                           '--docs', str(tmp_path / 'y')], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 2 and 'unknown section(s) gpu' in proc.stderr
    assert not (tmp_path / 'x').exists()


def test_rerun_sections_merge_into_the_same_machines_results() -> None:
    """``--only`` keeps the other sections of the same CPU's earlier run, in section
    order; another CPU's (or a quick run's) results are not mixed in."""
    from acc_bringup.benchmarks import merge

    old = _fake(True, 6.0)
    new = {**_fake(True, 6.0), 'started': 'later',
           'sections': {'batch': {'wall_s': 1.0, 'section_wall_s': 1.0}}}
    merged = merge(old, new)
    assert list(merged['sections']) == ['inference', 'dds', 'batch']
    assert merged['sections']['batch'] == {'wall_s': 1.0, 'section_wall_s': 1.0}
    assert merged['started'] == 'later' and merged['merged_from'] == 'now'
    other = {**new, 'machine': {**new['machine'], 'cpu': 'Other CPU'}}
    assert merge(old, other) == other
    assert merge(old, {**new, 'quick': True}) == {**new, 'quick': True}


def test_rounds_combine_to_medians_and_the_page_shows_their_range() -> None:
    """A full run's inference figures are the medians of its fresh-process rounds; the
    frozen/eager ratio is the median of each round's own ratio, not the ratio of the
    medians; a path without a rate keeps its reason; the page and the targets show the
    range of the rounds."""
    from acc_bringup.benchmarks.inference import combine_rounds

    def one(eager: float, frozen: float) -> dict[str, Any]:
        return {'pairs_per_s': {'fp32_eager': eager, 'fp32_frozen_unfolded': 0.8 * eager,
                                'fp32_frozen': frozen,
                                'bf16_frozen': 'no native bf16 on this CPU'},
                'image_hw': [224, 224], 'members': 6, 'auto_path': 'frozen fp32 (x)',
                'frozen_vs_eager': frozen / eager}

    rounds = [one(40.0, 70.0), one(30.0, 54.0), one(44.0, 66.0)]
    got = combine_rounds(rounds)
    assert got['pairs_per_s'] == {'fp32_eager': 40.0, 'fp32_frozen_unfolded': 32.0,
                                  'fp32_frozen': 66.0,
                                  'bf16_frozen': 'no native bf16 on this CPU'}
    assert got['pairs_per_s_rounds'] == {'fp32_eager': [40.0, 30.0, 44.0],
                                         'fp32_frozen_unfolded': [32.0, 24.0, 35.2],
                                         'fp32_frozen': [70.0, 54.0, 66.0]}
    # 1.75, 1.8, 1.5 -> 1.75 (the medians' ratio would be 1.65)
    assert got['frozen_vs_eager'] == pytest.approx(1.75)
    # the folding's ratio likewise: 70 / 32, 54 / 24, 66 / 35.2 -> 2.1875
    assert got['folded_vs_unfolded'] == pytest.approx(70.0 / 32.0)
    # a round without the unfolded path (an earlier release's file) has no such ratio
    old = one(40.0, 70.0)
    del old['pairs_per_s']['fp32_frozen_unfolded']
    assert 'folded_vs_unfolded' not in combine_rounds([old])
    assert got['auto_path'] == 'frozen fp32 (x)' and got['members'] == 6
    with pytest.raises(ValueError, match='no rounds'):
        combine_rounds([])
    torn = one(30.0, 54.0)
    torn['pairs_per_s']['fp32_frozen'] = 'failed'
    with pytest.raises(ValueError, match='fp32_frozen has a rate in some rounds only'):
        combine_rounds([rounds[0], torn])
    fake = _fake(False, 6.0)
    inf = fake['sections']['inference']
    inf['rounds'] = 3
    inf['compact'] = got
    text = page(fake)
    assert 'in each of 3 rounds' in text
    # accuracy notes: a difference at float rounding's level keeps two digits
    got.update(folded_mean_rel_mean_diff=1.2e-7, folded_max_rel_mean_diff=6.8e-7,
               folded_mean_rel_sigma_diff=0.0, folded_max_rel_sigma_diff=5e-3)
    assert ('compact: the folded ensemble against the unfolded one (fp32), relative '
            "difference of the members' means 1.2e-05 % on average (6.8e-05 % at most), "
            'of their sigmas 0.00 % (0.50 %)') in page(fake)
    assert ('| 40.00 (1.00x) 30.0-44.0 | 32.00 (0.80x) 24.0-35.2 | 66.00 (1.65x) 54.0-70.0 |'
            in text)
    rows = {t[0]: t[1:] for t in targets(fake)}
    assert rows['compact: >= 64 pairs/s'] == (
        '66.0 pairs/s (median of 3 rounds, 54.00-70.00)', 'met')
    # one round (--quick, or an earlier release's file): no range
    assert combine_rounds(rounds[:1])['pairs_per_s_rounds']['fp32_frozen'] == [70.0]
    inf['compact'] = combine_rounds(rounds[:1])
    del inf['rounds']
    assert '| 40.00 (1.00x) | 32.00 (0.80x) | 70.00 (1.75x) |' in page(fake)
    assert {t[0]: t[1] for t in targets(fake)}['compact: >= 64 pairs/s'] == '70.0 pairs/s'


def test_batch_timing_reports_rate_faults_and_path(tiny_checkpoint: Path) -> None:
    """bench_batches (scripts/allocator_check.py's inference side) on a real checkpoint:
    every field, the calls counted, a named refusal of an empty batch."""
    from acc_bringup.benchmarks.inference import bench_batches

    r = bench_batches(tiny_checkpoint, 'default', 2, seconds=0.0)
    assert r['batch'] == 2 and r['calls'] >= 3
    assert r['pairs_per_s'] > 0 and r['minor_faults_per_batch'] >= 0
    assert r['peak_rss_mib'] > 0
    assert r['path'] and r['allocator'].startswith('as the process had it')
    with pytest.raises(ValueError, match='bench_batches: batch 0'):
        bench_batches(tiny_checkpoint, 'default', 0, seconds=0.0)
