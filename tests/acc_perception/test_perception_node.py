"""perception_node in one executor with images published by the test."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter

from acc_msgs_py import contract, convert
from acc_msgs_py.publish_log import read_publish_rows
from acc_perception.perception_node import PerceptionNode


class _Rig(NamedTuple):
    """perception_node and a peer that publishes both images and collects estimates."""

    node: PerceptionNode
    peer: Any
    exe: MultiThreadedExecutor
    left: Any
    right: Any
    got: list[Any]

    def spin(self, seconds: float, until: Any = None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            self.exe.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.node.close()
        self.exe.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()


def _rig(ctx: Any, checkpoint: Path, peer_name: str, *params: Parameter) -> _Rig:
    node = PerceptionNode(context=ctx, parameter_overrides=[
        Parameter('checkpoint', value=str(checkpoint)), *params])
    peer = rclpy.create_node(peer_name, context=ctx)
    exe = MultiThreadedExecutor(context=ctx)
    exe.add_node(node)
    exe.add_node(peer)
    got: list[Any] = []
    peer.create_subscription(contract.HEADWAY.python_type(), contract.HEADWAY.name, got.append,
                             contract.HEADWAY.qos.to_rclpy())
    left = peer.create_publisher(contract.LEFT_IMAGE.python_type(), contract.LEFT_IMAGE.name,
                                 contract.LEFT_IMAGE.qos.to_rclpy())
    right = peer.create_publisher(contract.RIGHT_IMAGE.python_type(), contract.RIGHT_IMAGE.name,
                                  contract.RIGHT_IMAGE.qos.to_rclpy())
    return _Rig(node, peer, exe, left, right, got)


def test_pairs_skips_and_rejects(rclpy_context: Any, tiny_checkpoint: Path) -> None:
    """Pairs by stamp, processes the newest pair, rejects malformed images, keeps running."""
    rig = _rig(rclpy_context, tiny_checkpoint, 'test_cam')
    node, left, right, got, spin = rig.node, rig.left, rig.right, rig.got, rig.spin
    members: list[Any] = []
    rig.peer.create_subscription(contract.HEADWAY_MEMBERS.python_type(),
                                 contract.HEADWAY_MEMBERS.name, members.append,
                                 contract.HEADWAY_MEMBERS.qos.to_rclpy())
    try:
        spin(1.0, lambda: left.get_subscription_count() and right.get_subscription_count())
        img = np.random.default_rng(0).integers(0, 255, (180, 240, 3), dtype=np.uint8)
        # a complete pair in bgr8 with row padding, at another size than the model input
        left.publish(convert.rgb_to_image(img, stamp_ns=1000, frame_id='l', encoding='bgr8',
                                          row_padding=4))
        right.publish(convert.rgb_to_image(img, stamp_ns=1000, frame_id='r'))
        # the estimate and the members array travel on two topics: wait for both
        spin(20.0, lambda: len(got) >= 1 and len(members) >= 1)
        assert [convert.headway_from_msg(m).stamp_ns for m in got] == [1000]
        est, names = convert.members_from_msg(members[0])
        assert len(est.means_m) == 6 and names[0] == 'resnet_compact'
        # malformed image: rejected and counted, node keeps working
        broken = convert.rgb_to_image(img, stamp_ns=2000, frame_id='l')
        broken.data = bytes(10)
        left.publish(broken)
        unpaired = convert.rgb_to_image(img, stamp_ns=2500, frame_id='l')
        left.publish(unpaired)
        spin(2.0, lambda: node.rejections.total >= 1)
        assert node.rejections.counts.get('left_image') == 1
        # a burst of pairs while inference is slow: the newest is processed, older skipped
        node.pairer.take(0.0)
        fast = node.estimator.estimate

        def slow(*args: Any) -> Any:
            time.sleep(0.4)
            return fast(*args)
        node.estimator.estimate = slow  # type: ignore[method-assign]
        skipped_before = node.pairer.skipped
        for k in range(5):
            stamp = 3000 + k
            left.publish(convert.rgb_to_image(img, stamp_ns=stamp, frame_id='l'))
            right.publish(convert.rgb_to_image(img, stamp_ns=stamp, frame_id='r'))
        spin(20.0, lambda: any(convert.headway_from_msg(m).stamp_ns == 3004 for m in got))
        burst = [convert.headway_from_msg(m).stamp_ns for m in got
                 if convert.headway_from_msg(m).stamp_ns >= 3000]
        # older pairs are skipped by the pairer's single slot (the callbacks only buffer,
        # so all five arrive while the first is being inferred): never a backlog
        assert burst[-1] == 3004 and len(burst) <= 2
        # every pair of the burst was either inferred or skipped, and counted as such
        assert node.pairer.skipped - skipped_before == 5 - len(burst)
        assert node.pairer.unpaired >= 1
    finally:
        rig.close()


def _estimates_from(ctx: Any, checkpoint: Path, image_qos: str, publisher_qos: Any) -> int:
    """Start perception with ``image_qos``, publish 3 pairs with ``publisher_qos`` and
    count the estimates that come back: up to 5 s per pair once matched, 0.5 s per pair
    when neither image publisher has matched within 3 s."""
    node = PerceptionNode(context=ctx, parameter_overrides=[
        Parameter('checkpoint', value=str(checkpoint)), Parameter('image_qos', value=image_qos)])
    peer = rclpy.create_node('test_driver', context=ctx)
    exe = MultiThreadedExecutor(context=ctx)
    exe.add_node(node)
    exe.add_node(peer)
    got: list[Any] = []
    peer.create_subscription(contract.HEADWAY.python_type(), contract.HEADWAY.name, got.append,
                             contract.HEADWAY.qos.to_rclpy())
    left = peer.create_publisher(contract.LEFT_IMAGE.python_type(), contract.LEFT_IMAGE.name,
                                 publisher_qos)
    right = peer.create_publisher(contract.RIGHT_IMAGE.python_type(), contract.RIGHT_IMAGE.name,
                                  publisher_qos)

    def spin(seconds: float, until: Any) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            exe.spin_once(timeout_sec=0.02)

    try:
        spin(3.0, lambda: node.count_publishers(contract.LEFT_IMAGE.name) > 0
             and left.get_subscription_count() > 0)
        img = np.random.default_rng(1).integers(0, 255, (224, 224, 3), dtype=np.uint8)
        # unmatched after 3 s (incompatible QoS): a short wait per pair shows none arrives
        matched = left.get_subscription_count() > 0 or right.get_subscription_count() > 0
        wait_s = 5.0 if matched else 0.5
        for k in range(3):
            left.publish(convert.rgb_to_image(img, stamp_ns=1000 + k, frame_id='l'))
            right.publish(convert.rgb_to_image(img, stamp_ns=1000 + k, frame_id='r'))
            spin(wait_s, lambda: len(got) > k)
        spin(2.0, lambda: len(got) >= 3)
        return len(got)
    finally:
        node.close()
        exe.shutdown()
        node.destroy_node()
        peer.destroy_node()


def test_camera_driver_qos(rclpy_context: Any, tiny_checkpoint: Path) -> None:
    """The default image_qos (sensor_data) gets estimates from a best-effort camera
    driver (the sensor-data profile) and from a reliable one; with image_qos reliable a
    best-effort driver is not matched at all (why it is not the default)."""
    from rclpy.qos import qos_profile_sensor_data

    reliable = contract.LEFT_IMAGE.qos.to_rclpy()
    assert _estimates_from(rclpy_context, tiny_checkpoint, 'sensor_data',
                           qos_profile_sensor_data) >= 1
    assert _estimates_from(rclpy_context, tiny_checkpoint, 'sensor_data', reliable) >= 1
    assert _estimates_from(rclpy_context, tiny_checkpoint, 'reliable',
                           qos_profile_sensor_data) == 0


def test_a_camera_clock_that_restarts_is_reported(rclpy_context: Any, tiny_checkpoint: Path,
                                                  tmp_path: Path) -> None:
    """After a pair at t = 5 s, a camera whose clock restarts at 0 sends only stale
    pairs: each image is counted as a stale drop (with its reason), and although no pair
    is processed, a WARN status with the drop counts appears on /diagnostics. The
    publication log holds the one pair's marks in path order; the stale images left none."""
    log = tmp_path / 'estimates.jsonl'
    rig = _rig(rclpy_context, tiny_checkpoint, 'test_cam2', Parameter('idle_report_s', value=0.3),
               Parameter('publish_log', value=str(log)))
    node, left, right, got, spin = rig.node, rig.left, rig.right, rig.got, rig.spin
    diags: list[Any] = []
    rig.peer.create_subscription(contract.DIAGNOSTICS.python_type(), contract.DIAGNOSTICS.name,
                                 diags.append, contract.DIAGNOSTICS.qos.to_rclpy())

    def idle() -> list[dict[str, Any]]:
        return [{'level': st.level, **{kv.key: kv.value for kv in st.values}}
                for m in diags for st in m.status
                if st.name == contract.DIAG_PERCEPTION and st.message.startswith('no pair')]

    try:
        spin(3.0, lambda: left.get_subscription_count() and right.get_subscription_count())
        img = np.random.default_rng(2).integers(0, 255, (224, 224, 3), dtype=np.uint8)
        left.publish(convert.rgb_to_image(img, stamp_ns=5_000_000_000, frame_id='l'))
        right.publish(convert.rgb_to_image(img, stamp_ns=5_000_000_000, frame_id='r'))
        spin(20.0, lambda: len(got) >= 1)
        # the processed pair's status names the inference path the node chose
        spin(5.0, lambda: any(kv.key == 'inference_path' for m in diags for st in m.status
                              for kv in st.values))
        paths = {kv.value for m in diags for st in m.status for kv in st.values
                 if kv.key == 'inference_path'}
        assert paths == {str(node.estimator.path)}
        for k in range(3):
            stamp = k * 100_000_000
            left.publish(convert.rgb_to_image(img, stamp_ns=stamp, frame_id='l'))
            right.publish(convert.rgb_to_image(img, stamp_ns=stamp, frame_id='r'))
        # the timer may report while the images still arrive: it reports again with the
        # new counts, so wait for the report that has all six
        spin(10.0, lambda: any(s['stale_frames'] == '6' for s in idle()))
        assert node.pairer.stale == 6 and len(got) == 1
        assert node.rejections.counts.get('stale_image') == 6
        values = next(s for s in idle() if s['stale_frames'] == '6')
        assert values['level'] == bytes([1])
        assert values['processed_pairs'] == '1' and values['images_received'] == '8'
        assert not node.publish_log._pending
        rows = read_publish_rows(log, 'estimate')
        assert list(rows) == [5_000_000_000]
        marks = rows[5_000_000_000]
        assert marks['received'] <= marks['converted'] <= marks['taken'] <= marks['inferred'] \
            <= marks['called'] <= marks['returned'], marks
    finally:
        rig.close()
