"""Converters between contract messages and typed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import AccelStamped, PoseWithCovarianceStamped
from sensor_msgs.msg import Image

from acc_msgs_py import convert
from acc_msgs_py.errors import EstimateError, ImageConversionError


def _rgb(h: int = 5, w: int = 7) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize('encoding', [e for e in convert.SUPPORTED_ENCODINGS if e != 'mono8'])
@pytest.mark.parametrize('padding', [0, 3])
def test_colour_round_trip(encoding: str, padding: int) -> None:
    """Every colour encoding round-trips exactly, with and without row padding."""
    rgb = _rgb()
    msg = convert.rgb_to_image(rgb, stamp_ns=5, frame_id='f', encoding=encoding,
                               row_padding=padding)
    assert msg.step == 7 * (4 if 'a' in encoding else 3) + padding
    np.testing.assert_array_equal(convert.image_to_rgb(msg), rgb)


@pytest.mark.parametrize('padding', [0, 2])
def test_mono_round_trip(padding: int) -> None:
    """mono8 decodes to three equal channels equal to the stored luminance."""
    grey = np.repeat(np.arange(35, dtype=np.uint8).reshape(5, 7, 1), 3, axis=2)
    msg = convert.rgb_to_image(grey, stamp_ns=0, frame_id='f', encoding='mono8',
                               row_padding=padding)
    np.testing.assert_array_equal(convert.image_to_rgb(msg), grey)


def test_channel_order_is_honoured() -> None:
    """A bgr8 buffer is reordered into RGB (not just copied)."""
    msg = Image(height=1, width=1, encoding='bgr8', step=3, data=bytes([10, 20, 30]))
    assert convert.image_to_rgb(msg).tolist() == [[[30, 20, 10]]]


def test_big_endian_flag_does_not_change_8bit_layout() -> None:
    """For 8-bit encodings is_bigendian changes nothing."""
    msg = Image(height=1, width=2, encoding='rgb8', step=6, is_bigendian=1,
                data=bytes(range(6)))
    assert convert.image_to_rgb(msg).reshape(-1).tolist() == list(range(6))


@pytest.mark.parametrize(('kwargs', 'reason'), [
    ({'encoding': 'yuv422'}, 'unknown encoding'),
    ({'height': 0}, 'zero-sized'),
    ({'width': 0}, 'zero-sized'),
    ({'step': 5}, 'step'),
    ({'data': bytes(10)}, 'truncated'),
])
def test_malformed_images_raise_named_error(kwargs: dict[str, object], reason: str) -> None:
    """Each malformed image raises ImageConversionError naming the reason."""
    fields: dict[str, object] = {'height': 2, 'width': 2, 'encoding': 'rgb8', 'step': 6,
                                 'data': bytes(12)}
    fields.update(kwargs)
    msg = Image(**fields)
    with pytest.raises(ImageConversionError, match=reason):
        convert.image_to_rgb(msg)


def test_headway_round_trip() -> None:
    """The estimate keeps stamp, mean and variance through its message."""
    est = convert.HeadwayEstimate(1_500_000_123, 12.5, 0.75)
    msg = convert.headway_to_msg(est)
    assert isinstance(msg, PoseWithCovarianceStamped)
    assert msg.header.frame_id == 'ego_front_bumper'
    assert convert.headway_from_msg(msg) == est


@pytest.mark.parametrize(('mean', 'var'), [(math.nan, 1.0), (1.0, math.nan),
                                           (1.0, math.inf), (1.0, -0.1), (math.inf, 1.0)])
def test_bad_estimates_rejected(mean: float, var: float) -> None:
    """NaN, infinite or negative variances raise EstimateError both ways."""
    with pytest.raises(EstimateError):
        convert.headway_to_msg(convert.HeadwayEstimate(0, mean, var))
    msg = convert.headway_to_msg(convert.HeadwayEstimate(0, 1.0, 1.0))
    msg.pose.pose.position.x = mean
    msg.pose.covariance[0] = var
    with pytest.raises(EstimateError):
        convert.headway_from_msg(msg)


def test_members_round_trip_with_labels() -> None:
    """Member arrays keep values, names and stamp in an n x 2 layout."""
    members = convert.MemberEstimates(42, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3))
    msg = convert.members_to_msg(members, names=('a', 'b', 'c'))
    assert [d.size for d in msg.layout.dim] == [3, 2]
    back, names = convert.members_from_msg(msg)
    assert back == members and names == ('a', 'b', 'c')


def test_members_reject_negative_variance() -> None:
    """A negative member variance is refused."""
    with pytest.raises(EstimateError):
        convert.members_to_msg(convert.MemberEstimates(0, (1.0,), (-1.0,)))


def test_accel_round_trip_and_nan() -> None:
    """Commands round-trip; a NaN command is refused."""
    msg = convert.accel_to_msg(convert.AccelCommand(7, -2.5))
    assert isinstance(msg, AccelStamped)
    assert convert.accel_from_msg(msg) == convert.AccelCommand(7, -2.5)
    with pytest.raises(EstimateError):
        convert.accel_to_msg(convert.AccelCommand(7, math.nan))


def test_lead_state_round_trip_and_bad_values() -> None:
    """/acc/lead carries gap, relative speed and their variances in the standard slots,
    in the front-bumper frame, with the lead status in child_frame_id; NaN, a negative
    variance or an unknown status is refused both ways."""
    from acc_msgs_py import contract

    lead = convert.LeadEstimate(123_000_000, 18.5, 0.2, -1.5, 0.3, 'in_range')
    msg = convert.lead_to_msg(lead)
    assert msg.header.frame_id == contract.FRAME_EGO_FRONT_BUMPER
    assert (msg.pose.pose.position.x, msg.pose.covariance[0]) == (18.5, 0.2)
    assert (msg.twist.twist.linear.x, msg.twist.covariance[0]) == (-1.5, 0.3)
    assert msg.child_frame_id == contract.LEAD_IN_RANGE
    assert convert.lead_from_msg(msg) == lead
    far = convert.lead_to_msg(lead._replace(status='beyond_range'))
    assert far.child_frame_id == contract.LEAD_BEYOND_RANGE
    assert convert.lead_from_msg(far).in_range is False
    empty = convert.lead_to_msg(lead._replace(status='no_lead'))
    assert empty.child_frame_id == contract.LEAD_NONE == 'no_lead'
    assert convert.lead_from_msg(empty).status == 'no_lead'
    with pytest.raises(EstimateError, match='lead status'):
        convert.lead_to_msg(lead._replace(status='maybe'))
    far.child_frame_id = 'elsewhere'
    with pytest.raises(EstimateError, match='lead status'):
        convert.lead_from_msg(far)
    with pytest.raises(EstimateError):
        convert.lead_to_msg(lead._replace(gap_m=math.nan))
    with pytest.raises(EstimateError):
        convert.lead_to_msg(lead._replace(rel_speed_var_m2s2=-1.0))
    msg.twist.covariance[0] = -1.0
    with pytest.raises(EstimateError):
        convert.lead_from_msg(msg)


def test_speed_command() -> None:
    """/control/speed_cmd: twist.linear.x is the target speed; NaN and negatives refused."""
    msg = convert.speed_cmd_to_msg(5, 12.5)
    assert msg.twist.linear.x == 12.5 and convert.stamp_to_ns(msg.header.stamp) == 5
    for bad in (math.nan, -0.1):
        with pytest.raises(EstimateError):
            convert.speed_cmd_to_msg(5, bad)
