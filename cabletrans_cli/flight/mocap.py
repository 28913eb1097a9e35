"""Motion capture for `cabletrans fly`: frame sources and the packed positions sent on.

A source runs one reader thread and hands every frame to a callback as a `Frame` (rigid-body
name -> position, m). Two kinds:
- `SitlMocap`: the SITL's JSON stream on 127.0.0.1 (docs/sitl.md), its bodies named as the
  spec's `flight.mocap.bodies` says;
- `MotioncaptureMocap`: a real system (Vicon, OptiTrack, Qualisys, VRPN, ...) through the
  `motioncapture` package, or its `mock` type (static bodies, for dry runs and tests).

Each robot gets, per forwarded frame, one or more CRTP packets on the localization port's
packed-position channel: items of (id, x, y, z in mm as int16), four per packet, for every
robot of the team (its own id included) and the payload. The firmware routes the item with
its own id to its estimator and the others to peer localization (crtp_localization_service).
A rigid payload's pose (its position and attitude) also goes to every robot on the app
channel (firmware.app_channel).
"""

from __future__ import annotations

import math
import socket
import struct
import threading
import time
from typing import Callable, NamedTuple

import orjson

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import TeamConfig
from cabletrans_cli.errors import InputError
from cabletrans_cli.firmware import app_channel

LOCALIZATION_PORT = 6
POSITION_PACKED_CHANNEL = 2
ITEM = struct.Struct("<Bhhh")  # id, x, y, z in mm
ITEMS_PER_PACKET = 4  # 4 x 7 = 28 of the 30 data bytes
MM_LIMIT = 32.767  # m, what an int16 of millimetres holds


class Frame(NamedTuple):
    stamp: float  # time.monotonic() when it arrived
    seq: int  # frame counter of this source
    bodies: dict  # rigid-body name -> (x, y, z), m; only finite positions
    attitudes: dict = {}  # rigid-body name -> (x, y, z, w), body to world, where the source has one


def pack_positions(items) -> list[bytes]:
    """(id, (x, y, z)) items -> data of packed-position packets, ITEMS_PER_PACKET each."""
    out = []
    items = list(items)
    for k in range(0, len(items), ITEMS_PER_PACKET):
        data = b""
        for ident, p in items[k : k + ITEMS_PER_PACKET]:
            if not all(math.isfinite(c) and abs(c) < MM_LIMIT for c in p):
                raise ValueError(f"position {p} of id {ident} does not fit a packed position (|x| < 32.767 m)")
            data += ITEM.pack(ident, *(round(c * 1000.0) for c in p))
        out.append(data)
    return out


def unpack_positions(data: bytes) -> list[tuple[int, tuple[float, float, float]]]:
    return [
        (ident, (x / 1000.0, y / 1000.0, z / 1000.0))
        for ident, x, y, z in (ITEM.unpack_from(data, k) for k in range(0, len(data), ITEM.size))
    ]


class _Source:
    """A reader thread calling on_frame(Frame) until close()."""

    def __init__(self):
        self._on_frame: Callable[[Frame], None] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: str | None = None  # why the reader stopped, if it did
        self.frames = 0

    def start(self, on_frame: Callable[[Frame], None]) -> None:
        self._on_frame = on_frame
        self._thread = threading.Thread(target=self._guarded, name="mocap", daemon=True)
        self._thread.start()

    def _guarded(self) -> None:
        try:
            self._run()
        except Exception as exc:  # noqa: BLE001 - reported through .error, seen as a mocap gap
            self.error = f"{type(exc).__name__}: {exc}"

    def _emit(self, bodies: dict, attitudes: dict | None = None) -> None:
        self.frames += 1
        self._on_frame(Frame(time.monotonic(), self.frames, bodies, attitudes or {}))

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)


class SitlMocap(_Source):
    """The SITL's stream: subscribe, then frames as JSON datagrams (renamed to the spec's bodies)."""

    def __init__(self, port: int, robot_bodies: dict, payload_body: str):
        super().__init__()
        self.address = ("127.0.0.1", port)
        self.robot_bodies = robot_bodies  # SITL robot name -> body name
        self.payload_body = payload_body
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)

    def _run(self) -> None:
        self.sock.sendto(orjson.dumps({"cmd": "subscribe"}), self.address)
        last_ask = time.monotonic()
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(65507)
            except socket.timeout:
                # the subscription answer may have been lost, or the SITL started late: ask again
                if time.monotonic() - last_ask > 1.0 and self.frames == 0:
                    self.sock.sendto(orjson.dumps({"cmd": "subscribe"}), self.address)
                    last_ask = time.monotonic()
                continue
            except OSError:
                if self._stop.is_set():
                    return
                time.sleep(0.05)  # ICMP "port unreachable" from a SITL that is not there (yet)
                continue
            try:
                message = orjson.loads(data)
            except orjson.JSONDecodeError:
                continue
            if not isinstance(message, dict) or message.get("type") != "frame":
                continue
            bodies, attitudes = {}, {}
            for name, body in (message.get("robots") or {}).items():
                _put(bodies, self.robot_bodies.get(name, name), body.get("position"))
            if message.get("payload"):
                _put(bodies, self.payload_body, message["payload"].get("position"))
                _put_attitude(attitudes, self.payload_body, message["payload"].get("orientation"))
            self._emit(bodies, attitudes)

    def close(self) -> None:
        try:
            self.sock.sendto(orjson.dumps({"cmd": "unsubscribe"}), self.address)
        except OSError:
            pass
        super().close()
        self.sock.close()


class MotioncaptureMocap(_Source):
    """A real system through the `motioncapture` package (libmotioncapture's Python bindings)."""

    def __init__(self, kind: str, host: str | None, options: dict):
        super().__init__()
        try:
            import motioncapture
        except ImportError:
            raise InputError(
                f"flight.mocap.type {kind} needs the motioncapture package (pip install motioncapture)."
            ) from None
        self._module = motioncapture
        self.kind = kind
        self.config = {**({"hostname": host} if host else {}), **options}
        self.connected = threading.Event()

    def _run(self) -> None:
        # connect() may block for a while (it talks to the server): done here, not in the caller
        try:
            mocap = self._module.connect(self.kind, self.config)
        except RuntimeError as exc:
            raise RuntimeError(f"motioncapture could not connect to {self.kind}: {exc}") from None
        self.connected.set()
        while not self._stop.is_set():
            mocap.waitForNextFrame()
            bodies, attitudes = {}, {}
            for name, body in mocap.rigidBodies.items():
                _put(bodies, name, body.position)
                q = getattr(body, "rotation", None)
                if q is not None:
                    _put_attitude(attitudes, name, [getattr(q, axis, math.nan) for axis in "xyzw"])
            self._emit(bodies, attitudes)


def _put(bodies: dict, name: str, position) -> None:
    if position is None:
        return
    try:
        p = (float(position[0]), float(position[1]), float(position[2]))
    except (TypeError, ValueError, IndexError):
        return
    if all(math.isfinite(c) for c in p):  # occluded bodies come as NaN on some systems
        bodies[name] = p


def _put_attitude(attitudes: dict, name: str, quaternion) -> None:
    try:
        q = tuple(float(quaternion[k]) for k in range(4))
    except (TypeError, ValueError, IndexError):
        return
    norm = math.sqrt(sum(c * c for c in q)) if all(math.isfinite(c) for c in q) else 0.0
    if norm > 0.5:  # a unit quaternion, give or take the source's rounding
        attitudes[name] = tuple(c / norm for c in q)


def make_source(config: TeamConfig) -> _Source:
    """The config's mocap source (not started)."""
    mocap = config.flight.mocap
    if mocap.type == "sitl":
        return SitlMocap(mocap.port, {r.name: r.mocap_body for r in config.robots}, config.payload.mocap_body)
    return MotioncaptureMocap(mocap.type, mocap.host, dict(mocap.options))


class Forwarder:
    """Every frame from the source: into the tracker and the log, and (thinned to mocap.rate)
    to every live link as packed positions of the whole team and the payload, from the mocap
    thread as it arrives."""

    TOPIC = "/mocap/frames"
    SCHEMA = {
        "title": "cabletrans.MocapFrame",
        "description": "One motion-capture frame as received (flight mode).",
        "type": "object",
        "properties": {
            "seq": {"type": "integer", "description": "Frame counter of the source."},
            "bodies": {"type": "object", "description": "Rigid-body name -> position [x, y, z], m."},
            "complete": {"type": "boolean", "description": "Every body the flight needs is in the frame."},
        },
    }

    def __init__(self, robots, payload_id: int, payload_body: str, rate: float, tracker: "Tracker",
                 recorder, alive, faults, motors_started):
        self.robots = robots
        self.items = [(r.ident, r.body) for r in robots] + [(payload_id, payload_body)]
        self.payload_body = payload_body
        self.period = 1.0 / rate
        self.tracker = tracker
        self.recorder = recorder
        self.alive = alive  # () -> the robots whose links are up
        self.faults = faults
        self.motors_started = motors_started
        self.enabled = False  # positions go out once the supervisor runs
        self.max_gap = 0.0  # s, the longest wait for a complete frame while motors ran
        self._next = -math.inf

    def on_frame(self, frame: Frame) -> None:
        now = frame.stamp
        age = self.tracker.age(now)
        if self.motors_started() and math.isfinite(age):
            self.max_gap = max(self.max_gap, age)
        complete = self.tracker.add(frame)
        self.recorder.log.message(self.TOPIC, self.recorder.t_ns(now),
                                  {"seq": frame.seq, "bodies": frame.bodies, "complete": complete})
        if complete and self.enabled and now >= self._next - 0.3 * self.period:
            self._next = max(self._next + self.period, now + 0.7 * self.period)
            try:
                self._forward(frame)
            except Exception as exc:  # noqa: BLE001 - e.g. a body beyond what a packed position holds
                self.faults.put(f"mocap positions could not be sent ({exc})")

    def _forward(self, frame: Frame) -> None:
        from cflib.crtp.crtpstack import CRTPPacket

        packets = pack_positions((ident, frame.bodies[body]) for ident, body in self.items)
        pose = None
        if self.tracker.rigid:
            pose = app_channel.payload_pose(frame.bodies[self.payload_body], frame.attitudes[self.payload_body])
        for r in self.alive():
            for data in packets:
                pk = CRTPPacket()
                pk.set_header(LOCALIZATION_PORT, POSITION_PACKED_CHANNEL)
                pk.data = data
                r.cf.send_packet(pk)
                r.sent["position_packets"] += 1
            if pose is not None:
                pk = CRTPPacket()
                pk.set_header(app_channel.PLATFORM_PORT, app_channel.APP_CHANNEL)
                pk.data = pose
                r.cf.send_packet(pk)
                r.sent["pose_packets"] += 1


class Tracker:
    """The latest complete frame (every body the flight needs) and the payload's velocity."""

    def __init__(self, robot_bodies: list[str], payload_body: str, rigid: bool = False):
        """rigid: the payload is a rigid body, and a frame is complete only with its attitude."""
        self.robot_bodies = robot_bodies
        self.payload_body = payload_body
        self.rigid = rigid
        self.needed = set(robot_bodies) | {payload_body}
        self._lock = threading.Lock()
        self.latest: Frame | None = None  # latest complete frame
        self.last_any: float | None = None  # stamp of the latest frame of any kind
        self.complete = 0
        self.incomplete = 0
        self.missing: set = set()  # bodies absent from the latest frame
        self._history: list[tuple[float, tuple]] = []  # (stamp, payload position), last few

    def add(self, frame: Frame) -> bool:
        """Record a frame; True when it is complete."""
        with self._lock:
            self.last_any = frame.stamp
            missing = self.needed - frame.bodies.keys()
            if self.rigid and self.payload_body not in frame.attitudes:
                missing = missing | {f"{self.payload_body} (its attitude)"}
            self.missing = missing
            if missing:
                self.incomplete += 1
                return False
            self.complete += 1
            self.latest = frame
            self._history.append((frame.stamp, frame.bodies[self.payload_body], frame.attitudes.get(self.payload_body)))
            del self._history[:-3]
            return True

    def snapshot(self) -> Frame | None:
        with self._lock:
            return self.latest

    def age(self, now: float | None = None) -> float:
        """s since the latest complete frame (inf before the first)."""
        latest = self.snapshot()
        return math.inf if latest is None else (time.monotonic() if now is None else now) - latest.stamp

    def robot(self, k: int):
        f = self.snapshot()
        return None if f is None else f.bodies[self.robot_bodies[k]]

    def payload(self):
        f = self.snapshot()
        return None if f is None else f.bodies[self.payload_body]

    def payload_velocity(self) -> tuple[float, float, float]:
        """By differencing over the last two frame intervals (NaN until there are three)."""
        with self._lock:
            if len(self._history) < 3:
                return (math.nan, math.nan, math.nan)
            (t0, p0, _), (t1, p1, _) = self._history[0], self._history[-1]
        dt = t1 - t0
        if dt <= 0.0:
            return (math.nan, math.nan, math.nan)
        return tuple((b - a) / dt for a, b in zip(p0, p1))

    def payload_body_rate(self) -> tuple[float, float, float]:
        """A rigid payload's body rate (rad/s, body frame), from the turn between its attitudes
        over the last two frame intervals (NaN until there are three)."""
        with self._lock:
            if len(self._history) < 3 or self._history[0][2] is None or self._history[-1][2] is None:
                return (math.nan, math.nan, math.nan)
            (t0, _, q0), (t1, _, q1) = self._history[0], self._history[-1]
        if t1 <= t0:
            return (math.nan, math.nan, math.nan)
        return tuple(c / (t1 - t0) for c in v.quat_turn(q0, q1))
