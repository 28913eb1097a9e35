"""Closed-loop runs of the shipped experiments, checked through the logs they write."""

import math
from pathlib import Path

import numpy as np
import pytest

from cabletrans_cli.log import read_log
from cabletrans_cli.config import AllocationMethod
from cabletrans_cli.inputs import load_config
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.sim import simulate
from specs import config_of

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


def series(log, topic, field):
    msgs = log.messages(topic)
    return np.array([t / 1e9 for t, _ in msgs]), np.array([m[field] for _, m in msgs])


@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    config = load_config(EXPERIMENTS / "paper_hover_baseline.yaml")
    path = tmp_path_factory.mktemp("runs") / "baseline.mcap"
    return config, simulate(config, path), read_log(path)


def test_baseline_holds_the_payload_at_the_origin(baseline):
    config, result, log = baseline
    assert result.status is Outcome.completed
    t, p0 = series(log, "/payload/state", "position")
    _, ref = series(log, "/payload/reference", "position")
    error = np.linalg.norm(p0 - ref[: len(p0)], axis=1)
    assert t[-1] == pytest.approx(config.duration, abs=0.02)
    assert error[t >= 5.0].max() < 0.01


def test_baseline_min_norm_puts_both_robots_above_the_payload_and_they_collide(baseline):
    config, result, log = baseline
    _, p0 = series(log, "/payload/state", "position")
    _, p1 = series(log, "/robots/cf1/state", "position")
    _, p2 = series(log, "/robots/cf2/state", "position")
    for p in (p1, p2):
        cable = p[-1] - p0[-1]
        tilt = math.degrees(math.acos(cable[2] / np.linalg.norm(cable)))
        assert tilt < 2.0  # nearly straight above the payload
    assert np.linalg.norm(p1[-1] - p2[-1]) < config.collision_distance
    assert result.collisions and result.collisions[0].pair == ("cf1", "cf2")
    events = [m for _, m in log.messages("/events") if m["kind"] == "collision"]
    assert events and events[0]["detail"]["distance"] < config.collision_distance
    assert events[0]["time"] == pytest.approx(result.collisions[0].time)


def test_baseline_cables_keep_their_length_in_closed_loop(baseline):
    config, _, log = baseline
    _, p0 = series(log, "/payload/state", "position")
    for robot in config.robots:
        _, p = series(log, f"/robots/{robot.name}/state", "position")
        assert np.abs(np.linalg.norm(p - p0, axis=1) - robot.cable.length).max() < 1e-6


def test_baseline_hover_thrust_carries_the_whole_team(baseline):
    config, _, log = baseline
    total = sum(series(log, f"/robots/{r.name}/command", "thrust")[1][-1] for r in config.robots)
    weight = (config.payload.mass + sum(r.model.mass for r in config.robots)) * config.gravity
    assert total == pytest.approx(weight, rel=1e-3)


def test_single_crazyflie_tracks_a_one_metre_step(tmp_path):
    config = load_config(EXPERIMENTS / "single_cf_step.yaml")
    result = simulate(config, tmp_path / "step.mcap")
    assert result.status is Outcome.completed
    t, p = series(read_log(tmp_path / "step.mcap"), "/robots/cf1/state", "position")
    error = np.linalg.norm(p - np.array(config.reference.position), axis=1)
    assert error[0] == pytest.approx(1.0)
    assert error[t >= 2.0].max() < 0.05
    assert error[t >= 4.0].max() < 0.01


SEED_NORMALS = {"cf1": np.array([0.0194, -0.1091, 0.04]), "cf2": np.array([-0.0194, 0.1091, 0.04])}


@pytest.fixture(scope="module")
def seed_qp(tmp_path_factory):
    config = load_config(EXPERIMENTS / "paper_hover_qp.yaml")
    path = tmp_path_factory.mktemp("runs") / "qp.mcap"
    return config, simulate(config, path), read_log(path)


def test_qp_hover_holds_the_payload_and_keeps_the_robots_apart(seed_qp):
    config, result, log = seed_qp
    assert result.status is Outcome.completed and not result.collisions
    t, p0 = series(log, "/payload/state", "position")
    assert np.linalg.norm(p0[t >= 5.0], axis=1).max() < 0.01
    _, p1 = series(log, "/robots/cf1/state", "position")
    _, p2 = series(log, "/robots/cf2/state", "position")
    assert np.linalg.norm(p1 - p2, axis=1).min() > config.collision_distance
    assert result.min_distance > config.collision_distance
    # the seed's final formation: opposite sides, cables ~20 deg, robots ~0.68 m apart,
    # robot 1 near [-0.06, 0.33, 0.94] relative to the payload
    for p in (p1, p2):
        cable = p[-1] - p0[-1]
        assert math.degrees(math.acos(cable[2] / np.linalg.norm(cable))) == pytest.approx(20.0, abs=1.0)
    assert p1[-1][1] > 0.3 and p2[-1][1] < -0.3
    assert np.linalg.norm(p1[-1] - p2[-1]) == pytest.approx(0.68, abs=0.02)
    assert p1[-1] - p0[-1] == pytest.approx([-0.06, 0.33, 0.94], abs=0.01)


def test_qp_hover_respects_the_hyperplanes_in_every_logged_allocation(seed_qp):
    config, result, log = seed_qp
    assert result.qp_failures == 0
    for robot in config.robots:
        allocations = [m for _, m in log.messages(f"/robots/{robot.name}/allocation")]
        assert allocations and all(a["method"] == "qp" and a["status"] == "solved" for a in allocations)
        for a in allocations:
            mu = np.array(a["mu"])
            for k, name in enumerate(("cf1", "cf2")):
                assert SEED_NORMALS[name] @ mu[k] <= 1e-6
        # the robot applies its own row of the team solution
        commands = [m["mu_desired"] for _, m in log.messages(f"/robots/{robot.name}/command")]
        own = config.robots.index(robot)
        assert np.allclose(commands, [a["mu"][own] for a in allocations])


def test_min_norm_flag_on_the_qp_spec_reproduces_the_baseline_collision(tmp_path):
    config = load_config(EXPERIMENTS / "paper_hover_qp.yaml", allocation=AllocationMethod.min_norm)
    result = simulate(config, tmp_path / "flag.mcap")
    assert result.collisions and result.min_distance < config.collision_distance
    assert read_log(tmp_path / "flag.mcap").metadata["allocation"] == "min_norm"


def test_three_robots_fly_a_figure8_apart_with_automatic_hyperplanes(tmp_path):
    config = load_config(EXPERIMENTS / "three_cf_figure8_qp.yaml")
    result = simulate(config, tmp_path / "f8.mcap")
    assert result.status is Outcome.completed and result.qp_failures == 0
    log = read_log(tmp_path / "f8.mcap")
    positions = [series(log, f"/robots/{r.name}/state", "position")[1] for r in config.robots]
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.linalg.norm(positions[i] - positions[j], axis=1).min() > config.collision_distance
    t, p0 = series(log, "/payload/state", "position")
    _, ref = series(log, "/payload/reference", "position")
    error = np.linalg.norm(p0 - ref[: len(p0)], axis=1)
    assert np.ptp(ref[:, 0]) > 1.0  # the reference really moves
    assert result.rms_error == pytest.approx(math.sqrt(np.mean(error**2)), rel=0.05)
    assert result.rms_error < 0.05
    summary = log.messages("/summary")[0][1]
    assert summary["rms_error_m"] == pytest.approx(result.rms_error)


def ring(n: int, safety_angle: float | None) -> dict:
    """n robots on 1 m cables 35 deg from vertical, evenly spaced, hovering a payload of 5 g
    per robot with automatic hyperplanes, the firmware's controllers."""
    robots = [{"name": f"cf{i + 1}", "cable": {"length": 1.0, "angles": {"from_vertical": 35.0, "azimuth": 360.0 * i / n}}}
              for i in range(n)]
    qp = {"hyperplanes": "auto"} if safety_angle is None else {"hyperplanes": "auto", "safety_angle": safety_angle}
    return {"name": "ring", "duration": 8.0, "payload": {"mass": 0.005 * n}, "robots": robots,
            "controller": {"implementation": "firmware", "allocation": "qp", "qp": qp},
            "reference": {"type": "hover"}}


def test_a_ring_of_ten_hovers_at_the_safety_angle_that_holds_it_and_falls_at_the_default(tmp_path):
    """docs/spec.md, "Rings of robots": the default angle draws the ring in until it falls; the
    angle atan(tan(35 deg) sin(18 deg)) keeps it where it starts."""
    held = math.degrees(math.atan(math.tan(math.radians(35.0)) * math.sin(math.pi / 10)))
    steady = simulate(config_of(ring(10, held)), tmp_path / "held.mcap")
    assert steady.status is Outcome.completed and steady.rms_error < 0.005
    assert steady.min_distance > 0.3 and not steady.collisions
    log = read_log(tmp_path / "held.mcap")
    _, tension = series(log, "/robots/cf1/cable", "tension")
    assert tension.min() > 0.0  # taut throughout
    simulate(config_of(ring(10, None)), tmp_path / "default.mcap")
    _, payload = series(read_log(tmp_path / "default.mcap"), "/payload/state", "position")
    assert payload[:, 2].min() < -0.5  # fallen
