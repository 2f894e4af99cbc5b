"""``acc bench`` DDS baseline: what rclpy and DDS alone cost for one frame's round trip.

The ``dds`` entry measures the whole graph above inference. This baseline, measured in
the same call, is the part no node code can remove on this machine: two bare rclpy
processes on an isolated domain, the contract's image topics and QoS, and the same
message conversions as the graph (:mod:`acc_msgs_py.convert`).

* ``ping`` publishes a frame's stereo pair (224x224 rgb8, as the simulator does) and
  waits for the reply, with its executor spinning in a second thread as the simulator's
  does; it times publish -> reply received.
* ``echo`` converts both images to arrays as perception does and, once it holds the
  pair, publishes a headway estimate on the contract's estimate topic.
* ``listen`` (optional) subscribes to the images and drops them, as a third reader
  such as the recorder would.

The figure is the round trip [ms], median and p99, per executor: the graph's
``estimate_above_inference_ms`` minus it is what the nodes themselves add.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from acc_msgs_py.node_util import EXECUTORS, StopRequest, spin_until_stopped

ROLES = ('ping', 'echo', 'listen')
WARMUP_FRAMES = 5
"""Frames published before timing starts (the first deliveries on new connections)."""
FRAME_PERIOD_S = 0.02
"""Pause between frames, so each round trip starts from idle processes."""
REPLY_TIMEOUT_S = 2.0


def _echo(node: Any) -> None:
    from acc_msgs_py import contract
    from acc_msgs_py.convert import HeadwayEstimate, headway_to_msg, image_to_rgb, stamp_to_ns

    pub = node.create_publisher(contract.HEADWAY.python_type(), contract.HEADWAY.name,
                                contract.HEADWAY.qos.to_rclpy())
    held: dict[int, set[str]] = {}

    def on_image(msg: Any, side: str) -> None:
        image_to_rgb(msg)
        stamp = stamp_to_ns(msg.header.stamp)
        sides = held.setdefault(stamp, set())
        sides.add(side)
        if len(sides) == 2:
            del held[stamp]
            pub.publish(headway_to_msg(HeadwayEstimate(stamp, 10.0, 0.1)))

    for topic, side in ((contract.LEFT_IMAGE, 'left'), (contract.RIGHT_IMAGE, 'right')):
        node.create_subscription(topic.python_type(), topic.name,
                                 lambda m, s=side: on_image(m, s), topic.qos.to_rclpy())


def _listen(node: Any) -> None:
    from acc_msgs_py import contract

    for topic in (contract.LEFT_IMAGE, contract.RIGHT_IMAGE):
        node.create_subscription(topic.python_type(), topic.name, lambda _m: None,
                                 topic.qos.to_rclpy())


def _ping(node: Any, frames: int, readers: int, out: Path, stop: Any) -> threading.Thread:
    """Start the timing thread (the main thread spins, as the simulator's does); it
    writes ``out`` and then requests the stop."""
    from acc_bringup.summary import describe
    from acc_msgs_py import contract
    from acc_msgs_py.convert import rgb_to_image, stamp_to_ns

    got = threading.Event()
    waiting = [0]

    def on_reply(msg: Any) -> None:
        if stamp_to_ns(msg.header.stamp) == waiting[0]:
            got.set()

    node.create_subscription(contract.HEADWAY.python_type(), contract.HEADWAY.name,
                             on_reply, contract.HEADWAY.qos.to_rclpy())
    pubs = [node.create_publisher(t.python_type(), t.name, t.qos.to_rclpy())
            for t in (contract.LEFT_IMAGE, contract.RIGHT_IMAGE)]

    def run() -> None:
        try:
            deadline = time.monotonic() + 30.0
            while (min(p.get_subscription_count() for p in pubs) < readers
                   or node.count_publishers(contract.HEADWAY.name) < 1):
                if time.monotonic() > deadline:
                    out.write_text(json.dumps({'error': 'the echo process did not appear'}))
                    return
                time.sleep(0.05)
            rgb = np.random.default_rng(0).integers(0, 256, (224, 224, 3), dtype=np.uint8)
            trips: list[float] = []
            lost = 0
            for i in range(frames + WARMUP_FRAMES):
                stamp = (i + 1) * 100_000_000
                msgs = [rgb_to_image(rgb, stamp_ns=stamp, frame_id=f) for f in ('l', 'r')]
                waiting[0] = stamp
                got.clear()
                t0 = time.perf_counter()
                for pub, msg in zip(pubs, msgs, strict=True):
                    pub.publish(msg)
                if not got.wait(REPLY_TIMEOUT_S):
                    lost += 1
                    continue
                if i >= WARMUP_FRAMES:
                    trips.append((time.perf_counter() - t0) * 1e3)
                time.sleep(FRAME_PERIOD_S)
            out.write_text(json.dumps({'round_trip_ms': describe(trips), 'lost': lost}))
        finally:
            stop.requested = True

    worker = threading.Thread(target=run, name='dds_floor_ping', daemon=True)
    worker.start()
    return worker


def main(argv: list[str] | None = None) -> None:
    """One role of the floor benchmark (started by :func:`bench_dds_floor`); every
    role spins in :func:`acc_msgs_py.node_util.spin_until_stopped`, as the nodes do."""
    ap = argparse.ArgumentParser(prog='python -m acc_bringup.benchmarks.dds_floor')
    ap.add_argument('role', choices=ROLES)
    ap.add_argument('--executor', choices=EXECUTORS, default=EXECUTORS[0])
    ap.add_argument('--frames', type=int, default=200)
    ap.add_argument('--readers', type=int, default=1)
    ap.add_argument('--out', type=Path, default=Path('dds_floor.json'))
    a = ap.parse_args(argv)
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import try_shutdown

    stop = StopRequest()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f'acc_bench_floor_{a.role}')
    worker = None
    if a.role == 'echo':
        _echo(node)
    elif a.role == 'listen':
        _listen(node)
    else:
        worker = _ping(node, a.frames, a.readers, a.out, stop)
    try:
        spin_until_stopped(node, stop, a.executor)
    finally:
        if worker is not None:
            worker.join(timeout=REPLY_TIMEOUT_S + 1.0)
        node.destroy_node()
        try_shutdown()


def bench_dds_floor(executor: str, frames: int, listeners: int = 0) -> dict[str, Any]:
    """Round trips of ``frames`` stereo pairs between bare processes (``listeners``
    extra image readers), with every process in ``executor``."""
    from acc_bringup.launcher import Graph

    with tempfile.TemporaryDirectory() as tmp:
        graph = Graph(Path(tmp))
        out = Path(tmp) / 'ping.json'
        try:
            graph.start_module('echo', __name__, ['echo', '--executor', executor])
            for k in range(listeners):
                graph.start_module(f'listen{k}', __name__, ['listen', '--executor', executor])
            ping = graph.start_module('ping', __name__, [
                'ping', '--executor', executor, '--frames', str(frames),
                '--readers', str(1 + listeners), '--out', str(out)])
            ping.popen.wait(timeout=60.0 + frames * (REPLY_TIMEOUT_S + FRAME_PERIOD_S))
            if ping.popen.returncode != 0 or not out.exists():
                from acc_bringup.errors import RunError
                raise RunError(f'dds_floor ping exited with status {ping.popen.returncode}:'
                               f'\n{ping.tail()}')
            result: dict[str, Any] = json.loads(out.read_text())
            if 'error' in result:
                from acc_bringup.errors import RunError
                raise RunError(f'dds_floor: {result["error"]}')
        finally:
            graph.stop()
    result.update(executor=executor, frames=frames, processes=2 + listeners)
    return result


if __name__ == '__main__':
    main(sys.argv[1:])
