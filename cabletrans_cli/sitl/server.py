"""The SITL loop: UDP endpoints, the simulated team paced to the wall clock, mocap and log.

One thread does everything, in this order: wait on the sockets until the next control tick
is due (answering every datagram at once), then run the tick: each virtual robot's firmware
turns its setpoint and measurements into motor forces, the physics advances one control
period in physics steps of the spec's size (motor forces held), due log blocks and the mocap
frame go out, and the MCAP log gets its samples. Ticks are scheduled on an absolute grid
(start + k / control rate), so lateness never accumulates; a stall longer than MAX_LAG moves
the grid instead of replaying the backlog in a burst (counted as a stall).
"""

from __future__ import annotations

import errno
import math
import queue
import random
import selectors
import signal
import socket
import threading
import time
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import PhysicsModel, TeamConfig
from cabletrans_cli.control.interface import TeamOutputs
from cabletrans_cli.control.trajectory import Reference
from cabletrans_cli.physics import State, make_physics
from cabletrans_cli.errors import InputError
from cabletrans_cli.firmware import io
from cabletrans_cli.firmware import table as tv
from cabletrans_cli.firmware.native import lib
from cabletrans_cli.log import LogWriter
from cabletrans_cli.monitors import (
    AllocationMonitor, CollisionMonitor, ContactMonitor, GroundMonitor, SlackMonitor, diverged,
)
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.sensing import MocapModel
from cabletrans_cli.sitl.mocap import MocapStream
from cabletrans_cli.sitl.release import Release
from cabletrans_cli.sitl.robot import VirtualCrazyflie
from cabletrans_cli.state import PayloadState, RobotState
from cabletrans_cli.tick_log import TickLogger

HOST = "127.0.0.1"  # never anything else: the SITL is a local test double
DEFAULT_PORT = 19850  # cflib's UDP driver scans 19850-19859
MAX_LAG = 0.2  # s behind the wall clock before the schedule is moved instead of caught up
FLOOR_BELOW_START = 1.0  # m under the lowest body when the spec has no ground
_RECV_BATCH = 256  # datagrams read from one socket before the loop looks at the clock again


@dataclass
class SitlSettings:
    log_path: Path
    base_port: int = DEFAULT_PORT
    mocap_port: int | None = None  # default: base_port - 1
    duration: float | None = None  # s of simulated time; None: until Ctrl-C
    drop: float = 0.0  # share of streamed datagrams lost in each direction
    seed: int = 0
    boot_params: str = "spec"  # "spec": as uploaded from the spec; "defaults": the table's
    release: Release = Release()  # the firmware every robot runs

    @property
    def mocap(self) -> int:
        return self.base_port - 1 if self.mocap_port is None else self.mocap_port


@dataclass
class Timing:
    ticks: int = 0
    sim_time: float = 0.0  # s
    wall_time: float = 0.0  # s
    stalls: int = 0
    lateness_ms: dict = field(default_factory=dict)  # mean, p50, p99, max of tick start - schedule
    period_ms: dict = field(default_factory=dict)  # mean, std, max deviation of tick intervals

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else math.nan


@dataclass
class SitlResult:
    status: Outcome
    timing: Timing
    log_path: Path
    robots: dict  # name -> counters
    mocap_frames: int
    ground_contact: float | None  # s, when the team (or a body of it) reached the floor

    def as_dict(self) -> dict:
        t = self.timing
        return {
            "status": self.status.name,
            "sim_time_s": t.sim_time,
            "wall_time_s": t.wall_time,
            "real_time_factor": t.real_time_factor,
            "ticks": t.ticks,
            "stalls": t.stalls,
            "tick_lateness_ms": t.lateness_ms,
            "tick_period_ms": t.period_ms,
            "robots": self.robots,
            "mocap_frames_sent": self.mocap_frames,
            "ground_contact_s": self.ground_contact,
            "log": str(self.log_path),
        }


def endpoints(config: TeamConfig, base_port: int) -> list[tuple[str, str]]:
    """(robot name, cflib URI) in team order."""
    return [(r.name, f"udp://{HOST}:{base_port + i}") for i, r in enumerate(config.robots)]


def floor_height(config: TeamConfig, state: State) -> float:
    """m: the ground, or a floor well below the team when the config has none."""
    lowest = min(r.position[2] for r in state.robots)
    if state.payload is not None:
        lowest = min(lowest, state.payload.position[2])
    if config.ground_height is None:
        return lowest - FLOOR_BELOW_START
    if not config.ground_height < lowest:  # the spec's checks keep bodies out of the ground; the taut model off it
        raise InputError(
            f"ground.height {config.ground_height:g} m: the team would start in the ground (lowest body at "
            f"z = {lowest:.3g} m)"
        )
    return config.ground_height


class SitlServer:
    def __init__(self, config: TeamConfig, settings: SitlSettings,
                 on_ready: Callable[["SitlServer"], None] | None = None):
        self.config = config
        self.settings = settings
        self.on_ready = on_ready
        self.names = config.robot_names
        self.table = tv.load_table()
        self.physics, self.state = make_physics(config)
        self.hybrid = config.physics is PhysicsModel.hybrid
        self.floor = floor_height(config, self.state)
        rng = random.Random(settings.seed)
        self.robots = [
            VirtualCrazyflie(config, i, self.table, settings.boot_params, settings.drop, random.Random(rng.random()),
                             settings.release)
            for i in range(len(config.robots))
        ]
        self._estimator_rngs = [random.Random(rng.random()) for _ in self.robots]
        self.sockets: list[socket.socket] = []
        self.mocap: MocapStream | None = None
        self._selector: selectors.BaseSelector | None = None
        self._stop: Outcome | None = None
        self.frozen = False
        # a team in the air is held there until a motor runs; one on the ground rests on it
        self.on_stand = not config.starts_on_ground
        self.log: _Background | None = None
        self.collisions = CollisionMonitor(self.names, config.collision_distance)
        self.slack = SlackMonitor(self.names)
        self.ground = GroundMonitor(self.names, self.floor)
        self.allocations = AllocationMonitor(self.names)
        self.contacts = ContactMonitor() if self.hybrid else None
        self._forces = None  # what the physics' last step applied

    # -- setup ------------------------------------------------------------------------

    def _bind(self, port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((HOST, port))
        except OSError as exc:
            sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise InputError(f"UDP port {port} on {HOST} is already in use (choose another with --port).") from None
            raise InputError(f"Cannot open UDP port {port} on {HOST}: {exc.strerror or exc}.") from None
        sock.setblocking(False)
        return sock

    def _open(self) -> None:
        # select(2) takes microsecond timeouts; epoll rounds them up to whole milliseconds,
        # which would make every tick up to 1 ms late
        self._selector = selectors.SelectSelector()
        try:
            for i, robot in enumerate(self.robots):
                sock = self._bind(self.settings.base_port + i)
                self.sockets.append(sock)
                self._selector.register(sock, selectors.EVENT_READ, robot)
            mocap_sock = self._bind(self.settings.mocap)
            self.sockets.append(mocap_sock)
            model = None
            sensing = self.config.sensing
            if sensing is not None:  # the frames as the spec's motion capture and radio have them
                model = MocapModel(sensing, np.random.default_rng(sensing.seed))
            self.mocap = MocapStream(mocap_sock, self.names, mute=self.mute, stop=self.emergency_stop, model=model)
            self._selector.register(mocap_sock, selectors.EVENT_READ, self.mocap)
        except BaseException:
            self._close()
            raise

    def _close(self) -> None:
        if self._selector is not None:
            self._selector.close()
            self._selector = None
        for sock in self.sockets:
            sock.close()
        self.sockets = []

    def _on_signal(self, signum, frame) -> None:
        self._stop = Outcome.terminated if signum == signal.SIGTERM else Outcome.interrupted

    # -- run --------------------------------------------------------------------------

    def run(self) -> SitlResult:
        """Serve until the duration is reached, Ctrl-C or SIGTERM; the log is always finished."""
        previous = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                previous[sig] = signal.signal(sig, self._on_signal)
            except ValueError:  # not the main thread: the caller stops us with stop()
                pass
        timing = Timing()
        status = Outcome.interrupted
        try:
            self._open()
            with LogWriter(
                self.settings.log_path,
                config=self.config,
                mode="sitl",
                extra_metadata={"base_port": str(self.settings.base_port), "mocap_port": str(self.settings.mocap)},
            ) as log:
                self.log = _Background(log)
                self.ticks = TickLogger(self.log, self.config)
                try:
                    self._boot()
                    if self.on_ready is not None:
                        self.on_ready(self)
                    status = self._loop(timing)
                except KeyboardInterrupt:
                    status = Outcome.interrupted
                except BaseException:
                    status = Outcome.failed
                    raise
                finally:
                    end_ns = round(self.state.t * 1e9)
                    self._flush_events()
                    self.log.close()
                    result = self._result(status, timing)
                    log.event(end_ns, "exit", {"status": status.name, "message": status.value})
                    log.summary(end_ns, result.as_dict())
        finally:
            self._close()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        return result

    def stop(self, status: Outcome = Outcome.interrupted) -> None:
        self._stop = status

    def mute(self, name, seconds: float | None, t: float) -> str | None:
        """Fault tests: robot `name`'s endpoint neither hears nor answers, as if its radio link
        broke, for `seconds` (None: until unmuted; 0: unmute now). Its firmware runs on and
        reacts as on board (the commander watchdog, the link-loss reset of its log blocks)."""
        if name not in self.names:
            return f"no robot named {name!r}"
        robot = self.robots[self.names.index(name)]
        robot.link.muted_until = math.inf if seconds is None else t + seconds
        self.log.event(round(t * 1e9), "mute" if seconds != 0 else "unmute", {"robot": name, "seconds": seconds})
        return None

    def emergency_stop(self, name, t: float) -> str | None:
        """Fault tests: an emergency stop reaches robot `name` (its supervisor locks it)."""
        if name not in self.names:
            return f"no robot named {name!r}"
        self.robots[self.names.index(name)].supervisor.emergency_stop(t, "test")
        return None

    def _boot(self) -> None:
        for robot, truth, rng in zip(self.robots, self.state.robots, self._estimator_rngs):
            robot.boot(truth, rng)
        self.log.event(0, "sitl_start", {
            "endpoints": dict(endpoints(self.config, self.settings.base_port)),
            "mocap_port": self.settings.mocap,
            "floor_m": self.floor,
            "params": self.settings.boot_params,
            "firmware": self.settings.release.describe(),
        })

    def _loop(self, timing: Timing) -> Outcome:
        dt = self.config.controller.period
        duration = self.settings.duration
        ticks_total = None if duration is None else round(duration * self.config.controller.rate)
        stats = _TickStats(dt)
        clock = time.perf_counter
        start = clock()
        origin = start  # wall time of tick 0 on the current schedule
        k = 0
        try:
            while self._stop is None:
                if ticks_total is not None and k >= ticks_total:
                    return Outcome.completed
                due = origin + k * dt
                wait = due - clock()
                self._serve(max(0.0, wait))
                now = clock()
                if now < due:
                    continue
                late = now - due
                if late > MAX_LAG:
                    timing.stalls += 1
                    origin += late
                    late = 0.0
                stats.add(late, now)
                self._tick(k, dt)
                k += 1
                if self.log.error is not None:  # the disk failed under the writer thread
                    raise self.log.error
            return self._stop
        finally:
            timing.ticks = k
            timing.sim_time = self.state.t
            timing.wall_time = clock() - start
            timing.lateness_ms = stats.lateness_ms()
            timing.period_ms = stats.period_ms()

    def _serve(self, timeout: float) -> None:
        t = self.state.t
        for key, _ in self._selector.select(timeout):
            sock, owner = key.fileobj, key.data
            for _ in range(_RECV_BATCH):
                try:
                    data, sender = sock.recvfrom(2048)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break  # e.g. ICMP errors surfacing on Linux: nothing to do
                if isinstance(owner, VirtualCrazyflie) and owner.link.muted_until > t:
                    owner.counters.muted += 1  # a broken link: the robot never hears it
                    continue
                try:
                    replies = owner.handle(data, sender, t)
                except Exception as exc:  # noqa: BLE001 - a bug must not take the endpoint down
                    self.log.event(round(t * 1e9), "packet_error", {"endpoint": sock.getsockname()[1], "error": repr(exc)})
                    continue
                for reply in replies or ():
                    try:
                        sock.sendto(reply, sender)
                    except OSError:
                        pass

    # -- one control tick -------------------------------------------------------------

    def _tick(self, k: int, dt: float) -> None:
        config, state = self.config, self.state
        t = state.t
        motors = [robot.control(t, dt, truth) for robot, truth in zip(self.robots, state.robots)]
        outputs = TeamOutputs([robot.output() for robot in self.robots])
        self._record(self.allocations.check(t, outputs))
        self.ticks.tick(k, t, state.payload, state.robots, self._payload_reference(), outputs, self._forces)
        self.mocap.tick(t, state)
        for robot, sock in zip(self.robots, self.sockets):
            packets = robot.log_packets(t)
            if robot.link.muted_until > t:
                continue
            for packet in packets:
                try:
                    sock.sendto(packet, robot.link.client)
                except OSError:
                    pass
        self._record(self.collisions.check(t, [r.position for r in state.robots]))
        if self.on_stand and any(any(f) for f in motors):
            self.on_stand = False  # the team leaves the stand it booted on
            self._record([(t, "stand_released", {"by": [r.name for r, f in zip(self.robots, motors) if any(f)]})])
        if not self.frozen and not self.on_stand:
            new_state, forces = self.physics.step(state, motors, config.physics_step, config.control_substeps)
            self._forces = forces
            self._record(self.slack.check(new_state.t, forces.tensions))
            if self.contacts is not None:
                self._record(self.contacts.check(new_state.t, forces.contacts))
            self.state = self._settle(new_state)
        else:
            self.state = self.physics.hold(state, dt)
        self._flush_events()

    def _payload_reference(self) -> Reference | None:
        """The payload's reference, as the first robot whose payload controller tracks one has it."""
        for robot in self.robots:
            glue = robot.stabilizer.glue
            if robot.stabilizer.runs_payload_controller and glue.command == lib.CT_COMMAND_TRACK:
                return Reference(*io.reference_of(robot.onboard.input))
        return None

    def _settle(self, state: State) -> State:
        """Divergence freezes the team where it is. The taut model has no contact: its floor
        stops free robots, and a payload team that reaches it is frozen where it is; the hybrid
        physics has a ground of its own (spec's ground) and needs this floor only without one."""
        if diverged(state):
            return self._freeze(self.state, "diverged")
        if self.hybrid and self.config.ground_height is not None:
            return state
        touched = self.ground.check(state)
        self._record(touched)
        if not self.ground.touched:
            return state
        if state.payload is not None or self.hybrid:
            return self._freeze(state, "ground_contact")
        robots = []
        for robot, r in zip(self.robots, state.robots):
            if r.position[2] < self.floor:
                robot.supervisor.crashed = True
                r = RobotState((r.position[0], r.position[1], self.floor), v.ZERO, r.attitude, v.ZERO)
            robots.append(r)
        return state._replace(robots=tuple(robots))

    def _freeze(self, state: State, reason: str) -> State:
        if self.frozen:
            return state
        self.frozen = True
        for robot in self.robots:
            robot.supervisor.crashed = True
        self._record([(state.t, "frozen", {
            "reason": reason, "floor_m": self.floor, "note": "the team stays where it is until the SITL restarts"})])
        if self.hybrid:
            return state  # held from here on (physics.hold)
        still = tuple(RobotState(r.position, v.ZERO, r.attitude, v.ZERO) for r in state.robots)
        payload = None if state.payload is None else PayloadState(state.payload.position, v.ZERO)
        rates = None if state.cable_rates is None else tuple(v.ZERO for _ in state.cable_rates)
        return State(state.t, still, payload, state.cable_directions, rates)

    def _record(self, events) -> None:
        for t, kind, detail in events:
            self.log.event(round(t * 1e9), kind, detail)

    def _flush_events(self) -> None:
        for robot in self.robots:
            self._record(robot.events.drain())
        if self.mocap is not None:
            self._record(self.mocap.events)
            self.mocap.events.clear()

    def _result(self, status: Outcome, timing: Timing) -> SitlResult:
        robots = {
            robot.name: {
                "received": robot.counters.rx,
                "sent": robot.counters.tx,
                "bad_packets": robot.counters.bad,
                "unsupported_packets": robot.counters.unsupported,
                "dropped": robot.counters.dropped,
                "muted": robot.counters.muted,
                "setpoints": robot.counters.setpoints,
                "external_positions": robot.counters.extpos,
                "team_positions": robot.counters.team_positions,
                "payload_positions": robot.counters.payload_positions,
                "app_packets": robot.counters.app_packets,
                "supervisor": robot.supervisor.state.name,
                "emergency_stopped": robot.supervisor.estop_requested,
            }
            for robot in self.robots
        }
        return SitlResult(status, timing, Path(self.settings.log_path), robots,
                          self.mocap.sent if self.mocap else 0, self.ground.first)


class _Background:
    """LogWriter calls made from the loop, done by a writer thread: compressing and fsync'ing a
    chunk takes milliseconds that the control ticks must not wait for."""

    def __init__(self, log: LogWriter):
        self._log = log
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="sitl-log", daemon=True)
        self._thread.start()

    def __getattr__(self, name: str):
        method = getattr(self._log, name)  # fail early on a misspelt method
        return lambda *args: self._queue.put((method, args))

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self.error is None:
                try:
                    item[0](*item[1])
                except BaseException as exc:  # noqa: BLE001 - re-raised in the loop's thread
                    self.error = exc

    def close(self) -> None:
        """Write out everything queued; the LogWriter stays open for the caller."""
        self._queue.put(None)
        self._thread.join()
        if self.error is not None:
            raise self.error


class _TickStats:
    """Tick lateness (histogram of 10 us bins, so quantiles cost no memory over long runs) and
    the tick-to-tick period (running mean and variance, largest deviation)."""

    BIN = 1e-5  # s
    BINS = 20_001  # up to 200 ms; later ticks land in the last bin (the max stays exact)

    def __init__(self, nominal: float):
        self.nominal = nominal
        self.histogram = array("q", bytes(8 * self.BINS))
        self.count = 0
        self.total = 0.0
        self.worst = 0.0
        self.previous: float | None = None
        self.intervals = 0
        self.mean = 0.0
        self.m2 = 0.0
        self.deviation = 0.0

    def add(self, late: float, start: float) -> None:
        self.histogram[min(self.BINS - 1, int(late / self.BIN))] += 1
        self.count += 1
        self.total += late
        self.worst = max(self.worst, late)
        if self.previous is not None:
            interval = start - self.previous
            self.intervals += 1
            delta = interval - self.mean  # Welford
            self.mean += delta / self.intervals
            self.m2 += delta * (interval - self.mean)
            self.deviation = max(self.deviation, abs(interval - self.nominal))
        self.previous = start

    def _quantile(self, q: float) -> float:
        rank, seen = q * self.count, 0
        for k, n in enumerate(self.histogram):
            seen += n
            if seen >= rank and n:
                return (k + 0.5) * self.BIN
        return self.worst

    def lateness_ms(self) -> dict:
        if not self.count:
            return {}
        return {
            "mean": 1e3 * self.total / self.count,
            "p50": 1e3 * self._quantile(0.5),
            "p99": 1e3 * self._quantile(0.99),
            "max": 1e3 * self.worst,
        }

    def period_ms(self) -> dict:
        if self.intervals < 2:
            return {}
        return {
            "nominal": 1e3 * self.nominal,
            "mean": 1e3 * self.mean,
            "std": 1e3 * math.sqrt(self.m2 / self.intervals),
            "max_deviation": 1e3 * self.deviation,
        }


def free_base_port(robots: int) -> int:
    """A random base port whose robot ports and mocap port (base - 1) are free on 127.0.0.1
    (for tests and benchmarks that run several SITLs side by side)."""
    for _ in range(100):
        base = random.randrange(20000, 60000)
        sockets = []
        try:
            for port in range(base - 1, base + robots):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                sockets.append(s)
                s.bind(("127.0.0.1", port))
            return base
        except OSError:
            continue
        finally:
            for s in sockets:
                s.close()
    raise RuntimeError("no free UDP ports")
