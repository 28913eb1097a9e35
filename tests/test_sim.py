"""Closed-loop runs of the shipped experiments, checked through the logs they write."""

import math
from pathlib import Path

import numpy as np
import pytest

from cabletrans_cli.log import read_log
from cabletrans_cli.sim import Status, simulate
from cabletrans_cli.spec import load_spec

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


def series(log, topic, field):
    msgs = log.messages(topic)
    return np.array([t / 1e9 for t, _ in msgs]), np.array([m[field] for _, m in msgs])


@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    exp = load_spec(EXPERIMENTS / "paper_hover_baseline.yaml")
    path = tmp_path_factory.mktemp("runs") / "baseline.mcap"
    return exp, simulate(exp, path), read_log(path)


def test_baseline_holds_the_payload_at_the_origin(baseline):
    exp, result, log = baseline
    assert result.status is Status.completed
    t, p0 = series(log, "/payload/state", "position")
    _, ref = series(log, "/payload/reference", "position")
    error = np.linalg.norm(p0 - ref[: len(p0)], axis=1)
    assert t[-1] == pytest.approx(exp.duration, abs=0.02)
    assert error[t >= 5.0].max() < 0.01


def test_baseline_min_norm_puts_both_robots_above_the_payload_and_they_collide(baseline):
    exp, result, log = baseline
    _, p0 = series(log, "/payload/state", "position")
    _, p1 = series(log, "/robots/cf1/state", "position")
    _, p2 = series(log, "/robots/cf2/state", "position")
    for p in (p1, p2):
        cable = p[-1] - p0[-1]
        tilt = math.degrees(math.acos(cable[2] / np.linalg.norm(cable)))
        assert tilt < 2.0  # nearly straight above the payload
    assert np.linalg.norm(p1[-1] - p2[-1]) < exp.collision_distance
    assert result.collisions and result.collisions[0].pair == ("cf1", "cf2")
    events = [m for _, m in log.messages("/events") if m["kind"] == "collision"]
    assert events and events[0]["detail"]["distance"] < exp.collision_distance
    assert events[0]["time"] == pytest.approx(result.collisions[0].time)


def test_baseline_cables_keep_their_length_in_closed_loop(baseline):
    exp, _, log = baseline
    _, p0 = series(log, "/payload/state", "position")
    for robot in exp.robots:
        _, p = series(log, f"/robots/{robot.name}/state", "position")
        assert np.abs(np.linalg.norm(p - p0, axis=1) - robot.cable.length).max() < 1e-6


def test_baseline_hover_thrust_carries_the_whole_team(baseline):
    exp, _, log = baseline
    total = sum(series(log, f"/robots/{r.name}/command", "thrust")[1][-1] for r in exp.robots)
    weight = (exp.payload.mass + sum(r.mass for r in exp.robots)) * exp.gravity
    assert total == pytest.approx(weight, rel=1e-3)


def test_single_crazyflie_tracks_a_one_metre_step(tmp_path):
    exp = load_spec(EXPERIMENTS / "single_cf_step.yaml")
    result = simulate(exp, tmp_path / "step.mcap")
    assert result.status is Status.completed
    t, p = series(read_log(tmp_path / "step.mcap"), "/robots/cf1/state", "position")
    error = np.linalg.norm(p - np.array(exp.reference.position), axis=1)
    assert error[0] == pytest.approx(1.0)
    assert error[t >= 2.0].max() < 0.05
    assert error[t >= 4.0].max() < 0.01
