"""One virtual Crazyflie: the CRTP services of crazyflie-firmware around our C controller.

Like cflib's `Crazyflie`, it is one object per service, each built with what it needs:
- `onboard`: the firmware's memory (the C structs, the stock firmware's and the glue's values);
- `link`: who is at the other end of the radio link, and what a lossy link loses;
- `platform` (link, platform and memory ports), `params`, `logging`, `localization`,
  `supervisor` (its state machine, arming, emergency stop) and `commander` (setpoint slot,
  decoders, high-level commander): the ports;
- `stabilizer`: the control tick, with the estimator, the out-of-tree controller (`glue`) and
  the stand-in for the stock controllers.
`release` says which firmware it is (sitl/release.py). Times are simulated seconds since the
SITL started (paced to the wall clock).
"""

from __future__ import annotations

import math
import random
import struct
from typing import Callable

from cabletrans_cli.config import TeamConfig
from cabletrans_cli.control.interface import ControlOutput
from cabletrans_cli.firmware import table as tv
from cabletrans_cli.sitl import crtp
from cabletrans_cli.sitl.commander import Commander
from cabletrans_cli.sitl.crtp import Packet
from cabletrans_cli.sitl.glue import Glue
from cabletrans_cli.sitl.link import Link, is_position, is_streamed_in, is_streamed_out
from cabletrans_cli.sitl.localization import Localization
from cabletrans_cli.sitl.logs import LogService
from cabletrans_cli.sitl.onboard import Onboard
from cabletrans_cli.sitl.params import ParamService
from cabletrans_cli.sitl.platform import Platform
from cabletrans_cli.sitl.release import Release
from cabletrans_cli.sitl.service import Counters, Events, Malformed, euler
from cabletrans_cli.sitl.stabilizer import Stabilizer
from cabletrans_cli.sitl.supervisor import Supervisor
from cabletrans_cli.state import RobotState


class VirtualCrazyflie:
    def __init__(
        self,
        config: TeamConfig,
        index: int,
        table: tv.VarTable,
        boot_params: str = "spec",
        drop: float = 0.0,
        rng: random.Random | None = None,
        release: Release = Release(),
    ):
        robot = config.robots[index]
        self.index = index
        self.name = robot.name
        self.release = release
        table = release.table(table)
        self.counters = Counters()
        self.events = Events(robot.name)
        self.onboard = Onboard(table, config, index, boot_params)
        if release.payload_controller is not None:
            self.onboard.stock["ctrlPayload.controller"] = release.payload_controller
        self.link = Link(drop, rng or random.Random(0), self.counters, self.events)
        self._position_loss = config.sensing.radio_loss if config.sensing is not None else 0.0
        self.supervisor = Supervisor(self.events)
        self.commander = Commander(self.counters, self.events)
        self.params = ParamService(table, self.onboard, self.events)
        self.localization = Localization(robot.packed_id, self.onboard, self.supervisor, self.counters)
        glue = Glue(self.onboard, self.localization, index) if release.payload_controller is not None else None
        self.platform = Platform(self.supervisor, self.counters, release.name,
                                 glue.app_packet if glue is not None else None)
        self.stabilizer = Stabilizer(release, self.onboard, self.commander, self.supervisor, self.localization,
                                     glue, self.events, len(config.robots))
        self.logging = LogService(table, [self._log_source(var) for var in table.logs], self.link,
                                  self.counters, self.events)
        self._handlers: dict[int, Callable[[Packet, float], list]] = {
            crtp.LINK: self.platform.handle_link,
            crtp.PLATFORM: self.platform.handle_platform,
            crtp.MEM: self.platform.handle_mem,
            crtp.PARAM: self.params.handle,
            crtp.LOG: self.logging.handle,
            crtp.COMMANDER: self.commander.handle_legacy,
            crtp.GENERIC_COMMANDER: self.commander.handle_generic,
            crtp.HIGH_LEVEL: self.commander.handle_high_level,
            crtp.LOCALIZATION: self.localization.handle,
            crtp.SUPERVISOR: lambda pk, now: self.supervisor.handle(pk, now, self.supervisor_bits()),
        }

    # -- what the SITL loop calls ---------------------------------------------------------

    def handle(self, datagram: bytes, sender, now: float) -> list[bytes]:
        """Answer one datagram; malformed or unknown ones are counted and ignored."""
        self.counters.rx += 1
        if self.link.belongs_to_another(sender, now):
            self.counters.foreign += 1  # the connected client owns the link
            return []
        packet = Packet.decode(datagram)
        if packet is None:
            self.counters.bad += 1
            return []
        if is_streamed_in(packet) and self.link.loses():
            return []  # lost on the way: the robot never sees it
        if self._position_loss and is_position(packet) and self.link.rng.random() < self._position_loss:
            self.counters.dropped += 1
            return []  # the spec's sensing: a position lost on the radio to this robot
        handler = self._handlers.get(packet.port)
        try:
            if handler is None:
                raise Malformed()
            replies = handler(packet, now) or []
        except (Malformed, struct.error, IndexError, ValueError, OverflowError):
            self.counters.bad += 1
            return []
        self.link.heard(sender, now)
        out = [reply.encode() for reply in replies if not (is_streamed_out(reply) and self.link.loses())]
        self.counters.tx += len(out)
        return out

    def boot(self, truth: RobotState, rng: random.Random) -> None:
        """Power on where `truth` says: the estimator starts there."""
        self.stabilizer.boot(truth, rng)

    def control(self, t: float, dt: float, truth: RobotState) -> tuple[float, float, float, float]:
        """One control tick on what the robot knows (its estimate, the positions it received)."""
        return self.stabilizer.control(t, dt, truth)

    def output(self) -> ControlOutput:
        return self.stabilizer.output()

    def log_packets(self, now: float) -> list[bytes]:
        return self.logging.log_packets(now)

    def supervisor_bits(self) -> int:
        return self.supervisor.bits(self.commander.planner, self.stabilizer.now)

    # -- wiring ---------------------------------------------------------------------------

    def _log_source(self, var: tv.LogVar) -> Callable[[], float]:
        if var.home in (tv.INPUT, tv.OUTPUT):
            struct_ = self.onboard.input if var.home == tv.INPUT else self.onboard.output
            get, _ = tv.field_accessor(struct_, var.field)
            return get
        source = _LOG_SOURCES.get(var.full_name)
        if source is None:
            raise tv.TableError(f"the SITL has no value for log variable {var.full_name}")
        return lambda: source(self)


def _state_estimate(index: int):
    def get(robot: VirtualCrazyflie):
        e = robot.stabilizer.estimate
        return (e.position + e.velocity)[index]

    return get


def _angle(index: int, sign: float = 1.0):
    def get(robot: VirtualCrazyflie):
        return sign * math.degrees(euler(robot.stabilizer.estimate.attitude)[index])

    return get


def _quat(index: int):
    return lambda robot: robot.stabilizer.estimate.attitude[index]


def _target(index: int):
    def get(robot: VirtualCrazyflie):
        sp = robot.stabilizer.setpoint
        return (sp.position + sp.velocity)[index]

    return get


def _motor(index: int):
    return lambda robot: robot.stabilizer.motor_command(index)


def _glue(name: str):
    def get(robot: VirtualCrazyflie):
        return getattr(robot.stabilizer.glue, name)

    return get


# values of the log variables that do not live in ct_input / ct_output
_LOG_SOURCES: dict[str, Callable[[VirtualCrazyflie], float]] = {
    **{f"stateEstimate.{n}": _state_estimate(k) for k, n in enumerate(("x", "y", "z", "vx", "vy", "vz"))},
    "stateEstimate.roll": _angle(0),
    "stateEstimate.pitch": _angle(1, -1.0),  # the stock firmware's legacy sign
    "stateEstimate.yaw": _angle(2),
    **{f"stateEstimate.q{n}": _quat(k) for k, n in enumerate("xyzw")},
    **{f"ctrltarget.{n}": _target(k) for k, n in enumerate(("x", "y", "z", "vx", "vy", "vz"))},
    "ctrltarget.yaw": lambda r: r.stabilizer.setpoint.yaw_rate,  # attitudeRate.yaw, as the firmware logs it
    "pm.vbat": lambda r: r.stabilizer.battery(),
    "pm.state": lambda r: 0,
    **{f"motor.m{k + 1}": _motor(k) for k in range(4)},
    "supervisor.info": lambda r: r.supervisor_bits(),
    "ext_pos.X": lambda r: r.localization.ext_pos[0],
    "ext_pos.Y": lambda r: r.localization.ext_pos[1],
    "ext_pos.Z": lambda r: r.localization.ext_pos[2],
    "ctOut.ticks": _glue("ticks"),
    "ctOut.command": _glue("command"),
    "ctrlPayload.qpUs": _glue("tick_us"),
    "sitl.state": lambda r: int(r.supervisor.state),
    "sitl.mode": lambda r: r.stabilizer.mode,
    "sitl.extPos": lambda r: r.counters.extpos,
    "sitl.teamPos": lambda r: r.counters.team_positions,
    "sitl.payloadPos": lambda r: r.counters.payload_positions,
    "sitl.badPk": lambda r: r.counters.bad,
    "sitl.foreignPk": lambda r: r.counters.foreign,
    "sitl.dropped": lambda r: r.counters.dropped,
}
