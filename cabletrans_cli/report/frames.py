"""MCAP logs -> one tidy pandas DataFrame per topic family, time `t` in seconds.

Frames (columns; units as in docs/log-format.md):
  payload     t, x, y, z, vx, vy, vz (a rigid payload's: and qx, qy, qz, qw)
  reference   t, x, y, z, vx, vy, vz, ax, ay, az
  state       t, robot, x, y, z, vx, vy, vz, qx, qy, qz, qw, wx, wy, wz
  command     t, robot, thrust, tau_x, tau_y, tau_z, f1, f2, f3, f4, mu_x, mu_y, mu_z
  allocation  t, robot, method, status, iterations, solve_time_us
  events      t, kind, detail

The allocation messages' `mu` (all n x 3 forces) is most of a large team's log and equals the
commands' `mu_desired` row by row, so it is skipped when the frames are built; a robot's own
row is decoded on demand (`Run.allocated_rows`), for logs without commands.

A frame is missing (None) when the log has no message of that family. Messages that are not
valid JSON are skipped and counted in `Run.notes`; missing or malformed fields read as NaN.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import orjson
import pandas as pd

from cabletrans_cli.config import AllocationMethod, TeamConfig, resolve
from cabletrans_cli.config import from_json as config_from_json
from cabletrans_cli.errors import InputError
from cabletrans_cli.log import EVENTS, PAYLOAD_REFERENCE, PAYLOAD_STATE, Log, read_log, robot_topic
from cabletrans_cli.spec import parse_spec

FAMILIES = ("payload", "reference", "state", "command", "actuation", "allocation", "view", "events")
XYZ = ("x", "y", "z")
VELOCITY = ("vx", "vy", "vz")
_MU = ("mu_x", "mu_y", "mu_z")


@dataclass
class Run:
    """One log, read into frames, with the resolved config it ran with (None when the log holds
    neither a config nor a spec that resolves; the metrics that need one are then n/a)."""

    path: Path
    metadata: dict[str, str]
    config: TeamConfig | None
    robots: list[str]
    truncated: bool
    frames: dict[str, pd.DataFrame | None]
    notes: list[str] = field(default_factory=list)
    label: str = ""
    cache: dict = field(default_factory=dict, repr=False)  # derived series, see metrics.py
    log: Log | None = field(default=None, repr=False)
    # s of the log's time where the reported part starts (a flight: its payload-controller
    # phase) and ends; frames hold that part only, their `t` counted from its start
    window: tuple[float, float] = (0.0, math.inf)
    damaged: str = ""  # what of the file failed its checks and was left out ("" when intact)

    def allocated_rows(self, robot: str) -> pd.DataFrame | None:
        """t, mu_x, mu_y, mu_z: the robot's own row of its allocation messages' mu."""
        if self.log is None or robot not in self.robots:
            return None
        index = self.robots.index(robot)
        return _within(_topic_frame(
            self.log, robot_topic(robot, "allocation"), [], lambda msgs: _columns(_MU, _own_rows(msgs, index))
        ), self.window)

    # -- what the run ran with ----------------------------------------------------------

    @property
    def name(self) -> str:
        return self.config.name if self.config is not None else self.path.stem

    @property
    def allocation(self) -> str:
        """min_norm, qp or what the log says (an AllocationMethod value when known)."""
        value = self.metadata.get("allocation") or (
            self.config.controller.allocation.value if self.config is not None else "unknown")
        try:
            return AllocationMethod.parse(value).value
        except ValueError:
            return str(value)

    @property
    def allocation_label(self) -> str:
        """The allocation as the command line and the report write it (min-norm, qp)."""
        try:
            return AllocationMethod.parse(self.allocation).label
        except ValueError:
            return self.allocation

    @property
    def auto_hyperplanes(self) -> bool:
        return self.config is not None and self.config.controller.qp.auto_hyperplanes

    @property
    def has_payload(self) -> bool:
        if self.config is not None:
            return self.config.has_payload
        return self.frames.get("payload") is not None

    @property
    def collision_distance(self) -> float | None:
        """m; None without a config."""
        return self.config.collision_distance if self.config is not None else None

    def _robot(self, robot: str):
        if self.config is None:
            return None
        return next((r for r in self.config.robots if r.name == robot), None)

    def max_motor_force(self, robot: str) -> float | None:
        """N; None without a config."""
        config = self._robot(robot)
        return config.model.max_motor_force if config is not None else None

    def hyperplanes(self, robot: str) -> list[tuple[np.ndarray, float]]:
        """(normal, offset) of robot's given hyperplanes n . mu + offset <= 0."""
        config = self._robot(robot)
        if config is None:
            return []
        return [(np.array(h.normal, dtype=float), float(h.offset)) for h in config.hyperplanes]

    @property
    def scope(self) -> str | None:
        """What part of the log is reported, when not all of it."""
        start, end = self.window
        if start == 0.0 and end == math.inf:
            return None
        length = f"{end - start:.1f} s" if math.isfinite(end) else "to the end of the log"
        return f"the payload controller's phase of the flight: {length} from {start:.1f} s, times from its start"

    @property
    def end_time(self) -> float:
        """Last logged time, s (0 for an empty log)."""
        ends = [float(f["t"].iloc[-1]) for family, f in self.frames.items()
                if f is not None and len(f) and family != "events"]
        return max(ends, default=0.0)


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


# ---------------------------------------------------------------------------------------------
# decoding


def _without_mu(data: bytes) -> bytes:
    # `mu` is the last field the writer puts in an allocation message; an unescaped ,"mu": can
    # only be a key, and the closing ]} says the array ends the message.
    at = data.rfind(b',"mu":')
    return data[:at] + b"}" if at > 0 and data.endswith(b"]}") else data


def _decode(log: Log, topic: str, notes: list[str], skip_mu: bool = False) -> tuple[np.ndarray, list[dict]]:
    """Times (s) and messages of a topic; one JSON parse for the whole topic when it is clean."""
    raw = log.raw(topic)
    if not raw:
        return np.empty(0), []
    if skip_mu:
        raw = [(t, _without_mu(data)) for t, data in raw]
    try:
        messages = orjson.loads(b"[" + b",".join([data for _, data in raw]) + b"]")
        times = [t for t, _ in raw]
        if len(messages) != len(raw) or not all(type(m) is dict for m in messages):
            raise ValueError  # a body that is not one JSON object: sort them out one by one
    except (orjson.JSONDecodeError, ValueError):
        times, messages, bad = [], [], 0
        for t, data in raw:
            try:
                message = orjson.loads(data)
            except orjson.JSONDecodeError:
                message = None
            if isinstance(message, dict):
                times.append(t)
                messages.append(message)
            else:
                bad += 1
        if bad:
            notes.append(f"{bad} message(s) on {topic} are not valid JSON objects and were skipped")
    return np.asarray(times, dtype=np.float64) / 1e9, messages  # float: any u64 log time converts


def _vectors(messages: list[dict], key: str, n: int) -> np.ndarray:
    """(N, n) float array of one vector field; NaN where it is missing or malformed."""
    try:
        array = np.array([m[key] for m in messages], dtype=float)
        if array.shape == (len(messages), n):
            return array
    except (KeyError, TypeError, ValueError):
        pass
    out = np.full((len(messages), n), np.nan)
    for k, m in enumerate(messages):
        value = m.get(key)
        if isinstance(value, list) and len(value) == n:
            out[k] = [_number(c) if _number(c) is not None else math.nan for c in value]
    return out


def _scalars(messages: list[dict], key: str) -> np.ndarray:
    try:
        return np.array([m[key] for m in messages], dtype=float)
    except (KeyError, TypeError, ValueError):
        return np.array([_nan_or(m.get(key)) for m in messages], dtype=float)


def _nan_or(value) -> float:
    number = _number(value)
    return number if number is not None else math.nan


def _strings(messages: list[dict], key: str) -> list[str]:
    return [str(m.get(key, "")) for m in messages]


def _own_rows(messages: list[dict], index: int) -> np.ndarray:
    """Row `index` of each message's mu (n x 3): the robot's own allocated force."""
    try:
        mu = np.array([m["mu"] for m in messages], dtype=float)
        if mu.ndim == 3 and mu.shape[1] > index and mu.shape[2] == 3:
            return mu[:, index, :]
    except (KeyError, TypeError, ValueError):
        pass
    out = np.full((len(messages), 3), np.nan)
    for k, m in enumerate(messages):
        mu = m.get("mu")
        if isinstance(mu, list) and len(mu) > index:
            row = mu[index]
            if isinstance(row, list) and len(row) == 3:
                out[k] = [_nan_or(c) for c in row]
    return out


def _columns(names, array: np.ndarray) -> dict:
    return {name: array[:, k] for k, name in enumerate(names)}


Columns = Callable[[list[dict]], dict]  # messages -> column name -> values


def _topic_frame(
    log: Log, topic: str, notes: list[str], columns: Columns, skip_mu: bool = False, **constant
) -> pd.DataFrame | None:
    """t, the constant columns, then columns(messages); None when the topic has no message."""
    t, msgs = _decode(log, topic, notes, skip_mu)
    if not msgs:
        return None
    return pd.DataFrame({"t": t, **constant, **columns(msgs)})


def _robots_frame(
    log: Log, robots: list[str], notes: list[str], kind: str, columns: Columns, skip_mu: bool = False
) -> pd.DataFrame | None:
    """Every robot's topic of a kind in one frame, with a robot column; None when all are empty."""
    pieces = [_topic_frame(log, robot_topic(r, kind), notes, columns, skip_mu, robot=r) for r in robots]
    pieces = [p for p in pieces if p is not None]
    return pd.concat(pieces, ignore_index=True) if pieces else None


def _position_velocity(msgs: list[dict]) -> dict:
    return {**_columns(XYZ, _vectors(msgs, "position", 3)), **_columns(VELOCITY, _vectors(msgs, "velocity", 3))}


def _payload_columns(msgs: list[dict]) -> dict:
    """Position and velocity, and a rigid payload's attitude (qx .. qw) where it is logged."""
    columns = _position_velocity(msgs)
    if any("orientation" in m for m in msgs[:1]):
        columns.update(_columns(("qx", "qy", "qz", "qw"), _vectors(msgs, "orientation", 4)))
    return columns


def _reference_columns(msgs: list[dict]) -> dict:
    return {**_position_velocity(msgs), **_columns(("ax", "ay", "az"), _vectors(msgs, "acceleration", 3))}


def _state_columns(msgs: list[dict]) -> dict:
    return {
        **_position_velocity(msgs),
        **_columns(("qx", "qy", "qz", "qw"), _vectors(msgs, "orientation", 4)),
        **_columns(("wx", "wy", "wz"), _vectors(msgs, "angular_velocity", 3)),
    }


def _view_columns(msgs: list[dict]) -> dict:
    return {
        **_position_velocity(msgs),
        **_columns(("px", "py", "pz"), _vectors(msgs, "payload_position", 3)),
        **_columns(("pvx", "pvy", "pvz"), _vectors(msgs, "payload_velocity", 3)),
        "frame_time": _scalars(msgs, "frame_time"),
    }


def _command_columns(msgs: list[dict]) -> dict:
    return {
        "thrust": _scalars(msgs, "thrust"),
        **_columns(("tau_x", "tau_y", "tau_z"), _vectors(msgs, "torque", 3)),
        **_columns(("f1", "f2", "f3", "f4"), _vectors(msgs, "motor_forces", 4)),
        **_columns(_MU, _vectors(msgs, "mu_desired", 3)),
    }


def _actuation_columns(msgs: list[dict]) -> dict:
    return {
        "thrust": _scalars(msgs, "thrust"),
        **_columns(("f1", "f2", "f3", "f4"), _vectors(msgs, "motor_forces", 4)),
    }


def _allocation_columns(msgs: list[dict]) -> dict:
    return {
        "method": _strings(msgs, "method"),
        "status": _strings(msgs, "status"),
        "iterations": _scalars(msgs, "iterations"),
        "solve_time_us": _scalars(msgs, "solve_time_us"),
    }


def _event_columns(msgs: list[dict]) -> dict:
    details = [m.get("detail") if isinstance(m.get("detail"), dict) else {} for m in msgs]
    return {"kind": _strings(msgs, "kind"), "detail": details}


def _config(log: Log, notes: list[str]) -> TeamConfig | None:
    """The config the run was logged with; for a log written before logs carried one, its spec
    resolved as the simulator would."""
    text = log.metadata.get("config")
    if text:
        try:
            return config_from_json(text)
        except ValueError as exc:
            notes.append(f"the config in the log's metadata is unreadable ({exc}): metrics that need it are n/a")
            return None
    spec = log.metadata.get("spec")
    if not spec:
        notes.append("the log has neither a config nor a spec in its metadata: metrics that need them are n/a")
        return None
    try:
        return resolve(parse_spec(spec, source="the log's spec"))
    except InputError as exc:
        notes.append(f"the spec in the log's metadata does not validate ({exc}): metrics that need it are n/a")
        return None


def load_run(path: str | Path) -> Run:
    """Read one log; InputError if it cannot be read or holds no message at all."""
    log = read_log(path)
    notes: list[str] = []
    if log.truncated:
        notes.append("the file is truncated (the run was cut short while writing); the intact part is used")
    if log.damaged:
        notes.append(f"the file is damaged: {log.damaged}")
    if not any(log.raw(topic) for topic in log.topics()):
        cut = " (it is cut off before its first complete chunk)" if log.truncated else ""
        raise InputError(f"The log file {log.path} has no messages to report on{cut}.")
    robots = list(log.robots)
    events = _topic_frame(log, EVENTS, notes, _event_columns)
    window = _window(log.metadata.get("mode"), events, notes)
    frames = {
        "payload": _topic_frame(log, PAYLOAD_STATE, notes, _payload_columns),
        "reference": _topic_frame(log, PAYLOAD_REFERENCE, notes, _reference_columns),
        "state": _robots_frame(log, robots, notes, "state", _state_columns),
        "command": _robots_frame(log, robots, notes, "command", _command_columns),
        "actuation": _robots_frame(log, robots, notes, "actuation", _actuation_columns),
        "allocation": _robots_frame(log, robots, notes, "allocation", _allocation_columns, skip_mu=True),
        "view": _robots_frame(log, robots, notes, "view", _view_columns),
    }
    frames = {family: _within(frame, window) for family, frame in frames.items()}
    if events is not None:  # every event is kept (the exit, the faults), on the same clock
        events = events.assign(t=events["t"] - window[0])
    frames["events"] = events
    return Run(Path(path), dict(log.metadata), _config(log, notes), robots, log.truncated, frames, notes, log=log,
               window=window, damaged=log.damaged)


# a flight's part on the payload controller: from the track phase to the switch back (or the
# landing after a fault)
_PAYLOAD_PHASE_START = "track"
_PAYLOAD_PHASE_ENDS = ("switch_back", "abort_landing")


def flight_timeline(run: "Run") -> tuple[list[tuple[str, float]], dict[str, tuple[np.ndarray, np.ndarray]]] | None:
    """A flight's whole log, not only its reported window: its phases as (name, start s) and
    the height over time of every body (robot names, "payload"); None for a log without
    phases. Times are the log's."""
    events = run.frames.get("events")
    if run.log is None or events is None:
        return None
    phases = events[events["kind"] == "phase"]
    if phases.empty:
        return None
    start = run.window[0]
    named = [(d.get("phase", "?"), float(t) + start) for d, t in zip(phases["detail"], phases["t"])]
    heights = {}
    for name, topic in [("payload", PAYLOAD_STATE)] + [(r, robot_topic(r, "state")) for r in run.robots]:
        t, msgs = _decode(run.log, topic, [])
        if msgs:
            heights[name] = (t, _vectors(msgs, "position", 3)[:, 2])
    return named, heights


def _window(mode: str | None, events: pd.DataFrame | None, notes: list[str]) -> tuple[float, float]:
    """The part of the log the report is about: all of it, but for a flight (flown, or a
    simulation flown by the flight procedure: its log has phases) its hover or trajectory on
    the payload controller (takeoff and landing are not what the metrics mean)."""
    if events is None:
        return (0.0, math.inf)
    phases = events[events["kind"] == "phase"]
    if mode != "flight" and phases.empty:
        return (0.0, math.inf)
    names = [d.get("phase") for d in phases["detail"]]
    times = phases["t"].to_list()
    if _PAYLOAD_PHASE_START not in names:
        notes.append("the flight never reached the payload controller's track phase: all of the log is reported")
        return (0.0, math.inf)
    start = times[names.index(_PAYLOAD_PHASE_START)]
    ends = [t for name, t in zip(names, times) if name in _PAYLOAD_PHASE_ENDS and t > start]
    end = min(ends, default=math.inf)
    return (start, end)


def _within(frame: pd.DataFrame | None, window: tuple[float, float]) -> pd.DataFrame | None:
    """The rows of the window, t counted from its start (None when none)."""
    start, end = window
    if frame is None or (start == 0.0 and end == math.inf):
        return frame
    rows = frame[(frame["t"] >= start) & (frame["t"] < end)]
    return rows.assign(t=rows["t"] - start).reset_index(drop=True) if len(rows) else None
