"""acc_msgs_py.endpoint_audit: rclpy's default incompatibility handlers replaced by a look
at the graph, which still names every peer that can never exchange messages with us."""

from __future__ import annotations

import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import LivelinessPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header, String

from acc_msgs_py.endpoint_audit import EndpointAudit, Incompatibility, check_peer, type_name

RELIABLE = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
INFINITE = Duration(nanoseconds=2**63 - 1)


def _peer(qos: QoSProfile, topic_type: str = 'std_msgs/msg/Header') -> Any:
    """A TopicEndpointInfo as the graph reports it: defaults read back as infinite."""
    reported = QoSProfile(depth=qos.depth, reliability=qos.reliability,
                          durability=qos.durability, deadline=INFINITE, lifespan=INFINITE,
                          liveliness_lease_duration=INFINITE)
    return SimpleNamespace(node_name='camera', node_namespace='/drivers',
                           topic_type=topic_type, qos_profile=reported)


def test_type_name_of_a_generated_message() -> None:
    assert type_name(Header) == 'std_msgs/msg/Header'
    assert type_name(String) == 'std_msgs/msg/String'


def test_check_peer_names_a_reliability_mismatch_in_either_direction() -> None:
    found = check_peer('subscription', 'std_msgs/msg/Header', RELIABLE, '/t',
                       _peer(BEST_EFFORT))
    assert found == Incompatibility('/t', 'subscription', '/drivers/camera',
                                    'Best effort publisher and reliable subscription')
    assert 'no messages pass' in found.describe() and 'publisher of /drivers/camera' in \
        found.describe()
    # our best-effort publisher, their reliable subscription
    assert check_peer('publisher', 'std_msgs/msg/Header', BEST_EFFORT, '/t',
                      _peer(RELIABLE)) is not None
    # the other way round both work (best effort reads from a reliable writer)
    assert check_peer('subscription', 'std_msgs/msg/Header', BEST_EFFORT, '/t',
                      _peer(RELIABLE)) is None
    assert check_peer('publisher', 'std_msgs/msg/Header', RELIABLE, '/t',
                      _peer(BEST_EFFORT)) is None


def test_check_peer_reads_the_graphs_infinite_defaults_as_unspecified() -> None:
    """The graph reports a default deadline and lease as infinite; rcl's check alone
    takes that for a deadline we do not offer. Read back as unspecified, a peer with the
    defaults is compatible; a deadline we really do not offer still is not."""
    assert check_peer('publisher', 'std_msgs/msg/Header', RELIABLE, '/t',
                      _peer(RELIABLE)) is None
    strict = _peer(RELIABLE)
    strict.qos_profile.deadline = Duration(seconds=1)
    found = check_peer('publisher', 'std_msgs/msg/Header', RELIABLE, '/t', strict)
    assert found is not None and 'deadline' in found.reason


def test_check_peer_reports_the_type_before_the_qos() -> None:
    found = check_peer('subscription', 'std_msgs/msg/Header', RELIABLE, '/t',
                       _peer(BEST_EFFORT, 'std_msgs/msg/String'))
    assert found is not None
    assert found.reason == 'type std_msgs/msg/String, this node std_msgs/msg/Header'


class _Diagnostics:
    """Stands for the node's /diagnostics publisher."""

    def __init__(self) -> None:
        self.sent: list[Any] = []

    def publish(self, msg: Any) -> None:
        self.sent.append(msg)


def _spin_until(executor: SingleThreadedExecutor, cond: Callable[[], bool],
                seconds: float = 10.0) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end and not cond():
        executor.spin_once(timeout_sec=0.05)
    return cond()


def test_the_audit_strips_the_default_handlers_and_reports_incompatible_peers(
        rclpy_context: Context, other_rclpy_context: Context) -> None:
    node = rclpy.create_node('audited', context=rclpy_context)
    peer = rclpy.create_node('camera', namespace='/drivers', context=other_rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    try:
        for topic in ('/a', '/b', '/c'):
            node.create_subscription(Header, topic, lambda _m: None, RELIABLE)
        node.create_publisher(Header, '/out', BEST_EFFORT)
        own = node.create_subscription(
            Header, '/own', lambda _m: None, RELIABLE, event_callbacks=SubscriptionEventCallbacks(
                incompatible_qos=lambda _e: None, use_default_callbacks=False))
        diagnostics = _Diagnostics()
        audit = EndpointAudit(node, diagnostics, period_s=0.05)
        # every default handler left the wait set; the node's own callback stayed
        assert len(own.event_handlers) == 1 and list(node.waitables) == own.event_handlers
        assert audit.audited == 5 and all(
            not e.event_handlers for e in [*node.publishers, *node.subscriptions] if e is not own)
        peer.create_publisher(Header, '/a', BEST_EFFORT)           # QoS
        peer.create_publisher(String, '/b', RELIABLE)               # type
        peer.create_publisher(Header, '/c', RELIABLE)               # fine
        peer.create_subscription(Header, '/out', lambda _m: None, RELIABLE)  # QoS
        executor.add_node(node)
        assert _spin_until(executor, lambda: len(audit.incompatible) == 3), audit.incompatible
        found = {(i.own_side, i.topic): i for i in audit.incompatible}
        assert set(found) == {('subscription', '/a'), ('subscription', '/b'),
                              ('publisher', '/out')}
        assert all(i.peer_node == '/drivers/camera' for i in found.values())
        assert found[('subscription', '/b')].reason.startswith('type std_msgs/msg/String')
        # one WARN status per finding, once: later looks find nothing new to say
        statuses = [s for m in diagnostics.sent for s in m.status]
        assert statuses and all(s.level == b'\x01' for s in statuses)
        assert sum(len(s.values) for s in statuses) == 3
        _spin_until(executor, lambda: False, 0.3)
        assert sum(len(s.values) for m in diagnostics.sent for s in m.status) == 3
        assert audit.errors == 0
    finally:
        executor.shutdown(timeout_sec=0.0)
        peer.destroy_node()
        node.destroy_node()


def test_a_peer_that_leaves_is_no_longer_reported(
        rclpy_context: Context, other_rclpy_context: Context) -> None:
    node = rclpy.create_node('audited', context=rclpy_context)
    peer = rclpy.create_node('camera', context=other_rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    try:
        node.create_subscription(Header, '/a', lambda _m: None, RELIABLE)
        audit = EndpointAudit(node, period_s=0.05)
        bad = peer.create_publisher(Header, '/a', BEST_EFFORT)
        executor.add_node(node)
        assert _spin_until(executor, lambda: len(audit.incompatible) == 1)
        peer.destroy_publisher(bad)
        assert _spin_until(executor, lambda: audit.incompatible == [])
    finally:
        executor.shutdown(timeout_sec=0.0)
        peer.destroy_node()
        node.destroy_node()


def test_a_liveliness_our_default_does_not_offer_is_reported(
        rclpy_context: Context, other_rclpy_context: Context) -> None:
    """Our publisher leaves liveliness to the system default (automatic, as the graph
    reports it); a subscription asking for manual-by-topic cannot match it. rcl's check
    on the requested profiles alone only says it cannot tell."""
    node = rclpy.create_node('audited', context=rclpy_context)
    peer = rclpy.create_node('strict', context=other_rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    try:
        node.create_publisher(Header, '/out', RELIABLE)
        audit = EndpointAudit(node, period_s=0.05)
        peer.create_subscription(Header, '/out', lambda _m: None, QoSProfile(
            depth=5, liveliness=LivelinessPolicy.MANUAL_BY_TOPIC))
        executor.add_node(node)
        assert _spin_until(executor, lambda: len(audit.incompatible) == 1)
        assert 'liveliness' in audit.incompatible[0].reason.lower()
    finally:
        executor.shutdown(timeout_sec=0.0)
        peer.destroy_node()
        node.destroy_node()


class _Handler:
    def __init__(self, name: str) -> None:
        def callback(_event: Any) -> None:
            pass
        callback.__name__ = name
        self.callback = callback
        self.destroyed = False

    def destroy(self) -> None:
        self.destroyed = True


class _End:
    def __init__(self, topic: str) -> None:
        self.topic_name, self.msg_type, self.qos_profile = topic, Header, RELIABLE
        self.event_handlers = [_Handler('_default_incompatible_qos_callback'),
                               _Handler('_default_incompatible_type_callback')]


class _Logger:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str, **_kw: Any) -> None:
        self.warnings.append(text)


class _FakeNode:
    """What EndpointAudit uses of a node, with a graph the test sets by hand."""

    def __init__(self, topics: tuple[str, ...]) -> None:
        self.publishers: list[_End] = []
        self.subscriptions = [_End(t) for t in topics]
        self.peers: dict[str, list[Any]] = {t: [] for t in topics}
        self.reads = 0
        self.failing: set[str] = set()
        self.logger = _Logger()
        self.removed: list[Any] = []

    def remove_waitable(self, w: Any) -> None:
        self.removed.append(w)

    def create_timer(self, *_a: Any, **_k: Any) -> None:
        return None

    def count_publishers(self, topic: str) -> int:
        if topic in self.failing:
            raise RuntimeError(f'{topic} is gone')
        return len(self.peers[topic])

    def get_publishers_info_by_topic(self, topic: str) -> list[Any]:
        self.reads += 1
        return list(self.peers[topic])

    def get_subscriptions_info_by_topic(self, _topic: str) -> list[Any]:
        return []       # our own endpoint not in the graph yet: the created profile

    def get_logger(self) -> _Logger:
        return self.logger

    def get_name(self) -> str:
        return 'fake'

    def get_namespace(self) -> str:
        return '/'


def _named(name: str, qos: QoSProfile = BEST_EFFORT) -> Any:
    peer = _peer(qos)
    peer.node_name, peer.node_namespace = name, '/'
    return peer


def test_a_peer_that_replaced_another_is_found_at_the_next_full_look() -> None:
    node = _FakeNode(('/a',))
    audit = EndpointAudit(node, full_look_every=4)
    assert len(node.removed) == 2 and all(h.destroyed for h in node.removed)
    node.peers['/a'] = [_named('good', RELIABLE)]
    audit.check()
    assert audit.incompatible == []
    node.peers['/a'] = [_named('bad')]          # same count: the count alone misses it
    audit.check()
    audit.check()
    assert audit.incompatible == [] and audit.looks == 3
    audit.check()                               # the 4th look reads every endpoint
    assert [i.peer_node for i in audit.incompatible] == ['/bad']
    assert len(node.logger.warnings) == 1


def test_an_unnamed_peer_waits_for_its_name_then_is_reported_unnamed() -> None:
    node = _FakeNode(('/a',))
    audit = EndpointAudit(node, unnamed_grace_s=0.2, full_look_every=1000)
    node.peers['/a'] = [_named('_NODE_NAME_UNKNOWN_'), _named('cam')]
    audit.check()
    assert [i.peer_node for i in audit.incompatible] == ['/cam']    # the unnamed one waits
    time.sleep(0.25)
    audit.check()
    assert sorted(i.peer_node for i in audit.incompatible) == ['/cam', 'an unnamed participant']
    node.peers['/a'] = [_named('cam')]          # it left: the topic is no longer re-read
    audit.check()
    reads = node.reads
    audit.check()
    audit.check()
    assert node.reads == reads and [i.peer_node for i in audit.incompatible] == ['/cam']


def test_a_destroyed_or_failing_endpoint_does_not_stop_the_others() -> None:
    node = _FakeNode(('/a', '/b', '/c'))
    audit = EndpointAudit(node)
    node.subscriptions.pop(0)                   # the node destroyed /a
    node.failing.add('/b')                      # /b's graph query raises
    node.peers['/c'] = [_named('bad')]
    audit.check()
    assert audit.audited == 2 and audit.errors == 1
    assert [i.topic for i in audit.incompatible] == ['/c']

