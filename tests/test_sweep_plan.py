"""A sweep file into runs: paths, ranges, samples, the team-size ring, and one sentence naming
the axis and value for every bad input."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from cabletrans_cli.errors import InputError
from cabletrans_cli.spec import parse_spec
from cabletrans_cli.sweep import make_plan
from cabletrans_cli.sweep.file import Range
from cabletrans_cli.sweep.paths import PathError, set_path
from cabletrans_cli.sweep.ring import ring_safety_angle

SEED_QP = Path(__file__).resolve().parents[1] / "experiments" / "paper_hover_qp.yaml"


def sweep_file(tmp_path: Path, **fields) -> Path:
    data = {"base": str(SEED_QP), "set": {"duration": 1.0}, **fields}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def spec(run):
    return parse_spec(run.spec_yaml)


def test_grid_is_every_combination_with_the_default_pair_of_allocations(tmp_path):
    plan = make_plan(sweep_file(tmp_path, grid={"payload.mass": [0.01, 0.02], "robots[*].cable.length": {"start": 0.5, "stop": 1.0, "step": 0.25}}))
    assert len(plan.runs) == 2 * 3 * 2
    assert plan.axes["robots[*].cable.length"] == [0.5, 0.75, 1.0]
    assert [r.params["allocation"] for r in plan.runs[:2]] == ["min_norm", "qp"]
    assert len({r.key for r in plan.runs}) == len(plan.runs)
    for run in plan.runs:
        exp = spec(run)
        assert exp.payload.mass == run.params["payload.mass"]
        assert [r.cable.length for r in exp.robots] == [run.params["robots[*].cable.length"]] * 2  # every robot
        assert exp.controller.allocation == run.params["allocation"]
        assert exp.controller.implementation == "python"  # the base spec's
        assert exp.duration == 1.0


def test_one_robot_and_a_firmware_parameter_by_path(tmp_path):
    plan = make_plan(sweep_file(tmp_path, grid={"robots[1].cable.length": [0.8], "controller.firmware.ctrlQp.work": [600]},
                                implementations=["firmware"], allocations=["qp"]))
    (run,) = plan.runs
    exp = spec(run)
    assert [r.cable.length for r in exp.robots] == [1.0, 0.8]
    assert exp.controller.firmware == {"ctrlQp.work": 600}
    assert exp.controller.implementation == "firmware"


def test_the_key_is_the_spec_so_the_same_plan_gives_the_same_keys(tmp_path):
    path = sweep_file(tmp_path, grid={"payload.mass": [0.01, 0.02]})
    assert [r.key for r in make_plan(path).runs] == [r.key for r in make_plan(path).runs]


def test_ranges_include_both_ends():
    assert Range(start=0, stop=1, num=5).values() == [0, 0.25, 0.5, 0.75, 1.0]
    assert Range(start=0.1, stop=0.3, step=0.1).values() == [0.1, 0.2, 0.3]
    assert Range(start=1, stop=1, num=1).values() == [1]


def test_samples_are_drawn_from_their_seed_within_their_bounds(tmp_path):
    samples = {"count": 6, "seed": 3, "fields": {"payload.mass": {"uniform": [0.005, 0.015]},
                                                 "robots[0].cable.length": {"choice": [0.7, 0.9]}}}
    plan = make_plan(sweep_file(tmp_path, samples=samples, allocations=["qp"]))
    masses = [r.params["payload.mass"] for r in plan.runs]
    assert len(plan.runs) == 6 and all(0.005 <= m < 0.015 for m in masses)
    assert len(set(masses)) == 6
    assert {r.params["robots[0].cable.length"] for r in plan.runs} <= {0.7, 0.9}
    assert masses == [r.params["payload.mass"] for r in make_plan(sweep_file(tmp_path, samples=samples, allocations=["qp"])).runs]


def test_noise_seeds_set_the_sensing_seed(tmp_path):
    plan = make_plan(sweep_file(tmp_path, set={"duration": 1.0, "sensing.mocap.noise": [0.001, 0.001, 0.001]}, seeds=3, allocations=["qp"]))
    assert [spec(r).sensing.seed for r in plan.runs] == [0, 1, 2]
    assert all(spec(r).sensing.mocap.noise == (0.001, 0.001, 0.001) for r in plan.runs)


def test_ring_safety_angle_matches_the_spec_docs():
    # docs/spec.md, "Rings of robots": 12.2 deg for 10 robots at 35 deg; two robots keep theta itself
    assert ring_safety_angle(10, 35.0) == pytest.approx(12.2, abs=0.05)
    assert ring_safety_angle(2, 35.0) == pytest.approx(35.0)


def test_team_size_builds_an_even_ring_with_automatic_hyperplanes(tmp_path):
    plan = make_plan(sweep_file(tmp_path, grid={"robots.count": [2, 5], "robots[*].cable.length": [0.7]}, allocations=["qp"]))
    for run, n in zip(plan.runs, (2, 5)):
        exp = spec(run)
        assert [r.name for r in exp.robots] == [f"cf{i + 1}" for i in range(n)]
        assert all(r.hyperplanes == () and r.cable.length == 0.7 for r in exp.robots)
        assert exp.controller.qp.hyperplanes == "auto"
        assert exp.controller.qp.safety_angle == pytest.approx(ring_safety_angle(n, 35.0), abs=1e-5)
        # evenly spaced: every cable 35 deg from vertical, neighbours 360/n apart in azimuth
        azimuths = sorted(math.degrees(math.atan2(-r.cable.direction[1], -r.cable.direction[0])) % 360 for r in exp.robots)
        gaps = [(b - a) % 360 for a, b in zip(azimuths, azimuths[1:] + azimuths[:1])]
        assert gaps == pytest.approx([360 / n] * n)
        assert all(math.degrees(math.acos(-r.cable.direction[2])) == pytest.approx(35.0) for r in exp.robots)


def test_set_path_creates_left_out_sections_and_refuses_missing_robots():
    data = {"robots": [{"name": "a"}]}
    set_path(data, "sensing.mocap.noise", [0.1, 0.1, 0.1])
    assert data["sensing"] == {"mocap": {"noise": [0.1, 0.1, 0.1]}}
    with pytest.raises(PathError, match=r"robots\[2\]: the spec has 1 robots"):
        set_path(data, "robots[2].mass", 0.03)


@pytest.mark.parametrize(
    "fields, says",
    [
        ({"grid": {"payload.mass": [0.01, -1]}}, r"grid payload\.mass = -1: .*paper_hover_qp\.yaml: payload\.mass: must be greater than 0"),
        ({"grid": {"payload.mas": [0.01]}}, r"grid payload\.mas = 0\.01: .*unknown field 'payload\.mas'"),
        ({"grid": {"robots[5].cable.length": [1.0]}}, r"grid robots\[5\]\.cable\.length: robots\[5\]: the spec has 2 robots"),
        ({"grid": {"robots.count": [1]}}, r"grid robots\.count: robots\.count: a team size is a whole number from 2"),
        ({"grid": {"payload.mass": 0.01}}, r"grid payload\.mass: expected a list of values or a range"),
        ({"grid": {"controller.qp.max_weight_share": [0.3]}}, r"grid controller\.qp\.max_weight_share = 0\.3: .*cannot carry the payload"),
        ({"allocations": ["lqr"]}, r"allocations\[0\]: expected one of: min_norm, qp"),
        ({"seeds": 2}, r"seeds: the base spec has no sensing section"),
        ({"samples": {"count": 2, "fields": {"payload.mass": {"uniform": [0.02, 0.01]}}}}, r"samples\.fields payload\.mass\.uniform: low must not exceed high"),
    ],
)
def test_a_bad_sweep_file_names_the_axis_and_value(tmp_path, fields, says):
    with pytest.raises(InputError, match=says):
        make_plan(sweep_file(tmp_path, **fields))
