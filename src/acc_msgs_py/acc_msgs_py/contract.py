"""The topic contract: every topic name, message type, QoS profile and frame of the stack.

Nodes import these names and never spell a topic themselves, so one remapping table
(standard ``--ros-args -r old:=new``) is all a vehicle integration needs.

QoS choice, per topic class (offered by this stack's publishers; what its subscribers
request is below):

* Camera images and camera info use ``RELIABLE`` + ``KEEP_LAST(10)`` + ``VOLATILE``.
  A KEEP_LAST writer overwrites samples a slow reader has not acknowledged yet, so the
  depth bounds how far a reader may lag before it loses frames: in lockstep simulation
  the simulator publishes one frame and waits for its estimate, so a recorder would have
  to fall a whole second behind to lose one (a depth of 2 did lose frames in a recorder
  starved by a CPU-bound job). In real time the
  queue never becomes a backlog for perception: its callbacks only buffer images, and
  the pairer keeps just the newest complete pair for inference, skipping (and counting)
  older ones. A reliable publisher also serves best-effort subscribers, so RViz or a
  ``sensor_data`` consumer can listen in.
* State, estimates, commands and diagnostics use ``RELIABLE`` + ``KEEP_LAST(10)``:
  small messages whose loss would be a control fault.
* ``/acc/set_speed`` is ``TRANSIENT_LOCAL`` depth 1 so a late-joining controller still
  receives the driver's last setting (a latched topic).
* ``/clock`` is ``RELIABLE`` + ``KEEP_LAST(10)``: it serves rclpy's best-effort
  time-source subscription and the reliable ones of recorders; depth 1 lost one tick
  of 40 in a recording made while the CPU was busy elsewhere (the writer overwrote a
  sample the recorder had not acknowledged yet).

Subscriptions to sensor inputs (camera images for perception, odometry for the
controller) default to ``BEST_EFFORT`` + ``KEEP_LAST(10)`` + ``VOLATILE``
(:data:`SENSOR_SUB_QOS`, the ``sensor_data`` profile of REP 2003): a best-effort reader
matches both best-effort and reliable writers, so any camera driver or localization
node gets through, where a reliable reader would not match a best-effort driver at all.
The lockstep simulation needs every frame delivered, so ``acc run`` sets the nodes'
``image_qos`` / ``odom_qos`` parameters to ``reliable`` for it: then, and only then, the
no-loss guarantee holds (every frame's images, estimate and command reach their readers;
the system test counts them in the bag). In real time a lost frame is one skipped
estimate, which the controller's filter predicts through.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Any


class Reliability(Enum):
    """Reliability policy, mirrored from rclpy so this module stays importable without ROS."""

    RELIABLE = 'reliable'
    BEST_EFFORT = 'best_effort'


class Durability(Enum):
    """Durability policy."""

    VOLATILE = 'volatile'
    TRANSIENT_LOCAL = 'transient_local'


@dataclass(frozen=True)
class QosSpec:
    """A ROS-free description of a QoS profile (history is always KEEP_LAST)."""

    depth: int
    reliability: Reliability = Reliability.RELIABLE
    durability: Durability = Durability.VOLATILE

    def to_rclpy(self) -> Any:
        """Build the equivalent ``rclpy.qos.QoSProfile``."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=(
                ReliabilityPolicy.RELIABLE
                if self.reliability is Reliability.RELIABLE
                else ReliabilityPolicy.BEST_EFFORT
            ),
            durability=(
                DurabilityPolicy.TRANSIENT_LOCAL
                if self.durability is Durability.TRANSIENT_LOCAL
                else DurabilityPolicy.VOLATILE
            ),
        )

    def to_rosbags(self) -> Any:
        """Build the ``rosbags.interfaces.Qos`` recorded as the topic's offered profile."""
        from rosbags.interfaces import (
            Qos,
            QosDurability,
            QosHistory,
            QosLiveliness,
            QosReliability,
            QosTime,
        )

        infinite = QosTime(sec=9223372036, nsec=854775807)
        return Qos(
            history=QosHistory.KEEP_LAST,
            depth=self.depth,
            reliability=(QosReliability.RELIABLE if self.reliability is Reliability.RELIABLE
                         else QosReliability.BEST_EFFORT),
            durability=(QosDurability.TRANSIENT_LOCAL
                        if self.durability is Durability.TRANSIENT_LOCAL
                        else QosDurability.VOLATILE),
            deadline=infinite, lifespan=infinite, liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=infinite, avoid_ros_namespace_conventions=False)


SENSOR_QOS = QosSpec(depth=10)
SENSOR_SUB_QOS = QosSpec(depth=10, reliability=Reliability.BEST_EFFORT)
"""What perception and the controller request of sensor inputs by default."""
STATE_QOS = QosSpec(depth=10)
SUB_QOS_CHOICES = ('sensor_data', 'reliable')
"""Values of the nodes' ``image_qos`` / ``odom_qos`` parameters."""


def subscription_qos(choice: str, topic_qos: QosSpec) -> QosSpec:
    """The QoS a sensor subscription requests: ``sensor_data`` (best effort, matches any
    publisher) or ``reliable`` (the topic's own profile, for lossless lockstep).

    Raises:
        ValueError: for another choice.
    """
    if choice == 'sensor_data':
        return QosSpec(depth=topic_qos.depth, reliability=Reliability.BEST_EFFORT)
    if choice == 'reliable':
        return topic_qos
    raise ValueError(f'QoS choice must be one of {", ".join(SUB_QOS_CHOICES)}, got {choice!r}')
LATCHED_QOS = QosSpec(depth=1, durability=Durability.TRANSIENT_LOCAL)
CLOCK_QOS = QosSpec(depth=10)


@dataclass(frozen=True)
class Topic:
    """One contract topic: default name, ROS type name, QoS and publishing side."""

    name: str
    msgtype: str
    qos: QosSpec
    source: str
    meaning: str

    def python_type(self) -> Any:
        """Import and return the generated rclpy message class."""
        import importlib

        pkg, _, cls = self.msgtype.split('/')
        return getattr(importlib.import_module(f'{pkg}.msg'), cls)


LEFT_IMAGE = Topic('/camera/left/image_raw', 'sensor_msgs/msg/Image', SENSOR_QOS,
                   'sim or vehicle', 'left RGB image (rgb8, 224x224 by default)')
RIGHT_IMAGE = Topic('/camera/right/image_raw', 'sensor_msgs/msg/Image', SENSOR_QOS,
                    'sim or vehicle', 'right RGB image; shares header.stamp with the left one')
LEFT_INFO = Topic('/camera/left/camera_info', 'sensor_msgs/msg/CameraInfo', SENSOR_QOS,
                  'sim or vehicle', 'left intrinsics')
RIGHT_INFO = Topic('/camera/right/camera_info', 'sensor_msgs/msg/CameraInfo', SENSOR_QOS,
                   'sim or vehicle', "right intrinsics; P[3] = -fx * baseline")
EGO_ODOM = Topic('/vehicle/odom', 'nav_msgs/msg/Odometry', STATE_QOS,
                 'sim or vehicle', 'ego state; twist.twist.linear.x = speed v_k [m/s]')
SET_SPEED = Topic('/acc/set_speed', 'std_msgs/msg/Float64', LATCHED_QOS,
                  'driver/HMI', 'driver-set speed v_s [m/s]')
GT_HEADWAY = Topic('/ground_truth/headway', 'sensor_msgs/msg/Range', STATE_QOS,
                   'sim', 'true bumper-to-bumper gap d_k [m], stamped like the image pair')
GT_LEAD_ODOM = Topic('/ground_truth/lead/odom', 'nav_msgs/msg/Odometry', STATE_QOS,
                     'sim', 'lead vehicle state')
HEADWAY = Topic('/perception/headway', 'geometry_msgs/msg/PoseWithCovarianceStamped',
                STATE_QOS, 'perception',
                'ensemble estimate: position.x = mean p_k [m], covariance[0] = sigma_k^2 [m^2]')
HEADWAY_MEMBERS = Topic('/perception/headway/members', 'std_msgs/msg/Float64MultiArray',
                        STATE_QOS, 'perception', 'per-member (p_i, sigma_i^2), n x 2')
ACCEL_CMD = Topic('/control/accel_cmd', 'geometry_msgs/msg/AccelStamped', STATE_QOS,
                  'controller', 'commanded acceleration a_k [m/s^2] in accel.linear.x, '
                  'at command_rate_hz (the plan held between solves)')
SPEED_CMD = Topic('/control/speed_cmd', 'geometry_msgs/msg/TwistStamped', STATE_QOS,
                  'controller', 'the plan\'s target speed one step ahead, v_k + a_k Dt '
                  '[m/s] in twist.linear.x, with every /control/accel_cmd')
LEAD_STATE = Topic('/acc/lead', 'nav_msgs/msg/Odometry', STATE_QOS, 'controller',
                   'lead-state estimate at each fused estimate: pose.position.x = gap [m], '
                   'twist.linear.x = relative speed (lead minus ego) [m/s], covariances '
                   'in [0] of each; child_frame_id lead | lead_beyond_range | no_lead')
DIAGNOSTICS = Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', STATE_QOS,
                    'every node', 'health: latencies, solve status, rejections, fallback')
CLOCK = Topic('/clock', 'rosgraph_msgs/msg/Clock', CLOCK_QOS, 'sim', 'simulated time')
MATCHES = Topic('/acc/matches', 'diagnostic_msgs/msg/DiagnosticArray',
                QosSpec(depth=1, durability=Durability.TRANSIENT_LOCAL), 'every node',
                'start-up handshake, not recorded: one status per node (named after it) '
                'with readers:<topic> and writers:<topic> = how many endpoints its '
                'publishers and subscriptions have matched')
MATCH_READERS = 'readers:'
MATCH_WRITERS = 'writers:'

# Names of the nodes' diagnostic statuses on DIAGNOSTICS (report tools read them back).
DIAG_SIM = 'acc/sim'
DIAG_PERCEPTION = 'acc/perception'
DIAG_CONTROLLER = 'acc/controller'
DIAG_REPLAY = 'acc/replay'

CONTROL_PERIOD_S = 0.5
"""Time between two MPC solves [s] (the paper's 2 Hz): the controller's default period
and the simulator's lockstep tick; the in-process loop refuses two different values, and
over DDS a mismatch shows as missed command deadlines, which end a strict lockstep run."""

# Values of controller_node's ``profile`` parameter (and of a scenario's
# controller.profile): what each one means is acc_controller.profiles' business.
CONTROLLER_PROFILES: tuple[str, ...] = ('paper', 'safe', 'idm')
DEFAULT_CONTROLLER_PROFILE = 'safe'

ALL_TOPICS: tuple[Topic, ...] = (
    LEFT_IMAGE, RIGHT_IMAGE, LEFT_INFO, RIGHT_INFO, EGO_ODOM, SET_SPEED, GT_HEADWAY,
    GT_LEAD_ODOM, HEADWAY, HEADWAY_MEMBERS, ACCEL_CMD, SPEED_CMD, LEAD_STATE, DIAGNOSTICS,
    CLOCK,
)
TOPICS_BY_NAME: dict[str, Topic] = {t.name: t for t in ALL_TOPICS}

# Message types whose CDR payload starts with a builtin_interfaces/Time stamp.
STAMP_FIRST_TYPES = frozenset({
    'sensor_msgs/msg/Image', 'sensor_msgs/msg/CameraInfo', 'sensor_msgs/msg/Range',
    'nav_msgs/msg/Odometry', 'geometry_msgs/msg/PoseWithCovarianceStamped',
    'geometry_msgs/msg/AccelStamped', 'geometry_msgs/msg/TwistStamped',
    'diagnostic_msgs/msg/DiagnosticArray',
    'rosgraph_msgs/msg/Clock',
})

# Topics a replay publishes from a bag (everything the vehicle or sim produced).
REPLAY_TOPICS: tuple[Topic, ...] = (
    LEFT_IMAGE, RIGHT_IMAGE, LEFT_INFO, RIGHT_INFO, EGO_ODOM, SET_SPEED, GT_HEADWAY,
    GT_LEAD_ODOM,
)


@dataclass(frozen=True)
class NodeEndpoints:
    """The contract topics one of the stack's nodes publishes and subscribes to."""

    publishes: tuple[Topic, ...]
    subscribes: tuple[Topic, ...]


# Who talks on what, by node name. The nodes create exactly these endpoints (checked by
# tests/acc_msgs_py/test_node_endpoints.py), and a node that must not start before its
# peers are wired (the simulator, the replayer) waits until the graph shows every
# endpoint of each peer it names, not just the peer's name: a node is in the graph from
# its first line, while perception creates its topics only after loading and preparing
# its model. Peers matching each other is invisible to a third node, so every node also
# reports on MATCHES (outside ALL_TOPICS: a handshake, not data) how many endpoints each
# of its contract publishers and subscriptions has matched; the gate waits for those
# reports too (acc_sim.peers).
NODE_ENDPOINTS: dict[str, NodeEndpoints] = {
    'sim_node': NodeEndpoints(
        publishes=(CLOCK, LEFT_IMAGE, RIGHT_IMAGE, LEFT_INFO, RIGHT_INFO, EGO_ODOM,
                   GT_LEAD_ODOM, GT_HEADWAY, SET_SPEED, DIAGNOSTICS),
        subscribes=(HEADWAY, ACCEL_CMD)),
    'replay_node': NodeEndpoints(publishes=(*REPLAY_TOPICS, CLOCK, DIAGNOSTICS),
                                 subscribes=(HEADWAY,)),
    'perception_node': NodeEndpoints(publishes=(HEADWAY, HEADWAY_MEMBERS, DIAGNOSTICS),
                                     subscribes=(LEFT_IMAGE, RIGHT_IMAGE)),
    'controller_node': NodeEndpoints(publishes=(ACCEL_CMD, SPEED_CMD, LEAD_STATE, DIAGNOSTICS),
                                     subscribes=(HEADWAY, EGO_ODOM, SET_SPEED)),
    'recorder_node': NodeEndpoints(publishes=(), subscribes=ALL_TOPICS),
}

# Frames.
FRAME_MAP = 'map'
FRAME_EGO = 'base_link'
FRAME_EGO_FRONT_BUMPER = 'ego_front_bumper'
FRAME_LEFT_CAMERA = 'camera_left_optical'
FRAME_RIGHT_CAMERA = 'camera_right_optical'
FRAME_LEAD = 'lead_base_link'
LEAD_IN_RANGE = 'lead'
"""``child_frame_id`` of ``/acc/lead`` when the newest estimate puts the lead inside the
perception's range (acc_msgs_py.lead_status)."""
LEAD_BEYOND_RANGE = 'lead_beyond_range'
"""``child_frame_id`` of ``/acc/lead`` when the newest estimate says only "farther than
the range": the gap is then the tracked lead's (truncated at the range) or, without a
track, the range itself as a lower bound, with the relative speed unknown (0 with the
filter's prior variance)."""
LEAD_NONE = 'no_lead'
"""``child_frame_id`` of ``/acc/lead`` when the newest estimate reads as no lead (same
state semantics as :data:`LEAD_BEYOND_RANGE`)."""
LEAD_FRAMES = {'in_range': LEAD_IN_RANGE, 'beyond_range': LEAD_BEYOND_RANGE,
               'no_lead': LEAD_NONE}
"""``child_frame_id`` of ``/acc/lead`` by lead status (acc_msgs_py.lead_status values)."""

# Layout labels of the members array.
MEMBERS_DIM_LABELS = ('member', 'mean_var')
