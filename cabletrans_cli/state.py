"""The measured or simulated state of one robot and of the payload (SI units, world frame)."""

from __future__ import annotations

from typing import NamedTuple, Sequence

from cabletrans_cli.vec3 import Quat, Vec


class RobotState(NamedTuple):
    position: Vec  # m, world
    velocity: Vec  # m/s, world
    attitude: Quat  # body to world, (x, y, z, w)
    body_rate: Vec  # rad/s, body frame


class PayloadState(NamedTuple):
    position: Vec  # m
    velocity: Vec  # m/s
    attitude: Quat | None = None  # a rigid payload's, body to world (None: a point mass)
    body_rate: Vec | None = None  # rad/s, a rigid payload's angular velocity, body frame


# The flat layout the C code takes and gives (firmware/host/): 13 values per robot (position,
# velocity, attitude, body rate), then the payload's 6 (position, velocity; a rigid payload's
# 13: and its attitude and body rate).


def robot_values(robots: Sequence[RobotState]) -> list[float]:
    """The robots' states as flat values, 13 per robot."""
    return [c for r in robots for c in (*r.position, *r.velocity, *r.attitude, *r.body_rate)]


def robots_from_values(x: Sequence[float], n: int) -> tuple[RobotState, ...]:
    """n robots' states from flat values, 13 per robot from x[0]."""
    return tuple([
        RobotState((x[k], x[k + 1], x[k + 2]), (x[k + 3], x[k + 4], x[k + 5]),
                   (x[k + 6], x[k + 7], x[k + 8], x[k + 9]), (x[k + 10], x[k + 11], x[k + 12]))
        for k in range(0, 13 * n, 13)
    ])


def payload_values(payload: PayloadState) -> list[float]:
    """The payload's state as flat values: 6, a rigid payload's 13."""
    if payload.attitude is None:
        return [*payload.position, *payload.velocity]
    return [*payload.position, *payload.velocity, *payload.attitude, *payload.body_rate]


def payload_from_values(x: Sequence[float], k: int, rigid: bool = False) -> PayloadState:
    """The payload's state from flat values, 6 from x[k] (a rigid payload's 13)."""
    if rigid:
        return PayloadState((x[k], x[k + 1], x[k + 2]), (x[k + 3], x[k + 4], x[k + 5]),
                            (x[k + 6], x[k + 7], x[k + 8], x[k + 9]), (x[k + 10], x[k + 11], x[k + 12]))
    return PayloadState((x[k], x[k + 1], x[k + 2]), (x[k + 3], x[k + 4], x[k + 5]))
