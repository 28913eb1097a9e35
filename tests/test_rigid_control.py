"""The rigid payload's cascade (control/rigid.py) in closed loop on the rigid-body physics
(physics/rigid.py), with the Python controllers: the shipped plate experiment settles at its
tilted attitude where an independent solution of its QP says, the cascade reduces to the point
mass's, and the shipped bar experiments: min-norm's robots collide, the QP keeps them apart."""

import math
from pathlib import Path

import numpy as np
import pytest

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import AttitudeGains
from cabletrans_cli.control.allocation import QpAllocator, pair_hyperplanes
from cabletrans_cli.control.cascade import PayloadController
from cabletrans_cli.control.interface import Measurement
from cabletrans_cli.control.rigid import RigidPayloadController
from cabletrans_cli.control.trajectory import Hover
from cabletrans_cli.inputs import load_config
from cabletrans_cli.log import read_log
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.model import CF21
from cabletrans_cli.physics.rigid import RigidTeam
from cabletrans_cli.physics.taut import Team
from cabletrans_cli.report.frames import load_run
from cabletrans_cli.report.metrics import NotAvailable, robot_table, run_metrics
from cabletrans_cli.sim import simulate

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"
GRAVITY = 9.81
SAFETY = math.asin(0.1)  # rad, the default for a 0.1 m collision distance on 1 m cables
DT, SUBSTEPS = 0.001, 2  # 1 ms physics steps, 500 Hz controllers


def roll(angle):
    return (math.sin(angle / 2), 0.0, 0.0, math.cos(angle / 2))


class Setup:
    """n robots on 1 m cables, 35 deg from vertical and outward, under a payload whose cables are
    attached evenly on a circle of `radius` in its body xy-plane (a disk's inertia)."""

    def __init__(self, n, radius, mass):
        self.n, self.mass = n, mass
        self.attachments = [(radius * math.cos(2 * math.pi * i / n), radius * math.sin(2 * math.pi * i / n), 0.0)
                            for i in range(n)]
        self.inertia = (mass * radius**2 / 4, 0, 0, 0, mass * radius**2 / 4, 0, 0, 0, mass * radius**2 / 2)
        s, c = math.sin(math.radians(35.0)), math.cos(math.radians(35.0))
        self.directions = [(-s * math.cos(2 * math.pi * i / n), -s * math.sin(2 * math.pi * i / n), -c)
                           for i in range(n)]
        self.gains = load_config(EXPERIMENTS / "three_cf_figure8_qp.yaml").robots[0].gains

    def allocator(self, attachments):
        return QpAllocator(self.n, auto_hyperplanes=True, safety_angle=SAFETY, attachments=attachments)

    def rigid(self, attitude, attachments):
        team = RigidTeam([CF21] * self.n, self.mass, self.inertia, attachments, [1.0] * self.n)
        controllers = [
            RigidPayloadController(i, CF21, 1.0, self.mass, self.allocator(attachments), self.gains.payload,
                                   self.gains.cable, self.gains.attitude, "reference", GRAVITY, DT * SUBSTEPS,
                                   attachment=attachments[i], inertia=self.inertia, attitude=attitude,
                                   payload_attitude_gains=AttitudeGains((0.004,) * 3, (0.0012,) * 3))
            for i in range(self.n)]
        return team, team.initial_state((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.directions), controllers


def fly(team, state, controllers, seconds):
    """Closed loop at hover over the origin; every control tick's (state, outputs, forces)."""
    reference = Hover((0.0, 0.0, 0.0))(0.0)
    ticks = []
    for _ in range(round(seconds / (DT * SUBSTEPS))):
        positions = tuple(r.position for r in state.robots)
        outputs = [c.update(state.t, Measurement(state.robots[i], state.payload, positions), reference)
                   for i, c in enumerate(controllers)]
        state, forces = team.step(state, [o.command.motor_forces for o in outputs], DT, SUBSTEPS)
        ticks.append((state, outputs, forces))
    return ticks


def attitude_error(attitude, target):
    R, Rr = (np.array(v.quat_to_matrix(q)).reshape(3, 3) for q in (attitude, target))
    return math.degrees(math.acos(min(1.0, (np.trace(Rr.T @ R) - 1.0) / 2.0)))


def series(log, topic, field):
    return np.array([m[field] for _, m in log.messages(topic)])


def test_the_plate_held_tilted_settles_at_the_qps_own_solution(tmp_path):
    """experiments/plate_hover_qp.yaml: three robots hold a 30 g plate rolled 10 deg. Its attitude
    error settles below 1 deg, and the settled cable forces are an independent solution of the
    same QP (Eq. (3) with the weight and no moment, the pairs' hyperplanes of the settled cables)
    to 1e-4 N, the robots hanging along them."""
    quadprog = pytest.importorskip("quadprog")
    config = load_config(EXPERIMENTS / "plate_hover_qp.yaml", duration=8.0)
    result = simulate(config, tmp_path / "plate.mcap")
    assert result.status is Outcome.completed and result.qp_failures == 0 and not result.collisions
    log = read_log(tmp_path / "plate.mcap")
    target = config.payload.rigid.held_attitude
    attitudes = series(log, "/payload/state", "orientation")
    assert attitude_error(attitudes[0], target) > 9.0
    assert attitude_error(attitudes[-1], target) < 1.0
    assert np.linalg.norm(series(log, "/payload/state", "position")[-1]) < 0.005
    names = config.robot_names
    tensions = np.array([series(log, f"/robots/{r}/cable", "tension") for r in names])  # robot, sample
    assert tensions.min() > 0.0  # taut throughout
    # the cable forces on the payload, averaged over the last swing of the cables as pendulums
    # (2 s at the log's 100 Hz: what is left of that swing, a few 1e-4 N, averages out), and the
    # QP solved independently on the settled state
    swing = slice(-round(2.0 * config.log_rate), None)
    positions = series(log, "/payload/state", "position")
    robots = np.array([series(log, f"/robots/{r}/state", "position") for r in names])
    R = np.array(v.quat_to_matrix(tuple(attitudes[-1]))).reshape(3, 3)
    p0 = series(log, "/payload/state", "position")[-1]
    points = [p0 + R @ np.array(r.attachment) for r in config.robots]
    cables = []
    for i, r in enumerate(config.robots):
        pulls = []
        for k in range(len(tensions[i]))[swing]:
            Rk = np.array(v.quat_to_matrix(tuple(attitudes[k]))).reshape(3, 3)
            point = positions[k] + Rk @ np.array(r.attachment)
            q = (point - robots[i, k]) / np.linalg.norm(point - robots[i, k])  # robot -> attachment
            pulls.append(-tensions[i, k] * q)
        cables.append(np.mean(pulls, axis=0))
    cables = np.array(cables)
    weight = np.array([0.0, 0.0, config.payload.mass * config.gravity])
    directions = tuple(tuple((robots[i, -1] - p) / np.linalg.norm(robots[i, -1] - p)) for i, p in enumerate(points))
    rows = pair_hyperplanes(directions, tuple(weight), config.controller.qp.safety_angle)
    n = len(names)
    hat = [np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
           for a in (R @ np.array(r.attachment) for r in config.robots)]
    A_eq = np.vstack([np.hstack([np.eye(3)] * n), np.hstack(hat)])
    A_ub = np.zeros((len(rows), 3 * n))
    for k, (i, normal) in enumerate(rows):
        A_ub[k, 3 * i : 3 * i + 3] = normal
    solution = quadprog.solve_qp(np.eye(3 * n), np.zeros(3 * n), np.vstack([A_eq, -A_ub]).T,
                                 np.concatenate([weight, np.zeros(3), np.zeros(len(rows))]), meq=6)[0]
    assert np.abs(cables.ravel() - solution).max() <= 1e-4
    assert np.abs(cables.sum(axis=0) - weight).max() <= 1e-4  # and they carry the weight
    # each robot hangs where its cable pulls: along its force, a cable's length from its point
    for i, (p, mu) in enumerate(zip(points, solution.reshape(n, 3))):
        assert np.abs(robots[i, -1] - (p + mu / np.linalg.norm(mu))).max() <= 2e-3


def test_with_every_cable_at_the_centre_the_rigid_cascade_flies_the_point_masss():
    """Attachment points at the centre: the robots and the payload move as the point-mass
    cascade on the point-mass model moves them (1e-6 m over 2 s), with the QP."""
    setup = Setup(3, 0.15, 0.03)
    centre = [(0.0, 0.0, 0.0)] * 3
    rigid = fly(*setup.rigid(roll(0.2), centre), seconds=2.0)
    team = Team([CF21] * 3, GRAVITY, setup.mass, [1.0] * 3)
    controllers = [PayloadController(i, CF21, 1.0, setup.mass, setup.allocator(None), setup.gains.payload,
                                     setup.gains.cable, setup.gains.attitude, "reference", GRAVITY, DT * SUBSTEPS)
                   for i in range(3)]
    point = fly(team, team.initial_state((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), setup.directions), controllers, 2.0)
    for (a, _, _), (b, _, _) in zip(rigid, point):
        assert np.abs(np.subtract(a.payload.position, b.payload.position)).max() <= 1e-6
        for ra, rb in zip(a.robots, b.robots):
            assert np.abs(np.subtract(ra.position, rb.position)).max() <= 1e-6


@pytest.mark.parametrize("kind", ["baseline", "qp"])
def test_a_bar_short_against_its_cables_min_norm_collides_and_the_qp_keeps_them_apart(kind, tmp_path):
    """experiments/bar_hover_*.yaml: two robots carry a 6 cm bar on 1 m cables. Min-norm draws
    their cables parallel, so the robots end as close as the attachment points, inside the
    collision distance (0.1 m); the QP's hyperplanes keep them more than twice that apart. Both
    hold the bar where it is."""
    config = load_config(EXPERIMENTS / f"bar_hover_{kind}.yaml", duration=4.0)
    result = simulate(config, tmp_path / "bar.mcap")
    assert result.status is Outcome.completed and result.final_payload_error < 0.005
    if kind == "baseline":
        assert result.collisions and result.min_distance < 0.1
    else:
        assert not result.collisions and result.min_distance > 0.2 and result.qp_failures == 0


def test_the_report_measures_a_rigid_payloads_attitude_and_its_cables_from_their_points(tmp_path):
    """The plate's attitude error (from 10 deg at the start), and its cables' angles from their
    attachment points: about the QP's 6.6 deg lean; from the plate's centre they would look
    more than 10 deg out. A point mass has no attitude error to report."""
    config = load_config(EXPERIMENTS / "plate_hover_qp.yaml", duration=6.0)
    simulate(config, tmp_path / "plate.mcap")
    metrics = run_metrics(load_run(tmp_path / "plate.mcap"), settle=4.0)
    assert metrics["attitude_error_final_deg"] < 1.0
    assert metrics["attitude_error_final_deg"] <= metrics["attitude_error_settled_deg"] < 10.0
    assert 5.5 < metrics["cable_angle_settled_deg"] < 8.0
    # the plate's corners share its weight: a third each, together all of it
    shares = robot_table(load_run(tmp_path / "plate.mcap"), settle=4.0)["load_share_max_pct"]
    assert sum(shares) == pytest.approx(100.0, abs=0.5) and max(shares) == pytest.approx(100 / 3, abs=1.0)
    assert metrics["load_share_max_pct"] == pytest.approx(max(shares))
    point = load_config(EXPERIMENTS / "paper_hover_qp.yaml", duration=0.5)
    simulate(point, tmp_path / "point.mcap")
    assert isinstance(run_metrics(load_run(tmp_path / "point.mcap"))["attitude_error_final_deg"], NotAvailable)


def test_the_plate_flies_alike_on_mujoco_and_on_the_taut_model(tmp_path):
    """The hybrid physics (MuJoCo: the cables tendons from the robots to sites at the
    attachment points, the plate a free body with its inertia) against the exact taut model,
    the same closed loop for 4 s: the payload, its attitude and the robots agree to 1 mm and
    0.1 deg."""
    pytest.importorskip("mujoco")
    from dataclasses import replace

    from cabletrans_cli.config import PhysicsModel

    taut = load_config(EXPERIMENTS / "plate_hover_qp.yaml", duration=4.0)
    runs = {}
    for name, config in (("taut", taut), ("hybrid", replace(taut, physics=PhysicsModel.hybrid))):
        simulate(config, tmp_path / f"{name}.mcap")
        log = read_log(tmp_path / f"{name}.mcap")
        runs[name] = (series(log, "/payload/state", "position"), series(log, "/payload/state", "orientation"),
                      [series(log, f"/robots/{r}/state", "position") for r in taut.robot_names])
    (p_a, q_a, r_a), (p_b, q_b, r_b) = runs["taut"], runs["hybrid"]
    assert p_a.shape == p_b.shape and np.abs(p_a - p_b).max() <= 1e-3
    assert max(attitude_error(a, b) for a, b in zip(q_a, q_b)) <= 0.1
    assert max(np.abs(a - b).max() for a, b in zip(r_a, r_b)) <= 1e-3


def test_the_plate_follows_an_attitude_that_turns(tmp_path):
    """reference.payload_rotation: the tilted plate's attitude reference turns about the vertical
    at 10 deg/s; the plate turns with it (60 deg in 6 s), a few degrees behind, its robots going
    round with it apart."""
    import yaml

    data = yaml.safe_load((EXPERIMENTS / "plate_hover_qp.yaml").read_text())
    data["duration"] = 6.0
    data["reference"]["payload_rotation"] = [0, 0, 10]
    path = tmp_path / "turn.yaml"
    path.write_text(yaml.safe_dump(data))
    config = load_config(path)
    assert config.payload.rigid.held_rate == pytest.approx(
        v.mat_t_vec(v.quat_to_matrix(config.payload.rigid.held_attitude), (0.0, 0.0, math.radians(10.0))))
    result = simulate(config, tmp_path / "turn.mcap")
    assert result.status is Outcome.completed and not result.collisions and result.qp_failures == 0
    q = series(read_log(tmp_path / "turn.mcap"), "/payload/state", "orientation")[-1]
    x, y, z, w = q
    yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    assert 54.0 < yaw < 60.5
    metrics = run_metrics(load_run(tmp_path / "turn.mcap"), settle=3.0)
    assert metrics["attitude_error_final_deg"] < 5.0


def test_a_robots_tracker_gets_a_steadily_turning_payloads_body_rate_from_its_attitudes():
    """Attitudes received every 10 ms of a body turning at a steady body rate: the tracker's
    rate is that rate from the second frame on, filtered or not."""
    from cabletrans_cli.control.track import PayloadTrack

    rate, start = (0.4, -0.3, 1.2), v.quat_from_euler(0.2, -0.1, 0.5)
    for alpha in (0.0, 0.7):
        track = PayloadTrack(alpha)
        for k in range(5):
            track.update((0.0, 0.0, 0.0), 0.01, v.quat_integrate(start, rate, 0.01 * k) if k else start)
            if k >= 1:
                assert np.abs(np.subtract(track.body_rate, rate)).max() <= 1e-9


def test_the_plate_hovers_on_what_its_robots_sense(tmp_path):
    """Sensing: each robot gets the plate's pose from motion capture at 100 Hz (1 mm of position
    noise, 0.3 deg of attitude noise, 5 ms late) and tracks its velocity and body rate from it;
    the tilted plate still settles within 1 deg and 5 mm."""
    import yaml

    data = yaml.safe_load((EXPERIMENTS / "plate_hover_qp.yaml").read_text())
    data["duration"] = 6.0
    data["sensing"] = {"mocap": {"rate": 100, "noise": [0.001] * 3, "attitude_noise": 0.005, "latency": 0.005}}
    path = tmp_path / "sensed.yaml"
    path.write_text(yaml.safe_dump(data))
    result = simulate(load_config(path), tmp_path / "sensed.mcap")
    assert result.status is Outcome.completed and not result.collisions and result.qp_failures == 0
    assert result.final_payload_error < 0.005
    metrics = run_metrics(load_run(tmp_path / "sensed.mcap"), settle=4.0)
    assert metrics["attitude_error_final_deg"] < 1.0
