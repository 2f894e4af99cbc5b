"""acc run's stop signals: while the graph is watched a SIGINT or SIGTERM is only
recorded and raised at the watch loop's next check, never from inside Popen.poll()."""

from __future__ import annotations

from typing import Any

import pytest

from acc_bringup import run


class _Popen:
    returncode = None

    def poll(self) -> None:
        return None


class _Proc:
    def __init__(self, name: str) -> None:
        self.name = name
        self.popen = _Popen()


class _Graph:
    """A graph whose other node's poll is where the signal lands."""

    def __init__(self) -> None:
        self.procs = [_Proc('sim_node'), _Proc('recorder_node')]
        self.checks = 0

    def dead(self, exclude: tuple[str, ...] = ()) -> Any:
        self.checks += 1
        if self.checks == 2:
            run._interrupt(2, None)     # the signal arrives while a process is polled
        return None


def test_a_stop_signal_during_the_watch_is_raised_at_the_next_check() -> None:
    graph = _Graph()
    with pytest.raises(KeyboardInterrupt):
        run._watch(graph, 'sim_node')   # type: ignore[arg-type]
    assert graph.checks == 2            # not raised inside dead(): the next loop check
    assert not run._StopSignal.deferred and not run._StopSignal.pending
    with pytest.raises(KeyboardInterrupt):   # outside the watch: raised at once
        run._interrupt(2, None)
