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

Stage marks break the path down into a latency budget (:func:`acc_bringup.latency.
latency_budget`): before a message is published a node may :meth:`PublishLog.mark` the
times at which its inputs for that stamp reached it (perception: the callback of the
image that completed the pair, that image converted, the worker taking the pair,
inference done; the controller: the estimate's callback, the tick starting), and
:meth:`PublishLog.note` writes them on the message's line.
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


FIELDS = ('called', 'returned', 'received', 'converted', 'taken', 'inferred', 'solving')
"""What a line holds per message: the clock before ``publish()`` and after it returned,
and the stage marks a node set for its stamp (module doc)."""

PENDING_MAX = 256
"""Stamps whose marks are kept until their message is noted: a frame that is never
published (a pair dropped) leaves its marks behind, and the oldest go first."""


class PublishLog:
    """Append ``{"stamp_ns": S, "<kind>_called_ns": C, "<kind>_returned_ns": R}`` lines to
    ``path`` ('' = off), C and R from ``time.monotonic_ns()``, with a
    ``"<kind>_<field>_ns"`` for each stage mark set for S.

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
        self._pending: dict[int, dict[str, int]] = {}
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

    def mark(self, stamp_ns: int, field: str, at_ns: int) -> None:
        """Keep the stage mark ``field`` (one of :data:`FIELDS`) at ``at_ns`` (a
        :meth:`clock` reading) for the message stamped ``stamp_ns``, to be written by its
        :meth:`note`; a later mark of the same field replaces it (the pair's second image
        is the one that completed it).

        Raises:
            ValueError: for a ``field`` not in :data:`FIELDS`.
        """
        if self._file is None:
            return
        if field not in FIELDS:
            raise ValueError(f'publish log mark {field!r}: expected one of {FIELDS}')
        with self._lock:
            marks = self._pending.get(stamp_ns)
            if marks is None:
                marks = self._pending[stamp_ns] = {}
                while len(self._pending) > PENDING_MAX:
                    del self._pending[next(iter(self._pending))]
            marks[field] = int(at_ns)

    def note(self, stamp_ns: int, called_ns: int, returned_ns: int) -> None:
        """Record that ``publish()`` of the message stamped ``stamp_ns`` was called at
        ``called_ns`` and returned at ``returned_ns`` (both :meth:`clock`), with the marks
        kept for that stamp. A node calls it once its other messages for the frame are
        out, so the write delays none of them."""
        if self._file is None:
            return
        failed = ''
        with self._lock:
            if self._file is None:
                return
            row = {'stamp_ns': int(stamp_ns), f'{self.kind}_called_ns': int(called_ns),
                   f'{self.kind}_returned_ns': int(returned_ns)}
            row.update((f'{self.kind}_{field}_ns', ns)
                       for field, ns in self._pending.pop(stamp_ns, {}).items())
            line = json.dumps(row) + '\n'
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
        self._pending.clear()
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                self.errors += 1
            self._file = None


def read_publish_rows(path: Path | str, kind: str) -> dict[int, dict[str, int]]:
    """``stamp_ns -> {field: time [ns]}`` from one log of ``kind`` (as :class:`PublishLog`
    was given): the fields of :data:`FIELDS` that the first line of each stamp holds for
    that kind (a later publication of the same stamp is not mixed in; a field that is not
    an integer is left out, the rest of its line kept; a missing file reads as empty; a
    torn last line, from a node that was killed, is skipped)."""
    out: dict[int, dict[str, int]] = {}
    p = Path(path)
    if not p.exists():
        return out
    keys = [(f'{kind}_{field}_ns', field) for field in FIELDS]
    for line in p.read_text(encoding='utf-8').splitlines():
        try:
            row = json.loads(line)
            stamp = int(row['stamp_ns'])
        except (ValueError, KeyError, TypeError):
            continue
        if stamp in out:
            continue
        values: dict[str, int] = {}
        for key, field in keys:
            value = row.get(key)
            if isinstance(value, int) and not isinstance(value, bool):
                values[field] = value
        if values:
            out[stamp] = values
    return out


def read_publish_log(path: Path | str, kind: str, field: str = 'returned'
                     ) -> dict[int, int]:
    """``stamp_ns -> time [ns]`` of one ``field`` (one of :data:`FIELDS`) from one log of
    ``kind``, as :func:`read_publish_rows` reads it.

    Raises:
        ValueError: for a ``field`` not in :data:`FIELDS`.
    """
    if field not in FIELDS:
        raise ValueError(f'publish log field {field!r}: expected one of {FIELDS}')
    return {stamp: fields[field] for stamp, fields in read_publish_rows(path, kind).items()
            if field in fields}
