"""The supervisor thread: from preflight to shutdown it streams a setpoint to every robot the
flight streams, writes the log's sampled topics, and watches the links while motors run. It
never waits on the main thread, so no flying robot is ever without a command stream."""

from __future__ import annotations

import math
import queue
import threading
import time
from typing import Callable

from cabletrans_cli.config import FlightSettings, RigidBody
from cabletrans_cli.control.trajectory import payload_attitude_at
from cabletrans_cli.firmware import app_channel
from cabletrans_cli.flight.links import Links
from cabletrans_cli.flight.mocap import Tracker
from cabletrans_cli.flight.record import Recorder
from cabletrans_cli.flight.robots import FlightRobot
from cabletrans_cli.flight.telemetry import Telemetry

TICK = 0.004  # s between the supervisor's looks at the clock


class Supervisor:
    def __init__(self, robots: list[FlightRobot], lock: threading.RLock, settings: FlightSettings, links: Links,
                 tracker: Tracker, telemetry: Telemetry, recorder: Recorder, faults: queue.SimpleQueue,
                 payload_reference: Callable[[], object], motors_started: Callable[[], bool],
                 body: RigidBody | None = None):
        """body: a rigid payload's, whose reference attitude goes with every setpoint (on the app
        channel: firmware.app_channel)."""
        self.robots = robots
        self.lock = lock
        self.settings = settings
        self.links = links
        self.tracker = tracker
        self.telemetry = telemetry
        self.recorder = recorder
        self.faults = faults
        self.payload_reference = payload_reference  # the procedure's, while the payload controller flies
        self.motors_started = motors_started
        self.body = body
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="flight-supervisor", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    @property
    def running(self) -> bool:
        return self._thread is not None and not self._stop.is_set()

    def _run(self) -> None:
        setpoint_period = 1.0 / self.settings.setpoint_rate
        log_period = 1.0 / self.settings.log_rate
        next_setpoint = next_sample = time.monotonic()
        errors = 0
        while not self._stop.is_set():
            now = time.monotonic()
            try:
                if now >= next_setpoint:
                    next_setpoint = max(next_setpoint + setpoint_period, now - setpoint_period)
                    self._stream(now)
                if now >= next_sample:
                    next_sample = max(next_sample + log_period, now - log_period)
                    self._sample(now)
                if self.motors_started():
                    self.links.watch(now)
            except Exception as exc:  # noqa: BLE001 - the stream must go on; the fault lands the team
                errors += 1
                if errors == 1:
                    self.faults.put(f"internal error in the supervisor ({type(exc).__name__}: {exc})")
            time.sleep(TICK)

    def _stream(self, now: float) -> None:
        with self.lock:
            streamed = [(r, r.target) for r in self.robots if r.mode == "stream" and r.target is not None]
        t = now - self.recorder.t0
        for r, target in streamed:
            ref = target(t)
            r.cf.commander.send_full_state_setpoint(
                list(ref.position), list(ref.velocity), list(ref.acceleration), _quat_of_yaw(ref.yaw), 0.0, 0.0, 0.0)
            r.sent["setpoints"] += 1
            if self.body is not None:
                attitude = payload_attitude_at(ref, self.body.held_attitude, self.body.held_rate, t)
                r.cf.appchannel.send_packet(app_channel.attitude_reference(*attitude))
                r.sent["reference_packets"] += 1

    def _sample(self, now: float) -> None:
        """The log contract's sampled topics, all at one time stamp (see telemetry.py)."""
        log = self.recorder.log
        t_ns = self.recorder.t_ns(now)
        frame = self.tracker.snapshot()
        if frame is not None and now - frame.stamp < self.settings.mocap.max_gap:
            attitude = frame.attitudes.get(self.tracker.payload_body) if self.body is not None else None
            log.payload_state(t_ns, frame.bodies[self.tracker.payload_body], self.tracker.payload_velocity(),
                              attitude, self.tracker.payload_body_rate() if attitude is not None else None)
        reference = self.payload_reference()
        if reference is not None:
            ref = reference(now - self.recorder.t0)
            log.payload_reference(t_ns, ref.position, ref.velocity, ref.acceleration)
        on_payload = {r.index for r in self.robots if r.controller is not None and r.controller == r.payload_controller}
        self.telemetry.sample(t_ns, now, on_payload)


def _quat_of_yaw(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]
