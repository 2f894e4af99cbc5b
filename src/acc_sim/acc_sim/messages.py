"""Contract messages the simulator publishes, built from a :class:`~acc_sim.simcore.Frame`.

The sim node publishes them over DDS and the in-process engine writes the very same
messages into its bag, so both modes produce the same recording.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from acc_msgs_py import contract, convert
from acc_msgs_py.node_util import diagnostic_status
from acc_sim.camera import Side, StereoRig
from acc_sim.plant import VehicleState
from acc_sim.simcore import Frame, SimCore


def camera_info(rig: StereoRig, side: Side, stamp_ns: int) -> Any:
    """``sensor_msgs/CameraInfo`` of one camera (plumb-bob model, no distortion)."""
    from sensor_msgs.msg import CameraInfo

    msg = CameraInfo()
    convert.set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = contract.FRAME_LEFT_CAMERA if side is Side.LEFT \
        else contract.FRAME_RIGHT_CAMERA
    msg.height, msg.width = rig.height_px, rig.width_px
    msg.distortion_model = 'plumb_bob'
    msg.d = [0.0] * 5
    # ROS intrinsics put integer coordinates at pixel centres: c_ros = c - 0.5
    cx, cy = rig.cx - 0.5, rig.cy - 0.5
    msg.k = [rig.fx, 0.0, cx, 0.0, rig.fy, cy, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    p = rig.projection_matrix(side)
    p[2], p[6] = cx, cy
    msg.p = p
    return msg


def odometry(state: VehicleState, stamp_ns: int, child_frame: str) -> Any:
    """``nav_msgs/Odometry`` of a vehicle moving along the map's x axis."""
    from nav_msgs.msg import Odometry

    msg = Odometry()
    convert.set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = contract.FRAME_MAP
    msg.child_frame_id = child_frame
    msg.pose.pose.position.x = float(state.position_m)
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.x = float(state.speed_mps)
    return msg


def headway_range(headway_m: float, stamp_ns: int) -> Any:
    """``sensor_msgs/Range`` carrying the true bumper-to-bumper gap."""
    from sensor_msgs.msg import Range

    msg = Range()
    convert.set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = contract.FRAME_EGO_FRONT_BUMPER
    msg.radiation_type = Range.INFRARED
    msg.field_of_view = 0.0
    msg.min_range, msg.max_range = 0.0, 1000.0
    msg.range = float(headway_m)
    return msg


def clock(stamp_ns: int) -> Any:
    """``rosgraph_msgs/Clock``."""
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = convert.ns_to_sec_nsec(stamp_ns)
    return msg


def set_speed(speed_mps: float) -> Any:
    """``std_msgs/Float64`` for ``/acc/set_speed``."""
    from std_msgs.msg import Float64

    return Float64(data=float(speed_mps))


def frame_messages(frame: Frame, rig: StereoRig, *, images: bool = True
                   ) -> Iterator[tuple[contract.Topic, Any]]:
    """Every message the simulator sends for a frame, in publishing order: the images
    first, since perception's estimate is what a lockstep frame waits for, then odometry,
    the truth and the camera infos. Each message is built only when the one before has
    been taken, so a node that publishes as it iterates sends the images before it has
    spent anything on the other five (about as long again as converting both images)."""
    s = frame.stamp_ns
    if images:
        yield contract.LEFT_IMAGE, convert.rgb_to_image(
            frame.left, stamp_ns=s, frame_id=contract.FRAME_LEFT_CAMERA)
        yield contract.RIGHT_IMAGE, convert.rgb_to_image(
            frame.right, stamp_ns=s, frame_id=contract.FRAME_RIGHT_CAMERA)
    yield contract.EGO_ODOM, odometry(frame.ego, s, contract.FRAME_EGO)
    yield contract.GT_LEAD_ODOM, odometry(frame.lead, s, contract.FRAME_LEAD)
    yield contract.GT_HEADWAY, headway_range(frame.headway_m, s)
    yield contract.LEFT_INFO, camera_info(rig, Side.LEFT, s)
    yield contract.RIGHT_INFO, camera_info(rig, Side.RIGHT, s)


def sim_diagnostics(core: SimCore, stamp_ns: int, message: str, *, missed_estimates: int,
                    missed_commands: int, rejected: int, level: int = 0,
                    command_timeouts: int = 0) -> Any:
    """The simulator's DiagnosticArray (progress, deadlines and the outcome)."""
    c = core.collision
    msg = contract.DIAGNOSTICS.python_type()()
    convert.set_stamp(msg.header, stamp_ns)
    msg.status = [diagnostic_status(contract.DIAG_SIM, level, message, {
        'sim_time_s': core.stamp_ns / 1e9, 'frames': core.frame_index,
        'missed_estimate_deadlines': missed_estimates,
        'missed_command_deadlines': missed_commands, 'collision': c is not None,
        'collision_time_s': c.time_s if c else float('nan'), 'rejected_inputs': rejected,
        'command_timeouts': command_timeouts,
        'scenario': core.scenario.name})]
    return msg
