"""One controller instance per robot, as the config says: the Python reference or the C firmware,
single-robot or payload cascade; every one behind the controller interface (control.interface).
A simulation steps them as a team (`build_team`): the Python instances one after the other, the
firmware's in one C call per tick (firmware.team)."""

from __future__ import annotations

from typing import Sequence

from cabletrans_cli.config import Implementation, TeamConfig
from cabletrans_cli.control.allocation import make_allocator
from cabletrans_cli.control.cascade import PayloadController
from cabletrans_cli.control.rigid import RigidPayloadController
from cabletrans_cli.control.interface import OFF, Controller, ControllerKind, Measurement, TeamOutputs
from cabletrans_cli.control.lee import LeeController
from cabletrans_cli.control.track import PayloadTrack
from cabletrans_cli.control.trajectory import Reference
from cabletrans_cli.state import PayloadState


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
    arguments = (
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
        config.controller.payload_acceleration_filter,
    )
    body = config.payload.rigid
    if body is None:
        return PayloadController(*arguments)
    return RigidPayloadController(*arguments, attachment=r.attachment, inertia=body.inertia,
                                  payload_attitude_gains=r.gains.payload_attitude, attitude=body.held_attitude,
                                  attitude_rate=body.held_rate)


def controller(config: TeamConfig, index: int, kind: ControllerKind) -> Controller | None:
    """A fresh instance of `kind` for robot `index` (None: off)."""
    if kind is ControllerKind.off:
        return None
    return (payload_controller if kind is ControllerKind.payload else single_controller)(config, index)


class ControllerTeam:
    """Every robot's controller, stepped together; a robot's kind can change between ticks."""

    def __init__(self, config: TeamConfig, kind: ControllerKind):
        self.config = config
        n = len(config.robots)
        self.controllers = [controller(config, i, kind) for i in range(n)]
        alpha = config.controller.payload_velocity_filter
        self._tracks = [PayloadTrack(alpha) for _ in range(n)]  # each robot's, with sensing
        self._arrived = [None] * n  # s: when each robot's newest frame arrived
        self.measured: list[Measurement] | None = None  # what the controllers got last, with sensing

    def run(self, robot: int, kind: ControllerKind) -> None:
        """Robot `robot` runs a fresh controller of `kind` from the next tick (no memory)."""
        self.controllers[robot] = controller(self.config, robot, kind)
        self._tracks[robot] = PayloadTrack(self.config.controller.payload_velocity_filter)
        self._arrived[robot] = None

    def update(self, t: float, state, references: Sequence[Reference | None], views=None) -> TeamOutputs:
        """Every robot's output at time t (s): robot i tracks references[i], or is off (None).
        views: what each robot knows (sensing.View); None: the true state."""
        if views is None:
            positions = tuple(r.position for r in state.robots)
            measured = [Measurement(r, state.payload, positions) for r in state.robots]
        else:
            measured = [self._measured(i, view) for i, view in enumerate(views)]
            self.measured = measured
        return TeamOutputs([
            OFF if c is None or ref is None else c.update(t, m, ref)
            for c, m, ref in zip(self.controllers, measured, references)
        ])

    def _measured(self, robot: int, view) -> Measurement:
        """Robot `robot`'s measurement from its view: the payload as its tracker has it."""
        frame, track = view.frame, self._tracks[robot]
        if frame.payload is not None and frame.arrived != self._arrived[robot]:
            last = self._arrived[robot]
            track.update(frame.payload, frame.arrived - last if last is not None else 0.0, frame.payload_attitude)
            self._arrived[robot] = frame.arrived
        payload = None
        if frame.payload is not None:
            payload = PayloadState(track.position, track.velocity, track.attitude,
                                   track.body_rate if track.attitude is not None else None)
        return Measurement(view.robot, payload, view.team)


def build_team(config: TeamConfig, kind: ControllerKind):
    """The team's controllers, each robot running `kind` at first: a ControllerTeam, or with
    the firmware implementation a firmware.team.FirmwareTeam (same interface, one C call)."""
    if config.controller.implementation is Implementation.firmware:
        from cabletrans_cli.firmware.team import FirmwareTeam

        return FirmwareTeam(config, kind)
    return ControllerTeam(config, kind)
