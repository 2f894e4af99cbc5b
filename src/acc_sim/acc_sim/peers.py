"""Start-up and lockstep helpers shared by ``sim_node`` and ``replay_node``."""

from __future__ import annotations

import threading
import time
from typing import Any, Iterable

from acc_msgs_py import contract
from acc_sim.errors import SimError


RECORDER = 'recorder_node'


class MatchReports:
    """The latest matched-writer counts the recorder reported on ``/diagnostics``.

    Created in a node's constructor (the subscription's callback runs on the node's
    executor); read by the loop thread through :func:`not_ready`.
    """

    def __init__(self, node: Any) -> None:
        """Subscribe ``node`` to the diagnostics topic."""
        from acc_msgs_py.recorder_node import MATCH_STATUS, WRITERS_KEY

        self._status, self._key = MATCH_STATUS, WRITERS_KEY
        self._lock = threading.Lock()
        self._counts: dict[str, int] | None = None
        node.create_subscription(contract.DIAGNOSTICS.python_type(), contract.DIAGNOSTICS.name,
                                 self.on_diagnostics, contract.DIAGNOSTICS.qos.to_rclpy())

    def on_diagnostics(self, msg: Any) -> None:
        """Keep the counts of the newest recorder status (other statuses are ignored)."""
        for status in msg.status:
            if status.name != self._status:
                continue
            counts: dict[str, int] = {}
            for kv in status.values:
                if kv.key.startswith(self._key):
                    try:
                        counts[kv.key[len(self._key):]] = int(kv.value)
                    except ValueError:
                        continue
            with self._lock:
                self._counts = counts

    def counts(self) -> dict[str, int] | None:
        """Matched writers per resolved topic name; None before the first report."""
        with self._lock:
            return None if self._counts is None else dict(self._counts)


def not_ready(node: Any, names: Iterable[str],
              reports: MatchReports | None = None) -> list[str]:
    """What still keeps ``node`` from talking to the peers ``names``, as sentences.

    A peer is ready when it is in the graph and, if the contract lists its endpoints
    (:data:`acc_msgs_py.contract.NODE_ENDPOINTS`), the graph shows every one of them;
    ``node``'s own contract publishers and subscriptions must also have matched (same
    topic, compatible QoS) at least as many endpoints as the ready peers offer. With
    ``reports`` and the recorder among ``names``, the recorder must also have reported
    matching every writer that ``node`` and the other named peers have on each topic
    (peers matching each other is invisible to ``node``; this closes that gap for the
    one peer that must hear everything). An empty list means ready. Peers without a contract entry are checked by name only. Topic
    names go through ``node``'s own remapping rules, so a stack remapped consistently
    (the same ``-r`` rules for every node) is checked on its real names.
    """
    wanted = tuple(dict.fromkeys(names))
    present = set(node.get_node_names())
    problems = [f'{n} is not in the graph' for n in wanted if n not in present]
    need_subs: dict[str, int] = {}
    need_pubs: dict[str, int] = {}
    resolved = {t.name: node.resolve_topic_name(t.name) for t in contract.ALL_TOPICS}
    ours = set(resolved.values())
    for name in wanted:
        ends = contract.NODE_ENDPOINTS.get(name)
        if name not in present or ends is None:
            continue
        for kind, topics, lookup, need in (
                ('publish', ends.publishes, node.get_publishers_info_by_topic, need_pubs),
                ('subscribe to', ends.subscribes, node.get_subscriptions_info_by_topic,
                 need_subs)):
            for topic in topics:
                real = resolved[topic.name]
                need[real] = need.get(real, 0) + 1
                if name not in {info.node_name for info in lookup(real)}:
                    problems.append(f'{name} does not {kind} {real} yet')
    if reports is not None and RECORDER in wanted and RECORDER in present:
        problems += _recorder_gaps(node, wanted, resolved.values(), reports)
    for pub in node.publishers:
        got, want = pub.get_subscription_count(), need_subs.get(pub.topic_name, 0)
        if pub.topic_name in ours and got < want:
            problems.append(f'our {pub.topic_name} publisher matched {got} of {want} readers')
    for sub in node.subscriptions:
        got, want = sub.get_publisher_count(), need_pubs.get(sub.topic_name, 0)
        if sub.topic_name in ours and got < want:
            problems.append(f'our {sub.topic_name} subscription matched {got} of {want} writers')
    return problems


def _recorder_gaps(node: Any, wanted: tuple[str, ...], topics: Iterable[str],
                   reports: MatchReports) -> list[str]:
    counts = reports.counts()
    if counts is None:
        return [f'{RECORDER} has not reported its matched writers yet']
    writers = (set(wanted) | {node.get_name()}) - {RECORDER}
    gaps = []
    for real in dict.fromkeys(topics):
        want = sum(info.node_name in writers for info in node.get_publishers_info_by_topic(real))
        got = counts.get(real, 0)
        if got < want:
            gaps.append(f'{RECORDER} matched {got} of {want} writers on {real}')
    return gaps


def wait_for_peers(node: Any, names: Iterable[str], timeout_s: float, settle_s: float,
                   stop: threading.Event, reports: MatchReports | None = None) -> None:
    """Block until :func:`not_ready` is empty for ``names``, then ``settle_s`` more (for
    the peers to match each other's endpoints, which this node cannot see).

    Raises:
        SimError: if they are not ready within ``timeout_s``; the message lists what is
            missing.
    """
    wanted = tuple(names)
    if not wanted:
        return
    deadline = time.monotonic() + timeout_s
    while not stop.is_set():
        problems = not_ready(node, wanted, reports)
        if not problems:
            break
        if time.monotonic() > deadline:
            raise SimError(f'peers not ready after {timeout_s:g} s: {"; ".join(problems)}')
        time.sleep(0.05)
    time.sleep(settle_s)


class StampWaiter:
    """A stamp-keyed event: callbacks post stamps, a loop thread waits for one."""

    def __init__(self) -> None:
        """Create an empty waiter."""
        self._cond = threading.Condition()
        self._seen: dict[int, float] = {}

    def post(self, stamp_ns: int, value: float) -> None:
        """Record that ``stamp_ns`` arrived with ``value``."""
        with self._cond:
            self._seen[stamp_ns] = value
            self._cond.notify_all()

    def wait(self, stamp_ns: int, timeout_s: float, stop: threading.Event) -> float | None:
        """Wait for ``stamp_ns``; return its value, or None on timeout or stop."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while stamp_ns not in self._seen and not stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(min(left, 0.1))
            value = self._seen.pop(stamp_ns, None)
            for old in [s for s in self._seen if s < stamp_ns]:
                del self._seen[old]
            return value
