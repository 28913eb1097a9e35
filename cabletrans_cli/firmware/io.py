"""Moving data across the C boundary: a measurement and a reference into ct_input, ct_output
back into the controller interface's Command and Allocation. Values cross as float32, exactly
what the on-board controller receives."""

from __future__ import annotations

import math

from cabletrans_cli.control.interface import Allocation, Command, Measurement
from cabletrans_cli.firmware.native import allocation_status
from cabletrans_cli.state import RobotState
from cabletrans_cli.vec3 import Quat, Vec


def set_vec(target, values) -> None:
    target.x, target.y, target.z = values


def vec(c) -> Vec:
    return (c.x, c.y, c.z)


def set_quat(target, values) -> None:
    target.x, target.y, target.z, target.w = values


def set_robot(inp, r: RobotState) -> None:
    """ct_input's own state."""
    set_vec(inp.position, r.position)
    set_vec(inp.velocity, r.velocity)
    set_quat(inp.attitude, r.attitude)
    set_vec(inp.body_rate, r.body_rate)


def set_measurement(inp, m: Measurement) -> None:
    """ct_input's measured part: own state, the payload (if any), the team's positions."""
    set_robot(inp, m.robot)
    if m.payload is not None:
        set_vec(inp.payload_position, m.payload.position)
        set_vec(inp.payload_velocity, m.payload.velocity)
        if m.payload.attitude is not None:  # a rigid payload's
            set_quat(inp.payload_attitude, m.payload.attitude)
            set_vec(inp.payload_body_rate, m.payload.body_rate)
    team = inp.team_positions
    for k, p in enumerate(m.team):
        set_vec(team[k], p)


def set_reference(inp, position: Vec, velocity: Vec, acceleration: Vec, yaw: float) -> None:
    """ct_input's reference: of the payload for the cascade, of the robot otherwise."""
    set_vec(inp.ref_position, position)
    set_vec(inp.ref_velocity, velocity)
    set_vec(inp.ref_acceleration, acceleration)
    inp.ref_yaw = yaw


def set_attitude_reference(inp, attitude: Quat, body_rate: Vec) -> None:
    """ct_input's reference attitude of a rigid payload, turning at the steady body_rate."""
    set_quat(inp.ref_attitude, attitude)
    set_vec(inp.ref_body_rate, body_rate)


SETPOINT_NUMBERS = ("mode_x", "mode_y", "mode_z", "mode_roll", "mode_pitch", "mode_yaw", "mode_quat",
                    "roll", "pitch", "yaw", "yaw_rate", "thrust")


def set_setpoint(c, sp) -> None:
    """A ct_setpoint from a setpoint with the same fields (the SITL commander's Setpoint)."""
    for name in SETPOINT_NUMBERS:
        setattr(c, name, getattr(sp, name))
    set_vec(c.position, sp.position)
    set_vec(c.velocity, sp.velocity)
    set_vec(c.acceleration, sp.acceleration)
    set_quat(c.quaternion, sp.quaternion)
    c.velocity_body = int(sp.velocity_body)


def reference_of(inp) -> tuple[Vec, Vec, Vec, float]:
    """(position, velocity, acceleration, yaw) of the reference in ct_input."""
    return vec(inp.ref_position), vec(inp.ref_velocity), vec(inp.ref_acceleration), inp.ref_yaw


def command(out) -> Command:
    q = out.q_desired
    return Command(out.thrust, vec(out.torque), tuple(out.motor_forces), (q.x, q.y, q.z, q.w), vec(out.mu_desired))


def allocation(out, team_size: int, method: str, solve_time_us: float) -> Allocation:
    """The team's allocation of the last payload tick, with its status as the logs write it."""
    mu = tuple(vec(out.mu[k]) for k in range(team_size))
    finite = all(math.isfinite(c) for m in mu for c in m)
    return Allocation(mu, method, allocation_status(out.qp_status, out.qp_fallback, finite), out.qp_iterations,
                      solve_time_us)
