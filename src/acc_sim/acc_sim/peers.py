"""Start-up and lockstep helpers shared by ``sim_node`` and ``replay_node``."""

from __future__ import annotations

import threading
import time
from typing import Any, Iterable

from acc_msgs_py import contract
from acc_sim.errors import SimError


def not_ready(node: Any, names: Iterable[str]) -> list[str]:
    """What still keeps ``node`` from talking to the peers ``names``, as sentences.

    A peer is ready when it is in the graph and, if the contract lists its endpoints
    (:data:`acc_msgs_py.contract.NODE_ENDPOINTS`), the graph shows every one of them;
    ``node``'s own contract publishers and subscriptions must also have matched (same
    topic, compatible QoS) at least as many endpoints as the ready peers offer. An empty
    list means ready. Peers without a contract entry are checked by name only. Topic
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
    for pub in node.publishers:
        got, want = pub.get_subscription_count(), need_subs.get(pub.topic_name, 0)
        if pub.topic_name in ours and got < want:
            problems.append(f'our {pub.topic_name} publisher matched {got} of {want} readers')
    for sub in node.subscriptions:
        got, want = sub.get_publisher_count(), need_pubs.get(sub.topic_name, 0)
        if sub.topic_name in ours and got < want:
            problems.append(f'our {sub.topic_name} subscription matched {got} of {want} writers')
    return problems


def wait_for_peers(node: Any, names: Iterable[str], timeout_s: float, settle_s: float,
                   stop: threading.Event) -> None:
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
        problems = not_ready(node, wanted)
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
