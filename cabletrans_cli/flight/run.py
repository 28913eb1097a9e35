"""The flight: connect, preflight, the phases of the seed's flights, and the safety supervisor.

Phases (each an `/events` message of kind `phase`): connect, preflight, takeoff (single-robot
controller, streamed setpoints to the formation of the spec's start configuration), taut
(every cable within tolerance of its length for the hold time), switch (stabilizer.controller
to the payload controller), track (the payload's reference: a blend from where the payload
is onto the spec's reference, the reference, a hold at its end), switch_back, land
(high-level land), then motors off and disarm.

Safety: the mocap thread forwards every frame to every robot as it arrives (thinned to
flight.mocap.rate), and one supervisor thread sends, for as long as the flight runs, a
setpoint to every robot whose motors the flight has started and that the high-level commander
does not fly at that moment, so no robot is ever without a command stream. It also watches the links (cflib's link errors, and silence longer than
timeouts.link), the mocap stream (no complete frame for mocap.max_gap) and the batteries. Any
of these, Ctrl-C, SIGTERM or an exception in the main thread lands the team: robots on the
payload controller are switched back, every reachable robot gets a high-level land and then
motors off; a robot whose link is gone gets an emergency stop sent on its link (which may not
arrive: its own commander watchdog then levels it after 0.5 s and stops its motors after 2 s).
A second Ctrl-C during that landing stops all motors at once.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Callable

from cabletrans_cli import vec3 as v
from cabletrans_cli.control.trajectory import Reference, make_trajectory
from cabletrans_cli.errors import InputError
from cabletrans_cli.flight import layout
from cabletrans_cli.flight.mocap import (
    LOCALIZATION_PORT,
    POSITION_PACKED_CHANNEL,
    Tracker,
    make_source,
    pack_positions,
)
from cabletrans_cli.flight.telemetry import Telemetry, needed_variables
from cabletrans_cli.log import LogWriter

SUPERVISOR_TICK = 0.004  # s between the supervisor's looks at the clock
SWITCH_TIMEOUT = 1.0  # s for a robot to confirm a controller switch
SETTLE_BEFORE_LAND = 0.3  # s of hold setpoints for the single-robot controller before the land
STOP_SETTLE = 0.3  # s after motors off before the links close
MOCAP_TOPIC = "/mocap/frames"
MOCAP_SCHEMA = {
    "title": "cabletrans.MocapFrame",
    "description": "One motion-capture frame as received (flight mode).",
    "type": "object",
    "properties": {
        "seq": {"type": "integer", "description": "Frame counter of the source."},
        "bodies": {"type": "object", "description": "Rigid-body name -> position [x, y, z], m."},
        "complete": {"type": "boolean", "description": "Every body the flight needs is in the frame."},
    },
}
_ZERO = (0.0, 0.0, 0.0)


class Status(str, Enum):
    completed = "completed: the team flew the reference and landed"
    dry_run = "dry run passed: connect, preflight and mocap checks; no takeoff, setpoint or arming command was sent"
    aborted = "aborted: the team was landed"
    interrupted = "interrupted (Ctrl-C): the team was landed"
    preflight_failed = "preflight failed: nothing was armed"
    connect_failed = "connection failed: nothing was armed"
    failed = "failed (internal error): the team was landed"

    @property
    def exit_code(self) -> int:
        return {Status.completed: 0, Status.dry_run: 0, Status.interrupted: 130}.get(self, 1)


class Abort(Exception):
    """A safety condition: the flight lands the team."""


class PreflightFailed(Exception):
    pass


class ConnectFailed(Exception):
    pass


@dataclass
class FlightResult:
    status: Status
    message: str
    log_path: Path
    outcomes: dict  # robot -> what became of it


@dataclass
class Robot:
    index: int
    name: str
    uri: str
    ident: int
    body: str
    scf: object = None
    mode: str = "idle"  # idle | stream | hl | lost | down
    target: Callable[[float], Reference] | None = None
    controller: int | None = None  # last confirmed stabilizer.controller
    last_rx: float = math.inf  # monotonic time of the last packet from it
    lost: str | None = None  # why its link is considered gone
    connected: bool = False
    outcome: str = "not flown"
    sent: dict = field(default_factory=lambda: {"setpoints": 0, "position_packets": 0})

    @property
    def cf(self):
        return self.scf.cf


def min_jerk(start, goal, t_start: float, duration: float, yaw: float = 0.0) -> Callable[[float], Reference]:
    """From start to goal at rest in `duration` s (quintic), then holding goal."""
    delta = v.sub(goal, start)

    def at(now: float) -> Reference:
        tau = min(max((now - t_start) / duration, 0.0), 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        ds = 30.0 * tau * tau * (1.0 - tau) ** 2 / duration
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration**2
        return Reference(v.add(start, v.scale(s, delta)), v.scale(ds, delta), v.scale(dds, delta), yaw)

    return at


class PayloadReference:
    """What the payload controller tracks: a blend from the measured payload position onto the
    spec's reference (transition s), the reference (duration s), then its last point (hold)."""

    def __init__(self, start, trajectory, t_start: float, transition: float, duration: float):
        self.trajectory = trajectory
        self.t_start = t_start
        self.transition = transition
        self.duration = duration
        first = trajectory(0.0)
        self.blend = min_jerk(start, first.position, t_start, transition, first.yaw)
        self.end = trajectory(duration)

    def __call__(self, now: float) -> Reference:
        t = now - self.t_start
        if t < self.transition:
            return self.blend(now)
        if t < self.transition + self.duration:
            return self.trajectory(t - self.transition)
        return Reference(self.end.position, _ZERO, _ZERO, self.end.yaw)


def _quat_of_yaw(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


class Flight:
    def __init__(self, exp, log_path: Path, dry_run: bool = False, say: Callable[[str], None] = print,
                 cache_dir: Path | None = None):
        if exp.payload is None:
            raise InputError("cabletrans fly flies payload teams, and the spec has no payload.")
        if exp.flight is None:
            raise InputError("cabletrans fly needs the spec's flight section (at least flight.mocap.type); see docs/flight.md.")
        from cabletrans_cli.firmware import MAX_ROBOTS
        from cabletrans_cli.sitl.vars import load_table

        if len(exp.robots) > MAX_ROBOTS:
            raise InputError(f"the firmware supports at most {MAX_ROBOTS} robots (the spec has {len(exp.robots)}).")
        self.exp = exp
        self.cfg = exp.flight
        self.log_path = Path(log_path)
        self.dry_run = dry_run
        self.say = say
        self.cache_dir = cache_dir
        self.table = load_table()
        uris = layout.robot_uris(exp)
        if self.cfg.mocap.type == "mock" and not dry_run and any(u.startswith("radio://") for u in uris):
            raise InputError("flight.mocap.type mock: its bodies stand still, so real robots may only use it with --dry-run.")
        if self.cfg.mocap.type == "sitl":
            if any(u.startswith("radio://") for u in uris):
                raise InputError("flight.mocap.type sitl: the SITL's stream only describes udp:// robots, not radio:// ones.")
            layout.sitl_mocap_port(exp)
        else:
            import importlib.util

            if importlib.util.find_spec("motioncapture") is None:
                raise InputError(f"flight.mocap.type {self.cfg.mocap.type} needs the motioncapture package (pip install motioncapture).")
        bodies = self.cfg.mocap.bodies
        self.robots = [
            Robot(i, r.name, uris[i], layout.robot_id(r, i), bodies.robots.get(r.name, r.name))
            for i, r in enumerate(exp.robots)
        ]
        self.payload_body = bodies.payload
        self.payload_id = layout.payload_id(exp)
        self.formation = exp.initial_robot_positions()
        self.cables = [r.cable.length for r in exp.robots]
        self.land_height = self.cfg.land.height if self.cfg.land.height is not None else (
            exp.ground.height if exp.ground is not None else 0.0)
        self.trajectory = make_trajectory(exp.reference)
        self.tracker = Tracker([r.body for r in self.robots], self.payload_body)
        self.source = None
        self.log: LogWriter | None = None
        self.telemetry: Telemetry | None = None
        self.t0 = time.monotonic()
        self.lock = threading.RLock()
        self.armed = False  # the flight has started motors: landing is owed
        self.landing = False
        self.fault: str | None = None
        self.fault_event = threading.Event()
        self.payload_reference: PayloadReference | None = None
        self._stop_supervisor = threading.Event()
        self._next_forward = -math.inf
        self._supervisor: threading.Thread | None = None
        self.phases: list[dict] = []
        self.max_mocap_gap = 0.0
        self._swarm = None

    # -- small helpers --------------------------------------------------------------------

    def t_ns(self, now: float | None = None) -> int:
        return round(((time.monotonic() if now is None else now) - self.t0) * 1e9)

    def event(self, kind: str, **detail) -> None:
        if self.log is not None:
            self.log.event(self.t_ns(), kind, detail)

    def phase(self, name: str, **detail) -> None:
        t = time.monotonic() - self.t0
        self.phases.append({"phase": name, "time": t, **detail})
        self.event("phase", phase=name, **detail)
        self.say(f"phase    {name}" + (f" ({detail['detail']})" if "detail" in detail else ""))

    def check(self, name: str, ok: bool, detail: str) -> None:
        self.say(f"{'PASS' if ok else 'FAIL'}     {name}: {detail}")
        self.event("preflight", check=name, ok=ok, detail=detail)
        if not ok:
            raise PreflightFailed(f"{name}: {detail}")

    def raise_fault(self, reason: str) -> None:
        """From any thread: the first reason wins and makes the main thread land the team."""
        with self.lock:
            if self.fault is not None:
                self.event("fault", reason=reason, note="while handling an earlier fault")
                return
            self.fault = reason
        self.event("fault", reason=reason)
        self.fault_event.set()

    def sleep(self, seconds: float) -> None:
        """Wait, or raise Abort as soon as a fault is reported."""
        if self.fault_event.wait(max(0.0, seconds)):
            raise Abort(self.fault)

    def alive(self) -> list[Robot]:
        return [r for r in self.robots if r.connected and r.lost is None]

    # -- run --------------------------------------------------------------------------------

    def run(self) -> FlightResult:
        previous_term = None
        try:
            previous_term = signal.signal(signal.SIGTERM, _sigterm)
        except ValueError:  # not the main thread (tests)
            pass
        status, message = Status.failed, ""
        try:
            with LogWriter(
                self.log_path,
                robots=[r.name for r in self.robots],
                spec_yaml=self.exp.to_yaml(),
                mode="flight",
                allocation=self.exp.controller.allocation,
                implementation="firmware",
                extra_metadata={"dry_run": str(self.dry_run).lower(), "uris": ",".join(r.uri for r in self.robots)},
                extra_topics={MOCAP_TOPIC: MOCAP_SCHEMA},
            ) as log:
                self.log = log
                try:
                    status, message = self._run()
                finally:
                    self._shutdown()
                    self.event("exit", status=status.name, message=message)
                    log.summary(self.t_ns(), self._summary(status, message))
        finally:
            if previous_term is not None:
                signal.signal(signal.SIGTERM, previous_term)
        return FlightResult(status, message, self.log_path, {r.name: r.outcome for r in self.robots})

    def _run(self) -> tuple[Status, str]:
        try:
            self.phase("connect")
            self._connect()
            self.phase("preflight")
            self._preflight()
            if self.dry_run:
                for r in self.robots:
                    r.outcome = "not flown (dry run)"
                return Status.dry_run, Status.dry_run.value
            self._fly()
            return Status.completed, Status.completed.value
        except ConnectFailed as exc:
            return Status.connect_failed, str(exc)
        except PreflightFailed as exc:
            return Status.preflight_failed, str(exc)
        except Abort as exc:
            self._abort(str(exc))
            return Status.aborted, str(exc)
        except KeyboardInterrupt:
            self._abort("Ctrl-C")
            return Status.interrupted, "Ctrl-C"
        except InputError:
            raise
        except Exception as exc:
            reason = f"{type(exc).__name__}: {exc}"
            self._abort(f"internal error ({reason})")
            return Status.failed, reason

    # -- connect ----------------------------------------------------------------------------

    def _connect(self) -> None:
        import cflib.crtp
        from cflib.crazyflie.swarm import CachedCfFactory, Swarm

        cflib.crtp.init_drivers()
        cache = str(self.cache_dir) if self.cache_dir is not None else None
        factory = CachedCfFactory(rw_cache=cache) if cache else CachedCfFactory()
        self._swarm = Swarm([r.uri for r in self.robots], factory=factory)
        scfs = []
        self._swarm.sequential(scfs.append)  # spec order, as the URIs were given
        errors: dict[str, str] = {}

        def open_one(robot: Robot) -> None:
            start = time.monotonic()
            outcome = _within(self.cfg.timeouts.connect, robot.scf.open_link)
            if outcome is None:
                outcome = _within(max(0.5, self.cfg.timeouts.connect - (time.monotonic() - start)), robot.scf.wait_for_params)
            if outcome is not None:
                errors[robot.name] = outcome
                return
            robot.connected = True
            robot.last_rx = time.monotonic()
            self.say(f"connect  {robot.name:<10} {robot.uri} ok ({time.monotonic() - start:.1f} s)")

        threads = []
        for robot, scf in zip(self.robots, scfs):
            robot.scf = scf
            scf.cf.packet_received.add_callback(self._on_packet(robot))
            scf.cf.connection_lost.add_callback(self._on_link_error(robot))
            threads.append(threading.Thread(target=open_one, args=(robot,), daemon=True))
        for t in threads:
            t.start()
        for t in threads:
            t.join(self.cfg.timeouts.connect * 2 + 1.0)
        for robot in self.robots:
            if robot.name in errors or not robot.connected:
                why = errors.get(robot.name, "no answer")
                self.event("connect_failed", robot=robot.name, uri=robot.uri, error=why)
                raise ConnectFailed(f"{robot.name} ({robot.uri}): {why}")
        self.event("connected", robots={r.name: r.uri for r in self.robots})

    def _on_packet(self, robot: Robot):
        def stamp(pk) -> None:
            robot.last_rx = time.monotonic()

        return stamp

    def _on_link_error(self, robot: Robot):
        def lost(uri, message) -> None:
            self._lose(robot, f"link error: {' '.join(str(message).split())[:120]}")

        return lost

    def _lose(self, robot: Robot, why: str) -> None:
        with self.lock:
            if robot.lost is not None:
                return
            robot.lost = why
            was = robot.mode
            robot.mode = "lost"
        self.event("link_lost", robot=robot.name, reason=why, mode=was)
        self.say(f"link     {robot.name}: lost ({why})")
        if self.armed and not self.landing:
            self.raise_fault(f"{robot.name}: link lost ({why})")

    # -- preflight --------------------------------------------------------------------------

    def _preflight(self) -> None:
        names = {r.name: layout.upload_values(self.exp, r.index, self.table) for r in self.robots}
        for r in self.robots:
            names[r.name]["stabilizer.controller"] = self.cfg.single_controller
        # 1. the firmware has the payload controller's parameters and log variables
        missing = {}
        for r in self.robots:
            params = [n for n in names[r.name] if r.cf.param.toc.get_element_by_complete_name(n) is None]
            logs = [n for n in needed_variables() if r.cf.log.toc.get_element_by_complete_name(n) is None]
            if params or logs:
                missing[r.name] = params + logs
        self.check(
            "firmware",
            not missing,
            "; ".join(f"{k} lacks {', '.join(v[:4])}{' ...' if len(v) > 4 else ''} ({len(v)} names)" for k, v in missing.items())
            or f"every robot exposes the payload controller's {len(next(iter(names.values())))} parameters and its log variables",
        )
        # telemetry first: the battery check reads it
        self.telemetry = Telemetry(self.log, [r.name for r in self.robots], self.exp.controller.allocation, self.t0,
                                   self.cfg.log_rate)
        for r in self.robots:
            self.telemetry.start(r.index, r.cf)
        # 2. battery
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and any(t.vbat is None for t in self.telemetry.latest):
            time.sleep(0.02)
        volts = {r.name: self.telemetry.latest[r.index].vbat for r in self.robots}
        low = [n for n, value in volts.items() if value is None or not value >= self.cfg.battery_min]
        self.check(
            "battery",
            not low,
            ", ".join(f"{n} {'no reading' if value is None else f'{value:.2f} V'}" for n, value in volts.items())
            + f" (at least {self.cfg.battery_min:g} V)",
        )
        # 3. upload and read back
        bad = self._upload(names)
        total = sum(len(v) for v in names.values())
        self.check("parameters", not bad, "; ".join(bad[:3]) + (" ..." if len(bad) > 3 else "") if bad
                   else f"{total} values uploaded and read back ({len(self.robots)} robots)")
        for r in self.robots:
            r.controller = self.cfg.single_controller
        # 4. motion capture: every body, at the stated rate, and the robots' estimates agree
        self._start_mocap()
        self._start_supervisor()
        deadline = time.monotonic() + self.cfg.timeouts.mocap
        while time.monotonic() < deadline and self.tracker.snapshot() is None:
            if self.source.error:
                break
            time.sleep(0.02)
        if self.tracker.snapshot() is None:
            why = self.source.error or (
                f"missing {', '.join(sorted(self.tracker.missing))}" if self.tracker.last_any else "no frames at all")
            self.check("mocap", False, f"no complete frame within {self.cfg.timeouts.mocap:g} s ({why})")
        first, start = self.tracker.complete, time.monotonic()
        time.sleep(0.6)
        rate = (self.tracker.complete - first) / (time.monotonic() - start)
        self.check("mocap rate", rate >= 0.8 * self.cfg.mocap.rate,
                   f"{rate:.0f} complete frames/s (positions go out at {self.cfg.mocap.rate:g} Hz)")
        far = []
        for r in self.robots:
            est, seen = self.telemetry.latest[r.index].position, self.tracker.robot(r.index)
            if est is None or seen is None or v.norm(v.sub(est, seen)) > 0.1:
                far.append(f"{r.name} estimate {_fmt(est)} vs mocap {_fmt(seen)}")
        self.check("estimates", not far, "; ".join(far) or "every robot's on-board position is within 0.1 m of its mocap body")
        payload = self.tracker.payload()
        self.say(f"         payload at {_fmt(payload)}, robots at " + ", ".join(
            f"{r.name} {_fmt(self.tracker.robot(r.index))}" for r in self.robots))

    def _upload(self, values: dict) -> list[str]:
        """Write every value, then read each back; the list of mismatches (empty: all good)."""
        problems: list[str] = []
        threads = [threading.Thread(target=self._upload_one, args=(r, values[r.name], problems), daemon=True)
                   for r in self.robots]
        for t in threads:
            t.start()
        for t in threads:
            t.join(self.cfg.timeouts.params + 1.0)
        return problems

    def _upload_one(self, robot: Robot, values: dict, problems: list) -> None:
        seen: dict[str, str] = {}
        arrived = threading.Condition()

        def on_update(name: str, value: str) -> None:
            with arrived:
                if name in values:
                    seen[name] = value
                    arrived.notify_all()

        param = robot.cf.param
        param.all_update_callback.add_callback(on_update)
        deadline = time.monotonic() + self.cfg.timeouts.params
        try:
            for phase in ("write", "read"):
                with arrived:
                    seen.clear()
                for name, value in values.items():
                    if phase == "write":
                        param.set_value(name, int(value) if not self.table.param(name).type.is_float else float(value))
                    else:
                        param.request_param_update(name)
                with arrived:
                    while len(seen) < len(values):
                        left = deadline - time.monotonic()
                        if left <= 0:
                            problems.append(f"{robot.name}: {len(values) - len(seen)} of {len(values)} parameters not "
                                            f"answered within {self.cfg.timeouts.params:g} s")
                            return
                        arrived.wait(left)
            for name, value in values.items():
                if not layout.same_value(self.table.param(name), value, float(seen[name])):
                    problems.append(f"{robot.name}: {name} reads back {seen[name]} instead of {value:g}")
        finally:
            param.all_update_callback.remove_callback(on_update)
        self.event("upload", robot=robot.name, values=len(values), problems=[p for p in problems if p.startswith(robot.name)])

    # -- mocap and the supervisor -----------------------------------------------------------

    def _start_mocap(self) -> None:
        self.source = make_source(self.exp)
        self.source.start(self._on_frame)

    def _on_frame(self, frame) -> None:
        now = frame.stamp
        age = self.tracker.age(now)
        if self.armed and math.isfinite(age):
            self.max_mocap_gap = max(self.max_mocap_gap, age)
        complete = self.tracker.add(frame)
        self.log.message(MOCAP_TOPIC, self.t_ns(now), {"seq": frame.seq, "bodies": frame.bodies, "complete": complete})
        # forwarded from this thread, as it arrives; a faster system is thinned to about `rate`
        period = 1.0 / self.cfg.mocap.rate
        if complete and self._supervisor is not None and now >= self._next_forward - 0.3 * period:
            self._next_forward = max(self._next_forward + period, now + 0.7 * period)
            try:
                self._forward(frame)
            except Exception as exc:  # noqa: BLE001 - e.g. a body beyond what a packed position holds
                self.raise_fault(f"mocap positions could not be sent ({exc})")

    def _start_supervisor(self) -> None:
        self._supervisor = threading.Thread(target=self._supervise, name="flight-supervisor", daemon=True)
        self._supervisor.start()

    def _supervise(self) -> None:
        setpoint_period = 1.0 / self.cfg.setpoint_rate
        log_period = 1.0 / self.cfg.log_rate
        next_setpoint = next_sample = time.monotonic()
        errors = 0
        while not self._stop_supervisor.is_set():
            now = time.monotonic()
            try:
                if now >= next_setpoint:
                    next_setpoint = max(next_setpoint + setpoint_period, now - setpoint_period)
                    self._stream(now)
                if now >= next_sample:
                    next_sample = max(next_sample + log_period, now - log_period)
                    self._sample(now)
                self._watch(now)
            except Exception as exc:  # noqa: BLE001 - the stream must go on; the fault lands the team
                errors += 1
                if errors == 1:
                    self.raise_fault(f"internal error in the supervisor ({type(exc).__name__}: {exc})")
            time.sleep(SUPERVISOR_TICK)

    def _forward(self, frame) -> None:
        """One frame to every live link: packed positions of the whole team and the payload."""
        from cflib.crtp.crtpstack import CRTPPacket

        if self._stop_supervisor.is_set():
            return

        items = [(r.ident, frame.bodies[r.body]) for r in self.robots] + [
            (self.payload_id, frame.bodies[self.payload_body])]
        packets = pack_positions(items)
        for r in self.alive():
            for data in packets:
                pk = CRTPPacket()
                pk.set_header(LOCALIZATION_PORT, POSITION_PACKED_CHANNEL)
                pk.data = data
                r.cf.send_packet(pk)
                r.sent["position_packets"] += 1

    def _stream(self, now: float) -> None:
        with self.lock:
            streamed = [(r, r.target) for r in self.robots if r.mode == "stream" and r.target is not None]
        for r, target in streamed:
            ref = target(now)
            r.cf.commander.send_full_state_setpoint(
                list(ref.position), list(ref.velocity), list(ref.acceleration), _quat_of_yaw(ref.yaw), 0.0, 0.0, 0.0)
            r.sent["setpoints"] += 1

    def _sample(self, now: float) -> None:
        """The log contract's sampled topics, all at one time stamp (see telemetry.py)."""
        t = self.t_ns(now)
        frame = self.tracker.snapshot()
        if frame is not None and now - frame.stamp < self.cfg.mocap.max_gap:
            self.log.payload_state(t, frame.bodies[self.payload_body], self.tracker.payload_velocity())
        reference = self.payload_reference
        if reference is not None:
            ref = reference(now)
            self.log.payload_reference(t, ref.position, ref.velocity, ref.acceleration)
        if self.telemetry is not None:
            self.telemetry.sample(t, now, {r.index for r in self.robots if r.controller == self.cfg.payload_controller})

    def _watch(self, now: float) -> None:
        if not self.armed:
            return
        for r in self.robots:
            if r.connected and r.lost is None and now - r.last_rx > self.cfg.timeouts.link:
                self._lose(r, f"no packet for {now - r.last_rx:.2f} s")
        if self.landing:
            return
        age = self.tracker.age(now)
        if age > self.cfg.mocap.max_gap:
            missing = sorted(self.tracker.missing) if self.tracker.last_any and now - self.tracker.last_any < age else []
            self.raise_fault(f"mocap: no complete frame for {age:.2f} s" + (f" (missing {', '.join(missing)})" if missing else ""))
        for r in self.alive():
            volts = self.telemetry.latest[r.index].vbat
            if volts is not None and volts < self.cfg.battery_land:
                self.raise_fault(f"{r.name}: battery at {volts:.2f} V, below flight.battery_land {self.cfg.battery_land:g} V")

    # -- the flight -------------------------------------------------------------------------

    def _fly(self) -> None:
        cfg = self.cfg
        self.phase("takeoff", detail=f"single-robot controller to the start formation in {cfg.takeoff.duration:g} s")
        starts = [self.tracker.robot(r.index) for r in self.robots]
        if self.tracker.age() > self.cfg.mocap.max_gap or None in starts:
            raise Abort("no fresh mocap frame at takeoff")
        now = time.monotonic()
        with self.lock:
            self.armed = True
            for r, start in zip(self.robots, starts):
                r.target = min_jerk(start, self.formation[r.index], now, cfg.takeoff.duration)
                r.mode = "stream"  # the supervisor's next tick sends the first setpoint
                r.cf.supervisor.send_arming_request(True)
                r.outcome = "flying"
        self.event("arming", armed=True)
        self.sleep(cfg.takeoff.duration)

        self.phase("taut", detail=f"every cable within {cfg.taut.tolerance:g} m of its length for {cfg.taut.hold:g} s")
        self._wait_taut()

        self.phase("switch", controller=cfg.payload_controller)
        frame_payload = self.tracker.payload()
        self.payload_reference = PayloadReference(frame_payload, self.trajectory, time.monotonic(), cfg.transition,
                                                  self.exp.duration)
        self._switch(cfg.payload_controller, lambda r: self.payload_reference, strict=True)

        self.phase("track", detail=f"{cfg.transition:g} s onto the reference, {self.exp.duration:g} s of it, {cfg.hold:g} s hold")
        self.sleep(cfg.transition + self.exp.duration + cfg.hold)

        self.phase("switch_back", controller=cfg.single_controller)
        self._switch_back(strict=True)

        self.phase("land", detail=f"high-level land to z = {self.land_height:g} m")
        self._land()

    def _wait_taut(self) -> None:
        cfg = self.cfg.taut
        start = time.monotonic()
        since = None
        while True:
            now = time.monotonic()
            frame = self.tracker.snapshot()
            slack = []
            if frame is not None:
                p0 = frame.bodies[self.payload_body]
                for r in self.robots:
                    d = v.norm(v.sub(frame.bodies[r.body], p0))
                    if abs(d - self.cables[r.index]) > cfg.tolerance:
                        slack.append(f"{r.name} {d:.3f} m of {self.cables[r.index]:g} m")
            if frame is not None and not slack:
                since = now if since is None else since
                if now - since >= cfg.hold:
                    self.event("taut", after_s=now - start)
                    return
            else:
                since = None
            if now - start > cfg.timeout:
                raise Abort(f"the cables were not taut within {cfg.timeout:g} s ({'; '.join(slack) or 'no mocap frame'})")
            self.sleep(0.02)

    def _switch(self, value: int, target_for: Callable[[Robot], Callable], strict: bool, robots=None) -> list[Robot]:
        """stabilizer.controller = value on each robot; a robot's stream changes to its new
        target as soon as it confirms (until then the old target suits the old controller)."""
        robots = self.alive() if robots is None else robots
        done = {r.name: threading.Event() for r in robots}
        callbacks = []
        for r in robots:
            def confirmed(name, text, r=r):
                try:
                    got = int(float(text))
                except ValueError:
                    return
                if got != value or done[r.name].is_set():
                    return
                with self.lock:
                    r.controller = value
                    if r.mode == "stream":
                        r.target = target_for(r)
                done[r.name].set()

            r.cf.param.add_update_callback(group="stabilizer", name="controller", cb=confirmed)
            callbacks.append((r, confirmed))
        for r in robots:
            r.cf.param.set_value("stabilizer.controller", value)
        deadline = time.monotonic() + SWITCH_TIMEOUT
        for r in robots:
            done[r.name].wait(max(0.0, deadline - time.monotonic()))
        for r, cb in callbacks:
            try:
                r.cf.param.remove_update_callback(group="stabilizer", name="controller", cb=cb)
            except Exception:  # noqa: BLE001 - a link that went away took its callbacks along
                pass
        late = [r for r in robots if not done[r.name].is_set()]
        self.event("controller_switch", value=value, confirmed=[r.name for r in robots if done[r.name].is_set()],
                   unconfirmed=[r.name for r in late])
        if late and strict:
            raise Abort(f"{', '.join(r.name for r in late)} did not confirm stabilizer.controller = {value} within {SWITCH_TIMEOUT:g} s")
        if strict and self.fault_event.is_set():
            raise Abort(self.fault)
        return late

    def _hold_here(self, r: Robot) -> Callable[[float], Reference]:
        """Hold where the robot is: mocap if fresh, else its own estimate, else its formation point."""
        here = self.tracker.robot(r.index) if self.tracker.age() < self.cfg.mocap.max_gap else None
        if here is None and self.telemetry is not None:
            here = self.telemetry.latest[r.index].position
        here = here or self.formation[r.index]
        return lambda now: Reference(here, _ZERO, _ZERO, 0.0)

    def _switch_back(self, strict: bool) -> None:
        on_payload = [r for r in self.alive() if r.controller != self.cfg.single_controller]
        if on_payload:
            self._switch(self.cfg.single_controller, self._hold_here, strict, on_payload)
        self.payload_reference = None
        if on_payload:
            # the single-robot controller takes over on a stream of hold setpoints first
            if strict:
                self.sleep(SETTLE_BEFORE_LAND)
            else:
                time.sleep(SETTLE_BEFORE_LAND)

    def _land(self) -> None:
        speed = self.cfg.land.speed
        durations = {}
        with self.lock:
            self.landing = True
            for r in self.alive():
                est = self.telemetry.latest[r.index].position or self.tracker.robot(r.index) or self.formation[r.index]
                durations[r.name] = max(1.0, (est[2] - self.land_height) / speed)
                r.mode = "hl"  # the supervisor stops streaming to it: the high-level commander lands it
                r.cf.commander.send_notify_setpoint_stop()
                r.cf.high_level_commander.land(self.land_height, durations[r.name])
        self.event("land", height=self.land_height, durations=durations)
        wait = max(durations.values(), default=0.0) + 0.5
        end = time.monotonic() + wait
        while time.monotonic() < end:
            time.sleep(0.05)
        for r in self.alive():
            r.cf.high_level_commander.stop()  # motors off
            r.cf.supervisor.send_arming_request(False)
            with self.lock:
                r.mode = "down"
            r.outcome = "landed, motors off"
        for r in self.robots:
            if r.lost is not None:
                self._stop_lost(r)
        self.event("arming", armed=False)
        time.sleep(STOP_SETTLE)

    def _stop_lost(self, r: Robot) -> None:
        try:
            r.cf.supervisor.send_emergency_stop()  # through a dead link it may never arrive
        except Exception:  # noqa: BLE001
            pass
        r.outcome = (f"link lost ({r.lost}): emergency stop sent; without setpoints its commander watchdog "
                     "levels it after 0.5 s and stops its motors after 2 s")
        self.event("emergency_stop", robot=r.name, reason=r.lost)

    def _abort(self, reason: str) -> None:
        """Land whatever is flying; nothing to do if the flight never started motors."""
        self.event("abort", reason=reason)
        self.say(f"abort    {reason}")
        if not self.armed:
            return
        try:
            self.phase("abort_landing", detail=reason)
            with self.lock:
                self.landing = True
            self._switch_back(strict=False)
            self._land()
        except KeyboardInterrupt:
            self.say("abort    second Ctrl-C: stopping every motor now")
            self._emergency_stop_all("second Ctrl-C during the landing")
        except Exception as exc:  # noqa: BLE001 - the landing failed: stop the motors instead
            self._emergency_stop_all(f"landing failed ({type(exc).__name__}: {exc})")

    def _emergency_stop_all(self, why: str) -> None:
        for r in self.robots:
            if r.connected:
                try:
                    r.cf.supervisor.send_emergency_stop()
                except Exception:  # noqa: BLE001
                    pass
                r.outcome = f"emergency-stopped ({why})"
        self.event("emergency_stop", robots=[r.name for r in self.robots], reason=why)

    # -- shutdown ---------------------------------------------------------------------------

    def _shutdown(self) -> None:
        self._stop_supervisor.set()
        if self._supervisor is not None:
            self._supervisor.join(timeout=2.0)
        if self.source is not None:
            self.source.close()
        for r in self.robots:
            if r.connected and self.telemetry is not None and r.lost is None:
                self.telemetry.stop(r.index)
        for r in self.robots:
            if r.scf is None:
                continue
            if self.armed:
                # cflib's close_link sends a zero-thrust setpoint: motors off, once more
                _within(3.0, r.scf.close_link)
            else:
                # never armed: leave the robots exactly as they were (no setpoint at all)
                _close_quietly(r.scf)
        for r in self.robots:
            if r.connected and r.lost is None and r.outcome == "flying":
                r.outcome = "link closed (zero-thrust setpoint sent)"
        for r in self.robots:
            self.say(f"robot    {r.name:<10} {r.outcome}")

    def _summary(self, status: Status, message: str) -> dict:
        return {
            "status": status.name,
            "message": message,
            "dry_run": self.dry_run,
            "phases": self.phases,
            "robots": {
                r.name: {
                    "uri": r.uri,
                    "id": r.ident,
                    "outcome": r.outcome,
                    "link_lost": r.lost,
                    **r.sent,
                    "telemetry_samples": self.telemetry.latest[r.index].samples if self.telemetry else {},
                }
                for r in self.robots
            },
            "mocap": {
                "type": self.cfg.mocap.type,
                "frames": self.source.frames if self.source else 0,
                "complete": self.tracker.complete,
                "incomplete": self.tracker.incomplete,
                "max_gap_in_flight_s": self.max_mocap_gap,
                "payload_id": self.payload_id,
            },
        }


def _sigterm(signum, frame):
    raise KeyboardInterrupt  # lands the team like Ctrl-C


def _within(seconds: float, func) -> str | None:
    """Run a blocking cflib call with a deadline: None on success, else why it failed."""
    result: list = []

    def target():
        try:
            func()
            result.append(None)
        except Exception as exc:  # noqa: BLE001 - reported to the caller as text
            text = str(exc).split("\n\n")[0]  # cflib appends tracebacks after a blank line
            result.append(" ".join(text.split())[:200] or type(exc).__name__)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        return f"no answer within {seconds:g} s"
    return result[0]


def _close_quietly(scf) -> None:
    """Close a link without cflib's parting zero-thrust setpoint."""
    cf = scf.cf
    link = cf.link
    if link is not None:
        cf.link = None
        try:
            link.close()
        except Exception:  # noqa: BLE001
            pass
    _within(3.0, cf.close_link)
    scf._is_link_open = False


def _fmt(p) -> str:
    return "none" if p is None else "[" + ", ".join(f"{c:.3f}" for c in p) + "]"
