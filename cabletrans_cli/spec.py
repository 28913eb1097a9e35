"""Experiment spec: YAML text -> validated, typed, immutable `Experiment`.

Every user-facing problem surfaces as one `InputError` sentence naming the file and the
field path (``robots[1].cable.length: must be greater than 0 (got 0)``). Units are SI unless a
field says otherwise; docs/spec.md is the field reference.
"""

from __future__ import annotations

import csv
import math
import os
import re
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from .errors import InputError

__all__ = [
    "AttitudeGains",
    "Cable",
    "CableAngles",
    "CableGains",
    "ControllerConfig",
    "CsvReference",
    "Experiment",
    "Figure8Reference",
    "Gains",
    "Ground",
    "HalfSpace",
    "HoverReference",
    "Payload",
    "PayloadGains",
    "PositionGains",
    "QpConfig",
    "Reference",
    "Robot",
    "Waypoint",
    "WaypointsReference",
    "CSV_COLUMNS",
    "load_csv_trajectory",
    "load_spec",
    "FlightConfig",
    "MocapConfig",
    "parse_spec",
    "with_overrides",
]

Vec = tuple[float, float, float]
CSV_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
_REFERENCE_TYPES = ("hover", "waypoints", "figure8", "csv")
# Guards against alias bombs and pathological nesting before pydantic walks the data.
_MAX_DEPTH = 50
_MAX_NODES = 200_000


class _Problem(ValueError):
    """A validation problem whose field path is relative to where it was raised."""

    def __init__(self, message: str, path: str = ""):
        super().__init__(message)
        self.message = message
        self.path = path


# ---------------------------------------------------------------------------------------------
# value formatting and scalar validators


def _show(value: Any) -> str:
    """Short YAML-flavoured rendering of a user value for error messages."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isfinite(value) and value.is_integer() and abs(value) < 1e15:
            return str(int(value))
        return repr(value)
    if isinstance(value, int):
        return str(value) if abs(value) < 10**30 else "a huge integer"
    if isinstance(value, str):
        return repr(value if len(value) <= 40 else value[:37] + "...")
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"a {type(value).__name__}"


def _number(value: Any) -> float:
    # bools are ints in Python, but `duration: true` is certainly a mistake
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Problem(f"expected a number (got {_show(value)})")
    try:
        result = float(value)
    except OverflowError:
        raise _Problem("must be a finite number (got a huge integer)") from None
    if not math.isfinite(result):
        raise _Problem(f"must be a finite number (got {_show(value)})")
    return result


def _whole(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _Problem(f"expected a whole number (got {_show(value)})")
    return value


def _triple(value: Any) -> Any:
    if isinstance(value, (list, tuple)) and len(value) == 3:
        return tuple(value)
    raise _Problem(f"expected a list of 3 numbers (got {_show(value)})")


def _gain(value: Any) -> Any:
    # a scalar gain applies to x, y and z alike
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (value, value, value)
    if isinstance(value, (list, tuple)) and len(value) == 3:
        return tuple(value)
    raise _Problem(f"expected a number or a list of 3 numbers (got {_show(value)})")


def _pair(value: Any) -> Any:
    if isinstance(value, (list, tuple)) and len(value) == 2:
        return tuple(value)
    raise _Problem(f"expected a list of 2 numbers (got {_show(value)})")


def _text(value: Any) -> str:
    if not isinstance(value, str):
        raise _Problem(f"expected a string (got {_show(value)})")
    if not value.strip():
        raise _Problem("must not be empty")
    return value


_ROBOT_NAME = re.compile(r"[A-Za-z0-9_-]+")


def _robot_name(value: Any) -> str:
    value = _text(value)
    if not _ROBOT_NAME.fullmatch(value):
        raise _Problem(f"must contain only letters, digits, '_' and '-' (got {_show(value)})")
    return value


def _choice(*options: str):
    def check(value: Any) -> str:
        # "min-norm" and "min_norm" both read naturally; store the underscore form
        if isinstance(value, str) and value.replace("-", "_") in options:
            return value.replace("-", "_")
        raise _Problem(f"expected one of: {', '.join(options)} (got {_show(value)})")

    return BeforeValidator(check)


Num = Annotated[float, BeforeValidator(_number)]
Positive = Annotated[float, BeforeValidator(_number), Field(gt=0)]
NonNegative = Annotated[float, BeforeValidator(_number), Field(ge=0)]
Vec3 = Annotated[tuple[Num, Num, Num], BeforeValidator(_triple)]
PositiveVec3 = Annotated[tuple[Positive, Positive, Positive], BeforeValidator(_triple)]
Gain3 = Annotated[tuple[NonNegative, NonNegative, NonNegative], BeforeValidator(_gain)]
Text = Annotated[str, BeforeValidator(_text)]

_ZERO: Vec = (0.0, 0.0, 0.0)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# ---------------------------------------------------------------------------------------------
# world, payload, robots


class Ground(_Model):
    height: Num = 0.0  # m, world z of the horizontal ground plane


class Payload(_Model):
    mass: Positive  # kg
    position: Vec3 = _ZERO  # m
    velocity: Vec3 = _ZERO  # m/s


class CableAngles(_Model):
    """Robot placement seen from the payload; only an input form, stored as a direction."""

    from_vertical: Annotated[float, BeforeValidator(_number), Field(ge=0, lt=90)]  # deg
    azimuth: Num = 0.0  # deg, from +x toward +y


def _direction_from_angles(angles: CableAngles) -> Vec:
    fv = math.radians(angles.from_vertical)
    az = math.radians(angles.azimuth)
    up = (math.sin(fv) * math.cos(az), math.sin(fv) * math.sin(az), math.cos(fv))
    # snap rounding noise (cos 90 deg) so dumps read 0.0 instead of -3.5e-17
    return tuple(0.0 if abs(c) < 1e-15 else -c for c in up)  # type: ignore[return-value]


class Cable(_Model):
    length: Positive  # m
    # unit vector from the robot to the payload (q_i), resolved from `angles` if given that way
    direction: Vec3 = (0.0, 0.0, -1.0)

    @model_validator(mode="before")
    @classmethod
    def _angles_to_direction(cls, data: Any) -> Any:
        if not isinstance(data, dict) or "angles" not in data:
            return data
        if "direction" in data:
            raise _Problem("give either direction or angles, not both")
        try:
            angles = CableAngles.model_validate(data["angles"])
        except ValidationError as exc:
            path, message = _describe(exc.errors()[0])
            raise _Problem(message, _join("angles", path)) from None
        rest = {k: v for k, v in data.items() if k != "angles"}
        rest["direction"] = _direction_from_angles(angles)
        return rest

    @field_validator("direction")
    @classmethod
    def _unit(cls, value: Vec) -> Vec:
        norm = math.sqrt(sum(c * c for c in value))
        if not abs(norm - 1.0) <= 1e-3:
            raise _Problem(f"must be a unit vector (norm {norm:.4g})")
        # leave already-unit vectors bit-identical so dump -> load round-trips exactly
        if abs(norm - 1.0) > 1e-12:
            value = tuple(c / norm for c in value)  # type: ignore[assignment]
        return value


class HalfSpace(_Model):
    """n . mu + offset <= 0 on the robot's cable force mu (N), seed Eq. 9."""

    normal: Vec3
    offset: Num = 0.0  # N (scaled with the normal)

    @field_validator("normal")
    @classmethod
    def _nonzero(cls, value: Vec) -> Vec:
        if not math.sqrt(sum(c * c for c in value)) > 0.0:
            raise _Problem("must not be the zero vector")
        return value


class Robot(_Model):
    name: Annotated[str, BeforeValidator(_robot_name)]
    uri: Optional[Text] = None  # e.g. radio://0/80/2M/E7E7E7E701
    mass: Positive = 0.034  # kg, Crazyflie 2.1
    inertia: PositiveVec3 = (16.571710e-6, 16.655602e-6, 29.261652e-6)  # kg m^2, diagonal
    arm_length: Positive = 0.046  # m, motor distance from the centre (x configuration)
    torque_thrust_ratio: Positive = 0.006  # m
    max_motor_force: Positive = 0.12  # N, per motor
    # m; only without a payload (None with one), filled with [0, 0, 0] by Experiment
    position: Optional[Vec3] = None
    cable: Optional[Cable] = None  # required with a payload, forbidden without
    # half-spaces on this robot's cable force, used by `allocation: qp` (with either setting
    # of controller.qp.hyperplanes)
    hyperplanes: tuple[HalfSpace, ...] = ()


# ---------------------------------------------------------------------------------------------
# controller


class PayloadGains(_Model):
    # Stiffer in z: with the reference acceleration in u_par, the robots' masses join the
    # payload's vertical inertia, so the vertical loop sees only m0 / (m0 + sum m_i cos^2) of it.
    kp: Gain3 = (10.0, 10.0, 40.0)  # 1/s^2 (times payload mass)
    kd: Gain3 = (7.0, 7.0, 25.0)  # 1/s
    ki: Gain3 = _ZERO  # 1/s^3


class CableGains(_Model):
    kq: Gain3 = (20.0, 20.0, 20.0)  # 1/s^2
    kw: Gain3 = (10.0, 10.0, 10.0)  # 1/s


class PositionGains(_Model):
    kp: Gain3 = (7.0, 7.0, 7.0)  # 1/s^2 (times robot mass)
    kd: Gain3 = (4.0, 4.0, 4.0)  # 1/s
    ki: Gain3 = _ZERO  # 1/s^3


class AttitudeGains(_Model):
    kr: Gain3 = (0.01, 0.01, 0.01)  # N m/rad
    komega: Gain3 = (0.001, 0.001, 0.002)  # N m s/rad


class Gains(_Model):
    payload: PayloadGains = PayloadGains()
    cable: CableGains = CableGains()
    position: PositionGains = PositionGains()
    attitude: AttitudeGains = AttitudeGains()


class QpConfig(_Model):
    """Options of the QP allocation; the defaults give the seed's plain QP (Eq. 9)."""

    # given: only each robot's `hyperplanes`; auto: those plus a separating half-space for
    # every pair of robots, recomputed each tick
    hyperplanes: Annotated[Literal["given", "auto"], _choice("given", "auto")] = "given"
    # deg; how far past the bisecting plane each robot's cable must lean (auto hyperplanes),
    # measured in the plane of the payload force and the pair. Default:
    # asin(collision_distance / shortest cable): pairs stay 2 collision distances * cos(tilt)
    # apart, tilt being the cables' angle from the payload force.
    safety_angle: Optional[Annotated[float, BeforeValidator(_number), Field(gt=0, lt=90)]] = None
    smoothing: NonNegative = 0.0  # lambda of lambda |mu - mu_previous|^2, dimensionless
    max_tension: Optional[Positive] = None  # N, per cable
    max_weight_share: Optional[Annotated[float, BeforeValidator(_number), Field(gt=0, le=1)]] = None
    tolerance: Positive = 1e-7  # N, solver tolerance (absolute and relative)
    max_iterations: Annotated[int, BeforeValidator(_whole), Field(ge=1)] = 4000


class ControllerConfig(_Model):
    # python: the reference controller in cabletrans_cli.control; firmware: the C code in
    # firmware/ (float32, what the Crazyflie runs), called through its Python bindings
    implementation: Annotated[Literal["python", "firmware"], _choice("python", "firmware")] = "python"
    allocation: Annotated[Literal["min_norm", "qp"], _choice("min_norm", "qp")] = "min_norm"
    payload_acceleration: Annotated[
        Literal["reference", "zero", "estimated"], _choice("reference", "zero", "estimated")
    ] = "reference"
    gains: Gains = Gains()
    qp: QpConfig = QpConfig()


# ---------------------------------------------------------------------------------------------
# references


class HoverReference(_Model):
    type: Literal["hover"]
    position: Vec3 = _ZERO  # m
    yaw: Num = 0.0  # rad


class Waypoint(_Model):
    time: NonNegative  # s
    position: Vec3  # m


class WaypointsReference(_Model):
    type: Literal["waypoints"]
    waypoints: tuple[Waypoint, ...]
    yaw: Num = 0.0  # rad

    @field_validator("waypoints")
    @classmethod
    def _times(cls, points: tuple[Waypoint, ...]) -> tuple[Waypoint, ...]:
        if len(points) < 2:
            raise _Problem(f"at least 2 waypoints are required (got {len(points)})")
        if points[0].time != 0.0:
            got = _show(points[0].time)
            raise _Problem(f"the first waypoint must be at time 0 (got {got})", "[0].time")
        for k in range(1, len(points)):
            if not points[k].time > points[k - 1].time:
                raise _Problem(
                    f"must be greater than the previous waypoint's time "
                    f"{_show(points[k - 1].time)} (got {_show(points[k].time)})",
                    f"[{k}].time",
                )
        return points


class Figure8Reference(_Model):
    type: Literal["figure8"]
    center: Vec3 = _ZERO  # m
    # m, half-widths along x and y
    amplitude: Annotated[tuple[NonNegative, NonNegative], BeforeValidator(_pair)] = (1.0, 0.5)
    period: Positive = 8.0  # s
    ramp: NonNegative = 2.0  # s, smooth start
    yaw: Num = 0.0  # rad


def _read_csv(path: Path) -> list[tuple[float, ...]]:
    """Rows of CSV_COLUMNS (in that order); raises _Problem naming the defect."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            lines = list(csv.reader(handle))
    except (OSError, ValueError) as exc:  # ValueError: undecodable text, NUL in the path
        reason = getattr(exc, "strerror", None) or "not a readable text file"
        raise _Problem(f"cannot read {str(path)!r}: {reason}") from None
    except csv.Error as exc:
        raise _Problem(f"{path.name}: malformed CSV ({exc})") from None
    numbered = [(i + 1, row) for i, row in enumerate(lines) if any(cell.strip() for cell in row)]
    if not numbered:
        raise _Problem(f"{path.name} is empty")
    _, header = numbered[0]
    names = [cell.strip() for cell in header]
    missing = [c for c in CSV_COLUMNS if c not in names]
    if missing:
        raise _Problem(f"{path.name}: header lacks column(s) {', '.join(missing)}")
    index = [names.index(c) for c in CSV_COLUMNS]
    rows: list[tuple[float, ...]] = []
    for line, row in numbered[1:]:
        if len(row) != len(names):
            raise _Problem(f"{path.name} line {line}: expected {len(names)} values (got {len(row)})")
        values = []
        for column, i in zip(CSV_COLUMNS, index):
            try:
                v = float(row[i])
            except ValueError:
                raise _Problem(
                    f"{path.name} line {line}: {column} is not a number (got {_show(row[i].strip())})"
                ) from None
            if not math.isfinite(v):
                raise _Problem(f"{path.name} line {line}: {column} is not finite")
            values.append(v)
        if rows and not values[0] > rows[-1][0]:
            raise _Problem(
                f"{path.name} line {line}: t must be strictly increasing "
                f"({_show(values[0])} after {_show(rows[-1][0])})"
            )
        rows.append(tuple(values))
    if len(rows) < 2:
        raise _Problem(f"{path.name}: at least 2 data rows are required (got {len(rows)})")
    return rows


def load_csv_trajectory(path: str | os.PathLike):
    """The CSV trajectory as a float array of shape (N, 10), columns CSV_COLUMNS."""
    import numpy as np

    try:
        return np.array(_read_csv(Path(path)), dtype=float)
    except _Problem as exc:
        raise InputError(_one_line(exc.message)) from None


class CsvReference(_Model):
    type: Literal["csv"]
    # absolute after validation; relative paths are taken from the spec file's folder
    file: Annotated[Path, BeforeValidator(_text)]
    yaw: Num = 0.0  # rad

    @field_validator("file")
    @classmethod
    def _readable(cls, value: Path, info: ValidationInfo) -> Path:
        base = (info.context or {}).get("base_dir") or Path.cwd()
        try:
            resolved = Path(os.path.abspath(Path(base) / value))
        except ValueError:  # e.g. an embedded NUL
            raise _Problem(f"cannot read {str(value)!r}: not a valid path") from None
        _read_csv(resolved)
        return resolved

    def table(self):
        """The trajectory rows as an (N, 10) array, columns CSV_COLUMNS."""
        return load_csv_trajectory(self.file)


Reference = Annotated[
    Union[HoverReference, WaypointsReference, Figure8Reference, CsvReference],
    Field(discriminator="type"),
]



# ---------------------------------------------------------------------------------------------
# flight (`cabletrans fly`; docs/flight.md)

MOCAP_TYPES = (
    "sitl", "mock", "vicon", "optitrack", "optitrack_closed_source", "qualisys", "vrpn", "nokov",
    "motionanalysis", "fzmotion",
)
_LOCAL_HOSTS = ("127.0.0.1", "localhost")


def _port(value: Any) -> int:
    value = _whole(value)
    if not 1 <= value <= 65535:
        raise _Problem(f"must be a UDP port from 1 to 65535 (got {_show(value)})")
    return value


def _controller_number(value: Any) -> int:
    value = _whole(value)
    if not 0 <= value <= 6:
        raise _Problem(f"must be a stabilizer.controller value from 0 to 6 (got {_show(value)})")
    return value


def _string_map(value: Any) -> Any:
    # motioncapture takes its settings as strings; numbers are written out for convenience
    if not isinstance(value, dict):
        raise _Problem(f"expected a mapping of names to values (got {_show(value)})")
    out = {}
    for key, item in value.items():
        if isinstance(item, bool):
            item = "true" if item else "false"
        elif isinstance(item, (int, float)):
            item = str(item)
        elif not isinstance(item, str):
            raise _Problem(f"expected a string or a number (got {_show(item)})", _part(key))
        out[key] = item
    return out


Port = Annotated[int, BeforeValidator(_port)]
ControllerNumber = Annotated[int, BeforeValidator(_controller_number)]


class MocapBodies(_Model):
    # robot name -> rigid-body name in the mocap system; robots not listed use their own name
    robots: dict[str, Text] = {}
    payload: Text = "payload"


class MocapConfig(_Model):
    type: Annotated[str, _choice(*MOCAP_TYPES)]
    host: Optional[Text] = None  # the mocap server (motioncapture's hostname); sitl: 127.0.0.1
    port: Optional[Port] = None  # sitl only: the stream's UDP port, default first robot's port - 1
    options: Annotated[dict[str, str], BeforeValidator(_string_map)] = {}  # more motioncapture settings
    bodies: MocapBodies = MocapBodies()
    payload_id: Annotated[int, BeforeValidator(_whole), Field(ge=1, le=255)] = 255  # packed-position id
    rate: Annotated[float, BeforeValidator(_number), Field(gt=0, le=500)] = 100.0  # Hz, to each robot
    max_gap: Positive = 0.2  # s without a complete frame in flight: land

    @model_validator(mode="after")
    def _sitl_is_local(self) -> "MocapConfig":
        if self.type == "sitl" and self.host is not None and self.host not in _LOCAL_HOSTS:
            raise _Problem(f"the SITL's stream is only served on 127.0.0.1 (got {_show(self.host)})", "host")
        if self.type != "sitl" and self.port is not None:
            raise _Problem("only used with type sitl (give other systems' ports in options)", "port")
        return self


class TakeoffConfig(_Model):
    duration: Positive = 3.0  # s, from where the robots stand to the formation


class TautConfig(_Model):
    tolerance: Positive = 0.05  # m, |robot - payload| within this of the cable length
    hold: NonNegative = 1.0  # s every cable must stay taut before the switch
    timeout: Positive = 10.0  # s to get there, else land


class LandConfig(_Model):
    height: Optional[Num] = None  # m, world z the robots land at; default ground.height or 0
    speed: Positive = 0.3  # m/s, sets the high-level land's duration


class FlightTimeouts(_Model):
    connect: Positive = 10.0  # s per robot for the link and its TOCs
    params: Positive = 10.0  # s for the parameter upload and its read-back
    link: Positive = 0.5  # s without any packet from a robot in flight: its link is lost
    mocap: Positive = 3.0  # s for the first complete frame in preflight


class FlightConfig(_Model):
    mocap: MocapConfig
    battery_min: Positive = 3.7  # V, pm.vbat of every robot before takeoff
    battery_land: Positive = 3.2  # V, in flight (under load): below it the team lands
    setpoint_rate: Annotated[float, BeforeValidator(_number), Field(ge=10, le=200)] = 50.0  # Hz
    log_rate: Annotated[float, BeforeValidator(_number), Field(ge=1, le=100)] = 50.0  # Hz, state blocks
    single_controller: ControllerNumber = 1  # stabilizer.controller for takeoff and landing
    payload_controller: ControllerNumber = 5  # stabilizer.controller of the payload cascade
    takeoff: TakeoffConfig = TakeoffConfig()
    taut: TautConfig = TautConfig()
    transition: Positive = 2.0  # s from the payload's measured position onto the reference
    hold: NonNegative = 1.0  # s at the reference's end before switching back
    land: LandConfig = LandConfig()
    timeouts: FlightTimeouts = FlightTimeouts()

    @model_validator(mode="after")
    def _two_controllers(self) -> "FlightConfig":
        if self.single_controller == self.payload_controller:
            raise _Problem("must differ from single_controller", "payload_controller")
        if not self.battery_land < self.battery_min:
            raise _Problem(f"must be below battery_min {_show(self.battery_min)} V (got {_show(self.battery_land)})", "battery_land")
        return self

# ---------------------------------------------------------------------------------------------
# the experiment


class Experiment(_Model):
    name: Text
    duration: Positive = 10.0  # s
    physics_step: Positive = 0.001  # s
    control_rate: Positive = 500.0  # Hz
    log_rate: Positive = 100.0  # Hz
    gravity: Positive = 9.81  # m/s^2, magnitude (acts along -z)
    collision_distance: Positive = 0.1  # m, robot centres closer than this collide
    on_collision: Annotated[Literal["continue", "stop"], _choice("continue", "stop")] = "continue"
    ground: Optional[Ground] = None
    payload: Optional[Payload] = None
    robots: tuple[Robot, ...]
    controller: ControllerConfig = ControllerConfig()
    reference: Reference
    flight: Optional[FlightConfig] = None  # how `cabletrans fly` flies it

    @field_validator("robots")
    @classmethod
    def _some_robots(cls, robots: tuple[Robot, ...]) -> tuple[Robot, ...]:
        if not robots:
            raise _Problem("at least one robot is required")
        return robots

    @model_validator(mode="after")
    def _consistent(self) -> "Experiment":
        # the controller runs every `steps` physics steps, so that must be a whole number
        steps = (1.0 / self.control_rate) / self.physics_step
        whole = round(steps) if math.isfinite(steps) else 0
        if whole < 1 or abs(steps - whole) > 1e-9 * steps:
            raise _Problem(
                f"the control period 1/{_show(self.control_rate)} s must be a whole multiple "
                f"of physics_step ({_show(self.physics_step)} s)",
                "control_rate",
            )
        if self.log_rate > self.control_rate:
            raise _Problem(
                f"must not exceed control_rate {_show(self.control_rate)} Hz "
                f"(got {_show(self.log_rate)})",
                "log_rate",
            )
        seen: set[str] = set()
        for i, robot in enumerate(self.robots):
            if robot.name in seen:
                raise _Problem(f"duplicate robot name {robot.name!r}", f"robots[{i}].name")
            seen.add(robot.name)
            if self.payload is not None and robot.cable is None:
                raise _Problem(
                    "field required (every robot needs a cable when there is a payload)",
                    f"robots[{i}].cable",
                )
            if self.payload is not None and robot.position is not None:
                raise _Problem(
                    "not allowed with a payload (robots start at payload position - length * direction)",
                    f"robots[{i}].position",
                )
            if self.payload is None and robot.cable is not None:
                raise _Problem("not allowed without a payload", f"robots[{i}].cable")
        if self.flight is not None:
            bodies = self.flight.mocap.bodies
            for name in bodies.robots:
                if name not in seen:
                    raise _Problem("no robot has this name", f"flight.mocap.bodies.robots.{_part(name)}")
            owners: dict[str, str] = {}
            for what, body in [(r.name, bodies.robots.get(r.name, r.name)) for r in self.robots] + [
                ("the payload", bodies.payload)
            ]:
                if body in owners:
                    raise _Problem(f"rigid body {body!r} is given to both {owners[body]} and {what}", "flight.mocap.bodies")
                owners[body] = what
        if self.payload is None and any(r.position is None for r in self.robots):
            filled = tuple(
                r if r.position is not None else r.model_copy(update={"position": _ZERO})
                for r in self.robots
            )
            # frozen model: the default position is filled in once, here
            object.__setattr__(self, "robots", filled)
        return self

    @property
    def control_substeps(self) -> int:
        """Physics steps per controller step."""
        return round((1.0 / self.control_rate) / self.physics_step)

    def initial_robot_positions(self) -> tuple[Vec, ...]:
        """Start position of each robot (m): on its taut cable above the payload, or as given."""
        if self.payload is None:
            return tuple(r.position for r in self.robots)  # type: ignore[misc]
        p0 = self.payload.position
        return tuple(
            tuple(p - r.cable.length * q for p, q in zip(p0, r.cable.direction))  # type: ignore
            for r in self.robots
        )

    def to_yaml(self) -> str:
        """The spec with every default filled in; parse_spec() reads it back to an equal value."""
        data = self.model_dump(mode="json")
        for robot in data["robots"]:
            # these are null exactly when they must not be given
            for key in ("position", "cable"):
                if robot[key] is None:
                    del robot[key]
        return yaml.dump(
            data, Dumper=_Dumper, sort_keys=False, default_flow_style=None, allow_unicode=True
        )


# ---------------------------------------------------------------------------------------------
# YAML flavour: accept 1e-3 as a float (YAML 1.1 would read it as a string)

_FLOAT_TAG = "tag:yaml.org,2002:float"
_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)


def _with_float_resolver(cls):
    cls.yaml_implicit_resolvers = {
        key: [r for r in resolvers if r[0] != _FLOAT_TAG]
        for key, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }
    cls.add_implicit_resolver(_FLOAT_TAG, _FLOAT, list("-+0123456789."))
    return cls


@_with_float_resolver
class _Loader(yaml.SafeLoader):
    pass


@_with_float_resolver
class _Dumper(yaml.SafeDumper):
    # same resolver, so strings such as "1e3" get quoted on the way out
    pass


# ---------------------------------------------------------------------------------------------
# error translation


def _join(head: str, tail: str) -> str:
    if not head:
        return tail
    if not tail:
        return head
    return head + tail if tail.startswith("[") else f"{head}.{tail}"


def _path(loc: tuple) -> str:
    parts = list(loc)
    # discriminated unions add the tag to the location: reference.hover.position -> reference.position
    if len(parts) >= 2 and parts[0] == "reference" and parts[1] in _REFERENCE_TYPES:
        del parts[1]
    text = ""
    for part in parts:
        text = _join(text, _part(part))
    return text


_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")


def _part(key: Any) -> str:
    if isinstance(key, int):
        return f"[{key}]"
    # odd keys (empty, spaces, control characters) are quoted so the path stays readable
    return key if _PLAIN_KEY.fullmatch(str(key)) else f"[{str(key)[:30]!r}]"


def _describe(err: dict) -> tuple[str, str]:
    """(field path, short message) for one pydantic error."""
    kind = err["type"]
    path = _path(err["loc"])
    ctx = err.get("ctx") or {}
    value = err.get("input")
    if kind == "value_error" and isinstance(ctx.get("error"), _Problem):
        problem = ctx["error"]
        return _join(path, problem.path), problem.message
    if kind == "value_error":
        return path, str(ctx.get("error", err["msg"]))
    if kind == "missing":
        return path, "field required"
    if kind == "extra_forbidden":
        return path, "unknown field"
    if kind == "greater_than":
        return path, f"must be greater than {_show(ctx['gt'])} (got {_show(value)})"
    if kind == "greater_than_equal":
        return path, f"must be at least {_show(ctx['ge'])} (got {_show(value)})"
    if kind == "less_than":
        return path, f"must be less than {_show(ctx['lt'])} (got {_show(value)})"
    if kind == "less_than_equal":
        return path, f"must be at most {_show(ctx['le'])} (got {_show(value)})"
    if kind == "union_tag_not_found":
        return _join(path, "type"), f"field required (one of: {', '.join(_REFERENCE_TYPES)})"
    if kind == "union_tag_invalid":
        got = value.get("type") if isinstance(value, dict) else value
        return _join(path, "type"), f"expected one of: {', '.join(_REFERENCE_TYPES)} (got {_show(got)})"
    if kind == "literal_error":
        options = str(ctx.get("expected", "")).replace("'", "").replace(" or ", ", ")
        return path, f"expected one of: {options} (got {_show(value)})"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return path, f"expected a mapping of fields (got {_show(value)})"
    if kind in ("tuple_type", "list_type"):
        return path, f"expected a list (got {_show(value)})"
    if kind == "invalid_key":
        return path, "field names must be strings"
    return path, str(err.get("msg", "invalid value"))


def _one_line(text: str) -> str:
    return " ".join(" ".join(str(text).splitlines()).split()) or "invalid spec"


def _format(source: str, err: dict) -> str:
    path, message = _describe(err)
    if message == "unknown field":
        return f"{source}: unknown field {path!r}"
    return f"{source}: {path}: {message}" if path else f"{source}: {message}"


def _check_tree(data: Any) -> None:
    """Reject what pydantic would choke on: non-string keys, alias bombs, deep nesting."""
    budget = [_MAX_NODES]
    top = ""

    def walk(node: Any, path: str, depth: int) -> None:
        nonlocal top
        if depth == 1:
            top = path  # full paths of deep nests would be unreadable
        budget[0] -= 1
        if budget[0] < 0:
            raise _Problem("the document is too large")
        if depth > _MAX_DEPTH:
            raise _Problem(f"nested more than {_MAX_DEPTH} levels deep", top)
        if isinstance(node, dict):
            for key, child in node.items():
                if not isinstance(key, str):
                    raise _Problem(f"field names must be strings (got {_show(key)})", path)
                walk(child, _join(path, _part(key)), depth + 1)
        elif isinstance(node, list):
            for i, child in enumerate(node):
                walk(child, _join(path, f"[{i}]"), depth + 1)

    walk(data, "", 0)


def _yaml_error(exc: Exception) -> str:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None) or getattr(exc, "reason", None) or str(exc)
    context = getattr(exc, "context", None)
    if context and str(problem).startswith("but "):
        problem = f"{context}, {problem}"  # "but found another document" needs its first half
    if mark is not None:
        return f"YAML syntax error at line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return f"YAML syntax error: {problem}"


def _validate(data: Any, source: str, context: dict) -> Experiment:
    try:
        _check_tree(data)
    except _Problem as exc:
        where = f"{exc.path}: " if exc.path else ""
        raise InputError(_one_line(f"{source}: {where}{exc.message}")) from None
    try:
        return Experiment.model_validate(data, context=context)
    except ValidationError as exc:
        raise InputError(_one_line(_format(source, exc.errors()[0]))) from None


# ---------------------------------------------------------------------------------------------
# public entry points


def parse_spec(text: str, source: str = "<spec>", base_dir: Path | None = None) -> Experiment:
    """Validate spec text; `base_dir` anchors a csv reference's relative path (default cwd)."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise InputError(f"{source}: not UTF-8 text") from None
    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader is a SafeLoader
    except yaml.YAMLError as exc:
        raise InputError(_one_line(f"{source}: {_yaml_error(exc)}")) from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:
        # e.g. a date like 2024-02-30, or an integer too long to convert
        reason = str(exc).split(";")[0]  # drop Python-level advice after the reason
        raise InputError(_one_line(f"{source}: invalid YAML value: {reason}")) from None
    if data is None:
        raise InputError(f"{source}: the spec is empty (expected name, robots and reference)")
    if not isinstance(data, dict):
        got = _show(data)
        raise InputError(_one_line(f"{source}: the spec must be a mapping of fields (got {got})"))
    return _validate(data, source, {"base_dir": Path.cwd() if base_dir is None else Path(base_dir)})


def load_spec(path: str | os.PathLike) -> Experiment:
    """Read and validate a spec file; relative csv paths are taken from the file's folder."""
    try:
        raw = Path(path).read_bytes()
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise InputError(_one_line(f"cannot read spec file {str(path)!r}: {reason}")) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(_one_line(f"{path}: not UTF-8 text")) from None
    return parse_spec(text, source=str(path), base_dir=Path(path).parent)


def with_overrides(
    exp: Experiment,
    duration: float | None = None,
    allocation: str | None = None,
    implementation: str | None = None,
) -> Experiment:
    """A re-validated copy of `exp` with command-line overrides applied."""
    data = exp.model_dump(mode="json")
    if duration is not None:
        data["duration"] = duration
    if allocation is not None:
        data["controller"]["allocation"] = allocation
    if implementation is not None:
        data["controller"]["implementation"] = implementation
    return _validate(data, "override", {})
