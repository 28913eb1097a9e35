"""What the services of one virtual Crazyflie share: the malformed-packet exception, value checks
and angle helpers."""

from __future__ import annotations

import math

LINK_TIMEOUT = 1.0  # s without any packet: the link is down, log blocks are reset

_ZERO = (0.0, 0.0, 0.0)


class _Bad(Exception):
    """A packet that does not parse: counted and ignored, never fatal."""


SANE = 1e6  # m, m/s, deg: larger setpoint values overflow the float32 controller; malformed


def _finite(values):
    if not all(math.isfinite(x) and abs(x) <= SANE for x in values):
        raise _Bad()
    return values


def _yaw_of(q) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _euler(q) -> tuple[float, float, float]:
    """Z-Y-X Euler angles (roll, pitch, yaw), rad, standard signs."""
    x, y, z, w = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch, _yaw_of(q)
