"""``recorder_node``: record every contract topic to a rosbag2 MCAP bag.

Subscribes to each topic as serialized messages (no deserialization on the hot path)
and writes them through :mod:`acc_msgs_py.bag`. The log time of a message is its
header stamp (so sim-time bags are reproducible), the stamp embedded in the members
array's layout, or, for header-less messages, the node's clock. The QoS recorded per
topic is the one its publisher offered (looked up when the topic's first message
arrives; the contract's profile if the graph does not say). The bag's finished chunks
are flushed to disk every ``flush_period_s``; SIGINT/SIGTERM close the bag cleanly, and
nothing already received is lost.
"""

from __future__ import annotations

import functools
from datetime import datetime
from pathlib import Path
from typing import Any, NoReturn

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node

from acc_msgs_py import contract
from acc_msgs_py.bag import BagWriter, stamp_from_cdr
from acc_msgs_py.endpoint_audit import EndpointAudit
from acc_msgs_py.errors import BagError
from acc_msgs_py.node_util import Counter, MatchReporter, run_node

RECORDER_DEPTH = 100
"""Reader queue depth of every recorder subscription."""


def qos_from_endpoint(profile: Any, fallback: contract.QosSpec) -> contract.QosSpec:
    """Translate an rclpy QoSProfile into the contract's ROS-free QosSpec."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    try:
        rel = (contract.Reliability.BEST_EFFORT
               if profile.reliability == ReliabilityPolicy.BEST_EFFORT
               else contract.Reliability.RELIABLE)
        dur = (contract.Durability.TRANSIENT_LOCAL
               if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
               else contract.Durability.VOLATILE)
        depth = int(profile.depth) or fallback.depth
    except (AttributeError, TypeError, ValueError):
        return fallback
    return contract.QosSpec(depth=depth, reliability=rel, durability=dur)


class RecorderNode(Node):
    """Write the contract topics into one bag."""

    def __init__(self, **kwargs: Any) -> None:
        """Open the bag and subscribe to every contract topic."""
        super().__init__('recorder_node', **kwargs)
        default = f'bags/recording-{datetime.now():%Y%m%d-%H%M%S}'
        out = self.declare_parameter('output', default, ParameterDescriptor(
            description='bag directory to create')).value
        flush = float(self.declare_parameter('flush_period_s', 1.0, ParameterDescriptor(
            description='wall time between flushes of finished chunks [s]')).value)
        self.path = Path(out)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = BagWriter(self.path)
        self.rejections = Counter(self.get_logger())
        self.received = 0
        self._closed = False
        for topic in contract.ALL_TOPICS:
            # the contract's reliability and durability, with a deeper reader queue: a
            # recorder busy writing must not drop what has already arrived
            qos = contract.QosSpec(max(topic.qos.depth, RECORDER_DEPTH), topic.qos.reliability,
                                   topic.qos.durability)
            self.create_subscription(topic.python_type(), topic.name,
                                     functools.partial(self.on_message, topic),
                                     qos.to_rclpy(), raw=True)
        self._flush_timer = self.create_timer(flush, self.writer.flush,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._matches = MatchReporter(self)
        self.endpoint_audit = EndpointAudit(self)
        self.get_logger().info(f'recording to {self.path}')

    def _register(self, topic: contract.Topic) -> None:
        qos = topic.qos
        try:
            # under this node's remapping rules (the bag keeps the contract name)
            infos = self.get_publishers_info_by_topic(self.resolve_topic_name(topic.name))
            if infos:
                qos = qos_from_endpoint(infos[0].qos_profile, topic.qos)
        except Exception as exc:  # noqa: BLE001 - graph queries must not stop recording
            self.get_logger().warning(f'no publisher QoS for {topic.name}: {exc}')
        self.writer.add_topic(topic.name, topic.msgtype, qos)

    def _log_time(self, topic: contract.Topic, data: bytes) -> int:
        """The message's own stamp, or the receive time for a message without one or
        with a negative one (a malformed header is recorded as it came, not dropped)."""
        stamp = stamp_from_cdr(topic.msgtype, data)
        if stamp is not None and stamp >= 0:
            return stamp
        if topic is contract.HEADWAY_MEMBERS:
            from rclpy.serialization import deserialize_message

            from acc_msgs_py.convert import members_from_msg
            try:
                members, _ = members_from_msg(deserialize_message(data, topic.python_type()))
                if members.stamp_ns:
                    return members.stamp_ns
            except Exception:  # noqa: BLE001 - fall back to the clock
                pass
        return self.get_clock().now().nanoseconds

    def on_message(self, topic: contract.Topic, data: bytes) -> None:
        """Write one serialized message."""
        if self._closed:
            return
        try:
            if topic.name not in self.writer.counts:
                self._register(topic)
            self.writer.write(topic.name, self._log_time(topic, data), data)
            self.received += 1
        except BagError as exc:
            self.rejections.reject(topic.name, str(exc))
        except Exception as exc:  # noqa: BLE001 - the recorder must outlive any payload
            self.rejections.reject(f'{topic.name}_internal_error', f'{type(exc).__name__}: {exc}')

    def close(self) -> None:
        """Close the bag (idempotent)."""
        if not self._closed:
            self._closed = True
            self.writer.close()
            self.get_logger().info(f'closed {self.path} with {self.received} messages')


def main(args: list[str] | None = None) -> NoReturn:
    """Run the recorder until SIGINT/SIGTERM."""
    run_node(RecorderNode, 'Record every ACC contract topic to a rosbag2 MCAP bag.',
             args)


if __name__ == '__main__':
    main()
