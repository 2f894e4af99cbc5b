"""Pure converters between contract messages and typed values.

The functions accept any object with the message's fields (generated rclpy classes,
rosbags' dataclasses, test doubles), so the same code serves nodes, replay and bags.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from acc_msgs_py import contract
from acc_msgs_py.errors import EstimateError, ImageConversionError
from acc_msgs_py.validate import accel_problem, gaussian_problem

RgbImage = npt.NDArray[np.uint8]

# encoding -> (channels, where R, G, B sit in the pixel). The conversions copy one colour
# plane at a time: a permutation by fancy indexing of a message's strided buffer cost
# about 20x as much (0.4 ms of a 224 x 224 image)
_ENCODINGS: dict[str, tuple[int, tuple[int, int, int]]] = {
    'rgb8': (3, (0, 1, 2)),
    'bgr8': (3, (2, 1, 0)),
    'rgba8': (4, (0, 1, 2)),
    'bgra8': (4, (2, 1, 0)),
    'mono8': (1, (0, 0, 0)),
}
SUPPORTED_ENCODINGS: tuple[str, ...] = tuple(_ENCODINGS)


class HeadwayEstimate(NamedTuple):
    """The ensemble's Gaussian estimate of the headway d_k ~ N(mean_m, var_m2)."""

    stamp_ns: int
    mean_m: float
    var_m2: float


class MemberEstimates(NamedTuple):
    """Per-member Gaussian estimates (p_i, sigma_i^2), in metres and square metres."""

    stamp_ns: int
    means_m: tuple[float, ...]
    vars_m2: tuple[float, ...]


class AccelCommand(NamedTuple):
    """A commanded ego acceleration a_k [m/s^2] at a stamp."""

    stamp_ns: int
    accel_mps2: float


def stamp_to_ns(stamp: Any) -> int:
    """Convert a ``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_sec_nsec(stamp_ns: int) -> tuple[int, int]:
    """Split nanoseconds into (sec, nanosec) for a ``builtin_interfaces/Time``."""
    if stamp_ns < 0:
        raise EstimateError(f'negative stamp {stamp_ns} ns')
    return stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000


def set_stamp(header: Any, stamp_ns: int) -> None:
    """Write ``stamp_ns`` into ``header.stamp`` in place."""
    header.stamp.sec, header.stamp.nanosec = ns_to_sec_nsec(stamp_ns)


def image_to_rgb(msg: Any) -> RgbImage:
    """Convert a ``sensor_msgs/Image`` to an (H, W, 3) uint8 RGB array.

    Honours ``step`` (row padding); for the 8-bit encodings the byte order flag does not
    change the layout.

    Raises:
        ImageConversionError: on an unknown encoding, a zero-sized image, a step shorter
            than a row, or a buffer shorter than ``step * height``.
    """
    encoding = str(msg.encoding)
    if encoding not in _ENCODINGS:
        raise ImageConversionError(
            f'unknown encoding {encoding!r}; supported: {", ".join(SUPPORTED_ENCODINGS)}')
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ImageConversionError(f'zero-sized image {width}x{height}')
    channels, order = _ENCODINGS[encoding]
    row_bytes = width * channels
    if step < row_bytes:
        raise ImageConversionError(
            f'step {step} shorter than a row of {width} px x {channels} B = {row_bytes} B')
    data = msg.data
    buf = np.frombuffer(bytes(data) if not isinstance(data, (bytes, np.ndarray)) else data,
                        dtype=np.uint8)
    need = step * (height - 1) + row_bytes
    if buf.size < need:
        raise ImageConversionError(
            f'truncated buffer: {buf.size} B for {width}x{height} {encoding} (needs {need} B)')
    rows = np.lib.stride_tricks.as_strided(
        buf, shape=(height, row_bytes), strides=(step, 1), writeable=False)
    pixels = rows.reshape(height, width, channels)
    if channels == 3 and order == (0, 1, 2):
        return pixels.copy()
    out = np.empty((height, width, 3), np.uint8)
    for colour, src in enumerate(order):      # one plane at a time (see _ENCODINGS)
        out[:, :, colour] = pixels[:, :, src]
    return out


def rgb_to_image(rgb: RgbImage, *, stamp_ns: int, frame_id: str, encoding: str = 'rgb8',
                 row_padding: int = 0, msg_type: Any = None) -> Any:
    """Build a ``sensor_msgs/Image`` from an (H, W, 3) uint8 RGB array.

    Args:
        rgb: the image.
        stamp_ns: header stamp.
        frame_id: header frame.
        encoding: one of :data:`SUPPORTED_ENCODINGS`.
        row_padding: extra bytes at the end of every row (to exercise ``step``).
        msg_type: message class; default the rclpy ``sensor_msgs.msg.Image``.

    Raises:
        ImageConversionError: on a wrong array shape/dtype or unknown encoding.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or rgb.size == 0:
        raise ImageConversionError(f'expected non-empty (H, W, 3) uint8, got {rgb.shape} '
                                   f'{rgb.dtype}')
    if encoding not in _ENCODINGS:
        raise ImageConversionError(f'unknown encoding {encoding!r}')
    channels, order = _ENCODINGS[encoding]
    height, width = rgb.shape[:2]
    pix: npt.NDArray[np.uint8]
    if channels == 1:
        gray = np.round(rgb.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32))
        pix = gray.astype(np.uint8)[:, :, None]
    elif channels == 3 and order == (0, 1, 2):
        pix = rgb
    else:
        pix = np.empty((height, width, channels), np.uint8)
        for colour, dst in enumerate(order):
            pix[:, :, dst] = rgb[:, :, colour]
        if channels == 4:
            pix[:, :, 3] = 255
    rows = pix.reshape(height, width * channels)
    if row_padding:
        rows = np.concatenate([rows, np.zeros((height, row_padding), np.uint8)], axis=1)
    if msg_type is None:
        from sensor_msgs.msg import Image
        msg_type = Image
    msg = msg_type()
    set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = frame_id
    msg.height, msg.width = height, width
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = width * channels + row_padding
    msg.data = np.ascontiguousarray(rows).tobytes()
    return msg


def _check_gaussian(mean: float, var: float, what: str) -> None:
    problem = gaussian_problem(mean, var)
    if problem is not None:
        raise EstimateError(f'{what}: {problem}')


def headway_to_msg(est: HeadwayEstimate, *, msg_type: Any = None) -> Any:
    """Build the ``/perception/headway`` message.

    Raises:
        EstimateError: on a non-finite mean or a non-finite or negative variance.
    """
    _check_gaussian(est.mean_m, est.var_m2, 'headway estimate')
    if msg_type is None:
        from geometry_msgs.msg import PoseWithCovarianceStamped
        msg_type = PoseWithCovarianceStamped
    msg = msg_type()
    set_stamp(msg.header, est.stamp_ns)
    msg.header.frame_id = contract.FRAME_EGO_FRONT_BUMPER
    msg.pose.pose.position.x = float(est.mean_m)
    msg.pose.pose.orientation.w = 1.0
    cov = [0.0] * 36
    cov[0] = float(est.var_m2)
    # Unobserved axes get a huge variance so generic consumers do not trust them.
    for i in (7, 14, 21, 28, 35):
        cov[i] = 1e9
    msg.pose.covariance = cov
    return msg


def headway_from_msg(msg: Any) -> HeadwayEstimate:
    """Read a ``/perception/headway`` message.

    Raises:
        EstimateError: on a non-finite mean or a non-finite or negative variance.
    """
    est = HeadwayEstimate(stamp_to_ns(msg.header.stamp), float(msg.pose.pose.position.x),
                          float(msg.pose.covariance[0]))
    _check_gaussian(est.mean_m, est.var_m2, 'headway message')
    return est


def members_to_msg(members: MemberEstimates, *, names: Sequence[str] = (),
                   msg_type: Any = None, dim_type: Any = None) -> Any:
    """Build the ``/perception/headway/members`` n x 2 array (row i = p_i, sigma_i^2).

    The first dimension's label lists the member names when given
    (``member:resnet50,googlenet,...``). A ``Float64MultiArray`` has no header, so the
    image pair's stamp travels in the second dimension's label as ``mean_var@<stamp_ns>``.

    Raises:
        EstimateError: on mismatched lengths or bad values.
    """
    if len(members.means_m) != len(members.vars_m2) or not members.means_m:
        raise EstimateError('members: means and variances must be non-empty and equal length')
    for i, (m, v) in enumerate(zip(members.means_m, members.vars_m2, strict=True)):
        _check_gaussian(m, v, f'member {i}')
    if msg_type is None:
        from std_msgs.msg import Float64MultiArray
        msg_type = Float64MultiArray
    if dim_type is None:
        from std_msgs.msg import MultiArrayDimension
        dim_type = MultiArrayDimension
    n = len(members.means_m)
    msg = msg_type()
    label0 = contract.MEMBERS_DIM_LABELS[0] + (':' + ','.join(names) if names else '')
    label1 = f'{contract.MEMBERS_DIM_LABELS[1]}@{members.stamp_ns}'
    msg.layout.dim = [dim_type(label=label0, size=n, stride=2 * n),
                      dim_type(label=label1, size=2, stride=2)]
    msg.layout.data_offset = 0
    flat: list[float] = []
    for m, v in zip(members.means_m, members.vars_m2, strict=True):
        flat.extend((float(m), float(v)))
    msg.data = flat
    return msg


def members_from_msg(msg: Any) -> tuple[MemberEstimates, tuple[str, ...]]:
    """Read a members array back into values and member names.

    Raises:
        EstimateError: on a malformed layout or bad values.
    """
    dims = list(msg.layout.dim)
    if len(dims) != 2 or int(dims[1].size) != 2:
        raise EstimateError('members: layout must be n x 2')
    n = int(dims[0].size)
    data = [float(x) for x in msg.data]
    if len(data) != 2 * n:
        raise EstimateError(f'members: {len(data)} values for {n} rows')
    label0, label1 = str(dims[0].label), str(dims[1].label)
    names = tuple(label0.split(':', 1)[1].split(',')) if ':' in label0 else ()
    stamp_ns = int(label1.split('@', 1)[1]) if '@' in label1 else 0
    means, variances = tuple(data[0::2]), tuple(data[1::2])
    for i, (m, v) in enumerate(zip(means, variances, strict=True)):
        _check_gaussian(m, v, f'member {i}')
    return MemberEstimates(stamp_ns, means, variances), names


def accel_to_msg(cmd: AccelCommand, *, msg_type: Any = None) -> Any:
    """Build the ``/control/accel_cmd`` message.

    Raises:
        EstimateError: on a non-finite acceleration or one beyond +-20 m/s^2
            (:func:`~acc_msgs_py.validate.accel_problem`).
    """
    problem = accel_problem(cmd.accel_mps2)
    if problem is not None:
        raise EstimateError(problem)
    if msg_type is None:
        from geometry_msgs.msg import AccelStamped
        msg_type = AccelStamped
    msg = msg_type()
    set_stamp(msg.header, cmd.stamp_ns)
    msg.header.frame_id = contract.FRAME_EGO
    msg.accel.linear.x = float(cmd.accel_mps2)
    return msg


def accel_from_msg(msg: Any) -> AccelCommand:
    """Read an ``/control/accel_cmd`` message.

    Raises:
        EstimateError: on a non-finite acceleration or one beyond +-20 m/s^2.
    """
    a = float(msg.accel.linear.x)
    problem = accel_problem(a)
    if problem is not None:
        raise EstimateError(problem)
    return AccelCommand(stamp_to_ns(msg.header.stamp), a)


class LeadEstimate(NamedTuple):
    """The controller's lead state: gap and relative speed (lead minus ego) with their
    variances, and what the newest estimate read as (``status``: in_range,
    beyond_range or no_lead, the keys of contract.LEAD_FRAMES)."""

    stamp_ns: int
    gap_m: float
    gap_var_m2: float
    rel_speed_mps: float
    rel_speed_var_m2s2: float
    status: str = 'in_range'

    @property
    def in_range(self) -> bool:
        """Whether the newest estimate put the lead inside the perception's range."""
        return self.status == 'in_range'


def _check_lead(lead: LeadEstimate) -> None:
    """Raise EstimateError unless every value is finite, both variances are >= 0 and
    the status is known."""
    if lead.status not in contract.LEAD_FRAMES:
        raise EstimateError(f'lead status {lead.status!r} is not one of '
                            f'{", ".join(contract.LEAD_FRAMES)}')
    vals = (lead.gap_m, lead.gap_var_m2, lead.rel_speed_mps, lead.rel_speed_var_m2s2)
    if not all(math.isfinite(v) for v in vals) or min(lead.gap_var_m2,
                                                        lead.rel_speed_var_m2s2) < 0:
        raise EstimateError(f'lead state {lead} is not finite or has a negative variance')


def lead_to_msg(lead: LeadEstimate, *, msg_type: Any = None) -> Any:
    """Build the ``/acc/lead`` message (``nav_msgs/Odometry`` in ``ego_front_bumper``:
    position.x = gap, twist.linear.x = relative speed, their variances in [0] of the
    pose and twist covariances; child_frame_id says in range, beyond it or no lead).

    Raises:
        EstimateError: on a non-finite value or a negative variance.
    """
    _check_lead(lead)
    if msg_type is None:
        from nav_msgs.msg import Odometry
        msg_type = Odometry
    msg = msg_type()
    set_stamp(msg.header, lead.stamp_ns)
    msg.header.frame_id = contract.FRAME_EGO_FRONT_BUMPER
    msg.child_frame_id = contract.LEAD_FRAMES[lead.status]
    msg.pose.pose.position.x = float(lead.gap_m)
    msg.pose.pose.orientation.w = 1.0
    msg.pose.covariance[0] = float(lead.gap_var_m2)
    msg.twist.twist.linear.x = float(lead.rel_speed_mps)
    msg.twist.covariance[0] = float(lead.rel_speed_var_m2s2)
    return msg


def lead_from_msg(msg: Any) -> LeadEstimate:
    """Read an ``/acc/lead`` message.

    Raises:
        EstimateError: on a non-finite value, a negative variance or an unknown
            child_frame_id.
    """
    status = {frame: key for key, frame in contract.LEAD_FRAMES.items()}.get(
        msg.child_frame_id, str(msg.child_frame_id))
    lead = LeadEstimate(stamp_to_ns(msg.header.stamp), float(msg.pose.pose.position.x),
                        float(msg.pose.covariance[0]), float(msg.twist.twist.linear.x),
                        float(msg.twist.covariance[0]), status)
    _check_lead(lead)
    return lead


def speed_cmd_to_msg(stamp_ns: int, speed_mps: float, *, msg_type: Any = None) -> Any:
    """Build the ``/control/speed_cmd`` message (``twist.linear.x`` = target speed).

    Raises:
        EstimateError: on a non-finite or negative speed.
    """
    if not math.isfinite(speed_mps) or speed_mps < 0:
        raise EstimateError(f'target speed {speed_mps} must be finite and >= 0')
    if msg_type is None:
        from geometry_msgs.msg import TwistStamped
        msg_type = TwistStamped
    msg = msg_type()
    set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = contract.FRAME_EGO
    msg.twist.linear.x = float(speed_mps)
    return msg
