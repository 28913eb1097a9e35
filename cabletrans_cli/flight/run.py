"""`cabletrans fly`: connect, preflight, then the flight procedure (cabletrans_cli.procedure)
driven over cflib, with every path ending in a landing or stopped motors.

The parts, one object each, built with what they need:
- `links` (links.py): open, watch and close the radio links;
- `preflight` (preflight.py): the pass/fail checks and the parameter upload;
- `forwarder` (mocap.py): mocap frames into the tracker, the log and the robots;
- `supervisor` (supervisor.py): the thread that streams setpoints and samples the log;
- `commands` (commands.py): the procedure's actions over cflib.
The main thread observes (mocap, telemetry, links), asks the procedure what is due and has it
done, every procedure.PERIOD seconds. Ctrl-C, SIGTERM, a fault found by another thread or an exception
make the procedure land the team; a second Ctrl-C, or a failure during that landing, stops
every motor at once.
"""

from __future__ import annotations

import queue
import signal
import threading
import time
from pathlib import Path
from typing import Callable

from cabletrans_cli.config import TeamConfig
from cabletrans_cli.firmware.table import load_table
from cabletrans_cli.flight.checks import check_flight
from cabletrans_cli.flight.commands import LANDED, Commands
from cabletrans_cli.flight import radio
from cabletrans_cli.flight.links import Links
from cabletrans_cli.flight.mocap import Forwarder, Tracker, make_source
from cabletrans_cli.flight.preflight import Preflight
from cabletrans_cli.flight.record import Recorder
from cabletrans_cli.flight.robots import ConnectFailed, FlightResult, FlightRobot, PreflightFailed
from cabletrans_cli.flight.supervisor import Supervisor
from cabletrans_cli.flight.switches import Switches
from cabletrans_cli.flight.telemetry import Telemetry
from cabletrans_cli.log import LogWriter
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.procedure import PERIOD, Observation, Procedure

STOP_SETTLE = 0.3  # s after motors off before the links close


class Flight:
    def __init__(self, config: TeamConfig, log_path: Path, dry_run: bool = False,
                 say: Callable[[str], None] = print, cache_dir: Path | None = None):
        uris = check_flight(config, dry_run)
        self.config = config
        self.settings = config.flight
        self.log_path = Path(log_path)
        self.dry_run = dry_run
        self.robots = [FlightRobot(r.index, r.name, uri, r.packed_id, r.mocap_body) for r, uri in zip(config.robots, uris)]
        self.lock = threading.RLock()
        self.faults: queue.SimpleQueue = queue.SimpleQueue()  # reasons found by other threads
        self.recorder = Recorder(say)
        self.procedure: Procedure | None = None  # made once preflight knows each robot's controllers
        self.tracker = Tracker([r.body for r in self.robots], config.payload.mocap_body, config.has_rigid_payload)
        self.links = Links(self.robots, self.settings.timeouts, cache_dir, self.recorder, self.lock)
        self.telemetry: Telemetry | None = None
        self.switches = Switches(self.robots, self.lock, lambda: self.telemetry)
        self.commands = Commands(self.robots, self.lock, self.recorder, self.links.lose, self.switches)
        self.source = None
        self.supervisor: Supervisor | None = None
        self.forwarder: Forwarder | None = None
        self._interrupted = False  # a Ctrl-C (or SIGTERM) came
        self._failed: str | None = None  # an exception in the main thread

    def run(self) -> FlightResult:
        previous_term = None
        try:
            previous_term = signal.signal(signal.SIGTERM, _sigterm)
        except ValueError:  # not the main thread (tests)
            pass
        status, reason = Outcome.failed, ""
        try:
            with LogWriter(
                self.log_path,
                config=self.config,
                mode="flight",
                extra_metadata={"dry_run": str(self.dry_run).lower(), "uris": ",".join(r.uri for r in self.robots)},
                extra_topics={Forwarder.TOPIC: Forwarder.SCHEMA},
            ) as log:
                self.recorder.log = log
                try:
                    status, reason = self._run()
                finally:
                    self._shutdown()
                    summary = _summary_line(status, reason, self.robots)
                    self.recorder.event("exit", status=status.name, message=summary)
                    log.summary(self.recorder.t_ns(), self._summary(status, reason))
        finally:
            if previous_term is not None:
                signal.signal(signal.SIGTERM, previous_term)
        return FlightResult(status, summary, self.log_path, {r.name: r.outcome for r in self.robots})

    def _run(self) -> tuple[Outcome, str]:
        rec = self.recorder
        try:
            for warning in radio.warnings(self.config):
                rec.say(f"warning  {warning}")
                rec.event("radio_budget", warning=warning)
            rec.phase("connect")
            self.links.connect()
            self.switches.watch()
            rec.phase("preflight")
            self._preflight()
            if self.dry_run:
                for r in self.robots:
                    r.outcome = "not flown (dry run)"
                return Outcome.dry_run, ""
        except ConnectFailed as exc:
            return Outcome.connect_failed, str(exc)
        except PreflightFailed as exc:
            return Outcome.preflight_failed, str(exc)
        except KeyboardInterrupt:
            rec.event("abort", reason="Ctrl-C")
            rec.say("abort    Ctrl-C")
            return Outcome.interrupted, "Ctrl-C"
        self._fly()
        if self._interrupted:
            return Outcome.interrupted, "Ctrl-C"
        if self._failed is not None:
            return Outcome.failed, self._failed
        if self.procedure.fault is not None:
            return Outcome.aborted, self.procedure.fault
        down = [f"{r.name} {r.outcome}" for r in self.robots if r.outcome != LANDED]
        if down:
            return Outcome.aborted, "not every robot landed: " + "; ".join(down)
        return Outcome.completed, ""

    def _preflight(self) -> None:
        self.telemetry = Telemetry(self.recorder.log, [r.name for r in self.robots], self.config.controller.allocation,
                                   self.settings.log_rate)
        preflight = Preflight(self.robots, self.config, load_table(), self.telemetry, self.tracker, self.recorder)
        preflight.robots_ready()
        started = lambda: self.commands.motors_started  # noqa: E731
        self.forwarder = Forwarder(self.robots, self.config.payload.packed_id, self.config.payload.mocap_body,
                                   self.settings.mocap.rate, self.tracker, self.recorder, self.links.alive,
                                   self.faults, started)
        self.source = make_source(self.config)
        self.source.start(self.forwarder.on_frame)
        self.supervisor = Supervisor(self.robots, self.lock, self.settings, self.links, self.tracker, self.telemetry,
                                     self.recorder, self.faults, self._payload_reference, started,
                                     self.config.payload.rigid)
        self.supervisor.start()
        self.forwarder.enabled = True
        preflight.mocap(self.source)
        self.procedure = Procedure(self.config, [r.payload_controller for r in self.robots])

    def _payload_reference(self):
        return self.procedure.payload_reference if self.procedure is not None else None

    # -- the procedure over cflib --------------------------------------------------------------

    def _fly(self) -> None:
        procedure, commands = self.procedure, self.commands
        started = False
        due: list = []  # actions decided in a handler below, carried out inside the guard
        while not (started and procedure.done):
            try:
                if due:
                    actions, due = due, []
                elif not started:
                    started = True
                    actions = procedure.start(self._observe())
                else:
                    time.sleep(PERIOD)
                    self.switches.update(time.monotonic())
                    obs = self._observe()
                    actions = procedure.update(obs)
                    while not self.faults.empty():
                        actions += procedure.abort(obs, self.faults.get())
                commands.do(actions)
            except KeyboardInterrupt:
                if self._interrupted or procedure.fault is not None:
                    self.recorder.say("abort    second Ctrl-C: stopping every motor now")
                    commands.emergency_stop_all("second Ctrl-C during the landing")
                    self._interrupted = True
                    return
                self._interrupted = True
                due = procedure.abort(self._observe(), "Ctrl-C")
            except Exception as exc:  # noqa: BLE001 - a bug or a broken link: land, or stop the motors
                reason = f"{type(exc).__name__}: {exc}"
                if self._failed is not None or procedure.fault is not None:
                    commands.emergency_stop_all(f"landing failed ({reason})")
                    self._failed = self._failed or reason
                    return
                self._failed = reason
                due = procedure.abort(self._observe(), f"internal error ({reason})")
        time.sleep(STOP_SETTLE)

    def _observe(self) -> Observation:
        tracker, telemetry = self.tracker, self.telemetry
        frame = tracker.snapshot()
        with self.lock:
            controllers = tuple(r.controller for r in self.robots)
            lost = tuple(r.lost for r in self.robots)
        now = time.monotonic()
        return Observation(
            t=now - self.recorder.t0,
            robots=tuple(None if frame is None else frame.bodies[r.body] for r in self.robots),
            payload=None if frame is None else frame.bodies[tracker.payload_body],
            frame_age=tracker.age(now),
            missing=tuple(sorted(tracker.missing)) if tracker.last_any and (frame is None or tracker.last_any > frame.stamp) else (),
            estimates=tuple(t.position for t in telemetry.latest),
            batteries=tuple(t.vbat for t in telemetry.latest),
            controllers=controllers,
            lost=lost,
            supervisors=tuple(t.info for t in telemetry.latest),
            payload_attitude=None if frame is None else frame.attitudes.get(tracker.payload_body),
        )

    # -- shutdown ------------------------------------------------------------------------------

    def _shutdown(self) -> None:
        if self.forwarder is not None:
            self.forwarder.enabled = False
        if self.supervisor is not None:
            self.supervisor.stop()
        if self.source is not None:
            self.source.close()
        for r in self.robots:
            if r.connected and self.telemetry is not None and r.lost is None:
                self.telemetry.stop(r.index)
        self.links.close(self.commands.motors_started)
        for r in self.robots:
            if r.connected and r.lost is None and r.outcome == "flying":
                r.outcome = "link closed (zero-thrust setpoint sent)"
        for r in self.robots:
            self.recorder.say(f"robot    {r.name:<10} {r.outcome}")

    def _summary(self, status: Outcome, reason: str) -> dict:
        return {
            "status": status.name,
            "message": reason,
            "dry_run": self.dry_run,
            "phases": self.recorder.phases,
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
                "type": self.settings.mocap.type,
                "frames": self.source.frames if self.source else 0,
                "complete": self.tracker.complete,
                "incomplete": self.tracker.incomplete,
                "max_gap_in_flight_s": self.forwarder.max_gap if self.forwarder else 0.0,
                "payload_id": self.config.payload.packed_id,
            },
        }


def _summary_line(status: Outcome, reason: str, robots: list[FlightRobot]) -> str:
    """The outcome, and what became of the team as the robots' own records say."""
    if status in (Outcome.dry_run, Outcome.connect_failed, Outcome.preflight_failed):
        return status.value + (f" ({reason})" if reason else "")
    landed = all(r.outcome == LANDED for r in robots)
    if status is Outcome.completed and landed:
        return f"{status.value}: the team flew the reference and landed"
    team = "the team was landed" if landed else "; ".join(f"{r.name} {r.outcome}" for r in robots)
    return f"{status.value}: {team}" + (f" ({reason})" if reason and reason != "Ctrl-C" else "")


def _sigterm(signum, frame):
    raise KeyboardInterrupt  # lands the team like Ctrl-C
