"""acc_sim.messages: what the simulator sends for a frame, and in which order."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from acc_msgs_py import contract, convert
from acc_sim import messages
from acc_sim.scenario import load_scenario
from acc_sim.simcore import SimCore


def test_a_frame_sends_the_images_first_and_builds_the_rest_only_when_asked(
        monkeypatch: pytest.MonkeyPatch) -> None:
    core = SimCore(load_scenario('step'))
    frame = core.frame()
    built: list[str] = []
    real = messages.odometry

    def odometry(*args: Any) -> Any:
        built.append('odometry')
        return real(*args)

    monkeypatch.setattr(messages, 'odometry', odometry)
    sent = messages.frame_messages(frame, core.rig)
    first = [next(sent), next(sent)]
    # both images are out before anything else has been built
    assert [t for t, _m in first] == [contract.LEFT_IMAGE, contract.RIGHT_IMAGE]
    assert built == []
    assert np.array_equal(convert.image_to_rgb(first[0][1]), frame.left)
    assert np.array_equal(convert.image_to_rgb(first[1][1]), frame.right)
    rest = list(sent)
    assert [t for t, _m in rest] == [contract.EGO_ODOM, contract.GT_LEAD_ODOM,
                                     contract.GT_HEADWAY, contract.LEFT_INFO,
                                     contract.RIGHT_INFO]
    assert built == ['odometry', 'odometry']
    for _topic, msg in first + rest:
        assert convert.stamp_to_ns(msg.header.stamp) == frame.stamp_ns
    assert rest[2][1].range == pytest.approx(frame.headway_m)


def test_without_images_the_frame_starts_with_odometry() -> None:
    core = SimCore(load_scenario('step'), render=False)
    topics = [t for t, _m in messages.frame_messages(core.frame(), core.rig, images=False)]
    assert topics[0] == contract.EGO_ODOM and contract.LEFT_IMAGE not in topics
    assert len(topics) == 5
