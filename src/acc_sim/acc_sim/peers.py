"""Start-up and lockstep helpers shared by ``sim_node`` and ``replay_node``."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from typing import Any

from acc_msgs_py import contract
from acc_msgs_py.node_util import matched_endpoints
from acc_sim.errors import SimError


class MatchReports:
    """The latest matched-endpoint report of every node on :data:`contract.MATCHES`
    (sent by :class:`acc_msgs_py.node_util.MatchReporter`).

    Created in a node's constructor (the callback runs on the node's executor); read by
    the loop thread through :func:`not_ready`.
    """

    def __init__(self, node: Any) -> None:
        """Subscribe ``node`` to the reports."""
        self._lock = threading.Lock()
        self._reports: dict[str, dict[str, int]] = {}
        node.create_subscription(contract.MATCHES.python_type(), contract.MATCHES.name,
                                 self.on_report, contract.MATCHES.qos.to_rclpy())

    def on_report(self, msg: Any) -> None:
        """Keep each node's newest counts (values that are not counts are ignored)."""
        for status in msg.status:
            counts: dict[str, int] = {}
            for kv in status.values:
                try:
                    counts[kv.key] = int(kv.value)
                except ValueError:
                    continue
            with self._lock:
                self._reports[status.name] = counts

    def get(self, name: str) -> dict[str, int] | None:
        """The node ``name``'s newest counts; None before its first report."""
        with self._lock:
            got = self._reports.get(name)
            return None if got is None else dict(got)


def not_ready(node: Any, names: Iterable[str],
              reports: MatchReports | None = None) -> list[str]:
    """What still keeps ``node`` from talking to the peers ``names``, as sentences.

    A peer is ready when it is in the graph and, if the contract lists its endpoints
    (:data:`acc_msgs_py.contract.NODE_ENDPOINTS`), the graph shows every one of them;
    ``node``'s own contract publishers and subscriptions must also have matched (same
    topic, compatible QoS) at least as many endpoints as the ready peers offer. With
    ``reports``, each peer with a contract entry must also have reported matching every
    endpoint that ``node`` and the other named peers have on its topics: peers matching
    each other is invisible to ``node``, and without this the first estimate of a run
    could go out before the controller hears perception. An empty list means ready.
    Peers without a contract entry are checked by name only. Topic names go through
    ``node``'s own remapping rules, so a stack remapped consistently (the same ``-r``
    rules for every node) is checked on its real names.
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
    if reports is not None:
        group = set(wanted) | {node.get_name()}
        for name in wanted:
            if name in present and name in contract.NODE_ENDPOINTS:
                problems += _peer_gaps(node, name, group, resolved, reports)
    own = matched_endpoints(node, ours)
    for prefix, kind, need, other in ((contract.MATCH_READERS, 'publisher', need_subs,
                                       'readers'),
                                      (contract.MATCH_WRITERS, 'subscription', need_pubs,
                                       'writers')):
        for key, got in own.items():
            real = key[len(prefix):]
            if key.startswith(prefix) and got < need.get(real, 0):
                problems.append(f'our {real} {kind} matched {got} of {need[real]} {other}')
    return problems


def _peer_gaps(node: Any, name: str, group: set[str], resolved: dict[str, str],
               reports: MatchReports) -> list[str]:
    """What the peer ``name`` reports it has not matched yet among the endpoints that the
    nodes of ``group`` have in the graph."""
    report = reports.get(name)
    if report is None:
        return [f'{name} has not reported its matched endpoints yet']
    ends = contract.NODE_ENDPOINTS[name]
    gaps = []
    for kind, topics, lookup, key, other in (
            ('publisher', ends.publishes, node.get_subscriptions_info_by_topic,
             contract.MATCH_READERS, 'readers'),
            ('subscription', ends.subscribes, node.get_publishers_info_by_topic,
             contract.MATCH_WRITERS, 'writers')):
        for topic in topics:
            real = resolved[topic.name]
            want = sum(info.node_name in group for info in lookup(real))
            got = report.get(f'{key}{real}', 0)
            if got < want:
                gaps.append(f'{name}\'s {real} {kind} matched {got} of {want} {other}')
    return gaps


def wait_for_peers(node: Any, names: Iterable[str], timeout_s: float, settle_s: float,
                   stop: threading.Event, reports: MatchReports | None = None) -> None:
    """Block until :func:`not_ready` is empty for ``names``, then ``settle_s`` more (a
    margin; with ``reports`` the peers' mutual matching is already checked).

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


def shut_down_when(finished: threading.Event, linger_s: float = 0.5) -> None:
    """Shut rclpy down ``linger_s`` after ``finished`` is set (the time for the last
    messages to leave), from a daemon thread: how the simulator and the replayer end
    their process when the run is over."""
    from rclpy.utilities import try_shutdown

    def watch() -> None:
        finished.wait()
        time.sleep(linger_s)
        try_shutdown()
    threading.Thread(target=watch, name='shutdown-watch', daemon=True).start()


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
