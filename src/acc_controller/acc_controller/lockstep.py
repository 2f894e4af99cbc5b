"""Lockstep ticks: hold a control tick until its inputs are in, for a bounded wall time.

In a lockstep simulation the simulator publishes a frame, waits for its estimate, and
only then moves ``/clock``; the controller's sim-time timer can still fire before the
estimate and odometry of the tick's own stamp have arrived (they travel on other
topics). :class:`TickGate` holds such a tick until the supervisor has both, or until
``await_s`` of wall time have passed, so the command is the one the in-process loop
computes. With ``await_s = 0`` (a real vehicle) every tick is solved at once.

The other way round, a tick's inputs usually arrive before its ``/clock``: the simulator
sends the clock only once the estimate has reached it, so a controller that waited for
the clock would add that round trip (the estimate to the simulator, the clock back) to
every command. In lockstep the gate therefore also solves the timer's next tick as soon
as its inputs are in (:meth:`TickGate.early`), and the timer's own call for that stamp
then finds it done, recognised by the time the call was due rather than by the clock:
once the command is out the simulator moves on at once, and a ``/clock`` taken late can
already read the next frame's stamp. The command is the same either way: the same
inputs, the same stamp.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from acc_controller.errors import ParameterError


class TickGate:
    """Decides when a control tick is solved (ROS-free; the node feeds it)."""

    def __init__(self, await_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        """``await_s``: the longest wall-clock wait for a tick's inputs [s]; ``clock``
        gives wall time [s].

        Raises:
            ParameterError: if ``await_s`` is negative or not finite.
        """
        if not 0.0 <= await_s < float('inf'):
            raise ParameterError(f'lockstep_await_s must be finite and >= 0, got {await_s}')
        self.await_s = await_s
        self._clock = clock
        self.pending_ns: int | None = None
        self._deadline = 0.0
        self.timeouts = 0
        self.solved_ns: int | None = None
        """The last tick handed out to be solved [ns]; forgotten when the clock goes
        back (a simulation restarted)."""
        self.early_ticks = 0
        """Ticks solved before the clock reached them (:meth:`early`)."""
        self._clock_ns: int | None = None
        self._early_ns: int | None = None      # solved early, its timer call still to come

    def tick(self, tick_ns: int, ready: bool, due_ns: int | None = None) -> list[int]:
        """A timer tick at ``tick_ns`` (the clock's reading), due at ``due_ns`` (the
        timer's own schedule; None: ``tick_ns``); ``ready``: its inputs are in. Returns
        the ticks to solve now, in order: a still-pending earlier tick (its inputs never
        came), and this one unless it has to wait or was solved early (:meth:`early`,
        matched by its due time: the clock may have passed it before this call)."""
        self._saw_clock(tick_ns)
        out = []
        if self.pending_ns is not None:
            out.append(self.pending_ns)
            self.pending_ns = None
            self.timeouts += 1
        if self._early_ns is not None and self._early_ns in (tick_ns, due_ns):
            self._early_ns = None                   # solved before the clock came
        elif self.await_s > 0 and not ready:
            self.pending_ns = tick_ns
            self._deadline = self._clock() + self.await_s
        else:
            out.append(tick_ns)
        self._mark_solved(out)
        return out

    def early(self, next_ns: int | None, ready: Callable[[int], bool],
              clock_ns: int) -> int | None:
        """Lockstep (``await_s > 0``): the timer's next tick ``next_ns`` if it can be
        solved now, the clock reading ``clock_ns``: its inputs are in
        (``ready(next_ns)``), it was not solved yet, and no earlier tick is still
        waiting. None otherwise, and always without a wait (a real vehicle's ticks follow
        its clock). Counted in :attr:`early_ticks` when the clock had not reached it."""
        if self.await_s <= 0 or next_ns is None:
            return None
        self._saw_clock(clock_ns)
        if self.pending_ns is not None or next_ns == self.solved_ns or not ready(next_ns):
            return None
        self.early_ticks += next_ns > clock_ns
        self._early_ns = next_ns
        self._mark_solved([next_ns])
        return next_ns

    def _saw_clock(self, clock_ns: int) -> None:
        if self._clock_ns is not None and clock_ns < self._clock_ns:
            self.solved_ns = self._early_ns = None  # a new run: its stamps start again
        self._clock_ns = clock_ns

    def _mark_solved(self, ticks: list[int]) -> None:
        if ticks:
            self.solved_ns = ticks[-1]

    def poll(self, ready: Callable[[int], bool]) -> int | None:
        """The pending tick, if it can be solved now (``ready(tick_ns)``, or its wait is
        over); None otherwise."""
        if self.pending_ns is None:
            return None
        timed_out = self._clock() > self._deadline
        if ready(self.pending_ns) or timed_out:
            tick_ns, self.pending_ns = self.pending_ns, None
            self.timeouts += timed_out
            self._mark_solved([tick_ns])
            return tick_ns
        return None
