"""Renderer throughput: stereo pairs per second on one core at 224 x 224.

    .venv/bin/python bench/bench_render.py [--pairs 2000] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from acc_sim.render import SceneState, StereoRenderer, VehicleModel, WeatherName  # noqa: E402


def main() -> int:
    """Time every weather with noise and lens effects on."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--pairs', type=int, default=2000)
    ap.add_argument('--json')
    args = ap.parse_args()
    cv2.setNumThreads(1)
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    except (AttributeError, OSError):
        pass
    out = {}
    for vehicle in VehicleModel:
        for weather in WeatherName:
            r = StereoRenderer(vehicle=vehicle, weather=weather)
            rng = np.random.default_rng(0)
            states = [SceneState(1 + 24 * (i % 97) / 97, 0.3 * np.sin(i), 0.7 * i, 0.2)
                      for i in range(args.pairs)]
            r.render(states[0], rng)
            t0 = time.perf_counter()
            for s in states:
                r.render(s, rng)
            rate = args.pairs / (time.perf_counter() - t0)
            out[f'{vehicle.value}/{weather.value}'] = rate
            print(f'{vehicle.value:10s} {weather.value:15s} {rate:8.0f} pairs/s (one core)')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
