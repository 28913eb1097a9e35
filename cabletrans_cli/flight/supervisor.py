"""The mocap thread's forwarding and the supervisor thread: setpoint streams, sampled topics,
and the watch over links, the mocap stream and the batteries."""

from __future__ import annotations

import math
import threading
import time

from cabletrans_cli.flight.mocap import (
    LOCALIZATION_PORT,
    POSITION_PACKED_CHANNEL,
    make_source,
    pack_positions,
)

SUPERVISOR_TICK = 0.004  # s between the supervisor's looks at the clock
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


class Supervisor:
    """Mocap forwarding and the supervisor thread (a part of Flight)."""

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


def _quat_of_yaw(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]
