"""MCAP logs: the topic contract, a fast writer and a forgiving reader.

Messages are JSON (serialised with orjson) under JSON Schemas (draft 2020-12), one schema per
topic family and one channel per topic. `log_time` (also used as `publish_time`) is integer
nanoseconds since the start of the run. Vectors are lists of floats in SI units, world frame,
quaternions [x, y, z, w]. orjson writes NaN and infinities as null, so every number in the
schemas may also be null.

Crash behaviour: data goes out in zstd chunks of about `chunk_bytes`; each finished chunk is
handed to the operating system at once (and fsync'ed outside `sim`). A normal end, an
exception or Ctrl-C leaves a complete file; a killed process loses at most the chunk in
progress, and `read_log` reads such a file up to its first broken record.

This module knows nothing about the simulator or the flight code.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from operator import itemgetter
from pathlib import Path
from typing import Any, Mapping

import orjson
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from cabletrans_cli import __version__
from cabletrans_cli.errors import InputError

METADATA_NAME = "cabletrans"
MODES = ("sim", "sitl", "flight")
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"

PAYLOAD_STATE = "/payload/state"
PAYLOAD_REFERENCE = "/payload/reference"
EVENTS = "/events"
SUMMARY = "/summary"


def robot_topic(robot: str, leaf: str) -> str:
    """`/robots/<robot>/<leaf>`, leaf one of state, command, allocation."""
    return f"/robots/{robot}/{leaf}"


# ---------------------------------------------------------------------------------------------
# Schemas

_DRAFT = "https://json-schema.org/draft/2020-12/schema"
# null stands for a non-finite value: orjson writes NaN and inf as null.
_NUMBER = {"type": ["number", "null"]}


def _vector(n: int, description: str) -> dict:
    return {
        "type": "array",
        "items": _NUMBER,
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


def _number(description: str) -> dict:
    return {**_NUMBER, "description": description}


def _object(title: str, description: str, properties: dict, required: bool = True) -> dict:
    schema = {
        "$schema": _DRAFT,
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
    }
    if required:
        schema["required"] = list(properties)
    return schema


SCHEMAS: dict[str, dict] = {
    "cabletrans.PayloadState": _object(
        "cabletrans.PayloadState",
        "Measured (sim: true) payload state, world frame.",
        {
            "position": _vector(3, "Payload position [x, y, z], m."),
            "velocity": _vector(3, "Payload velocity [x, y, z], m/s."),
        },
    ),
    "cabletrans.PayloadReference": _object(
        "cabletrans.PayloadReference",
        "Reference the team tracks (payload, or the single robot without payload), world frame.",
        {
            "position": _vector(3, "Reference position [x, y, z], m."),
            "velocity": _vector(3, "Reference velocity [x, y, z], m/s."),
            "acceleration": _vector(3, "Reference acceleration [x, y, z], m/s^2."),
        },
    ),
    "cabletrans.RobotState": _object(
        "cabletrans.RobotState",
        "State of one robot, world frame.",
        {
            "position": _vector(3, "Robot position [x, y, z], m."),
            "velocity": _vector(3, "Robot velocity [x, y, z], m/s."),
            "orientation": _vector(4, "Attitude quaternion [x, y, z, w], unitless, body to world."),
            "angular_velocity": _vector(3, "Body rates [p, q, r] in the body frame, rad/s."),
        },
    ),
    "cabletrans.RobotCommand": _object(
        "cabletrans.RobotCommand",
        "Controller output of one robot.",
        {
            "thrust": _number("Collective thrust along body z, N."),
            "torque": _vector(3, "Body torque [x, y, z], N m."),
            "motor_forces": _vector(4, "Thrust of motors 1-4, N."),
            "mu_desired": _vector(3, "Desired cable force on the payload from this robot, world frame, N."),
            "q_desired": _vector(4, "Desired attitude quaternion [x, y, z, w], unitless."),
        },
    ),
    "cabletrans.Allocation": _object(
        "cabletrans.Allocation",
        "Cable-force allocation as solved by one robot's controller.",
        {
            "method": {"type": "string", "description": "Allocation method, e.g. qp or min-norm."},
            "status": {"type": "string", "description": "Solver status, e.g. solved."},
            "iterations": {"type": "integer", "description": "Solver iterations, count."},
            "solve_time_us": _number("Solve time, microseconds."),
            "mu": {
                "type": "array",
                "items": _vector(3, "Desired cable force [x, y, z] of one robot, world frame, N."),
                "description": "Desired cable forces of all robots in spec order, N (n x 3).",
            },
        },
    ),
    "cabletrans.Event": _object(
        "cabletrans.Event",
        "Something that happened once: collision, qp_failure, constraint_violation, exit, ...",
        {
            "kind": {"type": "string", "description": "Event kind, e.g. collision, exit."},
            "time": _number("Time since the start of the run, s."),
            "detail": {"type": "object", "description": "Free-form details, SI units."},
        },
    ),
    "cabletrans.Summary": {
        "$schema": _DRAFT,
        "title": "cabletrans.Summary",
        "description": "Run metrics, written once at the end; free-form, SI units.",
        "type": "object",
    },
}

# topic family -> schema name; `<robot>` topics share one schema.
TOPIC_SCHEMAS: dict[str, str] = {
    PAYLOAD_STATE: "cabletrans.PayloadState",
    PAYLOAD_REFERENCE: "cabletrans.PayloadReference",
    "/robots/<robot>/state": "cabletrans.RobotState",
    "/robots/<robot>/command": "cabletrans.RobotCommand",
    "/robots/<robot>/allocation": "cabletrans.Allocation",
    EVENTS: "cabletrans.Event",
    SUMMARY: "cabletrans.Summary",
}


# ---------------------------------------------------------------------------------------------
# Writer

_OPT = orjson.OPT_SERIALIZE_NUMPY
_OPT_FREE = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS
_dumps = orjson.dumps
_monotonic = time.monotonic
_get_ident = threading.get_ident


def _default(obj: Any) -> Any:
    # orjson hands over what it cannot serialise itself: non-contiguous or odd-dtype numpy
    # arrays and other array-likes.
    tolist = getattr(obj, "tolist", None)
    if tolist is not None:
        return tolist()
    raise TypeError(f"cannot log a value of type {type(obj).__name__}")


def _default_free(obj: Any) -> Any:
    # Event details and summaries are free-form: a run must not fail at its end over a value
    # that has no JSON form, so such values are written as text.
    tolist = getattr(obj, "tolist", None)
    if tolist is not None:
        return tolist()
    if isinstance(obj, (set, frozenset)):
        return list(obj)
    return str(obj)


def _text(value: Any) -> str:
    # Enums (typer choices, spec fields) are logged by value, not as "Allocation.qp".
    return str(getattr(value, "value", value))


class LogWriter:
    """Writes one run to an MCAP file. Use as a context manager so the file is always finished.

    Robots are addressed by their index in `robots`. Inputs may be tuples, lists or numpy
    arrays of floats. Calls are serialised by a lock, so several threads may log.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        robots: list[str],
        spec_yaml: str,
        mode: str,
        allocation: str,
        implementation: str,
        extra_metadata: Mapping[str, str] | None = None,
        chunk_bytes: int = 512 * 1024,
        flush_interval_s: float = 1.0,
        fsync: bool | None = None,
    ):
        robots = [str(r) for r in robots]
        for r in robots:
            if not r or "/" in r:
                raise ValueError(f"robot name {r!r} cannot be used in a topic name")
        if len(set(robots)) != len(robots):
            raise ValueError(f"robot names must be unique, got {robots}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")

        metadata = {
            "spec": spec_yaml,
            "version": __version__,
            "mode": mode,
            "allocation": _text(allocation),
            "implementation": _text(implementation),
            "robots": orjson.dumps(robots).decode(),
        }
        for key, value in (extra_metadata or {}).items():
            if key in metadata:
                raise ValueError(f"extra metadata key {key!r} is reserved")
            metadata[str(key)] = _text(value)

        self.path = Path(path)
        self.robots = robots
        self._chunk_bytes = chunk_bytes
        self._flush_interval = flush_interval_s
        # A simulated run is cheap to repeat; a flight's data is worth an fsync per chunk.
        self._fsync = (mode != "sim") if fsync is None else fsync
        self._closed = False
        self._lock = threading.RLock()
        self._busy = 0  # ident of the thread inside a log call, 0 when none
        self._sigint_pending = False
        self._sigint_installed = False

        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")
        except OSError as exc:
            raise InputError(f"Cannot write the log file {self.path}: {exc.strerror or exc}.") from exc

        try:
            # Chunks are cut here rather than by mcap's own size check so that each one is
            # flushed to the OS as soon as it is complete.
            self._mcap = Writer(
                self._file,
                chunk_size=1 << 62,
                compression=CompressionType.ZSTD,
                index_types=IndexType.ALL,
            )
            self._mcap.start(profile="", library=f"cabletrans/{__version__}")
            self._mcap.add_metadata(METADATA_NAME, metadata)

            schema_ids = {
                name: self._mcap.register_schema(name, SCHEMA_ENCODING, orjson.dumps(schema))
                for name, schema in SCHEMAS.items()
            }

            def channel(topic: str, family: str, meta: dict[str, str] | None = None) -> int:
                return self._mcap.register_channel(
                    topic, MESSAGE_ENCODING, schema_ids[TOPIC_SCHEMAS[family]], meta or {}
                )

            self._ch_payload_state = channel(PAYLOAD_STATE, PAYLOAD_STATE)
            self._ch_payload_reference = channel(PAYLOAD_REFERENCE, PAYLOAD_REFERENCE)
            # Per-robot channel ids in lists indexed by robot index: one lookup per message.
            self._ch_state: list[int] = []
            self._ch_command: list[int] = []
            self._ch_allocation: list[int] = []
            for r in robots:
                meta = {"robot": r}
                self._ch_state.append(channel(robot_topic(r, "state"), "/robots/<robot>/state", meta))
                self._ch_command.append(channel(robot_topic(r, "command"), "/robots/<robot>/command", meta))
                self._ch_allocation.append(
                    channel(robot_topic(r, "allocation"), "/robots/<robot>/allocation", meta)
                )
            self._ch_events = channel(EVENTS, EVENTS)
            self._ch_summary = channel(SUMMARY, SUMMARY)
            self._file.flush()
        except BaseException:
            self._file.close()
            raise

        self._pending = 0
        self._flush_deadline = _monotonic() + flush_interval_s
        self._install_sigint()

    # -- topics ---------------------------------------------------------------------------

    def payload_state(self, t_ns: int, position, velocity) -> None:
        self._add(
            self._ch_payload_state,
            t_ns,
            _dumps({"position": position, "velocity": velocity}, _default, _OPT),
        )

    def payload_reference(self, t_ns: int, position, velocity, acceleration) -> None:
        self._add(
            self._ch_payload_reference,
            t_ns,
            _dumps(
                {"position": position, "velocity": velocity, "acceleration": acceleration},
                _default,
                _OPT,
            ),
        )

    def robot_state(
        self, t_ns: int, robot_index: int, position, velocity, orientation, angular_velocity
    ) -> None:
        self._add(
            self._ch_state[robot_index],
            t_ns,
            _dumps(
                {
                    "position": position,
                    "velocity": velocity,
                    "orientation": orientation,
                    "angular_velocity": angular_velocity,
                },
                _default,
                _OPT,
            ),
        )

    def robot_command(
        self, t_ns: int, robot_index: int, thrust, torque, motor_forces, mu_desired, q_desired
    ) -> None:
        self._add(
            self._ch_command[robot_index],
            t_ns,
            _dumps(
                {
                    "thrust": thrust,
                    "torque": torque,
                    "motor_forces": motor_forces,
                    "mu_desired": mu_desired,
                    "q_desired": q_desired,
                },
                _default,
                _OPT,
            ),
        )

    def allocation(
        self, t_ns: int, robot_index: int, method: str, status: str, iterations: int, solve_time_us, mu
    ) -> None:
        self._add(
            self._ch_allocation[robot_index],
            t_ns,
            _dumps(
                {
                    "method": method,
                    "status": status,
                    "iterations": iterations,
                    "solve_time_us": solve_time_us,
                    "mu": mu,
                },
                _default,
                _OPT,
            ),
        )

    def event(self, t_ns: int, kind: str, detail: Mapping[str, Any] | None = None) -> None:
        self._add(
            self._ch_events,
            t_ns,
            _dumps(
                {"kind": kind, "time": t_ns / 1e9, "detail": detail if detail is not None else {}},
                _default_free,
                _OPT_FREE,
            ),
        )

    def summary(self, t_ns: int, summary: Mapping[str, Any]) -> None:
        self._add(self._ch_summary, t_ns, _dumps(summary, _default_free, _OPT_FREE))

    # -- mechanics ------------------------------------------------------------------------

    def _add(self, channel_id: int, t_ns: int, data: bytes) -> None:
        with self._lock:
            # While busy, Ctrl-C is held back: a record cut in half would spoil its chunk.
            self._busy = _get_ident()
            try:
                self._mcap.add_message(channel_id, t_ns, data, t_ns)
                self._pending += len(data)
                if self._pending >= self._chunk_bytes or _monotonic() >= self._flush_deadline:
                    self._flush_chunk()
            finally:
                self._busy = 0
        if self._sigint_pending:
            self._deliver_sigint()

    def _flush_chunk(self) -> None:
        self._mcap.flush()  # finishes the chunk and flushes the Python file buffer
        if self._fsync:
            os.fsync(self._file.fileno())
        self._pending = 0
        self._flush_deadline = _monotonic() + self._flush_interval

    def flush(self) -> None:
        """Write out the chunk in progress now (normally done every `chunk_bytes` or second)."""
        with self._lock:
            if self._closed:
                return
            self._busy = _get_ident()
            try:
                self._flush_chunk()
            finally:
                self._busy = 0
        if self._sigint_pending:
            self._deliver_sigint()

    def close(self) -> None:
        """Finish the file (last chunk, summary section, footer). Safe to call more than once."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._busy = _get_ident()
            try:
                self._mcap.finish()
                self._file.flush()
                if self._fsync:
                    os.fsync(self._file.fileno())
            finally:
                self._busy = 0
                self._file.close()
                self._restore_sigint()
        if self._sigint_pending:
            self._deliver_sigint()

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    # -- Ctrl-C ---------------------------------------------------------------------------
    # Python raises KeyboardInterrupt between any two bytecodes, also inside mcap's record
    # writing. The handler below postpones it to the end of the log call in progress, so
    # the file that `close` finishes is always well formed.

    def _install_sigint(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return  # signal handlers can only be set, and only run, in the main thread
        try:
            self._previous_sigint = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._on_sigint)
        except (ValueError, OSError):
            return
        self._sigint_installed = True

    def _restore_sigint(self) -> None:
        if not self._sigint_installed:
            return
        try:
            # Only undo our own handler: someone may have installed theirs on top of it.
            if signal.getsignal(signal.SIGINT) == self._on_sigint:
                signal.signal(signal.SIGINT, self._previous_sigint)
                self._sigint_installed = False
        except (ValueError, OSError):
            pass

    def _on_sigint(self, signum, frame) -> None:
        # The handler runs in the main thread: hold the signal back only if that thread is
        # the one writing, otherwise a worker's write would swallow it.
        if self._busy == _get_ident():
            self._sigint_pending = True
        else:
            self._chain_sigint(signum, frame)

    def _deliver_sigint(self) -> None:
        self._sigint_pending = False
        self._chain_sigint(signal.SIGINT, None)

    def _chain_sigint(self, signum, frame) -> None:
        previous = self._previous_sigint
        if callable(previous):
            previous(signum, frame)
        elif previous == signal.SIG_IGN:
            return
        else:
            raise KeyboardInterrupt


# ---------------------------------------------------------------------------------------------
# Reader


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
    for _schema, channel, message in reader.iter_messages(log_time_order=False):
        collector.message(channel, message)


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

