"""Incompatible-endpoint warnings without a per-message cost.

rclpy gives every publisher and subscription two event handlers by default (incompatible
QoS, incompatible type), and its SingleThreadedExecutor rebuilds its wait set, every
handler included, for each callback it runs. On a node with many endpoints (the recorder
subscribes to every contract topic) that doubles the executor's cost per message
(``acc bench``'s DDS section has the measured effect). What those handlers are for, a
warning that a peer can never talk to us, needs no per-message work: a peer's QoS and type
are in the graph, and the graph changes only when an endpoint comes or goes.

:class:`EndpointAudit` removes those two default handlers from a node's endpoints and
looks at the graph instead, on a wall-clock timer: when the number of peers on one of the
node's topics changes, and every :data:`FULL_LOOK_EVERY` looks anyway, it reads the
peers' QoS and type and compares them with its own endpoint's as the graph reports it. It
warns once per incompatible peer endpoint, naming the peer's node, the topic and the
policy, and publishes a WARN status on ``/diagnostics``. Handlers a node set up itself
(any other event, or its own incompatibility callback) are left alone.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from acc_msgs_py import contract

AUDIT_PERIOD_S = 1.0
"""How often the audit counts the peers of each endpoint [s, wall clock]: how long a new
incompatible peer usually goes unreported. Counting costs about 15 us per topic (AMD
EPYC); reading a topic's endpoints about 100 us."""

UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'
"""What the graph names a peer's node before its node information has arrived."""
UNNAMED_GRACE_S = 3.0
"""How long an incompatible peer whose node is still unknown (a DDS application that is
no ROS node, or one whose discovery is slow) waits before it is reported unnamed [s]."""
FULL_LOOK_EVERY = 10
"""Every this many looks, the peers of every endpoint are read even where their count did
not change: a peer that left while an incompatible one joined between two looks leaves
the count as it was."""


@dataclass(frozen=True)
class Incompatibility:
    """A peer that can never exchange messages with one of our endpoints."""

    topic: str
    own_side: str
    """``publisher`` or ``subscription``: which of ours the peer cannot talk to."""
    peer_node: str
    """The peer's fully qualified node name."""
    reason: str
    """``type`` (the peer's type, then ours) or the QoS policy that does not match."""

    def describe(self) -> str:
        """One line for the log and the diagnostics."""
        peer = 'subscription' if self.own_side == 'publisher' else 'publisher'
        return (f'{self.topic}: {peer} of {self.peer_node} is incompatible with this '
                f'node\'s {self.own_side} ({self.reason}); no messages pass between them')


def type_name(msg_type: type) -> str:
    """The ROS type name of a generated message class: ``sensor_msgs/msg/Image``."""
    package = msg_type.__module__.split('.', 1)[0]
    return f'{package}/msg/{msg_type.__name__}'


def check_peer(own_side: str, own_type: str, own_qos: Any, topic: str,
               peer: Any) -> Incompatibility | None:
    """What keeps ``peer`` (an rclpy ``TopicEndpointInfo`` on ``topic``) from talking to
    our endpoint, or None. A type mismatch is reported before QoS; a QoS pair is
    incompatible where rclpy's own check says so for certain (``ERROR``), never where it
    cannot tell (a policy left to the system default)."""
    from rclpy.qos import QoSCompatibility, qos_check_compatible

    peer_node = f'{peer.node_namespace.rstrip("/")}/{peer.node_name}'
    if peer.topic_type != own_type:
        return Incompatibility(topic, own_side, peer_node,
                               f'type {peer.topic_type}, this node {own_type}')
    mine, theirs = _unspecified_infinite(own_qos), _unspecified_infinite(peer.qos_profile)
    pub_qos, sub_qos = (mine, theirs) if own_side == 'publisher' else (theirs, mine)
    compatibility, reason = qos_check_compatible(pub_qos, sub_qos)
    if compatibility == QoSCompatibility.ERROR:
        parts = [r.strip().removeprefix('ERROR:').strip() for r in reason.split(';')]
        return Incompatibility(topic, own_side, peer_node,
                               '; '.join(p for p in parts if p) or 'QoS')
    return None


_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_INFINITE_NS = 2**63 - 1
"""rmw's infinite duration [ns]: what the graph reports for a policy left at its default."""


def _unspecified_infinite(qos: Any) -> Any:
    """A copy of ``qos`` whose infinite durations read as unspecified (0), as an
    endpoint created with the defaults has them: the graph reports a peer's default
    deadline as infinite, and rcl's check would take that for a deadline the peer asks
    for and we do not offer."""
    from rclpy.duration import Duration

    out = copy.copy(qos)
    for name in _DURATIONS:
        if getattr(out, name).nanoseconds >= _INFINITE_NS:
            setattr(out, name, Duration())
    return out


def strip_default_handlers(endpoint: Any, node: Any) -> bool:
    """Remove those of ``endpoint``'s incompatible-QoS and incompatible-type handlers
    that are rclpy's defaults from ``node``'s wait set; True if it had any."""
    defaults = [h for h in endpoint.event_handlers
                if getattr(h.callback, '__name__', '') in _DEFAULT_CALLBACKS]
    if not defaults:
        return False
    for handler in defaults:
        node.remove_waitable(handler)
        endpoint.event_handlers.remove(handler)
        handler.destroy()
    return True


_DEFAULT_CALLBACKS = frozenset({'_default_incompatible_qos_callback',
                                '_default_incompatible_type_callback'})
"""The names of rclpy's default handler callbacks (Jazzy's ``rclpy.event_handler``):
a handler with any other callback is the node's own and stays."""


class EndpointAudit:
    """Strip ``node``'s default incompatibility handlers and report incompatible peers
    from the graph instead (module docstring). Create it after the node's last endpoint;
    endpoints created later keep rclpy's handlers.

    ``diagnostics``: the node's ``/diagnostics`` publisher, for a WARN status per new
    finding (None: the log only; the recorder has no publisher, and one made here would
    change what the contract says it publishes). ``stamp_ns``: the stamp for that status
    (default: the node's clock); a node whose clock is not the recording's (the
    simulator, perception on camera stamps) passes its own, since a recorder files a
    message by its stamp.
    """

    def __init__(self, node: Any, diagnostics: Any = None, *,
                 stamp_ns: Callable[[], int] | None = None,
                 period_s: float = AUDIT_PERIOD_S, full_look_every: int = FULL_LOOK_EVERY,
                 unnamed_grace_s: float = UNNAMED_GRACE_S) -> None:
        """Audit ``node``'s publishers and subscriptions."""
        from rclpy.clock import Clock
        from rclpy.clock_type import ClockType

        self._node = node
        self._diag_pub = diagnostics
        self._stamp_ns = stamp_ns
        self._full_every = max(1, full_look_every)
        self._grace_s = unnamed_grace_s
        self._endpoints: list[tuple[str, Any]] = []
        for side, ends in (('publisher', node.publishers), ('subscription', node.subscriptions)):
            for end in list(ends):
                if strip_default_handlers(end, node):
                    self._endpoints.append((side, end))
        self._counts: dict[tuple[str, str], int] = {}
        self.current: dict[tuple[str, str], list[Incompatibility]] = {}
        """The incompatible peers per (side, topic) at the last look."""
        self._warned: set[Incompatibility] = set()
        self._unnamed_since: dict[tuple[str, str], float] = {}
        self.looks = 0
        self.errors = 0
        """Looks at an endpoint that failed (a graph query raised): logged."""
        self._timer = node.create_timer(period_s, self.check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def audited(self) -> int:
        """How many endpoints the audit covers (their default handlers removed)."""
        return len(self._endpoints)

    @property
    def incompatible(self) -> list[Incompatibility]:
        """Every incompatible peer seen at the last look."""
        return [i for found in self.current.values() for i in found]

    def check(self) -> None:
        """Count each endpoint's peers; where a count changed (every endpoint on every
        ``full_look_every``-th look, so a peer that replaced another between two looks
        is found too), read the peers and report new incompatible ones. A timer
        callback: it never raises; an endpoint whose look fails is skipped this time."""
        node = self._node
        self.looks += 1
        full = self.looks % self._full_every == 0
        live = {id(e) for e in (*node.publishers, *node.subscriptions)}
        # an endpoint the node destroyed (rclpy's time source drops /clock when
        # use_sim_time is turned off) is no longer audited
        self._endpoints = [(side, end) for side, end in self._endpoints if id(end) in live]
        new: list[Incompatibility] = []
        for side, end in self._endpoints:
            try:
                new += self._look(side, end, full)
            except Exception as exc:  # noqa: BLE001 - an audit must not stop the node
                self.errors += 1
                node.get_logger().warning(
                    f'endpoint audit failed: {type(exc).__name__}: {exc}',
                    throttle_duration_sec=10.0)
        for problem in new:
            self._warned.add(problem)
            node.get_logger().warning(problem.describe())
        if new and self._diag_pub is not None:
            try:
                self._publish(new)
            except Exception as exc:  # noqa: BLE001 - the warnings above went out
                self.errors += 1
                node.get_logger().warning(f'endpoint audit status not published: {exc}')

    def _look(self, side: str, end: Any, full: bool) -> list[Incompatibility]:
        """The new incompatible peers of one endpoint."""
        node, topic = self._node, end.topic_name
        key = (side, topic)
        count = (node.count_subscribers if side == 'publisher' else node.count_publishers)(topic)
        if self._counts.get(key) == count and key not in self._unnamed_since and not full:
            return []
        peers = (node.get_subscriptions_info_by_topic(topic) if side == 'publisher'
                 else node.get_publishers_info_by_topic(topic))
        own_qos = self._own_qos(side, end, topic)
        own_type = type_name(end.msg_type)
        found, unnamed = [], False
        for info in peers:
            problem = check_peer(side, own_type, own_qos, topic, info)
            if problem is None:
                continue
            if info.node_name == UNKNOWN_NODE_NAME:
                # discovery tells the endpoint before the node that owns it: look
                # again, and report it unnamed only if it stays so
                unnamed = True
                since = self._unnamed_since.setdefault(key, time.monotonic())
                if time.monotonic() - since < self._grace_s:
                    continue
                problem = dataclasses.replace(problem, peer_node='an unnamed participant')
            found.append(problem)
        if not unnamed:
            self._unnamed_since.pop(key, None)
        self._counts[key] = count       # only once the look succeeded
        self.current[key] = found
        return [p for p in found if p not in self._warned]

    def _own_qos(self, side: str, end: Any, topic: str) -> Any:
        """Our endpoint's QoS as the graph reports it (what the middleware really
        offers or requests: a policy left to the system default reads as its value),
        else the profile it was created with, its system-default liveliness read as
        DDS's default, automatic."""
        from rclpy.qos import LivelinessPolicy

        node = self._node
        mine = (node.get_publishers_info_by_topic(topic) if side == 'publisher'
                else node.get_subscriptions_info_by_topic(topic))
        for info in mine:
            if (info.node_name == node.get_name()
                    and info.node_namespace == node.get_namespace()):
                return info.qos_profile
        qos = copy.copy(end.qos_profile)
        if qos.liveliness == LivelinessPolicy.SYSTEM_DEFAULT:
            qos.liveliness = LivelinessPolicy.AUTOMATIC
        return qos

    def _publish(self, new: list[Incompatibility]) -> None:
        from builtin_interfaces.msg import Time

        from acc_msgs_py.node_util import diagnostic_status

        msg = contract.DIAGNOSTICS.python_type()()
        if self._stamp_ns is None:
            msg.header.stamp = self._node.get_clock().now().to_msg()
        else:
            ns = int(self._stamp_ns())
            msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        msg.status = [diagnostic_status(
            f'{self._node.get_fully_qualified_name()}: endpoints', 1,
            f'{len(new)} incompatible peer(s)',
            {f'{p.own_side}:{p.topic}:{p.peer_node}': p.reason for p in new})]
        self._diag_pub.publish(msg)
