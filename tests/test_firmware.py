"""Firmware equivalence: the C controller (firmware/, float32) against the Python reference.

The C code receives every input rounded to float32 and computes in float32 (eps = 2^-23 =
1.2e-7 relative, so one ulp of 0.5 N is 6e-8 N); the Python reference gets the same states in
double. Every bound is per component, |c - python| <= absolute + relative |python|; "worst"
is the largest difference seen as a fraction of its bound, in this module's cases and, for the
random states, over 2700 more random experiments run while setting the bounds.

Random team states (2-10 robots, cables 0.5-1.5 m, tilted robots, body rates, references with
accelerations; min_norm, qp with the seed's hyperplanes, qp with auto hyperplanes; all three
payload_acceleration modes; three ticks so that integrals, smoothing and the estimated
acceleration have a history):
  mu (whole team), mu_desired  2e-7 N + 3e-6 |F_d|      worst 0.18 here, 0.47 overall
      F_d is the payload force. The allocation is homogeneous in F_d, and float32 rows and
      projections through up to 27 active rows cost some ten ulps of |F_d|. The absolute part
      is twice the firmware QP's stopping tolerance (1e-7 N, the least ctrlQp.tol takes): rows may
      be violated by that much. The Python QP runs at tolerance 1e-9 here, so the reference
      itself is exact to well below either part.
  thrust, motor_forces         1e-5 N + 1e-5 |value|    worst 0.09 here, 0.61 overall
      The relative part is ~80 ulps. The absolute part covers differences of nearly equal
      float32 inputs: p_ref - p times the gains and above all the estimated acceleration,
      m (v - v_last) / dt ~ 0.034 kg * 1.2e-7 m/s / 0.002 s = 2e-6 N at 1 m/s.
  q_desired (both w >= 0)      3e-5                     worst 0.09 here, 0.49 overall
      An attitude angle of 6e-5 rad: the desired attitude follows u / |u|.
  torque                       2 kR 3e-5 + 1e-5 |value| worst 0.06 here, 0.17 overall
      tau = -kR e_R - kOmega Omega + Omega x J Omega: kR (0.01 N m/rad) times the attitude
      angle allowed above (6e-7 N m), plus the rounding of the rate terms.
  The worst cases overall are all qp with auto hyperplanes, teams of 7-10 sharing a payload
  force of a few 0.01 N. Three kinds of robot state are ill-conditioned in both
  implementations and are compared on mu only (the rest must be finite and they must stay
  rare, <= 15 %): a robot carrying less than half an even share (|mu_i| < |F_d| / 2n: the
  desired cable direction -mu_i / |mu_i| turns by |d mu| / |mu_i|, and at mu_i -> 0 it is
  rounding noise in double as in float32); a payload force below a quarter of the payload's
  weight (nearly slack cables, so every mu_i is small); a desired force within 11.5 deg of
  horizontal along the heading (|b3 x heading| < 0.2: the heading construction divides by it).

States along closed-loop runs (paper_hover_qp, three_cf_figure8_qp: near hover, torques of
~1e-5 N m) and the single-robot controller on random states:
  mu, mu_desired               1e-6 |F_d|                 worst 0.16
  thrust, motor_forces         5e-7 N + 5e-7 |value|      worst 0.19 (~3 ulps)
  q_desired                    5e-7                       worst 0.31
  torque                       2 kR 5e-7 + 1e-5 |value|   worst 0.32
      = 1e-8 N m + 1e-5 |value|, the same derivation as above.

The allocation QP alone (ct_qp_solve) against double precision: SLSQP (ftol 1e-14) and OSQP
(eps 1e-10, polished), which must agree with each other to 2e-7 |F|:
  solution                     2e-6 |F|                   worst 0.12 here, 0.31 over 2000
  constraints hold to 1e-6 N, evaluated in float32 on the float32 problem and in double on
  the double problem, both at the returned float values.
On arbitrary hyperplanes (feasible or not, some solvable only with cable forces far above |F|)
a solved answer holds every row to 1e-6 N and sum mu_i = F to 1e-7 N + 1e-5 |F| (the payload
gets its force to 10 ppm), and no infeasible problem comes back solved.
"""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import osqp
import pytest
import scipy.sparse as sparse
import yaml
from scipy.optimize import linprog, minimize

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import Implementation, resolve
from cabletrans_cli.control.allocation import TENSION_BOUND, TENSION_DIRECTIONS, make_allocator, pair_hyperplanes
from cabletrans_cli.control.interface import Measurement
from cabletrans_cli.control.trajectory import Reference, make_trajectory
from cabletrans_cli.controllers import build_controllers
from cabletrans_cli.physics import Team
from cabletrans_cli.firmware.controllers import FirmwareLeeController, FirmwarePayloadController
from cabletrans_cli.firmware.native import ffi, lib
from cabletrans_cli.firmware.params import parameters
from cabletrans_cli.firmware.table import load_table
from cabletrans_cli.inputs import load_config
from cabletrans_cli.log import read_log
from cabletrans_cli.outcome import Outcome
from cabletrans_cli.sim import simulate
from cabletrans_cli.spec import parse_spec
from cabletrans_cli.state import PayloadState, RobotState

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"
SEED_NORMAL = np.array((0.0194, -0.1091, 0.04))  # the seed's n1, for the robot at azimuth 90 deg
KR = 0.01  # N m/rad, the default attitude gain every experiment here uses

# random states (see the module docstring)
MU_ABS, MU_REL = 2e-7, 3e-6
FORCE_ABS, FORCE_REL = 1e-5, 1e-5
Q_ABS = 3e-5
TORQUE_ABS, TORQUE_REL = 2.0 * KR * Q_ABS, 1e-5
MIN_SHARE = 0.5  # of an even split
MIN_WEIGHT_SHARE = 0.25  # |F_d| / (m0 g)
MIN_HEADING = 0.2  # |b3 x heading|
# closed-loop states
LOOP_MU_REL = 1e-6
LOOP_FORCE_ABS, LOOP_FORCE_REL = 5e-7, 5e-7
LOOP_Q_ABS = 5e-7
LOOP_TORQUE_ABS, LOOP_TORQUE_REL = 2.0 * KR * LOOP_Q_ABS, 1e-5
# the QP alone
QP_REL = 2e-6
QP_REFERENCES_REL = 2e-7
QP_FEASIBILITY = 1e-6  # N
QP_EQUALITY_ABS, QP_EQUALITY_REL = 1e-7, 1e-5  # |sum mu_i - F| on arbitrary problems


# ---------------------------------------------------------------------------------------------
# comparison


def excess(reference, value, absolute, relative=0.0):
    """Largest |value - reference| in units of the bound absolute + relative |reference|."""
    reference = np.atleast_1d(np.asarray(reference, dtype=float))
    value = np.atleast_1d(np.asarray(value, dtype=float))
    assert np.all(np.isfinite(value))
    return float(np.max(np.abs(value - reference) / (absolute + relative * np.abs(reference))))


def quaternion_excess(reference, value, absolute):
    # both are normalised to w >= 0; at w ~ 0 rounding may still pick opposite signs
    return min(excess(reference, value, absolute), excess(reference, -np.asarray(value), absolute))


def command_excess(py, c, force_abs, force_rel, q_abs, torque_abs, torque_rel):
    return {
        "thrust": excess(py.thrust, c.thrust, force_abs, force_rel),
        "motor_forces": excess(py.motor_forces, c.motor_forces, force_abs, force_rel),
        "q_desired": quaternion_excess(py.q_desired, c.q_desired, q_abs),
        "torque": excess(py.torque, c.torque, torque_abs, torque_rel),
    }


def heading_conditioning(command, yaw):
    """|b3 x heading| of the reference's desired attitude: how well the yaw pins it down."""
    r = v.quat_to_matrix(command.q_desired)
    return v.norm(v.cross((r[2], r[5], r[8]), (math.cos(yaw), math.sin(yaw), 0.0)))


# ---------------------------------------------------------------------------------------------
# random experiments and states


def rotate_z(angle, vector):
    c, s = math.cos(angle), math.sin(angle)
    return [float(c * vector[0] - s * vector[1]), float(s * vector[0] + c * vector[1]), float(vector[2])]


def payload_experiment(rng, n, allocation, hyperplanes, acceleration, payload_mass=None, **qp):
    """A team of n with random masses, cable lengths and integral gains; robots spread in azimuth.

    hyperplanes: "none", "seed" (the seed's n1 turned to each robot's azimuth, random offsets
    that loosen it a little), "auto" or "seed+auto". Returns the experiment and the robots'
    nominal azimuths around the payload.
    """
    azimuths = rng.uniform(0.0, 2.0 * math.pi) + 2.0 * math.pi * np.arange(n) / n
    robots = []
    for i, azimuth in enumerate(azimuths):
        robot = {
            "name": f"cf{i + 1}",
            "mass": float(rng.uniform(0.03, 0.04)),
            "cable": {"length": float(rng.uniform(0.5, 1.5))},
        }
        if hyperplanes.startswith("seed"):
            normal = rotate_z(azimuth - math.pi / 2, SEED_NORMAL)
            robot["hyperplanes"] = [{"normal": normal, "offset": float(rng.uniform(-0.002, 0.0))}]
        robots.append(robot)
    # a tight reference QP, so the comparison measures the firmware and not OSQP's tolerance
    qp = {"tolerance": 1e-9, "max_iterations": 20000, **qp}
    if hyperplanes.endswith("auto"):
        qp["hyperplanes"] = "auto"
        qp.setdefault("safety_angle", float(rng.uniform(5.0, 20.0)))
    ki = [float(k) for k in rng.uniform(0.0, 2.0, 3)]
    data = {
        "name": "random_team",
        "payload": {"mass": float(rng.uniform(0.005, 0.03)) if payload_mass is None else payload_mass},
        "robots": robots,
        "controller": {
            "allocation": allocation,
            "payload_acceleration": acceleration,
            "gains": {"payload": {"ki": ki}},
            "qp": qp,
        },
        "reference": {"type": "hover", "position": [0, 0, 0]},
    }
    return resolve(parse_spec(yaml.safe_dump(data))), azimuths


def random_attitude(rng, max_angle=0.6):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(0.0, max_angle)
    return tuple(float(c) for c in (*(axis * math.sin(angle / 2)), math.cos(angle / 2)))


def vec(a):
    return tuple(float(c) for c in a)


def random_payload_state(rng, exp, azimuths):
    """Payload, robots on taut cables (their velocities keep the cable lengths) and a reference."""
    n = len(exp.robots)
    p0 = rng.uniform(-1.0, 1.0, 3)
    v0 = rng.normal(scale=0.5, size=3)
    tilt = rng.uniform(0.3, 0.8)
    robots = []
    for robot, azimuth in zip(exp.robots, azimuths):
        a = azimuth + rng.uniform(-0.3, 0.3) * 2.0 * math.pi / n
        t = tilt + rng.uniform(-0.1, 0.1)
        cable = robot.cable.length * np.array(
            [math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)]
        )
        velocity = v0 + np.cross(rng.normal(size=3), cable)
        robots.append(
            RobotState(
                vec(p0 + cable), vec(velocity), random_attitude(rng), vec(rng.normal(scale=2.0, size=3))
            )
        )
    # tracking errors of centimetres and decimetres per second keep the payload force near its weight
    reference = Reference(
        vec(p0 + rng.normal(scale=0.05, size=3)),
        vec(v0 + rng.normal(scale=0.1, size=3)),
        vec(rng.normal(scale=1.0, size=3)),
        float(rng.uniform(-math.pi, math.pi)),
    )
    return PayloadState(vec(p0), vec(v0)), tuple(robots), reference


def a_tick_later(rng, state, dt):
    """Everything moved on by its velocity; the payload accelerated a little."""
    payload, robots, reference = state
    payload = PayloadState(
        vec(np.add(payload.position, dt * np.array(payload.velocity))),
        vec(np.add(payload.velocity, dt * rng.normal(size=3))),
    )
    robots = tuple(r._replace(position=vec(np.add(r.position, dt * np.array(r.velocity)))) for r in robots)
    return payload, robots, reference


def on_firmware(config):
    """The same config on the C firmware, at the tightest QP tolerance the firmware takes (its
    float32 forces resolve no finer; a spec below it is refused by validate), every solve run
    to its end against the Python optimum (the per-tick work bound is tested on its own)."""
    floor = load_table().param("ctrlQp.tol").minimum
    qp = replace(config.controller.qp, tolerance=max(config.controller.qp.tolerance, floor))
    named = (*config.controller.firmware_params, ("ctrlQp.work", 0))
    controller = replace(config.controller, implementation=Implementation.firmware, qp=qp, firmware_params=named)
    return replace(config, controller=controller)


def controller_pair(config):
    """(Python, C) controllers, one instance per robot each, built as the simulator builds them."""
    assert max(config.robots[0].gains.attitude.kr) == KR  # the torque bounds assume it
    return build_controllers(config), build_controllers(on_firmware(config))


def seen_by(i, payload, robots):
    """What robot i's controller measures."""
    return Measurement(robots[i], payload, tuple(r.position for r in robots))


def update(controller, i, payload, robots, reference):
    return controller.update(0.0, seen_by(i, payload, robots), reference)


# ---------------------------------------------------------------------------------------------
# 1. the controller on random states

ALLOCATIONS = [("min_norm", "none"), ("qp", "seed"), ("qp", "auto")]
ACCELERATIONS = ["reference", "zero", "estimated"]


@pytest.mark.parametrize("acceleration", ACCELERATIONS)
@pytest.mark.parametrize("allocation,hyperplanes", ALLOCATIONS)
def test_payload_controller_matches_python_on_random_states(allocation, hyperplanes, acceleration):
    rng = np.random.default_rng(
        1000 + 10 * ALLOCATIONS.index((allocation, hyperplanes)) + ACCELERATIONS.index(acceleration)
    )
    worst: dict[str, float] = {}
    compared = excluded = 0
    for trial in range(18):
        n = 2 + trial % 9
        qp = {"smoothing": float(rng.uniform(0.1, 2.0))} if allocation == "qp" and trial % 3 == 0 else {}
        exp, azimuths = payload_experiment(rng, n, allocation, hyperplanes, acceleration, **qp)
        python, c = controller_pair(exp)
        state = random_payload_state(rng, exp, azimuths)
        # three ticks: the estimated acceleration, integrals and smoothing need a history
        for tick in range(3):
            if tick:
                state = a_tick_later(rng, state, exp.controller.period)
            for i in range(n):
                py_command, py_alloc = update(python[i], i, *state)
                c_command, c_alloc = update(c[i], i, *state)
                assert py_alloc.status == c_alloc.status == "solved"
                force = v.norm(np.sum(py_alloc.mu, axis=0))
                bound = MU_ABS + MU_REL * force
                mu = max(
                    excess(py_alloc.mu, c_alloc.mu, bound),
                    excess(py_command.mu_desired, c_command.mu_desired, bound),
                )
                worst["mu"] = max(worst.get("mu", 0.0), mu)
                share = v.norm(py_alloc.mu[i]) * n / force
                slack = force < MIN_WEIGHT_SHARE * exp.payload.mass * exp.gravity
                if slack or share < MIN_SHARE or heading_conditioning(py_command, state[2].yaw) < MIN_HEADING:
                    excluded += 1
                    assert np.all(
                        np.isfinite(
                            [
                                c_command.thrust,
                                *c_command.torque,
                                *c_command.motor_forces,
                                *c_command.q_desired,
                            ]
                        )
                    )
                    continue
                compared += 1
                for key, e in command_excess(
                    py_command, c_command, FORCE_ABS, FORCE_REL, Q_ABS, TORQUE_ABS, TORQUE_REL
                ).items():
                    worst[key] = max(worst.get(key, 0.0), e)
    assert worst and max(worst.values()) <= 1.0, worst
    assert excluded <= 0.15 * (compared + excluded), (excluded, compared)


def test_single_robot_controller_matches_python_on_random_states():
    rng = np.random.default_rng(7)
    worst: dict[str, float] = {}
    for trial in range(30):
        n = 1 + trial % 3
        robots = [
            {
                "name": f"cf{i + 1}",
                "mass": float(rng.uniform(0.03, 0.04)),
                "position": vec(rng.uniform(-1, 1, 3)),
            }
            for i in range(n)
        ]
        data = {
            "name": "random_single",
            "robots": robots,
            "controller": {"gains": {"position": {"ki": [float(k) for k in rng.uniform(0.0, 2.0, 3)]}}},
            "reference": {"type": "hover", "position": [0, 0, 1]},
        }
        exp = resolve(parse_spec(yaml.safe_dump(data)))
        python, c = controller_pair(exp)
        assert all(isinstance(x, FirmwareLeeController) for x in c)
        for _ in range(3):  # the integral carries over
            for i in range(n):
                robot = RobotState(
                    vec(rng.uniform(-1, 1, 3)),
                    vec(rng.normal(scale=0.5, size=3)),
                    random_attitude(rng),
                    vec(rng.normal(scale=2.0, size=3)),
                )
                reference = Reference(
                    vec(np.add(robot.position, rng.normal(scale=0.2, size=3))),
                    vec(rng.normal(scale=0.3, size=3)),
                    vec(rng.normal(scale=1.0, size=3)),
                    float(rng.uniform(-math.pi, math.pi)),
                )
                alone = Measurement(robot, None, (robot.position,))
                py_command = python[i].update(0.0, alone, reference).command
                c_command = c[i].update(0.0, alone, reference).command
                assert c_command.mu_desired == (0.0, 0.0, 0.0)
                if heading_conditioning(py_command, reference.yaw) < MIN_HEADING:
                    continue
                for key, e in command_excess(
                    py_command,
                    c_command,
                    LOOP_FORCE_ABS,
                    LOOP_FORCE_REL,
                    LOOP_Q_ABS,
                    LOOP_TORQUE_ABS,
                    LOOP_TORQUE_REL,
                ).items():
                    worst[key] = max(worst.get(key, 0.0), e)
    assert worst and max(worst.values()) <= 1.0, worst


# ---------------------------------------------------------------------------------------------
# 1b. the controller along closed-loop runs


@pytest.mark.parametrize("name", ["paper_hover_qp.yaml", "three_cf_figure8_qp.yaml"])
def test_payload_controller_matches_python_along_a_closed_loop_run(name):
    """The Python controllers fly; C instances carried along (and fresh ones now and then) see the
    same states every tick."""
    exp = load_config(EXPERIMENTS / name)
    team, state = Team.from_config(exp)
    python = build_controllers(exp)
    c = build_controllers(on_firmware(exp))
    trajectory = make_trajectory(exp.reference)
    worst: dict[str, float] = {}

    def compare(py_output, c_output):
        (py_command, py_alloc), (c_command, c_alloc) = py_output, c_output
        assert py_alloc.status == c_alloc.status == "solved"
        force = v.norm(np.sum(py_alloc.mu, axis=0))
        errors = command_excess(
            py_command,
            c_command,
            LOOP_FORCE_ABS,
            LOOP_FORCE_REL,
            LOOP_Q_ABS,
            LOOP_TORQUE_ABS,
            LOOP_TORQUE_REL,
        )
        errors["mu"] = max(
            excess(py_alloc.mu, c_alloc.mu, LOOP_MU_REL * force),
            excess(py_command.mu_desired, c_command.mu_desired, LOOP_MU_REL * force),
        )
        for key, e in errors.items():
            worst[key] = max(worst.get(key, 0.0), e)

    for tick in range(round(4.0 * exp.controller.rate)):
        reference = trajectory(state.t)
        outputs = [update(x, i, state.payload, state.robots, reference) for i, x in enumerate(python)]
        for i, x in enumerate(c):
            compare(outputs[i], update(x, i, state.payload, state.robots, reference))
        if tick % 100 == 0:
            # no integral gain, no smoothing: a fresh instance (cold QP) must give the same answer
            for i in range(len(c)):
                fresh = FirmwarePayloadController(on_firmware(exp), i)
                compare(outputs[i], update(fresh, i, state.payload, state.robots, reference))
        state, _ = team.step(
            state, [o.command.motor_forces for o in outputs], exp.physics_step, exp.control_substeps
        )
    assert max(worst.values()) <= 1.0, worst


# ---------------------------------------------------------------------------------------------
# 2. closed loop with the firmware in the loop


def final_positions(path, robots):
    log = read_log(path)
    last = [log.messages(topic)[-1] for topic in ["/payload/state"] + [f"/robots/{r}/state" for r in robots]]
    assert len({t for t, _ in last}) == 1
    return np.array([m["position"] for _, m in last])


def test_seed_qp_hover_with_the_firmware_ends_where_the_python_run_ends(tmp_path):
    spec = EXPERIMENTS / "paper_hover_qp.yaml"
    exp = load_config(spec)
    names = exp.robot_names
    python = simulate(exp, tmp_path / "python.mcap")
    c = simulate(load_config(spec, implementation=Implementation.firmware), tmp_path / "firmware.mcap")
    assert python.status is Outcome.completed and c.status is Outcome.completed
    assert c.qp_failures == 0 and not c.collisions
    assert read_log(tmp_path / "firmware.mcap").metadata["implementation"] == "firmware"
    gap = np.linalg.norm(
        final_positions(tmp_path / "python.mcap", names) - final_positions(tmp_path / "firmware.mcap", names),
        axis=1,
    )
    assert gap.max() < 0.005, gap


def test_baseline_hover_with_the_firmware_reproduces_the_collision(tmp_path):
    exp = load_config(EXPERIMENTS / "paper_hover_baseline.yaml", implementation=Implementation.firmware)
    result = simulate(exp, tmp_path / "baseline.mcap")
    assert result.status is Outcome.completed
    assert result.collisions and result.collisions[0].pair == ("cf1", "cf2")
    _, p1, p2 = final_positions(tmp_path / "baseline.mcap", exp.robot_names)
    assert np.linalg.norm(p1 - p2) < exp.collision_distance


# ---------------------------------------------------------------------------------------------
# 3. the QP alone


def set_vec(target, values):
    target.x, target.y, target.z = (float(c) for c in values)


def get_vec(c):
    return np.array([c.x, c.y, c.z])


class Problem:
    """minimise 1/2 sum |mu_i|^2 + smoothing sum |mu_i - previous_i|^2
    subject to sum mu_i = force and normal_r . mu_{robot_r} <= bound_r, in double."""

    def __init__(self, force, robot, normal, bound, smoothing=0.0, previous=None):
        self.force = np.asarray(force, dtype=float)
        self.robot = np.asarray(robot, dtype=int)
        self.normal = np.asarray(normal, dtype=float).reshape(-1, 3)
        self.bound = np.asarray(bound, dtype=float)
        self.n = int(np.max(robot) + 1) if len(robot) else 1
        self.smoothing = smoothing
        self.previous = previous

    def with_team(self, n):
        self.n = n
        return self

    def c(self, tolerance=1e-7, max_iterations=200):
        qp = ffi.new("ct_qp *")
        qp.team_size = self.n
        qp.rows = len(self.bound)
        for r in range(qp.rows):
            qp.robot[r] = int(self.robot[r])
            set_vec(qp.normal[r], self.normal[r])
            qp.bound[r] = float(self.bound[r])
        set_vec(qp.force, self.force)
        qp.smoothing = self.smoothing
        if self.previous is not None:
            for i in range(self.n):
                set_vec(qp.previous[i], self.previous[i])
        qp.tolerance = tolerance
        qp.max_iterations = max_iterations
        return qp

    def dense(self):
        a = np.zeros((len(self.bound), 3 * self.n))
        for r, (i, g) in enumerate(zip(self.robot, self.normal)):
            a[r, 3 * i : 3 * i + 3] = g
        return np.hstack([np.eye(3)] * self.n), a

    def _target(self):
        return np.zeros(3 * self.n) if self.previous is None else np.asarray(self.previous).ravel()

    def slsqp(self):
        # in units of |F| so that ftol means the same for every problem
        a_eq, a_ub = self.dense()
        s = np.linalg.norm(self.force)
        lam, target = self.smoothing, self._target() / s

        def fun(y):
            return 0.5 * y @ y + lam * (y - target) @ (y - target), y + 2.0 * lam * (y - target)

        constraints = [{"type": "eq", "fun": lambda y: a_eq @ y - self.force / s, "jac": lambda y: a_eq}]
        if len(self.bound):
            constraints.append(
                {"type": "ineq", "fun": lambda y: self.bound / s - a_ub @ y, "jac": lambda y: -a_ub}
            )
        result = minimize(
            fun,
            np.tile(self.force / (self.n * s), self.n),
            jac=True,
            method="SLSQP",
            constraints=constraints,
            options={"ftol": 1e-14, "maxiter": 1000},
        )
        assert result.success, result.message
        return result.x.reshape(self.n, 3) * s

    def osqp(self):
        a_eq, a_ub = self.dense()
        m = len(self.bound)
        solver = osqp.OSQP()
        solver.setup(
            sparse.identity(3 * self.n, format="csc") * (1.0 + 2.0 * self.smoothing),
            -2.0 * self.smoothing * self._target(),
            sparse.csc_matrix(np.vstack([a_eq, a_ub])),
            np.r_[self.force, np.full(m, -np.inf)],
            np.r_[self.force, self.bound],
            verbose=False,
            eps_abs=1e-10,
            eps_rel=1e-10,
            polishing=True,
            max_iter=100000,
        )
        result = solver.solve(raise_error=False)
        assert result.info.status == "solved", result.info.status
        return result.x.reshape(self.n, 3)

    def violations(self, mu, dtype):
        """(|sum mu_i - F|, largest row excess) in N at mu, computed in dtype on the data in dtype."""
        mu = np.asarray(mu).astype(dtype)
        eq = np.abs(mu.sum(axis=0, dtype=dtype) - self.force.astype(dtype)).max()
        rows = (self.normal.astype(dtype) * mu[self.robot]).sum(axis=1, dtype=dtype)
        return float(eq), float((rows - self.bound.astype(dtype)).max(initial=0.0))

    def worst_violation(self, mu, dtype):
        return max(self.violations(mu, dtype))


def solve(qp, warm=None):
    """(status, mu or None, iterations); mu is None unless solved."""
    out = ffi.new("ct_vec3[]", lib.CT_MAX_ROBOTS)
    for i in range(lib.CT_MAX_ROBOTS):
        set_vec(out[i], (7.0, 7.0, 7.0))  # must stay untouched unless solved
    iterations = ffi.new("int *")
    status = lib.ct_qp_solve(qp, ffi.NULL if warm is None else warm, out, iterations)
    mu = (
        np.array([get_vec(out[i]) for i in range(qp.team_size)])
        if 0 <= qp.team_size <= lib.CT_MAX_ROBOTS
        else None
    )
    if status == lib.CT_QP_SOLVED:
        assert np.all(np.isfinite(mu))
        return status, mu, iterations[0]
    assert status in (lib.CT_QP_INFEASIBLE, lib.CT_QP_MAX_ITER, lib.CT_QP_BAD_INPUT)
    assert mu is None or np.all(mu == 7.0)  # no garbage handed out
    return status, None, iterations[0]


def random_problem(rng, n, active_share=0.6):
    """A strictly feasible problem: every hyperplane holds with slack at a random split mu_star of
    the force; most normals point from mu_star toward the even split, so they cut it off."""
    force = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.05, 0.5)])
    spread = rng.normal(scale=0.4 * np.linalg.norm(force) / n, size=(n, 3))
    mu_star = force / n + spread - spread.mean(axis=0)
    scale = np.linalg.norm(force) / n
    robot, normal, bound = [], [], []
    for i in range(n):
        for _ in range(rng.integers(0, 5)):
            g = rng.normal(size=3)
            if rng.random() < active_share:
                g = force / n - mu_star[i] + 0.3 * scale * rng.normal(size=3)
            g /= np.linalg.norm(g)
            robot.append(i)
            normal.append(g)
            bound.append(g @ mu_star[i] + rng.uniform(0.001, 0.1) * scale)
    smoothing, previous = 0.0, None
    if rng.random() < 0.5:
        smoothing = float(rng.uniform(0.1, 2.0))
        previous = mu_star + rng.normal(scale=scale, size=(n, 3))
    return Problem(force, robot, normal, bound, smoothing, previous).with_team(n), mu_star


def move_feasible_point(problem, mu_star, new_mu_star):
    """The same rows with the same slack at a new split of a new force: still strictly feasible."""
    shift = np.einsum("ij,ij->i", problem.normal, (new_mu_star - mu_star)[problem.robot])
    problem.bound = problem.bound + shift
    problem.force = new_mu_star.sum(axis=0)


def test_qp_matches_double_precision_solvers_on_random_feasible_problems():
    rng = np.random.default_rng(11)
    worst = active = 0.0
    for trial in range(180):
        n = 2 + trial % 9
        problem, _ = random_problem(rng, n)
        status, mu, _ = solve(problem.c())
        assert status == lib.CT_QP_SOLVED
        reference, check = problem.slsqp(), problem.osqp()
        f = np.linalg.norm(problem.force)
        assert np.abs(reference - check).max() <= QP_REFERENCES_REL * f  # the references agree
        worst = max(worst, np.abs(mu - reference).max() / (QP_REL * f))
        assert problem.worst_violation(mu, np.float64) <= QP_FEASIBILITY
        assert problem.worst_violation(mu, np.float32) <= QP_FEASIBILITY
        if len(problem.bound):
            _, a_ub = problem.dense()
            active += np.sum(np.abs(a_ub @ reference.ravel() - problem.bound) < 1e-9)
    assert worst <= 1.0, worst
    assert active >= 100  # the problems exercise active rows, not only the even split


def feasibility_margin(problem):
    """Largest s with every row held by s (N): negative for an infeasible problem; capped at 1."""
    a_eq, a_ub = problem.dense()
    m = len(problem.bound)
    cost = np.zeros(3 * problem.n + 1)
    cost[-1] = -1.0
    result = linprog(
        cost,
        A_ub=np.hstack([a_ub, np.ones((m, 1))]),
        b_ub=problem.bound,
        A_eq=np.hstack([a_eq, np.zeros((3, 1))]),
        b_eq=problem.force,
        bounds=[(None, None)] * (3 * problem.n) + [(None, 1.0)],
        method="highs",
    )
    assert result.status == 0, result.message
    return -result.fun


def test_qp_answers_hold_every_constraint_or_are_reported_on_arbitrary_problems():
    """Hyperplanes with random offsets, feasible or not, some only far from the origin: a solved
    answer holds every row and the equality (the payload gets F), and an infeasible problem never
    comes back solved. Where holding them takes cable forces far above |F|, float32 cannot
    resolve the equality; the solver has to say so instead of returning such a split."""
    rng = np.random.default_rng(21)
    solved = infeasible = 0
    for trial in range(400):
        n = 2 + trial % 9
        force = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.05, 0.5)])
        m = int(rng.integers(1, 4 * n + 1))
        normal = rng.normal(size=(m, 3))
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        problem = Problem(
            force, rng.integers(0, n, size=m), normal, rng.normal(scale=0.05, size=m)
        ).with_team(n)
        status, mu, _ = solve(problem.c(max_iterations=500))
        if status == lib.CT_QP_SOLVED:
            solved += 1
            for dtype in (np.float64, np.float32):
                equality, rows = problem.violations(mu, dtype)
                assert rows <= QP_FEASIBILITY
                assert equality <= QP_EQUALITY_ABS + QP_EQUALITY_REL * np.linalg.norm(force)
        if feasibility_margin(problem) < -1e-6:
            infeasible += 1
            assert status == lib.CT_QP_INFEASIBLE
    assert solved >= 250 and infeasible >= 50, (solved, infeasible)


def test_qp_reports_a_split_float32_cannot_deliver_instead_of_missing_the_force():
    """Three robots whose given hyperplanes fight the automatic ones: the least-norm split that
    holds the rows has cable forces of 4.4 N pulling against each other (OSQP in double) to
    deliver 0.16 N. In
    float32 the sum of such forces misses F by 0.1 mN; the solver must report that rather than
    return the split, and fall back as the Python allocator does."""
    normals = [(-0.063, 0.091, 0.04), (-0.047, -0.1, 0.04), (0.11, 0.01, 0.04)]
    offsets = [-0.00095, -0.00127, -0.0013]
    data = {
        "name": "fighting_rows",
        "payload": {"mass": 0.01},
        "robots": [
            {"name": f"cf{i + 1}", "cable": {"length": 1.0}, "hyperplanes": [{"normal": g, "offset": a}]}
            for i, (g, a) in enumerate(zip(normals, offsets))
        ],
        "controller": {"allocation": "qp", "qp": {"hyperplanes": "auto", "safety_angle": 25.9}},
        "reference": {"type": "hover", "position": [0, 0, 0]},
    }
    exp = resolve(parse_spec(yaml.safe_dump(data)))
    positions = [(-0.37, 0.699, 0.612), (0.113, -0.124, 0.986), (0.407, -0.434, 0.804)]
    force = (-0.011, -0.02, 0.161)
    qp = build_c_qp(exp, positions, (0.0, 0.0, 0.0), force)
    robot, normal, bound = qp_rows(qp)
    problem = Problem(force, robot, normal, bound).with_team(3)
    assert np.abs(problem.osqp()).max() > 4.0
    status, mu, _ = solve(qp)
    if status == lib.CT_QP_SOLVED:
        equality, rows = problem.violations(mu, np.float64)
        assert rows <= QP_FEASIBILITY and equality <= QP_EQUALITY_ABS + QP_EQUALITY_REL * v.norm(force)
    else:
        assert status == lib.CT_QP_INFEASIBLE
    allocation = make_allocator(exp).allocate(force, tuple(positions), (0.0, 0.0, 0.0))
    assert allocation.status.endswith("using min_norm")


def test_qp_reports_infeasible_problems():
    rng = np.random.default_rng(12)
    for n in range(2, 11):
        problem, _ = random_problem(rng, n)
        g = rng.normal(size=3)
        g /= np.linalg.norm(g)
        # robot 0: g . mu <= -0.1 and -g . mu <= -0.1 cannot both hold
        contradiction = Problem(
            problem.force,
            [*problem.robot, 0, 0],
            [*problem.normal, g, -g],
            [*problem.bound, -0.1, -0.1],
            problem.smoothing,
            problem.previous,
        ).with_team(n)
        # every cable may lift at most 0.9 of an even share of the vertical force
        lift = 0.9 * problem.force[2] / n
        too_little_lift = Problem(problem.force, range(n), [(0.0, 0.0, 1.0)] * n, [lift] * n).with_team(n)
        for p in (contradiction, too_little_lift):
            status, _, _ = solve(p.c())
            assert status == lib.CT_QP_INFEASIBLE
            warm = ffi.new("ct_qp_warm *")
            assert solve(p.c(), warm)[0] == lib.CT_QP_INFEASIBLE
            assert warm.count == 0  # the next tick starts cold


def test_controller_falls_back_to_min_norm_then_last_solution_when_the_qp_is_infeasible():
    rng = np.random.default_rng(13)
    exp, azimuths = payload_experiment(rng, 3, "qp", "none", "reference", max_weight_share=0.34)
    python, c = controller_pair(exp)
    payload, robots, reference = random_payload_state(rng, exp, azimuths)
    # twice the payload's weight needs more lift than 3 cables of 0.34 of the weight each give
    heavy = reference._replace(
        position=payload.position, velocity=payload.velocity, acceleration=(0.0, 0.0, exp.gravity)
    )
    command, allocation = update(c[0], 0, payload, robots, heavy)
    assert c[0].output.qp_status == lib.CT_QP_INFEASIBLE and c[0].output.qp_fallback == lib.CT_FALLBACK_MIN_NORM
    assert (
        allocation.status
        == update(python[0], 0, payload, robots, heavy).allocation.status
        == "primal infeasible; using min_norm"
    )
    assert np.allclose(allocation.mu, [np.sum(allocation.mu, axis=0) / 3] * 3, rtol=1e-6)
    hover = heavy._replace(acceleration=(0.0, 0.0, 0.0))
    solved = update(c[0], 0, payload, robots, hover).allocation
    assert solved.status == "solved"
    allocation = update(c[0], 0, payload, robots, heavy).allocation
    assert allocation.status == "primal infeasible; using last feasible" and allocation.mu == solved.mu
    assert np.all(np.isfinite(command.motor_forces))


def test_warm_started_qp_gives_the_cold_answer_in_no_more_iterations():
    rng = np.random.default_rng(14)
    warm_iterations, cold_iterations = [], []
    for sequence in range(12):
        n = 2 + sequence % 9
        problem, mu_star = random_problem(rng, n, active_share=0.9)
        warm = ffi.new("ct_qp_warm *")
        previous = None
        drift = rng.normal(scale=0.003 * np.linalg.norm(problem.force) / n, size=(n, 3))
        for step in range(40):
            # force and hyperplanes change a little each tick; smoothing pulls to the last answer
            move_feasible_point(problem, mu_star, mu_star + drift)
            mu_star = mu_star + drift
            if previous is not None:
                problem.smoothing, problem.previous = 0.5, previous
            status, cold_mu, cold_iters = solve(problem.c())
            assert status == lib.CT_QP_SOLVED
            status, warm_mu, warm_iters = solve(problem.c(), warm)
            assert status == lib.CT_QP_SOLVED
            assert np.abs(warm_mu - cold_mu).max() <= QP_REL * np.linalg.norm(problem.force)
            if step:  # the first solve has nothing to start from
                warm_iterations.append(warm_iters)
                cold_iterations.append(cold_iters)
            previous = warm_mu
    assert np.mean(warm_iterations) <= np.mean(cold_iterations)
    assert np.mean(cold_iterations) > 1.0  # there was work to save


def test_degenerate_qps_are_solved_or_reported_never_nan():
    rng = np.random.default_rng(15)
    for n in range(2, 11):
        problem, _ = random_problem(rng, n)
        f = np.linalg.norm(problem.force)
        _, expected, _ = solve(problem.c())
        # every row twice
        twice = Problem(
            problem.force,
            [*problem.robot, *problem.robot],
            [*problem.normal, *problem.normal],
            [*problem.bound, *problem.bound],
            problem.smoothing,
            problem.previous,
        ).with_team(n)
        status, mu, _ = solve(twice.c())
        assert status == lib.CT_QP_SOLVED and np.abs(mu - expected).max() <= QP_REL * f
        # parallel hyperplanes: a looser copy of every row, and a slab of width zero on robot 0
        g = problem.force / f
        slab = 0.5 * f / n
        parallel = Problem(
            problem.force,
            [*problem.robot, *problem.robot, 0, 0],
            [*problem.normal, *problem.normal, g, -g],
            [*problem.bound, *(problem.bound + 0.01), slab, -slab],
        ).with_team(n)
        status, mu, _ = solve(parallel.c())
        if status == lib.CT_QP_SOLVED:
            assert parallel.worst_violation(mu, np.float64) <= QP_FEASIBILITY
        # a zero force
        status, mu, _ = solve(
            Problem(np.zeros(3), problem.robot, problem.normal, np.abs(problem.bound)).with_team(n).c()
        )
        assert status == lib.CT_QP_SOLVED and np.abs(mu).max() <= 1e-7

    # coincident robots: the automatic rows fall back to a fixed separating axis, and robots on
    # either side of it can still carry the force
    for n, coincident in [(2, [0, 1]), (3, [0, 2]), (5, [0, 1, 2, 3, 4])]:
        exp, azimuths = payload_experiment(rng, n, "qp", "auto", "reference")
        payload, robots, _ = random_payload_state(rng, exp, azimuths)
        positions = [r.position for r in robots]
        for i in coincident:
            positions[i] = positions[coincident[0]]
        qp = build_c_qp(exp, positions, payload.position, (0.01, -0.02, 0.3))
        status, mu, _ = solve(qp)
        assert status == lib.CT_QP_SOLVED
        rows = qp_rows(qp)
        problem = Problem((0.01, -0.02, 0.3), rows[0], rows[1], rows[2]).with_team(n)
        assert problem.worst_violation(mu, np.float64) <= QP_FEASIBILITY


def test_qp_rejects_bad_input_and_stops_at_the_iteration_limit():
    rng = np.random.default_rng(16)
    problem, _ = random_problem(rng, 4)
    for team_size in (0, lib.CT_MAX_ROBOTS + 1):
        qp = problem.c()
        qp.team_size = team_size
        assert solve(qp)[0] == lib.CT_QP_BAD_INPUT
    qp = problem.c()
    qp.rows = -1
    assert solve(qp)[0] == lib.CT_QP_BAD_INPUT
    # lift limits on every robot: solving takes at least one step per limited robot
    hard = Problem(
        (0.0, 0.0, 0.4), range(4), [(0.0, 0.0, 1.0)] * 3 + [(1.0, 0.0, 0.0)], [0.05, 0.06, 0.07, -0.01]
    ).with_team(4)
    status, mu, iterations = solve(hard.c())
    assert status == lib.CT_QP_SOLVED and iterations >= 4
    assert solve(hard.c(max_iterations=1)) == (lib.CT_QP_MAX_ITER, None, 1)


def test_work_bound_stops_between_rows_and_the_next_solves_go_on_to_the_answer():
    """With a work bound a solve stops only between rows: it hands back the active set it has
    (mu untouched), and solving again from it goes on, to the answer of an unbounded solve."""
    rng = np.random.default_rng(17)
    for trial in range(20):
        problem, _ = random_problem(rng, 10, active_share=0.9)
        status, answer, unbounded = solve(problem.c())
        assert status == lib.CT_QP_SOLVED
        qp, warm = problem.c(), ffi.new("ct_qp_warm *")
        qp.work_limit = 60
        statuses, steps = [], 0
        while not statuses or statuses[-1] == lib.CT_QP_MAX_ITER:
            status, mu, iterations = solve(qp, warm)
            statuses.append(status)
            steps += iterations
            assert len(statuses) <= 40
        assert status == lib.CT_QP_SOLVED
        assert np.abs(mu - answer).max() <= QP_REL * np.linalg.norm(problem.force)
        if unbounded > 3:  # more than the bound allows at once: it took several solves
            assert lib.CT_QP_MAX_ITER in statuses and len(statuses) > 1


def test_a_warm_start_that_would_pass_the_work_bound_starts_cold():
    """A warm start's own work counts (its rows' blocks and multipliers): when its rows must be
    dropped and the bound has no room for the rebuild, the solve starts from no rows instead,
    adds its one row and stops; solving on from there reaches the answer. Unbounded, the same
    warm start keeps the rows whose multipliers stay positive."""
    rng = np.random.default_rng(19)
    tried = 0
    for trial in range(40):
        problem, _ = random_problem(rng, 10, active_share=0.9)
        qp, warm = problem.c(), ffi.new("ct_qp_warm *")
        if solve(qp, warm)[0] != lib.CT_QP_SOLVED or warm.count < 4:
            continue
        # F turned about the vertical: most rows' multipliers change sign, some stay positive
        turned = problem.force * np.array([-1.0, -1.0, 1.0])
        set_vec(qp.force, turned)
        unbounded_warm = ffi.new("ct_qp_warm *", {"count": warm.count, "rows": list(warm.rows)})
        unbounded = problem.c()
        set_vec(unbounded.force, turned)
        status, answer, _ = solve(unbounded, unbounded_warm)
        if status != lib.CT_QP_SOLVED:
            continue
        qp.work_limit = 1
        status, mu, iterations = solve(qp, warm)
        if status == lib.CT_QP_SOLVED:
            continue  # every warm row kept its sign: nothing to drop
        tried += 1
        assert status == lib.CT_QP_MAX_ITER and mu is None
        assert warm.count <= 1 and iterations >= 1  # from no rows: one row added
        for _ in range(60):
            status, mu, _ = solve(qp, warm)
            if status != lib.CT_QP_MAX_ITER:
                break
        assert status == lib.CT_QP_SOLVED
        assert np.abs(mu - answer).max() <= QP_REL * np.linalg.norm(turned)
    assert tried >= 5


def test_controller_falls_back_while_its_work_bound_spreads_a_solve_over_ticks():
    """Ten robots starting cold need more QP steps than one tick's work bound: the first ticks
    fly the min-norm split, then the bound's own answer, the unbounded one; a later tick cut
    short flies the last feasible solution."""
    rng = np.random.default_rng(18)
    exp, azimuths = payload_experiment(rng, 10, "qp", "auto", "reference")
    bounded = replace(exp, controller=replace(exp.controller, implementation=Implementation.firmware))
    c = FirmwarePayloadController(bounded, 0)
    reference_c = FirmwarePayloadController(on_firmware(exp), 0)
    assert c.params.qp_work_limit == load_table().param("ctrlQp.work").default > 0
    payload, robots, reference = random_payload_state(rng, exp, azimuths)
    ticks, answers = [], []  # both integrate the same errors, tick by tick
    while not ticks or ticks[-1].status != "solved":
        ticks.append(update(c, 0, payload, robots, reference).allocation)
        answers.append(update(reference_c, 0, payload, robots, reference).allocation)
        assert len(ticks) <= 40
    assert answers[0].status == "solved" and answers[0].iterations > 3
    assert len(ticks) > 1
    assert all(t.status == "maximum iterations reached; using min_norm" for t in ticks[:-1])
    force = np.linalg.norm(np.sum(answers[-1].mu, axis=0))
    assert np.abs(np.array(ticks[-1].mu) - answers[-1].mu).max() <= QP_REL * force
    # a tick allowed a single row, on a state that needs more: the last solution flies
    c.params.qp_work_limit = 1
    tilted = reference._replace(acceleration=(1.5, -1.0, 0.0))
    allocation = update(c, 0, payload, robots, tilted).allocation
    assert allocation.status == "maximum iterations reached; using last feasible"
    assert allocation.mu == ticks[-1].mu


# ---------------------------------------------------------------------------------------------
# 4. the controller's rows (ct_qp_build) against the Python allocator


def build_c_qp(exp, positions, payload_position, force, previous=None):
    params = parameters(on_firmware(exp), 0)
    inputs = ffi.new("ct_input *")
    set_vec(inputs.payload_position, payload_position)
    for i, p in enumerate(positions):
        set_vec(inputs.team_positions[i], p)
    c_force = ffi.new("ct_vec3 *")
    set_vec(c_force, force)
    c_previous = ffi.NULL
    if previous is not None:
        c_previous = ffi.new("ct_vec3[]", len(previous))
        for i, p in enumerate(previous):
            set_vec(c_previous[i], p)
    qp = ffi.new("ct_qp *")
    lib.ct_qp_build(params, inputs, c_force[0], c_previous, qp)
    return qp


def qp_rows(qp):
    return (
        [qp.robot[r] for r in range(qp.rows)],
        np.array([get_vec(qp.normal[r]) for r in range(qp.rows)]).reshape(-1, 3),
        np.array([qp.bound[r] for r in range(qp.rows)]),
    )


def python_rows(exp, positions, payload_position, force):
    """The rows of QpAllocator as one-sided hyperplanes, in the firmware's order."""
    qp = exp.controller.qp
    rows = []
    for i, r in enumerate(exp.robots):
        rows += [(i, h.normal, -h.offset) for h in r.hyperplanes]
    if qp.auto_hyperplanes:
        directions = tuple(v.normalize(v.sub(p, payload_position)) for p in positions)
        rows += [(i, g, 0.0) for i, g in pair_hyperplanes(directions, force, qp.safety_angle)]
    for i in range(len(exp.robots)):
        if qp.max_tension is not None:
            for d in TENSION_DIRECTIONS:
                rows += [
                    (i, d, qp.max_tension * TENSION_BOUND),
                    (i, v.scale(-1.0, d), qp.max_tension * TENSION_BOUND),
                ]
    if qp.max_lift is not None:
        rows += [(i, (0.0, 0.0, 1.0), qp.max_lift) for i in range(len(exp.robots))]
    return [r[0] for r in rows], np.array([r[1] for r in rows]).reshape(-1, 3), np.array([r[2] for r in rows])


SETTINGS = {
    "given": dict(hyperplanes="seed"),
    "auto": dict(hyperplanes="auto"),
    "max_tension": dict(hyperplanes="none", tension=True),
    "max_weight_share": dict(hyperplanes="none", share=True),
    "everything": dict(hyperplanes="seed+auto", tension=True, share=True),
}


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_qp_build_makes_the_python_rows_and_the_same_allocation(setting):
    rng = np.random.default_rng(20 + list(SETTINGS).index(setting))
    options = SETTINGS[setting]
    solved = 0
    for trial in range(12):
        n = 2 + trial % 9
        m0, g = float(rng.uniform(0.005, 0.03)), 9.81
        qp = {}
        if options.get("tension"):
            qp["max_tension"] = float(rng.uniform(1.5, 3.0) * m0 * g / n)
        if options.get("share"):
            qp["max_weight_share"] = float(min(1.0, rng.uniform(1.2, 2.0) / n))
        if trial % 2:
            qp["smoothing"] = float(rng.uniform(0.1, 2.0))
        exp, azimuths = payload_experiment(rng, n, "qp", options["hyperplanes"], "reference", m0, **qp)
        payload, robots, reference = random_payload_state(rng, exp, azimuths)
        positions = [r.position for r in robots]
        force = vec(m0 * (np.array([0.0, 0.0, g]) + rng.normal(scale=1.0, size=3)))
        previous = None
        if "smoothing" in qp:
            previous = [
                vec(np.array(force) / n + rng.normal(scale=0.2 * m0 * g / n, size=3)) for _ in range(n)
            ]

        c_qp = build_c_qp(exp, positions, payload.position, force, previous)
        c_robot, c_normal, c_bound = qp_rows(c_qp)
        py_robot, py_normal, py_bound = python_rows(exp, positions, payload.position, force)
        assert c_qp.team_size == n and c_robot == py_robot
        assert np.abs(c_normal - py_normal).max(initial=0.0) <= 1e-6
        assert np.abs(c_bound - py_bound).max(initial=0.0) <= 1e-6 * (1.0 + np.abs(py_bound).max(initial=0.0))
        assert c_qp.smoothing == pytest.approx(qp.get("smoothing", 0.0) if previous else 0.0, rel=1e-7)

        allocator = make_allocator(exp)
        if previous is not None:
            allocator.last_feasible = tuple(previous)
        expected = allocator.allocate(force, tuple(positions), payload.position)
        status, mu, _ = solve(c_qp)
        assert (status == lib.CT_QP_SOLVED) == (expected.status == "solved"), expected.status
        if status == lib.CT_QP_SOLVED:
            solved += 1
            assert excess(expected.mu, mu, MU_ABS + MU_REL * v.norm(force)) <= 1.0

        # and the whole team's allocation inside the controllers, from the same state
        python, c = controller_pair(exp)
        py_alloc = update(python[0], 0, payload, robots, reference).allocation
        c_alloc = update(c[0], 0, payload, robots, reference).allocation
        assert py_alloc.status == c_alloc.status
        if c_alloc.status == "solved":
            assert (
                excess(py_alloc.mu, c_alloc.mu, MU_ABS + MU_REL * v.norm(np.sum(py_alloc.mu, axis=0))) <= 1.0
            )
    assert solved >= 8
