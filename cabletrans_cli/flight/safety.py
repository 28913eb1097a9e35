"""Landing the team: the switch back to the single-robot controller, the high-level land, and
what an abort does (land, or stop every motor when the landing itself fails)."""

from __future__ import annotations

import time

from cabletrans_cli.flight.common import Robot

SETTLE_BEFORE_LAND = 0.3  # s of hold setpoints for the single-robot controller before the land
STOP_SETTLE = 0.3  # s after motors off before the links close


class Safety:
    """Landing, aborts and emergency stops (a part of Flight)."""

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
