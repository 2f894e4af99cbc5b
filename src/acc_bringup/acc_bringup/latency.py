"""What DDS and the nodes add to a lockstep run's control loop, above inference.

In lockstep the simulator publishes a frame (images, odometry, truth), waits for that
frame's estimate and, on a control tick, for its command; ``sim_node``'s
``latency_log`` records both waits in wall-clock seconds from the moment it starts
publishing the frame. Perception reports each pair's own inference time
(``inference_latency_s`` in its diagnostics, stamped with the pair). The difference is
what the graph costs on top of the network: serialising and delivering the images,
converting them, delivering the estimate to the simulator, and on a tick the
controller's wake-up, solve and the command's delivery. Three processes take part
(simulator, perception, controller; the recorder listens too), all on this machine.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np


def read_waits(path: Path | str) -> list[dict[str, Any]]:
    """The simulator's per-frame waits (``latency_log`` JSON lines)."""
    rows = []
    for line in Path(path).read_text().splitlines():
        if line.strip():
            rows.append(json.loads(line))
    return rows


def _key(stamp_ns: float) -> int:
    """Stamps to microseconds: the bag's diagnostics carry them as float seconds."""
    return int(round(stamp_ns / 1e3))


def _stats_ms(values: list[float]) -> dict[str, float | int]:
    arr = np.array([v for v in values if math.isfinite(v)], float) * 1e3
    if arr.size == 0:
        return {'count': 0}
    return {'count': int(arr.size), 'median_ms': float(np.median(arr)),
            'p99_ms': float(np.percentile(arr, 99)), 'max_ms': float(arr.max())}


def pipeline_overhead(waits: list[dict[str, Any]],
                      perception_diagnostics: list[dict[str, str]]) -> dict[str, Any]:
    """Median, p99 and max [ms] of: the estimate's wait and the command's wait, each
    minus that frame's inference time, and the inference time itself, over the frames
    whose estimate and inference time are both known. The first frame is left out (it
    may include the graph's first delivery on a new connection)."""
    inference: dict[int, float] = {}
    for row in perception_diagnostics:
        try:
            inference[_key(float(row['t']) * 1e9)] = float(row['inference_latency_s'])
        except (KeyError, ValueError):
            continue
    est, cmd, inf = [], [], []
    for w in waits[1:]:
        took = inference.get(_key(float(w['stamp_ns'])))
        if took is None or w.get('estimate_s') is None:
            continue
        inf.append(took)
        est.append(float(w['estimate_s']) - took)
        if w.get('command_s') is not None:
            cmd.append(float(w['command_s']) - took)
    return {'estimate_above_inference': _stats_ms(est),
            'command_above_inference': _stats_ms(cmd),
            'inference': _stats_ms(inf),
            'frames_joined': len(est), 'frames_logged': len(waits)}
