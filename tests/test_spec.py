"""Experiment spec: values, defaults, round trip and one-sentence errors."""

import copy
import json
import math
import os

import numpy as np
import pytest
import yaml

from cabletrans_cli.config import resolve
from cabletrans_cli.errors import InputError
from cabletrans_cli.spec import (
    CSV_COLUMNS,
    Experiment,
    load_csv_trajectory,
    load_spec,
    parse_spec,
    with_overrides,
)

SEED = """\
name: paper_hover_baseline
payload:
  mass: 0.010
robots:
  - name: cf1
    uri: radio://0/80/2M/E7E7E7E701
    cable: {length: 1.0, angles: {from_vertical: 35, azimuth: 90}}
  - name: cf2
    uri: radio://0/80/2M/E7E7E7E702
    cable: {length: 1.0, angles: {from_vertical: 35, azimuth: -90}}
reference: {type: hover, position: [0, 0, 0]}
"""

S35, C35 = math.sin(math.radians(35)), math.cos(math.radians(35))


def seed_dict():
    return yaml.safe_load(SEED)


def error_of(data=None, text=None, **kwargs):
    """The InputError message for a spec dict or text; fails if the spec is accepted."""
    if text is None:
        text = yaml.safe_dump(data, sort_keys=False)
    with pytest.raises(InputError) as info:
        parse_spec(text, source="x.yaml", **kwargs)
    message = str(info.value)
    assert message and len(message.splitlines()) == 1, message
    return message


def test_seed_values_and_defaults(tmp_path):
    path = tmp_path / "seed.yaml"
    path.write_text(SEED)
    exp = load_spec(path)
    assert isinstance(exp, Experiment)
    assert exp.name == "paper_hover_baseline"
    assert (exp.duration, exp.physics_step, exp.control_rate, exp.log_rate) == (10.0, 0.001, 500.0, 100.0)
    assert exp.gravity == 9.81 and exp.collision_distance == 0.1
    assert exp.on_collision == "continue" and exp.ground is None
    assert exp.payload.mass == 0.010
    assert exp.payload.position == (0.0, 0.0, 0.0) and exp.payload.velocity == (0.0, 0.0, 0.0)
    cf1, cf2 = exp.robots
    assert cf1.name == "cf1" and cf1.uri == "radio://0/80/2M/E7E7E7E701"
    assert cf1.mass == 0.034 and cf1.arm_length == 0.046
    assert cf1.inertia == (16.571710e-6, 16.655602e-6, 29.261652e-6)
    assert cf1.torque_thrust_ratio == 0.006 and cf1.max_motor_force == 0.12
    assert cf1.position is None and cf1.cable.length == 1.0
    assert exp.controller.allocation == "min_norm"
    assert exp.controller.payload_acceleration == "reference"
    gains = exp.controller.gains
    assert gains.payload.kp == (10.0, 10.0, 40.0) and gains.payload.kd == (7.0, 7.0, 25.0)
    assert gains.payload.ki == (0.0, 0.0, 0.0)
    assert gains.cable.kq == (20.0, 20.0, 20.0) and gains.cable.kw == (10.0, 10.0, 10.0)
    assert gains.position.kp == (7.0, 7.0, 7.0) and gains.position.kd == (4.0, 4.0, 4.0)
    assert gains.attitude.kr == (0.01, 0.01, 0.01)
    assert gains.attitude.komega == (0.001, 0.001, 0.002)
    assert exp.reference.type == "hover" and exp.reference.position == (0.0, 0.0, 0.0)
    assert exp.reference.yaw == 0.0
    assert exp.control_substeps == 2
    assert all(isinstance(v, float) for v in cf1.inertia + exp.reference.position)


def test_angles_resolve_to_direction():
    exp = parse_spec(SEED)
    cf1, cf2 = exp.robots
    assert cf1.cable.direction == pytest.approx((0.0, -S35, -C35), abs=1e-15)
    assert cf2.cable.direction == pytest.approx((0.0, S35, -C35), abs=1e-15)
    # cf1 sits on +y, cf2 on -y, both 1 m from the payload
    p1, p2 = exp.formation()
    assert p1 == pytest.approx((0.0, S35, C35)) and p2 == pytest.approx((0.0, -S35, C35))


def test_direction_default_and_normalised():
    data = seed_dict()
    del data["robots"][0]["cable"]["angles"]
    data["robots"][1]["cable"] = {"length": 0.5, "direction": [0, 0, -1.0005]}
    exp = parse_spec(yaml.safe_dump(data))
    assert exp.robots[0].cable.direction == (0.0, 0.0, -1.0)
    assert exp.robots[1].cable.direction == pytest.approx((0.0, 0.0, -1.0), abs=1e-15)


def test_scalar_gains_broadcast_and_aliases():
    data = seed_dict()
    data["controller"] = {
        "allocation": "min-norm",
        "gains": {"payload": {"kp": 12, "kd": [1, 2, 3]}, "attitude": {"kr": 0.01}},
    }
    gains = parse_spec(yaml.safe_dump(data)).controller.gains
    assert gains.payload.kp == (12.0, 12.0, 12.0) and gains.payload.kd == (1.0, 2.0, 3.0)
    assert gains.attitude.kr == (0.01, 0.01, 0.01)
    assert gains.attitude.komega == (0.001, 0.001, 0.002)


def test_exponent_without_dot_is_a_float():
    exp = parse_spec(SEED + "physics_step: 1e-3\n")
    assert exp.physics_step == 0.001


def test_no_payload_robots_get_positions():
    text = "name: solo\nrobots: [{name: cf1}, {name: cf2, position: [1, 0, 0]}]\nreference: {type: hover}\n"
    exp = parse_spec(text)
    assert exp.payload is None
    assert exp.robots[0].position == (0.0, 0.0, 0.0) and exp.robots[1].position == (1.0, 0.0, 0.0)
    assert exp.robots[0].cable is None
    assert exp.formation() == exp.start_positions() == ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert parse_spec(exp.to_yaml()) == exp


@pytest.mark.parametrize(
    "reference",
    [
        {"type": "hover", "position": [0, 0, 0.4], "yaw": 0.3},
        {"type": "waypoints", "waypoints": [{"time": 0, "position": [0, 0, 0]}, {"time": 2, "position": [1, 0, 0]}]},
        {"type": "figure8", "amplitude": [1, 0.5], "period": 8, "ramp": 0},
    ],
)
def test_to_yaml_round_trip(reference):
    data = seed_dict()
    data["reference"] = reference
    data["ground"] = {"height": -0.5}
    data["controller"] = {"allocation": "qp", "gains": {"cable": {"kq": 14}}}
    exp = parse_spec(yaml.safe_dump(data))
    dumped = exp.to_yaml()
    again = parse_spec(dumped)
    assert again == exp
    assert again.to_yaml() == dumped
    assert "angles" not in dumped and "direction" in dumped


def test_round_trip_keeps_strings_that_look_like_numbers():
    exp = parse_spec(SEED.replace("paper_hover_baseline", "'1e3'"))
    assert exp.name == "1e3"
    assert parse_spec(exp.to_yaml()) == exp


def test_copies_and_overrides():
    exp = parse_spec(SEED)
    assert exp.model_copy(update={"duration": 3.0}).duration == 3.0
    changed = with_overrides(exp, duration=2, allocation="qp")
    assert changed.duration == 2.0 and changed.controller.allocation == "qp"
    assert changed.robots == exp.robots and exp.controller.allocation == "min_norm"
    assert with_overrides(exp) == exp
    assert with_overrides(exp, allocation="min-norm").controller.allocation == "min_norm"
    with pytest.raises(InputError, match="duration: must be greater than 0"):
        with_overrides(exp, duration=-1)
    with pytest.raises(InputError, match="controller.allocation: expected one of: min_norm, qp"):
        with_overrides(exp, allocation="magic")


def _set(path, value):
    def apply(data):
        *head, last = path
        node = data
        for key in head:
            node = node[key]
        node[last] = value

    return apply


def _drop(path):
    def apply(data):
        *head, last = path
        node = data
        for key in head:
            node = node[key]
        del node[last]

    return apply


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (_set(["robots", 0, "colour"], "red"), "x.yaml: unknown field 'robots[0].colour'"),
        (_set(["extra"], 1), "x.yaml: unknown field 'extra'"),
        (_drop(["name"]), "x.yaml: name: field required"),
        (_drop(["reference"]), "x.yaml: reference: field required"),
        (_set(["duration"], "abc"), "x.yaml: duration: expected a number (got 'abc')"),
        (_set(["duration"], True), "x.yaml: duration: expected a number (got true)"),
        (_set(["duration"], "10"), "x.yaml: duration: expected a number (got '10')"),
        (_set(["gravity"], float("nan")), "x.yaml: gravity: must be a finite number"),
        (_set(["payload", "position"], [0, float("inf"), 0]), "x.yaml: payload.position[1]: must be a finite number"),
        (_set(["payload", "mass"], -0.01), "x.yaml: payload.mass: must be greater than 0 (got -0.01)"),
        (_set(["robots", 1, "mass"], 0), "x.yaml: robots[1].mass: must be greater than 0 (got 0)"),
        (_set(["robots", 1, "cable", "length"], 0), "x.yaml: robots[1].cable.length: must be greater than 0 (got 0)"),
        (_set(["robots", 0, "cable"], {"length": 1, "direction": [0, 0, -0.5]}),
         "x.yaml: robots[0].cable.direction: must be a unit vector (norm 0.5)"),
        (_set(["robots", 0, "cable"], {"length": 1, "direction": [0, 0]}),
         "x.yaml: robots[0].cable.direction: expected a list of 3 numbers (got a list of 2)"),
        (_set(["robots", 0, "cable", "direction"], [0, 0, -1]),
         "x.yaml: robots[0].cable: give either direction or angles, not both"),
        (_set(["robots", 0, "cable", "angles", "from_vertical"], 90),
         "x.yaml: robots[0].cable.angles.from_vertical: must be less than 90 (got 90)"),
        (_set(["robots", 0, "cable", "angles", "tilt"], 3), "x.yaml: unknown field 'robots[0].cable.angles.tilt'"),
        (_set(["robots"], []), "x.yaml: robots: at least one robot is required"),
        (_set(["robots"], "cf1"), "x.yaml: robots: expected a list (got 'cf1')"),
        (_set(["robots", 1, "name"], "cf1"), "x.yaml: robots[1].name: duplicate robot name 'cf1'"),
        (_set(["robots", 1, "name"], "cf 2"), "x.yaml: robots[1].name: must contain only letters"),
        (_set(["robots", 0, "position"], [0, 0, 1]), "x.yaml: robots[0].position: only with physics: hybrid"),
        (lambda d: (d.update(physics="hybrid"), _set(["robots", 0, "position"], [0, 2, 0])(d)),
         "x.yaml: robots[0].position: 2 m from the payload's start, beyond its 1 m cable"),
        (lambda d: d.update(ground={"height": 0.0}),
         "x.yaml: payload.position: on the ground: the taut model cannot start there"),
        (lambda d: d.update(ground={"height": 0.0}, physics="hybrid"),
         "x.yaml: payload.position: z = 0 is 0.02 m too low: the payload's centre is at least payload.radius above ground.height (0)"),
        (lambda d: d.update(physics="rigid"), "x.yaml: physics: expected one of: taut, hybrid"),
        (lambda d: d.update(motors={"time_constant": -1}), "x.yaml: motors.time_constant: must be at least 0"),
        (_drop(["robots", 1, "cable"]), "x.yaml: robots[1].cable: field required"),
        (_drop(["payload"]), "x.yaml: robots[0].cable: not allowed without a payload"),
        (_set(["on_collision"], "explode"), "x.yaml: on_collision: expected one of: continue, stop (got 'explode')"),
        (_set(["controller"], {"payload_acceleration": "guess"}),
         "x.yaml: controller.payload_acceleration: expected one of: reference, zero, estimated (got 'guess')"),
        (_set(["controller"], {"gains": {"cable": {"kw": -1}}}),
         "x.yaml: controller.gains.cable.kw[0]: must be at least 0 (got -1)"),
        (_set(["controller"], {"gains": {"cable": {"kw": [1, 2]}}}),
         "x.yaml: controller.gains.cable.kw: expected a number or a list of 3 numbers"),
        (_set(["control_rate"], 300), "x.yaml: control_rate: the control period 1/300 s must be a whole multiple"),
        (_set(["control_rate"], 2000), "x.yaml: control_rate: the control period 1/2000 s must be a whole multiple"),
        (_set(["log_rate"], 1000), "x.yaml: log_rate: must not exceed control_rate 500 Hz (got 1000)"),
        (_set(["ground"], {"height": "low"}), "x.yaml: ground.height: expected a number (got 'low')"),
        (_set(["reference"], {"type": "spiral"}),
         "x.yaml: reference.type: expected one of: hover, waypoints, figure8, csv (got 'spiral')"),
        (_set(["reference"], {"position": [0, 0, 0]}), "x.yaml: reference.type: field required"),
        (_set(["reference", "position"], [0, 0]), "x.yaml: reference.position: expected a list of 3 numbers"),
        (_set(["reference"], {"type": "figure8", "period": 0}), "x.yaml: reference.period: must be greater than 0"),
        (_set(["reference"], {"type": "waypoints", "waypoints": [{"time": 0, "position": [0, 0, 0]}]}),
         "x.yaml: reference.waypoints: at least 2 waypoints are required (got 1)"),
        (_set(["reference"], {"type": "waypoints", "waypoints": [
            {"time": 0, "position": [0, 0, 0]}, {"time": 2, "position": [0, 0, 1]}, {"time": 2, "position": [0, 0, 0]}]}),
         "x.yaml: reference.waypoints[2].time: must be greater than the previous waypoint's time 2 (got 2)"),
        (_set(["reference"], {"type": "waypoints", "waypoints": [
            {"time": 1, "position": [0, 0, 0]}, {"time": 2, "position": [0, 0, 1]}]}),
         "x.yaml: reference.waypoints[0].time: the first waypoint must be at time 0 (got 1)"),
        (_set(["reference"], {"type": "waypoints", "waypoints": [{"time": 0}, {"time": 1, "position": [0, 0, 0]}]}),
         "x.yaml: reference.waypoints[0].position: field required"),
    ],
)
def test_bad_specs_name_the_field(mutate, expected):
    data = seed_dict()
    mutate(data)
    assert error_of(data).startswith(expected)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("name: x\nrobots: [a, b\nreference: 1\n", "x.yaml: YAML syntax error at line 3, column"),
        ("name: x\n  robots: 1\n", "x.yaml: YAML syntax error at line 2, column 9"),
        ("- 1\n- 2\n", "x.yaml: the spec must be a mapping of fields (got a list of 2)"),
        ("just text", "x.yaml: the spec must be a mapping of fields (got 'just text')"),
        ("", "x.yaml: the spec is empty"),
        ("name: x\n---\nname: y\n", "x.yaml: YAML syntax error at line 2, column 1: expected a single document"),
        ("a: &a [*a]\n", "x.yaml: a: nested more than"),
        ("1: x\n", "x.yaml: field names must be strings (got 1)"),
        ("when: 2024-02-30\n", "x.yaml: invalid YAML value: day is out of range"),
    ],
)
def test_bad_text(text, expected):
    assert error_of(text=text).startswith(expected)


def test_a_key_given_twice_is_refused_with_its_path():
    # YAML would keep the last value silently: the first one may be the one the user meant
    text = SEED.replace("  - name: cf1\n", "  - name: cf1\n    mass: 0.05\n    mass: 0.034\n", 1)
    assert "mass: 0.05" in text
    assert error_of(text=text) == "x.yaml: robots[0].mass: given twice (line 6 and line 7); give each field once"
    assert error_of(text="name: a\nname: b\n").startswith("x.yaml: name: given twice (line 1 and line 2)")
    # a merge key is not a duplicate: its fields are overridden on purpose
    merged = "defaults: &d {mass: 0.05}\n" + SEED.replace("  - name: cf1\n", "  - name: cf1\n    <<: *d\n", 1)
    assert not error_of(text=merged).startswith("x.yaml: robots[0]")  # only the unknown 'defaults' field


@pytest.mark.parametrize(
    "name, expected",
    [
        ("a\x00b", "x.yaml: name: must be printable text (a control character at 2)"),
        ("tab\there", "x.yaml: name: must be printable text (a control character at 4)"),
        ("\ud800", "x.yaml: name: must be printable text (a lone surrogate at 1)"),
        ("x" * 257, "x.yaml: name: at most 256 characters (got 257)"),
    ],
)
def test_names_are_printable_text_of_reasonable_length(name, expected):
    text = SEED.replace("name: paper_hover_baseline", f"name: {json.dumps(name)}", 1)  # JSON: YAML's quoted form
    assert error_of(text=text) == expected
    message = error_of(text=text)
    message.encode("utf-8")  # printable: the error itself can be shown


def test_unreadable_files(tmp_path):
    with pytest.raises(InputError) as info:
        load_spec("nope.yaml")
    assert str(info.value) == "cannot read spec file 'nope.yaml': No such file or directory"
    with pytest.raises(InputError, match="cannot read spec file .*: Is a directory"):
        load_spec(tmp_path)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00name")
    with pytest.raises(InputError, match="binary.yaml: not UTF-8 text"):
        load_spec(binary)


def test_syntax_error_names_the_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nrobots:\n  - name: [cf1\n")
    with pytest.raises(InputError) as info:
        load_spec(path)
    assert str(info.value).startswith(f"{path}: YAML syntax error at line")


# --- csv references ---------------------------------------------------------------------------

HEADER = ",".join(CSV_COLUMNS)


def csv_spec(tmp_path, body, file="traj.csv"):
    (tmp_path / "traj.csv").write_text(body)
    data = seed_dict()
    data["reference"] = {"type": "csv", "file": file}
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(data))
    return spec


def test_csv_reference_resolves_next_to_the_spec(tmp_path, monkeypatch):
    spec = csv_spec(tmp_path, f"{HEADER}\n0,0,0,0,0,0,0,0,0,0\n0.5,1,2,3,0,0,0,0,0,0\n")
    monkeypatch.chdir(os.path.dirname(tmp_path))
    exp = load_spec(spec)
    assert exp.reference.file == tmp_path / "traj.csv"
    assert exp.reference.table().shape == (2, 10)
    assert exp.reference.table()[1, 1:4].tolist() == [1.0, 2.0, 3.0]
    assert parse_spec(exp.to_yaml()) == exp
    assert with_overrides(exp, duration=1.0).reference == exp.reference


def test_csv_columns_in_any_order(tmp_path):
    order = list(reversed(CSV_COLUMNS))
    body = ",".join(order) + "\n" + "0,0,0,0,0,0,0,0,0,0\n" + "0,0,0,0,0,0,3,2,1,1\n"
    table = load_spec(csv_spec(tmp_path, body)).reference.table()
    assert table[1, :4].tolist() == [1.0, 1.0, 2.0, 3.0]


def test_csv_base_dir_for_parse_spec(tmp_path):
    (tmp_path / "t.csv").write_text(f"{HEADER}\n0,0,0,0,0,0,0,0,0,0\n1,0,0,0,0,0,0,0,0,0\n")
    text = SEED.replace("reference: {type: hover, position: [0, 0, 0]}", "reference: {type: csv, file: t.csv}")
    assert parse_spec(text, base_dir=tmp_path).reference.file == tmp_path / "t.csv"
    assert "reference.file: cannot read" in error_of(text=text, base_dir=tmp_path / "elsewhere")


@pytest.mark.parametrize(
    "body, expected",
    [
        ("", "traj.csv is empty"),
        ("t,x,y,z\n0,0,0,0\n1,0,0,0\n", "traj.csv: header lacks column(s) vx, vy, vz, ax, ay, az"),
        (f"{HEADER}\n0,0,0,0,0,0,0,0,0,0\n", "traj.csv: at least 2 data rows are required (got 1)"),
        (f"{HEADER}\n0,0,0,0,0,0,0,0,0,0\n1,0,0,abc,0,0,0,0,0,0\n", "traj.csv line 3: z is not a number (got 'abc')"),
        (f"{HEADER}\n0,0,0,0,0,0,0,0,0,0\n1,0,nan,0,0,0,0,0,0,0\n", "traj.csv line 3: y is not finite"),
        (f"{HEADER}\n0,0,0,0,0,0,0,0,0,0\n1,0,0\n", "traj.csv line 3: expected 10 values (got 3)"),
        (f"{HEADER}\n0,0,0,0,0,0,0,0,0,0\n1,0,0,0,0,0,0,0,0,0\n1,0,0,0,0,0,0,0,0,0\n",
         "traj.csv line 4: t must be strictly increasing (1 after 1)"),
    ],
)
def test_csv_problems(tmp_path, body, expected):
    with pytest.raises(InputError) as info:
        load_spec(csv_spec(tmp_path, body))
    message = str(info.value)
    assert len(message.splitlines()) == 1
    assert message == f"{tmp_path / 'spec.yaml'}: reference.file: {expected}"


def test_csv_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"reference.file: cannot read '.*missing.csv': No such file"):
        load_spec(csv_spec(tmp_path, "", file="missing.csv"))


def test_load_csv_trajectory_errors(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        load_csv_trajectory(tmp_path / "none.csv")


def test_control_rate_multiple_tolerance():
    data = seed_dict()
    data["physics_step"] = 0.0005
    data["control_rate"] = 400
    assert parse_spec(yaml.safe_dump(data)).control_substeps == 5
    data["control_rate"] = 1000.0000000001  # within 1e-9 relative
    assert parse_spec(yaml.safe_dump(data)).control_substeps == 2


def test_messages_are_single_line_for_multiline_input():
    data = seed_dict()
    data["on_collision"] = "a\nb\u2028c"
    message = error_of(data)
    assert message.startswith("x.yaml: on_collision: expected one of: continue, stop")


def test_original_dict_not_modified():
    data = seed_dict()
    before = copy.deepcopy(data)
    parse_spec(yaml.safe_dump(data))
    assert data == before


def test_docs_example_is_valid():
    doc = (os.path.dirname(__file__) + "/../docs/spec.md")
    text = open(doc, encoding="utf-8").read()
    example = text.split("```yaml\n", 1)[1].split("```", 1)[0]
    exp = parse_spec(example, source="docs/spec.md")
    assert exp == parse_spec(SEED)
    assert exp.robots[0].cable.direction == pytest.approx((0.0, -S35, -C35), abs=1e-15)


# ---------------------------------------------------------------------------------------------
# QP allocation: robots' hyperplanes and the controller.qp block


def qp_dict():
    data = seed_dict()
    data["robots"][0]["hyperplanes"] = [{"normal": [0.0194, -0.1091, 0.04], "offset": 0.0}]
    data["robots"][1]["hyperplanes"] = [{"normal": [-0.0194, 0.1091, 0.04]}, {"normal": [0, 0, -1], "offset": 0.01}]
    data["controller"] = {"allocation": "qp", "qp": {"hyperplanes": "given"}}
    return data


def test_robot_hyperplanes_and_qp_defaults():
    exp = parse_spec(yaml.safe_dump(qp_dict()))
    (h1,), (h2, h3) = (r.hyperplanes for r in exp.robots)
    assert h1.normal == (0.0194, -0.1091, 0.04) and h1.offset == 0.0
    assert h2.normal == (-0.0194, 0.1091, 0.04) and h2.offset == 0.0  # offset defaults to 0
    assert h3.normal == (0.0, 0.0, -1.0) and h3.offset == 0.01
    assert all(isinstance(c, float) for c in h3.normal)
    qp = exp.controller.qp
    assert (qp.hyperplanes, qp.safety_angle, qp.smoothing) == ("given", None, 0.0)
    assert (qp.max_tension, qp.max_weight_share, qp.tolerance, qp.max_iterations) == (None, None, 1e-7, 4000)
    # no hyperplanes by default, and the round trip keeps them
    assert parse_spec(SEED).robots[0].hyperplanes == ()
    assert parse_spec(exp.to_yaml()) == exp


def test_qp_options_load():
    data = qp_dict()
    data["controller"]["qp"] = {"hyperplanes": "auto", "safety_angle": 15, "smoothing": 0.5, "max_tension": 0.2,
                                "max_weight_share": 1, "tolerance": 1e-6, "max_iterations": 100}
    exp = parse_spec(yaml.safe_dump(data))
    qp = exp.controller.qp
    assert (qp.hyperplanes, qp.safety_angle, qp.smoothing, qp.max_tension) == ("auto", 15.0, 0.5, 0.2)
    assert (qp.max_weight_share, qp.tolerance, qp.max_iterations) == (1.0, 1e-6, 100)
    assert parse_spec(exp.to_yaml()) == exp


def _qp(field, value):
    return _set(["controller", "qp", field], value)


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (_set(["robots", 0, "hyperplanes", 0, "normal"], [0, 0, 0]),
         "x.yaml: robots[0].hyperplanes[0].normal: must not be the zero vector"),
        (_set(["robots", 1, "hyperplanes", 1, "normal"], [0, 1]),
         "x.yaml: robots[1].hyperplanes[1].normal: expected a list of 3 numbers (got a list of 2)"),
        (_set(["robots", 0, "hyperplanes", 0, "normal"], [0, "up", 1]),
         "x.yaml: robots[0].hyperplanes[0].normal[1]: expected a number (got 'up')"),
        (_set(["robots", 0, "hyperplanes", 0, "offst"], 1),
         "x.yaml: unknown field 'robots[0].hyperplanes[0].offst'"),
        (_set(["robots", 0, "hyperplanes", 0, "offset"], float("inf")),
         "x.yaml: robots[0].hyperplanes[0].offset: must be a finite number"),
        (_drop(["robots", 0, "hyperplanes", 0, "normal"]),
         "x.yaml: robots[0].hyperplanes[0].normal: field required"),
        (_set(["robots", 0, "hyperplanes"], {"normal": [0, 1, 0]}),
         "x.yaml: robots[0].hyperplanes: expected a list (got a mapping)"),
        (_qp("hyperplanes", "manual"),
         "x.yaml: controller.qp.hyperplanes: expected one of: given, auto (got 'manual')"),
        (_qp("safety_angle", 0), "x.yaml: controller.qp.safety_angle: must be greater than 0 (got 0)"),
        (_qp("safety_angle", 90), "x.yaml: controller.qp.safety_angle: must be less than 90 (got 90)"),
        (_qp("safety_angle", "10"), "x.yaml: controller.qp.safety_angle: expected a number (got '10')"),
        (_qp("smoothing", -0.1), "x.yaml: controller.qp.smoothing: must be at least 0 (got -0.1)"),
        (_qp("max_tension", 0), "x.yaml: controller.qp.max_tension: must be greater than 0 (got 0)"),
        (_qp("max_weight_share", 1.5), "x.yaml: controller.qp.max_weight_share: must be at most 1 (got 1.5)"),
        (_qp("max_weight_share", 0), "x.yaml: controller.qp.max_weight_share: must be greater than 0 (got 0)"),
        (_qp("tolerance", 0), "x.yaml: controller.qp.tolerance: must be greater than 0 (got 0)"),
        (_qp("max_iterations", True), "x.yaml: controller.qp.max_iterations: expected a whole number (got true)"),
        (_qp("max_iterations", 2.5), "x.yaml: controller.qp.max_iterations: expected a whole number (got 2.5)"),
        (_qp("max_iterations", 0), "x.yaml: controller.qp.max_iterations: must be at least 1 (got 0)"),
        (_qp("warm", True), "x.yaml: unknown field 'controller.qp.warm'"),
    ],
)
def test_bad_qp_specs_name_the_field(mutate, expected):
    data = qp_dict()
    mutate(data)
    assert error_of(data).startswith(expected)


def test_the_hybrid_physics_without_mujoco_is_one_sentence(monkeypatch, tmp_path):
    import importlib.util

    from cabletrans_cli.inputs import load_config

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *rest: None if name == "mujoco" else real(name, *rest))
    data = seed_dict()
    data["physics"] = "hybrid"
    spec = tmp_path / "x.yaml"
    spec.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError) as info:
        load_config(spec)
    assert str(info.value) == (f"{spec}: physics: hybrid runs on MuJoCo, which is not installed "
                               "(pip install 'cabletrans[hybrid]').")


# -- what is read: regular files of bounded size ------------------------------------------------


def _finishes(call, seconds=10.0):
    """call() in a thread; its InputError message, failing if it hangs or succeeds."""
    import threading

    box = {}

    def work():
        try:
            call()
        except InputError as exc:
            box["message"] = str(exc)

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), "reading hung"
    assert "message" in box, "accepted"
    return box["message"]


def test_the_spec_must_be_a_regular_file_of_bounded_size(tmp_path):
    assert _finishes(lambda: load_spec("/dev/zero")) == "cannot read spec file '/dev/zero': not a regular file"
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    assert _finishes(lambda: load_spec(fifo)).endswith("fifo.yaml': not a regular file")
    big = tmp_path / "big.yaml"
    big.write_text(SEED + "#" * (1 << 20) + "\n")
    assert _finishes(lambda: load_spec(big)).endswith("big.yaml': larger than 1 MB (a spec is a few kB)")


def test_the_csv_reference_must_be_a_regular_file_of_bounded_size(tmp_path):
    def spec_with(file):
        data = seed_dict()
        data["reference"] = {"type": "csv", "file": str(file)}
        return yaml.safe_dump(data)

    assert _finishes(lambda: parse_spec(spec_with("/dev/urandom"), source="x.yaml")) == \
        "x.yaml: reference.file: cannot read '/dev/urandom': not a regular file"
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    assert _finishes(lambda: parse_spec(spec_with(fifo), source="x.yaml")).endswith("fifo.csv': not a regular file")
    big = tmp_path / "big.csv"
    with open(big, "w") as f:
        f.write(HEADER + "\n")
        row = ",0" * 9
        f.writelines(f"{k}{row}\n" for k in range(200_001))
    assert _finishes(lambda: parse_spec(spec_with(big), source="x.yaml")) == \
        "x.yaml: reference.file: big.csv: more than 200000 data rows"


def test_validation_and_the_run_read_a_csv_alike(tmp_path):
    """One CSV reader for validate and for the run: what one accepts the other runs, what one
    refuses it refuses with the same sentence (a byte-order mark, a quoted newline)."""
    from cabletrans_cli.inputs import load_config
    from cabletrans_cli.sim import simulate

    body = f"{HEADER}\n0,0,0,0,0,0,0,0,0,0\n0.5,1,2,3,0,0,0,0,0,0\n"
    spec = csv_spec(tmp_path, body)
    (tmp_path / "traj.csv").write_bytes(b"\xef\xbb\xbf" + body.encode())  # csv_spec wrote it plain
    config = load_config(spec, duration=0.02)
    assert simulate(config, tmp_path / "x.mcap").status.name == "completed"
    quoted = f'{HEADER}\n0,0,0,0,0,0,0,0,0,0\n"0.5\n1",1,2,3,0,0,0,0,0,0\n'  # a newline inside a cell
    with pytest.raises(InputError) as info:
        load_config(csv_spec(tmp_path, quoted))
    assert str(info.value).endswith("reference.file: traj.csv line 3: t is not a number (got '0.5\\n1')")


# -- rigid payloads ----------------------------------------------------------------------------


def rigid_dict():
    data = seed_dict()
    data["payload"].update(type="rigid", inertia=[1e-4, 1e-4, 2e-4], attitude=[0, 0, 90])
    data["robots"][0]["attachment"] = [0.0, 0.05, 0.0]
    data["robots"][1]["attachment"] = [0.0, -0.05, 0.0]
    return data


def test_a_rigid_payload_resolves_its_body_and_hangs_the_robots_from_its_attachment_points():
    config = resolve(parse_spec(yaml.safe_dump(rigid_dict()), source="x.yaml"))
    body = config.payload.rigid
    assert body.inertia == (1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 2e-4)
    assert body.attitude == pytest.approx((0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)))
    assert body.held_attitude == (0.0, 0.0, 0.0, 1.0)  # the reference's payload_attitude: level
    cf1, cf2 = config.robots
    # the payload starts turned 90 deg about z: body +y points along world -x
    assert cf1.attachment == (0.0, 0.05, 0.0)
    point = np.array([-0.05, 0.0, 0.0])
    assert np.allclose(cf1.formation, point - 1.0 * np.array(cf1.cable.direction), atol=1e-12)
    assert np.allclose(cf2.formation, -point - 1.0 * np.array(cf2.cable.direction), atol=1e-12)
    # the attitude loop's default: 5 rad/s, damping 0.7 on each principal moment
    gains = cf1.gains.payload_attitude
    assert gains.kr == pytest.approx((25e-4, 25e-4, 50e-4)) and gains.komega == pytest.approx((7e-4, 7e-4, 14e-4))
    assert resolve(parse_spec(SEED, source="x.yaml")).payload.rigid is None  # the point mass stays the default


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (_drop(["payload", "inertia"]), "x.yaml: payload.inertia: required for a rigid payload"),
        (_set(["payload", "inertia"], [1e-4, 0.0, 1e-4]), "x.yaml: payload.inertia[1]: must be greater than 0 (got 0)"),
        (_set(["payload", "type"], "plate"), "x.yaml: payload.type: expected one of: point, rigid (got 'plate')"),
        (_set(["robots", 0, "attachment"], [0.0, "a", 0.0]), "x.yaml: robots[0].attachment[1]: expected a number"),
    ],
)
def test_bad_rigid_payload_fields_are_named(mutate, expected):
    data = rigid_dict()
    mutate(data)
    assert error_of(data).startswith(expected)


def test_rigid_payload_fields_are_refused_on_a_point_mass():
    data = seed_dict()
    data["payload"]["inertia"] = [1e-4, 1e-4, 2e-4]
    assert error_of(data) == "x.yaml: payload.inertia: only for a rigid payload (payload.type: rigid)"
    data = seed_dict()
    data["robots"][1]["attachment"] = [0.0, 0.0, 0.0]
    assert error_of(data) == "x.yaml: robots[1].attachment: only with a rigid payload (payload.type: rigid)"
    data = seed_dict()
    data["reference"]["payload_attitude"] = [10, 0, 0]
    assert error_of(data) == "x.yaml: reference.payload_attitude: only with a rigid payload (payload.type: rigid)"
    data = seed_dict()
    data["controller"] = {"gains": {"payload_attitude": {"kr": [1e-3] * 3, "komega": [1e-4] * 3}}}
    assert error_of(data) == "x.yaml: controller.gains.payload_attitude: only with a rigid payload (payload.type: rigid)"


@pytest.mark.parametrize(
    "change, target, expected",
    [
        ({"controller": {"implementation": "firmware"}}, "sim", "controller.implementation: a rigid payload runs with the Python controllers only"),
        ({"physics": "hybrid", "ground": {"height": -0.02}, "flight": {"mocap": {"type": "mock"}},
          "controller": {"implementation": "firmware"}}, "sim",
         "controller.implementation: a rigid payload runs with the Python controllers only"),
        ({}, "sitl", "payload.type: rigid: `cabletrans sitl` does not carry a rigid payload yet"),
        ({}, "fly", "payload.type: rigid: `cabletrans fly` does not carry a rigid payload yet"),
    ],
)
def test_what_cannot_carry_a_rigid_payload_yet_says_so(change, target, expected, tmp_path):
    from cabletrans_cli.inputs import Target, load_config

    data = rigid_dict()
    for key, value in change.items():
        data[key] = {**data.get(key, {}), **value} if isinstance(value, dict) else value
    path = tmp_path / "rigid.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError) as info:
        load_config(path, Target(target))
    assert str(info.value).startswith(f"{path}: {expected}")
