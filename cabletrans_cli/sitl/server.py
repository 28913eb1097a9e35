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
from enum import Enum
from itertools import combinations
from pathlib import Path
from typing import Callable

from cabletrans_cli import vec3 as v
from cabletrans_cli.build import build_team
from cabletrans_cli.dynamics import PayloadState, RobotState, State, is_finite
from cabletrans_cli.errors import InputError
from cabletrans_cli.log import LogWriter
from cabletrans_cli.sitl import vars as tv
from cabletrans_cli.sitl.mocap import MocapStream
from cabletrans_cli.sitl.robot import MODE_PAYLOAD, Measurement, VirtualCrazyflie

HOST = "127.0.0.1"  # never anything else: the SITL is a local test double
DEFAULT_PORT = 19850  # cflib's UDP driver scans 19850-19859
MAX_LAG = 0.2  # s behind the wall clock before the schedule is moved instead of caught up
FLOOR_BELOW_START = 1.0  # m under the lowest body when the spec has no ground
_RECV_BATCH = 256  # datagrams read from one socket before the loop looks at the clock again


class Status(str, Enum):
    completed = "completed (duration reached)"
    interrupted = "interrupted (Ctrl-C)"
    terminated = "terminated (SIGTERM)"
    failed = "failed (internal error)"

    @property
    def exit_code(self) -> int:
        return {Status.completed: 0, Status.interrupted: 130, Status.terminated: 143, Status.failed: 1}[self]


@dataclass
class SitlConfig:
    log_path: Path
    base_port: int = DEFAULT_PORT
    mocap_port: int | None = None  # default: base_port - 1
    duration: float | None = None  # s of simulated time; None: until Ctrl-C
    drop: float = 0.0  # share of streamed datagrams lost in each direction
    seed: int = 0
    boot_params: str = "spec"  # "spec": as uploaded from the spec; "defaults": the table's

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
    status: Status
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


def endpoints(exp, base_port: int) -> list[tuple[str, str]]:
    """(robot name, cflib URI) in spec order."""
    return [(r.name, f"udp://{HOST}:{base_port + i}") for i, r in enumerate(exp.robots)]


def address_id(robot, index: int) -> int:
    """The id packed external positions use: the last byte of the spec's radio address."""
    from cabletrans_cli.flight.layout import robot_id

    return robot_id(robot, index)


def floor_height(exp, state: State) -> float:
    lowest = min(r.position[2] for r in state.robots)
    if state.payload is not None:
        lowest = min(lowest, state.payload.position[2])
    if exp.ground is None:
        return lowest - FLOOR_BELOW_START
    if not exp.ground.height < lowest:
        raise InputError(
            f"ground.height {exp.ground.height:g} m: the SITL starts the team in the air, so the ground "
            f"must be below its lowest body (z = {lowest:.3g} m)"
        )
    return exp.ground.height


class SitlServer:
    def __init__(self, exp, config: SitlConfig, on_ready: Callable[["SitlServer"], None] | None = None):
        self.exp = exp
        self.config = config
        self.on_ready = on_ready
        self.names = [r.name for r in exp.robots]
        self.table = tv.load_table()
        self.team, self.state = build_team(exp)
        self.floor = floor_height(exp, self.state)
        rng = random.Random(config.seed)
        self.robots = [
            VirtualCrazyflie(
                i, r.name, exp, self.table, config.boot_params, address_id(r, i), config.drop,
                random.Random(rng.random()),
            )
            for i, r in enumerate(exp.robots)
        ]
        self.sockets: list[socket.socket] = []
        self.mocap: MocapStream | None = None
        self._selector: selectors.BaseSelector | None = None
        self._stop: Status | None = None
        self.frozen = False
        self.ground_contact: float | None = None
        self.log: _Background | None = None
        self._pairs = list(combinations(range(len(self.names)), 2))
        self._in_contact = {pair: False for pair in self._pairs}
        self._slack = [False] * len(self.names)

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
                sock = self._bind(self.config.base_port + i)
                self.sockets.append(sock)
                self._selector.register(sock, selectors.EVENT_READ, robot)
            mocap_sock = self._bind(self.config.mocap)
            self.sockets.append(mocap_sock)
            self.mocap = MocapStream(mocap_sock, self.names, mute=self.mute)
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
        self._stop = Status.terminated if signum == signal.SIGTERM else Status.interrupted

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
        status = Status.interrupted
        try:
            self._open()
            # LogWriter chains its Ctrl-C handler to ours, after finishing a record in progress
            with LogWriter(
                self.config.log_path,
                robots=self.names,
                spec_yaml=self.exp.to_yaml(),
                mode="sitl",
                allocation=self.exp.controller.allocation,
                implementation="firmware",
                extra_metadata={"base_port": str(self.config.base_port), "mocap_port": str(self.config.mocap)},
            ) as log:
                self.log = _Background(log)
                try:
                    self._boot()
                    if self.on_ready is not None:
                        self.on_ready(self)
                    status = self._loop(timing)
                except KeyboardInterrupt:
                    status = Status.interrupted
                except BaseException:
                    status = Status.failed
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

    def stop(self, status: Status = Status.interrupted) -> None:
        self._stop = status

    def mute(self, name, seconds: float | None, t: float) -> str | None:
        """Fault tests: robot `name`'s endpoint neither hears nor answers, as if its radio link
        broke, for `seconds` (None: until unmuted; 0: unmute now). Its firmware runs on and
        reacts as on board (the commander watchdog, the link-loss reset of its log blocks)."""
        if name not in self.names:
            return f"no robot named {name!r}"
        robot = self.robots[self.names.index(name)]
        robot.muted_until = math.inf if seconds is None else t + seconds
        self.log.event(round(t * 1e9), "mute" if seconds != 0 else "unmute", {"robot": name, "seconds": seconds})
        return None

    def _boot(self) -> None:
        for robot, m in zip(self.robots, self._measurements()):
            robot.boot_hover(0.0, m)
        self.log.event(0, "sitl_start", {
            "endpoints": dict(endpoints(self.exp, self.config.base_port)),
            "mocap_port": self.config.mocap,
            "floor_m": self.floor,
            "params": self.config.boot_params,
        })

    def _loop(self, timing: Timing) -> Status:
        dt = 1.0 / self.exp.control_rate
        duration = self.config.duration
        ticks_total = None if duration is None else round(duration * self.exp.control_rate)
        stats = _TickStats(dt)
        clock = time.perf_counter
        start = clock()
        origin = start  # wall time of tick 0 on the current schedule
        k = 0
        try:
            while self._stop is None:
                if ticks_total is not None and k >= ticks_total:
                    return Status.completed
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
                if getattr(owner, "muted_until", -math.inf) > t:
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

    def _measurements(self) -> list[Measurement]:
        s = self.state
        team = tuple(r.position for r in s.robots)
        return [Measurement(r, s.payload, team) for r in s.robots]

    def _tick(self, k: int, dt: float) -> None:
        exp = self.exp
        state = self.state
        t = state.t
        motors = [robot.control(t, dt, m) for robot, m in zip(self.robots, self._measurements())]
        if k % max(1, round(exp.control_rate / exp.log_rate)) == 0:
            self._log_samples(t)
        self.mocap.tick(t, state)
        for robot, sock in zip(self.robots, self.sockets):
            packets = robot.log_packets(t)
            if robot.muted_until > t:
                continue
            for packet in packets:
                try:
                    sock.sendto(packet, robot.client)
                except OSError:
                    pass
        self._check_collisions(t)
        if not self.frozen:
            new_state, forces = self.team.step(state, motors, exp.physics_step, exp.control_substeps)
            self._check_slack(new_state.t, forces)
            self.state = self._settle(new_state)
        else:
            self.state = state._replace(t=t + dt)
        self._flush_events()

    def _settle(self, state: State) -> State:
        """Ground and divergence: the floor stops free robots; a payload team that reaches it,
        or any state that diverges, is frozen where it is (no contact dynamics yet)."""
        if not is_finite(state):
            return self._freeze(self.state, "diverged")
        floor = self.floor
        if state.payload is not None:
            if state.payload.position[2] < floor or any(r.position[2] < floor for r in state.robots):
                return self._freeze(state, "ground_contact")
            return state
        if not any(r.position[2] < floor for r in state.robots):
            return state
        robots = []
        for robot, r in zip(self.robots, state.robots):
            if r.position[2] < floor:
                if not robot.crashed:
                    robot.crashed = True
                    self.log.event(round(state.t * 1e9), "ground_contact", {"robot": robot.name, "speed": v.norm(r.velocity)})
                    if self.ground_contact is None:
                        self.ground_contact = state.t
                r = RobotState((r.position[0], r.position[1], floor), v.ZERO, r.attitude, v.ZERO)
            robots.append(r)
        return state._replace(robots=tuple(robots))

    def _freeze(self, state: State, kind: str) -> State:
        if self.frozen:
            return state
        self.frozen = True
        for robot in self.robots:
            robot.crashed = True
        if self.ground_contact is None:
            self.ground_contact = state.t
        still = tuple(RobotState(r.position, v.ZERO, r.attitude, v.ZERO) for r in state.robots)
        payload = None if state.payload is None else PayloadState(state.payload.position, v.ZERO)
        rates = None if state.cable_rates is None else tuple(v.ZERO for _ in state.cable_rates)
        frozen = State(state.t, still, payload, state.cable_directions, rates)
        detail = {"floor_m": self.floor, "note": "the team stays where it is until the SITL restarts"}
        if state.payload is not None:
            detail["payload"] = list(state.payload.position)
        self.log.event(round(state.t * 1e9), kind, detail)
        return frozen

    def _check_collisions(self, t: float) -> None:
        limit = self.exp.collision_distance
        robots = self.state.robots
        for i, j in self._pairs:
            d = v.norm(v.sub(robots[i].position, robots[j].position))
            touching = d < limit
            if touching != self._in_contact[(i, j)]:
                self._in_contact[(i, j)] = touching
                kind = "collision" if touching else "collision_end"
                self.log.event(round(t * 1e9), kind, {"pair": [self.names[i], self.names[j]], "distance": d})

    def _check_slack(self, t: float, forces) -> None:
        for k, tension in enumerate(forces.tensions):
            if (tension < 0.0) != self._slack[k]:
                self._slack[k] = tension < 0.0
                kind = "cable_slack" if self._slack[k] else "cable_taut"
                self.log.event(round(t * 1e9), kind, {"robot": self.names[k], "tension": tension})

    def _log_samples(self, t: float) -> None:
        log, state = self.log, self.state
        t_ns = round(t * 1e9)
        if state.payload is not None:
            log.payload_state(t_ns, state.payload.position, state.payload.velocity)
        carriers = [r for r in self.robots if r.mode == MODE_PAYLOAD]
        if carriers:  # the payload's reference, as the first robot on the payload controller has it
            position, velocity, acceleration, _ = carriers[0].reference()
            log.payload_reference(t_ns, position, velocity, acceleration)
        for i, (robot, r) in enumerate(zip(self.robots, state.robots)):
            log.robot_state(t_ns, i, r.position, r.velocity, r.attitude, r.body_rate)
            o = robot.output
            q = o.q_desired
            log.robot_command(
                t_ns, i, o.thrust, (o.torque.x, o.torque.y, o.torque.z), tuple(o.motor_forces),
                (o.mu_desired.x, o.mu_desired.y, o.mu_desired.z), (q.x, q.y, q.z, q.w),
            )
            if robot.mode == MODE_PAYLOAD:
                method, status, iterations, solve_us, mu = robot.allocation()
                log.allocation(t_ns, i, method, status, iterations, solve_us, mu)
                if status != "solved":
                    log.event(t_ns, "qp_failure", {"robot": robot.name, "status": status})

    def _flush_events(self) -> None:
        sources = [r.events for r in self.robots]
        if self.mocap is not None:
            sources.append(self.mocap.events)
        for events in sources:
            for t, kind, detail in events:
                self.log.event(round(t * 1e9), kind, detail)
            events.clear()

    def _result(self, status: Status, timing: Timing) -> SitlResult:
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
                "emergency_stopped": robot.locked,
            }
            for robot in self.robots
        }
        return SitlResult(status, timing, Path(self.config.log_path), robots,
                          self.mocap.sent if self.mocap else 0, self.ground_contact)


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
