"""The team-size axis `robots.count`: n robots in a ring with automatic hyperplanes.

The robots are the base spec's first robot n times (its mass, motors, cable length and angle
from vertical), named cf1..cfn, evenly spaced in azimuth from +y (cf1 on +y and cf2 on -y
for two, the seed's layout). Each pair gets the QP's automatic hyperplanes
(`controller.qp.hyperplanes: auto`) instead of the first robot's own, and the safety angle at
which such a ring keeps its cables where they start (docs/spec.md, "Rings of robots"), unless
the sweep sets `controller.qp.safety_angle` itself.
"""

from __future__ import annotations

import math

from cabletrans_cli.sweep.paths import PathError

COUNT_PATH = "robots.count"
MAX_COUNT = 64


def ring_safety_angle(n: int, from_vertical: float) -> float:
    """deg: the automatic hyperplanes' safety angle at which n robots in a ring keep their
    cables from_vertical (deg) at hover, atan(tan(theta) sin(180 deg / n)) (docs/spec.md, "Rings
    of robots"): a smaller one lets the ring draw in, and from 8 robots on the team then falls."""
    return math.degrees(math.atan(math.tan(math.radians(from_vertical)) * math.sin(math.pi / n)))


def _from_vertical(cable: dict) -> float:
    """deg: the template cable's angle from vertical, given as angles or as a direction."""
    if isinstance(cable.get("angles"), dict) and "from_vertical" in cable["angles"]:
        return float(cable["angles"]["from_vertical"])
    direction = cable.get("direction", (0.0, 0.0, -1.0))
    norm = math.sqrt(sum(c * c for c in direction)) or 1.0
    return math.degrees(math.acos(max(-1.0, min(1.0, -direction[2] / norm))))


def set_count(data: dict, n) -> None:
    """Replace the spec data's robots by a ring of n, in place; PathError if it cannot."""
    if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= MAX_COUNT:
        raise PathError(f"{COUNT_PATH}: a team size is a whole number from 2 to {MAX_COUNT} (got {n!r})")
    robots = data.get("robots")
    if not isinstance(robots, list) or not robots or not isinstance(robots[0], dict):
        raise PathError(f"{COUNT_PATH}: the base spec needs a first robot to copy")
    template = robots[0]
    cable = template.get("cable")
    if not isinstance(cable, dict):
        raise PathError(f"{COUNT_PATH}: the base spec's first robot needs a cable (a ring carries a payload)")
    if template.get("position") is not None:
        raise PathError(f"{COUNT_PATH}: the ring starts in the air, placed by its cables; "
                        "the base spec's robots[0].position must be left out")
    theta = _from_vertical(cable)
    keep = {k: v for k, v in template.items() if k not in ("name", "uri", "position", "hyperplanes", "cable")}
    data["robots"] = [
        {
            "name": f"cf{i + 1}",
            **keep,
            "cable": {"length": cable["length"], "angles": {"from_vertical": theta, "azimuth": 90.0 + 360.0 * i / n}},
        }
        for i in range(n)
    ]
    controller = data.setdefault("controller", {}) or {}
    data["controller"] = controller
    qp = controller.get("qp") or {}
    controller["qp"] = qp
    qp["hyperplanes"] = "auto"
    qp["safety_angle"] = round(ring_safety_angle(n, theta), 6)
