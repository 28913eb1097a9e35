"""read_log: a log back into memory, through the chunks when the file is intact, else streamed."""

from __future__ import annotations

import os
import struct
from operator import itemgetter
from pathlib import Path

import orjson
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from cabletrans_cli.errors import InputError
from cabletrans_cli.log.schemas import METADATA_NAME, SCHEMA_ENCODING


class Log:
    """A run read back from an MCAP file; messages are decoded on first use, per topic."""

    def __init__(
        self,
        path: Path,
        metadata: dict[str, str],
        raw: dict[str, list[tuple[int, bytes]]],
        schemas: dict[str, dict],
        robots: list[str],
        truncated: bool,
    ):
        self.path = path
        self.metadata = metadata
        self.robots = robots
        self.truncated = truncated
        self._raw = raw
        self._schemas = schemas
        self._decoded: dict[str, list[tuple[int, dict]]] = {}

    def topics(self) -> set[str]:
        """Topics that have at least one message."""
        return {topic for topic, msgs in self._raw.items() if msgs}

    def messages(self, topic: str) -> list[tuple[int, dict]]:
        """(log_time ns, message) pairs of one topic in time order; empty if it has none."""
        decoded = self._decoded.get(topic)
        if decoded is None:
            loads = orjson.loads
            decoded = [(t, loads(data)) for t, data in self._raw.get(topic, ())]
            self._decoded[topic] = decoded
        return list(decoded)

    def raw(self, topic: str) -> list[tuple[int, bytes]]:
        """(log_time ns, JSON bytes) pairs of one topic in time order, not decoded.

        For readers that decode many messages at once (the report joins them into one array).
        """
        return list(self._raw.get(topic, ()))

    def schema(self, topic: str) -> dict | None:
        """The JSON Schema of a topic's channel, None for an unknown topic."""
        return self._schemas.get(topic)

    def __repr__(self) -> str:
        state = ", truncated" if self.truncated else ""
        return f"Log({str(self.path)!r}, robots={self.robots}{state})"


class _Collector:
    """Gathers records from either reading path into topic -> raw messages."""

    def __init__(self) -> None:
        self.metadata: dict[str, str] = {}
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.raw: dict[str, list[tuple[int, bytes]]] = {}

    def channel(self, channel: Channel) -> None:
        self.channels[channel.id] = channel
        self.raw.setdefault(channel.topic, [])

    def message(self, channel: Channel, message: Message) -> None:
        self.raw[channel.topic].append((message.log_time, message.data))

    def finish(self, path: Path, truncated: bool) -> Log:
        by_time = itemgetter(0)
        for msgs in self.raw.values():
            msgs.sort(key=by_time)  # already in order for our files: a linear pass
        schemas: dict[str, dict] = {}
        for channel in self.channels.values():
            schema = self.schemas.get(channel.schema_id)
            if schema is not None and schema.encoding == SCHEMA_ENCODING:
                try:
                    schemas[channel.topic] = orjson.loads(schema.data)
                except orjson.JSONDecodeError:
                    pass
        return Log(path, self.metadata, self.raw, schemas, self._robots(), truncated)

    def _robots(self) -> list[str]:
        try:
            robots = orjson.loads(self.metadata["robots"])
            if isinstance(robots, list) and all(isinstance(r, str) for r in robots):
                return robots
        except (KeyError, orjson.JSONDecodeError):
            pass
        # Files from elsewhere: the robots are the <robot> parts of the topics, in channel order.
        robots: list[str] = []
        for channel in sorted(self.channels.values(), key=lambda c: c.id):
            parts = channel.topic.split("/")
            if len(parts) == 4 and parts[1] == "robots" and parts[2] not in robots:
                robots.append(parts[2])
        return robots


def _read_indexed(stream, collector: _Collector) -> None:
    """Read a complete file through its summary; raises on any defect."""
    reader = make_reader(stream)
    summary = reader.get_summary()
    if summary is None:
        raise ValueError("no summary section")
    collector.schemas.update(summary.schemas)
    for channel in summary.channels.values():
        collector.channel(channel)
    for record in reader.iter_metadata():
        if record.name == METADATA_NAME:
            collector.metadata.update(record.metadata)
    fast = _read_chunks(stream, summary)
    if fast is not None:
        for channel_id, messages in fast.items():
            collector.raw[summary.channels[channel_id].topic].extend(messages)
        return
    for _schema, channel, message in reader.iter_messages(log_time_order=False):
        collector.message(channel, message)


_CHUNK, _MESSAGE = 0x06, 0x05
_RECORD = struct.Struct("<BQ")  # opcode, record length
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length
_MESSAGE_HEAD = struct.Struct("<HIQ")  # channel id, sequence, log time (publish time follows)
_MESSAGE_DATA = 9 + 2 + 4 + 8 + 8  # record header + message header, to the data


def _read_chunks(stream, summary) -> dict[int, list[tuple[int, bytes]]] | None:
    """Messages of every chunk, channel id -> (log_time, data), by walking the chunk bytes.

    Several times faster than mcap's record objects for logs of 10^5 messages. Returns None
    when the file is not laid out as this reader expects (unknown compression, messages
    outside chunks, counts that do not add up), and mcap's reader is used instead.
    """
    stats = summary.statistics
    if stats is None or not summary.chunk_indexes:
        return None
    import zstandard

    decompress = zstandard.ZstdDecompressor().decompress
    out: dict[int, list[tuple[int, bytes]]] = {channel_id: [] for channel_id in summary.channels}
    read_record, read_head, read_message = _RECORD.unpack_from, _CHUNK_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    count = 0
    try:
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            stream.seek(index.chunk_start_offset)
            chunk = stream.read(index.chunk_length)
            opcode, length = read_record(chunk, 0)
            if opcode != _CHUNK or len(chunk) < 9 + length:
                return None
            _, _, size, _, name_length = read_head(chunk, 9)
            at = 9 + _CHUNK_HEAD.size
            compression = chunk[at : at + name_length]
            at += name_length
            (records_length,) = struct.unpack_from("<Q", chunk, at)
            records = chunk[at + 8 : at + 8 + records_length]
            if compression == b"zstd":
                records = decompress(records, max_output_size=size)
            elif compression != b"":
                return None
            if len(records) != size:
                return None
            at, end = 0, len(records)
            while at < end:
                opcode, length = read_record(records, at)
                if opcode == _MESSAGE:
                    channel_id, _, log_time = read_message(records, at + 9)
                    out[channel_id].append((log_time, records[at + _MESSAGE_DATA : at + 9 + length]))
                    count += 1
                at += 9 + length
            if at != end:
                return None
    except (struct.error, KeyError, zstandard.ZstdError):
        return None
    return out if count == stats.message_count else None


def _read_stream(stream, collector: _Collector) -> bool:
    """Read records in file order up to the first broken one; True if the footer was reached."""
    channels = collector.channels
    try:
        for record in StreamReader(stream, skip_magic=False).records:
            if isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is not None:
                    collector.message(channel, record)
            elif isinstance(record, Channel):
                collector.channel(record)
            elif isinstance(record, Schema):
                collector.schemas[record.id] = record
            elif isinstance(record, Metadata):
                if record.name == METADATA_NAME:
                    collector.metadata.update(record.metadata)
    except Exception:  # noqa: BLE001 - any defect ends the readable part of the file
        return False
    return True


_MAGIC = b"\x89MCAP0\r\n"


def read_log(path: str | os.PathLike) -> Log:
    """Read a cabletrans MCAP log; a file cut short is read as far as it is intact.

    Raises InputError when the file is missing, not MCAP or cannot be read.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"The log file {path} does not exist.")
    if not path.is_file():
        raise InputError(f"The log file {path} is not a file.")
    try:
        with open(path, "rb") as stream:
            if stream.read(len(_MAGIC)) != _MAGIC:
                raise InputError(f"The file {path} is not an MCAP log (it does not start with the MCAP magic).")
            stream.seek(0)
            collector = _Collector()
            try:
                _read_indexed(stream, collector)
                truncated = False
            except Exception:  # noqa: BLE001 - no intact summary: read linearly instead
                collector = _Collector()
                stream.seek(0)
                # A run killed mid-chunk ends in a broken record; its footer is missing.
                truncated = not _read_stream(stream, collector)
    except OSError as exc:
        raise InputError(f"Cannot read the log file {path}: {exc.strerror or exc}.") from exc
    return collector.finish(path, truncated)

