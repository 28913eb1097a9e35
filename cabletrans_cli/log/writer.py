"""LogWriter: one run to an MCAP file, in zstd chunks flushed as they complete, Ctrl-C safe.

The records are written by the Foxglove SDK's native MCAP writer: each log call is one call
into compiled code, so it costs about half a microsecond, several threads may share a writer,
and Ctrl-C (which Python raises between bytecodes, never inside such a call) cannot cut a
record in half.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Mapping

import foxglove
import orjson
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from cabletrans_cli import __version__
from cabletrans_cli.config import TeamConfig
from cabletrans_cli.config import to_json as config_to_json
from cabletrans_cli.errors import InputError
from cabletrans_cli.log.schemas import (
    JSON_SCHEMA_DRAFT,
    EVENTS,
    MESSAGE_ENCODING,
    METADATA_NAME,
    MODES,
    PAYLOAD_REFERENCE,
    PAYLOAD_STATE,
    SCENE,
    SCHEMA_ENCODING,
    SCHEMAS,
    SUMMARY,
    TOPIC_SCHEMAS,
    robot_topic,
)

_OPT = orjson.OPT_SERIALIZE_NUMPY
_OPT_FREE = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS
_dumps = orjson.dumps
_monotonic = time.monotonic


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
    arrays of floats. Several threads may log to one writer.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        config: TeamConfig,
        mode: str,
        extra_metadata: Mapping[str, str] | None = None,
        extra_topics: Mapping[str, dict] | None = None,
        chunk_bytes: int = 512 * 1024,
        flush_interval_s: float = 1.0,
        fsync: bool | None = None,
    ):
        """`config` is the run's resolved config: written with its spec text into the metadata
        record, it names the robots, the allocation and the implementation."""
        robots = config.robot_names  # unique, and fit topic names: the spec makes sure
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")

        metadata = {
            "spec": config.spec_yaml,
            "config": config_to_json(config),
            "version": __version__,
            "mode": mode,
            "allocation": config.controller.allocation.value,
            "implementation": config.controller.implementation.value,
            "robots": orjson.dumps(robots).decode(),
        }
        for key, value in (extra_metadata or {}).items():
            if key in metadata:
                raise ValueError(f"extra metadata key {key!r} is reserved")
            metadata[str(key)] = _text(value)
        for topic in extra_topics or {}:
            if topic in TOPIC_SCHEMAS or topic.startswith("/robots/"):
                raise ValueError(f"extra topic {topic!r} would shadow a contract topic")

        self.path = Path(path)
        self.robots = robots
        self._flush_interval = flush_interval_s
        self._closed = False
        # A simulated run is cheap to repeat; a flight's data is worth an fsync per chunk.
        fsync = (mode != "sim") if fsync is None else fsync

        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # a context of its own: this run's channels go to this file only
            self._context = foxglove.Context()
            options = MCAPWriteOptions(
                compression=MCAPCompression.Zstd,
                compression_level=1,  # zstd's fastest: half the default's time, and no larger on these logs
                chunk_size=chunk_bytes,
                compression_threads=0,  # compress in the calling thread: runs go in parallel instead
                profile="",
            )
            self._mcap = foxglove.open_mcap(
                self.path, allow_overwrite=True, context=self._context, writer_options=options
            )
            # fsync needs a descriptor; the writer's own is inside the compiled code
            self._sync_fd = os.open(self.path, os.O_RDONLY) if fsync else None
        except (OSError, RuntimeError) as exc:
            raise InputError(f"Cannot write the log file {self.path}: {getattr(exc, 'strerror', None) or exc}.") from exc

        try:
            self._mcap.write_metadata(METADATA_NAME, metadata)
            schemas = {
                name: foxglove.Schema(name=name, encoding=SCHEMA_ENCODING, data=orjson.dumps(schema))
                for name, schema in SCHEMAS.items()
            }

            def channel(topic: str, schema: foxglove.Schema, meta: dict[str, str] | None = None):
                # the context's own constructor: a foxglove.Channel would also enter a
                # process-wide registry that outlives the file (thousands of runs in a sweep)
                base = self._context._create_channel(
                    topic, message_encoding=MESSAGE_ENCODING, schema=schema, metadata=meta or {}
                )
                return base.log

            def contract(topic: str, family: str, meta: dict[str, str] | None = None):
                return channel(topic, schemas[TOPIC_SCHEMAS[family]], meta)

            self._ch_payload_state = contract(PAYLOAD_STATE, PAYLOAD_STATE)
            self._ch_payload_reference = contract(PAYLOAD_REFERENCE, PAYLOAD_REFERENCE)
            # Per-robot channels in lists indexed by robot index: one lookup per message.
            self._ch_state, self._ch_command, self._ch_allocation = [], [], []
            self._ch_actuation, self._ch_cable = [], []
            for r in robots:
                meta = {"robot": r}
                self._ch_state.append(contract(robot_topic(r, "state"), "/robots/<robot>/state", meta))
                self._ch_command.append(contract(robot_topic(r, "command"), "/robots/<robot>/command", meta))
                self._ch_allocation.append(contract(robot_topic(r, "allocation"), "/robots/<robot>/allocation", meta))
                self._ch_actuation.append(contract(robot_topic(r, "actuation"), "/robots/<robot>/actuation", meta))
                self._ch_cable.append(contract(robot_topic(r, "cable"), "/robots/<robot>/cable", meta))
            # what each controller knows: only with sensing (without, it is the true state)
            self._ch_view = [contract(robot_topic(r, "view"), "/robots/<robot>/view", {"robot": r})
                             for r in robots] if config.sensing is not None else []
            self._ch_events = contract(EVENTS, EVENTS)
            self._ch_summary = contract(SUMMARY, SUMMARY)
            self._ch_scene = contract(SCENE, SCENE)
            # topics beyond the contract (e.g. a flight's raw mocap frames), each with its schema
            self._ch_extra = {}
            for topic, schema in (extra_topics or {}).items():
                name = str(schema.get("title") or topic)
                data = orjson.dumps({"$schema": JSON_SCHEMA_DRAFT, **schema})
                self._ch_extra[topic] = channel(topic, foxglove.Schema(name=name, encoding=SCHEMA_ENCODING, data=data))
            self._flush_chunk()
        except BaseException:
            self._finish()
            raise
        self._flush_deadline = _monotonic() + flush_interval_s

    # -- topics ---------------------------------------------------------------------------

    def payload_state(self, t_ns: int, position, velocity, orientation=None, angular_velocity=None) -> None:
        """orientation (quaternion, body to world) and angular_velocity (rad/s, body frame): a
        rigid payload's."""
        message = {"position": position, "velocity": velocity}
        if orientation is not None:
            message["orientation"], message["angular_velocity"] = orientation, angular_velocity
        self._add(self._ch_payload_state, t_ns, _dumps(message, _default, _OPT))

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

    def robot_actuation(self, t_ns: int, robot_index: int, thrust, torque, motor_forces) -> None:
        self._add(
            self._ch_actuation[robot_index],
            t_ns,
            _dumps({"thrust": thrust, "torque": torque, "motor_forces": motor_forces}, _default, _OPT),
        )

    def robot_view(self, t_ns: int, robot_index: int, measurement, frame_time: float) -> None:
        """A control.interface.Measurement (sensing: what the controller got) and the capture
        time (s) of the frame behind it."""
        robot, payload = measurement.robot, measurement.payload
        view = {
            "position": robot.position,
            "velocity": robot.velocity,
            "orientation": robot.attitude,
            "angular_velocity": robot.body_rate,
            "frame_time": frame_time,
        }
        if payload is not None:
            view["payload_position"], view["payload_velocity"] = payload.position, payload.velocity
        self._add(self._ch_view[robot_index], t_ns, _dumps(view, _default, _OPT))

    def cable(self, t_ns: int, robot_index: int, tension: float, taut: bool) -> None:
        self._add(self._ch_cable[robot_index], t_ns, _dumps({"tension": tension, "taut": taut}, _default, _OPT))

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

    def _add(self, log, t_ns: int, data: bytes) -> None:
        log(data, t_ns)  # publish time = log time
        if _monotonic() >= self._flush_deadline:
            self._flush_chunk()

    def _flush_chunk(self) -> None:
        self._flush_deadline = _monotonic() + self._flush_interval
        self._mcap.flush()  # finishes the chunk and hands it to the operating system
        if self._sync_fd is not None:
            os.fsync(self._sync_fd)

    def flush(self) -> None:
        """Write out the chunk in progress now (normally done every `chunk_bytes` or second)."""
        if not self._closed:
            self._flush_chunk()

    def close(self) -> None:
        """Finish the file (last chunk, summary section, footer). Safe to call more than once."""
        if not self._closed:
            self._finish()

    def _finish(self) -> None:
        try:
            self._mcap.close()
            if self._sync_fd is not None:
                os.fsync(self._sync_fd)
        finally:
            self._closed = True
            if self._sync_fd is not None:
                os.close(self._sync_fd)
                self._sync_fd = None

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()
