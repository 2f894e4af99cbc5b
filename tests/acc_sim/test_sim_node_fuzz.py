"""sim_node's property test: 1,000 seeded bad commands and estimates, each followed by
a valid command that must be taken as the vehicle's command."""

from __future__ import annotations

from typing import Any

import numpy as np
from rclpy.parameter import Parameter

from acc_msgs_py import convert, fuzz
from acc_sim.sim_node import SimNode

CASES = 1000


def test_bad_commands_never_stop_the_simulator(rclpy_context: Any) -> None:
    # the simulation thread waits for a peer that never comes: only the callbacks run
    node = SimNode(context=rclpy_context, parameter_overrides=[
        Parameter('wait_for_nodes', value=['nobody_node']),
        Parameter('startup_timeout_s', value=600.0)])
    rng = np.random.default_rng(3)
    kinds: dict[str, int] = {}
    try:
        taken = 0
        for i in range(CASES):
            # the simulated time advances as in a run; commands are stamped with it
            node.core.plant.steps = i + 1
            now = node.core.stamp_ns
            case = fuzz.bad_command(rng, now) if i % 2 else fuzz.bad_headway(rng, now)
            kinds[case.kind] = kinds.get(case.kind, 0) + 1
            before = node.rejections.total
            (node.on_accel_cmd if i % 2 else node.on_headway)(case.messages[0])
            if node.rejections.total == before:
                taken += 1
                # taken: a headway the simulator only notes, or a command it may apply
                cmd = case.messages[0]
                assert i % 2 == 0 or abs(cmd.accel.linear.x) <= 20.0, case.kind
            value = float(rng.uniform(-3, 2))
            node.on_accel_cmd(convert.accel_to_msg(convert.AccelCommand(now + 1, value)))
            assert node._latest_cmd == value and node._latest_cmd_stamp == now + 1, \
                f'case {i} ({case.kind})'
        assert len(kinds) >= 20, kinds
        assert node.rejections.total + taken == CASES
        assert node.error is None and node._thread.is_alive()
    finally:
        node.close()
        node.destroy_node()
