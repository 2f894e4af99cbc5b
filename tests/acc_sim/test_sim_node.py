"""sim_node in one executor: a short real-time run publishes every contract topic."""

from __future__ import annotations

import time
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from acc_msgs_py import contract
from acc_sim.sim_node import SimNode


def test_short_realtime_run_publishes_the_contract(rclpy_context: Any) -> None:
    """At 5x real time the 4 s scenario publishes frames, ground truth and /clock."""
    peer = rclpy.create_node('test_listener', context=rclpy_context)
    counts: dict[str, int] = {}
    topics = (contract.LEFT_IMAGE, contract.RIGHT_IMAGE, contract.LEFT_INFO, contract.RIGHT_INFO,
              contract.EGO_ODOM, contract.GT_HEADWAY, contract.GT_LEAD_ODOM, contract.CLOCK,
              contract.SET_SPEED, contract.DIAGNOSTICS)
    for t in topics:
        peer.create_subscription(t.python_type(), t.name,
                                 lambda _m, n=t.name: counts.__setitem__(n, counts.get(n, 0) + 1),
                                 t.qos.to_rclpy())
    node = SimNode(context=rclpy_context, parameter_overrides=[
        Parameter('scenario', value='short'), Parameter('mode', value='realtime'),
        Parameter('rate', value=5.0), Parameter('wait_for_nodes', value=['test_listener'])])
    # single-threaded: spin_once runs the callback before it returns, so the counts are
    # final when the loop below ends (the simulation has its own thread)
    exe = SingleThreadedExecutor(context=rclpy_context)
    exe.add_node(node)
    exe.add_node(peer)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and not node.finished.is_set():
            exe.spin_once(timeout_sec=0.05)
        assert node.finished.is_set()
        # drain what is still in flight: until every frame is in, or 2 s pass
        end = time.monotonic() + 2.0
        while time.monotonic() < end and counts.get(contract.LEFT_INFO.name, 0) < 40:
            exe.spin_once(timeout_sec=0.05)
        for _ in range(20):
            exe.spin_once(timeout_sec=0.01)
        # real time does not wait for the listener: its keep-last-10 queues may drop a
        # frame while this process is descheduled on a loaded machine (lockstep runs are
        # checked exactly in tests/test_system.py)
        for t in (contract.LEFT_IMAGE, contract.RIGHT_IMAGE, contract.GT_HEADWAY,
                  contract.EGO_ODOM, contract.GT_LEAD_ODOM, contract.LEFT_INFO):
            assert 38 <= counts.get(t.name, 0) <= 40, t.name
        # /clock is keep-last 1: a slow listener may see only the newest ticks
        assert 20 <= counts[contract.CLOCK.name] <= 40 and counts[contract.SET_SPEED.name] == 1
        assert counts[contract.DIAGNOSTICS.name] >= 4
        assert node.core.collision is None
    finally:
        node.close()
        exe.shutdown()
        node.destroy_node()
        peer.destroy_node()
