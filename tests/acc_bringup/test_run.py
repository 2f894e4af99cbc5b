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


def test_realtime_priorities_rise_along_the_path() -> None:
    """--realtime-priority N: the simulator and the recorder at N, perception at N+1,
    the controller at N+2 (each reader above the node that wakes it); 0 leaves all on
    the normal scheduler; the top must fit Linux's 99."""
    assert run.realtime_priorities(10) == {'recorder_node': 10, 'sim_node': 10,
                                           'perception_node': 11, 'controller_node': 12}
    assert set(run.realtime_priorities(0).values()) == {0}
    assert run.realtime_priorities(97)['controller_node'] == 99
    for bad in (-1, 98):
        with pytest.raises(run.RunError, match='must be 0 \\(off\\) to 97'):
            run.realtime_priorities(bad)


def test_check_realtime_asks_for_the_ladders_top(monkeypatch: pytest.MonkeyPatch) -> None:
    """acc run and acc bench check the controller's priority (N+2), not N: a machine
    whose rtprio limit lies between them is refused before anything starts."""
    asked: list[int] = []
    monkeypatch.setattr(run, 'check_fifo', asked.append)
    assert run.check_realtime(10)['controller_node'] == 12
    assert asked == [12]
    run.check_realtime(0)
    assert asked == [12, 0]
