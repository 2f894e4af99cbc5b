"""Bag round trips through independent readers, and the killed-writer case."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from acc_msgs_py import bag, contract, convert
from acc_msgs_py.errors import BagError, BagTruncatedError


def _write_sample(path: Path, frames: int = 12) -> dict[str, int]:
    rgb = np.zeros((32, 32, 3), np.uint8)
    with bag.BagWriter(path) as writer:
        for k in range(frames):
            t = k * 100_000_000
            for topic in (contract.LEFT_IMAGE, contract.RIGHT_IMAGE):
                writer.write_message(topic.name, t, convert.rgb_to_image(
                    rgb, stamp_ns=t, frame_id='cam'))
            writer.write_message(contract.HEADWAY.name, t,
                                 convert.headway_to_msg(convert.HeadwayEstimate(t, 10.0, 1.0)))
            if k % 5 == 0:
                writer.write_message(contract.ACCEL_CMD.name, t,
                                     convert.accel_to_msg(convert.AccelCommand(t, 0.5)))
        return dict(writer.counts)


def test_round_trip_through_three_readers(tmp_path: Path) -> None:
    """Our reader, rosbags' AnyReader and the mcap library agree on topics, types, counts."""
    path = tmp_path / 'b'
    counts = _write_sample(path)
    assert (path / 'metadata.yaml').exists()

    reader = bag.BagReader(path)
    assert not reader.truncated
    ours: dict[str, int] = {}
    for topic, stamp, msg in reader.messages():
        ours[topic] = ours.get(topic, 0) + 1
        if topic == contract.HEADWAY.name:
            assert convert.headway_from_msg(msg).stamp_ns == stamp
    assert ours == counts
    assert {t: s.msgtype for t, s in reader.topics.items()} == {
        t: contract.TOPICS_BY_NAME[t].msgtype for t in counts}

    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as any_reader:
        theirs = {c.topic: c.msgcount for c in any_reader.connections}
        types = {c.topic: c.msgtype for c in any_reader.connections}
        qos = {c.topic: c.ext.offered_qos_profiles for c in any_reader.connections}
    assert theirs == counts
    assert types == {t: contract.TOPICS_BY_NAME[t].msgtype for t in counts}
    assert qos[contract.LEFT_IMAGE.name][0].depth == contract.SENSOR_QOS.depth

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    mcap_counts: dict[str, int] = {}
    with next(path.glob('*.mcap')).open('rb') as f:
        for _schema, channel, _message, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            mcap_counts[channel.topic] = mcap_counts.get(channel.topic, 0) + 1
            if channel.topic == contract.ACCEL_CMD.name:
                assert decoded.accel.linear.x == 0.5
    assert mcap_counts == counts


def test_existing_directory_refused(tmp_path: Path) -> None:
    """A writer never overwrites an existing bag."""
    with pytest.raises(BagError, match='exists'):
        bag.BagWriter(tmp_path)


def test_unknown_topic_refused(tmp_path: Path) -> None:
    """Writing to a topic outside the contract needs add_topic first."""
    with bag.BagWriter(tmp_path / 'b') as writer, pytest.raises(BagError, match='contract'):
        writer.write('/nope', 0, b'')


def test_stamp_from_cdr_matches_header(tmp_path: Path) -> None:
    """The fixed-offset stamp parser reads a real serialized header."""
    from rclpy.serialization import serialize_message
    msg = convert.headway_to_msg(convert.HeadwayEstimate(3_200_000_007, 1.0, 1.0))
    data = serialize_message(msg)
    assert bag.stamp_from_cdr(contract.HEADWAY.msgtype, data) == 3_200_000_007
    assert bag.stamp_from_cdr('std_msgs/msg/Float64', data) is None


_KILLED_WRITER = textwrap.dedent('''
    import os, signal, sys
    import numpy as np
    from acc_msgs_py import bag, contract, convert
    writer = bag.BagWriter(sys.argv[1])
    rgb = np.full((64, 64, 3), 7, np.uint8)
    for k in range(int(sys.argv[2])):
        writer.write_message(contract.LEFT_IMAGE.name, k, convert.rgb_to_image(
            rgb, stamp_ns=k, frame_id='cam'))
        if k == int(sys.argv[3]):
            writer.flush()
    os.kill(os.getpid(), signal.SIGKILL)
''')


def test_killed_writer_keeps_complete_chunks(tmp_path: Path) -> None:
    """A SIGKILLed writer's bag yields every flushed message and reports truncation."""
    path = tmp_path / 'killed'
    proc = subprocess.run([sys.executable, '-c', _KILLED_WRITER, str(path), '400', '150'],
                          check=False)
    assert proc.returncode == -9
    assert not (path / 'metadata.yaml').exists()
    reader = bag.BagReader(path)
    assert reader.truncated and 'killed' in reader.truncation_reason
    stamps = [stamp for _t, stamp, _m in reader.messages()]
    # 151 messages were flushed explicitly; finished 1 MiB chunks after them also count.
    assert len(stamps) >= 151
    assert stamps == list(range(len(stamps)))
    with pytest.raises(BagTruncatedError):
        list(bag.BagReader(path).messages(strict=True))


def test_repair_makes_a_killed_bag_readable_by_other_tools(tmp_path: Path) -> None:
    """acc bag repair: the SIGKILLed writer's bag becomes a complete bag that rosbags'
    AnyReader opens, with every message the project's reader recovered; a complete bag
    is refused; acc report names the repair command for a truncated bag."""
    from rosbags.highlevel import AnyReader

    path = tmp_path / 'killed'
    proc = subprocess.run([sys.executable, '-c', _KILLED_WRITER, str(path), '400', '150'],
                          check=False)
    assert proc.returncode == -9
    with pytest.raises(Exception):   # noqa: B017 - whatever AnyReader raises on it
        with AnyReader([path]) as r:
            list(r.messages())
    recovered = [s for _t, s, _m in bag.BagReader(path).messages()]
    out = tmp_path / 'fixed'
    cli = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'bag', 'repair', str(path),
                          '--out', str(out)], capture_output=True, text=True, timeout=120,
                         check=False)
    assert cli.returncode == 0, cli.stdout + cli.stderr
    assert f'{len(recovered)} messages' in cli.stdout
    with AnyReader([out]) as r:
        stamps = [s for _c, s, _d in r.messages()]
        assert [c.msgtype for c in r.connections] == ['sensor_msgs/msg/Image']
    assert stamps == recovered and not bag.BagReader(out).truncated
    again = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'bag', 'repair', str(out),
                            '--out', str(tmp_path / 'x')], capture_output=True, text=True,
                           timeout=120, check=False)
    assert again.returncode == 2 and 'nothing to repair' in again.stderr
    rep = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'report', str(path),
                          '--no-plot', '--out', str(tmp_path / 'rep')], capture_output=True,
                         text=True, timeout=120, check=False)
    assert rep.returncode == 0 and f'acc bag repair {path}' in rep.stderr
