"""A validated spec -> the resolved `TeamConfig`: defaults filled, units SI, derived values once."""

from __future__ import annotations

import math
from urllib.parse import urlparse

from cabletrans_cli.config.types import (
    AllocationMethod,
    AttitudeGains,
    CableConfig,
    CableGains,
    ControllerSettings,
    CsvReference,
    Figure8Reference,
    FlightSettings,
    FlightTimeouts,
    Gains,
    HoverReference,
    Hyperplane,
    Implementation,
    MocapSettings,
    MotorSettings,
    SensingSettings,
    PayloadAcceleration,
    PayloadConfig,
    PhysicsModel,
    PositionGains,
    QpSettings,
    ReferenceConfig,
    RigidBody,
    RobotConfig,
    Saturation,
    TeamConfig,
    WaypointsReference,
)
from cabletrans_cli.errors import InputError
from cabletrans_cli import vec3 as v
from cabletrans_cli.model import RobotModel
from cabletrans_cli.spec import Experiment, MocapBodies, MocapConfig, load_csv_trajectory
from cabletrans_cli.vec3 import Quat

# the payload's packed-position id and mocap body when the spec has no flight section
DEFAULT_PAYLOAD_ID = MocapConfig.model_fields["payload_id"].default
DEFAULT_PAYLOAD_BODY = MocapBodies().payload
# a rigid payload's attitude loop when the spec gives no gains: its bandwidth and damping
PAYLOAD_ATTITUDE_BANDWIDTH = 5.0  # rad/s
PAYLOAD_ATTITUDE_DAMPING = 0.7


def resolve(exp: Experiment, source: str = "spec") -> TeamConfig:
    """The run the spec describes; `source` names the spec in the InputError of a flight
    section that cannot be resolved (e.g. a sitl mocap stream without a port to find it on)."""
    gains = _gains(exp)
    bodies = exp.flight.mocap.bodies.robots if exp.flight is not None else {}
    robots = tuple(
        RobotConfig(
            index=i,
            name=r.name,
            uri=r.uri,
            packed_id=packed_id(r.uri, i),
            mocap_body=bodies.get(r.name, r.name),
            model=RobotModel(r.mass, tuple(r.inertia), r.arm_length, r.torque_thrust_ratio, r.max_motor_force,
                             Saturation(exp.motors.saturation).value),
            cable=None if r.cable is None else CableConfig(r.cable.length, tuple(r.cable.direction)),
            start_position=tuple(start),
            hyperplanes=tuple(Hyperplane(tuple(h.normal), h.offset) for h in r.hyperplanes),
            gains=gains,
            formation=tuple(point),
            attachment=tuple(r.attachment) if r.attachment is not None else (0.0, 0.0, 0.0),
        )
        for i, (r, start, point) in enumerate(zip(exp.robots, exp.start_positions(), exp.formation()))
    )
    payload = None
    if exp.payload is not None:
        mocap = exp.flight.mocap if exp.flight is not None else None
        payload = PayloadConfig(
            exp.payload.mass,
            tuple(exp.payload.position),
            tuple(exp.payload.velocity),
            packed_id=mocap.payload_id if mocap is not None else DEFAULT_PAYLOAD_ID,
            mocap_body=mocap.bodies.payload if mocap is not None else DEFAULT_PAYLOAD_BODY,
            radius=exp.payload.radius,
            rigid=_rigid_body(exp),
        )
    return TeamConfig(
        name=exp.name,
        duration=exp.duration,
        physics_step=exp.physics_step,
        control_substeps=exp.control_substeps,
        log_rate=exp.log_rate,
        gravity=exp.gravity,
        collision_distance=exp.collision_distance,
        stop_on_collision=exp.on_collision == "stop",
        ground_height=None if exp.ground is None else exp.ground.height,
        payload=payload,
        robots=robots,
        controller=ControllerSettings(
            implementation=Implementation(exp.controller.implementation),
            allocation=AllocationMethod(exp.controller.allocation),
            payload_acceleration=PayloadAcceleration(exp.controller.payload_acceleration),
            rate=exp.control_rate,
            qp=_qp(exp),
            firmware_params=tuple(sorted(exp.controller.firmware.items())),
            payload_velocity_filter=exp.controller.payload_velocity_filter,
            payload_acceleration_filter=exp.controller.payload_acceleration_filter,
        ),
        reference=_reference(exp.reference),
        flight=_flight(exp, source),
        physics=PhysicsModel(exp.physics),
        motors=MotorSettings(exp.motors.time_constant),
        sensing=_sensing(exp),
        spec_yaml=exp.to_yaml(),
    )


def _sensing(exp: Experiment) -> SensingSettings | None:
    s = exp.sensing
    if s is None:
        return None
    m, e = s.mocap, s.estimate
    return SensingSettings(
        seed=s.seed,
        mocap_every=round(exp.control_rate / m.rate),
        mocap_latency=m.latency,
        mocap_noise=tuple(m.noise),
        mocap_drop=m.drop,
        mocap_resolution=m.resolution,
        mocap_attitude_noise=m.attitude_noise,
        radio_delay=s.radio.delay,
        radio_loss=s.radio.loss,
        position_noise=e.position_noise,
        velocity_noise=e.velocity_noise,
        attitude_noise=e.attitude_noise,
        rate_noise=e.rate_noise,
        estimate_lag=e.lag,
    )


def _attitude(rpy_degrees) -> Quat:
    return v.quat_from_euler(*(math.radians(a) for a in rpy_degrees))


def _rigid_body(exp: Experiment) -> RigidBody | None:
    p = exp.payload
    if p.type != "rigid":
        return None
    jx, jy, jz = p.inertia
    held = _attitude(exp.reference.payload_attitude)
    # a steady turn about world axes is a steady body rate of the turning frame: R_r^T w
    turn = tuple(math.radians(a) for a in exp.reference.payload_rotation)
    return RigidBody((jx, 0.0, 0.0, 0.0, jy, 0.0, 0.0, 0.0, jz), _attitude(p.attitude), tuple(p.angular_velocity),
                     held, v.mat_t_vec(v.quat_to_matrix(held), turn))


def _payload_attitude_gains(exp: Experiment) -> AttitudeGains | None:
    """A rigid payload's attitude loop: the spec's gains, else 5 rad/s with damping 0.7 on each
    principal axis (kR = J w^2, kW = 2 0.7 J w)."""
    p = exp.payload
    if p is None or p.type != "rigid":
        return None
    given = exp.controller.gains.payload_attitude
    if given is not None:
        return AttitudeGains(tuple(given.kr), tuple(given.komega))
    w = PAYLOAD_ATTITUDE_BANDWIDTH
    return AttitudeGains(tuple(j * w * w for j in p.inertia), tuple(2.0 * PAYLOAD_ATTITUDE_DAMPING * j * w for j in p.inertia))


def packed_id(uri: str | None, index: int) -> int:
    """The id packed external positions use: the last byte of a radio address, else index + 1."""
    uri = uri or ""
    tail = uri.rsplit("/", 1)[-1]
    if uri.startswith("radio://") and len(tail) == 10:
        try:
            return int(tail[-2:], 16)
        except ValueError:
            pass
    return index + 1


def _gains(exp: Experiment) -> Gains:
    g = exp.controller.gains
    return Gains(
        payload=PositionGains(tuple(g.payload.kp), tuple(g.payload.kd), tuple(g.payload.ki)),
        cable=CableGains(tuple(g.cable.kq), tuple(g.cable.kw)),
        position=PositionGains(tuple(g.position.kp), tuple(g.position.kd), tuple(g.position.ki)),
        attitude=AttitudeGains(tuple(g.attitude.kr), tuple(g.attitude.komega)),
        payload_attitude=_payload_attitude_gains(exp),
    )


def _qp(exp: Experiment) -> QpSettings:
    qp = exp.controller.qp
    if qp.safety_angle is not None:
        safety_angle = math.radians(qp.safety_angle)
    else:
        # asin(collision distance / shortest cable): the automatic hyperplanes then keep a pair
        # 2 collision distances * cos(tilt) apart (tilt: the cables' angle from the payload force)
        lengths = [r.cable.length for r in exp.robots if r.cable is not None]
        shortest = min(lengths) if lengths else math.inf
        safety_angle = math.asin(min(1.0, exp.collision_distance / shortest))
    max_lift = None
    if qp.max_weight_share is not None and exp.payload is not None:
        max_lift = qp.max_weight_share * exp.payload.mass * exp.gravity
    return QpSettings(
        auto_hyperplanes=qp.hyperplanes == "auto",
        safety_angle=safety_angle,
        smoothing=qp.smoothing,
        max_tension=qp.max_tension,
        max_weight_share=qp.max_weight_share,
        max_lift=max_lift,
        tolerance=qp.tolerance,
        max_iterations=qp.max_iterations,
    )


def _reference(ref) -> ReferenceConfig:
    if ref.type == "hover":
        return HoverReference(tuple(ref.position), ref.yaw)
    if ref.type == "waypoints":
        return WaypointsReference(
            tuple(w.time for w in ref.waypoints), tuple(tuple(w.position) for w in ref.waypoints), ref.yaw
        )
    if ref.type == "figure8":
        return Figure8Reference(tuple(ref.center), tuple(ref.amplitude), ref.period, ref.ramp, ref.yaw)
    rows = load_csv_trajectory(ref.file)
    return CsvReference(ref.file, tuple(tuple(float(x) for x in row) for row in rows), ref.yaw)


def _flight(exp: Experiment, source: str) -> FlightSettings | None:
    f = exp.flight
    if f is None:
        return None
    mocap = f.mocap
    port = None
    if mocap.type == "sitl":
        port = mocap.port if mocap.port is not None else _sitl_mocap_port(exp, source)
    land = f.land.height
    if land is None:
        land = exp.ground.height if exp.ground is not None else 0.0
    return FlightSettings(
        mocap=MocapSettings(
            type=mocap.type,
            host=mocap.host,
            port=port,
            options=tuple(sorted(mocap.options.items())),
            rate=mocap.rate,
            max_gap=mocap.max_gap,
        ),
        battery_min=f.battery_min,
        battery_land=f.battery_land,
        setpoint_rate=f.setpoint_rate,
        log_rate=f.log_rate,
        single_controller=f.single_controller,
        payload_controller=f.payload_controller,
        takeoff_duration=f.takeoff.duration,
        taut_tolerance=f.taut.tolerance,
        taut_hold=f.taut.hold,
        taut_timeout=f.taut.timeout,
        transition=f.transition,
        hold=f.hold,
        land_height=land,
        land_speed=f.land.speed,
        timeouts=FlightTimeouts(f.timeouts.connect, f.timeouts.params, f.timeouts.link, f.timeouts.mocap),
    )


def _sitl_mocap_port(exp: Experiment, source: str) -> int:
    """The SITL's stream when flight.mocap.port is not given: the first robot's UDP port - 1."""
    first = exp.robots[0].uri or ""
    port = None
    if first.startswith("udp://"):
        try:
            port = urlparse(first).port
        except ValueError:
            port = None
    if port is None or port < 2:
        raise InputError(
            f"{source}: flight.mocap.port: field required with type sitl unless the first robot has a "
            "udp://127.0.0.1:PORT URI (the stream is then on PORT - 1)"
        )
    return port - 1

