"""rosbag2 bags (MCAP storage) written with rosbags and read back robustly.

Every recorder and reader of the project goes through this module. A bag is a
directory with ``metadata.yaml`` and ``<name>.mcap``; messages are CDR-serialized
standard messages and every topic carries the QoS it was offered.

A writer flushes each finished MCAP chunk to disk, and :meth:`BagWriter.flush` can
close a partial chunk on demand, so a killed recorder loses at most the chunk it was
filling. Reading such a bag (no ``metadata.yaml``, no MCAP footer) falls back to a
streaming scan that yields every complete message and then reports the truncation.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

from acc_msgs_py import contract
from acc_msgs_py.errors import BagError, BagTruncatedError

_LOG = logging.getLogger(__name__)


class BagMessage(NamedTuple):
    """One message read from a bag: topic, log time [ns] and the message (or bytes)."""

    topic: str
    stamp_ns: int
    message: Any


@dataclass
class TopicSummary:
    """Type and message count of one topic in a bag."""

    msgtype: str
    count: int = 0


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def stamp_from_cdr(msgtype: str, data: bytes | memoryview) -> int | None:
    """Return the header stamp [ns] of a CDR message whose first field is a stamp.

    Returns:
        The stamp, or ``None`` for types without a leading stamp (see
        :data:`acc_msgs_py.contract.STAMP_FIRST_TYPES`) or a too-short payload.
    """
    if msgtype not in contract.STAMP_FIRST_TYPES or len(data) < 12:
        return None
    little = bytes(data[1:2]) == b'\x01'
    sec, nsec = struct.unpack_from('<iI' if little else '>iI', data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


class BagWriter:
    """Write a rosbag2 directory with MCAP storage.

    Topics are registered on first use: contract topics by name, others with
    :meth:`add_topic`. Messages may be CDR bytes, rclpy messages or rosbags messages.

    Raises:
        BagError: if the directory exists or a topic is unknown.
    """

    def __init__(self, path: Path | str, *, chunk_flush: bool = True) -> None:
        """Open a new bag at ``path`` (must not exist)."""
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'bag directory {self.path} already exists')
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except WriterError as exc:
            raise BagError(f'cannot open bag {self.path}: {exc}') from exc
        self._typestore = _typestore()
        self._connections: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._chunk_flush = chunk_flush
        self._closed = False
        self.counts: dict[str, int] = {}

    def add_topic(self, name: str, msgtype: str, qos: contract.QosSpec) -> None:
        """Register a topic with its type and offered QoS (idempotent)."""
        if name in self._connections:
            return
        self._connections[name] = self._writer.add_connection(
            name, msgtype, typestore=self._typestore,
            offered_qos_profiles=[qos.to_rosbags()])
        self._types[name] = msgtype
        self.counts[name] = 0

    def _connection(self, topic: str) -> Any:
        if topic not in self._connections:
            spec = contract.TOPICS_BY_NAME.get(topic)
            if spec is None:
                raise BagError(f'topic {topic!r} is neither registered nor a contract topic')
            self.add_topic(topic, spec.msgtype, spec.qos)
        return self._connections[topic]

    def msgtype(self, topic: str) -> str:
        """Return the registered type of ``topic``."""
        self._connection(topic)
        return self._types[topic]

    def write(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Write one CDR-serialized message at log time ``stamp_ns``.

        Raises:
            BagError: if the bag is closed, or the time is outside MCAP's unsigned
                64-bit range (checked first: a negative time taken into a chunk made
                the whole bag fail to close).
        """
        if self._closed:
            raise BagError('bag is closed')
        if not 0 <= int(stamp_ns) < 2**64:
            raise BagError(f'log time {stamp_ns} ns outside [0, 2^64) ns')
        conn = self._connection(topic)
        storage: Any = self._writer.storage   # rosbags' MCAP writer (its chunk state)
        chunks_before = len(getattr(storage, 'chunks', ()))
        self._writer.write(conn, int(stamp_ns), data)
        self.counts[topic] += 1
        if self._chunk_flush and len(getattr(storage, 'chunks', ())) != chunks_before:
            storage.bio.flush()

    def write_message(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """Serialize and write an rclpy or rosbags message."""
        self.write(topic, stamp_ns, self.serialize(topic, msg))

    def serialize(self, topic: str, msg: Any) -> bytes:
        """CDR-serialize ``msg`` for ``topic`` (rclpy or rosbags message)."""
        msgtype = self.msgtype(topic)
        if hasattr(msg, '__msgtype__'):
            return bytes(self._typestore.serialize_cdr(msg, msgtype))
        from rclpy.serialization import serialize_message

        return bytes(serialize_message(msg))

    def flush(self) -> None:
        """Close the chunk being filled and push everything to disk."""
        storage: Any = self._writer.storage
        if storage is None or self._closed:
            return
        chunk = getattr(storage, 'chunk', None)
        if chunk is not None and chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()

    def close(self) -> None:
        """Finish the MCAP file and write ``metadata.yaml``."""
        if not self._closed:
            self._writer.close()
            self._closed = True

    def __enter__(self) -> BagWriter:
        """Use as a context manager."""
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close on exit, also after an error (nothing written is lost)."""
        self.close()


class BagReader:
    """Read a rosbag2 MCAP bag, complete or truncated.

    Attributes:
        path: the bag directory (or a bare ``.mcap`` file).
        truncated: set when the bag was not closed by its writer.
        truncation_reason: why, in words.
        topics: type and count per topic (for a truncated bag, filled while reading).
        undecodable: per topic, messages whose payload does not decode as the topic's
            type (a sender that published raw bytes): skipped when deserializing,
            counted, and warned about once per topic; ``raw=True`` still yields them.
    """

    def __init__(self, path: Path | str) -> None:
        """Open the bag at ``path``.

        Raises:
            BagError: if there is no bag at ``path``.
        """
        self.path = Path(path)
        self.truncated = False
        self.truncation_reason = ''
        self.topics: dict[str, TopicSummary] = {}
        self.undecodable: dict[str, int] = {}
        self._typestore = _typestore()
        self._mcap = self._find_mcap()
        self._complete = (self.path / 'metadata.yaml').exists() if self.path.is_dir() else False
        if self._complete:
            self._complete = self._has_footer()
        if self._complete:
            from rosbags.rosbag2 import Reader

            with Reader(self.path) as reader:
                for conn in reader.connections:
                    summary = self.topics.setdefault(conn.topic, TopicSummary(conn.msgtype))
                    summary.count += conn.msgcount
        else:
            self.truncated = True
            self.truncation_reason = (
                f'{self._mcap.name} has no metadata.yaml or MCAP footer: the writer did '
                'not close it (killed?); reading up to the last complete chunk')

    def _find_mcap(self) -> Path:
        if self.path.is_file() and self.path.suffix == '.mcap':
            return self.path
        if not self.path.is_dir():
            raise BagError(f'no bag at {self.path}')
        files = sorted(self.path.glob('*.mcap'))
        if len(files) != 1:
            raise BagError(f'{self.path}: expected one .mcap file, found {len(files)}')
        return files[0]

    def _has_footer(self) -> bool:
        with self._mcap.open('rb') as f:
            f.seek(0, 2)
            if f.tell() < 16:
                return False
            f.seek(-8, 2)
            return f.read(8) == b'\x89MCAP0\r\n'

    def messages(self, topics: Iterable[str] | None = None, *, raw: bool = False,
                 strict: bool = False) -> Iterator[BagMessage]:
        """Yield ``(topic, stamp_ns, message)`` in log-time order.

        Args:
            topics: only these topics (default all).
            raw: yield CDR bytes instead of deserialized rosbags messages.
            strict: raise :class:`BagTruncatedError` after the last readable message of
                a truncated bag instead of only logging a warning.
        """
        wanted = set(topics) if topics is not None else None
        if self._complete:
            yield from self._messages_complete(wanted, raw)
        else:
            yield from self._messages_stream(wanted, raw)
            _LOG.warning('%s', self.truncation_reason)
            if strict:
                raise BagTruncatedError(self.truncation_reason)

    def _messages_complete(self, wanted: set[str] | None, raw: bool) -> Iterator[BagMessage]:
        from rosbags.rosbag2 import Reader

        with Reader(self.path) as reader:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            for conn, stamp, data in reader.messages(connections=conns):
                msg = data if raw else self._decode(conn.topic, conn.msgtype, data)
                if msg is not None:
                    yield BagMessage(conn.topic, int(stamp), msg)

    def _decode(self, topic: str, msgtype: str, data: bytes | memoryview) -> Any:
        """The deserialized message, or None (counted in :attr:`undecodable`)."""
        from rosbags.serde import SerdeError

        try:
            return self._typestore.deserialize_cdr(data, msgtype)
        except SerdeError as exc:
            count = self.undecodable.get(topic, 0) + 1
            self.undecodable[topic] = count
            if count == 1:
                _LOG.warning('%s: a message on %s does not decode as %s (skipped; later ones '
                             'counted in undecodable): %s', self.path, topic, msgtype, exc)
            return None

    def _messages_stream(self, wanted: set[str] | None, raw: bool) -> Iterator[BagMessage]:
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str]] = {}
        with self._mcap.open('rb') as f:
            reader = StreamReader(f, skip_magic=False, emit_chunks=False)
            try:
                for record in reader.records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record.name
                    elif isinstance(record, Channel):
                        channels[record.id] = (record.topic, schemas.get(record.schema_id, ''))
                        self.topics.setdefault(record.topic, TopicSummary(channels[record.id][1]))
                    elif isinstance(record, Message):
                        topic, msgtype = channels[record.channel_id]
                        if wanted is not None and topic not in wanted:
                            continue
                        self.topics[topic].count += 1
                        msg = (record.data if raw
                               else self._decode(topic, msgtype, record.data))
                        if msg is not None:
                            yield BagMessage(topic, int(record.log_time), msg)
            except Exception as exc:  # noqa: BLE001 - any decode error marks the cut
                self.truncation_reason += f' (stream ended: {type(exc).__name__}: {exc})'


def read_messages(path: Path | str, topics: Iterable[str] | None = None, *,
                  raw: bool = False) -> Iterator[BagMessage]:
    """Yield ``(topic, stamp_ns, message)`` from the bag at ``path`` (see :class:`BagReader`)."""
    yield from BagReader(path).messages(topics, raw=raw)


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_bag` kept of a truncated bag."""

    source: Path
    output: Path
    messages: int
    counts: dict[str, int]
    reason: str                      # why the source was truncated, and where it ended


def repair_bag(source: Path | str, output: Path | str) -> RepairReport:
    """Rewrite a truncated bag (a writer killed before it closed the bag: no
    ``metadata.yaml``, no MCAP footer) into a complete rosbag2 MCAP bag at ``output``
    that any reader opens (rosbags' AnyReader, ``ros2 bag``). Everything up to the last
    complete chunk is kept, with its log times; the topics keep their types and, for
    contract topics, the contract's QoS (the offered QoS died with the writer).

    Raises:
        BagError: if ``source`` is no bag, is complete already (nothing to repair), or
            ``output`` exists.
    """
    reader = BagReader(source)
    if not reader.truncated:
        raise BagError(f'{source} is a complete bag: nothing to repair')
    out = Path(output)
    with BagWriter(out) as writer:
        for topic, stamp_ns, data in reader.messages(raw=True):
            if topic not in writer.counts:
                spec = contract.TOPICS_BY_NAME.get(topic)
                msgtype = reader.topics[topic].msgtype
                writer.add_topic(topic, msgtype, spec.qos if spec is not None
                                 else contract.STATE_QOS)
            writer.write(topic, stamp_ns, data)
        counts = dict(writer.counts)
    return RepairReport(Path(source), out, sum(counts.values()), counts,
                        reader.truncation_reason)
