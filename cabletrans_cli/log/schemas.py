"""The topic contract: topic names, run metadata keys and one JSON Schema per topic family."""

from __future__ import annotations

METADATA_NAME = "cabletrans"
MODES = ("sim", "sitl", "flight")
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"

PAYLOAD_STATE = "/payload/state"
PAYLOAD_REFERENCE = "/payload/reference"
EVENTS = "/events"
SUMMARY = "/summary"
SCENE = "/scene"


def robot_topic(robot: str, leaf: str) -> str:
    """`/robots/<robot>/<leaf>`, leaf one of state, command, allocation."""
    return f"/robots/{robot}/{leaf}"


JSON_SCHEMA_DRAFT = "https://json-schema.org/draft/2020-12/schema"
# null stands for a non-finite value: orjson writes NaN and inf as null.
_NUMBER = {"type": ["number", "null"]}


def _vector(n: int, description: str) -> dict:
    return {
        "type": "array",
        "items": _NUMBER,
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


def _number(description: str) -> dict:
    return {**_NUMBER, "description": description}


def _object(title: str, description: str, properties: dict, required: bool | list[str] = True) -> dict:
    """required: every property (True), none (False), or the ones named."""
    schema = {
        "$schema": JSON_SCHEMA_DRAFT,
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
    }
    if required:
        schema["required"] = list(properties) if required is True else list(required)
    return schema


SCHEMAS: dict[str, dict] = {
    "cabletrans.PayloadState": _object(
        "cabletrans.PayloadState",
        "Measured (sim: true) payload state, world frame; a rigid payload's attitude and body rates too.",
        {
            "position": _vector(3, "Payload position [x, y, z], m."),
            "velocity": _vector(3, "Payload velocity [x, y, z], m/s."),
            "orientation": _vector(4, "A rigid payload's attitude quaternion [x, y, z, w], body to world."),
            "angular_velocity": _vector(3, "A rigid payload's body rates [p, q, r] in its body frame, rad/s."),
        },
        required=["position", "velocity"],
    ),
    "cabletrans.PayloadReference": _object(
        "cabletrans.PayloadReference",
        "Reference the team tracks (payload, or the single robot without payload), world frame.",
        {
            "position": _vector(3, "Reference position [x, y, z], m."),
            "velocity": _vector(3, "Reference velocity [x, y, z], m/s."),
            "acceleration": _vector(3, "Reference acceleration [x, y, z], m/s^2."),
        },
    ),
    "cabletrans.RobotState": _object(
        "cabletrans.RobotState",
        "State of one robot, world frame.",
        {
            "position": _vector(3, "Robot position [x, y, z], m."),
            "velocity": _vector(3, "Robot velocity [x, y, z], m/s."),
            "orientation": _vector(4, "Attitude quaternion [x, y, z, w], unitless, body to world."),
            "angular_velocity": _vector(3, "Body rates [p, q, r] in the body frame, rad/s."),
        },
    ),
    "cabletrans.RobotView": _object(
        "cabletrans.RobotView",
        "What one robot's controller knows (sensing): its own estimate, the payload as its tracker has it, world frame.",
        {
            "position": _vector(3, "Its estimated position [x, y, z], m."),
            "velocity": _vector(3, "Its estimated velocity [x, y, z], m/s."),
            "orientation": _vector(4, "Its estimated attitude quaternion [x, y, z, w], body to world."),
            "angular_velocity": _vector(3, "Its estimated body rates [p, q, r], rad/s."),
            "payload_position": _vector(3, "The payload's position in the newest frame received, m (with a payload)."),
            "payload_velocity": _vector(3, "The payload's velocity from the positions received, m/s (with a payload)."),
            "frame_time": _number("When the newest frame it has received was captured, s."),
        },
        required=False,
    ),
    "cabletrans.RobotCommand": _object(
        "cabletrans.RobotCommand",
        "Controller output of one robot.",
        {
            "thrust": _number("Collective thrust along body z, N."),
            "torque": _vector(3, "Body torque [x, y, z], N m."),
            "motor_forces": _vector(4, "Thrust of motors 1-4, N."),
            "mu_desired": _vector(3, "Desired cable force on the payload from this robot, world frame, N."),
            "q_desired": _vector(4, "Desired attitude quaternion [x, y, z, w], unitless."),
        },
    ),
    "cabletrans.RobotActuation": _object(
        "cabletrans.RobotActuation",
        "What one robot's motors produced (the physics: after their limits and lag), body frame.",
        {
            "thrust": _number("Collective thrust along body z, N."),
            "torque": _vector(3, "Body torque [x, y, z], N m."),
            "motor_forces": _vector(4, "Thrust of motors 1-4, N."),
        },
    ),
    "cabletrans.Cable": _object(
        "cabletrans.Cable",
        "One robot's cable as the physics has it.",
        {
            "tension": _number("Tension, N (taut model: negative when the rod would push)."),
            "taut": {"type": "boolean", "description": "Taut (pulling); false: slack."},
        },
    ),
    "cabletrans.Allocation": _object(
        "cabletrans.Allocation",
        "Cable-force allocation as solved by one robot's controller.",
        {
            "method": {"type": "string", "description": "Allocation method: min_norm or qp."},
            "status": {"type": "string", "description": "Solver status, e.g. solved."},
            "iterations": {"type": "integer", "description": "Solver iterations, count."},
            "solve_time_us": _number("Solve time, microseconds."),
            "mu": {
                "type": "array",
                "items": _vector(3, "Desired cable force [x, y, z] of one robot, world frame, N."),
                "description": "Desired cable forces of all robots in spec order, N (n x 3).",
            },
        },
    ),
    "cabletrans.Event": _object(
        "cabletrans.Event",
        "Something that happened once: collision, qp_failure, constraint_violation, exit, ...",
        {
            "kind": {"type": "string", "description": "Event kind, e.g. collision, exit."},
            "time": _number("Time since the start of the run, s."),
            "detail": {"type": "object", "description": "Free-form details, SI units."},
        },
    ),
    "cabletrans.Summary": {
        "$schema": JSON_SCHEMA_DRAFT,
        "title": "cabletrans.Summary",
        "description": "Run metrics, written once at the end; free-form, SI units.",
        "type": "object",
    },
}


# Foxglove's SceneUpdate (JSON flavour), so the 3D panel draws `/scene`: the panel recognises
# the schema by its name, and every field is required as in Foxglove's published schema.
# tests/test_scene.py checks these fields against the schema that foxglove-sdk ships.
def _fg(title: str, description: str, properties: dict) -> dict:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


def _fg_number(description: str) -> dict:
    return {"type": "number", "description": description}


def _fg_array(items: dict, description: str) -> dict:
    return {"type": "array", "items": items, "description": description}


def _fg_xyz(title: str, description: str, what: str = "component") -> dict:
    return _fg(title, description, {k: _fg_number(f"{k} {what}") for k in "xyz"})


def _fg_time(title: str, description: str, sec_min: int | None) -> dict:
    sec = {"type": "integer", "description": "Whole seconds"}
    if sec_min is not None:
        sec["minimum"] = sec_min
    nsec = {"type": "integer", "minimum": 0, "maximum": 999_999_999, "description": "Nanoseconds"}
    return {"type": "object", "title": title, "properties": {"sec": sec, "nsec": nsec}, "description": description}


_FG_COLOR = _fg("foxglove.Color", "RGBA colour, each channel in [0, 1]", {
    c: _fg_number(f"{name} value between 0 and 1")
    for c, name in zip("rgba", ("Red", "Green", "Blue", "Alpha"))
})
_FG_POSE = _fg("foxglove.Pose", "Position and orientation in the entity's frame", {
    "position": _fg_xyz("foxglove.Vector3", "Position, m"),
    "orientation": _fg("foxglove.Quaternion", "Orientation quaternion", {
        k: _fg_number(f"{k} value") for k in "xyzw"
    }),
})
_FG_SIZE = _fg_xyz("foxglove.Vector3", "Size along each axis, m")
_FG_POINT = _fg_xyz("foxglove.Point3", "A point, m", "coordinate position")
_FG_BOOL = {"type": "boolean"}
_FG_STRING = {"type": "string"}
_FG_INDICES = _fg_array({"type": "integer", "minimum": 0}, "Indices into points (optional)")
_FG_POSE_SIZE_COLOR = {"pose": _FG_POSE, "size": _FG_SIZE, "color": _FG_COLOR}

_FG_ENTITY = _fg(
    "foxglove.SceneEntity",
    "A visual element: primitives that share one frame of reference",
    {
        "timestamp": _fg_time("time", "Timestamp of the entity", 0),
        "frame_id": {**_FG_STRING, "description": "Frame of reference"},
        "id": {**_FG_STRING, "description": "Identifier, unique within the topic"},
        "lifetime": _fg_time("duration", "Time to display, zero for ever", None),
        "frame_locked": {**_FG_BOOL, "description": "Move with the frame after display"},
        "metadata": _fg_array(
            _fg("foxglove.KeyValuePair", "A key with its value", {"key": _FG_STRING, "value": _FG_STRING}),
            "Free-form metadata",
        ),
        "arrows": _fg_array(_fg("foxglove.ArrowPrimitive", "An arrow along the pose's x axis", {
            "pose": _FG_POSE,
            "shaft_length": _fg_number("Shaft length, m"),
            "shaft_diameter": _fg_number("Shaft diameter, m"),
            "head_length": _fg_number("Head length, m"),
            "head_diameter": _fg_number("Head diameter, m"),
            "color": _FG_COLOR,
        }), "Arrow primitives"),
        "cubes": _fg_array(_fg("foxglove.CubePrimitive", "A cuboid", _FG_POSE_SIZE_COLOR), "Cube primitives"),
        "spheres": _fg_array(
            _fg("foxglove.SpherePrimitive", "A sphere or ellipsoid", _FG_POSE_SIZE_COLOR), "Sphere primitives"
        ),
        "cylinders": _fg_array(_fg("foxglove.CylinderPrimitive", "A cylinder, cone or truncated cone", {
            "pose": _FG_POSE,
            "size": _FG_SIZE,
            "bottom_scale": _fg_number("Bottom face scale, 0-1"),
            "top_scale": _fg_number("Top face scale, 0-1"),
            "color": _FG_COLOR,
        }), "Cylinder primitives"),
        "lines": _fg_array(_fg("foxglove.LinePrimitive", "Points connected by lines", {
            "type": {
                "title": "foxglove.LineType",
                "description": "0 line strip, 1 line loop, 2 line list",
                "oneOf": [{"const": 0}, {"const": 1}, {"const": 2}],
            },
            "pose": _FG_POSE,
            "thickness": _fg_number("Line thickness, m (or px if scale invariant)"),
            "scale_invariant": {**_FG_BOOL, "description": "Thickness in screen pixels"},
            "points": _fg_array(_FG_POINT, "Points along the line"),
            "color": _FG_COLOR,
            "colors": _fg_array(_FG_COLOR, "Per-point colours (optional)"),
            "indices": _FG_INDICES,
        }), "Line primitives"),
        "triangles": _fg_array(_fg("foxglove.TriangleListPrimitive", "A set of triangles", {
            "pose": _FG_POSE,
            "points": _fg_array(_FG_POINT, "Vertices, three per triangle"),
            "color": _FG_COLOR,
            "colors": _fg_array(_FG_COLOR, "Per-vertex colours (optional)"),
            "indices": _FG_INDICES,
        }), "Triangle list primitives"),
        "texts": _fg_array(_fg("foxglove.TextPrimitive", "A text label", {
            "pose": _FG_POSE,
            "billboard": {**_FG_BOOL, "description": "Always face the camera"},
            "font_size": _fg_number("Font size, m (or px if scale invariant)"),
            "scale_invariant": {**_FG_BOOL, "description": "Font size in screen pixels"},
            "color": _FG_COLOR,
            "text": {**_FG_STRING, "description": "Text"},
        }), "Text primitives"),
        "models": _fg_array(_fg("foxglove.ModelPrimitive", "A 3D model from a URL or inline data", {
            "pose": _FG_POSE,
            "scale": _FG_SIZE,
            "color": _FG_COLOR,
            "override_color": {**_FG_BOOL, "description": "Use color instead of the model's own"},
            "url": {**_FG_STRING, "description": "Model URL"},
            "media_type": {**_FG_STRING, "description": "Media type of data"},
            "data": {**_FG_STRING, "contentEncoding": "base64", "description": "Inline model data"},
        }), "Model primitives"),
    },
)

SCHEMAS["foxglove.SceneUpdate"] = {
    "$schema": JSON_SCHEMA_DRAFT,
    **_fg("foxglove.SceneUpdate", "An update to the entities displayed in a 3D scene", {
        "deletions": _fg_array(
            _fg("foxglove.SceneEntityDeletion", "Removes previously published entities", {
                "timestamp": _fg_time("time", "Only matching entities older than this go", 0),
                "type": {
                    "title": "foxglove.SceneEntityDeletionType",
                    "description": "0 matching id, 1 all",
                    "oneOf": [{"const": 0}, {"const": 1}],
                },
                "id": {**_FG_STRING, "description": "Identifier to match (type 0)"},
            }),
            "Scene entities to delete",
        ),
        "entities": _fg_array(_FG_ENTITY, "Scene entities to add or replace"),
    }),
}

# topic family -> schema name; `<robot>` topics share one schema.
TOPIC_SCHEMAS: dict[str, str] = {
    PAYLOAD_STATE: "cabletrans.PayloadState",
    PAYLOAD_REFERENCE: "cabletrans.PayloadReference",
    "/robots/<robot>/state": "cabletrans.RobotState",
    "/robots/<robot>/command": "cabletrans.RobotCommand",
    "/robots/<robot>/allocation": "cabletrans.Allocation",
    "/robots/<robot>/actuation": "cabletrans.RobotActuation",
    "/robots/<robot>/cable": "cabletrans.Cable",
    "/robots/<robot>/view": "cabletrans.RobotView",
    EVENTS: "cabletrans.Event",
    SUMMARY: "cabletrans.Summary",
    SCENE: "foxglove.SceneUpdate",
}
