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
import struct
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
SCENE = "/scene"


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


# Foxglove's SceneUpdate (JSON flavour), so the 3D panel draws `/scene`: the panel recognises
# the schema by its name, and every field is required as in Foxglove's published schema.
# tests/test_scene.py checks these fields against the schema that foxglove-sdk ships.
def _fg(title: str, description: str, properties: dict) -> dict:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


def _fg_number(description: str) -> dict:
    return {"type": "number", "description": description}


def _fg_array(items: dict, description: str) -> dict:
    return {"type": "array", "items": items, "description": description}


def _fg_xyz(title: str, description: str, what: str = "component") -> dict:
    return _fg(title, description, {k: _fg_number(f"{k} {what}") for k in "xyz"})


def _fg_time(title: str, description: str, sec_min: int | None) -> dict:
    sec = {"type": "integer", "description": "Whole seconds"}
    if sec_min is not None:
        sec["minimum"] = sec_min
    nsec = {"type": "integer", "minimum": 0, "maximum": 999_999_999, "description": "Nanoseconds"}
    return {"type": "object", "title": title, "properties": {"sec": sec, "nsec": nsec}, "description": description}


_FG_COLOR = _fg("foxglove.Color", "RGBA colour, each channel in [0, 1]", {
    c: _fg_number(f"{name} value between 0 and 1")
    for c, name in zip("rgba", ("Red", "Green", "Blue", "Alpha"))
})
_FG_POSE = _fg("foxglove.Pose", "Position and orientation in the entity's frame", {
    "position": _fg_xyz("foxglove.Vector3", "Position, m"),
    "orientation": _fg("foxglove.Quaternion", "Orientation quaternion", {
        k: _fg_number(f"{k} value") for k in "xyzw"
    }),
})
_FG_SIZE = _fg_xyz("foxglove.Vector3", "Size along each axis, m")
_FG_POINT = _fg_xyz("foxglove.Point3", "A point, m", "coordinate position")
_FG_BOOL = {"type": "boolean"}
_FG_STRING = {"type": "string"}
_FG_INDICES = _fg_array({"type": "integer", "minimum": 0}, "Indices into points (optional)")
_FG_POSE_SIZE_COLOR = {"pose": _FG_POSE, "size": _FG_SIZE, "color": _FG_COLOR}

_FG_ENTITY = _fg(
    "foxglove.SceneEntity",
    "A visual element: primitives that share one frame of reference",
    {
        "timestamp": _fg_time("time", "Timestamp of the entity", 0),
        "frame_id": {**_FG_STRING, "description": "Frame of reference"},
        "id": {**_FG_STRING, "description": "Identifier, unique within the topic"},
        "lifetime": _fg_time("duration", "Time to display, zero for ever", None),
        "frame_locked": {**_FG_BOOL, "description": "Move with the frame after display"},
        "metadata": _fg_array(
            _fg("foxglove.KeyValuePair", "A key with its value", {"key": _FG_STRING, "value": _FG_STRING}),
            "Free-form metadata",
        ),
        "arrows": _fg_array(_fg("foxglove.ArrowPrimitive", "An arrow along the pose's x axis", {
            "pose": _FG_POSE,
            "shaft_length": _fg_number("Shaft length, m"),
            "shaft_diameter": _fg_number("Shaft diameter, m"),
            "head_length": _fg_number("Head length, m"),
            "head_diameter": _fg_number("Head diameter, m"),
            "color": _FG_COLOR,
        }), "Arrow primitives"),
        "cubes": _fg_array(_fg("foxglove.CubePrimitive", "A cuboid", _FG_POSE_SIZE_COLOR), "Cube primitives"),
        "spheres": _fg_array(
            _fg("foxglove.SpherePrimitive", "A sphere or ellipsoid", _FG_POSE_SIZE_COLOR), "Sphere primitives"
        ),
        "cylinders": _fg_array(_fg("foxglove.CylinderPrimitive", "A cylinder, cone or truncated cone", {
            "pose": _FG_POSE,
            "size": _FG_SIZE,
            "bottom_scale": _fg_number("Bottom face scale, 0-1"),
            "top_scale": _fg_number("Top face scale, 0-1"),
            "color": _FG_COLOR,
        }), "Cylinder primitives"),
        "lines": _fg_array(_fg("foxglove.LinePrimitive", "Points connected by lines", {
            "type": {
                "title": "foxglove.LineType",
                "description": "0 line strip, 1 line loop, 2 line list",
                "oneOf": [{"const": 0}, {"const": 1}, {"const": 2}],
            },
            "pose": _FG_POSE,
            "thickness": _fg_number("Line thickness, m (or px if scale invariant)"),
            "scale_invariant": {**_FG_BOOL, "description": "Thickness in screen pixels"},
            "points": _fg_array(_FG_POINT, "Points along the line"),
            "color": _FG_COLOR,
            "colors": _fg_array(_FG_COLOR, "Per-point colours (optional)"),
            "indices": _FG_INDICES,
        }), "Line primitives"),
        "triangles": _fg_array(_fg("foxglove.TriangleListPrimitive", "A set of triangles", {
            "pose": _FG_POSE,
            "points": _fg_array(_FG_POINT, "Vertices, three per triangle"),
            "color": _FG_COLOR,
            "colors": _fg_array(_FG_COLOR, "Per-vertex colours (optional)"),
            "indices": _FG_INDICES,
        }), "Triangle list primitives"),
        "texts": _fg_array(_fg("foxglove.TextPrimitive", "A text label", {
            "pose": _FG_POSE,
            "billboard": {**_FG_BOOL, "description": "Always face the camera"},
            "font_size": _fg_number("Font size, m (or px if scale invariant)"),
            "scale_invariant": {**_FG_BOOL, "description": "Font size in screen pixels"},
            "color": _FG_COLOR,
            "text": {**_FG_STRING, "description": "Text"},
        }), "Text primitives"),
        "models": _fg_array(_fg("foxglove.ModelPrimitive", "A 3D model from a URL or inline data", {
            "pose": _FG_POSE,
            "scale": _FG_SIZE,
            "color": _FG_COLOR,
            "override_color": {**_FG_BOOL, "description": "Use color instead of the model's own"},
            "url": {**_FG_STRING, "description": "Model URL"},
            "media_type": {**_FG_STRING, "description": "Media type of data"},
            "data": {**_FG_STRING, "contentEncoding": "base64", "description": "Inline model data"},
        }), "Model primitives"),
    },
)

SCHEMAS["foxglove.SceneUpdate"] = {
    "$schema": _DRAFT,
    **_fg("foxglove.SceneUpdate", "An update to the entities displayed in a 3D scene", {
        "deletions": _fg_array(
            _fg("foxglove.SceneEntityDeletion", "Removes previously published entities", {
                "timestamp": _fg_time("time", "Only matching entities older than this go", 0),
                "type": {
                    "title": "foxglove.SceneEntityDeletionType",
                    "description": "0 matching id, 1 all",
                    "oneOf": [{"const": 0}, {"const": 1}],
                },
                "id": {**_FG_STRING, "description": "Identifier to match (type 0)"},
            }),
            "Scene entities to delete",
        ),
        "entities": _fg_array(_FG_ENTITY, "Scene entities to add or replace"),
    }),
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
    SCENE: "foxglove.SceneUpdate",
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
        extra_topics: Mapping[str, dict] | None = None,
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
            self._ch_scene = channel(SCENE, SCENE)
            # topics beyond the contract (e.g. a flight's raw mocap frames), each with its schema
            self._ch_extra: dict[str, int] = {}
            for topic, schema in (extra_topics or {}).items():
                if topic in TOPIC_SCHEMAS or topic.startswith("/robots/"):
                    raise ValueError(f"extra topic {topic!r} would shadow a contract topic")
                name = str(schema.get("title") or topic)
                schema_id = self._mcap.register_schema(name, SCHEMA_ENCODING, orjson.dumps({"$schema": _DRAFT, **schema}))
                self._ch_extra[topic] = self._mcap.register_channel(topic, MESSAGE_ENCODING, schema_id, {})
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

    def message(self, topic: str, t_ns: int, message: Mapping[str, Any]) -> None:
        """A message on one of the `extra_topics` given to the constructor."""
        self._add(self._ch_extra[topic], t_ns, _dumps(message, _default_free, _OPT_FREE))

    def scene(self, t_ns: int, update: Mapping[str, Any]) -> None:
        """A foxglove.SceneUpdate message (see cabletrans_cli.scene) for Foxglove's 3D panel."""
        self._add(self._ch_scene, t_ns, _dumps(update, _default, _OPT))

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

