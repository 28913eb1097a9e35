"""Connecting the team over cflib: opening the links, and noticing when one goes away."""

from __future__ import annotations

import threading
import time

from cabletrans_cli.flight.common import ConnectFailed, Robot


class Links:
    """Connection and link loss (a part of Flight)."""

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
