"""What the services of one virtual Crazyflie share: its event list and packet counters, the
exception for a packet that does not parse, the check on values that arrive, angle helpers."""

from __future__ import annotations

import math
from dataclasses import dataclass

LINK_TIMEOUT = 1.0  # s without any packet: the link is down, log blocks are reset
SANE = 1e6  # m, m/s, deg: larger setpoint values overflow the float32 controller; malformed


class Malformed(Exception):
    """A packet that does not parse: counted and ignored, never fatal."""


def finite(values):
    """The values, if every one is finite and sane; else the packet is malformed."""
    if not all(math.isfinite(x) and abs(x) <= SANE for x in values):
        raise Malformed()
    return values


@dataclass
class Counters:
    rx: int = 0
    tx: int = 0
    bad: int = 0  # malformed or unknown packets
    foreign: int = 0  # packets from another sender while the client is connected
    unsupported: int = 0  # well-formed, but a service the SITL does not model
    dropped: int = 0  # streamed datagrams dropped on purpose
    muted: int = 0  # datagrams lost while the endpoint was muted (a fault test's broken link)
    extpos: int = 0  # external positions / poses of this robot
    team_positions: int = 0  # packed positions of the other team members (ctrlTeam.idK)
    payload_positions: int = 0  # packed positions of the payload (ctrlTeam.payloadId)
    app_packets: int = 0  # app-channel packets taken by the image's app task (a rigid payload's pose, reference)
    setpoints: int = 0


class Events:
    """What happened on one robot, as (time s, kind, detail) for the SITL's log."""

    def __init__(self, robot: str):
        self.robot = robot
        self.items: list[tuple[float, str, dict]] = []

    def add(self, t: float, kind: str, **detail) -> None:
        self.items.append((t, kind, {"robot": self.robot, **detail}))

    def drain(self) -> list[tuple[float, str, dict]]:
        items, self.items = self.items, []
        return items


def yaw_of(q) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def euler(q) -> tuple[float, float, float]:
    """Z-Y-X Euler angles (roll, pitch, yaw), rad, standard signs."""
    x, y, z, w = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch, yaw_of(q)
