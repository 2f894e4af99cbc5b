"""The DDS overhead above inference, computed from the simulator's waits and
perception's per-pair inference times (a hand-made log against hand-computed figures)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from acc_bringup.latency import pipeline_overhead, read_waits


def test_overhead_is_the_wait_minus_that_frames_inference(tmp_path: Path) -> None:
    """Each frame's wait minus its own pair's inference time; the first frame, frames
    without an inference time and rows that cannot be read are left out."""
    stamps = [100_000_000 * k for k in range(1, 6)]
    waits = [{'stamp_ns': s, 'estimate_s': 0.020 + 0.001 * k,
              'command_s': (0.030 + 0.001 * k) if k % 2 else None}
             for k, s in enumerate(stamps)]
    log = tmp_path / 'latency.jsonl'
    log.write_text(''.join(json.dumps(w) + '\n' for w in waits) + '\n')
    diags = [{'t': f'{s / 1e9}', 'inference_latency_s': '0.018'} for s in stamps[:4]]
    diags.append({'t': 'bad', 'inference_latency_s': '0.018'})
    diags.append({'t': '0.5'})
    out = pipeline_overhead(read_waits(log), diags)
    assert out['frames_logged'] == 5 and out['frames_joined'] == 3     # frames 1, 2, 3
    est = out['estimate_above_inference_ms']
    assert est['count'] == 3
    assert est['median'] == pytest.approx(4.0) and est['max'] == pytest.approx(5.0)
    cmd = out['command_above_inference_ms']
    assert cmd['count'] == 2 and cmd['max'] == pytest.approx(15.0)   # frames 1 and 3
    assert out['inference_ms']['median'] == pytest.approx(18.0)


def test_no_frames_gives_empty_stats() -> None:
    out = pipeline_overhead([], [])
    assert out['estimate_above_inference_ms'] == {'count': 0}
    assert out['frames_joined'] == 0


def test_publication_times_are_timed_from_the_frames_publication() -> None:
    """With the nodes' publication logs: the estimate's and the command's publication,
    each from the frame's wall-clock start, minus inference; frames missing from a log
    are left out of that figure only."""
    t0 = 1_700_000_000_000_000_000
    stamps = [100_000_000 * k for k in range(1, 5)]
    waits = [{'stamp_ns': s, 'estimate_s': 0.030, 'command_s': 0.040 if k % 2 else None,
              'frame_mono_ns': t0 + k * 100_000_000} for k, s in enumerate(stamps)]
    diags = [{'t': f'{s / 1e9}', 'inference_latency_s': '0.020'} for s in stamps]
    # estimates published 25, 26, 27 ms after their frame; frame 3's is not logged
    estimates = {s: t0 + k * 100_000_000 + (25 + k) * 1_000_000
                 for k, s in enumerate(stamps) if k != 3}
    commands = {stamps[1]: t0 + 100_000_000 + 36_500_000,     # 36.5 ms after frame 1
                stamps[2]: t0 + 200_000_000 + 1_000_000}      # frame 2 has no tick: unused
    out = pipeline_overhead(waits, diags, ({s: {'returned': t} for s, t in estimates.items()},
                                           {s: {'returned': t} for s, t in commands.items()}))
    est = out['estimate_published_above_inference_ms']
    assert est['count'] == 2 and est['median'] == pytest.approx(6.5)   # frames 1, 2: 6, 7
    cmd = out['command_published_above_inference_ms']
    assert cmd['count'] == 1 and cmd['median'] == pytest.approx(16.5)
    # the waits back at the simulator are as before
    assert out['estimate_above_inference_ms']['median'] == pytest.approx(10.0)
    # no logs: no publication figures at all
    assert 'estimate_published_above_inference_ms' not in pipeline_overhead(waits, diags)



def test_latency_budget_splits_the_path_at_the_nodes_marks() -> None:
    """Each stage between its two marks, by hand; a frame without a stage's marks is left
    out of that stage only; the inference stage is checked against the node's figure."""
    from acc_bringup.latency import BUDGET_STAGES, latency_budget

    t0 = 5_000_000_000
    ms = 1_000_000
    stamps = [100 * ms * k for k in range(3)]
    waits = [{'stamp_ns': s, 'frame_mono_ns': t0 + 100 * ms * k,
              'image_called_mono_ns': t0 + 100 * ms * k + 1 * ms,
              'command_s': 0.04 if k == 1 else None}
             for k, s in enumerate(stamps)]
    # frame 1: every mark; frame 2: perception's only (no tick)
    estimates = {s: {'received': t0 + 100 * ms * k + 3 * ms,
                     'converted': t0 + 100 * ms * k + 4 * ms,
                     'taken': t0 + 100 * ms * k + 6 * ms,
                     'inferred': t0 + 100 * ms * k + 26 * ms,
                     'called': t0 + 100 * ms * k + 27 * ms,
                     'returned': t0 + 100 * ms * k + 28 * ms} for k, s in enumerate(stamps)}
    commands = {stamps[1]: {'received': t0 + 100 * ms + 29 * ms,
                            'solving': t0 + 100 * ms + 35 * ms,
                            'called': t0 + 100 * ms + 35 * ms + ms // 10,
                            'returned': t0 + 100 * ms + 36 * ms}}
    out = latency_budget(waits, estimates, commands,
                         {int(round(s / 1e3)): 19.5 for s in stamps})
    got = {row['stage']: row for row in out['stages']}
    assert list(got) == [stage.label for stage in BUDGET_STAGES]
    want = [1, 2, 1, 2, 20, 1, 1]          # the estimate's path, frames 1 and 2
    for stage, value in zip(BUDGET_STAGES[:7], want, strict=True):
        assert got[stage.label]['count'] == 2 and got[stage.label]['median'] == pytest.approx(value)
    for stage, value in zip(BUDGET_STAGES[7:], [2, 6, 0.1, 0.9], strict=True):
        assert got[stage.label]['count'] == 1 and got[stage.label]['median'] == pytest.approx(value)
    # frame 0 is left out; the stages of the estimate's path add up to its publication
    # (every frame has the same stage times here, so their medians add up too)
    assert sum(got[stage.label]['median'] for stage in BUDGET_STAGES[:7]) \
        == pytest.approx((estimates[stamps[1]]['returned'] - waits[1]['frame_mono_ns']) / ms)
    # a command line whose command never came back to the simulator is left out, as in
    # pipeline_overhead
    lost = [dict(w, command_s=None) for w in waits]
    assert all(row['count'] == 0
               for row in latency_budget(lost, estimates, commands)['stages'][7:])
    assert out['inference_mark_minus_reported_ms']['median'] == pytest.approx(0.5)
    # no node marks: only the simulator's own stage
    empty = latency_budget(waits, {}, {})
    assert [row['count'] for row in empty['stages']] == [2] + [0] * 10
    assert 'inference_mark_minus_reported_ms' not in empty
