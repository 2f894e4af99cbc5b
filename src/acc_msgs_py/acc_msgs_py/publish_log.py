"""When a node published the message for a frame: the lockstep latency measurement.

In lockstep the simulator logs when it began to publish each frame (``sim_node``'s
``latency_log``). With their ``publish_log`` parameter, perception logs when it publishes
each estimate and the controller when it publishes each command, keyed by the message's
stamp. :mod:`acc_bringup.latency` then times image -> estimate publication -> command
publication, the path the performance issue's target names. The simulator's own waits
also include each message's delivery back to the simulator.

Every process reads ``time.monotonic_ns()`` (CLOCK_MONOTONIC on Linux: one clock for all
processes on a host, never stepped by NTP), so the logs compare only within one host.
A node reads the clock just before it calls ``publish()`` and again once it has returned,
and logs both: the latency figure uses the second, so it includes the publication's own
cost; the first is the causal bound (no subscriber can hold the message earlier). On a
busy host the second can come after a subscriber already woke with the message: the
publishing thread may be descheduled inside ``publish()`` while the receivers run.
Off by default: this is a measurement aid, not something a vehicle needs.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


class PublishLogError(OSError):
    """The publication log cannot be opened."""


FIELDS = ('called', 'returned')
"""What a line holds per message: the clock before ``publish()`` and after it returned."""


class PublishLog:
    """Append ``{"stamp_ns": S, "<kind>_called_ns": C, "<kind>_returned_ns": R}`` lines to
    ``path`` ('' = off), C and R from ``time.monotonic_ns()``.

    The file is truncated at start: one run per file. It is line-buffered, so a node that
    is killed loses at most the line being written. A write that fails (a full disk) is
    counted in :attr:`errors`, ends the log and is reported once through ``warn`` (the
    node's logger), so the run's figures are known to cover fewer frames; it never reaches
    the node's publishing. Thread-safe: perception notes from its worker thread.
    """

    def __init__(self, path: str, kind: str,
                 warn: Callable[[str], Any] | None = None) -> None:
        """Open ``path`` for this run.

        Raises:
            PublishLogError: when it cannot be opened.
        """
        self.kind = kind
        self.path = path
        self._warn = warn
        self.errors = 0
        self.lines = 0
        self._lock = threading.Lock()
        self._file: IO[str] | None = None
        if path:
            try:
                self._file = Path(path).open('w', encoding='utf-8', buffering=1)
            except OSError as exc:
                raise PublishLogError(f'publish_log {path!r}: {exc}') from exc

    @property
    def enabled(self) -> bool:
        """Whether lines are still being written."""
        return self._file is not None

    def clock(self) -> int:
        """The time [ns] to read just before and just after ``publish()`` and pass to
        :meth:`note` (0 when the log is off: no clock read on a vehicle)."""
        return time.monotonic_ns() if self._file is not None else 0

    def note(self, stamp_ns: int, called_ns: int, returned_ns: int) -> None:
        """Record that ``publish()`` of the message stamped ``stamp_ns`` was called at
        ``called_ns`` and returned at ``returned_ns`` (both :meth:`clock`). A node calls it
        once its other messages for the frame are out, so the write delays none of them."""
        if self._file is None:
            return
        line = json.dumps({'stamp_ns': int(stamp_ns), f'{self.kind}_called_ns': int(called_ns),
                           f'{self.kind}_returned_ns': int(returned_ns)}) + '\n'
        failed = ''
        with self._lock:
            if self._file is None:
                return
            try:
                self._file.write(line)
                self.lines += 1
            except OSError as exc:
                self.errors += 1
                self._close_locked()
                failed = f'{type(exc).__name__}: {exc}'
        if failed and self._warn is not None:
            self._warn(f'publish_log {self.path!r}: writing failed ({failed}); the log ends '
                       f'after {self.lines} lines, so this run\'s publication figures cover '
                       'fewer frames')

    def close(self) -> None:
        """Flush and close (idempotent)."""
        with self._lock:
            self._close_locked()

    def _close_locked(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                self.errors += 1
            self._file = None


def read_publish_log(path: Path | str, kind: str, field: str = 'returned'
                     ) -> dict[int, int]:
    """``stamp_ns -> time [ns]`` from one log of ``kind`` (as :class:`PublishLog` was
    given; lines of another kind are skipped), ``field`` one of :data:`FIELDS` (the first
    publication of each stamp; a missing file reads as empty; a torn last line, from a
    node that was killed, is skipped).

    Raises:
        ValueError: for a ``field`` not in :data:`FIELDS`.
    """
    if field not in FIELDS:
        raise ValueError(f'publish log field {field!r}: expected one of {FIELDS}')
    key = f'{kind}_{field}_ns'
    out: dict[int, int] = {}
    p = Path(path)
    if not p.exists():
        return out
    for line in p.read_text(encoding='utf-8').splitlines():
        try:
            row: dict[str, Any] = json.loads(line)
            stamp = int(row['stamp_ns'])
            value = int(row[key])
        except (ValueError, KeyError, TypeError):
            continue
        out.setdefault(stamp, value)
    return out
