"""Helpers shared by the project's rclpy nodes: parameters from dataclasses, diagnostics,
rate-limited error counting and the Jazzy ``main()`` idiom."""

from __future__ import annotations

import argparse
import dataclasses
import faulthandler
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any, NoReturn, TypeVar

from acc_msgs_py import contract

T = TypeVar('T')


def declare_dataclass(node: Any, cls: type[T], docs: dict[str, str], *, prefix: str = '',
                      defaults: T | None = None) -> T:
    """Declare one ROS parameter per field of the frozen dataclass ``cls`` and build it.

    Each parameter gets a descriptor with the field's documentation; the dataclass's own
    ``__post_init__`` validates the values, so a bad ``-p name:=value`` fails at start-up
    with the dataclass's named error.
    """
    from rcl_interfaces.msg import ParameterDescriptor, ParameterType

    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if defaults is not None:
            default = getattr(defaults, f.name)
        elif f.default is not dataclasses.MISSING:
            default = f.default
        else:
            default = f.default_factory()  # type: ignore[operator]
        original = default
        desc = ParameterDescriptor(description=docs.get(f.name, f.name))
        is_str_list = isinstance(default, tuple) and 'str' in str(f.type)
        if is_str_list:
            desc.type = ParameterType.PARAMETER_STRING_ARRAY
            default = [str(x) for x in default]
        elif isinstance(default, tuple):
            desc.type = ParameterType.PARAMETER_DOUBLE_ARRAY
            default = [float(x) for x in default]
        if isinstance(default, list) and not default:
            # an empty list carries no type: declare by type, read None as empty
            from rclpy.parameter import Parameter
            kind = (Parameter.Type.STRING_ARRAY if is_str_list
                    else Parameter.Type.DOUBLE_ARRAY)
            value = node.declare_parameter(prefix + f.name, kind, desc).value or []
        else:
            value = node.declare_parameter(prefix + f.name, default, desc).value
        if is_str_list:
            value = tuple(str(x) for x in value)
        elif isinstance(original, tuple):
            value = tuple(float(x) for x in value)
        elif isinstance(original, float) and isinstance(value, int):
            value = float(value)
        values[f.name] = value
    return cls(**values)


def diagnostic_status(name: str, level: int, message: str, values: dict[str, Any],
                      hardware_id: str = 'acc') -> Any:
    """Build a ``diagnostic_msgs/DiagnosticStatus`` with key/value pairs."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id)
    status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in values.items()]
    return status


class Counter:
    """Count rejected inputs per reason and log each reason at most every ``period_s``."""

    def __init__(self, logger: Any, period_s: float = 2.0) -> None:
        """Wrap a node logger."""
        self.counts: dict[str, int] = {}
        self._logger = logger
        self._period = period_s

    def reject(self, reason: str, detail: str) -> None:
        """Count and (rate-limited) log one rejection."""
        self.counts[reason] = self.counts.get(reason, 0) + 1
        self._logger.warning(f'rejected {reason} (#{self.counts[reason]}): {detail}',
                             throttle_duration_sec=self._period)

    @property
    def total(self) -> int:
        """All rejections so far."""
        return sum(self.counts.values())


def matched_endpoints(node: Any, topics: set[str]) -> dict[str, int]:
    """How many endpoints ``node``'s publishers (``readers:<topic>``) and subscriptions
    (``writers:<topic>``) on ``topics`` (resolved names) have matched, summed per topic:
    what :class:`MatchReporter` publishes and what a start-up gate checks of itself."""
    out: dict[str, int] = {}
    for ends, prefix, count in ((node.publishers, contract.MATCH_READERS,
                                 'get_subscription_count'),
                                (node.subscriptions, contract.MATCH_WRITERS,
                                 'get_publisher_count')):
        for end in ends:
            if end.topic_name in topics:
                key = f'{prefix}{end.topic_name}'
                out[key] = out.get(key, 0) + getattr(end, count)()
    return out


class MatchReporter:
    """Publish on :data:`contract.MATCHES` how many endpoints each of ``node``'s contract
    publishers and subscriptions has matched: at once when a count changes (checked every
    ``poll_s``) and every ``period_s`` anyway. Create it after the node's last contract
    endpoint. Wall-clock timers: the handshake runs before any simulated clock exists.
    """

    def __init__(self, node: Any, poll_s: float = 0.1, period_s: float = 1.0) -> None:
        """Start reporting for ``node``."""
        from rclpy.clock import Clock
        from rclpy.clock_type import ClockType

        self._node = node
        self._period = period_s
        self._topics = {node.resolve_topic_name(t.name) for t in contract.ALL_TOPICS}
        self._pub = node.create_publisher(contract.MATCHES.python_type(), contract.MATCHES.name,
                                          contract.MATCHES.qos.to_rclpy())
        self._last: dict[str, int] | None = None
        self._sent = 0.0
        self._timer = node.create_timer(poll_s, self.report,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def report(self) -> None:
        """Publish the counts if they changed or ``period_s`` has passed."""
        counts, now = matched_endpoints(self._node, self._topics), time.monotonic()
        if counts == self._last and now - self._sent < self._period:
            return
        self._last, self._sent = counts, now
        msg = contract.MATCHES.python_type()()
        msg.status = [diagnostic_status(self._node.get_name(), 0, 'matched endpoints', counts)]
        self._pub.publish(msg)


class UnknownParameterError(ValueError):
    """A parameter was given that the node does not declare (with strict_parameters)."""


def unknown_parameters(node: Any) -> list[str]:
    """Parameters given to ``node`` (``-p``, a params file) that it never declared: rclpy
    keeps them aside silently, so a typo would otherwise change nothing without a word."""
    given = set(getattr(node, '_parameter_overrides', {}) or {})
    return sorted(name for name in given if not node.has_parameter(name))


def check_parameters(node: Any) -> list[str]:
    """Warn about each unknown parameter of ``node`` (see :func:`unknown_parameters`),
    or refuse them when the node's ``strict_parameters`` parameter is true.

    Call it once the node has declared everything. Returns the unknown names.

    Raises:
        UnknownParameterError: with ``strict_parameters``, naming them.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    strict = bool(node.declare_parameter('strict_parameters', False, ParameterDescriptor(
        description='refuse parameters this node does not declare (default: warn)')).value)
    unknown = unknown_parameters(node)
    if unknown and strict:
        raise UnknownParameterError(f'unknown parameter(s) for {node.get_name()}: '
                                    f'{", ".join(unknown)}')
    for name in unknown:
        node.get_logger().warning(f'unknown parameter {name!r} ignored (this node does not '
                                  f'declare it; strict_parameters:=true refuses it)')
    return unknown


DEBUG_ENV = 'ACC_DEBUG'
"""Set to 1 for a node's full traceback when it fails to start."""

SHUTDOWN_DEADLINE_S = 4.0
"""Wall time a node has to exit once a signal asked it to stop (its ``close()``,
``destroy_node()``, rclpy's shutdown) [s]. Past it the node's threads are dumped to
stderr and the process exits with status 1: a worker thread stuck in a lock must not
keep alive a node that its supervisor (``acc run``, docker stop, systemd) was told to
stop."""

SPIN_POLL_S = 0.1
"""How often the spin loop looks at the stop request [s]: the longest a signal waits."""


class StopRequest:
    """SIGINT and SIGTERM, handled alike and in one place.

    While the node starts, a signal aborts the start-up (``KeyboardInterrupt``). Once it
    spins, a signal only sets :attr:`requested`: the spin loop ends, and the node's
    ``close()`` stops its worker threads *before* rclpy shuts down, so no thread
    publishes on a dead context and no exception escapes the executor. (rclpy's own
    handlers, which shut the context down from a helper thread at any moment, are not
    installed.) The first signal also arms the :data:`SHUTDOWN_DEADLINE_S` watchdog,
    faulthandler's C thread, which fires even where Python code cannot run; later
    signals are ignored, so a second Ctrl-C cannot interrupt the recorder closing its
    bag.
    """

    def __init__(self) -> None:
        """Install the handlers (from the main thread; elsewhere, do nothing)."""
        self.requested = False
        self.spinning = False
        self._armed = False
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, _frame: Any) -> None:
        if self.requested:
            return
        self.requested = True
        self.arm_deadline()
        if not self.spinning:
            raise KeyboardInterrupt(signal.Signals(signum).name)

    def arm_deadline(self) -> None:
        """Start the exit watchdog (once)."""
        if not self._armed:
            self._armed = True
            faulthandler.dump_traceback_later(SHUTDOWN_DEADLINE_S, exit=True)

    def begin_shutdown(self) -> None:
        """The node is stopping, for whatever reason: arm the watchdog, ignore signals."""
        self.requested = True
        self.arm_deadline()


EXECUTORS = ('single_threaded', 'events')
"""The executors a node can spin in (its ``executor`` parameter): ``single_threaded``
(rclpy's SingleThreadedExecutor, the default) or ``events`` (rclpy's EventsExecutor,
``rclpy.experimental`` in Jazzy: its wait-set handling is C++, so a message reaches its
callback sooner; the README's benchmark table has the measured difference)."""


class ExecutorChoiceError(ValueError):
    """The ``executor`` parameter names no known executor."""


def executor_choice(node: Any) -> str:
    """Declare and validate ``node``'s ``executor`` parameter (one of :data:`EXECUTORS`).

    Raises:
        ExecutorChoiceError: for any other value.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    value = str(node.declare_parameter('executor', EXECUTORS[0], ParameterDescriptor(
        description='executor to spin in: single_threaded (default) or events (rclpy\'s '
                    'experimental EventsExecutor: lower latency)')).value)
    if value not in EXECUTORS:
        raise ExecutorChoiceError(f'unknown executor {value!r}; known: {", ".join(EXECUTORS)}')
    return value


def spin_until_stopped(node: Any, stop: StopRequest, executor: str = EXECUTORS[0]) -> None:
    """Spin ``node`` in ``executor`` (one of :data:`EXECUTORS`) until ``stop`` is
    requested or its context is shut down (``shut_down_when``, a test)."""
    from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor

    spinner: Executor
    if executor == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        spinner = EventsExecutor(context=node.context)
    else:
        spinner = SingleThreadedExecutor(context=node.context)
    spinner.add_node(node)
    stop.spinning = True
    try:
        while not stop.requested and node.context.ok():
            try:
                spinner.spin_once(timeout_sec=SPIN_POLL_S)
            except ExternalShutdownException:
                break
            except Exception:
                if node.context.ok():
                    raise
                break      # the context went down under the wait: the end, not an error
    finally:
        stop.spinning = False
        spinner.remove_node(node)
        spinner.shutdown(timeout_sec=0.0)


def run_node(factory: Callable[[], Any], description: str,
             argv: Sequence[str] | None = None, *,
             final_status: Callable[[Any], int] | None = None) -> NoReturn:
    """The Jazzy main idiom with a ``--help`` that works without starting ROS, a
    shutdown that always ends (:class:`StopRequest`), and an exit that skips the native
    libraries' teardown (:func:`exit_process`).

    A node that cannot start (a bad parameter, a missing checkpoint, an unknown
    parameter with ``strict_parameters``) exits with status 1 after one line naming the
    error; the traceback follows only with ``ACC_DEBUG=1`` or ``--log-level debug``.
    Unknown parameters are warned about once the node is built. A node that ran exits
    with status 0, or ``final_status(node)`` where given (the simulator: 1 for an aborted
    run); an exception escaping the spin prints its traceback and exits with 1."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import get_default_context, remove_ros_args, try_shutdown

    args = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog=args[0].rsplit('/', 1)[-1], description=description,
        epilog='ROS arguments follow --ros-args: -r old:=new remaps a topic, -p name:=value '
               'sets a parameter, --params-file f.yaml loads parameters.')
    parser.parse_args(remove_ros_args(args)[1:])
    stop = StopRequest()
    # a crash in native code (SIGSEGV, SIGABRT, SIGFPE, SIGBUS) still names the Python
    # frames of every thread on stderr, so the node's log says where it died
    faulthandler.enable(all_threads=True)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    status = 0
    name = args[0].rsplit('/', 1)[-1]
    try:
        try:
            node = factory()
            executor = executor_choice(node)
            check_parameters(node)
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as exc:  # noqa: BLE001 - start-up failures end in one line
            debug = os.environ.get(DEBUG_ENV) == '1' or _log_level_debug(args)
            if debug:
                traceback.print_exc()
            print(f'{name}: error: {exc} ({type(exc).__name__})'
                  + ('' if debug else f'; {DEBUG_ENV}=1 for the traceback'), file=sys.stderr)
            status = 1
        else:
            spin_until_stopped(node, stop, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - reported, then the same orderly shutdown
        traceback.print_exc()
        status = 1
    finally:
        stop.begin_shutdown()
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        try_shutdown()
        # release the rcl context (and the middleware with it) here, in order, rather
        # than whenever the interpreter's teardown collects it
        get_default_context().destroy()
    if status == 0 and node is not None and final_status is not None:
        status = final_status(node)
    exit_process(status)


def exit_process(status: int) -> NoReturn:
    """End a node's process once everything it owns is closed: flush Python's and C's
    standard streams, then ``os._exit`` without the interpreter's teardown.

    What that skips is the teardown of the native libraries (torch, the middleware):
    in 2 of 210 SIGTERM cycles of a perception node under load, measured with
    ``acc stress shutdown``, it aborted (SIGABRT, "terminate called without an active
    exception") after the node had shut down and with no Python frame left, and it
    takes about a second even when it succeeds. Nothing of the node's is left to it:
    worker threads are joined, the recorder's bag is closed and the rcl context
    destroyed before this is called."""
    import ctypes

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass       # a closed or absent stream: nothing to flush
    try:
        ctypes.CDLL(None).fflush(None)       # C stdio (rcutils' log lines)
    except (OSError, AttributeError):
        pass
    os._exit(status)


def _log_level_debug(args: Sequence[str]) -> bool:
    """Whether the ROS arguments ask for ``--log-level debug``."""
    pairs = zip(args, args[1:], strict=False)
    return (any(a == '--log-level' and b.lower() == 'debug' for a, b in pairs)
            or '--log-level=debug' in (a.lower() for a in args))
