"""The C controllers behind the controller interface (`control.interface`): the firmware twins
of control.lee.LeeController and control.cascade.PayloadController.

Each instance owns its own C parameter, state and output structs: one per robot, as on board.
"""

from __future__ import annotations

import time

from cabletrans_cli.config import TeamConfig
from cabletrans_cli.control.interface import ControlOutput, Measurement
from cabletrans_cli.control.trajectory import Reference, payload_attitude_at
from cabletrans_cli.firmware import io
from cabletrans_cli.firmware.native import ffi, lib
from cabletrans_cli.firmware.params import parameters


class _FirmwareController:
    def __init__(self, config: TeamConfig, index: int):
        self.params = parameters(config, index)
        self.state = ffi.new("ct_state *")
        lib.ct_reset(self.state)
        self.input = ffi.new("ct_input *")
        self.output = ffi.new("ct_output *")

    def _pack(self, measurement: Measurement, reference: Reference) -> None:
        io.set_measurement(self.input, measurement)
        io.set_reference(self.input, reference.position, reference.velocity, reference.acceleration, reference.yaw)


class FirmwareLeeController(_FirmwareController):
    """ct_single_update: the single-robot controller."""

    def update(self, t: float, measurement: Measurement, reference: Reference) -> ControlOutput:
        self._pack(measurement, reference)
        lib.ct_single_update(self.params, self.state, self.input, self.output)
        return ControlOutput(io.command(self.output), None)


class FirmwarePayloadController(_FirmwareController):
    """ct_payload_update: the payload cascade with min-norm or QP allocation (with a rigid
    payload's attitude loop and Eq. 3)."""

    def __init__(self, config: TeamConfig, index: int):
        super().__init__(config, index)
        self.method = config.controller.allocation.value
        self.team_size = len(config.robots)
        self.body = config.payload.rigid

    def update(self, t: float, measurement: Measurement, reference: Reference) -> ControlOutput:
        self._pack(measurement, reference)
        if self.body is not None:
            io.set_attitude_reference(self.input, *payload_attitude_at(reference, self.body.held_attitude,
                                                                       self.body.held_rate, t))
        start = time.perf_counter_ns()
        lib.ct_payload_update(self.params, self.state, self.input, self.output)
        elapsed_us = (time.perf_counter_ns() - start) / 1000.0
        allocation = io.allocation(self.output, self.team_size, self.method, elapsed_us)
        return ControlOutput(io.command(self.output), allocation)
