"""acc_msgs_py.publish_log: the nodes' publication times for the latency measurement."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from acc_msgs_py.publish_log import PublishLog, PublishLogError, read_publish_log


def test_lines_round_trip_with_the_monotonic_clock(tmp_path: Path) -> None:
    path = tmp_path / 'estimates.jsonl'
    log = PublishLog(str(path), 'estimate')
    before = time.monotonic_ns()
    for stamp in (100, 200):
        called = log.clock()
        log.note(stamp, called, log.clock())
    after = time.monotonic_ns()
    log.note(200, 1, 2)                    # a stamp published twice keeps its first times
    log.close()
    log.close()                            # idempotent
    log.note(300, 0, 0)                    # after close: nothing
    called, returned = (read_publish_log(path, 'estimate', f) for f in ('called', 'returned'))
    assert read_publish_log(path, 'estimate') == returned
    assert sorted(returned) == sorted(called) == [100, 200]
    assert log.lines == 3 and log.errors == 0
    assert all(before <= called[k] <= returned[k] <= after for k in called)
    assert returned[100] <= called[200]
    assert read_publish_log(path, 'command') == {}     # another kind's log joins nothing
    with pytest.raises(ValueError, match='field'):
        read_publish_log(path, 'estimate', 'published')


def test_off_by_default_and_a_bad_path_is_a_named_error(tmp_path: Path) -> None:
    off = PublishLog('', 'command')
    off.note(1, off.clock(), off.clock())
    assert not off.enabled and off.lines == 0 and off.clock() == 0
    with pytest.raises(PublishLogError, match='publish_log'):
        PublishLog(str(tmp_path / 'missing' / 'x.jsonl'), 'command')


def test_a_failing_disk_ends_the_log_with_one_warning() -> None:
    warnings: list[str] = []
    log = PublishLog('/dev/full', 'command', warnings.append)
    for stamp in range(20_000):            # more than the write buffer
        log.note(stamp, 0, 0)
    log.close()
    assert log.errors >= 1 and not log.enabled
    assert len(warnings) == 1 and "'/dev/full'" in warnings[0] and 'fewer frames' in warnings[0]


def test_notes_from_two_threads_are_whole_lines(tmp_path: Path) -> None:
    path = tmp_path / 'x.jsonl'
    log = PublishLog(str(path), 'estimate')
    threads = [threading.Thread(target=lambda k=k: [log.note(k * 10_000 + i, 0, 0)
                                                    for i in range(2000)]) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    log.close()
    assert len(read_publish_log(path, 'estimate')) == 4000


def test_a_torn_or_foreign_line_is_skipped(tmp_path: Path) -> None:
    path = tmp_path / 'x.jsonl'
    path.write_text('{"stamp_ns": 5, "command_called_ns": 8, "command_returned_ns": 9}\n'
                    '{"stamp_ns": 6}\nnot json\n{"stamp_ns": 7, "command_retu')
    assert read_publish_log(path, 'command') == {5: 9}
    assert read_publish_log(tmp_path / 'absent.jsonl', 'command') == {}


def test_marks_go_on_their_stamps_line_and_stay_bounded(tmp_path: Path) -> None:
    """A stage mark is written on its stamp's line (a later mark of a field replaces the
    earlier), other stamps' marks wait for theirs, unnoted stamps are dropped oldest first
    beyond PENDING_MAX, and an unknown field is a named error."""
    from acc_msgs_py.publish_log import PENDING_MAX, read_publish_rows

    path = tmp_path / 'estimate.jsonl'
    log = PublishLog(str(path), 'estimate')
    log.mark(10, 'received', 1)
    log.mark(10, 'received', 2)          # the pair's second image
    log.mark(10, 'taken', 3)
    log.mark(20, 'received', 4)
    log.note(10, 5, 6)
    with pytest.raises(ValueError, match='mark'):
        log.mark(10, 'bogus', 1)
    for stamp in range(100, 100 + PENDING_MAX + 5):
        log.mark(stamp, 'received', stamp)
    log.note(20, 7, 8)                   # its mark was dropped: too many stamps after it
    log.note(100 + PENDING_MAX + 4, 9, 10)
    log.close()
    rows = read_publish_rows(path, 'estimate')
    assert rows[10] == {'received': 2, 'taken': 3, 'called': 5, 'returned': 6}
    assert rows[20] == {'called': 7, 'returned': 8}
    assert rows[100 + PENDING_MAX + 4]['received'] == 100 + PENDING_MAX + 4
    assert read_publish_log(path, 'estimate', 'taken') == {10: 3}
    # off: marks cost nothing and write nothing
    off = PublishLog('', 'estimate')
    off.mark(1, 'received', 1)
    off.mark(1, 'bogus', 1)
    assert not off.enabled and not off._pending


def test_rows_keep_each_stamps_first_line_and_skip_bad_fields(tmp_path: Path) -> None:
    """A second line of a stamp (a second publication) is not mixed into the first; a
    field that is not an integer is left out and the rest of its line kept."""
    from acc_msgs_py.publish_log import read_publish_rows

    path = tmp_path / 'command.jsonl'
    path.write_text('{"stamp_ns": 5, "command_called_ns": 1, "command_returned_ns": 2}\n'
                    '{"stamp_ns": 5, "command_called_ns": 3, "command_solving_ns": 0}\n'
                    '{"stamp_ns": 6, "command_called_ns": "x", "command_returned_ns": 4,'
                    ' "command_solving_ns": true}\n'
                    '[1, 2]\n{"stamp_ns": 7, "command_ca')
    assert read_publish_rows(path, 'command') == {5: {'called': 1, 'returned': 2},
                                                  6: {'returned': 4}}
