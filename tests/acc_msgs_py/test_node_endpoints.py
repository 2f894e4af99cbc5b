"""contract.NODE_ENDPOINTS is what the nodes really create, the start-up gate uses it,
and each node's endpoints are audited from the graph (no per-endpoint event handlers)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.event_handler import EventHandler
from rclpy.parameter import Parameter

from acc_msgs_py import contract
from acc_msgs_py.bag import BagWriter
from acc_sim import messages
from acc_sim.errors import SimError
from acc_sim.peers import not_ready, wait_for_peers


def _contract_endpoints(probe: Any, name: str) -> tuple[set[str], set[str]]:
    """The contract topics the graph shows ``name`` publishing and subscribing to."""
    pubs = {t for t, _ in probe.get_publisher_names_and_types_by_node(name, '/')}
    subs = {t for t, _ in probe.get_subscriber_names_and_types_by_node(name, '/')}
    known = set(contract.TOPICS_BY_NAME)
    return pubs & known, subs & known


def _until(cond: Callable[[], bool], seconds: float = 10.0) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def _nodes(ctx: Any, tmp_path: Path, checkpoint: Path) -> list[Any]:
    from acc_controller.controller_node import ControllerNode
    from acc_msgs_py.recorder_node import RecorderNode
    from acc_perception.perception_node import PerceptionNode
    from acc_sim.replay_node import ReplayNode
    from acc_sim.sim_node import SimNode

    bag = tmp_path / 'in'
    with BagWriter(bag) as writer:
        writer.write_message(contract.CLOCK.name, 0, messages.clock(0))
    # the simulator and the replayer wait for a peer that never comes, so they stay idle
    idle = [Parameter('wait_for_nodes', value=['nobody']),
            Parameter('startup_timeout_s', value=600.0)]
    return [SimNode(context=ctx, parameter_overrides=[Parameter('scenario', value='short'),
                                                       *idle]),
            ReplayNode(context=ctx, parameter_overrides=[Parameter('bag', value=str(bag)),
                                                         *idle]),
            PerceptionNode(context=ctx, parameter_overrides=[
                Parameter('checkpoint', value=str(checkpoint)),
                Parameter('warmup_image_size', value=0)]),
            ControllerNode(context=ctx),
            RecorderNode(context=ctx, parameter_overrides=[
                Parameter('output', value=str(tmp_path / 'rec'))])]


def test_every_node_creates_exactly_its_contract_endpoints(
        rclpy_context: Any, tiny_checkpoint: Path, tmp_path: Path) -> None:
    """The graph shows each node with the contract topics the table lists, no more."""
    probe = rclpy.create_node('probe', context=rclpy_context)
    nodes = _nodes(rclpy_context, tmp_path, tiny_checkpoint)
    try:
        assert {n.get_name() for n in nodes} == set(contract.NODE_ENDPOINTS)
        for node in nodes:
            ends = contract.NODE_ENDPOINTS[node.get_name()]
            want = ({t.name for t in ends.publishes}, {t.name for t in ends.subscribes})
            assert _until(lambda: _contract_endpoints(probe, node.get_name()) == want), (
                node.get_name(), _contract_endpoints(probe, node.get_name()), want)
            # no endpoint keeps rclpy's per-endpoint event handlers in the executor's
            # wait set: the node's EndpointAudit covers every one of them
            ends_all = [*node.publishers, *node.subscriptions]
            assert [e.topic_name for e in ends_all if e.event_handlers] == []
            assert not [w for w in node.waitables if isinstance(w, EventHandler)]
            assert node.endpoint_audit.audited == len(ends_all), node.get_name()
    finally:
        for node in nodes:
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
        probe.destroy_node()


def test_gate_waits_for_every_endpoint_of_a_peer(rclpy_context: Any) -> None:
    """A peer that is in the graph but has not created all its topics is not ready; the
    gate names what is missing, times out with a SimError, and opens once it is wired."""
    me = rclpy.create_node('gate', context=rclpy_context)
    cmd = me.create_subscription(contract.ACCEL_CMD.python_type(), contract.ACCEL_CMD.name,
                                 lambda _m: None, contract.ACCEL_CMD.qos.to_rclpy())
    peer = rclpy.create_node('controller_node', context=rclpy_context)
    try:
        assert _until(lambda: 'controller_node' in me.get_node_names())
        problems = not_ready(me, ['controller_node'])
        assert 'controller_node does not publish /control/accel_cmd yet' in problems
        assert 'controller_node does not subscribe to /perception/headway yet' in problems
        assert any('our /control/accel_cmd subscription matched 0 of 1' in p for p in problems)
        with pytest.raises(SimError, match='not ready after 0.2 s'):
            wait_for_peers(me, ['controller_node'], 0.2, 0.0, threading.Event())
        ends = contract.NODE_ENDPOINTS['controller_node']
        for t in ends.publishes:
            peer.create_publisher(t.python_type(), t.name, t.qos.to_rclpy())
        for t in ends.subscribes[:-1]:
            peer.create_subscription(t.python_type(), t.name, lambda _m: None,
                                     t.qos.to_rclpy())
        assert _until(lambda: not_ready(me, ['controller_node']) == [
            'controller_node does not subscribe to /acc/set_speed yet'])
        t = ends.subscribes[-1]
        peer.create_subscription(t.python_type(), t.name, lambda _m: None, t.qos.to_rclpy())
        start = time.monotonic()
        wait_for_peers(me, ['controller_node'], 10.0, 0.0, threading.Event())
        assert time.monotonic() - start < 10.0 and cmd.get_publisher_count() == 1
        # a peer the contract does not list is checked by name only
        assert not_ready(me, ['gate']) == [] and not_ready(me, ['ghost']) == [
            'ghost is not in the graph']
    finally:
        peer.destroy_node()
        me.destroy_node()


def test_gate_follows_a_consistent_remapping(rclpy_context: Any) -> None:
    """With the same -r rule on both sides, the gate checks the remapped name."""
    remap = ['--ros-args', '-r', f'{contract.ACCEL_CMD.name}:=/vehicle/accel_request']
    me = rclpy.create_node('gate', context=rclpy_context, cli_args=remap)
    peer = rclpy.create_node('controller_node', context=rclpy_context, cli_args=remap)
    try:
        me.create_subscription(contract.ACCEL_CMD.python_type(), contract.ACCEL_CMD.name,
                               lambda _m: None, contract.ACCEL_CMD.qos.to_rclpy())
        assert _until(lambda: 'controller_node' in me.get_node_names())
        assert ('controller_node does not publish /vehicle/accel_request yet'
                in not_ready(me, ['controller_node']))
        ends = contract.NODE_ENDPOINTS['controller_node']
        for t in ends.publishes:
            peer.create_publisher(t.python_type(), t.name, t.qos.to_rclpy())
        for t in ends.subscribes:
            peer.create_subscription(t.python_type(), t.name, lambda _m: None,
                                     t.qos.to_rclpy())
        assert _until(lambda: not_ready(me, ['controller_node']) == [])
        pubs = {t for t, _ in me.get_publisher_names_and_types_by_node('controller_node', '/')}
        assert '/vehicle/accel_request' in pubs and contract.ACCEL_CMD.name not in pubs
    finally:
        peer.destroy_node()
        me.destroy_node()


def test_gate_waits_until_each_peer_reports_its_endpoints_matched(rclpy_context: Any,
                                                                  tmp_path: Path) -> None:
    """The gate also waits for each peer's own report (on /acc/matches) that it has
    matched the endpoints this node and the other named peers have: a recorder that has
    not yet heard our headway writer keeps it shut; the real recorder's report opens it."""
    from rclpy.executors import SingleThreadedExecutor

    from acc_msgs_py.node_util import diagnostic_status
    from acc_msgs_py.recorder_node import RecorderNode
    from acc_sim.peers import MatchReports

    me = rclpy.create_node('gate', context=rclpy_context)
    reports = MatchReports(me)
    me.create_publisher(contract.HEADWAY.python_type(), contract.HEADWAY.name,
                        contract.HEADWAY.qos.to_rclpy())
    recorder = RecorderNode(context=rclpy_context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'rec'))])
    try:
        assert _until(lambda: 'recorder_node' in me.get_node_names())
        assert 'recorder_node has not reported its matched endpoints yet' in not_ready(
            me, ['recorder_node'], reports)
        headway = f'{contract.MATCH_WRITERS}{contract.HEADWAY.name}'
        msg = contract.MATCHES.python_type()()
        msg.status = [diagnostic_status('recorder_node', 0, '', {headway: 0, 'junk': 'x'})]
        reports.on_report(msg)
        assert reports.get('recorder_node') == {headway: 0}
        assert _until(lambda: (f"recorder_node's {contract.HEADWAY.name} subscription matched "
                               f'0 of 1 writers') in not_ready(me, ['recorder_node'], reports))
        assert _until(lambda: not_ready(me, ['recorder_node']) == [])  # without reports: unseen
        executor = SingleThreadedExecutor(context=rclpy_context)
        executor.add_node(me)
        executor.add_node(recorder)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        try:
            wait_for_peers(me, ['recorder_node'], 20.0, 0.0, threading.Event(), reports)
            assert (reports.get('recorder_node') or {}).get(headway, 0) >= 1
        finally:
            executor.shutdown()
            spinner.join(timeout=5.0)
    finally:
        recorder.close()
        recorder.destroy_node()
        me.destroy_node()
