"""perception_node's property test: 1,000 seeded bad image pairs, each followed by a
valid pair that must be estimated as usual.

The node runs in this process and its image callbacks are called directly (the DDS
path is the same callback; test_perception_node.py covers the transport), so each case
is checked on the very next valid pair."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.parameter import Parameter

from acc_msgs_py import contract, convert, fuzz
from acc_perception.perception_node import PerceptionNode

CASES = 1000


@pytest.mark.parametrize('seed', [15])
def test_bad_images_never_stop_the_node(rclpy_context: Any, tiny_checkpoint: Path,
                                        seed: int) -> None:
    node = PerceptionNode(context=rclpy_context, parameter_overrides=[
        Parameter('checkpoint', value=str(tiny_checkpoint)),
        Parameter('warmup_image_size', value=48)])
    published: list[int] = []
    publish = node._publish

    def record(stamp_ns: int, est: Any) -> None:
        publish(stamp_ns, est)
        published.append(stamp_ns)
    node._publish = record  # type: ignore[method-assign]
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    stamp = 1_000_000_000
    kinds: dict[str, int] = {}
    try:
        for i in range(CASES):
            stamp += 1_000_000
            case = fuzz.bad_image_pair(rng, rgb, stamp, newest_ns=stamp - 1_000_000)
            kinds[case.kind] = kinds.get(case.kind, 0) + 1
            for side, msg in zip(('left', 'right'), case.messages, strict=True):
                if msg is not None:
                    node.on_image(side, msg)
            stamp += 1_000_000
            for side, frame in (('left', contract.FRAME_LEFT_CAMERA),
                                ('right', contract.FRAME_RIGHT_CAMERA)):
                node.on_image(side, convert.rgb_to_image(rgb, stamp_ns=stamp, frame_id=frame))
            deadline = time.monotonic() + 10.0
            while stamp not in published and time.monotonic() < deadline:
                time.sleep(0.001)
            assert stamp in published, f'case {i} ({case.kind}): the next valid pair ' \
                                       f'was not estimated'
            assert node._worker.is_alive()
        assert len(kinds) >= 12, kinds          # every kind of defect was tried
        # the bad cases were counted, each under a reason (none raised)
        assert node.rejections.total + node.pairer.stale + node.pairer.unpaired >= CASES // 2
        assert 'inference' not in node.rejections.counts, node.rejections.counts
    finally:
        node.close()
        node.destroy_node()
