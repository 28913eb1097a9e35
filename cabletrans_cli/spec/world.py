"""Spec sections of the world: ground, payload, robots and their cables."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Optional

from pydantic import BeforeValidator, Field, ValidationError, field_validator, model_validator

from cabletrans_cli.model import CF21
from cabletrans_cli.spec.fields import (
    Angle,
    choice,
    Height,
    Mass,
    Model,
    Number,
    finite_number,
    Position3,
    Problem,
    robot_name,
    show,
    Text,
    Triple,
    Vec,
    Vec3,
    Velocity3,
    ZERO,
)

MAX_PLANE_FORCE = 1e4  # N: a hyperplane's distance from zero force, far beyond any cable's
from cabletrans_cli.spec.messages import describe, join_path

# ---------------------------------------------------------------------------------------------
# world, payload, robots


class Ground(Model):
    height: Height = 0.0  # m, world z of the horizontal ground plane


class Payload(Model):
    mass: Mass  # kg
    position: Position3 = ZERO  # m, at the start (on the ground or hanging from the start formation)
    velocity: Velocity3 = ZERO  # m/s
    # m, how far its contact shape reaches (physics: hybrid): a point mass's sphere; a rigid
    # payload's, beyond the hull of its centre and attachment points (a plate's half thickness)
    radius: Number(1e-3, 1.0, above=0.0) = 0.02
    # point: a point mass; rigid: a rigid body, its cables attached at the robots' `attachment`
    type: Annotated[Literal["point", "rigid"], choice("point", "rigid")] = "point"
    inertia: Optional[Triple(1e-12, 100.0, above=0.0)] = None  # kg m^2, principal, body x y z (rigid: required)
    attitude: Triple(-360.0, 360.0) = ZERO  # deg, roll, pitch, yaw (z-y-x) at the start (rigid)
    angular_velocity: Triple(-100.0, 100.0) = ZERO  # rad/s, body frame, at the start (rigid)

    @model_validator(mode="after")
    def _rigid_fields(self) -> "Payload":
        if self.type == "rigid" and self.inertia is None:
            raise Problem("required for a rigid payload", "inertia")
        if self.type == "point":
            for name, default in (("inertia", None), ("attitude", ZERO), ("angular_velocity", ZERO)):
                if getattr(self, name) != default:
                    raise Problem("only for a rigid payload (payload.type: rigid)", name)
        return self


class Motors(Model):
    """How every robot's motors follow their commands, in the physics and in the controllers."""

    time_constant: Number(0.0, 1.0) = 0.0  # s, first-order lag of each motor's force; 0: ideal motors
    # what a command beyond a motor's maximum gives up: "clip" clips each motor alone;
    # "crazyflie" lowers every motor by the excess (keeps the torques, gives up thrust), as
    # crazyflie-firmware's power distribution caps
    saturation: Annotated[Literal["clip", "crazyflie"], choice("clip", "crazyflie")] = "clip"


class CableAngles(Model):
    """Robot placement seen from the payload; only an input form, stored as a direction."""

    from_vertical: Annotated[float, BeforeValidator(finite_number), Field(ge=0, lt=90)]  # deg
    azimuth: Angle = 0.0  # deg, from +x toward +y


def _direction_from_angles(angles: CableAngles) -> Vec:
    fv = math.radians(angles.from_vertical)
    az = math.radians(angles.azimuth)
    up = (math.sin(fv) * math.cos(az), math.sin(fv) * math.sin(az), math.cos(fv))
    # snap rounding noise (cos 90 deg) so dumps read 0.0 instead of -3.5e-17
    return tuple(0.0 if abs(c) < 1e-15 else -c for c in up)  # type: ignore[return-value]


class Cable(Model):
    length: Number(0.01, 100.0, above=0.0)  # m
    # unit vector from the robot to the payload (q_i), resolved from `angles` if given that way
    direction: Vec3 = (0.0, 0.0, -1.0)

    @model_validator(mode="before")
    @classmethod
    def _angles_to_direction(cls, data: Any) -> Any:
        if not isinstance(data, dict) or "angles" not in data:
            return data
        if "direction" in data:
            raise Problem("give either direction or angles, not both")
        try:
            angles = CableAngles.model_validate(data["angles"])
        except ValidationError as exc:
            path, message = describe(exc.errors()[0])
            raise Problem(message, join_path("angles", path)) from None
        rest = {k: v for k, v in data.items() if k != "angles"}
        rest["direction"] = _direction_from_angles(angles)
        return rest

    @field_validator("direction")
    @classmethod
    def _unit(cls, value: Vec) -> Vec:
        norm = math.sqrt(sum(c * c for c in value))
        if not abs(norm - 1.0) <= 1e-3:
            raise Problem(f"must be a unit vector (norm {norm:.4g})")
        # leave already-unit vectors bit-identical so dump -> load round-trips exactly
        if abs(norm - 1.0) > 1e-12:
            value = tuple(c / norm for c in value)  # type: ignore[assignment]
        return value


class Hyperplane(Model):
    """n . mu + offset <= 0 on the robot's cable force mu (N), seed Eq. 9."""

    normal: Triple(-1e6, 1e6)
    offset: Number(-1e6, 1e6) = 0.0  # N (scaled with the normal)

    @field_validator("normal")
    @classmethod
    def _nonzero(cls, value: Vec) -> Vec:
        norm = math.sqrt(sum(c * c for c in value))
        if not norm > 0.0:
            raise Problem("must not be the zero vector")
        if norm < 1e-6:
            raise Problem(f"must have a norm of at least 1e-06 (got {norm:.3g}): only its direction matters")
        return value

    @model_validator(mode="after")
    def _plausible(self) -> "Hyperplane":
        # the plane's distance from zero force: beyond MAX_PLANE_FORCE no cable force could matter
        distance = abs(self.offset) / math.sqrt(sum(c * c for c in self.normal))
        if distance > MAX_PLANE_FORCE:
            raise Problem(f"offset / |normal| must be at most {show(MAX_PLANE_FORCE)} N (got {distance:.3g} N)", "offset")
        return self


class Robot(Model):
    name: Annotated[str, BeforeValidator(robot_name)]
    uri: Optional[Text] = None  # e.g. radio://0/80/2M/E7E7E7E701
    # defaults: the Crazyflie 2.1 (cabletrans_cli.model)
    mass: Mass = CF21.mass  # kg
    inertia: Triple(1e-9, 100.0, above=0.0) = CF21.inertia  # kg m^2, diagonal
    arm_length: Number(1e-3, 10.0, above=0.0) = CF21.arm_length  # m, motor distance from the centre (x configuration)
    torque_thrust_ratio: Number(1e-6, 1.0, above=0.0) = CF21.torque_thrust_ratio  # m
    max_motor_force: Number(1e-3, 1000.0, above=0.0) = CF21.max_motor_force  # N, per motor
    # m, where it starts: without a payload (default [0, 0, 0], filled in by Experiment), or
    # with one under physics: hybrid (default: its point of the start formation)
    position: Optional[Position3] = None
    cable: Optional[Cable] = None  # required with a payload, forbidden without
    # hyperplanes on this robot's cable force, used by `allocation: qp` (with either setting
    # of controller.qp.hyperplanes)
    hyperplanes: tuple[Hyperplane, ...] = ()
    # m, where its cable meets a rigid payload, in the payload's body frame (default its centre)
    attachment: Optional[Position3] = None
