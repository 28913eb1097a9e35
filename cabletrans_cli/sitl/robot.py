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
"""

from __future__ import annotations

import math
import random
import struct
import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

from cabletrans_cli import vec3 as v
from cabletrans_cli._firmware import ffi, lib
from cabletrans_cli.sitl import crtp
from cabletrans_cli.sitl import vars as tv
from cabletrans_cli.sitl.crtp import Packet
from cabletrans_cli.sitl.planner import Planner, PlannerState

PROTOCOL_VERSION = 12  # the CRTP protocol of current firmware (supervisor port, TOC v2)
FIRMWARE_VERSION = b"cabletrans-sitl"
DEVICE_TYPE = b"CF21"

WATCHDOG_LEVEL = 0.5  # s without a setpoint: level attitude, hover thrust
WATCHDOG_OFF = 2.0  # s without a setpoint: motors off
ESTOP_WATCHDOG = 1.0  # s the emergency-stop watchdog stays happy after a ping
LINK_TIMEOUT = 1.0  # s without any packet: the link is down, log blocks are reset
MAX_DURATION = 3600.0  # s, longest high-level piece accepted
PRIORITY_DISABLED, PRIORITY_HIGH_LEVEL, PRIORITY_CRTP = 0, 1, 2

# stabilizer.controller values (the firmware's ControllerType with an out-of-tree controller)
CONTROLLER_AUTO, CONTROLLER_OOT, CONTROLLER_LEE = 0, 5, 6
PAYLOAD_CONTROLLER = CONTROLLER_OOT

# ctOut.mode
MODE_OFF, MODE_SINGLE, MODE_PAYLOAD, MODE_LEVEL, MODE_ATTITUDE = 0, 1, 2, 3, 4
MODE_NAMES = {
    MODE_OFF: "motors off",
    MODE_SINGLE: "single-robot controller",
    MODE_PAYLOAD: "payload controller",
    MODE_LEVEL: "watchdog level hover",
    MODE_ATTITUDE: "attitude setpoint",
}

# supervisor bits (cflib's Supervisor and the firmware's supervisorGetInfoBitfield)
BIT_CAN_BE_ARMED, BIT_ARMED, BIT_AUTO_ARMED, BIT_CAN_FLY, BIT_FLYING = 0, 1, 2, 3, 4
BIT_TUMBLED, BIT_LOCKED, BIT_CRASHED, BIT_HL_ACTIVE, BIT_HL_FINISHED, BIT_HL_DISABLED = 5, 6, 7, 8, 9, 10

_ZERO = (0.0, 0.0, 0.0)
_QP_STATUS = {0: "solved", 1: "primal infeasible", 2: "maximum iterations reached", 3: "bad input"}
_FALLBACK = {1: "last feasible", 2: "min_norm"}


class Setpoint(NamedTuple):
    """What the commander hands the controller (positions of the tracked body)."""

    kind: str  # "position", "velocity", "hover" (body velocity, absolute z), "attitude", "stop"
    source: str  # "crtp" or "hl"
    timestamp: float  # s
    position: tuple = _ZERO  # m
    velocity: tuple = _ZERO  # m/s (body frame x, y for "hover")
    acceleration: tuple = _ZERO  # m/s^2
    yaw: float | None = None  # rad, absolute; None: keep the integrated yaw target
    yaw_rate: float = 0.0  # rad/s
    roll: float = 0.0  # rad, "attitude"
    pitch: float = 0.0  # rad (standard sign), "attitude"
    thrust: float = 0.0  # N, "attitude"


_STOP = Setpoint("stop", "boot", -math.inf)


class Measurement(NamedTuple):
    """What the robot's controller is fed each tick (the simulated truth, see docs/sitl.md)."""

    robot: object  # dynamics.RobotState of this robot
    payload: object | None  # dynamics.PayloadState
    team: tuple  # positions of every robot, spec order


@dataclass
class LogBlock:
    ident: int
    ops: list = field(default_factory=list)  # (LogVar, fetch type code)
    period_ms: int = 0
    next_due_ms: float = math.inf  # whole milliseconds: float sums of ticks would drift off the grid
    running: bool = False

    def size(self) -> int:
        return sum(_FETCH_SIZE[code] for _, code in self.ops)


_FETCH_SIZE = {1: 1, 2: 2, 3: 4, 4: 1, 5: 2, 6: 4, 7: 4, 8: 2}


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


class _Bad(Exception):
    """A packet that does not parse: counted and ignored, never fatal."""


class VirtualCrazyflie:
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

    # -- setup ------------------------------------------------------------------------

    def _stock_accessor(self, full_name: str):
        def get():
            return self.stock_params[full_name]

        def put(value):
            self.stock_params[full_name] = value

        return get, put

    def _boot_parameters(self, exp, boot: str) -> None:
        """Table defaults, then (boot 'spec') the values the flight command would upload."""
        for p in self.table.params:
            if p.home == tv.PARAMS:
                self._param_set[p.ident](p.default)
        self.params.dt = 1.0 / exp.control_rate  # the loop's rate, whatever the table says
        self.params.index = self.index
        if boot != "spec":
            return
        from cabletrans_cli import firmware
        from cabletrans_cli.flight.layout import glue_values

        self.stock_params.update(glue_values(exp))
        spec = firmware.parameters(exp, self.index, self.has_payload)
        if self.has_payload:
            ffi.memmove(self.params, spec, ffi.sizeof("ct_params"))
            return
        # without a payload only the robot's own fields come from the spec
        keep = {"ctrlPayload", "ctrlQp", "ctrlPlanes"}
        saved = {p.ident: self._param_get[p.ident]() for p in self.table.params if p.group in keep}
        ffi.memmove(self.params, spec, ffi.sizeof("ct_params"))
        for ident, value in saved.items():
            self._param_set[ident](value)
        self.params.team_size = self.team_size
        self.params.index = self.index

    def _log_source(self, var: tv.LogVar) -> Callable[[], float]:
        if var.home in (tv.INPUT, tv.OUTPUT):
            get, _ = tv.field_accessor(self.input if var.home == tv.INPUT else self.output, var.field)
            return get
        source = _LOG_SOURCES.get(var.full_name)
        if source is None:
            raise tv.TableError(f"the SITL has no value for log variable {var.full_name}")
        return lambda: source(self)

    # -- helpers ----------------------------------------------------------------------

    def event(self, t: float, kind: str, **detail) -> None:
        self.events.append((t, kind, {"robot": self.name, **detail}))

    def _controller_for(self, value: int) -> str:
        return "payload" if value == PAYLOAD_CONTROLLER else "single"

    def tracked(self, m: Measurement) -> tuple:
        """(position, velocity) of the body the active controller tracks."""
        if self.controller == "payload" and m.payload is not None:
            return m.payload.position, m.payload.velocity
        return m.robot.position, m.robot.velocity

    def hover_thrust(self) -> float:
        p = self.params
        share = p.payload_mass / max(1, p.team_size) if self.has_payload else 0.0
        return (p.mass + share) * p.gravity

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

    # parameters

    def _param(self, pk: Packet, now: float):
        ch, data = pk.channel, pk.data
        params = self.table.params
        if ch == crtp.TOC_CHANNEL:
            command = data[0]
            if command == crtp.TOC_INFO_V2:
                return [Packet(crtp.PARAM, ch, struct.pack("<BHI", command, len(params), self.table.param_crc))]
            if command == crtp.TOC_ITEM_V2:
                (ident,) = crtp.unpack("<H", data, 1)
                if ident >= len(params):
                    return [Packet(crtp.PARAM, ch, bytes([command]))]
                return [Packet(crtp.PARAM, ch, struct.pack("<BH", command, ident) + params[ident].toc_item())]
            raise _Bad()
        if ch == crtp.PARAM_READ:
            (ident,) = crtp.unpack("<H", data)
            if ident >= len(params):
                return [Packet(crtp.PARAM, ch, data + bytes([crtp.ENOENT]))]
            p = params[ident]
            return [Packet(crtp.PARAM, ch, data + b"\0" + tv.pack(p.type, self._param_get[ident]()))]
        if ch == crtp.PARAM_WRITE:
            (ident,) = struct.unpack_from("<H", data)
            if ident >= len(params):
                return [Packet(crtp.PARAM, ch, data[:2] + bytes([crtp.ENOENT]))]
            p = params[ident]
            (value,) = crtp.unpack(p.type.fmt, data, 2)
            if p.readonly:
                return []  # as on board: no answer
            self._write_param(p, value, now)
            # the answer carries the value now in force (a rejected write keeps the old one)
            return [Packet(crtp.PARAM, ch, data[:2] + tv.pack(p.type, self._param_get[ident]()))]
        return self._param_misc(data, now)

    def _param_misc(self, data: bytes, now: float):
        command = data[0]
        if command == crtp.MISC_SET_BY_NAME:
            group_end = data.index(0, 1)
            name_end = data.index(0, group_end + 1)
            group, name = data[1:group_end].decode("ascii"), data[group_end + 1 : name_end].decode("ascii")
            p = self.table.find_param(group, name)
            error = 0
            if p is None:
                error = crtp.ENOENT
            elif data[name_end + 1] != p.type.param_code:
                error = crtp.EINVAL
            elif p.readonly:
                error = crtp.EACCES
            else:
                (value,) = crtp.unpack(p.type.fmt, data, name_end + 2)
                self._write_param(p, value, now)
            return [Packet(crtp.PARAM, crtp.PARAM_MISC, data[: name_end + 1] + bytes([error]))]
        (ident,) = crtp.unpack("<H", data[:3], 1)
        known = ident < len(self.table.params)
        if command == crtp.MISC_GET_EXTENDED_TYPE_V2:
            tail = bytes([0, 0]) if known else bytes([crtp.ENOENT])
            return [Packet(crtp.PARAM, crtp.PARAM_MISC, data[:3] + tail)]
        if command == crtp.MISC_GET_EXTENDED_TYPE:
            return [Packet(crtp.PARAM, crtp.PARAM_MISC, data[:3] + bytes([0 if known else crtp.ENOENT]))]
        if command in (crtp.MISC_GET_DEFAULT, crtp.MISC_GET_DEFAULT_V2):
            if not known:
                return [Packet(crtp.PARAM, crtp.PARAM_MISC, data[:3] + bytes([crtp.ENOENT]))]
            p = self.table.params[ident]
            status = b"\0" if command == crtp.MISC_GET_DEFAULT_V2 else b""
            return [Packet(crtp.PARAM, crtp.PARAM_MISC, data[:3] + status + tv.pack(p.type, p.default))]
        if command in (3, 4, 5):  # persistent store / state / clear: nothing is persistent here
            return [Packet(crtp.PARAM, crtp.PARAM_MISC, data[:3] + bytes([crtp.ENOENT]))]
        raise _Bad()

    def _write_param(self, p: tv.Param, value, now: float) -> None:
        if not (isinstance(value, int) or math.isfinite(value)) or not p.accepts(value):
            self.event(now, "param_rejected", name=p.full_name, value=value, limits=[p.minimum, p.maximum])
            return
        self._param_set[p.ident](value)
        self.event(now, "param", name=p.full_name, value=self._param_get[p.ident]())
        if p.full_name == "stabilizer.controller":
            self._select_controller(int(value), now)
        elif p.full_name == "stabilizer.stop" and value:
            self.event(now, "emergency_stop", source="stabilizer.stop")

    def _select_controller(self, value: int, now: float) -> None:
        wanted = self._controller_for(value)
        if wanted == "payload" and not self.has_payload:
            self.event(now, "controller_refused", value=value, reason="the experiment has no payload")
            return
        if wanted == self.controller:
            return
        self.event(now, "controller_switch", value=value, previous=self.controller, controller=wanted)
        self.controller = wanted
        lib.ct_reset(self.cstate)  # as controllerInit on board
        self._anchor_to_tracked(now)

    def _anchor_to_tracked(self, now: float) -> None:
        """At a controller switch the high-level commander restarts at the body the new
        controller tracks, at once: a high-level command that follows the switch before the
        next tick then starts from there too."""
        m = self._last_measurement
        if m is None:
            self._reanchor = True
            return
        position, velocity = self.tracked(m)
        yaw = _yaw_of(m.robot.attitude)
        self._last_tracked = (position, velocity, yaw)
        if self.planner.state is PlannerState.flying:
            self.planner.hold(now, position, self.yaw_target)
        else:
            self.planner.tell_state(position, velocity, yaw)

    # logging

    def _log(self, pk: Packet, now: float):
        ch, data = pk.channel, pk.data
        logs = self.table.logs
        if ch == crtp.TOC_CHANNEL:
            command = data[0]
            if command == crtp.TOC_INFO_V2:
                info = struct.pack("<BHIBB", command, len(logs), self.table.log_crc, crtp.LOG_MAX_BLOCKS, crtp.LOG_MAX_OPS)
                return [Packet(crtp.LOG, ch, info)]
            if command == crtp.TOC_ITEM_V2:
                (ident,) = crtp.unpack("<H", data, 1)
                if ident >= len(logs):
                    return [Packet(crtp.LOG, ch, bytes([command]))]
                return [Packet(crtp.LOG, ch, struct.pack("<BH", command, ident) + logs[ident].toc_item())]
            raise _Bad()
        if ch != crtp.LOG_SETTINGS:
            raise _Bad()
        command = data[0]
        if command == crtp.LOG_RESET:
            self.blocks.clear()
            return [Packet(crtp.LOG, ch, bytes([command, 0, 0]))]
        block_id = data[1]
        error = self._log_control(command, block_id, data, now)
        return [Packet(crtp.LOG, ch, bytes([command, block_id, error]))]

    def _log_control(self, command: int, block_id: int, data: bytes, now: float) -> int:
        block = self.blocks.get(block_id)
        if command in (crtp.LOG_CREATE_V2, crtp.LOG_APPEND_V2):
            if command == crtp.LOG_CREATE_V2:
                if block is not None:
                    return crtp.EEXIST
                if len(self.blocks) >= crtp.LOG_MAX_BLOCKS:
                    return crtp.ENOMEM
                block = LogBlock(block_id)
                self.blocks[block_id] = block
            elif block is None:
                return crtp.ENOENT
            settings = data[2:]
            if len(settings) % 3:
                raise _Bad()
            ops_in_use = sum(len(b.ops) for b in self.blocks.values())
            for k in range(0, len(settings), 3):
                fetch, ident = struct.unpack_from("<BH", settings, k)
                fetch &= 0x0F
                if ident >= len(self.table.logs) or fetch not in _FETCH_SIZE:
                    return crtp.ENOENT  # raw memory addresses (0xFFFF) are not served either
                if block.size() + _FETCH_SIZE[fetch] > crtp.LOG_MAX_PAYLOAD:
                    return crtp.E2BIG
                if ops_in_use >= crtp.LOG_MAX_OPS:
                    return crtp.ENOMEM
                block.ops.append((self.table.logs[ident], fetch))
                ops_in_use += 1
            return 0
        if block is None:
            return crtp.ENOENT if command in (crtp.LOG_DELETE, crtp.LOG_START, crtp.LOG_STOP, crtp.LOG_START_V2) else crtp.ENOEXEC
        if command == crtp.LOG_START:
            self._start_block(block, data[2] * 10, now)
            return 0
        if command == crtp.LOG_START_V2:
            (period_ms,) = crtp.unpack("<H", data, 2)
            self._start_block(block, period_ms, now)
            return 0
        if command == crtp.LOG_STOP:
            block.running = False
            return 0
        if command == crtp.LOG_DELETE:
            del self.blocks[block_id]
            return 0
        return crtp.ENOEXEC

    def _start_block(self, block: LogBlock, period_ms: int, now: float) -> None:
        block.period_ms = period_ms
        block.running = period_ms > 0
        # period 0: one sample now
        block.next_due_ms = round(now * 1000.0) + period_ms

    def log_packets(self, now: float) -> list[bytes]:
        """Log data that is due at `now`; the link going quiet resets all blocks, as on board."""
        if self.blocks and now - self.last_rx > LINK_TIMEOUT:
            self.blocks.clear()
            self.event(now, "link_lost", idle_s=now - self.last_rx)
        if self.client is None:
            return []
        out = []
        now_ms = round(now * 1000.0)
        stamp = now_ms & 0xFFFFFF  # ms since boot, 24 bits
        for block in self.blocks.values():
            if block.next_due_ms > now_ms:
                continue
            payload = bytearray([block.ident, stamp & 0xFF, (stamp >> 8) & 0xFF, stamp >> 16])
            for var, fetch in block.ops:
                payload += _pack_log(fetch, self._log_get[var.ident]())
            if block.running:
                block.next_due_ms += block.period_ms
                if block.next_due_ms <= now_ms:  # fell behind: do not burst
                    block.next_due_ms = now_ms + block.period_ms
            else:
                block.next_due_ms = math.inf
            if self.drop > 0.0 and self.rng.random() < self.drop:
                self.counters.dropped += 1
                continue
            out.append(Packet(crtp.LOG, crtp.LOG_DATA, bytes(payload)).encode())
        self.counters.tx += len(out)
        return out

    def _mem(self, pk: Packet, now: float):
        if pk.channel == crtp.MEM_INFO and pk.data[0] == crtp.MEM_INFO_COUNT:
            return [Packet(crtp.MEM, pk.channel, bytes([crtp.MEM_INFO_COUNT, 0]))]  # no memories
        self.counters.unsupported += 1
        return []

    # commanders

    def _take_setpoint(self, setpoint: Setpoint) -> None:
        self.counters.setpoints += 1
        if PRIORITY_CRTP >= self.priority:
            self.setpoint = setpoint
            self.priority = PRIORITY_CRTP
            if self.planner.state is not PlannerState.disabled:
                self.planner.disable()
                self.planner.tell_state(*self._last_tracked)

    def _commander(self, pk: Packet, now: float):
        # legacy roll (deg), pitch (deg, inverted sign), yaw rate (deg/s), thrust (0-65535)
        if pk.channel != 0:
            raise _Bad()
        roll, pitch, yaw_rate, thrust = crtp.unpack("<fffH", pk.data)
        self._take_setpoint(self._attitude(now, roll, pitch, yaw_rate, thrust))
        return []

    def _attitude(self, now, roll_deg, legacy_pitch_deg, yaw_rate_deg, thrust_units) -> Setpoint:
        _finite((roll_deg, legacy_pitch_deg, yaw_rate_deg))
        thrust = thrust_units / 65535.0 * 4.0 * self.params.max_motor_force
        return Setpoint(
            "attitude" if thrust_units > 0 else "stop",
            "crtp",
            now,
            yaw_rate=math.radians(yaw_rate_deg),
            roll=math.radians(roll_deg),
            pitch=-math.radians(legacy_pitch_deg),
            thrust=thrust,
        )

    def _generic(self, pk: Packet, now: float):
        data = pk.data
        if pk.channel == crtp.META_CHANNEL:
            if data[0] != crtp.META_NOTIFY_SETPOINT_STOP:
                raise _Bad()
            (remain_ms,) = crtp.unpack("<I", data, 1)
            # as commanderNotifySetpointsStop: lowest priority, the setpoint ages to 2 s
            setback = min(WATCHDOG_OFF - remain_ms / 1000.0, now)
            self.setpoint = self.setpoint._replace(timestamp=now - max(setback, 0.0))
            self.priority = PRIORITY_HIGH_LEVEL
            return []
        if pk.channel != crtp.SETPOINT_CHANNEL:
            raise _Bad()
        kind = data[0]
        if kind == crtp.SP_STOP:
            if len(data) != 1:
                raise _Bad()
            sp = Setpoint("stop", "crtp", now)
        elif kind == crtp.SP_POSITION:
            x, y, z, yaw_deg = _finite(crtp.unpack("<ffff", data, 1))
            sp = Setpoint("position", "crtp", now, (x, y, z), yaw=math.radians(yaw_deg))
        elif kind == crtp.SP_FULL_STATE:
            values = crtp.unpack("<hhhhhhhhhIhhh", data, 1)
            q = crtp.decompress_quaternion(values[9])
            sp = Setpoint(
                "position",
                "crtp",
                now,
                tuple(c / 1000.0 for c in values[0:3]),
                tuple(c / 1000.0 for c in values[3:6]),
                tuple(c / 1000.0 for c in values[6:9]),
                yaw=_yaw_of(q),
                yaw_rate=values[12] / 1000.0,  # mrad/s
            )
        elif kind in (crtp.SP_VELOCITY, crtp.SP_VELOCITY_LEGACY):
            vx, vy, vz, rate = _finite(crtp.unpack("<ffff", data, 1))
            rate = -rate if kind == crtp.SP_VELOCITY_LEGACY else rate
            sp = Setpoint("velocity", "crtp", now, velocity=(vx, vy, vz), yaw_rate=math.radians(rate))
        elif kind in (crtp.SP_HOVER, crtp.SP_HOVER_LEGACY):
            vx, vy, rate, z = _finite(crtp.unpack("<ffff", data, 1))
            rate = -rate if kind == crtp.SP_HOVER_LEGACY else rate
            sp = Setpoint("hover", "crtp", now, position=(0.0, 0.0, z), velocity=(vx, vy, 0.0), yaw_rate=math.radians(rate))
        elif kind == crtp.SP_MANUAL:
            roll, pitch, rate, thrust, rate_mode = crtp.unpack("<fffHB", data, 1)
            if rate_mode:
                self.counters.unsupported += 1  # roll/pitch rate mode
                return []
            sp = self._attitude(now, roll, pitch, rate, thrust)
        elif kind in (crtp.SP_ZDISTANCE, crtp.SP_ZDISTANCE_LEGACY, crtp.SP_CPPM, crtp.SP_ALTHOLD):
            self.counters.unsupported += 1
            return []
        else:
            raise _Bad()
        self._take_setpoint(sp)
        return []

    def _high_level(self, pk: Packet, now: float):
        data = pk.data
        command = data[0]
        result = 0
        if command == crtp.HL_SET_GROUP_MASK:
            (_, self.group_mask) = crtp.unpack("<BB", data)
        elif command == crtp.HL_STOP:
            (_, group) = crtp.unpack("<BB", data)
            if self._in_group(group):
                self.planner.stop()
                self.planner.tell_state(*self._last_tracked)
                self.event(now, "hl_command", command="stop")
        elif command in (crtp.HL_TAKEOFF, crtp.HL_LAND, crtp.HL_TAKEOFF_2, crtp.HL_LAND_2):
            if command in (crtp.HL_TAKEOFF, crtp.HL_LAND):
                _, group, height, duration = crtp.unpack("<BBff", data)
                yaw = None
            else:
                _, group, height, yaw, use_current, duration = crtp.unpack("<BBff?f", data)
                yaw = None if use_current else yaw
            _finite((height, duration) + (() if yaw is None else (yaw,)))
            if not 0.0 < duration <= MAX_DURATION:
                raise _Bad()
            if self._in_group(group):
                self.planner.vertical(now, height, yaw, duration)
                name = "takeoff" if command in (crtp.HL_TAKEOFF, crtp.HL_TAKEOFF_2) else "land"
                self.event(now, "hl_command", command=name, height=height, duration=duration)
        elif command in (crtp.HL_GO_TO, crtp.HL_GO_TO_2):
            if command == crtp.HL_GO_TO:
                _, group, relative, x, y, z, yaw, duration = crtp.unpack("<BBBfffff", data)
                linear = False
            else:
                _, group, relative, linear, x, y, z, yaw, duration = crtp.unpack("<BBBBfffff", data)
            _finite((x, y, z, yaw, duration))
            if not 0.0 < duration <= MAX_DURATION:
                raise _Bad()
            if self._in_group(group):
                self.planner.go_to(now, (x, y, z), yaw, duration, bool(relative), bool(linear))
                self.event(now, "hl_command", command="go_to", target=[x, y, z], yaw=yaw,
                           duration=duration, relative=bool(relative), linear=bool(linear))
        elif command in (
            crtp.HL_START_TRAJECTORY,
            crtp.HL_START_TRAJECTORY_2,
            crtp.HL_DEFINE_TRAJECTORY,
            crtp.HL_SPIRAL,
            crtp.HL_TAKEOFF_WITH_VELOCITY,
            crtp.HL_LAND_WITH_VELOCITY,
        ):
            self.counters.unsupported += 1
            result = crtp.ENOEXEC
        else:
            raise _Bad()
        # as on board: the first three bytes come back with the result in the fourth
        return [Packet(crtp.HIGH_LEVEL, pk.channel, data[:3].ljust(3, b"\0") + bytes([result]))]

    def _in_group(self, group: int) -> bool:
        return group == 0 or (group & self.group_mask) != 0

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
        crtp.PARAM: _param,
        crtp.LOG: _log,
        crtp.MEM: _mem,
        crtp.COMMANDER: _commander,
        crtp.GENERIC_COMMANDER: _generic,
        crtp.HIGH_LEVEL: _high_level,
        crtp.LOCALIZATION: _localization,
        crtp.SUPERVISOR: _supervisor,
    }

    # -- control tick -----------------------------------------------------------------

    def boot_hover(self, t: float, m: Measurement) -> None:
        """Start in the air: the high-level commander holds the start position."""
        position, velocity = self.tracked(m)
        yaw = _yaw_of(m.robot.attitude)
        self._last_tracked = (position, velocity, yaw)
        self.yaw_target = yaw
        self.planner.hold(t, position, yaw)
        self.priority = PRIORITY_HIGH_LEVEL

    def control(self, t: float, dt: float, m: Measurement) -> tuple[float, float, float, float]:
        """One control tick: the active setpoint through the C controller -> motor forces (N)."""
        self._fill_input(m)
        self._last_measurement = m
        position, velocity = self.tracked(m)
        yaw_now = _yaw_of(m.robot.attitude)
        self.now = t
        if self._reanchor:
            self._reanchor = False
            if self.planner.state is PlannerState.flying:
                self.planner.hold(t, position, self.yaw_target)
        self._last_tracked = (position, velocity, yaw_now)
        if self.planner.state is not PlannerState.flying:
            self.planner.tell_state(position, velocity, yaw_now)
        # the high-level commander writes its setpoint when nothing outranks it
        if self.priority <= PRIORITY_HIGH_LEVEL:
            if self.planner.state is PlannerState.flying:
                goal = self.planner.current(t)
                self.setpoint = Setpoint("position", "hl", t, goal.position, goal.velocity, goal.acceleration, goal.yaw)
                self.priority = PRIORITY_HIGH_LEVEL
            elif self.planner.state is PlannerState.stopped:
                self.setpoint = Setpoint("stop", "hl", t)
                self.priority = PRIORITY_HIGH_LEVEL

        sp = self.setpoint
        age = t - sp.timestamp
        stage = 2 if age > WATCHDOG_OFF else 1 if age > WATCHDOG_LEVEL else 0
        if stage != self._watchdog_stage:
            if stage and sp.kind != "stop":  # a stop setpoint has the motors off already
                self.event(t, "watchdog", action="motors_off" if stage == 2 else "level", setpoint_age_s=age)
            self._watchdog_stage = stage

        off_reason = None
        if self.locked:
            off_reason = "emergency stop"
        elif self.stock_params["stabilizer.stop"]:
            off_reason = "stabilizer.stop"
        elif not self.armed:
            off_reason = "disarmed"
        elif t > self.estop_deadline:
            off_reason = "emergency-stop watchdog"
            self._emergency_stop(t, "watchdog")
        elif stage == 2 or sp.kind == "stop":
            off_reason = "no setpoint" if stage == 2 else "stop setpoint"

        start = time.perf_counter_ns()
        if off_reason is not None:
            mode = MODE_OFF
            ffi.memmove(self.output, bytes(ffi.sizeof("ct_output")), ffi.sizeof("ct_output"))
        elif stage == 1:
            mode = MODE_LEVEL  # keep the heading it had
            self.input.ref_yaw = self.yaw_target
            lib.ct_force_update(self.params, self.input, _cvec((0.0, 0.0, self.hover_thrust())), self.output)
        elif sp.kind == "attitude":
            mode = MODE_ATTITUDE
            self.yaw_target += sp.yaw_rate * dt
            self.input.ref_yaw = self.yaw_target
            axis = _tilted_z(sp.roll, sp.pitch, self.yaw_target)
            lib.ct_force_update(self.params, self.input, _cvec(v.scale(sp.thrust, axis)), self.output)
        else:
            self._fill_reference(sp, position, yaw_now, dt)
            if self.controller == "payload":
                mode = MODE_PAYLOAD
                lib.ct_payload_update(self.params, self.cstate, self.input, self.output)
            else:
                mode = MODE_SINGLE
                lib.ct_single_update(self.params, self.cstate, self.input, self.output)
        self.last_tick_us = (time.perf_counter_ns() - start) / 1000.0

        if mode != self.mode:
            self.event(t, "mode", mode=MODE_NAMES[mode], previous=MODE_NAMES[self.mode],
                       **({"reason": off_reason} if off_reason else {}))
            self.mode = mode
        if mode != MODE_OFF:
            self.motors_on_time += dt
        R = v.quat_to_matrix(m.robot.attitude)
        self.tilted = R[8] < 0.0
        f = self.output.motor_forces
        return (f[0], f[1], f[2], f[3])

    def _fill_input(self, m: Measurement) -> None:
        i = self.input
        r = m.robot
        i.position.x, i.position.y, i.position.z = r.position
        i.velocity.x, i.velocity.y, i.velocity.z = r.velocity
        i.attitude.x, i.attitude.y, i.attitude.z, i.attitude.w = r.attitude
        i.body_rate.x, i.body_rate.y, i.body_rate.z = r.body_rate
        if m.payload is not None:
            i.payload_position.x, i.payload_position.y, i.payload_position.z = m.payload.position
            i.payload_velocity.x, i.payload_velocity.y, i.payload_velocity.z = m.payload.velocity
        team = i.team_positions
        for k, p in enumerate(m.team):
            team[k].x, team[k].y, team[k].z = p

    def _fill_reference(self, sp: Setpoint, position, yaw_now: float, dt: float) -> None:
        i = self.input
        if sp.kind == "position":
            ref_p, ref_v, ref_a = sp.position, sp.velocity, sp.acceleration
            if sp.yaw is not None:
                self.yaw_target = sp.yaw
        else:
            # velocity modes: no position error, except z for hover setpoints
            self.yaw_target += sp.yaw_rate * dt
            vel = sp.velocity
            if sp.kind == "hover":  # body-frame x, y velocity
                c, s = math.cos(yaw_now), math.sin(yaw_now)
                vel = (c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], 0.0)
                ref_p = (position[0], position[1], sp.position[2])
            else:
                ref_p = position
            ref_v, ref_a = vel, _ZERO
        i.ref_position.x, i.ref_position.y, i.ref_position.z = ref_p
        i.ref_velocity.x, i.ref_velocity.y, i.ref_velocity.z = ref_v
        i.ref_acceleration.x, i.ref_acceleration.y, i.ref_acceleration.z = ref_a
        i.ref_yaw = self.yaw_target

    def reference(self):
        """(position, velocity, acceleration, yaw) of the reference fed to the controller."""
        i = self.input
        return (
            (i.ref_position.x, i.ref_position.y, i.ref_position.z),
            (i.ref_velocity.x, i.ref_velocity.y, i.ref_velocity.z),
            (i.ref_acceleration.x, i.ref_acceleration.y, i.ref_acceleration.z),
            i.ref_yaw,
        )

    def allocation(self) -> tuple[str, str, int, float, tuple]:
        """(method, status, iterations, solve time us, mu of the team) of the last payload tick."""
        o = self.output
        status = _QP_STATUS.get(o.qp_status, f"status {o.qp_status}")
        if o.qp_fallback:
            status = f"{status}; using {_FALLBACK.get(o.qp_fallback, 'fallback')}"
        mu = tuple((o.mu[k].x, o.mu[k].y, o.mu[k].z) for k in range(self.team_size))
        if not all(math.isfinite(c) for m in mu for c in m):
            status = "non-finite solution"
        method = "qp" if self.params.allocation == lib.CT_ALLOC_QP else "min_norm"
        return method, status, o.qp_iterations, self.last_tick_us, mu

    def battery(self) -> float:
        """V: a full battery that sags 0.5 mV per second of flight, never below 3.0 V."""
        return max(3.0, 4.15 - 0.0005 * self.motors_on_time)


def _typed(put: Callable, vtype: tv.VarType) -> Callable:
    if vtype.is_float:
        return lambda value: put(float(value))
    return lambda value: put(int(value))


SANE = 1e6  # m, m/s, deg: larger setpoint values overflow the float32 controller; malformed


def _finite(values):
    if not all(math.isfinite(x) and abs(x) <= SANE for x in values):
        raise _Bad()
    return values


def _cvec(values):
    c = ffi.new("ct_vec3 *")
    c.x, c.y, c.z = values
    return c[0]


def _yaw_of(q) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _euler(q) -> tuple[float, float, float]:
    """Z-Y-X Euler angles (roll, pitch, yaw), rad, standard signs."""
    x, y, z, w = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch, _yaw_of(q)


def _tilted_z(roll: float, pitch: float, yaw: float):
    """Body z axis (world) of the attitude Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)


def _pack_log(fetch: int, value) -> bytes:
    """A log value as the firmware sends it: floats as float or half, integers truncated and
    cut to the fetched width (two's complement), NaN as 0 for integers."""
    if fetch == 7:
        return struct.pack("<f", float(value))
    if fetch == tv.LOG_FP16:
        value = float(value)
        if math.isfinite(value):
            value = max(-65504.0, min(65504.0, value))
        return struct.pack("<e", value)
    size = _FETCH_SIZE[fetch]
    number = int(value) if math.isfinite(value) else 0
    return (number & ((1 << (8 * size)) - 1)).to_bytes(size, "little")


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


def _state_estimate(index: int):
    def get(robot: VirtualCrazyflie):
        i = robot.input
        return (i.position.x, i.position.y, i.position.z, i.velocity.x, i.velocity.y, i.velocity.z)[index]

    return get


def _angle(index: int, sign: float = 1.0):
    def get(robot: VirtualCrazyflie):
        a = robot.input.attitude
        return sign * math.degrees(_euler((a.x, a.y, a.z, a.w))[index])

    return get


def _quat(name: str):
    return lambda robot: getattr(robot.input.attitude, name)


def _target(index: int):
    def get(robot: VirtualCrazyflie):
        i = robot.input
        return (i.ref_position.x, i.ref_position.y, i.ref_position.z,
                i.ref_velocity.x, i.ref_velocity.y, i.ref_velocity.z)[index]

    return get


def _motor(index: int):
    def get(robot: VirtualCrazyflie):
        top = robot.params.max_motor_force
        return round(65535.0 * min(1.0, max(0.0, robot.output.motor_forces[index] / top))) if top > 0 else 0

    return get


# values of the log variables that do not live in ct_input / ct_output
_LOG_SOURCES: dict[str, Callable[[VirtualCrazyflie], float]] = {
    **{f"stateEstimate.{n}": _state_estimate(k) for k, n in enumerate(("x", "y", "z", "vx", "vy", "vz"))},
    "stateEstimate.roll": _angle(0),
    "stateEstimate.pitch": _angle(1, -1.0),  # the stock firmware's legacy sign
    "stateEstimate.yaw": _angle(2),
    **{f"stateEstimate.q{n}": _quat(n) for n in "xyzw"},
    **{f"ctrltarget.{n}": _target(k) for k, n in enumerate(("x", "y", "z", "vx", "vy", "vz"))},
    "ctrltarget.yaw": lambda r: math.degrees(r.input.ref_yaw),
    "pm.vbat": lambda r: r.battery(),
    "pm.state": lambda r: 0,
    **{f"motor.m{k + 1}": _motor(k) for k in range(4)},
    "supervisor.info": lambda r: r.supervisor_bits(),
    "ext_pos.X": lambda r: r.ext_pos[0],
    "ext_pos.Y": lambda r: r.ext_pos[1],
    "ext_pos.Z": lambda r: r.ext_pos[2],
    "ctOut.mode": lambda r: r.mode,
    "ctrlPayload.qpUs": lambda r: r.last_tick_us if r.mode == MODE_PAYLOAD else 0.0,
    "sitl.extPos": lambda r: r.counters.extpos,
    "sitl.teamPos": lambda r: r.counters.team_positions,
    "sitl.payloadPos": lambda r: r.counters.payload_positions,
    "sitl.badPk": lambda r: r.counters.bad,
    "sitl.dropped": lambda r: r.counters.dropped,
}
