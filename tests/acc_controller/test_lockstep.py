"""TickGate: a lockstep tick waits for its inputs, for at most await_s of wall time."""

from __future__ import annotations

import pytest

from acc_controller.errors import ParameterError
from acc_controller.lockstep import TickGate


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_ready_ticks_pass_and_a_waiting_tick_is_released_by_its_inputs() -> None:
    clock = Clock()
    gate = TickGate(2.0, clock)
    assert gate.tick(10, ready=True) == [10] and gate.pending_ns is None
    assert gate.tick(20, ready=False) == [] and gate.pending_ns == 20
    assert gate.poll(lambda t: False) is None          # inputs not in, wait not over
    clock.t += 1.0
    assert gate.poll(lambda t: t == 20) == 20 and gate.pending_ns is None
    assert gate.poll(lambda t: True) is None and gate.timeouts == 0


def test_a_tick_whose_inputs_never_come_is_solved_after_the_wait_or_at_the_next_tick() -> None:
    clock = Clock()
    gate = TickGate(2.0, clock)
    gate.tick(20, ready=False)
    clock.t += 2.5
    assert gate.poll(lambda t: False) == 20 and gate.timeouts == 1
    gate.tick(30, ready=False)
    # the next timer tick comes first: the old one is solved, then the new one (ready)
    assert gate.tick(40, ready=True) == [30, 40] and gate.timeouts == 2


def test_without_a_wait_every_tick_is_solved_at_once() -> None:
    gate = TickGate(0.0)
    assert gate.tick(10, ready=False) == [10] and gate.pending_ns is None
    for bad in (-1.0, float('inf'), float('nan')):
        with pytest.raises(ParameterError, match='lockstep_await_s'):
            TickGate(bad)


def test_a_tick_whose_inputs_came_before_its_clock_is_solved_once_and_early() -> None:
    """In lockstep the estimate reaches the controller before the simulator moves the
    clock: the gate hands the timer's next tick out then, and the timer's own call for
    it later finds it done."""
    gate = TickGate(2.0, Clock())
    assert gate.early(500, lambda t: False, clock_ns=400) is None    # inputs not in yet
    assert gate.early(500, lambda t: t == 500, clock_ns=400) == 500
    assert gate.early_ticks == 1
    assert gate.early(500, lambda t: True, clock_ns=400) is None     # never twice
    assert gate.tick(500, ready=True, due_ns=500) == [] and gate.pending_ns is None
    assert gate.tick(1000, ready=True, due_ns=1000) == [1000]         # the next on time
    assert gate.early(1000, lambda t: True, clock_ns=1000) is None
    assert gate.early(None, lambda t: True, clock_ns=1000) is None    # timer cancelled
    assert gate.solved_ns == 1000 and gate.early_ticks == 1 and gate.timeouts == 0


def test_the_timer_call_of_an_early_tick_is_known_by_its_due_time() -> None:
    """Once the early command is out the simulator moves on at once; a /clock taken late
    can read the next frame's stamp when the timer finally calls. That call is the
    early tick's (due at 500), not a new tick at 600."""
    gate = TickGate(2.0, Clock())
    assert gate.early(500, lambda t: True, clock_ns=400) == 500
    assert gate.tick(600, ready=True, due_ns=500) == []
    assert gate.tick(1000, ready=True, due_ns=1000) == [1000]
    # a tick whose odometry came after its clock (same pass, before the timer's call) is
    # solved then, but not counted as early
    assert gate.early(1500, lambda t: True, clock_ns=1500) == 1500
    assert gate.early_ticks == 1 and gate.tick(1500, ready=True, due_ns=1500) == []


def test_no_early_tick_while_one_waits_or_outside_lockstep() -> None:
    clock = Clock()
    gate = TickGate(2.0, clock)
    gate.tick(500, ready=False)                               # 500 waits for its inputs
    assert gate.early(1000, lambda t: True, clock_ns=500) is None    # 500 goes first
    assert gate.poll(lambda t: True) == 500
    assert gate.early(1000, lambda t: True, clock_ns=900) == 1000
    assert gate.tick(1000, ready=True, due_ns=1000) == []
    # the clock jumped back (a simulation restarted): the same stamps are new ticks
    assert gate.early(500, lambda t: True, clock_ns=400) == 500
    assert gate.tick(500, ready=True, due_ns=500) == []
    assert gate.tick(1000, ready=True, due_ns=1000) == [1000]
    real = TickGate(0.0)                                      # a vehicle: on its clock
    assert real.early(500, lambda t: True, clock_ns=400) is None
    assert real.tick(500, ready=True, due_ns=500) == [500]
    assert real.tick(1000, ready=True, due_ns=1000) == [1000]
