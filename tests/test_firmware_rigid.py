"""The firmware's rigid-payload controller (firmware/src: the attitude loop, Eq. (3) in wrench.c
and the QP's moment rows in qp.c) against the Python reference (control/rigid.py,
control/allocation.py) and an independent double-precision solve.

Bounds:
  the QP alone, with moment rows          2e-6 |F| against quadprog on the same problem posed
      independently (the moment rows as equalities on J's kept eigenvectors); rows hold to
      1e-6 N, the force to 1e-7 N + 1e-5 |F| and the moment to 1e-5 N m
  the controller along closed-loop runs   the point mass's (tests/test_firmware.py: mu 1e-6
      |F_d|, thrust and motors 5e-7 N + 5e-7 |value|, q_desired 5e-7, torque 2 kR 5e-7 +
      1e-5 |value|), on every shipped rigid experiment
  closed loop, firmware flying            payload within 1e-5 m and 1e-3 deg of the Python
      run's at every logged sample (measured: 2e-7 m, 5e-5 deg)
"""

import math
from pathlib import Path

import numpy as np
import pytest
import quadprog
import yaml

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import AttitudeGains, Implementation
from cabletrans_cli.control.allocation import Wrench
from cabletrans_cli.control.rigid import attitude_moment
from cabletrans_cli.control.track import PayloadTrack
from cabletrans_cli.control.trajectory import make_trajectory
from cabletrans_cli.controllers import build_controllers
from cabletrans_cli.errors import InputError
from cabletrans_cli.firmware.native import ffi, lib
from cabletrans_cli.inputs import load_config
from cabletrans_cli.log import read_log
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.physics import make_physics
from cabletrans_cli.sim import simulate

from test_firmware import (
    LOOP_FORCE_ABS, LOOP_FORCE_REL, LOOP_MU_REL, LOOP_Q_ABS, LOOP_TORQUE_ABS, LOOP_TORQUE_REL, command_excess,
    excess, on_firmware, seen_by)

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"
RIGID = ["plate_hover_qp.yaml", "plate_figure8_qp.yaml", "bar_hover_baseline.yaml", "bar_hover_qp.yaml"]
QP_REL, QP_FEASIBILITY = 2e-6, 1e-6
LOOP_POSITION, LOOP_ATTITUDE_DEG = 1e-5, 1e-3
MIN_NORM_REL = 2e-6


def rotation(rng):
    q = rng.normal(size=4)
    return tuple(q / np.linalg.norm(q))


def attachments_of(kind, n, rng):
    """Attachment points (m, body frame): around a plate, on a line (no moment about it), or
    anywhere, each off the centre by a random offset."""
    offset = rng.normal(scale=0.05, size=3)
    if kind == "line":  # at least 10 cm apart
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        return [tuple(offset + s * axis) for s in np.linspace(-0.3, 0.3, n) + rng.uniform(-0.1, 0.1, size=n)]
    if kind == "plate":
        return [tuple(offset + 0.25 * np.array([math.cos(a), math.sin(a), 0.0]))
                for a in 2 * math.pi * np.arange(n) / n + rng.uniform(-0.3, 0.3, size=n)]
    return [tuple(offset + rng.uniform(-0.3, 0.3, size=3)) for _ in range(n)]


class RigidProblem:
    """minimise 1/2 sum |mu_i|^2 subject to Eq. (3) about the attachments' centroid (the force,
    and the moment on the directions it can be exerted) and rows g_r . mu_{i_r} <= b_r, with
    the rows placed so that a known point is feasible."""

    def __init__(self, rng, n, kind, rows):
        self.n = n
        wrench = Wrench(attachments_of(kind, n, rng))
        R = np.array(v.quat_to_matrix(rotation(rng))).reshape(3, 3)
        inverse, reach = np.reshape(wrench.inverse, (3, 3)), np.reshape(wrench.range, (3, 3))
        self.arms = [R @ np.array(d) for d in wrench.arms]
        self.arm_inverse = R @ inverse @ R.T
        self.kept = np.linalg.eigh(R @ reach @ R.T)[1][:, -round(np.trace(reach)):]
        self.force = np.array([0.0, 0.0, 0.3]) + rng.normal(scale=0.05, size=3)
        self.moment = R @ reach @ R.T @ rng.normal(scale=0.01, size=3)  # world, about the centroid
        # a feasible point: the minimum-norm one moved along the equality's null space
        A, b = self.equality()
        x0 = np.linalg.lstsq(A, b, rcond=None)[0]
        null = np.linalg.svd(A)[2][A.shape[0]:].T
        feasible = x0 + null @ rng.normal(scale=0.05, size=null.shape[1])
        self.robot = rng.integers(0, n, size=rows)
        self.normal = rng.normal(size=(rows, 3))
        self.bound = np.array([g @ feasible[3 * i : 3 * i + 3] for i, g in zip(self.robot, self.normal)])
        self.bound += rng.uniform(0.0, 0.05, size=rows)

    def equality(self):
        A = np.hstack([np.eye(3)] * self.n)
        moments = np.hstack([np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]]) for d in self.arms])
        return np.vstack([A, self.kept.T @ moments]), np.concatenate([self.force, self.kept.T @ self.moment])

    def double(self):
        A, b = self.equality()
        G = np.zeros((len(self.bound), 3 * self.n))
        for r, (i, g) in enumerate(zip(self.robot, self.normal)):
            G[r, 3 * i : 3 * i + 3] = g
        # quadprog: min 1/2 x^T P x - q^T x subject to C^T x >= c, the first meq equalities
        x = quadprog.solve_qp(np.eye(3 * self.n), np.zeros(3 * self.n), np.vstack([A, -G]).T,
                              np.concatenate([b, -self.bound]), meq=len(b))[0]
        return x.reshape(self.n, 3)

    def c(self):
        qp = ffi.new("ct_qp *")
        qp.team_size, qp.rows, qp.moment = self.n, len(self.bound), 1
        for r in range(qp.rows):
            qp.robot[r] = int(self.robot[r])
            qp.normal[r].x, qp.normal[r].y, qp.normal[r].z = self.normal[r]
            qp.bound[r] = float(self.bound[r])
        qp.force.x, qp.force.y, qp.force.z = self.force
        for i, d in enumerate(self.arms):
            qp.arm[i].x, qp.arm[i].y, qp.arm[i].z = d
        qp.arm_inverse[0:9] = self.arm_inverse.ravel().tolist()
        qp.moment_target.x, qp.moment_target.y, qp.moment_target.z = self.moment
        qp.tolerance, qp.max_iterations = 1e-7, 200
        mu, iterations = ffi.new("ct_vec3[]", self.n), ffi.new("int *")
        status = lib.ct_qp_solve(qp, ffi.NULL, mu, iterations)
        return status, np.array([[m.x, m.y, m.z] for m in mu])


@pytest.mark.parametrize("kind", ["plate", "line", "anywhere"])
def test_the_qp_with_moment_rows_finds_the_double_precision_optimum(kind):
    rng = np.random.default_rng(15)
    worst = 0.0
    for _ in range(200):
        n = int(rng.integers(2 if kind == "line" else 3, lib.CT_RIGID_MAX_ROBOTS + 1))
        problem = RigidProblem(rng, n, kind, rows=int(rng.integers(0, 3 * n)))
        status, mu = problem.c()
        assert status == lib.CT_QP_SOLVED
        expected = problem.double()
        worst = max(worst, excess(expected, mu, QP_REL * np.linalg.norm(problem.force)))
        for i, g, b in zip(problem.robot, problem.normal, problem.bound):
            assert g @ mu[i] - b <= QP_FEASIBILITY
        assert np.abs(mu.sum(axis=0) - problem.force).max() <= 1e-7 + 1e-5 * np.linalg.norm(problem.force)
        exerted = sum(np.cross(d, m) for d, m in zip(problem.arms, mu))
        assert np.abs(problem.kept.T @ (exerted - problem.moment)).max() <= 1e-5
    assert worst <= 1.0, worst


def test_an_infeasible_qp_with_moment_rows_is_reported():
    # two robots on a bar along x: the moment about y needs opposite vertical forces, which a
    # row forbidding robot 0 any downward force and robot 1 any upward one cannot give
    problem = RigidProblem(np.random.default_rng(1), 2, "line", rows=0)
    problem.arms = [np.array([-0.2, 0.0, 0.0]), np.array([0.2, 0.0, 0.0])]
    problem.arm_inverse = np.diag([0.0, 1.0 / 0.08, 1.0 / 0.08])
    problem.force = np.array([0.0, 0.0, 0.0])
    problem.moment = np.array([0.0, 0.05, 0.0])  # needs mu_0 up and mu_1 down
    problem.robot, problem.normal = np.array([0, 1]), np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    problem.bound = np.array([0.0, 0.0])
    status, _ = problem.c()
    assert status == lib.CT_QP_INFEASIBLE


@pytest.mark.parametrize("kind", ["plate", "line", "anywhere"])
def test_the_firmwares_moment_and_min_norm_split_are_the_python_ones(kind):
    """ct_payload_update's attitude loop and min-norm Eq. (3) against control/rigid.py's
    attitude_moment and control.allocation.Wrench, on random poses, rates and references,
    including points on a line off the centre, where the unreachable moment is dropped."""
    rng = np.random.default_rng(3)
    for _ in range(100):
        n = 2 if kind == "line" else 3
        attachments = attachments_of(kind, n, rng)
        inertia = rng.uniform(1e-4, 1e-2, size=3)
        gains = AttitudeGains(tuple(rng.uniform(0.0, 0.05, size=3)), tuple(rng.uniform(0.0, 0.01, size=3)))
        p = ffi.new("ct_params *")
        p.team_size, p.index, p.payload_mass, p.gravity, p.dt, p.cable_length = n, 0, 0.05, 9.81, 0.002, 1.0
        p.mass, p.payload_type, p.allocation = 0.034, lib.CT_PAYLOAD_RIGID, lib.CT_ALLOC_MIN_NORM
        set3(p.payload_inertia, inertia), set3(p.payload_kr, gains.kr), set3(p.payload_komega, gains.komega)
        for i, r in enumerate(attachments):
            set3(p.attachments[i], r)
        attitude, target = rotation(rng), rotation(rng)
        rate, target_rate = rng.normal(scale=0.5, size=3), rng.normal(scale=0.5, size=3)
        acceleration = rng.normal(size=3)
        inp, out, state = ffi.new("ct_input *"), ffi.new("ct_output *"), ffi.new("ct_state *")
        inp.command = lib.CT_COMMAND_TRACK
        inp.attitude.w = 1.0
        set3(inp.position, (0.0, 0.0, 1.0))
        set4(inp.payload_attitude, attitude), set3(inp.payload_body_rate, rate)
        set4(inp.ref_attitude, target), set3(inp.ref_body_rate, target_rate)
        set3(inp.ref_acceleration, acceleration)
        lib.ct_payload_update(p, state, inp, out)
        mu = np.array([[out.mu[i].x, out.mu[i].y, out.mu[i].z] for i in range(n)])
        force = tuple(0.05 * (acceleration + np.array([0.0, 0.0, 9.81])))
        diagonal = (inertia[0], 0.0, 0.0, 0.0, inertia[1], 0.0, 0.0, 0.0, inertia[2])
        moment = attitude_moment(attitude, tuple(rate), target, tuple(target_rate), diagonal, gains)
        expected = np.array(Wrench(attachments).min_norm(force, moment, attitude))
        # float32 resolves the largest force to a few ulps times J's condition (points close
        # together need large forces, resolved no finer)
        assert excess(expected, mu, MIN_NORM_REL * condition(attachments) * np.abs(expected).max()) <= 1.0
        assert excess(force, mu.sum(axis=0), MIN_NORM_REL * np.abs(expected).max()) <= 1.0  # the force is kept


def condition(attachments):
    """The condition number of J = sum |d_i|^2 I - d_i d_i^T on the moments it can exert."""
    arms = Wrench(attachments).arms
    lam = np.linalg.eigvalsh(sum(np.dot(d, d) * np.eye(3) - np.outer(d, d) for d in arms))
    kept = lam[lam > Wrench.RANK_FLOOR * lam.max()]
    return kept.max() / kept.min()


def set3(target, values):
    target.x, target.y, target.z = (float(c) for c in values)


def set4(target, values):
    target.x, target.y, target.z, target.w = (float(c) for c in values)


@pytest.mark.parametrize("name", RIGID)
def test_rigid_controller_matches_python_along_a_closed_loop_run(name):
    """The Python controllers fly the shipped rigid experiment; C instances carried along see
    the same states every tick and must give the same outputs."""
    exp = load_config(EXPERIMENTS / name)
    physics, state = make_physics(exp)
    python, c = build_controllers(exp), build_controllers(on_firmware(exp))
    trajectory = make_trajectory(exp.reference)
    worst: dict[str, float] = {}
    for _ in range(round(2.0 * exp.controller.rate)):
        reference = trajectory(state.t)
        outputs = []
        for i, (py, fw) in enumerate(zip(python, c)):
            seen = seen_by(i, state.payload, state.robots)
            (py_command, py_alloc), (c_command, c_alloc) = py.update(state.t, seen, reference), fw.update(state.t, seen, reference)
            assert py_alloc.status == c_alloc.status == "solved"
            force = v.norm(np.sum(py_alloc.mu, axis=0))
            errors = command_excess(py_command, c_command, LOOP_FORCE_ABS, LOOP_FORCE_REL, LOOP_Q_ABS,
                                    LOOP_TORQUE_ABS, LOOP_TORQUE_REL)
            errors["mu"] = max(excess(py_alloc.mu, c_alloc.mu, LOOP_MU_REL * force),
                               excess(py_command.mu_desired, c_command.mu_desired, LOOP_MU_REL * force))
            for key, e in errors.items():
                worst[key] = max(worst.get(key, 0.0), e)
            outputs.append(py_command.motor_forces)
        state, _ = physics.step(state, outputs, exp.physics_step, exp.control_substeps)
    assert max(worst.values()) <= 1.0, worst


def payload_series(path):
    messages = [m for _, m in read_log(path).messages("/payload/state")]
    position = np.array([m["position"] for m in messages])
    attitude = np.array([m["orientation"] for m in messages])
    return position, attitude


@pytest.mark.parametrize("name", ["plate_figure8_qp.yaml", "bar_hover_baseline.yaml", "bar_hover_qp.yaml"])
def test_the_firmware_flies_a_rigid_payload_as_the_python_controllers_do(name, tmp_path):
    spec = EXPERIMENTS / name
    python = simulate(load_config(spec, duration=4.0), tmp_path / "python.mcap")
    firmware = simulate(load_config(spec, duration=4.0, implementation=Implementation.firmware),
                        tmp_path / "firmware.mcap")
    assert python.status is firmware.status is Outcome.completed
    assert firmware.qp_failures == 0
    assert [c.pair for c in firmware.collisions] == [c.pair for c in python.collisions]
    assert bool(firmware.collisions) == (name == "bar_hover_baseline.yaml")  # min-norm collides, the QP does not
    (p_py, q_py), (p_fw, q_fw) = payload_series(tmp_path / "python.mcap"), payload_series(tmp_path / "firmware.mcap")
    assert len(p_py) == len(p_fw)
    assert np.linalg.norm(p_py - p_fw, axis=1).max() < LOOP_POSITION
    angle = 2.0 * np.degrees(np.arccos(np.clip(np.abs(np.sum(q_py * q_fw, axis=1)), 0.0, 1.0)))
    assert angle.max() < LOOP_ATTITUDE_DEG


def test_the_firmwares_tracker_gets_a_payloads_body_rate_as_the_python_one():
    rate, alpha, dt = (0.3, -0.2, 0.5), 0.6, 0.01
    python, c = PayloadTrack(alpha), ffi.new("ct_track *")
    attitude = (0.0, 0.0, 0.0, 1.0)
    for k in range(40):
        position = (0.01 * k, 0.0, 1.0)
        python.update(position, dt, attitude)
        lib.ct_track_update_pose(c, alpha, position, attitude, dt)
        attitude = v.quat_integrate(attitude, rate, dt)
    assert np.allclose((c.body_rate.x, c.body_rate.y, c.body_rate.z), python.body_rate, atol=1e-5)
    assert np.allclose((c.body_rate.x, c.body_rate.y, c.body_rate.z), rate, atol=1e-4)
    assert np.allclose((c.velocity.x, c.velocity.y, c.velocity.z), python.velocity, atol=1e-5)


def test_the_firmware_refuses_a_rigid_payload_on_more_robots_than_it_holds(tmp_path):
    n = lib.CT_RIGID_MAX_ROBOTS + 1
    data = yaml.safe_load((EXPERIMENTS / "plate_hover_qp.yaml").read_text())
    data["robots"] = [{"name": f"cf{i + 1}",
                       "attachment": [0.15 * math.cos(2 * math.pi * i / n), 0.15 * math.sin(2 * math.pi * i / n), 0.0],
                       "cable": {"length": 1.0, "angles": {"from_vertical": 20, "azimuth": 360.0 * i / n}}}
                      for i in range(n)]
    spec = tmp_path / "plate7.yaml"
    spec.write_text(yaml.safe_dump(data))
    load_config(spec)  # the Python controllers carry it
    with pytest.raises(InputError, match=rf"robots: the firmware carries a rigid payload with at most "
                                         rf"{lib.CT_RIGID_MAX_ROBOTS} robots \(got {n}\)"):
        load_config(spec, implementation=Implementation.firmware)
