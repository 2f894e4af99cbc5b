"""acc_bringup.launcher: node processes under the real-time scheduler."""

from __future__ import annotations

import os
import stat
import time
from pathlib import Path

import pytest

from acc_bringup.errors import RunError
from acc_bringup.launcher import Graph, check_fifo, fifo_prefix


def _fifo_permitted() -> bool:
    try:
        check_fifo(10)
    except RunError:
        return False
    return True


def _policies(pid: int) -> set[tuple[int, int]]:
    """(policy, real-time priority) of every thread of ``pid`` (/proc stat fields 41
    and 40; SCHED_FIFO is 1)."""
    out = set()
    for task in Path(f'/proc/{pid}/task').iterdir():
        fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
        # fields[0] is field 3 (state): field n is fields[n - 3]
        out.add((int(fields[41 - 3]), int(fields[40 - 3])))
    return out


def test_prefix() -> None:
    assert fifo_prefix(0) == ()
    assert fifo_prefix(10) == ('chrt', '--fifo', '10')


@pytest.mark.parametrize('priority', [-1, 100])
def test_out_of_range_is_refused(priority: int) -> None:
    with pytest.raises(RunError, match='must be 0 \\(off\\) to 99'):
        check_fifo(priority)


def test_off_needs_nothing(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv('PATH', str(tmp_path))          # no chrt at all
    check_fifo(0)


def test_missing_chrt_and_a_refusal_are_named(monkeypatch: pytest.MonkeyPatch,
                                              tmp_path: Path) -> None:
    monkeypatch.setenv('PATH', str(tmp_path))
    with pytest.raises(RunError, match='chrt \\(util-linux\\) not found'):
        check_fifo(10)
    fake = tmp_path / 'chrt'      # as chrt answers an unprivileged user
    fake.write_text('#!/bin/sh\necho "chrt: failed to set pid 0\'s policy: Operation not '
                    'permitted" >&2\nexit 1\n')
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    with pytest.raises(RunError, match='refused here .*Operation not permitted.*rtprio'):
        check_fifo(10)


def test_a_node_and_its_threads_run_under_fifo(tmp_path: Path) -> None:
    """Where this machine grants SCHED_FIFO, a node started with ``fifo_priority`` runs
    every thread under it at that priority, and one started without it under the normal
    scheduler; where it does not, the check refuses before anything starts."""
    if not _fifo_permitted():
        with pytest.raises(RunError, match='refused here'):
            check_fifo(10)
        return
    graph = Graph(tmp_path / 'logs', domain_id=219)
    try:
        fifo = graph.start('recorder_node', 'acc_msgs_py', 'recorder_node',
                           ['-p', f'output:={tmp_path / "bag_fifo"}'], fifo_priority=10)
        plain = graph.start('recorder_plain', 'acc_msgs_py', 'recorder_node',
                            ['-r', '__node:=recorder_plain', '-p',
                             f'output:={tmp_path / "bag_plain"}'])
        end = time.monotonic() + 30.0
        # wait until rclpy has started its threads (more than the main one)
        while time.monotonic() < end and (
                len(os.listdir(f'/proc/{fifo.popen.pid}/task')) < 3
                or len(os.listdir(f'/proc/{plain.popen.pid}/task')) < 3):
            assert fifo.popen.poll() is None and plain.popen.poll() is None, fifo.tail()
            time.sleep(0.1)
        assert _policies(fifo.popen.pid) == {(1, 10)}
        assert _policies(plain.popen.pid) == {(0, 0)}
    finally:
        graph.stop()
