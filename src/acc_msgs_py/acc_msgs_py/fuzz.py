"""Seeded bad messages for every input of the contract: what the property tests feed each
node and ``acc stress`` sends in its bad-input state.

Each generator returns a message that a careless driver, a broken stack or an attacker
could publish: NaN, infinite, huge and negative values, wrong encodings, sizes and
steps, truncated buffers, and stamps in the future, in the past, at zero or duplicated.
The case's ``kind`` says which, for a failing test's message.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from acc_msgs_py import contract, convert

HOUR_NS = 3_600_000_000_000

BAD_FLOATS = (math.nan, math.inf, -math.inf, 1e300, -1e300, 1e12, -1e12, -5.0, -1e-9, 0.0,
              1e6, 5e-324)
"""Values no physical quantity of the contract should be fed blindly."""


class Case(NamedTuple):
    """One bad input: which kind (for a failing test's message) and the message(s)."""

    kind: str
    messages: tuple[Any, ...]     # the image case: (left, right)


def bad_stamp(rng: np.random.Generator, now_ns: int) -> tuple[str, int]:
    """A stamp an hour ahead or behind, at zero, at the far end of the time range, or
    a few ns before ``now_ns`` (non-monotonic)."""
    choice = int(rng.integers(5))
    return [('future_stamp', now_ns + HOUR_NS), ('old_stamp', max(0, now_ns - HOUR_NS)),
            ('zero_stamp', 0), ('huge_stamp', 2**62),
            ('backwards_stamp', max(0, now_ns - int(rng.integers(1, 1000))))][choice]


def bad_image_pair(rng: np.random.Generator, rgb: np.ndarray, stamp_ns: int,
                   newest_ns: int) -> Case:
    """A stereo pair with one defect: a truncated or oversized buffer, a step shorter
    than a row or not a multiple of the pixel size, an unknown or mismatched encoding,
    zero or absurd sizes, left and right of different sizes, one side missing its
    partner, or stamps duplicated / behind ``newest_ns`` (the last pair sent)."""
    left = convert.rgb_to_image(rgb, stamp_ns=stamp_ns, frame_id=contract.FRAME_LEFT_CAMERA)
    right = convert.rgb_to_image(rgb, stamp_ns=stamp_ns, frame_id=contract.FRAME_RIGHT_CAMERA)
    target = left if rng.random() < 0.5 else right
    kinds = ('truncated', 'oversized', 'short_step', 'odd_step', 'encoding', 'mono_as_rgb',
             'zero_size', 'huge_size', 'mismatched_sizes', 'unpaired', 'duplicate_stamp',
             'backwards_stamp', 'empty', 'random_bytes')
    kind = kinds[int(rng.integers(len(kinds)))]
    h, w = rgb.shape[:2]
    if kind == 'truncated':
        target.data = bytes(target.data)[:int(rng.integers(0, len(target.data)))]
    elif kind == 'oversized':
        target.data = bytes(target.data) + bytes(int(rng.integers(1, 4096)))
    elif kind == 'short_step':
        target.step = int(rng.integers(0, 3 * w))
    elif kind == 'odd_step':
        target.step = 3 * w + int(rng.integers(1, 3))
    elif kind == 'encoding':
        target.encoding = str(rng.choice(['yuv422', '16UC1', 'bayer_rggb8', '', 'RGB8',
                                          'rgb8\x00', 'x' * 300]))
    elif kind == 'mono_as_rgb':
        target.encoding = 'mono8'
    elif kind == 'zero_size':
        target.height, target.width, target.step = 0, 0, 0
    elif kind == 'huge_size':
        target.height, target.width = 2**31 - 1, 2**31 - 1
        target.step = (3 * target.width) % 2**32
    elif kind == 'mismatched_sizes':
        small = rgb[: max(1, h // 2), : max(1, w // 2)]
        right = convert.rgb_to_image(np.ascontiguousarray(small), stamp_ns=stamp_ns,
                                     frame_id=contract.FRAME_RIGHT_CAMERA)
        return Case(kind, (left, right))
    elif kind == 'unpaired':
        return Case(kind, (left, None) if rng.random() < 0.5 else (None, right))
    elif kind in ('duplicate_stamp', 'backwards_stamp'):
        stamp = newest_ns if kind == 'duplicate_stamp' else max(0, newest_ns - 1000)
        convert.set_stamp(left.header, stamp)
        convert.set_stamp(right.header, stamp)
    elif kind == 'empty':
        target.data = b''
    else:
        target.data = rng.integers(0, 256, int(rng.integers(0, 5000)), dtype=np.uint8).tobytes()
        target.height, target.width = int(rng.integers(0, 5000)), int(rng.integers(0, 5000))
        target.step = int(rng.integers(0, 2**32))
    return Case(kind, (left, right))


def bad_headway(rng: np.random.Generator, now_ns: int) -> Case:
    """A ``/perception/headway`` message with a bad mean, variance or stamp."""
    msg = convert.headway_to_msg(convert.HeadwayEstimate(now_ns, 30.0, 1.0))
    which = int(rng.integers(3))
    value = float(rng.choice(BAD_FLOATS))
    if which == 0:
        msg.pose.pose.position.x = value
        return Case(f'mean={value!r}', (msg,))
    if which == 1:
        msg.pose.covariance[0] = value
        return Case(f'variance={value!r}', (msg,))
    kind, stamp = bad_stamp(rng, now_ns)
    convert.set_stamp(msg.header, stamp)
    return Case(kind, (msg,))


def bad_odometry(rng: np.random.Generator, now_ns: int) -> Case:
    """An ego ``nav_msgs/Odometry`` with a bad speed or stamp."""
    from nav_msgs.msg import Odometry

    msg = Odometry()
    convert.set_stamp(msg.header, now_ns)
    msg.header.frame_id = contract.FRAME_MAP
    msg.twist.twist.linear.x = 20.0
    if rng.random() < 0.6:
        value = float(rng.choice(BAD_FLOATS))
        msg.twist.twist.linear.x = value
        return Case(f'speed={value!r}', (msg,))
    kind, stamp = bad_stamp(rng, now_ns)
    convert.set_stamp(msg.header, stamp)
    return Case(kind, (msg,))


def bad_set_speed(rng: np.random.Generator) -> Case:
    """A ``/acc/set_speed`` outside any sensible range."""
    from std_msgs.msg import Float64

    value = float(rng.choice(BAD_FLOATS + (100.0, 1e9)))
    return Case(f'set_speed={value!r}', (Float64(data=value),))


def bad_command(rng: np.random.Generator, now_ns: int) -> Case:
    """A ``/control/accel_cmd`` with a bad acceleration or stamp."""
    from geometry_msgs.msg import AccelStamped

    msg = AccelStamped()
    convert.set_stamp(msg.header, now_ns)
    msg.header.frame_id = contract.FRAME_EGO
    if rng.random() < 0.6:
        value = float(rng.choice(BAD_FLOATS))
        msg.accel.linear.x = value
        return Case(f'accel={value!r}', (msg,))
    kind, stamp = bad_stamp(rng, now_ns)
    convert.set_stamp(msg.header, stamp)
    msg.accel.linear.x = 0.5
    return Case(kind, (msg,))
