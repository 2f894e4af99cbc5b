"""``acc bench`` entries of the pipeline around the models: the renderer, dataset
generation, bag writing, the DDS graph's overhead and the batch.

* ``render``: stereo pairs per second of the renderer on one core (noise and lens
  effects on), per vehicle and weather, on the default and the long-range rig.
* ``dataset``: ``acc dataset``'s throughput (render, label, write) with its worker
  processes.
* ``bag``: frames per second and MB/s of :class:`~acc_msgs_py.bag.BagWriter` writing a
  simulated frame's messages (serialised once beforehand), against writing the same
  bytes to a plain file: the baseline in the same run.
* ``dds``: a lockstep run of the ``step`` scenario (``--quick``: ``short``) over DDS
  (simulator, perception and controller as separate processes, and the recorder): what
  the graph adds above inference (:mod:`acc_bringup.latency`); the baseline in the same
  run is the round trip of the same image pair between bare rclpy processes
  (:mod:`.dds_floor`).
* ``batch``: wall time of ``acc batch`` for one controller and condition (56 WLTC cases
  of 30 s; ``--quick``: 2).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any


def bench_render(quick: bool) -> dict[str, Any]:
    """Pairs per second per vehicle, weather and rig, one core."""
    import cv2
    import numpy as np

    from acc_sim.camera import RIGS
    from acc_sim.render import SceneState, StereoRenderer, VehicleModel, WeatherName

    cv2.setNumThreads(1)
    pairs = 60 if quick else 1000
    combos = ([(VehicleModel.SEDAN, WeatherName.CLEAR_NOON)] if quick else
              [(v, w) for v in VehicleModel for w in WeatherName])
    out: dict[str, Any] = {'pairs_per_combination': pairs}
    for rig_name in ('default', 'long_range'):
        rates = {}
        for vehicle, weather in combos:
            r = StereoRenderer(RIGS[rig_name], vehicle=vehicle, weather=weather)
            rng = np.random.default_rng(0)
            states = [SceneState(1 + 24 * (i % 97) / 97, 0.3 * np.sin(i), 0.7 * i, 0.2)
                      for i in range(pairs)]
            r.render(states[0], rng)
            t0 = time.perf_counter()
            for s in states:
                r.render(s, rng)
            rates[f'{vehicle.value}/{weather.value}'] = pairs / (time.perf_counter() - t0)
        out[rig_name] = rates
    return out


def bench_dataset(quick: bool) -> dict[str, Any]:
    """``acc dataset`` samples per second (the default rig, its worker processes)."""
    from acc_sim.datagen import DatasetSpec, generate

    count = 256 if quick else 4096
    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        generate(Path(tmp) / 'ds', DatasetSpec(count=count, seed=99), workers=workers)
        wall = time.perf_counter() - t0
    return {'samples': count, 'workers': workers, 'wall_s': wall,
            'samples_per_s': count / wall}


def bench_bag(quick: bool) -> dict[str, Any]:
    """BagWriter against a plain file write of the same serialised bytes."""
    from rclpy.serialization import serialize_message

    from acc_msgs_py.bag import BagWriter
    from acc_sim import messages
    from acc_sim.scenario import load_scenario
    from acc_sim.simcore import SimCore

    frames = 30 if quick else 300
    core = SimCore(load_scenario('short'))
    batch = []
    for _ in range(min(frames, 20)):          # 20 distinct frames, written round robin
        frame = core.frame()
        batch.append([(topic.name, frame.stamp_ns, serialize_message(msg))
                      for topic, msg in messages.frame_messages(frame, core.rig)])
        core.advance()
    size = sum(len(d) for _n, _s, d in batch[0])
    with tempfile.TemporaryDirectory() as tmp:
        writer = BagWriter(Path(tmp) / 'bag')
        t0 = time.perf_counter()
        for k in range(frames):
            for name, stamp, data in batch[k % len(batch)]:
                writer.write(name, stamp + k, data)
        writer.close()
        bag_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        with open(Path(tmp) / 'raw.bin', 'wb') as f:
            for k in range(frames):
                for _name, _stamp, data in batch[k % len(batch)]:
                    f.write(data)
        raw_s = time.perf_counter() - t0
    mb = frames * size / 1e6
    return {'frames': frames, 'bytes_per_frame': size,
            'bag_frames_per_s': frames / bag_s, 'bag_mb_per_s': mb / bag_s,
            'raw_file_mb_per_s': mb / raw_s, 'bag_vs_raw': raw_s / bag_s}


DDS_SCENARIO = 'step'
"""The full bench's DDS run: 600 frames and 120 control ticks, enough for a p99 of each
(``short``, which ``--quick`` runs, has 40 frames and 7 ticks)."""


BENCH_FIFO_PRIORITY = 10
"""The SCHED_FIFO priority of the DDS section's real-time runs (``acc run
--realtime-priority``): any will do where no other real-time work runs."""


def _dds_run(executor: str | None, scenario_name: str,
             realtime_priority: int = 0) -> dict[str, Any]:
    """One lockstep DDS run of ``scenario_name``: the summary's overhead above inference."""
    from acc_bringup.run import run_dds, write_scenario_file
    from acc_sim.scenario import load_scenario

    scenario = load_scenario(scenario_name)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run'
        scenario_file = write_scenario_file(scenario, out)
        t0 = time.perf_counter()
        summary = run_dds(scenario, scenario_file, out, checkpoint=None, mode='lockstep',
                          echo=False, executor=executor, realtime_priority=realtime_priority)
        wall = time.perf_counter() - t0
    overhead = dict(summary.get('dds_overhead', {}))
    overhead.update(scenario=scenario_name, frames=summary['samples'], wall_s=wall,
                    processes=['sim_node', 'perception_node', 'controller_node',
                               'recorder_node'])
    return overhead


def bench_dds(quick: bool) -> dict[str, Any]:
    """The nodes with their default executor, and (``events``, left out with ``quick``)
    the same run with every node in rclpy's EventsExecutor, one after the other in the
    same call; ``realtime`` (left out with ``quick``, or where this machine refuses
    SCHED_FIFO): both runs again with every node under SCHED_FIFO (``acc run
    --realtime-priority``); ``floor``: the baseline of bare rclpy
    processes (:mod:`.dds_floor`, a third reading the images as the recorder does) per
    executor, in the same call."""
    from acc_bringup.benchmarks.dds_floor import bench_dds_floor
    from acc_bringup.errors import RunError
    from acc_bringup.run import check_realtime
    from acc_msgs_py.node_util import EXECUTORS

    scenario = 'short' if quick else DDS_SCENARIO
    overhead = _dds_run(None, scenario)
    overhead.update(executor=EXECUTORS[0],
                    events='skipped with --quick' if quick else _dds_run('events', scenario))
    realtime: dict[str, Any] = {'priority': BENCH_FIFO_PRIORITY}
    try:
        if quick:
            raise RunError('skipped with --quick')
        check_realtime(BENCH_FIFO_PRIORITY)    # what each run checks, the ladder's top
    except RunError as exc:
        realtime['skipped'] = str(exc)
    else:
        realtime['runs'] = {e: _dds_run(e, scenario, BENCH_FIFO_PRIORITY) for e in EXECUTORS}
    overhead['realtime'] = realtime
    frames = 50 if quick else 200
    floor: dict[str, Any] = {}
    for executor in EXECUTORS:
        try:
            floor[executor] = bench_dds_floor(executor, frames, listeners=1)
        except RunError as exc:     # the graph's runs above are kept
            floor[executor] = {'error': str(exc)}
    overhead['floor'] = floor
    return overhead


def bench_batch(quick: bool) -> dict[str, Any]:
    """Wall time of ``acc batch`` (one controller, one condition, no bags)."""
    from acc_bringup.batch import BatchSpec, generate_cases, run_batch

    cases, duration = (2 if quick else 56), 30.0
    workers = os.cpu_count() or 1
    tmp = Path(tempfile.mkdtemp(prefix='acc-bench-batch-'))
    try:
        t0 = time.perf_counter()
        files, label = generate_cases(tmp, count=cases, source='wltc', seed=1,
                                      duration_s=duration)
        spec = BatchSpec(tuple(files), ('safe',), ('in_distribution',), source=label,
                         keep_bags=False)
        results = run_batch(spec, tmp, workers=workers)
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    sim_s = sum(r['frames'] for r in results['cases']) * 0.1
    return {'cases': cases, 'case_duration_s': duration, 'source': label,
            'controller': 'safe', 'condition': 'in_distribution', 'workers': workers,
            'threads_per_worker': 1, 'wall_s': wall, 'simulated_s': sim_s,
            'simulated_per_wall': sim_s / wall}
