"""A recorded bag as frames for the closed loop's schedule (:func:`acc_sim.loop.run_loop`).

A frame is every message up to and including the second image of a stereo pair (the
left and right images sharing a header stamp); its stamp is that header stamp. Messages
after the last complete pair form one last, incomplete frame. Replayed frames have no
control ticks and no plant: commanding them does nothing.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import NamedTuple

from acc_msgs_py import contract
from acc_msgs_py.bag import stamp_from_cdr

IMAGE_TOPICS = (contract.LEFT_IMAGE.name, contract.RIGHT_IMAGE.name)


class ReplayFrame(NamedTuple):
    """The messages of one stereo pair, in log-time order."""

    index: int   # type: ignore[assignment]  # the frame number; shadows tuple.index
    stamp_ns: int                                   # the pair's header stamp [ns]
    messages: tuple[tuple[str, int, bytes], ...]    # (topic, log time [ns], CDR bytes)
    complete: bool                                  # False: trailing messages, no pair
    is_control_tick: bool = False


class BagFrames:
    """A :class:`~acc_sim.loop.FrameSource` over ``(topic, log_ns, data)`` messages."""

    collision = None

    def __init__(self, messages: Iterable[tuple[str, int, bytes]]) -> None:
        """Read frames lazily from ``messages`` (as a bag reader yields them, raw)."""
        self._it: Iterator[tuple[str, int, bytes]] = iter(messages)
        self._index = 0
        self._pending: dict[int, set[str]] = {}
        self._current = self._read()

    @property
    def done(self) -> bool:
        """No frame left."""
        return self._current is None

    def frame(self) -> ReplayFrame:
        """The current frame.

        Raises:
            StopIteration: when there is none (check :attr:`done` first).
        """
        if self._current is None:
            raise StopIteration('no frame left')
        return self._current

    def set_command(self, accel_mps2: float) -> None:
        """Nothing to command in a recording."""

    def advance(self) -> None:
        """Move to the next frame."""
        self._index += 1
        self._current = self._read()

    def _read(self) -> ReplayFrame | None:
        got: list[tuple[str, int, bytes]] = []
        for topic, log_ns, data in self._it:
            got.append((topic, log_ns, bytes(data)))
            if topic not in IMAGE_TOPICS:
                continue
            stamp = stamp_from_cdr(contract.LEFT_IMAGE.msgtype, data)
            if stamp is None:
                continue
            sides = self._pending.setdefault(stamp, set())
            sides.add(topic)
            if len(sides) == 2:
                del self._pending[stamp]
                return ReplayFrame(self._index, stamp, tuple(got), True)
        if got:
            return ReplayFrame(self._index, got[-1][1], tuple(got), False)
        return None
