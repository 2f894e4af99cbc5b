"""Fault injection for ``acc run --fault NODE:ACTION@SECONDS`` (real-time runs).

Actions: ``kill`` (SIGKILL: the process is gone), ``stop`` (SIGSTOP: frozen, as a hung
process), ``cont`` (SIGCONT: a stopped process goes on), ``restart`` (killed if still
running, then started again with the same arguments). SECONDS count wall time from the
start of the simulation; in real time at rate 1 that is scenario time. Only the nodes
a vehicle stack would lose can be faulted: ``perception_node`` and ``controller_node``
(the simulator is the vehicle, the recorder the evidence). What the watchdog did is in
the bag (the controller's ``/diagnostics``), and ``DIR/faults.json`` records when each
fault was applied.
"""

from __future__ import annotations

import json
import os
import signal
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from acc_bringup.errors import RunError
from acc_bringup.launcher import Graph

FAULT_NODES = ('perception_node', 'controller_node')
ACTIONS = ('kill', 'stop', 'cont', 'restart')


@dataclass(frozen=True)
class Fault:
    """One scheduled fault."""

    node: str
    action: str
    at_s: float


def parse_fault(text: str) -> Fault:
    """Read ``NODE:ACTION@SECONDS``.

    Raises:
        RunError: naming what is wrong with ``text``.
    """
    node, sep, rest = text.partition(':')
    action, sep2, at = rest.partition('@')
    if not sep or not sep2:
        raise RunError(f'fault {text!r} is not NODE:ACTION@SECONDS '
                       f'(e.g. perception_node:kill@10)')
    if node not in FAULT_NODES:
        raise RunError(f'fault {text!r}: node must be one of {", ".join(FAULT_NODES)}')
    if action not in ACTIONS:
        raise RunError(f'fault {text!r}: action must be one of {", ".join(ACTIONS)}')
    try:
        at_s = float(at)
    except ValueError as exc:
        raise RunError(f'fault {text!r}: {at!r} is not a number of seconds') from exc
    if not 0.0 <= at_s < float('inf'):
        raise RunError(f'fault {text!r}: the time must be finite and >= 0')
    return Fault(node, action, at_s)


class FaultInjector:
    """Applies scheduled faults to a :class:`~acc_bringup.launcher.Graph` as time passes
    (call :meth:`poll` from the watch loop)."""

    def __init__(self, graph: Graph, faults: list[Fault]) -> None:
        """Schedule ``faults`` (sorted by time); the clock starts at :meth:`start`."""
        self.graph = graph
        self.pending = sorted(faults, key=lambda f: f.at_s)
        self.applied: list[dict[str, object]] = []
        self._t0: float | None = None

    @property
    def nodes(self) -> tuple[str, ...]:
        """The nodes that are expected to die or stop during the run."""
        return tuple(sorted({f.node for f in self.pending} | {
            str(a['node']) for a in self.applied}))

    @property
    def started(self) -> bool:
        """Whether the clock runs."""
        return self._t0 is not None

    def start(self) -> None:
        """Start the clock (when the simulation starts)."""
        self._t0 = time.monotonic()

    def poll(self) -> None:
        """Apply every fault whose time has come."""
        if self._t0 is None:
            return
        now = time.monotonic() - self._t0
        while self.pending and self.pending[0].at_s <= now:
            fault = self.pending.pop(0)
            outcome = self._apply(fault)
            self.applied.append({**asdict(fault), 'applied_at_s': round(now, 3),
                                 'outcome': outcome})

    def _apply(self, fault: Fault) -> str:
        proc = next((p for p in reversed(self.graph.procs) if p.name == fault.node), None)
        if proc is None:
            return 'no such process'
        alive = proc.popen.poll() is None
        if fault.action == 'restart':
            if alive:
                _signal(proc.popen.pid, signal.SIGKILL)
                proc.popen.wait(timeout=5.0)
            self.graph.restart(fault.node)
            return 'restarted'
        if not alive:
            return 'not running'
        sig = {'kill': signal.SIGKILL, 'stop': signal.SIGSTOP, 'cont': signal.SIGCONT}
        _signal(proc.popen.pid, sig[fault.action])
        return {'kill': 'killed', 'stop': 'stopped', 'cont': 'continued'}[fault.action]

    def write(self, path: Path) -> None:
        """Write what was applied (and what never came due) to ``path``."""
        path.write_text(json.dumps({'applied': self.applied,
                                    'not_reached': [asdict(f) for f in self.pending]},
                                   indent=2))


def _signal(pid: int, sig: signal.Signals) -> None:
    try:
        os.killpg(pid, sig)
    except ProcessLookupError:
        pass
