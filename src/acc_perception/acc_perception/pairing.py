"""Stereo pairing by exact stamp with a newest-pair-only slot (ROS-free, thread-safe)."""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Generic, NamedTuple, TypeVar

T = TypeVar('T')


class Pair(NamedTuple, Generic[T]):
    """A left/right pair sharing ``stamp_ns``."""

    stamp_ns: int
    left: T
    right: T


class StereoPairer(Generic[T]):
    """Match left and right frames by exact stamp in a bounded buffer.

    Frames whose partner never arrives are dropped once ``capacity`` newer stamps are
    waiting (counted in ``unpaired``). A completed pair goes into a single slot; if the
    consumer has not taken the previous pair yet, it is replaced (counted in
    ``skipped``), so the consumer always works on the newest pair and never on a backlog.
    A frame stamped at or before the newest pair already taken is dropped as ``stale``
    (a camera whose clock restarted sends only such frames).
    """

    def __init__(self, capacity: int = 8) -> None:
        """Create an empty pairer holding at most ``capacity`` half pairs."""
        self.capacity = capacity
        self._half: OrderedDict[int, dict[str, T]] = OrderedDict()
        self._slot: Pair[T] | None = None
        self._cond = threading.Condition()
        self.unpaired = 0
        self.skipped = 0
        self.paired = 0
        self.stale = 0
        self._newest_taken = -1

    @property
    def newest_taken_ns(self) -> int:
        """Stamp of the newest pair taken so far (-1 before the first)."""
        return self._newest_taken

    def add(self, side: str, stamp_ns: int, frame: T) -> bool:
        """Add a frame from ``side`` ('left' or 'right'); False if it was dropped as
        stale (stamped at or before the newest pair already taken)."""
        with self._cond:
            if stamp_ns <= self._newest_taken:
                self.stale += 1
                return False
            entry = self._half.setdefault(stamp_ns, {})
            entry[side] = frame
            if 'left' in entry and 'right' in entry:
                del self._half[stamp_ns]
                # half pairs older than a completed pair can no longer be the newest
                for old in [s for s in self._half if s < stamp_ns]:
                    del self._half[old]
                    self.unpaired += 1
                if self._slot is not None:
                    self.skipped += 1
                self._slot = Pair(stamp_ns, entry['left'], entry['right'])
                self.paired += 1
                self._cond.notify_all()
                return True
            while len(self._half) > self.capacity:
                self._half.popitem(last=False)
                self.unpaired += 1
            return True

    def take(self, timeout_s: float | None = None) -> Pair[T] | None:
        """Wait for and remove the newest complete pair (None on timeout)."""
        with self._cond:
            if self._slot is None:
                self._cond.wait(timeout_s)
            pair, self._slot = self._slot, None
            if pair is not None:
                self._newest_taken = max(self._newest_taken, pair.stamp_ns)
            return pair

    def wake(self) -> None:
        """Wake a waiting consumer (used at shutdown)."""
        with self._cond:
            self._cond.notify_all()
