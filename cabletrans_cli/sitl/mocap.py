"""A virtual motion-capture stream of the simulated team, over UDP on 127.0.0.1.

Protocol (docs/sitl.md): every datagram is one JSON object. A client sends
  {"cmd": "subscribe"}                 start receiving frames (answer: {"ok": true, ...})
  {"cmd": "unsubscribe"}
  {"cmd": "pause", "seconds": 1.5}     stop the stream for everyone (no seconds: until resume)
  {"cmd": "resume"}
  {"cmd": "mute", "robot": "cf2", "seconds": 3}   (fault tests: that robot's endpoint goes silent;
  {"cmd": "unmute", "robot": "cf2"}                no seconds: until unmute; see SitlServer.mute)
  {"cmd": "emergency_stop", "robot": "cf2"}       (fault tests: as if an emergency stop reached it)
and receives frames at 100 Hz while subscribed and not paused:
  {"type": "frame", "seq": 17, "t": 0.17, "stamp": 1765690000.17,
   "robots": {"cf1": {"position": [x, y, z], "orientation": [x, y, z, w]}, ...},
   "payload": {"position": [x, y, z]}}          (payload: null without one; a rigid
                                                 payload's has "orientation" too)
t is the simulated time in s since the SITL started, stamp the wall clock (Unix time, s).
"""

from __future__ import annotations

import math
import socket
import time
from collections import deque

import orjson

RATE = 100.0  # Hz
MAX_CLIENTS = 8
MAX_DATAGRAM = 65507


class MocapStream:
    """The server side: owned by the SITL loop, never blocks."""

    def __init__(self, sock: socket.socket, robots: list[str], rate: float = RATE, mute=None, stop=None,
                 model=None):
        """model: a sensing.MocapModel (the spec's `sensing`: noise, rounding, lost frames,
        latency and radio delay); None: exact frames, sent at once."""
        self.sock = sock
        self.model = model
        self._coming: deque[tuple[float, bytes]] = deque()  # (when to send, frame), with a model
        self.mute = mute  # (robot name, seconds or None for ever, or 0 to unmute, t) -> error text or None
        self.stop = stop  # (robot name, t) -> error text or None
        self.robots = robots
        self.period = 1.0 / rate
        self.clients: list[tuple] = []
        self.paused_until = -math.inf
        self.next_due = 0.0
        self.seq = 0
        self.sent = 0
        self.bad = 0
        self.events: list[tuple[float, str, dict]] = []

    @property
    def rate(self) -> float:
        return 1.0 / self.period

    def paused(self, t: float) -> bool:
        return t < self.paused_until

    def handle(self, datagram: bytes, sender, t: float) -> None:
        try:
            message = orjson.loads(datagram)
            command = message["cmd"] if isinstance(message, dict) else None
        except (orjson.JSONDecodeError, KeyError, TypeError):
            command = None
        if command == "subscribe":
            if sender not in self.clients:
                if len(self.clients) >= MAX_CLIENTS:
                    self._answer(sender, {"ok": False, "cmd": command, "error": f"at most {MAX_CLIENTS} clients"})
                    return
                self.clients.append(sender)
                self.events.append((t, "mocap_subscribe", {"client": f"{sender[0]}:{sender[1]}"}))
            self._answer(sender, {"ok": True, "cmd": command, "rate_hz": self.rate, "robots": self.robots})
        elif command == "unsubscribe":
            if sender in self.clients:
                self.clients.remove(sender)
            self._answer(sender, {"ok": True, "cmd": command})
        elif command == "pause":
            seconds = message.get("seconds")
            if seconds is not None and not (isinstance(seconds, (int, float)) and seconds >= 0 and math.isfinite(seconds)):
                self._answer(sender, {"ok": False, "cmd": command, "error": "seconds must be a number >= 0"})
                return
            self.paused_until = math.inf if seconds is None else t + seconds
            self.events.append((t, "mocap_pause", {"seconds": seconds}))
            self._answer(sender, {"ok": True, "cmd": command})
        elif command == "resume":
            self.paused_until = -math.inf
            self.events.append((t, "mocap_resume", {}))
            self._answer(sender, {"ok": True, "cmd": command})
        elif command in ("mute", "unmute") and self.mute is not None:
            seconds = 0.0 if command == "unmute" else message.get("seconds")
            if seconds is not None and not (isinstance(seconds, (int, float)) and seconds >= 0 and math.isfinite(seconds)):
                self._answer(sender, {"ok": False, "cmd": command, "error": "seconds must be a number >= 0"})
                return
            error = self.mute(message.get("robot"), seconds, t)
            self._answer(sender, {"ok": error is None, "cmd": command, **({"error": error} if error else {})})
        elif command == "emergency_stop" and self.stop is not None:
            error = self.stop(message.get("robot"), t)
            self._answer(sender, {"ok": error is None, "cmd": command, **({"error": error} if error else {})})
        else:
            self.bad += 1
            self._answer(sender, {"ok": False, "error": "expected a JSON object with cmd subscribe, unsubscribe, pause, resume, mute, unmute or emergency_stop"})

    def _answer(self, sender, message: dict) -> None:
        try:
            self.sock.sendto(orjson.dumps(message), sender)
        except OSError:
            pass  # the client is gone; UDP cannot tell us more

    def tick(self, t: float, state) -> None:
        """Send a frame if one is due (state: dynamics.State), and the delayed ones whose time
        has come."""
        self._release(t)
        if t + 1e-9 < self.next_due:
            return
        self.next_due += self.period
        if self.next_due <= t:
            self.next_due = t + self.period
        self.seq += 1
        if not self.clients or self.paused(t):
            return
        positions = [r.position for r in state.robots] + ([state.payload.position] if state.payload is not None else [])
        payload_attitude = state.payload.attitude if state.payload is not None else None
        if self.model is not None:
            positions = self.model.capture(positions)
            if payload_attitude is not None:
                payload_attitude = self.model.capture_attitude(payload_attitude)
            if self.model.dropped():
                return
        payload = None
        if state.payload is not None:
            payload = {"position": positions[-1]}
            if payload_attitude is not None:
                payload["orientation"] = payload_attitude
        frame = {
            "type": "frame",
            "seq": self.seq,
            "t": t,
            "stamp": time.time(),
            "robots": {
                name: {"position": p, "orientation": r.attitude}
                for name, p, r in zip(self.robots, positions, state.robots)
            },
            "payload": payload,
        }
        self._coming.append((t + (self.model.delay if self.model is not None else 0.0), orjson.dumps(frame)))
        self._release(t)

    def _release(self, t: float) -> None:
        while self._coming and self._coming[0][0] <= t + 1e-9:
            self._send(self._coming.popleft()[1])

    def _send(self, data: bytes) -> None:
        for client in self.clients:
            try:
                self.sock.sendto(data, client)
                self.sent += 1
            except OSError:
                pass


class MocapClient:
    """A subscriber, for the flight command's `mocap: sitl` and for tests."""

    def __init__(self, port: int, host: str = "127.0.0.1", timeout: float = 1.0):
        self.address = (host, port)
        self.timeout = timeout
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(timeout)

    def request(self, cmd: str, **fields) -> dict:
        """Send a command and return its answer (frames that arrive first are skipped)."""
        self.sock.sendto(orjson.dumps({"cmd": cmd, **fields}), self.address)
        deadline = time.monotonic() + self.timeout
        while True:
            message = self._receive(max(1e-3, deadline - time.monotonic()))
            if message.get("type") != "frame":
                return message

    def subscribe(self) -> dict:
        return self.request("subscribe")

    def pause(self, seconds: float | None = None) -> dict:
        return self.request("pause", **({} if seconds is None else {"seconds": seconds}))

    def resume(self) -> dict:
        return self.request("resume")

    def mute(self, robot: str, seconds: float | None = None) -> dict:
        """Silence one robot's endpoint (a dropped link), for that long or until unmute."""
        return self.request("mute", robot=robot, **({} if seconds is None else {"seconds": seconds}))

    def unmute(self, robot: str) -> dict:
        return self.request("unmute", robot=robot)

    def emergency_stop(self, robot: str) -> dict:
        """As if an emergency stop reached that robot (from anyone): its motors stop, it locks."""
        return self.request("emergency_stop", robot=robot)

    def frame(self, timeout: float | None = None) -> dict:
        """The next frame; raises TimeoutError when none comes in time."""
        while True:
            message = self._receive(timeout)
            if message.get("type") == "frame":
                return message

    def _receive(self, timeout: float | None) -> dict:
        self.sock.settimeout(self.timeout if timeout is None else timeout)
        try:
            data, _ = self.sock.recvfrom(MAX_DATAGRAM)
        except socket.timeout:
            raise TimeoutError("no answer from the mocap stream") from None
        return orjson.loads(data)

    def close(self) -> None:
        try:
            self.sock.sendto(orjson.dumps({"cmd": "unsubscribe"}), self.address)
        except OSError:
            pass
        self.sock.close()

    def __enter__(self) -> "MocapClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
