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
from pathlib import Path
from typing import Any

from acc_bringup.summary import describe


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


def pipeline_overhead(waits: list[dict[str, Any]],
                      perception_diagnostics: list[dict[str, str]],
                      published: tuple[dict[int, int], dict[int, int]] | None = None,
                      ) -> dict[str, Any]:
    """The distributions [ms] (:func:`acc_bringup.summary.describe`) of: the estimate's
    wait and the command's wait, each minus that frame's inference time, and the
    inference time itself, over the frames
    whose estimate and inference time are both known. The first frame is left out (it
    may include the graph's first delivery on a new connection).

    With ``published`` (perception's and the controller's publication logs, stamp ->
    monotonic ns, :func:`acc_msgs_py.publish_log.read_publish_log`) and the frames'
    ``frame_mono_ns`` (the same clock), also ``estimate_published_above_inference_ms`` and
    ``command_published_above_inference_ms``: from the frame's publication to the
    estimate's and the command's, minus inference, without their delivery back to the
    simulator. The command still waits for the simulated clock, which the simulator
    publishes once the estimate has reached it (lockstep)."""
    inference: dict[int, float] = {}
    for row in perception_diagnostics:
        try:
            inference[_key(float(row['t']) * 1e9)] = float(row['inference_latency_s'])
        except (KeyError, ValueError):
            continue
    est, cmd, inf, est_pub, cmd_pub = [], [], [], [], []
    estimates, commands = published if published is not None else ({}, {})
    for w in waits[1:]:
        took = inference.get(_key(float(w['stamp_ns'])))
        if took is None or w.get('estimate_s') is None:
            continue
        inf.append(1e3 * took)
        est.append(1e3 * (float(w['estimate_s']) - took))
        if w.get('command_s') is not None:
            cmd.append(1e3 * (float(w['command_s']) - took))
        start, stamp = w.get('frame_mono_ns'), int(w['stamp_ns'])
        if start is None:
            continue
        if stamp in estimates:
            est_pub.append((estimates[stamp] - int(start)) / 1e6 - 1e3 * took)
        if w.get('command_s') is not None and stamp in commands:
            cmd_pub.append((commands[stamp] - int(start)) / 1e6 - 1e3 * took)
    out = {'estimate_above_inference_ms': describe(est),
           'command_above_inference_ms': describe(cmd),
           'inference_ms': describe(inf),
           'frames_joined': len(est), 'frames_logged': len(waits)}
    if published is not None:
        out.update(estimate_published_above_inference_ms=describe(est_pub),
                   command_published_above_inference_ms=describe(cmd_pub))
    return out
