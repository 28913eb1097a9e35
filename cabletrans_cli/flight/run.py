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

This module holds the phase sequence; the parts are one module each: connect.py (links),
preflight.py (the checks), supervisor.py (mocap forwarding, setpoint streams, the watch),
safety.py (landing and aborts), common.py (outcome, exceptions, per-robot state).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from pathlib import Path
from typing import Callable

from cabletrans_cli import vec3 as v
from cabletrans_cli.control.trajectory import Reference, make_trajectory
from cabletrans_cli.errors import InputError
from cabletrans_cli.flight import layout
from cabletrans_cli.flight.common import Abort, ConnectFailed, FlightResult, PreflightFailed, Robot, Status
from cabletrans_cli.flight.connect import Links, _close_quietly, _within
from cabletrans_cli.flight.mocap import Tracker
from cabletrans_cli.flight.preflight import Preflight
from cabletrans_cli.flight.safety import SETTLE_BEFORE_LAND, STOP_SETTLE, Safety
from cabletrans_cli.flight.supervisor import MOCAP_SCHEMA, MOCAP_TOPIC, SUPERVISOR_TICK, Supervisor
from cabletrans_cli.flight.telemetry import Telemetry
from cabletrans_cli.log import LogWriter

# the names other modules import from here (the parts of the flight live in their own modules)
__all__ = [
    "MOCAP_SCHEMA", "MOCAP_TOPIC", "SETTLE_BEFORE_LAND", "STOP_SETTLE", "SUPERVISOR_TICK", "SWITCH_TIMEOUT",
    "Abort", "ConnectFailed", "Flight", "FlightResult", "PayloadReference", "PreflightFailed", "Robot",
    "Status", "min_jerk",
]

SWITCH_TIMEOUT = 1.0  # s for a robot to confirm a controller switch
_ZERO = (0.0, 0.0, 0.0)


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


class Flight(Links, Preflight, Supervisor, Safety):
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
