"""The team as a Foxglove 3D scene: one `foxglove.SceneUpdate` (JSON flavour) per call.

Everything is in the frame "world" (m). What is drawn:
  * each robot: a translucent sphere whose diameter is the collision distance (two spheres
    touch exactly when the robots collide), an arrow along its body z axis whose length grows
    with the commanded thrust (full length = 4 * max_motor_force), its cable to the payload
    and its name;
  * the payload (grey sphere) and the reference (small green sphere); a rigid payload also its
    shape through its cables' attachment points (a bar, or a translucent plate), turning with
    it, and each cable then runs to its attachment point;
  * each robot's given hyperplanes, as translucent squares through the payload: the QP keeps
    the robot's cable force, and so its cable, on the side the normal points away from.
    Offsets are not drawn (they are in N, the plane is drawn in m); automatic hyperplanes
    change every tick and are not drawn.

The log layer writes these dicts as they are (`LogWriter.scene`); this module knows nothing
about the simulator, so the flight code can draw the same scene from measured states.
"""

from __future__ import annotations

import math
from typing import Sequence

SCENE_RATE = 30.0  # Hz: smooth playback, about 2 % of a 2-robot sim log's size
FRAME = "world"

# Matplotlib's tab10, so the scene and the report's plots colour robots alike.
PALETTE = (
    (0.122, 0.467, 0.706),
    (1.000, 0.498, 0.055),
    (0.173, 0.627, 0.173),
    (0.839, 0.153, 0.157),
    (0.580, 0.404, 0.741),
    (0.549, 0.337, 0.294),
    (0.890, 0.467, 0.761),
    (0.498, 0.498, 0.498),
    (0.737, 0.741, 0.133),
    (0.090, 0.745, 0.812),
)

PAYLOAD_DIAMETER = 0.05  # m, drawn size only
REFERENCE_DIAMETER = 0.03  # m
CONTACT_DIAMETER = 0.04  # m, a contact's mark on the ground
CABLE_THICKNESS = 0.004  # m
ARROW_LENGTH = 0.25  # m at full thrust
LABEL_SIZE = 14.0  # px
LINE_STRIP, LINE_LOOP = 0, 1

_S = math.sqrt(0.5)
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY}
_ZERO_DURATION = {"sec": 0, "nsec": 0}  # lifetime zero: shown until replaced by the same id
_NONE: list = []  # shared empty primitive list; only ever serialised, never mutated


def color(rgb: Sequence[float], alpha: float = 1.0) -> dict:
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": alpha}


def robot_color(index: int) -> tuple[float, float, float]:
    return PALETTE[index % len(PALETTE)]


# Drawn coordinates are rounded to 10 um: full doubles would make the scene most of the log.
def _xyz(p: Sequence[float]) -> dict:
    return {"x": round(p[0], 5), "y": round(p[1], 5), "z": round(p[2], 5)}


def _pose(p: Sequence[float], q: dict = _IDENTITY) -> dict:
    return {"position": {"x": round(p[0], 5), "y": round(p[1], 5), "z": round(p[2], 5)}, "orientation": q}


def _sphere(p: Sequence[float], diameter: float, rgba: dict) -> dict:
    return {"pose": _pose(p), "size": {"x": diameter, "y": diameter, "z": diameter}, "color": rgba}


def _line(points: list[dict], thickness: float, rgba: dict, kind: int = LINE_STRIP) -> dict:
    return {
        "type": kind,
        "pose": _ORIGIN_POSE,
        "thickness": thickness,
        "scale_invariant": False,
        "points": points,
        "color": rgba,
        "colors": _NONE,
        "indices": _NONE,
    }


def _entity(stamp: dict, entity_id: str, **primitives: list) -> dict:
    return {
        "timestamp": stamp,
        "frame_id": FRAME,
        "id": entity_id,
        "lifetime": _ZERO_DURATION,
        "frame_locked": False,
        "metadata": _NONE,
        "arrows": primitives.get("arrows", _NONE),
        "cubes": _NONE,
        "spheres": primitives.get("spheres", _NONE),
        "cylinders": _NONE,
        "lines": primitives.get("lines", _NONE),
        "triangles": primitives.get("triangles", _NONE),
        "texts": primitives.get("texts", _NONE),
        "models": _NONE,
    }


def thrust_axis_quaternion(q: Sequence[float]) -> dict:
    """Orientation that points a Foxglove arrow (drawn along its x axis) along body z.

    q is the body attitude [x, y, z, w]; the result is q * R_y(-90 deg).
    """
    x, y, z, w = q
    return {
        "x": round(_S * (x + z), 6),
        "y": round(_S * (y - w), 6),
        "z": round(_S * (z - x), 6),
        "w": round(_S * (w + y), 6),
    }


def plane_square(center: Sequence[float], normal: Sequence[float], size: float) -> list[tuple]:
    """Corners of a size x size square in the plane through `center` with `normal`.

    The square hangs upward from `center` (robots fly above the payload): one edge passes
    through `center`, the opposite edge is `size` further along the plane's steepest uphill
    direction.
    """
    n = _unit(normal)
    up = (-n[2] * n[0], -n[2] * n[1], 1.0 - n[2] * n[2])  # e_z minus its normal part
    if math.sqrt(up[0] ** 2 + up[1] ** 2 + up[2] ** 2) < 1e-6:
        up = (1.0 - n[0] * n[0], -n[0] * n[1], -n[0] * n[2])  # horizontal plane: use e_x
    up = _unit(up)
    side = (n[1] * up[2] - n[2] * up[1], n[2] * up[0] - n[0] * up[2], n[0] * up[1] - n[1] * up[0])
    h = 0.5 * size
    return [
        tuple(c + a * h * s + b * size * u for c, s, u in zip(center, side, up))
        for a, b in ((-1, 0), (1, 0), (1, 1), (-1, 1))
    ]


def _rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """v turned by the unit quaternion q = [x, y, z, w]."""
    x, y, z, w = q
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx, cy, cz = y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0]
    dx, dy, dz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return (v[0] + 2 * (w * cx + dx), v[1] + 2 * (w * cy + dy), v[2] + 2 * (w * cz + dz))


def _unit(v: Sequence[float]) -> tuple[float, float, float]:
    norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / norm, v[1] / norm, v[2] / norm)


class SceneBuilder:
    """Builds the scene of one team; set up once per run, `update` called at SCENE_RATE."""

    def __init__(
        self,
        robots: Sequence[str],
        *,
        collision_distance: float,
        max_thrust: Sequence[float],
        cable_lengths: Sequence[float] | None = None,
        hyperplanes: Sequence[Sequence[Sequence[float]]] | None = None,
        ground: float | None = None,
        attachments: Sequence[Sequence[float]] | None = None,
    ):
        """hyperplanes[i]: normals of robot i's hyperplanes (drawn only with a payload);
        ground: the ground plane's height (m), where contacts are marked; attachments: a rigid
        payload's, robot by robot (m, its body frame)."""
        self.robots = list(robots)
        self.collision_distance = collision_distance
        self.max_thrust = list(max_thrust)
        self.cable_lengths = list(cable_lengths) if cable_lengths is not None else [1.0] * len(robots)
        n = len(self.robots)
        self._body = [color(robot_color(i), 0.45) for i in range(n)]
        self._solid = [color(robot_color(i)) for i in range(n)]
        self._plane_fill = [color(robot_color(i), 0.18) for i in range(n)]
        self._plane_edge = [color(robot_color(i), 0.7) for i in range(n)]
        self.ground = ground
        self._cable = color((0.15, 0.15, 0.15), 0.9)
        self._slack = color((0.6, 0.6, 0.6), 0.45)
        self._contact = color((0.9, 0.15, 0.1), 0.9)
        self._payload = color((0.35, 0.35, 0.35))
        self._reference = color((0.1, 0.75, 0.2), 0.6)
        self._white = color((1.0, 1.0, 1.0))
        self._ids = [f"robot/{name}" for name in self.robots]
        self.attachments = [tuple(a) for a in attachments] if attachments is not None else None
        self._shape = self._rigid_shape() if self.attachments is not None else None
        # the squares move with the payload only: drawn at its pose, their corners are fixed
        self._triangles, self._edges = [], []
        for i, normals in enumerate(hyperplanes or ()):
            for normal in normals:
                a, b, c, e = (_xyz(k) for k in plane_square((0.0, 0.0, 0.0), normal, self.cable_lengths[i]))
                self._triangles.append(
                    {"points": [a, b, c, a, c, e], "color": self._plane_fill[i], "colors": _NONE, "indices": _NONE}
                )
                self._edges.append(_line([a, b, c, e], 0.003, self._plane_edge[i], LINE_LOOP))

    @classmethod
    def from_config(cls, config) -> "SceneBuilder":
        """From a resolved TeamConfig: given hyperplanes are drawn, automatic ones are not."""
        given = not config.controller.qp.auto_hyperplanes
        return cls(
            config.robot_names,
            collision_distance=config.collision_distance,
            max_thrust=[r.model.max_thrust for r in config.robots],
            cable_lengths=[r.cable.length if r.cable is not None else 1.0 for r in config.robots],
            hyperplanes=[[h.normal for h in r.hyperplanes] if given else [] for r in config.robots],
            ground=config.ground_height,
            attachments=[r.attachment for r in config.robots] if config.has_rigid_payload else None,
        )

    def update(
        self,
        t_ns: int,
        payload: Sequence[float] | None,
        robots: Sequence[Sequence[float]],
        attitudes: Sequence[Sequence[float]],
        thrusts: Sequence[float],
        reference: Sequence[float] | None,
        taut: Sequence[bool] | None = None,
        grounded: Sequence[str] = (),
        payload_attitude: Sequence[float] | None = None,
    ) -> dict:
        """The SceneUpdate at time t_ns (ns): positions in m, attitudes [x, y, z, w], thrusts in
        N; taut[i]: robot i's cable pulls (a slack one is drawn thin and pale); grounded: the
        bodies (robot names, "payload") touching the ground, marked where they touch it;
        payload_attitude: a rigid payload's [x, y, z, w]."""
        stamp = {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
        entities = []
        d = self.collision_distance
        size = {"x": d, "y": d, "z": d}
        # shared position dicts: each point is rounded once however many primitives use it
        at_payload = _xyz(payload) if payload is not None else None
        rigid = self._shape is not None and payload is not None and payload_attitude is not None
        points = [_xyz([c + d for c, d in zip(payload, _rotate(payload_attitude, a))]) for a in self.attachments] \
            if rigid else [at_payload] * len(self.robots)
        for i, (name, p, q, thrust) in enumerate(zip(self.robots, robots, attitudes, thrusts)):
            at = _xyz(p)
            share = min(max(thrust / self.max_thrust[i], 0.0), 1.0)
            arrow = {
                "pose": {"position": at, "orientation": thrust_axis_quaternion(q)},
                "shaft_length": round(ARROW_LENGTH * share, 4),
                "shaft_diameter": 0.008,
                "head_length": 0.025,
                "head_diameter": 0.02,
                "color": self._solid[i],
            }
            label = {
                "pose": {"position": {**at, "z": round(p[2] + 0.6 * d + 0.03, 5)}, "orientation": _IDENTITY},
                "billboard": True,
                "font_size": LABEL_SIZE,
                "scale_invariant": True,
                "color": self._white,
                "text": name,
            }
            sphere = {"pose": {"position": at, "orientation": _IDENTITY}, "size": size, "color": self._body[i]}
            lines = _NONE
            if at_payload is not None:
                if taut is None or taut[i]:
                    lines = [_line([at, points[i]], CABLE_THICKNESS, self._cable)]
                else:
                    lines = [_line([at, points[i]], 0.5 * CABLE_THICKNESS, self._slack)]
            entities.append(
                _entity(stamp, self._ids[i], spheres=[sphere], arrows=[arrow], lines=lines, texts=[label])
            )
        if rigid:
            pose = {"position": at_payload, "orientation": dict(zip("xyzw", payload_attitude))}
            lines, triangles = self._shape
            entities.append(_entity(stamp, "payload", spheres=[_sphere(payload, 0.5 * PAYLOAD_DIAMETER, self._payload)],
                                    lines=[{**line, "pose": pose} for line in lines],
                                    triangles=[{**t, "pose": pose} for t in triangles]))
        elif payload is not None:
            entities.append(_entity(stamp, "payload", spheres=[_sphere(payload, PAYLOAD_DIAMETER, self._payload)]))
            if self._triangles:
                entities.append(self._hyperplanes(stamp, payload))
        if reference is not None:
            entities.append(
                _entity(stamp, "reference", spheres=[_sphere(reference, REFERENCE_DIAMETER, self._reference)])
            )
        if self.ground is not None:
            where = {name: p for name, p in zip(self.robots, robots)}
            if payload is not None:
                where["payload"] = payload
            marks = [_sphere((where[b][0], where[b][1], self.ground), CONTACT_DIAMETER, self._contact)
                     for b in grounded if b in where]
            entities.append(_entity(stamp, "ground_contacts", spheres=marks))
        return {"deletions": _NONE, "entities": entities}

    def _rigid_shape(self) -> tuple[list[dict], list[dict]]:
        """A rigid payload's outline through its attachment points, in its body frame (drawn at
        its pose): a bar between two, a closed outline and a translucent fan over three or more."""
        corners = [_xyz(a) for a in self.attachments]
        if len(corners) < 2:
            return [], []
        if len(corners) == 2:
            return [_line(corners, 2.5 * CABLE_THICKNESS, self._payload)], []
        fan = [p for k in range(1, len(corners) - 1) for p in (corners[0], corners[k], corners[k + 1])]
        triangles = [{"points": fan, "color": color((0.35, 0.35, 0.35), 0.45), "colors": _NONE, "indices": _NONE}]
        return [_line(corners, CABLE_THICKNESS, self._payload, LINE_LOOP)], triangles

    def _hyperplanes(self, stamp: dict, payload: Sequence[float]) -> dict:
        pose = _pose(payload)
        return _entity(stamp, "hyperplanes", triangles=[{"pose": pose, **t} for t in self._triangles],
                       lines=[{**edge, "pose": pose} for edge in self._edges])
