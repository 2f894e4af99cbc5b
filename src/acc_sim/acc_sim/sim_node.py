"""``sim_node``: the simulator as a ROS 2 node.

Publishes ``/clock``, both camera images and camera infos at the camera rate,
``/ground_truth/headway``, ``/ground_truth/lead/odom``, ``/vehicle/odom`` and
``/acc/set_speed``; applies ``/control/accel_cmd`` with a zero-order hold.

``lockstep`` (default): deterministic. For each frame the node publishes the frame,
waits for the ``/perception/headway`` estimate with that frame's stamp, then publishes
``/clock`` at the frame's time; on a control tick it waits for the command stamped with
the tick's time before stepping on. A wait longer than ``deadline_s`` (wall) is a missed
deadline, counted in diagnostics; the run goes on with what it has.
``realtime``: paced by the wall clock times ``rate``; nothing waits.

The node exits when the scenario ends or on a collision (``exit_on_finish``), after
publishing a final diagnostics message with the outcome.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

from rclpy.node import Node

from acc_msgs_py import contract, convert
from acc_msgs_py.endpoint_audit import EndpointAudit
from acc_msgs_py.errors import ContractError
from acc_msgs_py.node_util import Counter, MatchReporter, declare_dataclass, run_node
from acc_sim import messages
from acc_sim.errors import SimError
from acc_sim.loop import run_loop
from acc_sim.peers import MatchReports, StampWaiter, shut_down_when, wait_for_peers
from acc_sim.scenario import load_scenario
from acc_sim.simcore import Frame, SimCore

MAX_COMMAND_LEAD_S = 1.0
"""How far ahead of the simulated time a command's stamp may be [s]: the controller
stamps with the simulation's /clock, so only a broken or hostile sender is further."""

_IMAGE_TOPICS = frozenset((contract.LEFT_IMAGE.name, contract.RIGHT_IMAGE.name))


@dataclass(frozen=True)
class SimNodeParams:
    """Node parameters."""

    scenario: str = 'step'
    scenario_set: tuple[str, ...] = field(default=())
    mode: str = 'lockstep'
    rate: float = 1.0
    deadline_s: float = 30.0
    wait_for_nodes: tuple[str, ...] = field(default=())
    startup_timeout_s: float = 60.0
    settle_s: float = 1.0
    exit_on_finish: bool = True
    strict_lockstep: bool = True
    command_timeout_s: float = 1.0
    timeout_accel_mps2: float = -3.0
    latency_log: str = ''

    def __post_init__(self) -> None:
        """Validate."""
        if self.mode not in ('lockstep', 'realtime'):
            raise SimError(f'mode must be lockstep or realtime, got {self.mode!r}')
        if self.rate <= 0 or self.deadline_s <= 0 or self.startup_timeout_s <= 0:
            raise SimError('rate, deadline_s and startup_timeout_s must be > 0')
        if not self.command_timeout_s > 0 or not -20.0 <= self.timeout_accel_mps2 <= 0.0:
            raise SimError('command_timeout_s must be > 0 and timeout_accel_mps2 in [-20, 0]')


DOCS = {'scenario': 'shipped scenario name or path to a scenario YAML',
        'scenario_set': 'KEY=VALUE overrides of the scenario (e.g. seed=3, '
                        'camera.weather=Fog, lead.speed_after_mps=25)',
        'mode': 'lockstep (deterministic, waits for estimates and commands) or realtime',
        'rate': 'real-time factor in realtime mode',
        'deadline_s': 'lockstep: wall-clock wait for an estimate or command before it counts '
                      'as a missed deadline [s]',
        'wait_for_nodes': 'nodes that must be up, with every contract topic they publish or '
                          'subscribe to in the graph, before the simulation starts',
        'startup_timeout_s': 'how long to wait for those nodes [s]',
        'settle_s': 'extra wall time after every peer has reported its endpoints matched '
                    '(a margin) [s]',
        'exit_on_finish': 'shut down when the scenario ends',
        'strict_lockstep': 'lockstep: a missed estimate or command deadline ends the run with '
                           'an error and a non-zero exit (the run would no longer be the '
                           'in-process one); false: count it and go on',
        'command_timeout_s': 'real time: with no new command for this long (simulated time), '
                             'the simulated vehicle interface brakes, as a real one must when '
                             'its controller dies [s]',
        'timeout_accel_mps2': 'the deceleration it brakes with then [m/s^2]',
        'latency_log': 'lockstep: write every frame\'s wall-clock waits (frame published -> '
                       'its estimate received, -> its command received) to this JSON-lines '
                       'file when the run ends ("" = off; acc bench reads it)'}


class SimNode(Node):
    """Run a scenario and talk the contract."""

    def __init__(self, **kwargs: Any) -> None:
        """Load the scenario, create publishers and start the simulation thread."""
        super().__init__('sim_node', **kwargs)
        self.params = declare_dataclass(self, SimNodeParams, DOCS)
        self.scenario = load_scenario(self.params.scenario, self.params.scenario_set)
        self.core = SimCore(self.scenario)
        self.rejections = Counter(self.get_logger())
        self.pubs = {t.name: self.create_publisher(t.python_type(), t.name, t.qos.to_rclpy())
                     for t in contract.NODE_ENDPOINTS['sim_node'].publishes}
        self._estimates = StampWaiter()
        self._commands = StampWaiter()
        self._latest_cmd: float | None = None
        self._latest_cmd_stamp = 0
        self.command_timeouts = 0
        self.create_subscription(contract.HEADWAY.python_type(), contract.HEADWAY.name,
                                 self.on_headway, contract.HEADWAY.qos.to_rclpy())
        self.create_subscription(contract.ACCEL_CMD.python_type(), contract.ACCEL_CMD.name,
                                 self.on_accel_cmd, contract.ACCEL_CMD.qos.to_rclpy())
        self._reports = MatchReports(self)
        self._matches = MatchReporter(self)
        self.endpoint_audit = EndpointAudit(self, self.pubs[contract.DIAGNOSTICS.name],
                                            stamp_ns=lambda: self.core.stamp_ns)
        self.missed_estimates = 0
        self.missed_commands = 0
        self.finished = threading.Event()
        self.error: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='sim-loop', daemon=True)
        self._thread.start()

    def on_headway(self, msg: Any) -> None:
        """Note that the estimate for a frame arrived."""
        try:
            est = convert.headway_from_msg(msg)
        except ContractError as exc:
            self.rejections.reject('headway', str(exc))
            return
        self._estimates.post(est.stamp_ns, est.mean_m)

    def on_accel_cmd(self, msg: Any) -> None:
        """Receive a command (held until the next). As a vehicle interface must, refuse
        a command beyond +-20 m/s^2, one stamped more than ``MAX_COMMAND_LEAD_S`` ahead
        of the simulated time (it would look fresh to the command timeout for as long),
        and one older than the newest taken (a reordered or replayed message)."""
        try:
            cmd = convert.accel_from_msg(msg)
        except ContractError as exc:
            self.rejections.reject('accel_cmd', str(exc))
            return
        now_ns = self.core.stamp_ns
        if cmd.stamp_ns > now_ns + int(MAX_COMMAND_LEAD_S * 1e9):
            self.rejections.reject('accel_cmd_future', f'command stamped '
                                   f'{(cmd.stamp_ns - now_ns) / 1e9:.3f} s ahead of the '
                                   f'simulation ({now_ns} ns)')
            return
        if cmd.stamp_ns < self._latest_cmd_stamp:
            self.rejections.reject('accel_cmd_stale', f'command stamped {cmd.stamp_ns} ns, '
                                   f'before the newest ({self._latest_cmd_stamp} ns)')
            return
        self._latest_cmd = cmd.accel_mps2
        self._latest_cmd_stamp = cmd.stamp_ns
        self._commands.post(cmd.stamp_ns, cmd.accel_mps2)

    def _publish(self, topic: contract.Topic, msg: Any) -> None:
        self.pubs[topic.name].publish(msg)

    def _run(self) -> None:
        try:
            wait_for_peers(self, self.params.wait_for_nodes, self.params.startup_timeout_s,
                           self.params.settle_s, self._stop, self._reports)
            self._simulate()
        except SimError as exc:
            self.error = str(exc)
            self.get_logger().error(str(exc))
            self._final_diagnostics(f'error: {exc}')
        except Exception:
            # a signal shuts the context down before close() stops this thread: the
            # publish that fails then is the end of the run, not an error
            if not self._stopping():
                raise
        finally:
            self.finished.set()

    def _simulate(self) -> None:
        core, lockstep = self.core, self.params.mode == 'lockstep'
        self._publish(contract.SET_SPEED, messages.set_speed(self.scenario.set_speed_mps))
        self._wall0 = time.monotonic()

        def pace(stamp_ns: int) -> None:
            target = self._wall0 + stamp_ns / 1e9 / self.params.rate
            time.sleep(max(0.0, target - time.monotonic()))

        outcome = run_loop(core, _NodeHooks(self), lockstep=lockstep,
                           strict=self.params.strict_lockstep, pace=pace,
                           should_stop=self._stopping)
        if outcome is not None:
            self.get_logger().info(f'scenario {self.scenario.name} {outcome} at '
                                   f'{core.stamp_ns / 1e9:.2f} s')

    def _stopping(self) -> bool:
        """close() was called, or a signal shut rclpy down."""
        return self._stop.is_set() or not self.context.ok()

    def _diagnostics(self, stamp_ns: int, message: str, level: int = 0) -> None:
        self._publish(contract.DIAGNOSTICS, messages.sim_diagnostics(
            self.core, stamp_ns, message, missed_estimates=self.missed_estimates,
            missed_commands=self.missed_commands, rejected=self.rejections.total, level=level,
            command_timeouts=self.command_timeouts))

    def _final_diagnostics(self, outcome: str) -> None:
        self._diagnostics(self.core.stamp_ns, outcome, 0 if outcome == 'finished' else 1)

    def close(self) -> None:
        """Stop the simulation thread."""
        self._stop.set()
        self._thread.join(timeout=5.0)


class _NodeHooks:
    """:class:`~acc_sim.loop.LoopHooks` over DDS: publish, and wait for the peers."""

    def __init__(self, node: SimNode) -> None:
        self.node = node
        self.rig = node.core.rig
        self._timed_out = False
        self._timing = bool(node.params.latency_log)
        self._waits: list[dict[str, float | int | None]] = []
        self._t_frame_mono_ns = 0
        self._t_image_called_mono_ns = 0

    def frame(self, frame: Frame) -> None:
        self._t_frame_mono_ns = time.monotonic_ns()   # the clock of the publication logs
        for topic, msg in messages.frame_messages(frame, self.rig):
            if self._timing and topic.name in _IMAGE_TOPICS:
                # the latency budget starts the images' delivery at the last image's
                # publish() (no subscriber can hold the pair earlier)
                self._t_image_called_mono_ns = time.monotonic_ns()
            self.node._publish(topic, msg)

    def _since_frame_s(self) -> float:
        """Wall time since the frame began to go out [s], on the publication logs' clock."""
        return (time.monotonic_ns() - self._t_frame_mono_ns) / 1e9

    def clock(self, stamp_ns: int) -> None:
        self.node._publish(contract.CLOCK, messages.clock(stamp_ns))

    def estimate(self, frame: Frame) -> bool:
        n = self.node
        if n._estimates.wait(frame.stamp_ns, n.params.deadline_s, n._stop) is not None:
            if self._timing:
                self._waits.append({'stamp_ns': frame.stamp_ns, 'command_s': None,
                                    'estimate_s': self._since_frame_s(),
                                    'frame_mono_ns': self._t_frame_mono_ns,
                                    'image_called_mono_ns': self._t_image_called_mono_ns})
            return True
        n.missed_estimates += 1
        self._warn('estimate', frame.stamp_ns)
        return False

    def command(self, frame: Frame) -> float | None:
        n = self.node
        cmd = n._commands.wait(frame.stamp_ns, n.params.deadline_s, n._stop)
        if cmd is None:
            n.missed_commands += 1
            self._warn('command', frame.stamp_ns)
        elif self._timing and self._waits and self._waits[-1]['stamp_ns'] == frame.stamp_ns:
            self._waits[-1]['command_s'] = self._since_frame_s()
        return cmd

    def latest_command(self, frame: Frame) -> float | None:
        n = self.node
        if n._latest_cmd is None:
            return None
        if frame.stamp_ns - n._latest_cmd_stamp > n.params.command_timeout_s * 1e9:
            # the vehicle interface's watchdog: the controller went quiet
            if not self._timed_out:
                n.command_timeouts += 1
                n.get_logger().warning(
                    f'no command for {n.params.command_timeout_s:g} s at {frame.stamp_ns} ns: '
                    f'braking at {n.params.timeout_accel_mps2:g} m/s^2 until one comes')
            self._timed_out = True
            return n.params.timeout_accel_mps2
        self._timed_out = False
        return n._latest_cmd

    def status(self, frame: Frame) -> None:
        n = self.node
        n._diagnostics(frame.stamp_ns, 'running')
        if frame.index % 50 == 0:
            sim_s = frame.stamp_ns / 1e9
            n.get_logger().info(f'progress sim_time_s={sim_s:.1f} real_time_factor='
                                f'{sim_s / max(time.monotonic() - n._wall0, 1e-9):.2f}')

    def finished(self, outcome: str) -> None:
        self.node._final_diagnostics(outcome)
        if self._timing:
            path = Path(self.node.params.latency_log)
            path.write_text(''.join(json.dumps(w) + '\n' for w in self._waits))

    def _warn(self, what: str, stamp_ns: int) -> None:
        n = self.node
        if not n._stop.is_set():
            n.get_logger().warning(f'missed {what} deadline at {stamp_ns} ns '
                                   f'({n.params.deadline_s:g} s wall without it)')


def main(args: list[str] | None = None) -> NoReturn:
    """Run the simulator node (exits when the scenario ends, if ``exit_on_finish``)."""

    def factory() -> SimNode:
        node = SimNode()
        if node.params.exit_on_finish:
            shut_down_when(node.finished)
        return node

    # an aborted run (peers never ready, a strict lockstep deadline missed) is a failure
    run_node(factory, 'Car-following simulator with stereo cameras (publishes the '
                      'contract topics; lockstep or real time).', args,
             final_status=lambda node: 1 if node.error is not None else 0)


if __name__ == '__main__':
    main()
