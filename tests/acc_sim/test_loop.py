"""The closed loop's schedule (acc_sim.loop) without ROS: call order, command hand-off,
deadlines, stop."""

from __future__ import annotations

from typing import Any

import pytest

from acc_sim.loop import LoopDeadlineError, run_loop
from acc_sim.scenario import load_scenario
from acc_sim.simcore import Frame, SimCore


class Recorder:
    """Hooks that log every call; commands and misses are scripted."""

    def __init__(self, commands: dict[int, float | None] | None = None,
                 missed_estimates: tuple[int, ...] = ()) -> None:
        self.calls: list[tuple[str, Any]] = []
        self.commands = commands or {}
        self.missed = missed_estimates
        self.latest: float | None = None

    def frame(self, frame: Frame) -> None:
        self.calls.append(('frame', frame.index))

    def clock(self, stamp_ns: int) -> None:
        self.calls.append(('clock', stamp_ns))

    def estimate(self, frame: Frame) -> bool:
        self.calls.append(('estimate', frame.index))
        return frame.index not in self.missed

    def command(self, frame: Frame) -> float | None:
        self.calls.append(('command', frame.index))
        return self.commands.get(frame.index, -1.0)

    def latest_command(self, frame: Frame) -> float | None:
        self.calls.append(('latest', None))
        return self.latest

    def status(self, frame: Frame) -> None:
        self.calls.append(('status', frame.index))

    def finished(self, outcome: str) -> None:
        self.calls.append(('finished', outcome))


def _core(duration: float = 1.2) -> SimCore:
    return SimCore(load_scenario('short', [f'duration_s={duration}']), render=False)


def test_lockstep_order_and_commands() -> None:
    """Per frame: frame, estimate, clock at its stamp, and on every fifth frame (0.5 s at
    10 Hz) the tick's command, which the plant applies before it moves on."""
    core = _core()
    hooks = Recorder(commands={0: -2.0, 5: 1.0, 10: 0.5})
    assert run_loop(core, hooks) == 'finished'
    frames = [c for c in hooks.calls if c[0] == 'frame']
    assert [i for _k, i in frames] == list(range(12))
    first = hooks.calls[:5]
    assert first == [('frame', 0), ('estimate', 0), ('clock', 500_000_000), ('command', 0),
                     ('status', 0)]
    assert [i for k, i in hooks.calls if k == 'command'] == [0, 5, 10]
    assert [i for k, i in hooks.calls if k == 'status'] == [0, 10]
    assert hooks.calls[-1] == ('finished', 'finished')
    assert core.plant.command_mps2 == 0.5


def test_strict_lockstep_raises_on_a_missed_estimate_or_command() -> None:
    """A missed estimate or command ends a strict run with the stamp named; a lax run
    goes on, and a missed command leaves the previous one in force."""
    with pytest.raises(LoopDeadlineError, match='missed estimate deadline at 800000000 ns'):
        run_loop(_core(), Recorder(missed_estimates=(3,)))
    with pytest.raises(LoopDeadlineError, match='missed command deadline'):
        run_loop(_core(), Recorder(commands={5: None}))
    core = _core()
    hooks = Recorder(commands={0: -2.0, 5: None, 10: None}, missed_estimates=(1, 2))
    assert run_loop(core, hooks, strict=False) == 'finished'
    assert core.plant.command_mps2 == -2.0


def test_realtime_paces_then_clocks_then_publishes_and_applies_the_latest() -> None:
    """Real time: pace, clock, frame, latest command, per frame; no estimate waits."""
    paced: list[int] = []
    core = _core(0.3)
    hooks = Recorder()
    hooks.latest = 1.5
    assert run_loop(core, hooks, lockstep=False, pace=paced.append) == 'finished'
    assert paced == [500_000_000, 600_000_000, 700_000_000]
    assert hooks.calls[:3] == [('clock', 500_000_000), ('frame', 0), ('latest', None)]
    assert not any(k in ('estimate', 'command') for k, _ in hooks.calls)
    assert core.plant.command_mps2 == 1.5


def test_stop_ends_the_loop_without_an_outcome() -> None:
    """should_stop ends the run before the next frame; finished is not called, and a
    deadline missed because of the stop is not an error."""
    hooks = Recorder(missed_estimates=(0,))
    stops = iter([False, True])
    assert run_loop(_core(), hooks, should_stop=lambda: next(stops, True)) is None
    assert not any(k == 'finished' for k, _ in hooks.calls)
