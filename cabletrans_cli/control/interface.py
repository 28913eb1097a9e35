"""The one interface of every controller: `update(t, measurement, reference) -> ControlOutput`.

Four controllers implement it: the Python single-robot controller (`lee.LeeController`) and
payload cascade (`cascade.PayloadController`), and their C firmware twins
(`cabletrans_cli.firmware.controllers`). One instance runs per robot and sees only that robot's
`Measurement`: its own state, the payload's and the team's positions, as it would in flight.
"""

from __future__ import annotations

from enum import Enum
from typing import NamedTuple, Optional, Protocol, Sequence

from cabletrans_cli import vec3 as v
from cabletrans_cli.control.trajectory import Reference
from cabletrans_cli.model import MotorForces
from cabletrans_cli.state import PayloadState, RobotState
from cabletrans_cli.vec3 import Quat, Vec


class Measurement(NamedTuple):
    """What one robot's controller knows at a tick."""

    robot: RobotState  # its own state
    payload: Optional[PayloadState]  # None without a payload
    team: tuple[Vec, ...]  # m, every robot's position in team order, its own included


class Command(NamedTuple):
    """One control tick's output for one robot."""

    thrust: float  # N, collective
    torque: Vec  # N m, body frame
    motor_forces: MotorForces  # N, after the mixer and its limits
    q_desired: Quat  # desired attitude (x, y, z, w)
    mu_desired: Vec = v.ZERO  # N, desired cable force on the payload (zero without payload)


class Allocation(NamedTuple):
    """A cable-force allocation: every robot's desired force, as this robot computed it."""

    mu: tuple[Vec, ...]  # N, desired force of each cable on the payload
    method: str  # an AllocationMethod value
    status: str  # SOLVED, or why a fallback was used (see fallback_status)
    iterations: int = 0
    solve_time_us: float = 0.0


class ControlOutput(NamedTuple):
    command: Command
    allocation: Optional[Allocation]  # None for the single-robot controller


class Controller(Protocol):
    def update(self, t: float, measurement: Measurement, reference: Reference) -> ControlOutput: ...


class ControllerKind(Enum):
    """What a robot runs: nothing (motors stopped), the single-robot controller, the cascade."""

    off = "off"
    single = "single"
    payload = "payload"


OFF = ControlOutput(Command(0.0, v.ZERO, (0.0, 0.0, 0.0, 0.0), v.IDENTITY_QUAT, v.ZERO), None)  # motors stopped


SOLVED = "solved"  # an allocation's status when its answer was used


class TeamOutputs(Sequence[ControlOutput]):
    """One control tick's outputs of a whole team, robot by robot, with the two things a
    simulation reads at every tick: the motor commands and the allocations that fell back."""

    def __init__(self, outputs: Sequence[ControlOutput]):
        self._outputs = outputs

    def __len__(self) -> int:
        return len(self._outputs)

    def __getitem__(self, robot):
        return self._outputs[robot]

    def __iter__(self):
        return iter(self._outputs)

    def motor_commands(self) -> list[MotorForces]:
        """N: what each robot's motors are told, as the physics takes them."""
        return [o.command.motor_forces for o in self]

    def failures(self) -> list[tuple[int, str]]:
        """(robot, status) of every allocation that could not use its QP's answer."""
        return [(i, o.allocation.status) for i, o in enumerate(self)
                if o.allocation is not None and o.allocation.status != SOLVED]


# what an allocation falls back to when its QP is not solved (Python and C alike)
LAST_FEASIBLE = "last feasible"
MIN_NORM = "min_norm"


def fallback_status(reason: str, used: str) -> str:
    """The status of an allocation that could not use its QP's answer."""
    return f"{reason}; using {used}"
