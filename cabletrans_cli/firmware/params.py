"""The resolved config as the firmware's parameters: ct_params, the glue's team layout, the
flight's upload, and the firmware's limits checked against the spec fields they come from.

One list (`_fields`) says which ct_params member each config value goes to and which spec field
it came from; packing, the upload and the limits check all read it.
"""

from __future__ import annotations

import math
import re
import struct
from typing import Iterator

from cabletrans_cli.config import AllocationMethod, PayloadAcceleration, Saturation, TeamConfig
from cabletrans_cli.errors import InputError
from cabletrans_cli.firmware import table as tv
from cabletrans_cli.firmware.native import MAX_HYPERPLANES, MAX_ROBOTS, RIGID_MAX_ROBOTS, ffi, lib

_ACCELERATION = {
    PayloadAcceleration.reference: lib.CT_ACC_REFERENCE,
    PayloadAcceleration.zero: lib.CT_ACC_ZERO,
    PayloadAcceleration.estimated: lib.CT_ACC_ESTIMATED,
}
_ALLOCATION = {AllocationMethod.min_norm: lib.CT_ALLOC_MIN_NORM, AllocationMethod.qp: lib.CT_ALLOC_QP}
_XYZ = ("x", "y", "z")


def _vector(member: str, values, path: str) -> Iterator[tuple[str, float, str]]:
    for k, axis in enumerate(_XYZ):
        yield f"{member}.{axis}", values[k], f"{path}[{k}]"


def _fields(config: TeamConfig, index: int) -> Iterator[tuple[str, float, str]]:
    """(ct_params member, value, spec field) of every value robot `index` runs with."""
    robot = config.robots[index]
    model, gains = robot.model, robot.gains
    me = f"robots[{index}]"
    yield "mass", model.mass, f"{me}.mass"
    yield from _vector("inertia", model.inertia, f"{me}.inertia")
    yield "arm_length", model.arm_length, f"{me}.arm_length"
    yield "torque_thrust_ratio", model.torque_thrust_ratio, f"{me}.torque_thrust_ratio"
    yield "max_motor_force", model.max_motor_force, f"{me}.max_motor_force"
    yield "saturation", list(Saturation).index(Saturation(model.saturation)), "motors.saturation"
    yield "gravity", config.gravity, "gravity"
    yield "dt", config.controller.period, "control_rate"
    yield from _vector("kr", gains.attitude.kr, "controller.gains.attitude.kr")
    yield from _vector("komega", gains.attitude.komega, "controller.gains.attitude.komega")
    yield from _vector("kp", gains.position.kp, "controller.gains.position.kp")
    yield from _vector("kd", gains.position.kd, "controller.gains.position.kd")
    yield from _vector("ki", gains.position.ki, "controller.gains.position.ki")
    yield "team_size", len(config.robots), "robots"
    yield "index", index, me
    if config.payload is None:
        return  # the payload controller's parameters keep the firmware's defaults
    yield "payload_mass", config.payload.mass, "payload.mass"
    yield "cable_length", robot.cable.length, f"{me}.cable.length"
    yield from _vector("payload_kp", gains.payload.kp, "controller.gains.payload.kp")
    yield from _vector("payload_kd", gains.payload.kd, "controller.gains.payload.kd")
    yield from _vector("payload_ki", gains.payload.ki, "controller.gains.payload.ki")
    yield from _vector("kq", gains.cable.kq, "controller.gains.cable.kq")
    yield from _vector("kw", gains.cable.kw, "controller.gains.cable.kw")
    controller = config.controller
    yield "acceleration", _ACCELERATION[controller.payload_acceleration], "controller.payload_acceleration"
    yield "payload_velocity_alpha", controller.payload_velocity_filter, "controller.payload_velocity_filter"
    yield "payload_acceleration_alpha", controller.payload_acceleration_filter, "controller.payload_acceleration_filter"
    yield "allocation", _ALLOCATION[controller.allocation], "controller.allocation"
    body = config.payload.rigid
    if body is not None:
        yield "payload_type", lib.CT_PAYLOAD_RIGID, "payload.type"
        yield from _vector("payload_inertia", body.inertia[::4], "payload.inertia")  # principal moments
        yield from _vector("payload_kr", gains.payload_attitude.kr, "controller.gains.payload_attitude.kr")
        yield from _vector("payload_komega", gains.payload_attitude.komega, "controller.gains.payload_attitude.komega")
        for j, other in enumerate(config.robots):  # each robot solves the whole team's Eq. (3)
            yield from _vector(f"attachments[{j}]", other.attachment, f"robots[{j}].attachment")
    for j, other in enumerate(config.robots):  # each robot solves the whole team's QP
        yield f"hyperplane_count[{j}]", len(other.hyperplanes), f"robots[{j}].hyperplanes"
        for k, plane in enumerate(other.hyperplanes):
            where = f"robots[{j}].hyperplanes[{k}]"
            yield from _vector(f"hyperplanes[{j}][{k}].normal", plane.normal, f"{where}.normal")
            yield f"hyperplanes[{j}][{k}].offset", plane.offset, f"{where}.offset"
    qp = controller.qp
    yield "auto_hyperplanes", int(qp.auto_hyperplanes), "controller.qp.hyperplanes"
    yield "safety_angle", qp.safety_angle, "controller.qp.safety_angle"
    yield "smoothing", qp.smoothing, "controller.qp.smoothing"
    # C: a limit <= 0 is none
    yield "max_tension", qp.max_tension if qp.max_tension is not None else 0.0, "controller.qp.max_tension"
    yield "max_lift", qp.max_lift if qp.max_lift is not None else 0.0, "controller.qp.max_weight_share"
    yield "qp_tolerance", qp.tolerance, "controller.qp.tolerance"
    yield "qp_max_iterations", qp.max_iterations, "controller.qp.max_iterations"


_TEAM_ROW = re.compile(r"(?:hyperplanes?(?:_count)?|attachments)\[(\d+)\]")  # ct_params members with a row per robot


def _named(config: TeamConfig) -> Iterator[tuple[str, float, str]]:
    """(ct_params member, value, spec field) of the parameters controller.firmware names."""
    table = tv.load_table()
    for name, value in config.controller.firmware_params:
        p = table.find(name)
        where = f"controller.firmware.{name}"
        if p is None or p.home != tv.PARAMS or p.readonly:
            why = "has no such parameter" if p is None else "sets it itself"
            raise InputError(f"{where}: the firmware {why} (settable ones: docs/firmware-interface.md)")
        if not p.type.is_float and value != int(value):
            raise InputError(f"{where}: expected a whole number for this {p.type.name} parameter (got {value:g})")
        yield p.field, p.typed(value), where


def check_limits(config: TeamConfig, source: str = "spec") -> None:
    """InputError naming the spec field of the first value the firmware cannot hold: more robots
    or hyperplanes than its structs have rows for, a parameter it does not have, or a value
    outside its parameter's limits (the robot refuses such an upload)."""
    n = len(config.robots)
    if n > MAX_ROBOTS:
        raise InputError(f"{source}: robots: the firmware flies at most {MAX_ROBOTS} robots (got {n})")
    if config.has_rigid_payload and n > RIGID_MAX_ROBOTS:
        raise InputError(f"{source}: robots: the firmware carries a rigid payload with at most {RIGID_MAX_ROBOTS} robots (got {n})")
    for robot in config.robots:
        if len(robot.hyperplanes) > MAX_HYPERPLANES:
            raise InputError(
                f"{source}: robots[{robot.index}].hyperplanes: the firmware holds at most {MAX_HYPERPLANES} "
                f"hyperplanes per robot (got {len(robot.hyperplanes)})"
            )
    table = tv.load_table()
    try:
        named = list(_named(config))
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None
    for robot in config.robots:
        fields = list(_fields(config, robot.index))
        set_by = {member: path for member, _, path in fields}
        for member, _, path in named:
            owner = set_by.get(member) or ("robots[].hyperplanes" if _TEAM_ROW.match(member) else None)
            if owner is not None:
                raise InputError(f"{source}: {path}: {owner} sets it; give it there")
        for member, value, path in fields + named:
            p = table.param_of_field(member)
            if not p.accepts(_as_stored(p, value)):
                unit = f" {p.unit}" if p.unit else ""
                raise InputError(
                    f"{source}: {path}: the firmware takes {p.minimum:g} to {p.maximum:g}{unit} "
                    f"({p.full_name}) (got {value:g})"
                )


def defaults():
    """ct_params as the robot boots: every field at its table default."""
    p = ffi.new("ct_params *")
    for param in tv.load_table().params:
        if param.home == tv.PARAMS:
            tv.field_accessor(p, param.field)[1](param.typed(param.default))
    return p


def parameters(config: TeamConfig, index: int):
    """ct_params of robot `index`: the table's defaults, then every value the config sets:
    exactly what the flight uploads."""
    p = defaults()
    for member, value, _ in (*_fields(config, index), *_named(config)):
        tv.field_accessor(p, member)[1](value)
    return p


def glue_values(config: TeamConfig) -> dict[str, int]:
    """ctrlTeam.*: the team's packed-position ids in team order, and the payload's (0: unused)."""
    values = {f"ctrlTeam.id{k}": 0 for k in range(MAX_ROBOTS)}
    for robot in config.robots[:MAX_ROBOTS]:
        values[f"ctrlTeam.id{robot.index}"] = robot.packed_id
    values["ctrlTeam.payloadId"] = config.payload.packed_id if config.payload is not None else 0
    return values


def upload_values(config: TeamConfig, index: int) -> dict[str, float]:
    """Every writable parameter of robot `index` as the flight uploads it, by table name: the
    ct_params of `parameters` (hyperplane rows of the team only) and the glue's team layout."""
    params = parameters(config, index)
    values: dict[str, float] = {}
    for p in tv.load_table().params:
        if p.readonly or p.home != tv.PARAMS:
            continue
        row = _TEAM_ROW.match(p.field)
        if row is not None and int(row.group(1)) >= len(config.robots):
            continue
        values[p.full_name] = tv.field_accessor(params, p.field)[0]()
    values.update(glue_values(config))
    return values


def _as_stored(p: tv.Param, value: float) -> float:
    """The value as the robot stores it: float32 for floats, whole numbers for integers."""
    if not p.type.is_float:
        return int(value)
    try:
        return struct.unpack("<f", struct.pack("<f", float(value)))[0]
    except OverflowError:  # beyond float32: the robot would hold infinity
        return math.copysign(math.inf, value)


def stored_equal(p: tv.Param, wanted: float, got: float) -> bool:
    """Read-back check: floats as float32 (what the robot stores), integers exactly."""
    if p.type.is_float:
        return math.isclose(got, _as_stored(p, wanted), rel_tol=1e-6, abs_tol=1e-12)
    return int(got) == int(wanted)
