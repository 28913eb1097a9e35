"""One virtual Crazyflie: the CRTP services of the stock firmware around our C controller.

It answers what cflib sends (link, platform, parameters, logging, memory, commanders,
localization, supervisor) and, once per control tick, turns the commander's setpoint and the
measured states into motor forces with the C firmware (cabletrans_cli._firmware):
ct_single_update, ct_payload_update or, for setpoints that are not positions,
ct_force_update. Times are simulated seconds since the SITL started (paced to the wall clock).

Commander semantics follow the Crazyflie firmware:
- streaming setpoints (generic commander, legacy RPYT) have priority 2 and disable the
  high-level commander; `notify_setpoint_stop` hands control back (priority 1);
- the high-level commander (priority 1) produces a setpoint every tick while it flies or holds
  a piece; after HL stop it asks for motors off;
- watchdog: a setpoint older than 0.5 s is replaced by level attitude with hover thrust, one
  older than 2 s by motors off;
- emergency stop (localization or supervisor port, or stabilizer.stop) stops the motors;
  the localization/supervisor ones lock the robot until the SITL restarts.

The services are one module each: params.py (parameter port), logs.py (log TOC and blocks),
commander.py (setpoint sources and the watchdog), controller.py (controller switching and the
control tick); this module composes them with the link, platform, memory, localization and
supervisor ports.
"""

from __future__ import annotations

import math
import random
import struct
from dataclasses import dataclass
from typing import Callable

from cabletrans_cli._firmware import ffi, lib
from cabletrans_cli.sitl import crtp
from cabletrans_cli.sitl import vars as tv
from cabletrans_cli.sitl.commander import (
    MAX_DURATION,
    PRIORITY_CRTP,
    PRIORITY_DISABLED,
    PRIORITY_HIGH_LEVEL,
    WATCHDOG_LEVEL,
    WATCHDOG_OFF,
    _STOP,
    Commander,
    Setpoint,
)
from cabletrans_cli.sitl.common import _ZERO, LINK_TIMEOUT, SANE, _Bad, _finite
from cabletrans_cli.sitl.controller import (
    CONTROLLER_AUTO,
    CONTROLLER_LEE,
    CONTROLLER_OOT,
    MODE_ATTITUDE,
    MODE_LEVEL,
    MODE_NAMES,
    MODE_OFF,
    MODE_PAYLOAD,
    MODE_SINGLE,
    PAYLOAD_CONTROLLER,
    Controller,
    Measurement,
)
from cabletrans_cli.sitl.crtp import Packet
from cabletrans_cli.sitl.logs import LogBlock, LogService
from cabletrans_cli.sitl.params import ParamService, _typed
from cabletrans_cli.sitl.planner import Planner, PlannerState

# the names other modules import from here (the services live in their own modules)
__all__ = [
    "BIT_ARMED", "BIT_AUTO_ARMED", "BIT_CAN_BE_ARMED", "BIT_CAN_FLY", "BIT_CRASHED", "BIT_FLYING",
    "BIT_HL_ACTIVE", "BIT_HL_DISABLED", "BIT_HL_FINISHED", "BIT_LOCKED", "BIT_TUMBLED",
    "CONTROLLER_AUTO", "CONTROLLER_LEE", "CONTROLLER_OOT", "DEVICE_TYPE", "ESTOP_WATCHDOG",
    "FIRMWARE_VERSION", "LINK_TIMEOUT", "MAX_DURATION", "MODE_ATTITUDE", "MODE_LEVEL", "MODE_NAMES",
    "MODE_OFF", "MODE_PAYLOAD", "MODE_SINGLE", "PAYLOAD_CONTROLLER", "PRIORITY_CRTP",
    "PRIORITY_DISABLED", "PRIORITY_HIGH_LEVEL", "PROTOCOL_VERSION", "SANE", "WATCHDOG_LEVEL",
    "WATCHDOG_OFF", "Counters", "LogBlock", "Measurement", "Setpoint", "VirtualCrazyflie",
]

PROTOCOL_VERSION = 12  # the CRTP protocol of current firmware (supervisor port, TOC v2)
FIRMWARE_VERSION = b"cabletrans-sitl"
DEVICE_TYPE = b"CF21"

ESTOP_WATCHDOG = 1.0  # s the emergency-stop watchdog stays happy after a ping

# supervisor bits (cflib's Supervisor and the firmware's supervisorGetInfoBitfield)
BIT_CAN_BE_ARMED, BIT_ARMED, BIT_AUTO_ARMED, BIT_CAN_FLY, BIT_FLYING = 0, 1, 2, 3, 4
BIT_TUMBLED, BIT_LOCKED, BIT_CRASHED, BIT_HL_ACTIVE, BIT_HL_FINISHED, BIT_HL_DISABLED = 5, 6, 7, 8, 9, 10


@dataclass
class Counters:
    rx: int = 0
    tx: int = 0
    bad: int = 0  # malformed or unknown packets
    unsupported: int = 0  # well-formed, but a service the SITL does not model
    dropped: int = 0  # streamed datagrams dropped on purpose
    muted: int = 0  # datagrams lost while the endpoint was muted (a fault test's broken link)
    extpos: int = 0  # external positions / poses of this robot
    team_positions: int = 0  # packed positions of the other team members (ctrlTeam.idK)
    payload_positions: int = 0  # packed positions of the payload (ctrlTeam.payloadId)
    setpoints: int = 0


class VirtualCrazyflie(ParamService, LogService, Commander, Controller):
    def __init__(
        self,
        index: int,
        name: str,
        exp,
        table: tv.VarTable,
        boot_params: str = "spec",
        address_id: int | None = None,
        drop: float = 0.0,
        rng: random.Random | None = None,
    ):
        self.index = index
        self.name = name
        self.table = table
        self.has_payload = exp.payload is not None
        self.team_size = len(exp.robots)
        # the last byte of the radio address, as used by packed external positions
        self.address_id = (index + 1) if address_id is None else address_id
        self.drop = drop
        self.rng = rng or random.Random(0)
        self.counters = Counters()
        self.events: list[tuple[float, str, dict]] = []

        self.params = ffi.new("ct_params *")
        self.cstate = ffi.new("ct_state *")
        self.input = ffi.new("ct_input *")
        self.output = ffi.new("ct_output *")
        lib.ct_reset(self.cstate)
        # values that live outside ct_params: the stock firmware's and the on-board glue's
        self.stock_params = {p.full_name: p.default for p in table.params if p.home in (tv.STOCK, tv.GLUE)}
        self._param_get: list[Callable] = []
        self._param_set: list[Callable] = []
        for p in table.params:
            if p.home == tv.PARAMS:
                get, put = tv.field_accessor(self.params, p.field)
            else:
                get, put = self._stock_accessor(p.full_name)
            self._param_get.append(get)
            self._param_set.append(_typed(put, p.type))
        self._boot_parameters(exp, boot_params)
        self._log_get = [self._log_source(var) for var in table.logs]

        # commander
        self.setpoint = _STOP
        self.priority = PRIORITY_DISABLED
        self.planner = Planner()
        self.group_mask = 0
        self.yaw_target = 0.0  # rad, integrates yaw-rate setpoints
        self.locked = False  # emergency stop: until the SITL restarts
        self.armed = True  # the Crazyflie 2.1 arms itself
        self.estop_deadline = math.inf  # emergency-stop watchdog
        self.controller = self._controller_for(int(self.stock_params["stabilizer.controller"]))
        self._reanchor = False  # a controller switch before the first tick, handled then
        self._last_measurement: Measurement | None = None
        self._last_tracked = (_ZERO, _ZERO, 0.0)  # position, velocity, yaw at the last tick
        self.now = 0.0  # s, time of the last control tick
        self.mode = MODE_SINGLE
        self._watchdog_stage = 0  # 0 fresh, 1 level, 2 off (for events)
        self.crashed = False
        self.tilted = False
        self.last_tick_us = 0.0
        self.motors_on_time = 0.0  # s, drains the simulated battery
        self.ext_pos = (math.nan, math.nan, math.nan)
        self.peer_positions: dict[int, tuple] = {}

        # link
        self.muted_until = -math.inf  # s; see SitlServer.mute
        self.client = None  # (host, port) of the last sender
        self.last_rx = -math.inf
        self.blocks: dict[int, LogBlock] = {}

    # -- helpers ----------------------------------------------------------------------

    def event(self, t: float, kind: str, **detail) -> None:
        self.events.append((t, kind, {"robot": self.name, **detail}))

    def supervisor_bits(self) -> int:
        bits = 1 << BIT_AUTO_ARMED
        if not self.locked:
            bits |= 1 << BIT_CAN_BE_ARMED
        if self.armed:
            bits |= 1 << BIT_ARMED
        if self.armed and not self.locked:
            bits |= 1 << BIT_CAN_FLY
        if self.mode != MODE_OFF:
            bits |= 1 << BIT_FLYING
        if self.tilted:
            bits |= 1 << BIT_TUMBLED
        if self.locked:
            bits |= 1 << BIT_LOCKED
        if self.crashed:
            bits |= 1 << BIT_CRASHED
        state = self.planner.state
        if state is PlannerState.flying:
            bits |= 1 << BIT_HL_ACTIVE
            if self.planner.piece is not None and self.planner.current(self.now).finished:
                bits |= 1 << BIT_HL_FINISHED
        if state is PlannerState.disabled:
            bits |= 1 << BIT_HL_DISABLED
        return bits

    # -- packets ----------------------------------------------------------------------

    def handle(self, datagram: bytes, sender, now: float) -> list[bytes]:
        """Answer one datagram; malformed or unknown ones are counted and ignored."""
        self.counters.rx += 1
        packet = Packet.decode(datagram)
        if packet is None:
            self.counters.bad += 1
            return []
        if self.drop > 0.0 and _is_streamed_in(packet) and self.rng.random() < self.drop:
            self.counters.dropped += 1  # lost on the way: the robot never sees it
            return []
        handler = self._HANDLERS.get(packet.port)
        try:
            if handler is None:
                raise _Bad()
            replies = handler(self, packet, now) or []
        except (_Bad, struct.error, IndexError, ValueError, OverflowError):
            self.counters.bad += 1
            return []
        # a well-formed packet makes its sender the link's other end (a reconnecting client
        # comes from a new port); garbage from elsewhere does not take the link over
        if self.client != sender or now - self.last_rx > LINK_TIMEOUT:
            self.event(now, "link_up", client=f"{sender[0]}:{sender[1]}")
        self.client = sender
        self.last_rx = now
        out = []
        for reply in replies:
            if self.drop > 0.0 and _is_streamed_out(reply) and self.rng.random() < self.drop:
                self.counters.dropped += 1
                continue
            out.append(reply.encode())
        self.counters.tx += len(out)
        return out

    def _link(self, pk: Packet, now: float):
        if pk.channel == crtp.LINK_ECHO:
            return [pk]
        if pk.channel == crtp.LINK_SOURCE:
            return [Packet(crtp.LINK, crtp.LINK_SOURCE, crtp.LINK_SOURCE_TEXT.ljust(crtp.MAX_DATA, b"\0"))]
        if pk.channel == crtp.LINK_NULL:
            return [Packet(crtp.LINK, crtp.LINK_NULL, b"")]
        return []  # sink: swallowed, as on board

    def _platform(self, pk: Packet, now: float):
        if pk.channel == crtp.PLATFORM_VERSION:
            command = pk.data[0]
            if command == crtp.VERSION_PROTOCOL:
                return [Packet(crtp.PLATFORM, pk.channel, bytes([command]) + struct.pack("<i", PROTOCOL_VERSION))]
            if command == crtp.VERSION_FIRMWARE:
                return [Packet(crtp.PLATFORM, pk.channel, bytes([command]) + FIRMWARE_VERSION)]
            if command == crtp.VERSION_DEVICE_TYPE:
                return [Packet(crtp.PLATFORM, pk.channel, bytes([command]) + DEVICE_TYPE)]
            raise _Bad()
        if pk.channel == crtp.PLATFORM_COMMAND:
            if not pk.data:
                raise _Bad()
            if pk.data[0] == crtp.PLATFORM_ARMING and len(pk.data) >= 2:
                self._arm(bool(pk.data[1]), now)
            return [pk]  # the firmware echoes platform commands
        self.counters.unsupported += 1  # app channel
        return []

    def _mem(self, pk: Packet, now: float):
        if pk.channel == crtp.MEM_INFO and pk.data[0] == crtp.MEM_INFO_COUNT:
            return [Packet(crtp.MEM, pk.channel, bytes([crtp.MEM_INFO_COUNT, 0]))]  # no memories
        self.counters.unsupported += 1
        return []

    def _localization(self, pk: Packet, now: float):
        data = pk.data
        if pk.channel == crtp.LOC_POSITION:
            self._ext_position(_finite(crtp.unpack("<fff", data)))
            return []
        if pk.channel == crtp.LOC_POSITION_PACKED:
            if not data or len(data) % 7:
                raise _Bad()
            for k in range(0, len(data), 7):
                ident, x, y, z = struct.unpack_from("<Bhhh", data, k)
                self._packed_position(ident, (x / 1000.0, y / 1000.0, z / 1000.0))
            return []
        if pk.channel != crtp.LOC_GENERIC:
            raise _Bad()
        kind = data[0]
        if kind == crtp.LOC_EMERGENCY_STOP:
            self._emergency_stop(now, "localization")
        elif kind == crtp.LOC_EMERGENCY_STOP_WATCHDOG:
            self.estop_deadline = now + ESTOP_WATCHDOG
        elif kind == crtp.LOC_EXT_POSE:
            values = _finite(crtp.unpack("<fffffff", data, 1))
            self._ext_position(values[:3])
        elif kind == crtp.LOC_EXT_POSE_PACKED:
            items = data[1:]
            if not items or len(items) % 11:
                raise _Bad()
            for k in range(0, len(items), 11):
                ident, x, y, z, _quat = struct.unpack_from("<BhhhI", items, k)
                self._packed_position(ident, (x / 1000.0, y / 1000.0, z / 1000.0))
        else:
            self.counters.unsupported += 1  # LPS, GNSS, lighthouse
        return []

    def _ext_position(self, position) -> None:
        self.counters.extpos += 1
        self.ext_pos = tuple(position)

    def _packed_position(self, ident: int, position) -> None:
        if ident == self.address_id:
            self._ext_position(position)
            return
        self.peer_positions[ident] = position
        # counted by what the uploaded team layout says the id is, as the glue would use it
        if ident and ident == self.stock_params["ctrlTeam.payloadId"]:
            self.counters.payload_positions += 1
        elif ident and ident in self._team_ids():
            self.counters.team_positions += 1

    def _team_ids(self) -> set:
        size = min(max(int(self.params.team_size), 0), 10)
        return {self.stock_params[f"ctrlTeam.id{k}"] for k in range(size)}

    def _supervisor(self, pk: Packet, now: float):
        data = pk.data
        command = data[0]
        if pk.channel == crtp.SUPERVISOR_INFO:
            bits = self.supervisor_bits()
            if command == crtp.SUP_GET_STATE_BITFIELD:
                return [Packet(crtp.SUPERVISOR, pk.channel, struct.pack("<BH", crtp.SUP_RESPONSE | command, bits))]
            if 1 <= command <= 11:  # one bit, in bit order starting at command 1
                return [Packet(crtp.SUPERVISOR, pk.channel, bytes([crtp.SUP_RESPONSE | command, (bits >> (command - 1)) & 1]))]
            raise _Bad()
        if pk.channel != crtp.SUPERVISOR_COMMAND:
            raise _Bad()
        if command == crtp.SUP_ARM:
            success = self._arm(bool(data[1]), now)
            return [Packet(crtp.SUPERVISOR, pk.channel, bytes([crtp.SUP_RESPONSE | command, success, self.armed]))]
        if command == crtp.SUP_RECOVER:
            # a locked robot needs a restart; nothing else is ever "crashed" and recoverable here
            return [Packet(crtp.SUPERVISOR, pk.channel, bytes([crtp.SUP_RESPONSE | command, 0, not self.crashed]))]
        if command == crtp.SUP_EMERGENCY_STOP:
            self._emergency_stop(now, "supervisor")
            return []
        if command == crtp.SUP_EMERGENCY_STOP_WATCHDOG:
            self.estop_deadline = now + ESTOP_WATCHDOG
            return []
        raise _Bad()

    def _arm(self, arm: bool, now: float) -> bool:
        if arm and self.locked:
            return False
        if arm != self.armed:
            self.event(now, "arming", armed=arm)
        self.armed = arm
        return True

    def _emergency_stop(self, now: float, source: str) -> None:
        if not self.locked:
            self.event(now, "emergency_stop", source=source)
        self.locked = True

    _HANDLERS = {
        crtp.LINK: _link,
        crtp.PLATFORM: _platform,
        crtp.PARAM: ParamService._param,
        crtp.LOG: LogService._log,
        crtp.MEM: _mem,
        crtp.COMMANDER: Commander._commander,
        crtp.GENERIC_COMMANDER: Commander._generic,
        crtp.HIGH_LEVEL: Commander._high_level,
        crtp.LOCALIZATION: _localization,
        crtp.SUPERVISOR: _supervisor,
    }


def _is_streamed_in(pk: Packet) -> bool:
    """Traffic a lossy link may lose without a client noticing: setpoints, positions, pings.
    Requests and their answers are never dropped (the radio retries them; UDP cannot)."""
    if pk.port in (crtp.COMMANDER, crtp.GENERIC_COMMANDER):
        return pk.channel == crtp.SETPOINT_CHANNEL
    if pk.port == crtp.LOCALIZATION:
        if pk.channel in (crtp.LOC_POSITION, crtp.LOC_POSITION_PACKED):
            return True
        return pk.channel == crtp.LOC_GENERIC and pk.data[:1] in (bytes([crtp.LOC_EXT_POSE]), bytes([crtp.LOC_EXT_POSE_PACKED]))
    return pk.port == crtp.LINK and pk.channel == crtp.LINK_ECHO


def _is_streamed_out(pk: Packet) -> bool:
    return pk.port == crtp.LINK and pk.channel == crtp.LINK_ECHO
