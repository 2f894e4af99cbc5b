"""controller_node's property test: 1,000 seeded bad estimates, odometry and set speeds,
each followed by valid input that the very next tick must use.

The node runs in this process; its subscription and timer callbacks are called
directly, with wall-clock stamps (the node's clock)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from rclpy.parameter import Parameter

from acc_controller.controller_node import ControllerNode
from acc_controller.supervisor import TickStatus
from acc_msgs_py import convert, fuzz

CASES = 1000
LOST = (TickStatus.NO_ESTIMATE, TickStatus.STALE_ESTIMATE, TickStatus.NO_ODOMETRY,
        TickStatus.NO_HISTORY, TickStatus.BAD_INPUT)


def test_bad_inputs_never_disable_the_controller(rclpy_context: Any) -> None:
    node = ControllerNode(context=rclpy_context, parameter_overrides=[
        Parameter('command_rate_hz', value=0.0)])
    sent: list[tuple[int, float]] = []
    send = node._send

    def record(stamp_ns: int, accel: float, speed: float) -> None:
        send(stamp_ns, accel, speed)
        sent.append((stamp_ns, accel))
    node._send = record  # type: ignore[method-assign]
    rng = np.random.default_rng(7)
    valid_odom = fuzz.bad_odometry(np.random.default_rng(0), 0).messages[0]
    kinds: dict[str, int] = {}
    alarmed = 0
    try:
        for i in range(CASES):
            now = time.time_ns()
            which = i % 3
            case = (fuzz.bad_headway(rng, now) if which == 0 else
                    fuzz.bad_odometry(rng, now) if which == 1 else fuzz.bad_set_speed(rng))
            kinds[case.kind] = kinds.get(case.kind, 0) + 1
            callback = (node.on_headway, node.on_odom, node.on_set_speed)[which]
            callback(case.messages[0])
            now = time.time_ns()
            node.on_headway(convert.headway_to_msg(convert.HeadwayEstimate(now, 40.0, 1.0)))
            convert.set_stamp(valid_odom.header, now)
            valid_odom.twist.twist.linear.x = 20.0
            node.on_odom(valid_odom)
            before = len(sent)
            node.on_tick()
            assert len(sent) == before + 1, f'case {i} ({case.kind}): no command'
            last = node.last
            assert last is not None
            why = f'case {i} ({case.kind}): {last.status} {last.detail}'
            # the valid input was used: never a missing or stale input after a bad one
            assert last.status not in LOST, why
            # a valid but alarming reading the fuzz may give (a 0 m gap with a 1 m^2
            # variance, 1 ms after a 40 m one) can leave no admissible plan: then the
            # controller brakes as hard as it may, never anything milder
            if last.status is TickStatus.SOLVER_FALLBACK:
                assert sent[-1][1] == node.supervisor.mpc.params.accel_min_mps2, why
                alarmed += 1
            else:
                assert last.status is TickStatus.SOLVED, why
            assert np.isfinite(sent[-1][1])
            assert node.supervisor.mpc.params.speed_min_mps <= node.supervisor.set_speed_mps \
                <= node.supervisor.mpc.params.speed_max_mps
        assert alarmed < CASES // 20, alarmed
        # and once the input is consistent again, the MPC plans as usual
        for _ in range(40):
            now = time.time_ns()
            node.on_headway(convert.headway_to_msg(convert.HeadwayEstimate(now, 40.0, 1.0)))
            convert.set_stamp(valid_odom.header, now)
            node.on_odom(valid_odom)
            node.on_tick()
            time.sleep(0.05)
        assert node.last is not None and node.last.status is TickStatus.SOLVED
        assert len(kinds) >= 20, kinds
        assert 'internal_error' not in node.rejections.counts, node.rejections.counts
        # no bad stamp passed for a clock that jumped back (that would reset every
        # history and the filter: a stamp an hour old did, before)
        assert node.supervisor.time_resets == 0
    finally:
        node.destroy_node()
