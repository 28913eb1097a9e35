"""One controller instance per robot, as the config says: the Python reference or the C firmware,
single-robot or payload cascade; every one behind the controller interface (control.interface).
A simulation steps them as a team (`build_team`): the Python instances one after the other, the
firmware's in one C call per tick (firmware.team)."""

from __future__ import annotations

from typing import Sequence

from cabletrans_cli.config import Implementation, TeamConfig
from cabletrans_cli.control.allocation import make_allocator
from cabletrans_cli.control.cascade import PayloadController
from cabletrans_cli.control.interface import OFF, Controller, ControllerKind, Measurement, TeamOutputs
from cabletrans_cli.control.lee import LeeController
from cabletrans_cli.control.trajectory import Reference


def build_controllers(config: TeamConfig) -> list[Controller]:
    """What a run tracks its reference with: the payload cascade with a payload, else the
    single-robot controller. Independent instances: no state is shared between robots."""
    return [payload_controller(config, i) if config.has_payload else single_controller(config, i)
            for i in range(len(config.robots))]


def single_controller(config: TeamConfig, index: int) -> Controller:
    """Robot `index`'s single-robot controller, a fresh instance."""
    if config.controller.implementation is Implementation.firmware:
        from cabletrans_cli.firmware.controllers import FirmwareLeeController

        return FirmwareLeeController(config, index)
    r = config.robots[index]
    return LeeController(r.model, r.gains.position, r.gains.attitude, config.gravity, config.controller.period)


def payload_controller(config: TeamConfig, index: int) -> Controller:
    """Robot `index`'s payload cascade, a fresh instance (needs a payload)."""
    if config.controller.implementation is Implementation.firmware:
        from cabletrans_cli.firmware.controllers import FirmwarePayloadController

        return FirmwarePayloadController(config, index)
    r = config.robots[index]
    return PayloadController(
        r.index,
        r.model,
        r.cable.length,
        config.payload.mass,
        make_allocator(config),
        r.gains.payload,
        r.gains.cable,
        r.gains.attitude,
        config.controller.payload_acceleration,
        config.gravity,
        config.controller.period,
    )


def controller(config: TeamConfig, index: int, kind: ControllerKind) -> Controller | None:
    """A fresh instance of `kind` for robot `index` (None: off)."""
    if kind is ControllerKind.off:
        return None
    return (payload_controller if kind is ControllerKind.payload else single_controller)(config, index)


class ControllerTeam:
    """Every robot's controller, stepped together; a robot's kind can change between ticks."""

    def __init__(self, config: TeamConfig, kind: ControllerKind):
        self.config = config
        self.controllers = [controller(config, i, kind) for i in range(len(config.robots))]

    def run(self, robot: int, kind: ControllerKind) -> None:
        """Robot `robot` runs a fresh controller of `kind` from the next tick (no memory)."""
        self.controllers[robot] = controller(self.config, robot, kind)

    def update(self, t: float, state, references: Sequence[Reference | None]) -> TeamOutputs:
        """Every robot's output at time t (s): robot i tracks references[i], or is off (None)."""
        positions = tuple(r.position for r in state.robots)
        return TeamOutputs([
            OFF if c is None or ref is None else c.update(t, Measurement(r, state.payload, positions), ref)
            for c, r, ref in zip(self.controllers, state.robots, references)
        ])


def build_team(config: TeamConfig, kind: ControllerKind):
    """The team's controllers, each robot running `kind` at first: a ControllerTeam, or with
    the firmware implementation a firmware.team.FirmwareTeam (same interface, one C call)."""
    if config.controller.implementation is Implementation.firmware:
        from cabletrans_cli.firmware.team import FirmwareTeam

        return FirmwareTeam(config, kind)
    return ControllerTeam(config, kind)
