"""What the flight sends the payload controller on the Crazyflie's app channel (CRTP port 13,
channel 2; crazyflie-firmware's app_channel.c hands it to the out-of-tree build's app task):
a rigid payload's pose from motion capture, and its reference attitude. docs/flight.md has the
layout; firmware/crazyflie/controller_oot.c reads the same bytes.

Why not the localization port's packed poses: crazyflie-firmware (2026.08,
crtp_localization_service.c) keeps only the position of another id's packed pose, and their
compressed quaternions resolve about 0.1 deg, too coarse to difference into a body rate.
"""

from __future__ import annotations

import math
import struct

from cabletrans_cli.vec3 import Quat, Vec

PLATFORM_PORT = 13
APP_CHANNEL = 2

PAYLOAD_POSE = 1  # position (m) and attitude (x, y, z, w), float32
ATTITUDE_REFERENCE = 2  # attitude (x, y, z, w) and steady body rate (rad/s), float32
_POSE = struct.Struct("<B3f4f")
_REFERENCE = struct.Struct("<B4f3f")


def payload_pose(position: Vec, attitude: Quat) -> bytes:
    """The packet data of a rigid payload's pose (the payload controller's measurement)."""
    _check((*position, *attitude), "payload pose")
    return _POSE.pack(PAYLOAD_POSE, *position, *attitude)


def attitude_reference(attitude: Quat, body_rate: Vec) -> bytes:
    """The packet data of a rigid payload's reference attitude, turning at body_rate."""
    _check((*attitude, *body_rate), "attitude reference")
    return _REFERENCE.pack(ATTITUDE_REFERENCE, *attitude, *body_rate)


def parse(data: bytes) -> tuple[int, tuple[float, ...]] | None:
    """(kind, values) of an app-channel packet's data, or None for one the glue ignores."""
    if len(data) == _POSE.size and data[0] == PAYLOAD_POSE:
        values = _POSE.unpack(data)[1:]
    elif len(data) == _REFERENCE.size and data[0] == ATTITUDE_REFERENCE:
        values = _REFERENCE.unpack(data)[1:]
    else:
        return None
    return (data[0], values) if all(math.isfinite(c) for c in values) else None


def _check(values, what: str) -> None:
    if not all(math.isfinite(c) for c in values):
        raise ValueError(f"a {what} must be finite (got {values})")
