"""The closed loop's schedule, once, without ROS.

Every way of running a scenario (``sim_node`` in lockstep or real time, the in-process
engine of ``acc_bringup``) steps the same :class:`~acc_sim.simcore.SimCore` through
:func:`run_loop`; they differ only in the :class:`LoopHooks` they pass: publish a frame
or record it, wait for an estimate over DDS or compute it, wait for a command or take
it from the supervisor.

Lockstep, per camera frame: the frame goes out (images, camera info, odometry, ground
truth), the loop waits for that frame's estimate, then ``/clock`` moves to the frame's
stamp (so a controller on sim time ticks only once the estimate is in), and on a control
tick the loop waits for that tick's command and applies it before the plant moves on. A
hook that reports a miss (no estimate, no command within its deadline) makes the loop
raise :class:`LoopDeadlineError` when ``strict`` is set, so a run that would no longer be
the deterministic one stops loudly instead of diverging.

Real time: the loop paces each frame to wall time, publishes ``/clock`` first, then the
frame, and applies whatever command arrived last.

The frames come from a :class:`FrameSource`: the simulator's
:class:`~acc_sim.simcore.SimCore`, or a recorded bag (:mod:`acc_sim.replay`, whose
frames have no control ticks and no plant).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Generic, Protocol, TypeVar

from acc_sim.errors import SimError

STATUS_EVERY_FRAMES = 10
"""Frames between two status calls (1 s at the default 10 Hz camera)."""


class LoopDeadlineError(SimError):
    """A lockstep estimate or command did not come within its deadline (strict mode)."""


class FrameLike(Protocol):
    """What the loop reads of a frame."""

    @property
    def index(self) -> int:
        """Frame number from 0."""

    @property
    def stamp_ns(self) -> int:
        """Simulated time of the frame [ns]."""

    @property
    def is_control_tick(self) -> bool:
        """Whether the controller ticks at this frame."""


F = TypeVar('F', bound=FrameLike)
F_co = TypeVar('F_co', bound=FrameLike, covariant=True)
F_contra = TypeVar('F_contra', bound=FrameLike, contravariant=True)


class FrameSource(Protocol[F_co]):
    """Where frames come from: the simulator, or a bag."""

    @property
    def done(self) -> bool:
        """No frame left."""

    @property
    def collision(self) -> Any:
        """The collision that ended the run, or None."""

    def frame(self) -> F_co:
        """The current frame."""

    def set_command(self, accel_mps2: float) -> None:
        """Apply a command (held until the next)."""

    def advance(self) -> None:
        """Move to the next frame."""


class LoopHooks(Protocol, Generic[F_contra]):
    """What a runner plugs into :func:`run_loop`."""

    def frame(self, frame: F_contra) -> None:
        """Publish or record the frame's sensor and ground-truth messages."""

    def clock(self, stamp_ns: int) -> None:
        """Move simulated time to ``stamp_ns``."""

    def estimate(self, frame: F_contra) -> bool:
        """Lockstep: get (wait for, or compute) the frame's estimate; False if it missed
        its deadline."""

    def command(self, frame: F_contra) -> float | None:
        """Lockstep control tick: the tick's command [m/s^2]; None if it missed its
        deadline (the plant holds the previous command)."""

    def latest_command(self, frame: F_contra) -> float | None:
        """Real time: the command to apply at ``frame`` (the newest received, or what
        the runner's command timeout imposes), None to keep the plant's."""

    def status(self, frame: F_contra) -> None:
        """Periodic status (diagnostics, progress)."""

    def finished(self, outcome: str) -> None:
        """The run ended: ``finished`` or ``collision``."""


def run_loop(core: FrameSource[F], hooks: LoopHooks[F], *, lockstep: bool = True,
             strict: bool = True,
             pace: Callable[[int], None] | None = None,
             should_stop: Callable[[], bool] = lambda: False) -> str | None:
    """Run ``core``'s scenario to its end through ``hooks``.

    ``pace(stamp_ns)`` (real time) blocks until a frame's wall time. Returns the outcome
    (``finished`` or ``collision``), or None when ``should_stop`` ended the run early
    (then :meth:`LoopHooks.finished` is not called).

    Raises:
        LoopDeadlineError: in lockstep with ``strict``, on the first missed estimate or
            command, naming the stamp.
    """
    while not core.done:
        if should_stop():
            return None
        frame = core.frame()
        if lockstep:
            hooks.frame(frame)
            if not hooks.estimate(frame):
                _missed(strict, should_stop, 'estimate', frame)
            hooks.clock(frame.stamp_ns)
            if frame.is_control_tick:
                cmd = hooks.command(frame)
                if cmd is None:
                    _missed(strict, should_stop, 'command', frame)
                else:
                    core.set_command(cmd)
        else:
            if pace is not None:
                pace(frame.stamp_ns)
            hooks.clock(frame.stamp_ns)
            hooks.frame(frame)
            cmd = hooks.latest_command(frame)
            if cmd is not None:
                core.set_command(cmd)
        if frame.index % STATUS_EVERY_FRAMES == 0:
            hooks.status(frame)
        core.advance()
    outcome = 'collision' if core.collision else 'finished'
    hooks.finished(outcome)
    return outcome


def _missed(strict: bool, should_stop: Callable[[], bool], what: str,
            frame: FrameLike) -> None:
    if strict and not should_stop():
        raise LoopDeadlineError(f'missed {what} deadline at {frame.stamp_ns} ns (frame '
                                f'{frame.index}); strict lockstep ends the run')
