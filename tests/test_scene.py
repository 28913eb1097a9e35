"""The Foxglove 3D scene (`/scene`): Foxglove's own schema, what is drawn where, and its rate."""

from __future__ import annotations

import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml
from foxglove.messages import SceneUpdate
from google.protobuf import descriptor_pb2

from cabletrans_cli.log import SCENE, SCHEMAS, read_log
from cabletrans_cli.scene import SceneBuilder, plane_square, thrust_axis_quaternion
from cabletrans_cli.sim import simulate
from cabletrans_cli.config import AllocationMethod, resolve
from cabletrans_cli.inputs import load_config
from cabletrans_cli.spec import load_spec, parse_spec

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
QP = EXPERIMENTS / "paper_hover_qp.yaml"
SINGLE = EXPERIMENTS / "single_cf_step.yaml"


# -- Foxglove's published schema ---------------------------------------------------------------
# foxglove-sdk ships foxglove.SceneUpdate as a protobuf FileDescriptorSet. Foxglove generates its
# JSON schemas from the same definitions with fixed rules: every field required, repeated ->
# array, enums -> integer constants, bytes -> base64 string, time and duration -> {sec, nsec}.
# The schema below applies those rules, and forbids unknown fields on top.

_SCALARS = {
    descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE: "number",
    descriptor_pb2.FieldDescriptorProto.TYPE_FLOAT: "number",
    descriptor_pb2.FieldDescriptorProto.TYPE_INT32: "integer",
    descriptor_pb2.FieldDescriptorProto.TYPE_INT64: "integer",
    descriptor_pb2.FieldDescriptorProto.TYPE_UINT32: "integer",
    descriptor_pb2.FieldDescriptorProto.TYPE_UINT64: "integer",
    descriptor_pb2.FieldDescriptorProto.TYPE_FIXED32: "integer",
    descriptor_pb2.FieldDescriptorProto.TYPE_FIXED64: "integer",
    descriptor_pb2.FieldDescriptorProto.TYPE_BOOL: "boolean",
    descriptor_pb2.FieldDescriptorProto.TYPE_STRING: "string",
    descriptor_pb2.FieldDescriptorProto.TYPE_BYTES: "string",
}


def _time(sec_minimum):
    sec = {"type": "integer"} if sec_minimum is None else {"type": "integer", "minimum": sec_minimum}
    nsec = {"type": "integer", "minimum": 0, "maximum": 999_999_999}
    return {"type": "object", "properties": {"sec": sec, "nsec": nsec}, "additionalProperties": False}


def published_scene_update_schema() -> dict:
    data = SceneUpdate.get_schema()
    assert data.name == "foxglove.SceneUpdate"
    files = descriptor_pb2.FileDescriptorSet.FromString(bytes(data.data))
    messages, enums = {}, {}
    for f in files.file:
        for message in f.message_type:
            name = f".{f.package}.{message.name}"
            messages[name] = message
            for enum in message.enum_type:
                enums[f"{name}.{enum.name}"] = [v.number for v in enum.value]
        for enum in f.enum_type:
            enums[f".{f.package}.{enum.name}"] = [v.number for v in enum.value]

    def field_schema(field) -> dict:
        if field.type == field.TYPE_MESSAGE:
            if field.type_name == ".google.protobuf.Timestamp":
                item = _time(0)
            elif field.type_name == ".google.protobuf.Duration":
                item = _time(None)
            else:
                item = message_schema(field.type_name)
        elif field.type == field.TYPE_ENUM:
            item = {"oneOf": [{"const": v} for v in enums[field.type_name]]}
        else:
            item = {"type": _SCALARS[field.type]}
        if field.label == field.LABEL_REPEATED:
            return {"type": "array", "items": item}
        return item

    def message_schema(name: str) -> dict:
        message = messages[name]
        return {
            "title": name.lstrip("."),
            "type": "object",
            "properties": {f.name: field_schema(f) for f in message.field},
            "required": [f.name for f in message.field],
            "additionalProperties": False,
        }

    return message_schema(".foxglove.SceneUpdate")


@pytest.fixture(scope="module")
def published():
    return published_scene_update_schema()


def _same_structure(mine: dict, theirs: dict, path: str = "SceneUpdate") -> None:
    assert mine.get("type") == theirs.get("type"), path
    if theirs.get("type") == "object" and theirs.get("title", "").startswith("foxglove."):
        assert mine.get("title") == theirs["title"], path
    if "properties" in theirs:
        assert set(mine["properties"]) == set(theirs["properties"]), path
        assert set(mine.get("required", ())) == set(theirs.get("required", ())), path
        for key, sub in theirs["properties"].items():
            _same_structure(mine["properties"][key], sub, f"{path}.{key}")
    if "items" in theirs:
        _same_structure(mine["items"], theirs["items"], f"{path}[]")
    if "oneOf" in theirs:
        assert [o["const"] for o in mine["oneOf"]] == [o["const"] for o in theirs["oneOf"]], path


def test_the_logged_schema_is_foxgloves_scene_update(published):
    mine = SCHEMAS["foxglove.SceneUpdate"]
    jsonschema.Draft202012Validator.check_schema(mine)
    _same_structure(mine, published)


# -- scenes written by the simulator ------------------------------------------------------------


def _run(tmp_path, spec_path, name, **overrides):
    exp = load_config(spec_path, **overrides)
    path = tmp_path / f"{name}.mcap"
    simulate(exp, path)
    return exp, read_log(path)


@pytest.fixture(scope="module")
def qp_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("scene"), QP, "qp", duration=4.0)


@pytest.fixture(scope="module")
def min_norm_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("scene"), QP, "min_norm", duration=4.0, allocation=AllocationMethod.min_norm)


def _entities(message: dict) -> dict[str, dict]:
    return {e["id"]: e for e in message["entities"]}


def _xyz(p: dict) -> np.ndarray:
    return np.array([p["x"], p["y"], p["z"]])


def test_sim_scenes_validate_against_the_published_schema(qp_run, published):
    _, log = qp_run
    assert log.schema(SCENE)["title"] == "foxglove.SceneUpdate"  # the 3D panel keys on this name
    validator = jsonschema.Draft202012Validator(published)
    scenes = log.messages(SCENE)
    assert scenes
    for _, message in scenes:
        errors = list(validator.iter_errors(message))
        assert not errors, errors[0].message
        for entity in message["entities"]:
            assert entity["frame_id"] == "world"


def test_scene_rate_is_30_hz_and_stamps_are_the_log_times(qp_run):
    exp, log = qp_run
    scenes = log.messages(SCENE)
    times = np.array([t for t, _ in scenes])
    # every 17th controller tick at 500 Hz: 29.4 Hz, the rate closest to 30 Hz
    assert np.all(np.diff(times) == 34_000_000)
    assert len(scenes) == math.ceil(exp.duration * exp.controller.rate / 17)
    for t, message in scenes:
        for entity in message["entities"]:
            assert entity["timestamp"]["sec"] * 10**9 + entity["timestamp"]["nsec"] == t


def test_scene_never_outpaces_the_other_topics(tmp_path):
    exp = load_spec(QP).model_dump(mode="json")
    exp.update(duration=2.0, log_rate=10.0)
    path = tmp_path / "slow.mcap"
    simulate(resolve(parse_spec(yaml.safe_dump(exp))), path)
    times = [t for t, _ in read_log(path).messages(SCENE)]
    assert np.all(np.diff(times) == 100_000_000)  # 10 Hz, the log rate


def test_robots_payload_and_cables_are_drawn_where_the_log_says(qp_run):
    exp, log = qp_run
    states = {r.name: dict(log.messages(f"/robots/{r.name}/state")) for r in exp.robots}
    payload = dict(log.messages("/payload/state"))
    commands = {r.name: dict(log.messages(f"/robots/{r.name}/command")) for r in exp.robots}
    checked = 0
    for t, message in log.messages(SCENE):
        if t not in payload:
            continue  # scene ticks and log ticks coincide every 170 ms
        checked += 1
        entities = _entities(message)
        p0 = np.array(payload[t]["position"])
        assert np.allclose(_xyz(entities["payload"]["spheres"][0]["pose"]["position"]), p0, atol=1e-5)
        for robot in exp.robots:
            state = states[robot.name][t]
            entity = entities[f"robot/{robot.name}"]
            p = np.array(state["position"])
            sphere = entity["spheres"][0]
            assert np.allclose(_xyz(sphere["pose"]["position"]), p, atol=1e-5)
            # two spheres touch exactly when the robots are at the collision distance
            assert sphere["size"] == {"x": exp.collision_distance, "y": exp.collision_distance, "z": exp.collision_distance}
            cable = entity["lines"][0]["points"]
            assert np.allclose(_xyz(cable[0]), p, atol=1e-5) and np.allclose(_xyz(cable[1]), p0, atol=1e-5)
            # the cable is drawn at its true length: the simulator keeps it taut
            assert np.linalg.norm(_xyz(cable[0]) - _xyz(cable[1])) == pytest.approx(robot.cable.length, abs=1e-4)
            arrow = entity["arrows"][0]
            assert arrow["shaft_length"] == pytest.approx(
                0.25 * commands[robot.name][t]["thrust"] / (4 * robot.model.max_motor_force), abs=1e-4
            )
            assert entity["texts"][0]["text"] == robot.name
        assert np.allclose(_xyz(entities["reference"]["spheres"][0]["pose"]["position"]), [0, 0, 0])
    assert checked >= 20


def _rotate(q, v) -> np.ndarray:
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=float)
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


@pytest.mark.parametrize("angles", [(0, 0, 0), (0.3, -0.2, 1.0), (2.5, 0.4, -2.0), (0, math.pi / 2, 0)])
def test_thrust_arrow_points_along_body_z(angles):
    roll, pitch, yaw = angles
    cr, sr, cp, sp, cy, sy = (f(a / 2) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    q = (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )
    a = thrust_axis_quaternion(q)
    arrow_x = _rotate((a["x"], a["y"], a["z"], a["w"]), (1, 0, 0))
    assert np.allclose(arrow_x, _rotate(q, (0, 0, 1)), atol=1e-5)
    assert math.isclose(sum(c * c for c in a.values()), 1.0, abs_tol=1e-5)


@pytest.mark.parametrize("normal", [(0.0194, -0.1091, 0.04), (0, 0, 1), (1, 0, 0), (0.3, 0.3, -0.9)])
def test_plane_square_lies_in_the_hyperplane(normal):
    centre = np.array([0.2, -0.1, 0.5])
    corners = np.array(plane_square(centre, normal, 1.0))
    n = np.array(normal) / np.linalg.norm(normal)
    assert np.allclose((corners - centre) @ n, 0, atol=1e-12)  # in the plane through the payload
    sides = np.linalg.norm(np.diff(np.vstack([corners, corners[:1]]), axis=0), axis=1)
    assert np.allclose(sides, 1.0)  # a unit square
    assert np.isclose(np.linalg.norm((corners[0] + corners[1]) / 2 - centre), 0)  # hung from the payload
    if abs(n[2]) < 0.99:
        assert corners[2][2] > centre[2]  # and it rises toward the robots


def _plane_side(log, exp, robot_index: int) -> list[float]:
    """Signed distance (m) of the robot from its drawn plane, + = outside its hyperplane."""
    name = exp.robots[robot_index].name
    out = []
    for _, message in log.messages(SCENE):
        entities = _entities(message)
        robot = _xyz(entities[f"robot/{name}"]["spheres"][0]["pose"]["position"])
        p0 = _xyz(entities["payload"]["spheres"][0]["pose"]["position"])
        square = entities["hyperplanes"]["triangles"][robot_index]["points"]
        a, b, c = (_xyz(square[k]) for k in range(3))
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        given = np.array(exp.robots[robot_index].hyperplanes[0].normal)
        n *= np.sign(n @ given)  # orient the drawn plane like the spec's normal
        out.append(float(n @ (robot - p0)))
    return out


def test_qp_robots_end_on_their_drawn_planes_and_min_norm_robots_far_outside(qp_run, min_norm_run):
    for (exp, log), inside in ((qp_run, True), (min_norm_run, False)):
        for i in range(len(exp.robots)):
            side = _plane_side(log, exp, i)
            if inside:
                # the constraint is active at hover: the cable lies in the plane
                assert abs(side[-1]) < 0.01 and max(side) < 0.02
            else:
                assert side[-1] > 0.3  # straight above the payload: 20 deg past the plane


def test_single_robot_scene_has_no_payload_cable_or_planes(tmp_path):
    exp, log = _run(tmp_path, SINGLE, "single", duration=0.5)
    _, message = log.messages(SCENE)[-1]
    entities = _entities(message)
    assert set(entities) == {"robot/cf1", "reference"}
    assert entities["robot/cf1"]["lines"] == []
    assert np.allclose(_xyz(entities["reference"]["spheres"][0]["pose"]["position"]), [1, 0, 1])


def test_auto_hyperplanes_are_not_drawn():
    exp = load_config(EXPERIMENTS / "three_cf_figure8_qp.yaml")
    scene = SceneBuilder.from_config(exp).update(
        0, (0, 0, 0), [(0, 0.5, 0.8), (0.4, -0.3, 0.8), (-0.4, -0.3, 0.8)], [(0, 0, 0, 1)] * 3, [0.4] * 3, (0, 0, 0)
    )
    assert "hyperplanes" not in _entities(scene)


def test_slack_cables_are_drawn_pale_and_ground_contacts_are_marked():
    builder = SceneBuilder(["cf1", "cf2"], collision_distance=0.1, max_thrust=[0.48, 0.48],
                           cable_lengths=[0.77, 0.705], ground=0.0)
    robots = [(0.0, 0.35, 0.015), (0.0, 0.2, 0.6)]
    scene = builder.update(0, (0.0, 0.0, 0.02), robots, [(0, 0, 0, 1)] * 2, [0.0, 0.3], None,
                           taut=[False, True], grounded=["cf1", "payload"])
    entities = {e["id"]: e for e in scene["entities"]}
    slack, taut = (entities[f"robot/{r}"]["lines"][0] for r in ("cf1", "cf2"))
    assert slack["thickness"] < taut["thickness"] and slack["color"]["a"] < taut["color"]["a"]
    marks = entities["ground_contacts"]["spheres"]
    assert sorted((m["pose"]["position"]["x"], m["pose"]["position"]["y"], m["pose"]["position"]["z"]) for m in marks) == [
        (0.0, 0.0, 0.0), (0.0, 0.35, 0.0)]


def test_a_rigid_payload_is_drawn_through_its_attachment_points_and_its_cables_end_there(tmp_path, published):
    """The plate experiment: each cable runs from its robot to its attachment point (where the
    logged pose puts it, a cable's length away), and the plate's outline through those points is
    drawn at the payload's logged pose; the scenes validate against Foxglove's schema."""
    from cabletrans_cli.inputs import load_config
    from cabletrans_cli.sim import simulate

    config = load_config(Path(__file__).resolve().parent.parent / "experiments" / "plate_hover_qp.yaml", duration=1.0)
    simulate(config, tmp_path / "plate.mcap")
    log = read_log(tmp_path / "plate.mcap")
    payload = dict(log.messages("/payload/state"))
    states = {r.name: dict(log.messages(f"/robots/{r.name}/state")) for r in config.robots}
    validator = jsonschema.Draft202012Validator(published)
    checked = 0
    for t, message in log.messages(SCENE):
        assert not list(validator.iter_errors(message))
        if t not in payload:
            continue
        checked += 1
        entities = _entities(message)
        p0, q0 = np.array(payload[t]["position"]), payload[t]["orientation"]
        shape = entities["payload"]
        assert shape["lines"][0]["pose"]["orientation"] == pytest.approx(dict(zip("xyzw", q0)))
        corners = [_xyz(p) for p in shape["lines"][0]["points"]]
        assert np.allclose(corners, [r.attachment for r in config.robots], atol=1e-5)  # body frame
        for robot in config.robots:
            cable = entities[f"robot/{robot.name}"]["lines"][0]["points"]
            point = p0 + _rotate(q0, robot.attachment)
            assert np.allclose(_xyz(cable[0]), states[robot.name][t]["position"], atol=1e-5)
            assert np.allclose(_xyz(cable[1]), point, atol=1e-5)
            assert np.linalg.norm(_xyz(cable[0]) - _xyz(cable[1])) == pytest.approx(robot.cable.length, abs=1e-4)
    assert checked >= 3
