"""``replay_node``: publish a bag's sensor and ground-truth topics with their original stamps.

Publishes the camera images and infos, odometry, set speed and ground truth of a bag
(the contract's replay topics; estimates, commands and diagnostics are not replayed)
as recorded bytes, plus ``/clock`` at each frame's stamp. A frame is the pair of images
sharing a header stamp. In ``lockstep`` the node waits after each frame for the
``/perception/headway`` estimate with that stamp (or ``deadline_s``, counted as missed);
in ``realtime`` it paces by the recorded log times divided by ``rate``. Works on any
bag with the contract topics, whatever tool recorded it.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

from rclpy.node import Node

from acc_msgs_py import contract, convert
from acc_msgs_py.bag import BagReader, stamp_from_cdr
from acc_msgs_py.errors import BagError, ContractError
from acc_msgs_py.node_util import (
    Counter,
    MatchReporter,
    declare_dataclass,
    diagnostic_status,
    run_node,
)
from acc_sim import messages
from acc_sim.errors import SimError
from acc_sim.peers import MatchReports, StampWaiter, shut_down_when, wait_for_peers


@dataclass(frozen=True)
class ReplayParams:
    """Node parameters."""

    bag: str = ''
    mode: str = 'lockstep'
    rate: float = 1.0
    deadline_s: float = 30.0
    wait_for_nodes: tuple[str, ...] = field(default=())
    settle_s: float = 1.0
    startup_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        """Validate."""
        if not self.bag:
            raise SimError('parameter bag is required')
        if self.mode not in ('lockstep', 'realtime') or self.rate <= 0:
            raise SimError('mode must be lockstep or realtime and rate > 0')


DOCS = {'bag': 'bag directory to replay', 'mode': 'lockstep or realtime',
        'rate': 'realtime playback factor', 'deadline_s': 'lockstep wait per estimate [s]',
        'wait_for_nodes': 'nodes that must be up, with all their contract topics in the '
                          'graph, before playback',
        'settle_s': 'extra wall time after every peer has reported its endpoints matched '
                    '(a margin) [s]',
        'startup_timeout_s': 'how long to wait for those nodes [s]'}


class ReplayNode(Node):
    """Play a bag back onto the contract topics."""

    def __init__(self, **kwargs: Any) -> None:
        """Open the bag, create publishers, start playback in a thread."""
        super().__init__('replay_node', **kwargs)
        self.params = declare_dataclass(self, ReplayParams, DOCS)
        self.reader = BagReader(self.params.bag)
        self.pubs = {t.name: self.create_publisher(t.python_type(), t.name, t.qos.to_rclpy())
                     for t in contract.NODE_ENDPOINTS['replay_node'].publishes}
        self._estimates = StampWaiter()
        self.create_subscription(contract.HEADWAY.python_type(), contract.HEADWAY.name,
                                 self.on_headway, contract.HEADWAY.qos.to_rclpy())
        self._reports = MatchReports(self)
        self._matches = MatchReporter(self)
        self.rejections = Counter(self.get_logger())
        self.frames = 0
        self.missed = 0
        self.finished = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def on_headway(self, msg: Any) -> None:
        """Note an estimate's arrival."""
        try:
            self._estimates.post(convert.headway_from_msg(msg).stamp_ns, 0.0)
        except ContractError as exc:
            self.rejections.reject('headway', str(exc))

    def _run(self) -> None:
        try:
            wait_for_peers(self, self.params.wait_for_nodes, self.params.startup_timeout_s,
                           self.params.settle_s, self._stop, self._reports)
            self._play()
        except (SimError, BagError) as exc:
            self.get_logger().error(str(exc))
        finally:
            self.finished.set()

    def _play(self) -> None:
        names = {t.name for t in contract.REPLAY_TOPICS}
        images: dict[int, set[str]] = {}
        wall0, t0 = time.monotonic(), None
        lockstep = self.params.mode == 'lockstep'
        for topic, log_ns, data in self.reader.messages(names, raw=True):
            if self._stop.is_set():
                return
            if not lockstep:
                t0 = log_ns if t0 is None else t0
                target = wall0 + (log_ns - t0) / 1e9 / self.params.rate
                time.sleep(max(0.0, target - time.monotonic()))
            self.pubs[topic].publish(bytes(data))
            if topic not in (contract.LEFT_IMAGE.name, contract.RIGHT_IMAGE.name):
                continue
            stamp = stamp_from_cdr(contract.LEFT_IMAGE.msgtype, data)
            if stamp is None:
                continue
            sides = images.setdefault(stamp, set())
            sides.add(topic)
            if len(sides) < 2:
                continue
            del images[stamp]
            self.frames += 1
            if lockstep and self._estimates.wait(stamp, self.params.deadline_s, self._stop) is None:
                self.missed += 1
            self.pubs[contract.CLOCK.name].publish(messages.clock(stamp))
        diag = contract.DIAGNOSTICS.python_type()()
        diag.status = [diagnostic_status(contract.DIAG_REPLAY, 0, 'finished', {
            'frames': self.frames, 'missed_estimate_deadlines': self.missed,
            'bag_truncated': self.reader.truncated})]
        self.pubs[contract.DIAGNOSTICS.name].publish(diag)
        self.get_logger().info(f'replayed {self.frames} frames ({self.missed} missed)')

    def close(self) -> None:
        """Stop playback."""
        self._stop.set()
        self._thread.join(timeout=5.0)


def main(args: list[str] | None = None) -> int:
    """Run the replay node; it exits when the bag has been played."""
    def factory() -> ReplayNode:
        node = ReplayNode()
        shut_down_when(node.finished)
        return node

    return run_node(factory, 'Replay a bag\'s sensor topics (with /clock) for the perception '
                             'node.', args)


if __name__ == '__main__':
    raise SystemExit(main())
