"""The whole spec: `Experiment`, its cross-section checks and its YAML dump."""

from __future__ import annotations

import math
from typing import Annotated, Literal, Optional

import yaml
from pydantic import field_validator, model_validator

from cabletrans_cli.model import CONTACT_HALF_SIZE, GROUND_TOLERANCE
from cabletrans_cli.spec.controller import ControllerConfig
from cabletrans_cli.spec.fields import MAX_TIME, choice, Model, Number, Problem, show, ZERO, Text, Vec
from cabletrans_cli.spec.flight import FlightConfig
from cabletrans_cli.spec.messages import path_part
from cabletrans_cli.spec.reference import Reference
from cabletrans_cli.spec.sensing import Sensing
from cabletrans_cli.spec.world import Ground, Motors, Payload, Robot
from cabletrans_cli.spec.yaml_flavour import Dumper

# ---------------------------------------------------------------------------------------------
# the experiment


class Experiment(Model):
    name: Text
    duration: Number(high=MAX_TIME, above=0.0) = 10.0  # s
    physics_step: Number(1e-5, 0.1, above=0.0) = 0.001  # s
    control_rate: Number(1.0, 10_000.0, above=0.0) = 500.0  # Hz
    log_rate: Number(0.01, 10_000.0, above=0.0) = 100.0  # Hz
    gravity: Number(0.1, 100.0, above=0.0) = 9.81  # m/s^2, magnitude (acts along -z)
    collision_distance: Number(high=10.0, above=0.0) = 0.1  # m, robot centres closer than this collide
    on_collision: Annotated[Literal["continue", "stop"], choice("continue", "stop")] = "continue"
    # the physics: "taut", the exact model of taut cables (a run starts in the air); "hybrid",
    # MuJoCo with ground contact, slack cables and collisions (docs/physics.md)
    physics: Annotated[Literal["taut", "hybrid"], choice("taut", "hybrid")] = "taut"
    motors: Motors = Motors()
    ground: Optional[Ground] = None
    payload: Optional[Payload] = None
    robots: tuple[Robot, ...]
    controller: ControllerConfig = ControllerConfig()
    reference: Reference
    flight: Optional[FlightConfig] = None  # how `cabletrans fly` flies it
    # what each robot knows (motion capture, radio, its estimator); None: the true state
    sensing: Optional[Sensing] = None

    @field_validator("robots")
    @classmethod
    def _some_robots(cls, robots: tuple[Robot, ...]) -> tuple[Robot, ...]:
        if not robots:
            raise Problem("at least one robot is required")
        return robots

    @model_validator(mode="after")
    def _consistent(self) -> "Experiment":
        # the controller runs every `steps` physics steps, so that must be a whole number
        steps = (1.0 / self.control_rate) / self.physics_step
        whole = round(steps) if math.isfinite(steps) else 0
        if whole < 1 or abs(steps - whole) > 1e-9 * steps:
            raise Problem(
                f"the control period 1/{show(self.control_rate)} s must be a whole multiple "
                f"of physics_step ({show(self.physics_step)} s)",
                "control_rate",
            )
        if self.log_rate > self.control_rate:
            raise Problem(
                f"must not exceed control_rate {show(self.control_rate)} Hz "
                f"(got {show(self.log_rate)})",
                "log_rate",
            )
        seen: set[str] = set()
        for i, robot in enumerate(self.robots):
            if robot.name in seen:
                raise Problem(f"duplicate robot name {robot.name!r}", f"robots[{i}].name")
            seen.add(robot.name)
            if self.payload is not None and robot.cable is None:
                raise Problem(
                    "field required (every robot needs a cable when there is a payload)",
                    f"robots[{i}].cable",
                )
            if self.payload is not None and robot.position is not None:
                if self.physics != "hybrid":
                    raise Problem(
                        "only with physics: hybrid (taut cables start at payload position - length * direction)",
                        f"robots[{i}].position",
                    )
                # from where its cable meets the payload: the centre, or a rigid payload's attachment point
                reach = math.dist(robot.position, self.attachment_point(robot))
                if reach > robot.cable.length + 1e-6:
                    where = "the payload's start" if robot.attachment is None else "its attachment point at the start"
                    raise Problem(
                        f"{show(round(reach, 4))} m from {where}, beyond its {show(robot.cable.length)} m cable",
                        f"robots[{i}].position",
                    )
            if self.payload is None and robot.cable is not None:
                raise Problem("not allowed without a payload", f"robots[{i}].cable")
            if robot.attachment is not None and (self.payload is None or self.payload.type != "rigid"):
                raise Problem("only with a rigid payload (payload.type: rigid)", f"robots[{i}].attachment")
        rigid = self.payload is not None and self.payload.type == "rigid"
        for name in ("payload_attitude", "payload_rotation"):
            if not rigid and tuple(getattr(self.reference, name)) != ZERO:
                raise Problem("only with a rigid payload (payload.type: rigid)", f"reference.{name}")
        if not rigid and self.controller.gains.payload_attitude is not None:
            raise Problem("only with a rigid payload (payload.type: rigid)", "controller.gains.payload_attitude")
        self._starts_above_ground()
        if self.sensing is not None:
            every = self.control_rate / self.sensing.mocap.rate
            if abs(every - round(every)) > 1e-9 * every or round(every) < 1:
                raise Problem(
                    f"must divide control_rate {show(self.control_rate)} Hz: frames are taken at control ticks "
                    f"(got {show(self.sensing.mocap.rate)})",
                    "sensing.mocap.rate",
                )
        if self.flight is not None:
            bodies = self.flight.mocap.bodies
            for name in bodies.robots:
                if name not in seen:
                    raise Problem("no robot has this name", f"flight.mocap.bodies.robots.{path_part(name)}")
            owners: dict[str, str] = {}
            for what, body in [(r.name, bodies.robots.get(r.name, r.name)) for r in self.robots] + [
                ("the payload", bodies.payload)
            ]:
                if body in owners:
                    raise Problem(f"rigid body {body!r} is given to both {owners[body]} and {what}", "flight.mocap.bodies")
                owners[body] = what
        if self.payload is None and any(r.position is None for r in self.robots):
            filled = tuple(
                r if r.position is not None else r.model_copy(update={"position": ZERO})
                for r in self.robots
            )
            # frozen model: the default position is filled in once, here
            object.__setattr__(self, "robots", filled)
        return self

    def _starts_above_ground(self) -> None:
        """Nothing starts in the ground, and on it only with the hybrid physics: its bodies
        have sizes (payload.radius, model.CONTACT_HALF_SIZE); the taut model's are points."""
        if self.ground is None:
            return
        floor = self.ground.height
        hybrid = self.physics == "hybrid"
        if self.payload is not None and hybrid and self.payload.type == "rigid":
            bottom = self.payload_bottom()
            if bottom < floor - 1e-6:
                raise Problem(f"the payload's lowest point (its centre or an attachment point, less payload.radius) is "
                              f"{show(round(floor - bottom, 4))} m below ground.height ({show(floor)})",
                              "payload.position")
        elif self.payload is not None:
            low = floor + (self.payload.radius if hybrid else 0.0)
            z = self.payload.position[2]
            if z < low - 1e-6:
                raise Problem(f"z = {show(z)} is {show(round(low - z, 4))} m too low: the payload's centre is at least "
                              f"{'payload.radius above ' if hybrid else ''}ground.height ({show(floor)})",
                              "payload.position")
            if z <= low + 1e-6 and not hybrid:
                raise Problem("on the ground: the taut model cannot start there (its cables are always taut); "
                              "set physics: hybrid", "payload.position")
        if hybrid:
            low = floor + CONTACT_HALF_SIZE[2]
            for i, p in enumerate(self.start_positions()):
                if p[2] < low - 1e-6:
                    raise Problem(f"z = {show(p[2])} is {show(round(low - p[2], 4))} m too low: a robot's centre is at "
                                  f"least {show(CONTACT_HALF_SIZE[2])} m above ground.height ({show(floor)})",
                                  f"robots[{i}].position")
            resting = [p[2] - CONTACT_HALF_SIZE[2] for p in self.start_positions()]
            if self.payload is not None:
                resting.append(self.payload_bottom())
            if self.payload is not None and min(resting) <= floor + GROUND_TOLERANCE and self.flight is None:
                raise Problem("required when the team starts on the ground: the run is then the whole flight, "
                              "and this section says how to fly it (a sim-only spec may say flight: {mocap: {type: mock}})",
                              "flight")

    @property
    def control_substeps(self) -> int:
        """Physics steps per controller step."""
        return round((1.0 / self.control_rate) / self.physics_step)

    def payload_bottom(self) -> float:
        """m: the world z of the payload's lowest point at the start for contact (physics:
        hybrid): its centre's, or the lowest of a rigid payload's centre and attachment points,
        less payload.radius."""
        low = self.payload.position[2]  # type: ignore[union-attr]
        if self.payload.type == "rigid":  # type: ignore[union-attr]
            low = min([low] + [self.attachment_point(r)[2] for r in self.robots])
        return low - self.payload.radius  # type: ignore[union-attr]

    def formation(self) -> tuple[Vec, ...]:
        """Each robot's point of the start formation (m): on its taut cable above its attachment
        point at the payload's start, or (without a payload) where it starts."""
        if self.payload is None:
            return tuple(r.position for r in self.robots)  # type: ignore[misc]
        return tuple(
            tuple(p - r.cable.length * q for p, q in zip(self.attachment_point(r), r.cable.direction))  # type: ignore
            for r in self.robots
        )

    def attachment_point(self, robot: Robot) -> Vec:
        """Where the robot's cable meets the payload at the start (m): the payload's centre, or a
        rigid payload's point robot.attachment, turned by its start attitude."""
        p0 = self.payload.position  # type: ignore[union-attr]
        if robot.attachment is None:
            return p0
        arm = rotate_rpy(self.payload.attitude, robot.attachment)  # type: ignore[union-attr]
        return tuple(p + a for p, a in zip(p0, arm))

    def start_positions(self) -> tuple[Vec, ...]:
        """Where each robot starts (m): as given, else its point of the start formation."""
        return tuple(r.position if r.position is not None else f for r, f in zip(self.robots, self.formation()))

    def to_yaml(self) -> str:
        """The spec with every default filled in; parse_spec() reads it back to an equal value."""
        data = self.model_dump(mode="json")
        for robot in data["robots"]:
            # these are null exactly when they must not be given
            for key in ("position", "cable"):
                if robot[key] is None:
                    del robot[key]
        return yaml.dump(
            data, Dumper=Dumper, sort_keys=False, default_flow_style=None, allow_unicode=True
        )


def rotate_rpy(rpy_degrees: Vec, vector: Vec) -> Vec:
    """vector turned by roll, pitch, yaw (deg; R = Rz(yaw) Ry(pitch) Rx(roll))."""
    roll, pitch, yaw = (math.radians(a) for a in rpy_degrees)
    x, y, z = vector
    # roll about x, pitch about y, yaw about z, in turn
    y, z = y * math.cos(roll) - z * math.sin(roll), y * math.sin(roll) + z * math.cos(roll)
    x, z = x * math.cos(pitch) + z * math.sin(pitch), -x * math.sin(pitch) + z * math.cos(pitch)
    x, y = x * math.cos(yaw) - y * math.sin(yaw), x * math.sin(yaw) + y * math.cos(yaw)
    return (x, y, z)
