"""recorder_node's property test: 1,000 seeded malformed payloads on the contract topics,
each followed by a valid message, which must be recorded; the closed bag holds every
valid message (nothing recorded is lost).

The recorder subscribes raw, so a sender that publishes serialized bytes reaches it
unparsed; its callback is called directly here with such bytes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from acc_msgs_py import contract, convert
from acc_msgs_py.bag import BagReader
from acc_msgs_py.recorder_node import RecorderNode

CASES = 1000


def _payload(rng: np.random.Generator, valid: bytes) -> tuple[str, bytes]:
    kind = int(rng.integers(5))
    if kind == 0:
        return 'empty', b''
    if kind == 1:
        return 'random', rng.integers(0, 256, int(rng.integers(1, 300)), np.uint8).tobytes()
    if kind == 2:
        return 'truncated', valid[:int(rng.integers(0, len(valid)))]
    if kind == 3:      # a valid header with a negative or huge stamp
        bad = bytearray(valid)
        bad[4:8] = int(rng.choice([-1, -2**31, 2**31 - 1])).to_bytes(4, 'little', signed=True)
        return 'odd_stamp', bytes(bad)
    return 'big_endian_flag', b'\x00\x00' + valid[2:]


def test_malformed_payloads_never_lose_a_valid_message(rclpy_context: Any,
                                                       tmp_path: Path) -> None:
    out = tmp_path / 'bag'
    node = RecorderNode(context=rclpy_context,
                        parameter_overrides=[Parameter('output', value=str(out))])
    rng = np.random.default_rng(5)
    valid = serialize_message(convert.headway_to_msg(convert.HeadwayEstimate(10**9, 20.0, 1.0)))
    kinds: dict[str, int] = {}
    expected = 0
    try:
        for i in range(CASES):
            topic = contract.ALL_TOPICS[int(rng.integers(len(contract.ALL_TOPICS)))]
            kind, data = _payload(rng, valid)
            kinds[kind] = kinds.get(kind, 0) + 1
            node.on_message(topic, data)
            good = convert.headway_to_msg(convert.HeadwayEstimate((i + 2) * 10**9, 20.0, 1.0))
            before = node.received
            node.on_message(contract.HEADWAY, serialize_message(good))
            assert node.received == before + 1, f'case {i} ({kind} on {topic.name})'
            expected += 1
    finally:
        node.close()
        node.destroy_node()
    assert len(kinds) == 5
    reader = BagReader(out)
    assert not reader.truncated
    headways = list(reader.messages([contract.HEADWAY.name]))
    # every valid message is in the bag, readable; the malformed ones recorded on the
    # same topic are skipped by the reader and counted, not a reason to fail the bag
    read = {m.message.header.stamp.sec for m in headways}
    assert set(range(2, CASES + 2)) <= read and expected == CASES
    assert reader.undecodable.get(contract.HEADWAY.name, 0) > 0
    raw = sum(1 for _ in BagReader(out).messages([contract.HEADWAY.name], raw=True))
    assert raw == node.writer.counts[contract.HEADWAY.name]
