"""The whole team's C controllers, stepped in one call per tick (ct_team_update, firmware/host/).

The simulator's fast path to the same firmware: each robot keeps its own ct_params, ct_state,
ct_input and ct_output, as on board and as in firmware.controllers, and gets the same float32
inputs, so its outputs are those of FirmwareLeeController / FirmwarePayloadController tick for
tick; only the crossing into C happens once per tick for the team instead of field by field.
"""

from __future__ import annotations

import functools
from typing import Sequence

from cabletrans_cli.config import TeamConfig
from cabletrans_cli.control.interface import OFF, Allocation, Command, ControlOutput, Measurement, TeamOutputs
from cabletrans_cli.control.interface import ControllerKind as Kind
from cabletrans_cli.control.trajectory import Reference, payload_attitude_at
from cabletrans_cli.firmware.native import allocation_status, ffi, lib
from cabletrans_cli.firmware.params import parameters
from cabletrans_cli.model import MotorForces
from cabletrans_cli.state import PayloadState, payload_values, robot_values

_KINDS = {Kind.off: lib.CT_TEAM_OFF, Kind.single: lib.CT_TEAM_SINGLE, Kind.payload: lib.CT_TEAM_PAYLOAD}
_STATE, _REFERENCE, _OUTPUT = lib.CT_TEAM_STATE, lib.CT_TEAM_REFERENCE, lib.CT_TEAM_OUTPUT


class FirmwareTeam:
    def __init__(self, config: TeamConfig, kind: Kind):
        n = len(config.robots)
        self.n = n
        self.method = config.controller.allocation.value
        self.params = ffi.new("ct_params[]", n)
        for i in range(n):
            self.params[i] = parameters(config, i)[0]
        self.states = ffi.new("ct_state[]", n)
        self.inputs = ffi.new("ct_input[]", n)
        self.outputs = ffi.new("ct_output[]", n)
        self.kinds = ffi.new("int[]", n)
        self._robots = ffi.new("double[]", n * _STATE)
        self.body = config.payload.rigid if config.payload is not None else None  # a rigid payload's
        self._payload_size = lib.CT_TEAM_RIGID_STATE if self.body is not None else lib.CT_TEAM_PAYLOAD_STATE
        self._payload = ffi.new("double[]", self._payload_size) if config.payload is not None else ffi.NULL
        self._references = ffi.new("double[]", n * _REFERENCE)
        self._stride = _OUTPUT + 3 * n
        self.output_block = ffi.new("double[]", n * self._stride)  # ct_team_update's out
        self._running = [Kind.off] * n
        self._last_commands = (None, None)  # (references and kinds, what commands() made of them)
        # with sensing: each robot's payload tracker (ct_track, as on board), the payload and
        # team positions each robot knows, when its newest frame arrived
        self._alpha = config.controller.payload_velocity_filter
        self.tracks = ffi.new("ct_track[]", n)
        self._payloads = ffi.new("double[]", self._payload_size * n)
        self._team = ffi.new("double[]", 3 * n * n)
        self._arrived = [None] * n
        self._views = None
        for i in range(n):
            self.run(i, kind)

    def run(self, robot: int, kind: Kind) -> None:
        """Robot `robot` runs a fresh controller of `kind` from the next tick (controllerInit:
        no memory)."""
        lib.ct_reset(self.states + robot)
        lib.ct_track_reset(self.tracks + robot)
        self._arrived[robot] = None
        self._running[robot] = kind  # written into self.kinds by each update

    def update(self, t: float, state, references: Sequence[Reference | None], views=None) -> TeamOutputs:
        """Every robot's output at time t (s): robot i tracks references[i], or is off (None).
        views: what each robot knows (sensing.View); None: the true state."""
        n = self.n
        robots = state.robots if views is None else [view.robot for view in views]
        self._robots[0 : n * _STATE] = robot_values(robots)
        payload, stride, team = self._payload, 0, ffi.NULL
        if views is not None:
            payload, stride, team = self._measured(views), self._payload_size, self._team
        elif state.payload is not None:
            self._payload[0 : self._payload_size] = payload_values(state.payload)
        kinds, refs = self.commands(references, t)
        self._references[0 : n * _REFERENCE] = refs
        self.kinds[0:n] = kinds
        lib.ct_team_update(n, self.params, self.states, self.inputs, self.outputs, self.kinds, self._robots,
                           payload, stride, team, self._references, self.output_block)
        return self.outputs_from(ffi.unpack(self.output_block, n * self._stride), kinds)

    def outputs_from(self, block: list[float], kinds: list[int]) -> TeamOutputs:
        """The outputs in the values of a team output block (ct_team_update's out) of a tick
        that ran the robots' kinds (CT_TEAM_*)."""
        return _Outputs(self, block, kinds)

    def _measured(self, views):
        """Each robot's payload as its tracker has it (ct_track_update on every new frame, as
        on board) and the team's positions it knows, into the team call's inputs."""
        self._views = views
        if views[0].frame.payload is None:
            self._team[0 : len(self._team)] = [c for view in views for p in view.team for c in p]
            return ffi.NULL
        for i, view in enumerate(views):
            frame = view.frame
            if frame.arrived != self._arrived[i]:
                last = self._arrived[i]
                dt = frame.arrived - last if last is not None else 0.0
                if self.body is not None:
                    lib.ct_track_update_pose(self.tracks + i, self._alpha, frame.payload, frame.payload_attitude, dt)
                else:
                    lib.ct_track_update(self.tracks + i, self._alpha, frame.payload, dt)
                self._arrived[i] = frame.arrived
        self._payloads[0 : self._payload_size * self.n] = [
            c for track in self.tracks[0 : self.n] for c in payload_values(self._tracked(track))]
        self._team[0 : len(self._team)] = [c for view in views for p in view.team for c in p]
        return self._payloads

    @property
    def measured(self) -> list[Measurement] | None:
        """What the controllers got last, with sensing (their own estimates, the payload as
        each robot's tracker has it, the team's positions)."""
        if self._views is None:
            return None
        return [Measurement(view.robot, self._tracked(track) if view.frame.payload is not None else None, view.team)
                for view, track in zip(self._views, self.tracks[0 : self.n])]

    def _tracked(self, track) -> PayloadState:
        """The payload as a robot's tracker has it."""
        p, w = track.position, track.velocity
        if self.body is None:
            return PayloadState((p.x, p.y, p.z), (w.x, w.y, w.z))
        q, r = track.attitude, track.body_rate
        return PayloadState((p.x, p.y, p.z), (w.x, w.y, w.z), (q.x, q.y, q.z, q.w), (r.x, r.y, r.z))

    def commands(self, references: Sequence[Reference | None], t: float = 0.0) -> tuple[list[int], list[float]]:
        """What ct_team_update takes for these references at time t (s): each robot's kind (off
        without a reference) and the references' values (CT_TEAM_REFERENCE per robot, a rigid
        payload's held attitude at t included). The same references as the last call's (a
        hover's, tick after tick) give the same lists back."""
        turning = self.body is not None and any(self.body.held_rate)
        key = (tuple(references), tuple(self._running), t if turning else None)
        if key == self._last_commands[0]:
            return self._last_commands[1]
        refs: list[float] = []
        kinds = []
        for ref, kind in zip(references, self._running):
            if ref is None or kind is Kind.off:
                refs += _NO_REFERENCE
                kinds.append(lib.CT_TEAM_OFF)
            else:
                refs.extend((*ref.position, *ref.velocity, *ref.acceleration, ref.yaw, *self._attitude(ref, t)))
                kinds.append(_KINDS[kind])
        self._last_commands = key, (kinds, refs)
        return kinds, refs

    def _attitude(self, reference: Reference, t: float) -> tuple[float, ...]:
        """A rigid payload's reference attitude and body rate at t (a point mass's: unused)."""
        if self.body is None:
            return _LEVEL
        attitude, rate = payload_attitude_at(reference, self.body.held_attitude, self.body.held_rate, t)
        return (*attitude, *rate)

    def output(self, robot: int, kind: int, out: list[float]) -> ControlOutput:
        """Robot `robot`'s ControlOutput from the values of the team's output block."""
        if kind == lib.CT_TEAM_OFF:
            return OFF
        k = robot * self._stride
        thrust, tx, ty, tz, f1, f2, f3, f4, qx, qy, qz, qw, mx, my, mz, status, fallback, iterations, us, finite = \
            out[k : k + _OUTPUT]
        command = Command(thrust, (tx, ty, tz), (f1, f2, f3, f4), (qx, qy, qz, qw), (mx, my, mz))
        allocation = None
        if kind == lib.CT_TEAM_PAYLOAD:
            it = iter(out[k + _OUTPUT : k + self._stride])
            text = _status(int(status), int(fallback), bool(finite))
            allocation = Allocation(tuple(zip(it, it, it)), self.method, text, int(iterations), us)
        return ControlOutput(command, allocation)


class _Outputs(TeamOutputs):
    """One tick's outputs, built from the C output block only where asked for: most ticks need
    just the motor commands and the allocations' statuses."""

    def __init__(self, team: FirmwareTeam, values: list[float], kinds: list[int]):
        super().__init__([None] * len(kinds))
        self._team, self._values, self._kinds = team, values, kinds

    def __getitem__(self, robot):
        if isinstance(robot, slice):
            return [self[i] for i in range(len(self))[robot]]
        output = self._outputs[robot]
        if output is None:
            output = self._outputs[robot] = self._team.output(robot, self._kinds[robot], self._values)
        return output

    def __iter__(self):
        return (self[robot] for robot in range(len(self._kinds)))

    def motor_commands(self) -> list[MotorForces]:
        values, stride = self._values, self._team._stride
        return [OFF.command.motor_forces if kind == lib.CT_TEAM_OFF else tuple(values[k + 4 : k + 8])
                for kind, k in zip(self._kinds, range(0, len(values), stride))]

    def failures(self) -> list[tuple[int, str]]:
        values, stride = self._values, self._team._stride
        out = []
        for i, kind in enumerate(self._kinds):
            if kind == lib.CT_TEAM_PAYLOAD:
                status, fallback, _, _, finite = values[i * stride + 15 : i * stride + _OUTPUT]
                if status != lib.CT_QP_SOLVED or fallback != lib.CT_FALLBACK_NONE or not finite:
                    out.append((i, _status(int(status), int(fallback), bool(finite))))
        return out


_NO_REFERENCE = [0.0] * _REFERENCE
_LEVEL = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)  # a point mass's unused attitude reference


@functools.lru_cache(maxsize=None)
def _status(status: int, fallback: int, finite: bool) -> str:
    return allocation_status(status, fallback, finite)
