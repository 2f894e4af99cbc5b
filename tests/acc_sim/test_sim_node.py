"""sim_node in one executor: a short real-time run publishes every contract topic."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from acc_msgs_py import contract, convert
from acc_sim.sim_node import SimNode


def test_short_realtime_run_publishes_the_contract(rclpy_context: Any) -> None:
    """At 5x real time the 4 s scenario publishes frames, ground truth and /clock; a
    non-finite command, one beyond 20 m/s^2 and one stamped far ahead are counted and
    refused; the hardest accepted one is limited by the plant."""
    peer = rclpy.create_node('test_listener', context=rclpy_context)
    counts: dict[str, int] = {}
    topics = (contract.LEFT_IMAGE, contract.RIGHT_IMAGE, contract.LEFT_INFO, contract.RIGHT_INFO,
              contract.EGO_ODOM, contract.GT_HEADWAY, contract.GT_LEAD_ODOM, contract.CLOCK,
              contract.SET_SPEED, contract.DIAGNOSTICS)
    for t in topics:
        peer.create_subscription(t.python_type(), t.name,
                                 lambda _m, n=t.name: counts.__setitem__(n, counts.get(n, 0) + 1),
                                 t.qos.to_rclpy())
    cmd_pub = peer.create_publisher(contract.ACCEL_CMD.python_type(), contract.ACCEL_CMD.name,
                                    contract.ACCEL_CMD.qos.to_rclpy())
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
        sent = False
        while time.monotonic() < end and not node.finished.is_set():
            exe.spin_once(timeout_sec=0.05)
            if not sent and counts.get(contract.CLOCK.name, 0) >= 5:
                now = node.core.stamp_ns
                for value in (math.nan, -1e6):   # accel_to_msg itself refuses both
                    bad = convert.accel_to_msg(convert.AccelCommand(now, 0.0))
                    bad.accel.linear.x = value
                    cmd_pub.publish(bad)
                # stamped far ahead of the simulation: it would never time out
                cmd_pub.publish(convert.accel_to_msg(convert.AccelCommand(now + 10**10, 1.0)))
                # the hardest a vehicle interface accepts, stamped now
                cmd_pub.publish(convert.accel_to_msg(convert.AccelCommand(now, -20.0)))
                sent = True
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
        # NaN and -1e6 m/s^2 refused, the future stamp refused; -20 m/s^2 taken, limited
        # by the plant, and then the command timeout brakes (no controller here)
        assert sent and node.rejections.counts == {'accel_cmd': 2, 'accel_cmd_future': 1}
        assert node._latest_cmd == -20.0 and node.command_timeouts >= 1
        ego = node.core.plant.ego
        assert -6.0 <= ego.accel_mps2 < 0.0
    finally:
        node.close()
        exe.shutdown()
        node.destroy_node()
        peer.destroy_node()


def test_scenario_set_parameter_overrides_the_file(rclpy_context: Any) -> None:
    """``scenario_set`` changes the loaded scenario (validated like a file)."""
    node = SimNode(context=rclpy_context, parameter_overrides=[
        Parameter('scenario', value='short'),
        Parameter('scenario_set', value=['seed=5', 'camera.weather=Fog']),
        Parameter('wait_for_nodes', value=['nobody']), Parameter('startup_timeout_s', value=30.0)])
    try:
        assert (node.scenario.seed, node.scenario.weather.value) == (5, 'Fog')
        assert node.core.scenario is node.scenario
    finally:
        node.close()
        node.destroy_node()


def _spin_until_finished(node: SimNode, ctx: Any, seconds: float) -> None:
    exe = SingleThreadedExecutor(context=ctx)
    exe.add_node(node)
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not node.finished.is_set():
            exe.spin_once(timeout_sec=0.05)
    finally:
        exe.shutdown()


def test_strict_lockstep_fails_the_run_on_a_missed_deadline(rclpy_context: Any) -> None:
    """Lockstep with nobody estimating: the first frame's estimate deadline passes, and
    the run ends with an error naming it (strict_lockstep, the default) instead of
    going on without the estimate; with strict_lockstep false it is counted and the run
    goes on."""
    node = SimNode(context=rclpy_context, parameter_overrides=[
        Parameter('scenario', value='short'), Parameter('deadline_s', value=0.05)])
    try:
        _spin_until_finished(node, rclpy_context, 30.0)
        assert node.finished.is_set()
        assert node.error is not None
        assert f'missed estimate deadline at {node.core.stamp_ns} ns' in node.error
        assert node.missed_estimates == 1 and node.core.frame_index == 0
    finally:
        node.close()
        node.destroy_node()
    lax = SimNode(context=rclpy_context, parameter_overrides=[
        Parameter('scenario', value='short'), Parameter('deadline_s', value=0.01),
        Parameter('strict_lockstep', value=False), Parameter('scenario_set',
                                                              value=['duration_s=0.5'])])
    try:
        _spin_until_finished(lax, rclpy_context, 60.0)
        assert lax.finished.is_set() and lax.error is None
        assert lax.missed_estimates >= 5 and lax.missed_commands >= 1
    finally:
        lax.close()
        lax.destroy_node()


def test_realtime_command_timeout_brakes(rclpy_context: Any) -> None:
    """Real time, one command and then silence (a dead controller): once the newest
    command is command_timeout_s old in simulated time, the simulated vehicle interface
    brakes at timeout_accel_mps2, counts it once, and says so in its diagnostics."""
    peer = rclpy.create_node('test_ctrl', context=rclpy_context)
    cmd_pub = peer.create_publisher(contract.ACCEL_CMD.python_type(), contract.ACCEL_CMD.name,
                                    contract.ACCEL_CMD.qos.to_rclpy())
    node = SimNode(context=rclpy_context, parameter_overrides=[
        Parameter('scenario', value='short'), Parameter('mode', value='realtime'),
        Parameter('rate', value=4.0), Parameter('wait_for_nodes', value=['test_ctrl']),
        Parameter('command_timeout_s', value=0.6), Parameter('timeout_accel_mps2', value=-2.5)])
    exe = SingleThreadedExecutor(context=rclpy_context)
    exe.add_node(node)
    exe.add_node(peer)
    try:
        end = time.monotonic() + 60
        sent = False
        while time.monotonic() < end and not node.finished.is_set():
            exe.spin_once(timeout_sec=0.02)
            if not sent and node.core.frame_index >= 1:
                cmd_pub.publish(convert.accel_to_msg(convert.AccelCommand(
                    node.core.stamp_ns, 0.5)))
                sent = True
        assert node.finished.is_set() and sent
        assert node.command_timeouts == 1
        assert node.core.plant.command_mps2 == -2.5
    finally:
        node.close()
        exe.shutdown()
        node.destroy_node()
        peer.destroy_node()


def test_an_aborted_run_exits_with_status_1(ros_domain: int) -> None:
    """The process: peers that never come up end the run with the error logged and exit
    status 1 (run_node's final_status), not the 0 of a finished scenario."""
    proc = subprocess.run(
        [str(Path(sys.executable).parent / 'sim_node'), '--ros-args', '-p', 'scenario:=short',
         '-p', 'wait_for_nodes:=[nobody]', '-p', 'startup_timeout_s:=1.0'],
        capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert 'peers not ready after 1 s' in proc.stderr and 'nobody' in proc.stderr
    assert 'Traceback' not in proc.stderr
