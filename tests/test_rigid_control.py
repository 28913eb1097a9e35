"""The rigid payload's cascade (control/rigid.py) in closed loop on the rigid-body physics
(physics/rigid.py), with the Python controllers: a plate held at a tilted attitude settles where
an independent solution of its QP says, the cascade reduces to the point mass's, and a bar short
against its cables makes min-norm's robots collide while the QP keeps them apart."""

import math
from pathlib import Path

import numpy as np
import pytest

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import AttitudeGains
from cabletrans_cli.control.allocation import MinNorm, QpAllocator, pair_hyperplanes
from cabletrans_cli.control.cascade import PayloadController
from cabletrans_cli.control.interface import Measurement
from cabletrans_cli.control.rigid import RigidPayloadController
from cabletrans_cli.control.trajectory import Hover
from cabletrans_cli.inputs import load_config
from cabletrans_cli.model import CF21
from cabletrans_cli.physics.rigid import RigidTeam
from cabletrans_cli.physics.taut import Team

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"
GRAVITY = 9.81
SAFETY = math.asin(0.1)  # rad, the default for a 0.1 m collision distance on 1 m cables
DT, SUBSTEPS = 0.001, 2  # 1 ms physics steps, 500 Hz controllers


def roll(angle):
    return (math.sin(angle / 2), 0.0, 0.0, math.cos(angle / 2))


class Setup:
    """n robots on 1 m cables, from_vertical (deg) and outward, under a payload whose cables are
    attached evenly on a circle of `radius` in its body xy-plane (a disk's inertia)."""

    def __init__(self, n, radius, mass, from_vertical=35.0):
        self.n, self.mass = n, mass
        self.attachments = [(radius * math.cos(2 * math.pi * i / n), radius * math.sin(2 * math.pi * i / n), 0.0)
                            for i in range(n)]
        self.inertia = (mass * radius**2 / 4, 0, 0, 0, mass * radius**2 / 4, 0, 0, 0, mass * radius**2 / 2)
        s, c = math.sin(math.radians(from_vertical)), math.cos(math.radians(from_vertical))
        self.directions = [(-s * math.cos(2 * math.pi * i / n), -s * math.sin(2 * math.pi * i / n), -c)
                           for i in range(n)]
        self.gains = load_config(EXPERIMENTS / "three_cf_figure8_qp.yaml").robots[0].gains

    def allocator(self, method, attachments):
        if method == "min_norm":
            return MinNorm(self.n, attachments)
        return QpAllocator(self.n, auto_hyperplanes=True, safety_angle=SAFETY, attachments=attachments)

    def rigid(self, method, attitude=v.IDENTITY_QUAT, attachments=None):
        attachments = self.attachments if attachments is None else attachments
        team = RigidTeam([CF21] * self.n, self.mass, self.inertia, attachments, [1.0] * self.n)
        controllers = [
            RigidPayloadController(i, CF21, 1.0, self.mass, self.allocator(method, attachments), self.gains.payload,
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


def closest(state):
    robots = state.robots
    return min(np.linalg.norm(np.subtract(a.position, b.position)) for k, a in enumerate(robots) for b in robots[k + 1:])


def test_a_plate_held_tilted_settles_at_the_qps_own_solution():
    """Three robots hold a 30 g plate rolled 10 deg: its attitude error settles below 1 deg, and
    the settled cable forces are an independent solution of the same QP (Eq. (3) with the weight
    and no moment, the pairs' hyperplanes of the settled cables) to 1e-4 N, the robots hanging
    along them."""
    quadprog = pytest.importorskip("quadprog")
    # the cables start near where the QP's hyperplanes lean them at hover: atan(tan(safety) /
    # sin(60 deg)), 6.6 deg (docs/spec.md, "Rings of robots"), so the formation settles quickly
    plate = Setup(3, 0.15, 0.03, from_vertical=7.0)
    target = roll(math.radians(10.0))
    ticks = fly(*plate.rigid("qp", attitude=target), seconds=8.0)
    state = ticks[-1][0]
    assert attitude_error(ticks[0][0].payload.attitude, target) > 9.0
    assert attitude_error(state.payload.attitude, target) < 1.0
    assert np.linalg.norm(state.payload.position) < 0.005
    assert all(o.allocation.status == "solved" for _, outs, _ in ticks for o in outs)
    assert min(min(f.tensions) for _, _, f in ticks) > 0.0  # taut throughout
    # the cable forces on the payload, averaged over the last swing of the cables as pendulums
    # (2 s: what is left of that swing, a few 1e-4 N, averages out), and the QP solved
    # independently on the settled state
    swing = ticks[-round(2.0 / (DT * SUBSTEPS)):]
    cables = np.mean([[-t * np.array(q) for t, q in zip(f.tensions, s.cable_directions)] for s, _, f in swing], axis=0)
    R = np.array(v.quat_to_matrix(state.payload.attitude)).reshape(3, 3)
    points = [np.array(state.payload.position) + R @ np.array(r) for r in plate.attachments]
    weight = np.array([0.0, 0.0, plate.mass * GRAVITY])
    directions = tuple(tuple((np.array(robot.position) - p) / np.linalg.norm(np.array(robot.position) - p))
                       for robot, p in zip(state.robots, points))
    rows = pair_hyperplanes(directions, tuple(weight), SAFETY)
    n = plate.n
    hat = [np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]) for a in (R @ np.array(r) for r in plate.attachments)]
    A_eq = np.vstack([np.hstack([np.eye(3)] * n), np.hstack(hat)])
    A_ub = np.zeros((len(rows), 3 * n))
    for k, (i, normal) in enumerate(rows):
        A_ub[k, 3 * i : 3 * i + 3] = normal
    solution = quadprog.solve_qp(np.eye(3 * n), np.zeros(3 * n), np.vstack([A_eq, -A_ub]).T,
                                 np.concatenate([weight, np.zeros(3), np.zeros(len(rows))]), meq=6)[0]
    assert np.abs(cables.ravel() - solution).max() <= 1e-4
    assert np.abs(cables.sum(axis=0) - weight).max() <= 1e-4  # and they carry the weight
    # each robot hangs where its cable pulls: along its force, a cable's length from its point
    for robot, p, mu in zip(state.robots, points, solution.reshape(n, 3)):
        assert np.abs(np.array(robot.position) - (p + mu / np.linalg.norm(mu))).max() <= 2e-3


def test_with_every_cable_at_the_centre_the_rigid_cascade_flies_the_point_masss():
    """Attachment points at the centre: the robots and the payload move as the point-mass
    cascade on the point-mass model moves them (1e-6 m over 2 s), with the QP."""
    setup = Setup(3, 0.15, 0.03)
    centre = [(0.0, 0.0, 0.0)] * 3
    rigid = fly(*setup.rigid("qp", attitude=roll(0.2), attachments=centre), seconds=2.0)
    team = Team([CF21] * 3, GRAVITY, setup.mass, [1.0] * 3)
    controllers = [PayloadController(i, CF21, 1.0, setup.mass, setup.allocator("qp", None), setup.gains.payload,
                                     setup.gains.cable, setup.gains.attitude, "reference", GRAVITY, DT * SUBSTEPS)
                   for i in range(3)]
    point = fly(team, team.initial_state((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), setup.directions), controllers, 2.0)
    for (a, _, _), (b, _, _) in zip(rigid, point):
        assert np.abs(np.subtract(a.payload.position, b.payload.position)).max() <= 1e-6
        for ra, rb in zip(a.robots, b.robots):
            assert np.abs(np.subtract(ra.position, rb.position)).max() <= 1e-6


def test_a_bar_short_against_its_cables_min_norm_collides_and_the_qp_keeps_them_apart():
    """Two robots carry a 6 cm bar on 1 m cables: min-norm draws their cables parallel, so the
    robots end as close as the attachment points, inside the collision distance (0.1 m); the QP's
    hyperplanes keep them more than twice that apart, and both hold the bar where it is."""
    bar = Setup(2, 0.03, 0.02)
    distances = {}
    for method in ("min_norm", "qp"):
        ticks = fly(*bar.rigid(method), seconds=4.0)
        distances[method] = min(closest(state) for state, _, _ in ticks)
        assert np.linalg.norm(ticks[-1][0].payload.position) < 0.005
    assert distances["min_norm"] < 0.1
    assert distances["qp"] > 0.2
