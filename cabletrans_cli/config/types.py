"""The resolved team config: what every part of cabletrans runs from, in SI units and radians.

A `TeamConfig` is made once from a validated spec (`config.resolve`), with every default filled
in and every derived value (start positions, the automatic hyperplanes' safety angle, the lift
limit, the flight's land height and mocap port) computed there and nowhere else. "No limit" is
always None. The config is immutable and written into every log (`config.codec`), so the report
reads the run exactly as it ran.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Literal, NamedTuple, Optional, Union

from cabletrans_cli import vec3 as v
from cabletrans_cli.model import CONTACT_HALF_SIZE, GROUND_TOLERANCE, RobotModel
from cabletrans_cli.vec3 import Mat, Quat, Vec


class Implementation(str, Enum):
    """Which controller code runs: the Python reference or the C firmware through its bindings."""

    python = "python"
    firmware = "firmware"


class AllocationMethod(str, Enum):
    """How the payload force is split into cable forces. Values are the spec's and the logs'
    spelling; `label` is how the command line and the report write it."""

    min_norm = "min_norm"
    qp = "qp"

    @property
    def label(self) -> str:
        return self.value.replace("_", "-")

    @classmethod
    def parse(cls, text: str) -> "AllocationMethod":
        """Either spelling (min-norm, min_norm); ValueError for anything else."""
        return cls(str(text).replace("-", "_"))


class PhysicsModel(str, Enum):
    """Which physics runs the world (docs/physics.md)."""

    taut = "taut"  # the exact reduced model of taut cables (rigid rods), no contact
    hybrid = "hybrid"  # MuJoCo: ground contact, slack cables, collisions


class Saturation(str, Enum):
    """What a mixer gives up when a motor's command exceeds its maximum."""

    clip = "clip"  # each motor is clipped to [0, max] on its own
    crazyflie = "crazyflie"  # every motor lowered by the excess, as crazyflie-firmware's power distribution


class PayloadAcceleration(str, Enum):
    """Which payload acceleration feeds u_par (seed Sec. IV-C.2)."""

    reference = "reference"  # the reference acceleration: what flew in the seed
    zero = "zero"  # slow motions only
    estimated = "estimated"  # finite difference of the measured payload velocity: noisy in flight


# ---------------------------------------------------------------------------------------------
# gains


class PositionGains(NamedTuple):
    kp: Vec  # 1/s^2 (times the tracked mass)
    kd: Vec  # 1/s
    ki: Vec  # 1/s^3


class CableGains(NamedTuple):
    kq: Vec  # 1/s^2
    kw: Vec  # 1/s


class AttitudeGains(NamedTuple):
    kr: Vec  # N m / rad
    komega: Vec  # N m s / rad


@dataclass(frozen=True)
class Gains:
    payload: PositionGains  # the payload's position loop (cascade)
    cable: CableGains
    position: PositionGains  # the single-robot position loop
    attitude: AttitudeGains
    payload_attitude: Optional[AttitudeGains] = None  # a rigid payload's attitude loop


# ---------------------------------------------------------------------------------------------
# the team


class Hyperplane(NamedTuple):
    """n . mu + offset <= 0 on one robot's cable force mu (seed Eq. 9)."""

    normal: Vec  # its scale is free: only the direction and the ratio to the offset matter
    offset: float = 0.0  # N (times the normal's scale)


@dataclass(frozen=True)
class CableConfig:
    length: float  # m
    direction: Vec  # unit vector from the robot to the payload at the start (q_i)


@dataclass(frozen=True)
class RobotConfig:
    index: int  # row in the team (spec order)
    name: str
    uri: Optional[str]
    packed_id: int  # id of its packed external positions: a radio address's last byte, else index + 1
    mocap_body: str  # its rigid body in the motion-capture system
    model: RobotModel
    cable: Optional[CableConfig]  # None without a payload
    start_position: Vec  # m, where it is at the start: as the spec places it, else its formation point
    hyperplanes: tuple[Hyperplane, ...]  # on its cable force, used by the QP allocation
    gains: Gains
    # m, its point of the start formation: on its taut cable above the payload's start (the
    # takeoff flies there); without a payload, its start position
    formation: Optional[Vec] = None
    attachment: Vec = (0.0, 0.0, 0.0)  # m, where its cable meets a rigid payload (body frame)


@dataclass(frozen=True)
class RigidBody:
    """A rigid payload's body (payload.type: rigid): the cables meet it at each robot's
    `attachment` (RobotConfig)."""

    inertia: Mat  # kg m^2, body frame, row-major
    attitude: Quat  # body to world, at the start
    body_rate: Vec  # rad/s, body frame, at the start
    held_attitude: Quat  # what the payload's attitude loop holds at t = 0 (reference.payload_attitude)
    # rad/s, body frame of that reference: it turns steadily at this rate (reference.payload_rotation)
    held_rate: Vec = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PayloadConfig:
    mass: float  # kg
    position: Vec  # m, at the start
    velocity: Vec  # m/s, at the start
    packed_id: int  # id of its packed external positions (flight.mocap.payload_id)
    mocap_body: str  # its rigid body in the motion-capture system
    # m, how far its contact shape reaches beyond its centre (physics: hybrid): a point mass's
    # sphere; a rigid payload's shape is every point this close to the hull of its centre and
    # attachment points (a plate's half thickness, a bar's radius)
    radius: float = 0.02
    rigid: Optional[RigidBody] = None  # None: a point mass


@dataclass(frozen=True)
class QpSettings:
    """The QP allocation's options (seed Eq. 9 and its extensions), resolved."""

    auto_hyperplanes: bool  # a separating hyperplane for every pair of robots, every tick
    safety_angle: float  # rad, lean of the automatic hyperplanes past the bisecting plane
    smoothing: float  # lambda of lambda |mu - mu_previous|^2
    max_tension: Optional[float]  # N per cable; None: no limit
    max_weight_share: Optional[float]  # of the payload's weight per cable; None: no limit
    max_lift: Optional[float]  # N, vertical force per cable: max_weight_share x payload weight
    tolerance: float  # N, solver tolerance (absolute and relative)
    max_iterations: int


@dataclass(frozen=True)
class ControllerSettings:
    implementation: Implementation
    allocation: AllocationMethod
    payload_acceleration: PayloadAcceleration
    rate: float  # Hz
    qp: QpSettings
    firmware_params: tuple[tuple[str, float], ...] = ()  # the firmware's own parameters by name
    # low-pass weights of the last estimate: the payload's velocity from the positions it
    # receives (sensing, and on board), its acceleration from that velocity (estimated)
    payload_velocity_filter: float = 0.9
    payload_acceleration_filter: float = 0.0

    @property
    def period(self) -> float:
        """s between control ticks."""
        return 1.0 / self.rate


# ---------------------------------------------------------------------------------------------
# the reference


@dataclass(frozen=True)
class HoverReference:
    position: Vec  # m
    yaw: float  # rad
    type: Literal["hover"] = "hover"


@dataclass(frozen=True)
class WaypointsReference:
    times: tuple[float, ...]  # s, strictly increasing from 0
    positions: tuple[Vec, ...]  # m
    yaw: float  # rad
    type: Literal["waypoints"] = "waypoints"


@dataclass(frozen=True)
class Figure8Reference:
    center: Vec  # m
    amplitude: tuple[float, float]  # m, half-widths along x and y
    period: float  # s
    ramp: float  # s, smooth start
    yaw: float  # rad
    type: Literal["figure8"] = "figure8"


@dataclass(frozen=True)
class CsvReference:
    file: Path  # where the rows came from
    rows: tuple[tuple[float, ...], ...]  # t, x, y, z, vx, vy, vz, ax, ay, az (s, m, m/s, m/s^2)
    yaw: float  # rad
    type: Literal["csv"] = "csv"


ReferenceConfig = Union[HoverReference, WaypointsReference, Figure8Reference, CsvReference]


# ---------------------------------------------------------------------------------------------
# flying it (`cabletrans fly`)


@dataclass(frozen=True)
class MocapSettings:
    type: str  # sitl, mock, or a motioncapture system (vicon, optitrack, ...)
    host: Optional[str]
    port: Optional[int]  # sitl: the stream's UDP port (resolved); None for other systems
    options: tuple[tuple[str, str], ...]  # more motioncapture settings
    rate: float  # Hz, positions to each robot
    max_gap: float  # s without a complete frame in flight: land


@dataclass(frozen=True)
class FlightTimeouts:
    connect: float  # s per robot for the link and its TOCs
    params: float  # s for the parameter upload and its read-back
    link: float  # s without any packet from a robot in flight: its link is lost
    mocap: float  # s for the first complete frame in preflight


@dataclass(frozen=True)
class FlightSettings:
    mocap: MocapSettings
    battery_min: float  # V before takeoff
    battery_land: float  # V in flight: below it the team lands
    setpoint_rate: float  # Hz
    log_rate: float  # Hz, state log blocks
    single_controller: int  # stabilizer.controller for takeoff and landing
    payload_controller: int | None  # stabilizer.controller of the payload cascade; None: learned from each robot
    takeoff_duration: float  # s
    taut_tolerance: float  # m
    taut_hold: float  # s
    taut_timeout: float  # s
    transition: float  # s from the payload's measured position onto the reference
    hold: float  # s at the reference's end
    land_height: float  # m, world z (resolved: the spec's, else the ground's, else 0)
    land_speed: float  # m/s
    timeouts: FlightTimeouts


@dataclass(frozen=True)
class MotorSettings:
    """The motors of every robot in the physics (their mixers' saturation is in each RobotModel)."""

    time_constant: float = 0.0  # s, first-order lag of each motor's force; 0: ideal motors


@dataclass(frozen=True)
class SensingSettings:
    """What each robot knows (docs/spec.md, `sensing`): motion-capture frames relayed over the
    radio, and its own estimate of its state; None in TeamConfig: the true state."""

    seed: int = 0
    mocap_every: int = 5  # control ticks between frames
    mocap_latency: float = 0.0  # s
    mocap_noise: Vec = (0.0, 0.0, 0.0)  # m, standard deviation per axis
    mocap_drop: float = 0.0  # probability
    mocap_resolution: float = 0.0  # m; 0: not rounded
    mocap_attitude_noise: float = 0.0  # rad, per axis of a small rotation (a rigid payload's attitude)
    radio_delay: float = 0.0  # s
    radio_loss: float = 0.0  # probability, per robot and packet
    position_noise: float = 0.0  # m
    velocity_noise: float = 0.0  # m/s
    attitude_noise: float = 0.0  # rad
    rate_noise: float = 0.0  # rad/s
    estimate_lag: float = 0.0  # s


# ---------------------------------------------------------------------------------------------
# the whole run


@dataclass(frozen=True)
class TeamConfig:
    name: str
    duration: float  # s
    physics_step: float  # s
    control_substeps: int  # physics steps per control tick
    log_rate: float  # Hz
    gravity: float  # m/s^2, magnitude (acts along -z)
    collision_distance: float  # m, robot centres closer than this collide
    stop_on_collision: bool
    ground_height: Optional[float]  # m, world z of the ground plane; None: no ground
    payload: Optional[PayloadConfig]
    robots: tuple[RobotConfig, ...]
    controller: ControllerSettings
    reference: ReferenceConfig
    flight: Optional[FlightSettings]
    physics: PhysicsModel = PhysicsModel.taut
    motors: MotorSettings = MotorSettings()
    sensing: Optional[SensingSettings] = None  # None: every controller reads the true state
    # the validated spec it came from, as YAML with every default filled in: logged beside the
    # config as its provenance, not part of it
    spec_yaml: str = field(default="", compare=False, repr=False)

    @property
    def has_payload(self) -> bool:
        return self.payload is not None

    @property
    def has_rigid_payload(self) -> bool:
        return self.payload is not None and self.payload.rigid is not None

    @property
    def starts_on_ground(self) -> bool:
        """A payload team with a body resting on the ground at the start (the hybrid physics
        only): the run is then the whole flight, from the floor and back, and `sim` flies it
        with the flight procedure."""
        if self.physics is not PhysicsModel.hybrid or self.ground_height is None or self.payload is None:
            return False
        resting = [r.start_position[2] - CONTACT_HALF_SIZE[2] for r in self.robots]
        resting.append(self.payload_bottom)
        return min(resting) <= self.ground_height + GROUND_TOLERANCE

    @property
    def payload_bottom(self) -> float:
        """m: the world z of the payload's lowest point at the start, its contact shape's
        (physics/hybrid.py): its centre's, or the lowest of a rigid payload's centre and
        attachment points, less payload.radius."""
        p = self.payload
        low = p.position[2]
        if p.rigid is not None:
            R = v.quat_to_matrix(p.rigid.attitude)
            low = min([low] + [p.position[2] + v.mat_vec(R, r.attachment)[2] for r in self.robots])
        return low - p.radius

    @property
    def robot_names(self) -> list[str]:
        return [r.name for r in self.robots]

    @property
    def log_every(self) -> int:
        """Control ticks per logged sample."""
        return max(1, round(self.controller.rate / self.log_rate))

    @property
    def ticks(self) -> int:
        """Control ticks in the run's duration."""
        return round(self.duration * self.controller.rate)
