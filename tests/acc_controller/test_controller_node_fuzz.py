"""controller_node's property test: 1,000 seeded bad estimates, odometry and set speeds,
each followed by valid input on which the very next tick must solve.

The node runs in this process; its subscription and timer callbacks are called
directly, with wall-clock stamps (the node's clock)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from rclpy.parameter import Parameter

from acc_controller.controller_node import ControllerNode
from acc_msgs_py import convert, fuzz

CASES = 1000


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
            assert last is not None and not last.status.fallback, \
                f'case {i} ({case.kind}): {last.status if last else None} ' \
                f'{last.detail if last else ""}'
            assert np.isfinite(sent[-1][1])
            assert node.supervisor.mpc.params.speed_min_mps <= node.supervisor.set_speed_mps \
                <= node.supervisor.mpc.params.speed_max_mps
        assert len(kinds) >= 20, kinds
        assert 'internal_error' not in node.rejections.counts, node.rejections.counts
    finally:
        node.destroy_node()
