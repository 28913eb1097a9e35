"""The out-of-tree controller of one virtual robot: what firmware/crazyflie/controller_oot.c
does on board, step for step, around the same C library.

Its inputs: its own state from the estimator; the payload from the packed positions of id
ctrlTeam.payloadId through the library's tracker (ct_track_update: the velocity by
differencing over the arrival times, low-pass filtered by ctrlPayload.velAlpha); the team from
the packed positions of ids ctrlTeam.id0..id9 (id 0: none), each kept at its last value through
a gap; the setpoint through ct_setpoint_input. A rigid payload (ctrlRigid.type 1): its pose
from the app channel (firmware.app_channel, what the image's app task receives) through
ct_track_update_pose, and its reference attitude the last the app channel brought (level and
still until then). It counts its ticks (ctOut.ticks) and says what
its last tick did (ctOut.command); its ct_input and ct_output are the ctOut / ctrlPayload log
variables, which keep their last values while another controller runs.
"""

from __future__ import annotations

import time

from cabletrans_cli.firmware import app_channel, io
from cabletrans_cli.firmware.native import MAX_ROBOTS, ffi, lib
from cabletrans_cli.sitl.commander import Setpoint
from cabletrans_cli.sitl.localization import Localization
from cabletrans_cli.sitl.onboard import Onboard
from cabletrans_cli.state import RobotState


class Glue:
    def __init__(self, onboard: Onboard, localization: Localization, index: int):
        self.onboard = onboard
        self.localization = localization
        self.index = index
        self.track = ffi.new("ct_track *")
        self.setpoint = ffi.new("ct_setpoint *")
        self.ticks = 0
        self.command = lib.CT_COMMAND_TRACK
        self.tick_us = 0.0  # the last tick's duration, ctrlPayload.qpUs
        self._payload_seen: float | None = None  # arrival time of the payload position last tracked
        self._pose: tuple[float, tuple, tuple] | None = None  # (arrival s, position, attitude), the app channel's
        self._reference: tuple[tuple, tuple] = ((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))  # attitude, body rate
        self.init()

    def app_packet(self, data: bytes, now: float) -> None:
        """An app-channel packet, as the image's app task takes it: a rigid payload's pose or its
        reference attitude; anything else is ignored."""
        parsed = app_channel.parse(data)
        if parsed is None:
            return
        kind, values = parsed
        if kind == app_channel.PAYLOAD_POSE:
            self._pose = (now, values[:3], values[3:])
        else:
            self._reference = (values[:4], values[4:])

    def init(self) -> None:
        """controllerOutOfTreeInit, on every switch to it: no memory (integrals, warm start,
        the payload's velocity)."""
        lib.ct_reset(self.onboard.state)
        lib.ct_track_reset(self.track)
        self._payload_seen = None

    def tick(self, estimate: RobotState, setpoint: Setpoint):
        """One controllerOutOfTree call; returns its ct_output."""
        start = time.perf_counter_ns()
        onboard = self.onboard
        inp, stock = onboard.input, onboard.stock
        io.set_robot(inp, estimate)
        peers = self.localization.peers
        if onboard.params.payload_type == lib.CT_PAYLOAD_RIGID:
            self._track_pose(inp)
        else:
            payload_id = int(stock["ctrlTeam.payloadId"])
            payload = peers.get(payload_id) if payload_id else None
            if payload is not None and payload[0] != self._payload_seen:
                interval = payload[0] - self._payload_seen if self._payload_seen is not None else 0.0
                self._payload_seen = payload[0]
                lib.ct_track_update(self.track, onboard.params.payload_velocity_alpha, _cvec(payload[1]), interval)
        inp.payload_position = self.track.position
        inp.payload_velocity = self.track.velocity
        for k in range(min(max(int(onboard.params.team_size), 0), MAX_ROBOTS)):
            if k == onboard.params.index:
                inp.team_positions[k] = inp.position
                continue
            ident = int(stock[f"ctrlTeam.id{k}"])
            seen = peers.get(ident) if ident else None
            if seen is not None:
                io.set_vec(inp.team_positions[k], seen[1])
        io.set_setpoint(self.setpoint, setpoint)
        lib.ct_setpoint_input(onboard.params, self.setpoint, inp.payload_position, inp)
        lib.ct_payload_update(onboard.params, onboard.state, inp, onboard.output)
        self.ticks = (self.ticks + 1) & 0xFFFFFFFF
        self.command = inp.command
        self.tick_us = (time.perf_counter_ns() - start) / 1000.0
        return onboard.output

    def _track_pose(self, inp) -> None:
        """A rigid payload's newest pose into the track; its attitude, body rate and reference
        attitude into the input."""
        pose = self._pose
        if pose is not None and (self.track.count == 0 or pose[0] != self._payload_seen):
            interval = pose[0] - self._payload_seen if self._payload_seen is not None and self.track.count else 0.0
            self._payload_seen = pose[0]
            attitude = ffi.new("ct_quat *", tuple(pose[2]))[0]
            lib.ct_track_update_pose(self.track, self.onboard.params.payload_velocity_alpha, _cvec(pose[1]),
                                     attitude, interval)
        inp.payload_attitude = self.track.attitude
        inp.payload_body_rate = self.track.body_rate
        io.set_attitude_reference(inp, *self._reference)


class StockController:
    """What stands in for every stock controller (PID, Mellinger, INDI, Brescianini, Lee): the
    library's single-robot controller on the robot's own estimate and the same setpoint rules,
    with the robot's ct_params, in its own memory."""

    def __init__(self, onboard: Onboard):
        self.params = onboard.params
        self.state = ffi.new("ct_state *")
        self.input = ffi.new("ct_input *")
        self.output = ffi.new("ct_output *")
        self.setpoint = ffi.new("ct_setpoint *")

    def init(self) -> None:
        lib.ct_reset(self.state)

    def tick(self, estimate: RobotState, setpoint: Setpoint):
        io.set_robot(self.input, estimate)
        io.set_setpoint(self.setpoint, setpoint)
        lib.ct_setpoint_input(self.params, self.setpoint, self.input.position, self.input)
        lib.ct_single_update(self.params, self.state, self.input, self.output)
        return self.output


def _cvec(values):
    c = ffi.new("ct_vec3 *")
    io.set_vec(c, values)
    return c[0]
