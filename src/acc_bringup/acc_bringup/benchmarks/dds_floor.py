"""``acc bench`` DDS baseline: what rclpy and DDS alone cost for one frame's round trip.

The ``dds`` entry measures the whole graph above inference. This baseline, measured in
the same call, is the part no node code can remove on this machine: two bare rclpy
processes on an isolated domain, the contract's image topics and QoS, and the same
message conversions as the graph (:mod:`acc_msgs_py.convert`).

* ``ping`` publishes a frame's stereo pair (224x224 rgb8, as the simulator does) and
  waits for the reply, with its executor spinning in a second thread as the simulator's
  does; it times publish -> reply received.
* ``echo`` converts both images to arrays and pairs them by stamp as perception does
  (its :class:`~acc_perception.pairing.StereoPairer`) and, once it holds the pair,
  publishes a headway estimate on the contract's estimate topic.
* ``listen`` (optional) subscribes to the images and drops them, as a third reader
  such as the recorder would.

Like the nodes (:class:`~acc_msgs_py.endpoint_audit.EndpointAudit`), these processes
drop rclpy's default incompatible-QoS and incompatible-type handlers, which would
otherwise take part in every wait of the executor.

The figure is the round trip [ms], median and p99, per executor: the graph's
``estimate_above_inference_ms`` minus it is what the nodes themselves add.
"""

from __future__ import annotations

import functools
import json
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from acc_bringup.errors import RunError

ROLES = ('ping', 'echo', 'listen')
WARMUP_FRAMES = 5
"""Frames published before timing starts (the first deliveries on new connections). A
reply lost among them is counted apart (``warmup_lost``): each side of a DDS connection
matches the other on its own, so the ping can see the echo's reply publisher before the
echo sees the ping's subscription, and a reply sent then reaches nobody. ``lost`` counts
the timed frames only."""
FRAME_PERIOD_S = 0.02
"""Pause between frames, so each round trip starts from idle processes."""
REPLY_TIMEOUT_S = 2.0
"""How long the ping waits for one frame's reply before counting it lost."""
DISCOVERY_TIMEOUT_S = 30.0
"""How long the ping waits for its readers and the echo to match."""
POLL_S = 0.01
"""How often the ping's discovery wait looks at the match counts (and a stop request);
a frame's reply is waited for on an event, not polled."""


def _make_node() -> Any:
    """The benchmark's node (rclpy's Node, imported only in the child processes)."""
    from rclpy.node import Node

    from acc_msgs_py import contract
    from acc_msgs_py.convert import (
        HeadwayEstimate,
        headway_to_msg,
        image_to_rgb,
        rgb_to_image,
        stamp_to_ns,
    )
    from acc_msgs_py.endpoint_audit import strip_default_handlers
    from acc_perception.pairing import StereoPairer

    class FloorNode(Node):
        """One role: ``ping``, ``echo`` or ``listen`` (parameter ``role``)."""

        def __init__(self) -> None:
            super().__init__('acc_bench_floor')
            self.role = str(self.declare_parameter('role', 'echo').value)
            if self.role not in ROLES:
                raise RunError(f'dds_floor: role must be one of {", ".join(ROLES)}, '
                               f'got {self.role!r}')
            self.frames = int(self.declare_parameter('frames', 200).value)
            self.readers = int(self.declare_parameter('readers', 1).value)
            self.out = Path(str(self.declare_parameter('out', 'dds_floor.json').value))
            self.finished = threading.Event()
            self.error: str | None = None
            self._closing = threading.Event()
            self._worker: threading.Thread | None = None
            images = (contract.LEFT_IMAGE, contract.RIGHT_IMAGE)
            reply = contract.HEADWAY
            if self.role == 'echo':
                self._reply_pub = self.create_publisher(reply.python_type(), reply.name,
                                                        reply.qos.to_rclpy())
                self._pairer: StereoPairer[Any] = StereoPairer()
                for topic, side in zip(images, ('left', 'right'), strict=True):
                    self.create_subscription(topic.python_type(), topic.name,
                                             functools.partial(self._on_image, side=side),
                                             topic.qos.to_rclpy())
            elif self.role == 'listen':
                for topic in images:
                    self.create_subscription(topic.python_type(), topic.name,
                                             lambda _m: None, topic.qos.to_rclpy())
            else:
                self._got = threading.Event()
                self._waiting = 0
                self._reply_sub = self.create_subscription(
                    reply.python_type(), reply.name, self._on_reply, reply.qos.to_rclpy())
                self._image_pubs = [self.create_publisher(t.python_type(), t.name,
                                                          t.qos.to_rclpy()) for t in images]
                self._worker = threading.Thread(target=self._ping, name='dds_floor_ping',
                                                daemon=True)
            # the nodes' executors carry no per-endpoint event handlers (EndpointAudit
            # looks at the graph instead): neither do these
            for end in (*self.publishers, *self.subscriptions):
                strip_default_handlers(end, self)
            if self._worker is not None:
                self._worker.start()

        def _on_image(self, msg: Any, side: str) -> None:
            # as perception converts and pairs each image (its worker takes the pair)
            self._pairer.add(side, stamp_to_ns(msg.header.stamp), image_to_rgb(msg))
            pair = self._pairer.take(timeout_s=0.0)
            if pair is not None:
                self._reply_pub.publish(headway_to_msg(HeadwayEstimate(pair.stamp_ns, 10.0,
                                                                       0.1)))

        def _on_reply(self, msg: Any) -> None:
            if stamp_to_ns(msg.header.stamp) == self._waiting:
                self._got.set()

        def _wait(self, ready: Callable[[], bool], timeout_s: float) -> bool:
            """Wait until ``ready()``, in slices; False on a timeout or a stop."""
            deadline = time.monotonic() + timeout_s
            while not self._closing.is_set():
                if ready():
                    return True
                if time.monotonic() > deadline:
                    return False
                time.sleep(POLL_S)
            return False

        def _ping(self) -> None:
            try:
                self._ping_frames()
            except Exception as exc:  # noqa: BLE001 - reported in the output file
                self.error = f'{type(exc).__name__}: {exc}'
                self.out.write_text(json.dumps({'error': self.error}))
            finally:
                self.finished.set()

        def _ping_frames(self) -> None:
            from acc_bringup.summary import describe

            pubs = self._image_pubs

            def matched() -> bool:
                return (min(p.get_subscription_count() for p in pubs) >= self.readers
                        and self._reply_sub.get_publisher_count() >= 1)

            if not self._wait(matched, DISCOVERY_TIMEOUT_S):
                if self._closing.is_set():
                    return
                counts = [p.get_subscription_count() for p in pubs]
                raise RunError(f'not matched within {DISCOVERY_TIMEOUT_S:g} s: image readers '
                               f'{counts} of {self.readers}, echo replies '
                               f'{self._reply_sub.get_publisher_count()} of 1')
            rgb = np.random.default_rng(0).integers(0, 256, (224, 224, 3), dtype=np.uint8)
            trips: list[float] = []
            lost = warmup_lost = 0
            for i in range(self.frames + WARMUP_FRAMES):
                stamp = (i + 1) * 100_000_000
                msgs = [rgb_to_image(rgb, stamp_ns=stamp, frame_id=f) for f in ('l', 'r')]
                self._waiting = stamp
                self._got.clear()
                t0 = time.perf_counter()
                for pub, msg in zip(pubs, msgs, strict=True):
                    pub.publish(msg)
                if not self._got.wait(REPLY_TIMEOUT_S):
                    if i >= WARMUP_FRAMES:
                        lost += 1
                    else:
                        warmup_lost += 1
                    if self._closing.is_set():
                        return
                    continue
                if i >= WARMUP_FRAMES:
                    trips.append((time.perf_counter() - t0) * 1e3)
                if self._closing.wait(FRAME_PERIOD_S):
                    return
            self.out.write_text(json.dumps({'round_trip_ms': describe(trips), 'lost': lost,
                                            'warmup_lost': warmup_lost}))

        def close(self) -> None:
            """Stop the ping's thread before rclpy shuts down."""
            self._closing.set()
            if self._worker is not None:
                self._worker.join()

    return FloorNode()


def main(argv: list[str] | None = None) -> NoReturn:
    """One role of the floor benchmark (started by :func:`bench_dds_floor`), as a node
    under :func:`acc_msgs_py.node_util.run_node`: parameters ``role``, ``frames``,
    ``readers``, ``out`` and ``executor``. The ping exits when its frames are done
    (status 1 if it failed)."""
    from acc_msgs_py.node_util import run_node
    from acc_sim.peers import shut_down_when

    def factory() -> Any:
        node = _make_node()
        if node.role == 'ping':
            shut_down_when(node.finished, linger_s=0.0)
        return node

    run_node(factory, 'acc bench: the DDS floor baseline (one role)', argv,
             final_status=lambda node: 1 if node.error is not None else 0)


def bench_dds_floor(executor: str, frames: int, listeners: int = 0) -> dict[str, Any]:
    """Round trips of ``frames`` stereo pairs between bare processes (``listeners``
    extra image readers), with every process in ``executor``.

    Raises:
        RunError: when the ping fails, a process dies or the run overruns its bound.
    """
    from acc_bringup.launcher import Graph

    bound_s = (DISCOVERY_TIMEOUT_S + 30.0
               + (frames + WARMUP_FRAMES) * (REPLY_TIMEOUT_S + FRAME_PERIOD_S))
    with tempfile.TemporaryDirectory() as tmp:
        graph = Graph(Path(tmp))
        out = Path(tmp) / 'ping.json'

        def role(name: str, *params: str) -> list[str]:
            return ['--ros-args', '-p', f'role:={name}', '-p', f'executor:={executor}',
                    *[a for p in params for a in ('-p', p)]]

        try:
            graph.start_module('echo', __name__, role('echo'))
            for k in range(listeners):
                graph.start_module(f'listen{k}', __name__, role('listen'))
            ping = graph.start_module('ping', __name__, role(
                'ping', f'frames:={frames}', f'readers:={1 + listeners}', f'out:={out}'))
            deadline = time.monotonic() + bound_s
            while ping.popen.poll() is None:
                dead = graph.dead(exclude=('ping',))
                if dead is not None:
                    raise RunError(f'dds_floor: {dead.name} exited with status '
                                   f'{dead.popen.returncode}:\n{dead.tail()}')
                if time.monotonic() > deadline:
                    raise RunError(f'dds_floor: the ping overran {bound_s:.0f} s:\n'
                                   f'{ping.tail()}')
                try:
                    ping.popen.wait(timeout=0.2)
                except subprocess.TimeoutExpired:
                    pass
            result: dict[str, Any] = json.loads(out.read_text()) if out.exists() else {}
            if ping.popen.returncode != 0 or 'round_trip_ms' not in result:
                raise RunError(f'dds_floor: the ping exited with status '
                               f'{ping.popen.returncode} ({result.get("error", "no result")})'
                               f':\n{ping.tail()}')
        finally:
            graph.stop()
    result.update(executor=executor, frames=frames, processes=2 + listeners)
    return result


if __name__ == '__main__':
    main(sys.argv)
