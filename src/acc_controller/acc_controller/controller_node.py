"""``controller_node``: the stochastic MPC as a ROS 2 node (a thin adapter).

Subscribes ``/perception/headway``, ``/vehicle/odom`` and ``/acc/set_speed``; every
``control_period_s`` (on sim time when ``use_sim_time`` is set) asks the
:class:`~acc_controller.supervisor.Supervisor` for a command and publishes it on
``/control/accel_cmd`` stamped with the tick's time, its target speed on
``/control/speed_cmd``, plus ``/diagnostics``. Between ticks it republishes the plan at
``command_rate_hz`` with its own stamps, for vehicle interfaces that expect a steady
stream, and never a plan older than ``plan_timeout_s``: after that it sends the
fallback braking. Each estimate the lead-state filter fuses is published on
``/acc/lead``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NoReturn

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node

from acc_controller import NATIVE
from acc_controller.diagnostics import command_messages, lead_message, tick_diagnostics
from acc_controller.errors import ControllerError, ParameterError
from acc_controller.lead_filter import FILTER_DOCS, LeadFilterParams
from acc_controller.lockstep import TickGate
from acc_controller.params import PARAM_DOCS, MpcParams
from acc_controller.profiles import DEFAULT_PROFILE, PROFILE_DOC, profile_params
from acc_controller.supervisor import Supervisor, SupervisorParams, TickResult
from acc_msgs_py import contract, convert
from acc_msgs_py.endpoint_audit import EndpointAudit
from acc_msgs_py.errors import ContractError
from acc_msgs_py.node_util import Counter, MatchReporter, declare_dataclass, run_node
from acc_msgs_py.publish_log import PublishLog

SUPERVISOR_DOCS = {
    'control_period_s': 'time between MPC solves [s] (paper: 0.5)',
    'estimate_timeout_s': 'newest estimate older than this -> fallback braking [s]',
    'odom_timeout_s': 'ego speed older than this -> fallback braking [s]',
    'min_gap_s': 'shortest estimate gap usable before one Dt old exists [s]',
    'gap_tolerance_s': 'how far from Dt the previous estimate may be [s]',
    'history_s': 'how much estimate and command history to keep; estimates and odometry '
                 'stamped further behind the node\'s clock are rejected [s]',
    'set_speed_mps': 'driver-set speed v_s until /acc/set_speed says otherwise [m/s]',
    'emergency_brake': 'command a_min when the pessimistic headway cannot absorb the '
                       'closing speed (not in the paper; off = the paper\'s controller)',
    'emergency_sigma': 'z of the pessimistic headway p - z sigma used by emergency_brake',
    'emergency_reaction_s': 'dead time before full braking acts, for emergency_brake [s] '
                            '(control period + actuator lag)',
    'max_future_s': 'estimates and odometry stamped more than this ahead of the node\'s '
                    'clock are rejected (they would prune the history) [s]',
    'lead_range_max_m': 'the perception\'s range R (the checkpoint\'s, acc run sets it: '
                        'compact 25 m, long_range 100 m): an estimate with P(d > R) >= 0.9 '
                        'is taken as "gap > R", never as a distance [m]',
    'range_edge_lead': 'without a track, a beyond-range or no-lead estimate is planned as '
                       'a lead at the range edge: ego_speed (driving at the ego\'s speed) '
                       'or standing (the sight-distance rule, much slower)',
    'no_lead_min_m': 'an estimate whose mean lies beyond this reads as no lead (the '
                     'checkpoint\'s farthest training lead, 3 R) [m]',
}


@dataclass(frozen=True)
class StreamParams:
    """How the node talks to the vehicle interface (not the MPC's business)."""

    command_rate_hz: float = 20.0
    plan_timeout_s: float = 1.0
    odom_qos: str = 'sensor_data'

    def __post_init__(self) -> None:
        """Validate."""
        if not (math.isfinite(self.command_rate_hz) and 0 <= self.command_rate_hz <= 200):
            raise ParameterError(f'command_rate_hz must be in [0, 200], got '
                                 f'{self.command_rate_hz}')
        if not (math.isfinite(self.plan_timeout_s) and self.plan_timeout_s > 0):
            raise ParameterError(f'plan_timeout_s must be > 0, got {self.plan_timeout_s}')
        if self.odom_qos not in contract.SUB_QOS_CHOICES:
            raise ParameterError(f'odom_qos must be one of '
                                 f'{", ".join(contract.SUB_QOS_CHOICES)}, got {self.odom_qos!r}')


STREAM_DOCS = {
    'command_rate_hz': 'rate of /control/accel_cmd and /control/speed_cmd: the latest '
                       'plan held between solves (0 = only at solves, as in lockstep '
                       'simulation) [Hz]',
    'plan_timeout_s': 'never republish a plan older than this; send the fallback braking '
                      'instead [s]',
    'odom_qos': 'odometry subscription: sensor_data (best effort, matches any publisher) '
                'or reliable (lossless lockstep simulation)',
}


class ControllerNode(Node):
    """Adapter between ROS messages and the supervisor."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, create the supervisor, wire topics and the timer."""
        super().__init__('controller_node', **kwargs)
        # the profile first: it sets the defaults of the MPC parameters declared next,
        # and any of them given explicitly still wins
        self.profile = str(self.declare_parameter(
            'profile', DEFAULT_PROFILE, ParameterDescriptor(description=PROFILE_DOC)).value)
        mpc_params = declare_dataclass(self, MpcParams, PARAM_DOCS,
                                       defaults=profile_params(self.profile))
        sup_params = declare_dataclass(self, SupervisorParams, SUPERVISOR_DOCS)
        filter_params = declare_dataclass(self, LeadFilterParams, FILTER_DOCS)
        self.stream = declare_dataclass(self, StreamParams, STREAM_DOCS)
        self.await_s = float(self.declare_parameter(
            'lockstep_await_s', 0.0, ParameterDescriptor(
                description='lockstep simulation: when a tick finds no estimate or speed '
                            'with the tick\'s stamp yet, wait up to this long (wall) for '
                            'them before solving (0 = never wait, for real vehicles)')).value)
        self.gate = TickGate(self.await_s)
        self._headway_received_ns = 0
        self.publish_log = PublishLog(str(self.declare_parameter(
            'publish_log', '', ParameterDescriptor(
                description='latency measurement: write each command\'s stamp, the '
                            'times just before and just after its publish(), when the '
                            'estimate of its stamp arrived and when its tick began [ns, '
                            'monotonic clock] to this file ("" = off; acc run sets it in '
                            'lockstep)')
        ).value), 'command', self.get_logger().warning)
        self.supervisor = Supervisor(mpc_params, sup_params, filter_params)
        self.get_logger().info(f'controller profile {self.profile}: planner '
                               f'{mpc_params.planner}, slack {mpc_params.slack}, prediction '
                               f'{mpc_params.prediction}; core {NATIVE.reason}')
        self.rejections = Counter(self.get_logger())
        self.last: TickResult | None = None
        self.ticks = 0
        self.fallbacks = 0
        self.create_subscription(contract.HEADWAY.python_type(), contract.HEADWAY.name,
                                 self.on_headway, contract.HEADWAY.qos.to_rclpy())
        odom_qos = contract.subscription_qos(self.stream.odom_qos, contract.EGO_ODOM.qos)
        self.create_subscription(contract.EGO_ODOM.python_type(), contract.EGO_ODOM.name,
                                 self.on_odom, odom_qos.to_rclpy())
        self.create_subscription(contract.SET_SPEED.python_type(), contract.SET_SPEED.name,
                                 self.on_set_speed, contract.SET_SPEED.qos.to_rclpy())
        self.cmd_pub = self.create_publisher(contract.ACCEL_CMD.python_type(),
                                             contract.ACCEL_CMD.name,
                                             contract.ACCEL_CMD.qos.to_rclpy())
        self.speed_pub = self.create_publisher(contract.SPEED_CMD.python_type(),
                                               contract.SPEED_CMD.name,
                                               contract.SPEED_CMD.qos.to_rclpy())
        self.lead_pub = self.create_publisher(contract.LEAD_STATE.python_type(),
                                              contract.LEAD_STATE.name,
                                              contract.LEAD_STATE.qos.to_rclpy())
        self.held_commands = 0
        self.stale_plan_commands = 0
        self.diag_pub = self.create_publisher(contract.DIAGNOSTICS.python_type(),
                                              contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos.to_rclpy())
        self.timer = self.create_timer(sup_params.control_period_s, self.on_tick)
        self._wait_timer = self.create_timer(0.05, self.on_wait_timer,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self.stream.command_rate_hz > 0:
            self.create_timer(1.0 / self.stream.command_rate_hz, self.on_stream)
        self._matches = MatchReporter(self)
        self.endpoint_audit = EndpointAudit(self, self.diag_pub)

    def on_headway(self, msg: Any) -> None:
        """Store a headway estimate (and run a tick that was waiting for it)."""
        self._headway_received_ns = self.publish_log.clock()
        self._guard(self._on_headway, msg, 'headway')

    def _guard(self, fn: Any, msg: Any, what: str) -> None:
        """Run a callback body; an unexpected exception is counted and logged as an
        internal error, never raised into the executor (the node keeps running)."""
        try:
            fn(msg)
        except Exception as exc:  # noqa: BLE001 - the last line of defence
            self.rejections.reject(f'{what}_internal_error', f'{type(exc).__name__}: {exc}')

    def _on_headway(self, msg: Any) -> None:
        try:
            est = convert.headway_from_msg(msg)
            self.supervisor.add_estimate(est.stamp_ns, est.mean_m, est.var_m2,
                                         now_ns=self.get_clock().now().nanoseconds)
            # the command of the tick at this stamp (lockstep) reports when its estimate
            # came (an accepted one: a rejected duplicate does not move it)
            self.publish_log.mark(est.stamp_ns, 'received', self._headway_received_ns)
        except (ContractError, ControllerError) as exc:
            self.rejections.reject('headway', str(exc))
        self._fuse_then_tick()

    def _fuse_then_tick(self) -> None:
        """Fuse every estimate the filter can take now, run a tick that was waiting for
        them, then publish the lead state at each one fused. The command goes out before
        the lead states: it is what the vehicle waits for, while ``/acc/lead`` is for
        monitoring. Fusing first keeps the filter's order, so the tick plans on the same
        state either way."""
        reports = self.supervisor.fuse_ready(self.get_clock().now().nanoseconds
                                             + int(self.supervisor.params.max_future_s * 1e9))
        self._run_pending()
        for report in reports:
            try:
                self.lead_pub.publish(lead_message(report))
            except ContractError as exc:
                self.rejections.reject('lead_state', str(exc))

    def _run_pending(self) -> None:
        tick_ns = self.gate.poll(self.supervisor.has_inputs_for)
        if tick_ns is not None:
            self._solve_and_publish(tick_ns)
        if self.gate.await_s > 0:       # lockstep only
            now_ns = self.get_clock().now().nanoseconds
            tick_ns = self.gate.early(self._next_tick_ns(now_ns), self._early_ready, now_ns)
            if tick_ns is not None:
                self._solve_and_publish(tick_ns)

    def _next_tick_ns(self, now_ns: int) -> int | None:
        """When the control timer calls next, the clock reading ``now_ns`` [ns] (None:
        cancelled). The clock moves only in this executor's callbacks (``/clock`` on sim
        time), so it stands still between the two reads. Inside the timer's callback rcl
        has already moved the next call one period on."""
        until = self.timer.time_until_next_call()
        return None if until is None else now_ns + until

    def _early_ready(self, tick_ns: int) -> bool:
        """A lockstep tick may run before its clock only on an estimate stamped exactly
        at it (a frame of the tick itself) and odometry as new: a timer whose period does
        not fall on frames never runs early."""
        return (self.supervisor.newest_estimate_ns == tick_ns
                and self.supervisor.has_inputs_for(tick_ns))

    def on_odom(self, msg: Any) -> None:
        """Store the ego speed."""
        self._guard(self._on_odom, msg, 'odometry')

    def _on_odom(self, msg: Any) -> None:
        try:
            self.supervisor.set_speed(convert.stamp_to_ns(msg.header.stamp),
                                      float(msg.twist.twist.linear.x),
                                      now_ns=self.get_clock().now().nanoseconds)
        except ControllerError as exc:
            self.rejections.reject('odometry', str(exc))
        self._fuse_then_tick()

    def on_set_speed(self, msg: Any) -> None:
        """Change v_s."""
        self._guard(self._on_set_speed, msg, 'set_speed')

    def _on_set_speed(self, msg: Any) -> None:
        try:
            self.supervisor.set_set_speed(float(msg.data))
        except ControllerError as exc:
            self.rejections.reject('set_speed', str(exc))

    def on_tick(self) -> None:
        """Solve and publish one command (never raises)."""
        now_ns = self.get_clock().now().nanoseconds
        following = self._next_tick_ns(now_ns)
        # the call's own due time: a /clock taken late may read past it
        due_ns = None if following is None else following - self.timer.timer_period_ns
        for tick_ns in self.gate.tick(now_ns, self.supervisor.has_inputs_for(now_ns),
                                      due_ns):
            self._solve_and_publish(tick_ns)
        if self.gate.pending_ns is not None:
            self._wait_timer.reset()

    def on_wait_timer(self) -> None:
        """Give up waiting for a pending tick's inputs after ``lockstep_await_s``."""
        self._run_pending()

    def _send(self, stamp_ns: int, accel_mps2: float, target_speed_mps: float) -> None:
        accel, speed = command_messages(stamp_ns, accel_mps2, target_speed_mps)
        called = self.publish_log.clock()
        self.cmd_pub.publish(accel)
        returned = self.publish_log.clock()
        self.speed_pub.publish(speed)
        self.publish_log.note(stamp_ns, called, returned)

    def close(self) -> None:
        """Close the publication log (``run_node`` calls it before the node goes)."""
        self.publish_log.close()

    def on_stream(self) -> None:
        """Republish the latest plan between solves (or the fallback once it is too old)."""
        self._guard(lambda _m: self._on_stream(), None, 'stream')

    def _on_stream(self) -> None:
        last = self.last
        if last is None:
            return      # nothing planned yet: the first tick sends the first command
        now_ns = self.get_clock().now().nanoseconds
        if now_ns <= last.stamp_ns:
            return
        try:
            if (now_ns - last.stamp_ns) / 1e9 <= self.stream.plan_timeout_s:
                self._send(now_ns, last.accel_mps2, self.supervisor.target_speed(last))
                self.held_commands += 1
            else:
                p = self.supervisor.mpc.params
                self._send(now_ns, p.fallback_accel_mps2,
                           max(self.supervisor.speed_mps + p.fallback_accel_mps2 * p.step_s, 0.0))
                self.stale_plan_commands += 1
                self.get_logger().warning(
                    f'no plan for {(now_ns - last.stamp_ns) / 1e9:.2f} s: fallback braking',
                    throttle_duration_sec=2.0)
        except ContractError as exc:
            self.rejections.reject('stream', str(exc))

    def _solve_and_publish(self, now_ns: int) -> None:
        self.publish_log.mark(now_ns, 'solving', self.publish_log.clock())
        try:
            result = self.supervisor.tick(now_ns)
            self._send(now_ns, result.accel_mps2, self.supervisor.target_speed(result))
        except (ContractError, ControllerError) as exc:
            self.rejections.reject('tick', str(exc))
            return
        except Exception as exc:  # noqa: BLE001 - the last line of defence: never crash
            # a defect, not an input: say so, brake, keep running
            self.rejections.reject('internal_error', f'{type(exc).__name__}: {exc}')
            p = self.supervisor.mpc.params
            try:
                self._send(now_ns, p.fallback_accel_mps2, 0.0)
            except ContractError:
                pass
            return
        self.ticks += 1
        self.last = result
        if result.status.fallback:
            self.fallbacks += 1
            self.get_logger().warning(f'fallback {result.status.value}: {result.detail}',
                                      throttle_duration_sec=2.0)
        self._publish_diagnostics(result)

    def _publish_diagnostics(self, r: TickResult) -> None:
        self.diag_pub.publish(tick_diagnostics(
            r, set_speed_mps=self.supervisor.set_speed_mps, fallbacks=self.fallbacks,
            rejected=self.rejections.total, ticks=self.ticks, supervisor=self.supervisor,
            gate=self.gate))


def main(args: list[str] | None = None) -> NoReturn:
    """Run the controller node."""
    run_node(ControllerNode, 'Chance-constrained stochastic MPC adaptive cruise '
                             'controller (publishes /control/accel_cmd).', args)


if __name__ == '__main__':
    main()
