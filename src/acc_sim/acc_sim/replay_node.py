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
from typing import Any, NoReturn

from rclpy.node import Node

from acc_msgs_py import contract, convert
from acc_msgs_py.bag import BagReader
from acc_msgs_py.endpoint_audit import EndpointAudit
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
from acc_sim.loop import run_loop
from acc_sim.peers import MatchReports, StampWaiter, shut_down_when, wait_for_peers
from acc_sim.replay import BagFrames, ReplayFrame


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
        self.replayed_ns = 0
        """The newest frame stamp replayed: the stamp of the endpoint audit's status."""
        self.endpoint_audit = EndpointAudit(self, self.pubs[contract.DIAGNOSTICS.name],
                                            stamp_ns=lambda: self.replayed_ns)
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
        source = BagFrames(self.reader.messages(names, raw=True))
        lockstep = self.params.mode == 'lockstep'
        # a replayed frame perception rejects is counted, not fatal: strict=False
        if run_loop(source, _ReplayHooks(self, source, lockstep), lockstep=lockstep,
                    strict=False, should_stop=self._stop.is_set) is None:
            return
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


class _ReplayHooks:
    """:class:`~acc_sim.loop.LoopHooks` for a bag: publish its bytes, wait for estimates."""

    def __init__(self, node: ReplayNode, source: BagFrames, lockstep: bool) -> None:
        self.node, self.source, self.lockstep = node, source, lockstep
        self._wall0 = time.monotonic()
        self._t0: int | None = None

    def frame(self, frame: ReplayFrame) -> None:
        n = self.node
        for topic, log_ns, data in frame.messages:
            if n._stop.is_set():
                return
            if not self.lockstep:    # pace by the recorded log times
                self._t0 = log_ns if self._t0 is None else self._t0
                target = self._wall0 + (log_ns - self._t0) / 1e9 / n.params.rate
                time.sleep(max(0.0, target - time.monotonic()))
            n.pubs[topic].publish(data)
        n.frames += frame.complete

    def clock(self, stamp_ns: int) -> None:
        self.node.replayed_ns = stamp_ns
        if not self.source.done and self.source.frame().complete:
            self.node.pubs[contract.CLOCK.name].publish(messages.clock(stamp_ns))

    def estimate(self, frame: ReplayFrame) -> bool:
        n = self.node
        if not frame.complete:
            return True
        if n._estimates.wait(frame.stamp_ns, n.params.deadline_s, n._stop) is not None:
            return True
        n.missed += 1
        return False

    def command(self, frame: ReplayFrame) -> float | None:
        return None

    def latest_command(self, frame: ReplayFrame) -> float | None:
        return None

    def status(self, frame: ReplayFrame) -> None:
        pass

    def finished(self, outcome: str) -> None:
        pass


def main(args: list[str] | None = None) -> NoReturn:
    """Run the replay node; it exits when the bag has been played."""
    def factory() -> ReplayNode:
        node = ReplayNode()
        shut_down_when(node.finished)
        return node

    run_node(factory, 'Replay a bag\'s sensor topics (with /clock) for the perception '
                      'node.', args)


if __name__ == '__main__':
    main()
