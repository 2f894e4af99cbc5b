"""controller_node in one executor with fake inputs (no other processes)."""

from __future__ import annotations

import statistics
import time
from typing import Any

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from acc_controller import NATIVE
from acc_controller.controller_node import ControllerNode
from acc_msgs_py import contract, convert


class _Harness:
    def __init__(self, ctx: Any, **params: Any) -> None:
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = ControllerNode(context=ctx, parameter_overrides=overrides)
        self.peer = rclpy.create_node('test_peer', context=ctx)
        self.exe = SingleThreadedExecutor(context=ctx)
        self.exe.add_node(self.node)
        self.exe.add_node(self.peer)
        self.cmds: list[Any] = []
        self.diags: list[Any] = []
        self.speeds: list[Any] = []
        self.leads: list[Any] = []
        self.peer.create_subscription(contract.SPEED_CMD.python_type(), contract.SPEED_CMD.name,
                                      self.speeds.append, contract.SPEED_CMD.qos.to_rclpy())
        self.peer.create_subscription(contract.LEAD_STATE.python_type(),
                                      contract.LEAD_STATE.name, self.leads.append,
                                      contract.LEAD_STATE.qos.to_rclpy())
        self.peer.create_subscription(contract.ACCEL_CMD.python_type(), contract.ACCEL_CMD.name,
                                      self.cmds.append, contract.ACCEL_CMD.qos.to_rclpy())
        self.peer.create_subscription(contract.DIAGNOSTICS.python_type(),
                                      contract.DIAGNOSTICS.name, self.diags.append,
                                      contract.DIAGNOSTICS.qos.to_rclpy())
        self.headway = self.peer.create_publisher(contract.HEADWAY.python_type(),
                                                  contract.HEADWAY.name,
                                                  contract.HEADWAY.qos.to_rclpy())
        self.odom = self.peer.create_publisher(contract.EGO_ODOM.python_type(),
                                               contract.EGO_ODOM.name,
                                               contract.EGO_ODOM.qos.to_rclpy())

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.exe.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.exe.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()


def _status(diag: Any) -> str:
    return {kv.key: kv.value for kv in diag.status[0].values}['status']


def test_stale_and_missing_inputs_fall_back(rclpy_context: Any) -> None:
    """With no inputs the node publishes fallback braking, flagged in diagnostics."""
    h = _Harness(rclpy_context, control_period_s=0.1, command_rate_hz=0.0)
    try:
        h.spin(0.6)
        assert h.cmds, 'no command published'
        assert all(c.accel.linear.x <= 0 for c in h.cmds)
        assert _status(h.diags[-1]) == 'no_estimate'
    finally:
        h.close()


@pytest.mark.parametrize('profile', ['paper', 'safe', 'idm'])
def test_solves_with_fresh_inputs_and_rejects_bad_ones(rclpy_context: Any, profile: str) -> None:
    """Fresh estimates and odometry give solved commands; NaNs are counted, not fatal."""
    from acc_sim import messages
    from acc_sim.plant import VehicleState

    # a perception range of 50 m: the 40 m lead is tracked as a distance
    h = _Harness(rclpy_context, control_period_s=0.1, profile=profile, command_rate_hz=0.0,
                 lead_range_max_m=50.0, no_lead_min_m=150.0)
    try:
        t0 = h.node.get_clock().now().nanoseconds
        for k in range(15):
            stamp = t0 + (k - 14) * 100_000_000
            h.headway.publish(convert.headway_to_msg(convert.HeadwayEstimate(stamp, 40.0, 0.3)))
            h.odom.publish(messages.odometry(VehicleState(0.0, 15.0, 0.0), stamp, 'base_link'))
        bad = convert.headway_to_msg(convert.HeadwayEstimate(t0, 40.0, 0.3))
        bad.pose.covariance[0] = -1.0
        h.headway.publish(bad)

        def keep_fresh() -> None:
            now = h.node.get_clock().now().nanoseconds
            h.headway.publish(convert.headway_to_msg(convert.HeadwayEstimate(now, 40.0, 0.3)))
            h.odom.publish(messages.odometry(VehicleState(0.0, 15.0, 0.0), now, 'base_link'))
        h.peer.create_timer(0.05, keep_fresh)
        h.spin(1.0)
        statuses = [_status(d) for d in h.diags]
        assert 'solved' in statuses
        assert h.node.rejections.counts.get('headway', 0) == 1
        # a command and its tick's diagnostics share the tick's stamp (at the end of the
        # spin one may have arrived without the other)
        tick_status = {convert.stamp_to_ns(d.header.stamp): _status(d) for d in h.diags}
        solved = [c for c in h.cmds
                  if tick_status.get(convert.stamp_to_ns(c.header.stamp)) == 'solved']
        assert solved and all(c.accel.linear.x > 0 for c in solved)   # far lead, v < v_s
        values = [{kv.key: kv.value for kv in d.status[0].values} for d in h.diags]
        rel_speeds = []
        assert {v['prediction'] for v in values} == {'paper' if profile == 'paper' else 'filter'}
        assert {v['controller_core'] for v in values} == {NATIVE.core}   # which core ran
        for v in values:
            if v['status'] != 'solved':
                continue
            if profile == 'paper':
                # the relative speed the MPC started from: constant headway, so Prop. 2
                # gives p'_k = -a_{k-1} gap / 2 with the kinematic a_{k-1} and its gap
                expected = -float(v['accel_prev_kinematic_mps2']) * float(v['estimate_gap_s']) / 2
                assert abs(float(v['rel_speed_mps']) - expected) < 1e-4
            else:
                # the filter reports its relative speed with its uncertainty, and the MPC
                # starts from it
                rel_speeds.append(float(v['lead_rel_speed_mps']))
                assert float(v['rel_speed_mps']) == rel_speeds[-1]
                assert 0 < float(v['lead_gap_std_m']) and float(v['lead_rel_speed_std_mps']) > 0
        if profile != 'paper':
            # it sees a constant gap at constant ego speed: relative speed near 0. Where
            # no odometry covers an estimate's stamp yet (a loaded machine delivered one
            # before its odometry) the filter takes the ego's acceleration after the
            # newest reading from the commands it sent, which this fake ego ignores: such
            # a tick reads a slower lead after +2 m/s^2 commands, a faster one after
            # braking fallbacks, by at most the commands times the uncovered time (under
            # 1 s here; before the supervisor used the odometry up to its newest reading,
            # loaded runs showed one tick 1-2 m/s off)
            assert statistics.median(abs(r) for r in rel_speeds) < 0.1, rel_speeds
            bound = 1.5 * max(abs(c.accel.linear.x) for c in h.cmds)
            off = [r for r in rel_speeds if abs(r) >= 0.5]
            assert len(off) <= 1 and all(abs(r) < bound for r in off), (rel_speeds, bound)
    finally:
        h.close()


@pytest.mark.parametrize('name, value', [('r1', -1.0), ('profile', 'fast'),
                                         ('slack', 'none'), ('gate_nis', 0.0)])
def test_invalid_parameter_refused(rclpy_context: Any, name: str, value: Any) -> None:
    """An invalid parameter stops the node at start-up with a named error."""
    from acc_controller.errors import ParameterError
    with pytest.raises(ParameterError, match=name):
        ControllerNode(context=rclpy_context, parameter_overrides=[Parameter(name, value=value)])


def test_profile_sets_defaults_and_explicit_parameters_win(rclpy_context: Any) -> None:
    """profile chooses slack and prediction; one set explicitly overrides the profile."""
    node = ControllerNode(context=rclpy_context)
    try:
        assert (node.profile, node.supervisor.mpc.params.slack,
                node.supervisor.mpc.params.prediction) == ('safe', 'priority', 'filter')
    finally:
        node.destroy_node()
    node = ControllerNode(context=rclpy_context, parameter_overrides=[
        Parameter('profile', value='paper'), Parameter('slack', value='priority')])
    try:
        p = node.supervisor.mpc.params
        assert (p.slack, p.prediction, node.supervisor.filter) == ('priority', 'paper', None)
    finally:
        node.destroy_node()


def test_command_stream_holds_the_plan_and_publishes_the_lead(rclpy_context: Any) -> None:
    """With command_rate_hz = 20 and a 0.5 s control period the node sends about 20
    commands a second, each with its own increasing stamp and a target speed; between
    solves it repeats the plan; the lead state comes with every fused estimate. When the
    ticks stop (a 5 s control period), the plan is held only plan_timeout_s, then the
    fallback braking is sent."""
    from acc_sim import messages
    from acc_sim.plant import VehicleState

    h = _Harness(rclpy_context, control_period_s=0.5, command_rate_hz=20.0)
    try:
        def keep_fresh() -> None:
            now = h.node.get_clock().now().nanoseconds
            h.headway.publish(convert.headway_to_msg(convert.HeadwayEstimate(now, 40.0, 0.3)))
            h.odom.publish(messages.odometry(VehicleState(0.0, 15.0, 0.0), now, 'base_link'))
        h.peer.create_timer(0.1, keep_fresh)
        h.spin(0.8)                       # the first tick, then the stream
        n0, t0 = len(h.cmds), time.monotonic()
        h.spin(2.0)
        rate = (len(h.cmds) - n0) / (time.monotonic() - t0)
        assert 15.0 < rate < 25.0, rate
        stamps = [convert.stamp_to_ns(c.header.stamp) for c in h.cmds]
        assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
        assert len(h.speeds) == len(h.cmds)
        assert all(s.twist.linear.x >= 0 for s in h.speeds)
        assert h.node.held_commands > 0 and h.node.stale_plan_commands == 0
        assert len(h.leads) >= 15
        lead = convert.lead_from_msg(h.leads[-1])
        assert lead.in_range is False                           # 40 m: beyond range
        assert h.leads[-1].child_frame_id == contract.LEAD_BEYOND_RANGE
        # "gap > 25 m", no track: the range edge as a lower bound, relative speed unknown
        assert lead.gap_m == 25.0 and lead.gap_var_m2 == pytest.approx(0.3)
        assert lead.rel_speed_var_m2s2 == pytest.approx(100.0)
    finally:
        h.close()
    h = _Harness(rclpy_context, control_period_s=5.0, command_rate_hz=20.0,
                 plan_timeout_s=0.3)
    try:
        now = h.node.get_clock().now().nanoseconds
        h.headway.publish(convert.headway_to_msg(convert.HeadwayEstimate(now, 40.0, 0.3)))
        h.odom.publish(messages.odometry(VehicleState(0.0, 15.0, 0.0), now, 'base_link'))
        h.spin(0.3)
        h.node._solve_and_publish(h.node.get_clock().now().nanoseconds)   # one plan
        h.spin(1.0)
        assert h.node.held_commands > 0 and h.node.stale_plan_commands > 0
        assert h.cmds[-1].accel.linear.x == h.node.supervisor.mpc.params.fallback_accel_mps2
    finally:
        h.close()


def test_lockstep_tick_is_solved_on_its_inputs_before_the_clock(rclpy_context: Any) -> None:
    """On sim time with lockstep_await_s set, the tick at 0.5 s is solved once its
    estimate and odometry are in, while the clock still reads 0.4 s; the timer's call
    for it, even on a /clock that skipped 0.5 s (one taken late), solves nothing more;
    the next tick is solved early again. The tick's command is published before the
    lead state of the estimate that completed it (the command is what the vehicle waits
    for), and that lead state is still published, once."""
    from acc_sim import messages
    from acc_sim.plant import VehicleState

    h = _Harness(rclpy_context, use_sim_time=True, lockstep_await_s=2.0,
                 command_rate_hz=0.0, lead_range_max_m=50.0, no_lead_min_m=150.0)
    order: list[tuple[str, int]] = []

    def recording(name: str, publish: Any) -> Any:
        def record(msg: Any) -> None:
            order.append((name, convert.stamp_to_ns(msg.header.stamp)))
            publish(msg)
        return record

    h.node.cmd_pub.publish = recording('command', h.node.cmd_pub.publish)
    h.node.lead_pub.publish = recording('lead', h.node.lead_pub.publish)
    clock = h.peer.create_publisher(contract.CLOCK.python_type(), contract.CLOCK.name,
                                    contract.CLOCK.qos.to_rclpy())
    ms = 1_000_000

    def clock_to(stamp_ns: int) -> None:
        clock.publish(messages.clock(stamp_ns))
        end = time.monotonic() + 5.0
        while h.node.get_clock().now().nanoseconds != stamp_ns and time.monotonic() < end:
            h.exe.spin_once(timeout_sec=0.02)
        assert h.node.get_clock().now().nanoseconds == stamp_ns

    def inputs(stamp_ns: int) -> None:
        h.headway.publish(convert.headway_to_msg(convert.HeadwayEstimate(stamp_ns, 40.0,
                                                                         0.3)))
        h.odom.publish(messages.odometry(VehicleState(0.0, 15.0, 0.0), stamp_ns, 'base_link'))

    def wait_commands(n: int) -> None:
        end = time.monotonic() + 5.0
        while len(h.cmds) < n and time.monotonic() < end:
            h.exe.spin_once(timeout_sec=0.02)

    try:
        clock_to(100 * ms)
        for stamp in range(100 * ms, 500 * ms, 100 * ms):
            inputs(stamp)
        clock_to(400 * ms)
        h.spin(0.2)
        assert h.cmds == []                       # 0.5 s is the first tick: nothing yet
        inputs(500 * ms)
        wait_commands(1)
        assert [convert.stamp_to_ns(c.header.stamp) for c in h.cmds] == [500 * ms]
        assert h.node.get_clock().now().nanoseconds == 400 * ms
        assert order.count(('lead', 500 * ms)) == 1
        assert order.index(('command', 500 * ms)) < order.index(('lead', 500 * ms))
        clock_to(600 * ms)                         # /clock 0.5 s overwritten by 0.6 s
        h.spin(0.3)
        assert len(h.cmds) == 1
        for stamp in range(700 * ms, 1000 * ms, 100 * ms):
            inputs(stamp)
        clock_to(900 * ms)
        inputs(1000 * ms)
        wait_commands(2)
        clock_to(1000 * ms)
        h.spin(0.3)
        assert [convert.stamp_to_ns(c.header.stamp) for c in h.cmds] == [500 * ms, 1000 * ms]
        values = {kv.key: kv.value for kv in h.diags[-1].status[0].values}
        assert values['lockstep_early_ticks'] == '2' and values['ticks'] == '2'
        assert values['lockstep_wait_timeouts'] == '0'
    finally:
        h.close()
