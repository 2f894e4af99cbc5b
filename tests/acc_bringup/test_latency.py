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
