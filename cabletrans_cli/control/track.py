"""The payload as a robot tracks it from the positions it receives: the twin of the firmware's
ct_track_update (firmware/src/controller.c), used with sensing by the Python controllers."""

from __future__ import annotations

from cabletrans_cli import vec3 as v
from cabletrans_cli.vec3 import Vec


class PayloadTrack:
    def __init__(self, alpha: float):
        self.alpha = alpha  # low-pass weight of the previous velocity
        self.count = 0  # positions received, up to 2
        self.position: Vec = v.ZERO  # m, the last received
        self.velocity: Vec = v.ZERO  # m/s

    def update(self, position: Vec, dt: float) -> None:
        """A new position, received dt s after the previous one: velocity = alpha * velocity +
        (1 - alpha) * the difference quotient; the first gives 0, the second the quotient."""
        if self.count > 0:
            if not dt > 0.0:
                return  # no time between them: nothing to difference
            quotient = v.scale(1.0 / dt, v.sub(position, self.position))
            self.velocity = (v.add(v.scale(self.alpha, self.velocity), v.scale(1.0 - self.alpha, quotient))
                             if self.count > 1 else quotient)
        self.position = position
        self.count = min(self.count + 1, 2)
