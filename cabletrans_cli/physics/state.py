"""What every physics backend hands back: the system's state, and what one step applied."""

from __future__ import annotations

from typing import NamedTuple

from cabletrans_cli.model import MotorForces
from cabletrans_cli.state import PayloadState, RobotState
from cabletrans_cli.vec3 import Vec


class State(NamedTuple):
    """Full system state at time t. Without a payload, cables/payload are None."""

    t: float  # s
    robots: tuple[RobotState, ...]
    payload: PayloadState | None = None
    cable_directions: tuple[Vec, ...] | None = None  # q_i, unit, robot -> payload (taut model's coordinates)
    cable_rates: tuple[Vec, ...] | None = None  # w_i, rad/s, perpendicular to q_i (taut model's coordinates)
    motors: tuple[MotorForces, ...] | None = None  # N, what each robot's motors produce now (None: ideal)


class Forces(NamedTuple):
    """What one step applied: useful for logs, tests and slack detection."""

    thrust: tuple[float, ...]  # N per robot, produced (after the motors' limits and lag)
    torque: tuple[Vec, ...]  # N m per robot, body frame
    tensions: tuple[float, ...]  # N per cable (taut model: negative when the rod pushes; hybrid: 0 when slack)
    payload_acceleration: Vec | None  # m/s^2 (taut model)
    motor_forces: tuple[MotorForces, ...] = ()  # N per robot and motor, produced
    contacts: tuple[tuple[str, str], ...] = ()  # bodies touching ("ground", a robot's name, "payload")


DIVERGED = 1e4  # m or rad/s: a position or body rate beyond it has diverged


def is_finite(state: State, bound: float = DIVERGED) -> bool:
    """False once the state holds NaN/inf or leaves a sane envelope (diverged).

    Positions and rates suffice: a non-finite velocity reaches the positions one step later.
    Comparisons with NaN are false, so NaN fails every check here.
    """
    for r in state.robots:
        p, w = r.position, r.body_rate
        if not (abs(p[0]) < bound and abs(p[1]) < bound and abs(p[2]) < bound):
            return False
        if not abs(w[0]) + abs(w[1]) + abs(w[2]) < bound:
            return False
    return True
