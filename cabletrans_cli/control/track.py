"""The payload as a robot tracks it from the positions it receives: the twin of the firmware's
ct_track_update (firmware/src/controller.c), used with sensing by the Python controllers; for a
rigid payload also its attitude, and its body rate from the attitudes received, filtered alike."""

from __future__ import annotations

from cabletrans_cli import vec3 as v
from cabletrans_cli.vec3 import Quat, Vec


class PayloadTrack:
    def __init__(self, alpha: float):
        self.alpha = alpha  # low-pass weight of the previous velocity
        self.count = 0  # positions received, up to 2
        self.position: Vec = v.ZERO  # m, the last received
        self.velocity: Vec = v.ZERO  # m/s
        self.attitude: Quat | None = None  # a rigid payload's, the last received
        self.body_rate: Vec = v.ZERO  # rad/s, its body frame

    def update(self, position: Vec, dt: float, attitude: Quat | None = None) -> None:
        """A new position (and a rigid payload's attitude), received dt s after the previous
        one: velocity = alpha * velocity + (1 - alpha) * the difference quotient, and the body
        rate alike from the turn between the two attitudes; the first gives 0, the second the
        quotient."""
        if self.count > 0:
            if not dt > 0.0:
                return  # no time between them: nothing to difference
            quotient = v.scale(1.0 / dt, v.sub(position, self.position))
            self.velocity = self._filtered(self.velocity, quotient)
            if attitude is not None and self.attitude is not None:
                self.body_rate = self._filtered(self.body_rate, v.scale(1.0 / dt, v.quat_turn(self.attitude, attitude)))
        self.position = position
        self.attitude = attitude
        self.count = min(self.count + 1, 2)

    def _filtered(self, last: Vec, quotient: Vec) -> Vec:
        return v.add(v.scale(self.alpha, last), v.scale(1.0 - self.alpha, quotient)) if self.count > 1 else quotient

