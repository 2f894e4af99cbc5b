"""Start-up and lockstep helpers shared by ``sim_node`` and ``replay_node``."""

from __future__ import annotations

import threading
import time
from typing import Any, Iterable

from acc_sim.errors import SimError


def wait_for_nodes(node: Any, names: Iterable[str], timeout_s: float, settle_s: float,
                   stop: threading.Event) -> None:
    """Block until every node in ``names`` is in the graph, then ``settle_s`` more.

    Raises:
        SimError: if they do not all appear within ``timeout_s``.
    """
    wanted = set(names)
    if not wanted:
        return
    deadline = time.monotonic() + timeout_s
    while not stop.is_set():
        missing = wanted - set(node.get_node_names())
        if not missing:
            break
        if time.monotonic() > deadline:
            raise SimError(f'nodes never appeared: {", ".join(sorted(missing))}')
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
