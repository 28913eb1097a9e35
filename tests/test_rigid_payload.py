"""The rigid-body payload on taut cables (physics/rigid.py) against an independent solve of the
same mechanics in maximal coordinates, its conservation laws, its cable lengths, and its
reduction to the point-mass model (physics/taut.py) when every cable meets the centre."""

import math

import numpy as np
import pytest

from cabletrans_cli import vec3 as v
from cabletrans_cli.model import CF21
from cabletrans_cli.physics.motors import Motors
from cabletrans_cli.physics.rigid import RigidTeam
from cabletrans_cli.physics.taut import Team

G = np.array([0.0, 0.0, -9.81])


def unit(rng, size=3):
    x = rng.normal(size=size)
    return x / np.linalg.norm(x)


def random_team(rng, n, attached=True):
    """A team with a random payload: mass, inertia (positive definite, not diagonal),
    attachment points within 0.2 m, and a random state: attitude, spins, cables and their rates."""
    robots = [CF21] * n
    root = rng.normal(scale=0.02, size=(3, 3))
    inertia = root @ root.T + 1e-5 * np.eye(3)
    attachments = [tuple(rng.uniform(-0.2, 0.2, 3)) if attached else (0.0, 0.0, 0.0) for _ in range(n)]
    team = RigidTeam(robots, float(rng.uniform(0.01, 0.2)), tuple(inertia.ravel()), attachments,
                     list(rng.uniform(0.5, 1.5, n)))
    directions = [tuple(unit(rng)) for _ in range(n)]
    state = team.initial_state(tuple(rng.normal(size=3)), tuple(rng.normal(size=3)), directions,
                               payload_attitude=tuple(unit(rng, 4)), payload_body_rate=tuple(rng.normal(size=3)))
    rates = []
    for q in directions:
        w = rng.normal(size=3)
        rates.append(tuple(w - (w @ q) * np.array(q)))
    state = state._replace(cable_rates=tuple(rates))
    state = state._replace(robots=team._robots(state, [r.attitude for r in state.robots], [r.body_rate for r in state.robots]))
    thrusts = [tuple(rng.normal(scale=0.3, size=3)) for _ in range(n)]
    return team, state, thrusts


def kinematics(team, state):
    """Each attachment point's position, velocity and velocity-free acceleration (world), from
    the payload's state alone."""
    R = np.array(v.quat_to_matrix(state.payload.attitude)).reshape(3, 3)
    W = np.array(state.payload.body_rate)
    p, pv = np.array(state.payload.position), np.array(state.payload.velocity)
    out = []
    for r in team.attachments:
        r = np.array(r)
        out.append((p + R @ r, pv + R @ np.cross(W, r), R @ np.cross(W, np.cross(W, r))))
    return R, W, out


def newton_euler(team, state, thrusts):
    """Maximal coordinates: every robot's and the payload's Newton equation, the payload's
    Euler equation and each rod's length held to second order, one linear system in the robots'
    accelerations, the payload's linear and angular acceleration and the tensions."""
    n = len(team.robots)
    R, W, points = kinematics(team, state)
    J = team.inertia
    size = 3 * n + 6 + n
    A, b = np.zeros((size, size)), np.zeros(size)
    a0, dW, T = 3 * n, 3 * n + 3, 3 * n + 6
    for i, (model, (point, point_velocity, centripetal)) in enumerate(zip(team.robots, points)):
        x, xv = np.array(state.robots[i].position), np.array(state.robots[i].velocity)
        q = (point - x) / np.linalg.norm(point - x)  # robot -> attachment
        r = np.array(team.attachments[i])
        rows = slice(3 * i, 3 * i + 3)
        A[rows, rows] = model.mass * np.eye(3)  # m x'' - T q = u + m g
        A[rows, T + i] = -q
        b[rows] = np.array(thrusts[i]) + model.mass * G
        A[a0 : a0 + 3, T + i] += q  # m0 a0 + sum T q = m0 g
        A[dW : dW + 3, T + i] += np.cross(r, R.T @ q)  # J dW + sum T r x (R^T q) = -W x J W
        e, de = x - point, xv - point_velocity  # |e| = l: e . e'' + |e'|^2 = 0
        A[T + i, rows] = e
        A[T + i, a0 : a0 + 3] = -e
        A[T + i, dW : dW + 3] = -np.cross(r, R.T @ e)
        b[T + i] = e @ centripetal - de @ de
    A[a0 : a0 + 3, a0 : a0 + 3] = team.payload_mass * np.eye(3)
    b[a0 : a0 + 3] = team.payload_mass * G
    A[dW : dW + 3, dW : dW + 3] = J
    b[dW : dW + 3] = -np.cross(W, J @ W)
    z = np.linalg.solve(A, b)
    return z[:a0].reshape(n, 3), z[a0 : a0 + 3], z[dW : dW + 3], z[T:]


def robot_accelerations(team, state, a0, dW, dws):
    """The robots' accelerations the reduced solution implies (kinematics)."""
    R, W, points = kinematics(team, state)
    out = []
    for r, l, q, w, dw, (_, _, centripetal) in zip(team.attachments, team.cable_lengths, state.cable_directions,
                                                     state.cable_rates, dws, points):
        q, w = np.array(q), np.array(w)
        out.append(np.array(a0) + R @ np.cross(dW, r) + centripetal - l * np.cross(dw, q) + l * (w @ w) * q)
    return np.array(out)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_accelerations_match_an_independent_newton_euler_solve(n):
    rng = np.random.default_rng(40 + n)
    for _ in range(50):
        team, state, thrusts = random_team(rng, n)
        a0, dW, dws, tensions = team.rigid_accelerations(state, thrusts)
        robots, a0_ne, dW_ne, tensions_ne = newton_euler(team, state, thrusts)
        assert np.abs(np.array(a0) - a0_ne).max() <= 1e-9
        assert np.abs(np.array(dW) - dW_ne).max() <= 1e-9 * max(1.0, np.abs(dW_ne).max())
        assert np.abs(np.array(tensions) - tensions_ne).max() <= 1e-9
        assert np.abs(robot_accelerations(team, state, a0, dW, dws) - robots).max() <= 1e-9
        for q, dw in zip(state.cable_directions, dws):
            assert abs(np.dot(q, dw)) <= 1e-9 * max(1.0, np.linalg.norm(dw))  # dw stays perpendicular to q


def momentum_and_energy(team, state):
    """Linear momentum, angular momentum about the origin, total energy (gravity's included) and
    the kinetic energy alone."""
    R = np.array(v.quat_to_matrix(state.payload.attitude)).reshape(3, 3)
    W = np.array(state.payload.body_rate)
    p, pv = np.array(state.payload.position), np.array(state.payload.velocity)
    P = team.payload_mass * pv
    L = team.payload_mass * np.cross(p, pv) + R @ team.inertia @ W
    K = 0.5 * team.payload_mass * pv @ pv + 0.5 * W @ team.inertia @ W
    U = -team.payload_mass * G @ p
    for model, robot in zip(team.robots, state.robots):
        x, xv = np.array(robot.position), np.array(robot.velocity)
        P = P + model.mass * xv
        L = L + model.mass * np.cross(x, xv)
        K += 0.5 * model.mass * xv @ xv
        U -= model.mass * G @ x
    return P, L, K + U, K


def test_momentum_and_energy_change_only_by_the_thrusts_and_gravity():
    """At random states: dP/dt = sum u_i + M g, dL/dt = the external forces' torque about the
    origin, dE/dt = the thrusts' power. The tensions are internal and do no work."""
    rng = np.random.default_rng(50)
    for _ in range(50):
        team, state, thrusts = random_team(rng, int(rng.integers(1, 6)))
        a0, dW, dws, _ = team.rigid_accelerations(state, thrusts)
        robots = robot_accelerations(team, state, a0, dW, dws)
        R = np.array(v.quat_to_matrix(state.payload.attitude)).reshape(3, 3)
        W, J = np.array(state.payload.body_rate), team.inertia
        p, pv, m0 = np.array(state.payload.position), np.array(state.payload.velocity), team.payload_mass
        dP = m0 * np.array(a0) + sum(m.mass * x for m, x in zip(team.robots, robots))
        dL = m0 * np.cross(p, a0) + R @ (np.cross(W, J @ W) + J @ np.array(dW))
        dE = m0 * pv @ a0 + W @ J @ np.array(dW) - m0 * G @ pv
        force, torque, power = m0 * G, np.cross(p, m0 * G), 0.0
        for model, robot, acc, u in zip(team.robots, state.robots, robots, thrusts):
            x, xv, u = np.array(robot.position), np.array(robot.velocity), np.array(u)
            dL = dL + model.mass * np.cross(x, acc)
            dE += model.mass * xv @ acc - model.mass * G @ xv
            force = force + u + model.mass * G
            torque = torque + np.cross(x, u + model.mass * G)
            power += u @ xv
        assert np.abs(dP - force).max() <= 1e-9
        assert np.abs(dL - torque).max() <= 1e-9
        assert abs(dE - power) <= 1e-9


def coast(team, state, seconds, dt):
    """The team with its motors off (no control), integrated; every state."""
    off = [(0.0,) * 4] * len(team.robots)
    states = [state]
    for _ in range(round(seconds / dt)):
        state, _ = team.step(state, off, dt)
        states.append(state)
    return states


def test_with_no_control_the_integrator_conserves_momentum_and_energy_to_first_order():
    """Motors off, 0.2 s: the linear momentum less gravity's impulse and the total energy drift
    by a small share of their scales, and by half as much at half the step (first order)."""
    rng = np.random.default_rng(60)
    team, state, _ = random_team(rng, 3)
    mass = team.payload_mass + sum(m.mass for m in team.robots)
    P0, _, E0, K0 = momentum_and_energy(team, state)
    drifts = []
    for dt in (2e-4, 1e-4):
        momentum = energy = 0.0
        for k, s in enumerate(coast(team, state, 0.2, dt)):
            P, _, E, _ = momentum_and_energy(team, s)
            momentum = max(momentum, np.linalg.norm(P - P0 - mass * G * k * dt) / np.linalg.norm(P0))
            energy = max(energy, abs(E - E0) / K0)
        drifts.append((momentum, energy))
    (p1, e1), (p2, e2) = drifts
    assert p1 < 1e-3 and e1 < 0.01  # of the momentum, of the kinetic energy at the start
    assert p2 == pytest.approx(p1 / 2, rel=0.25) and e2 == pytest.approx(e1 / 2, rel=0.25)


def test_cables_keep_their_lengths_and_stay_taut_to_their_attachment_points():
    rng = np.random.default_rng(70)
    team, state, _ = random_team(rng, 4)
    for s in coast(team, state, 0.5, 1e-3):
        points = team.attachment_points(s.payload)
        for robot, point, l, q in zip(s.robots, points, team.cable_lengths, s.cable_directions):
            assert abs(np.linalg.norm(np.subtract(point, robot.position)) - l) <= 1e-12
            assert abs(np.linalg.norm(q) - 1.0) <= 1e-12
        _, _, kin = kinematics(team, s)
        for robot, (point, point_velocity, _) in zip(s.robots, kin):
            # the rod's length is steady: the robot moves perpendicular to it relative to its point
            e, de = np.subtract(robot.position, point), np.subtract(robot.velocity, point_velocity)
            assert abs(e @ de) <= 1e-12


def test_with_every_cable_at_the_centre_the_payload_is_the_point_mass():
    """Attachment points at the centre: the robots and the payload move as the point-mass model
    moves them (1e-6 m over 2 s of thrust held), whatever the payload's inertia, and the payload
    turns freely, its angular momentum constant."""
    rng = np.random.default_rng(80)
    rigid, state, _ = random_team(rng, 3, attached=False)
    state = state._replace(cable_rates=tuple((0.0, 0.0, 0.0) for _ in range(3)))
    state = state._replace(robots=rigid._robots(state, [v.IDENTITY_QUAT] * 3, [v.ZERO] * 3))
    point = Team(rigid.robots, rigid.gravity, rigid.payload_mass, rigid.cable_lengths, Motors(rigid.robots))
    point_state = point.initial_state(state.payload.position, state.payload.velocity, list(state.cable_directions))
    hover = (rigid.payload_mass / 3 + CF21.mass) * 9.81 / 4
    commands = [(hover * 1.01, hover, hover * 0.99, hover)] * 3
    momentum = np.array(v.quat_to_matrix(state.payload.attitude)).reshape(3, 3) @ rigid.inertia @ np.array(
        state.payload.body_rate)
    for _ in range(2000):
        state, _ = rigid.step(state, commands, 1e-3)
        point_state, _ = point.step(point_state, commands, 1e-3)
    assert np.abs(np.subtract(state.payload.position, point_state.payload.position)).max() <= 1e-6
    for a, b in zip(state.robots, point_state.robots):
        assert np.abs(np.subtract(a.position, b.position)).max() <= 1e-6
        assert np.abs(np.subtract(a.attitude, b.attitude)).max() <= 1e-6
    R = np.array(v.quat_to_matrix(state.payload.attitude)).reshape(3, 3)
    turned = R @ rigid.inertia @ np.array(state.payload.body_rate)
    assert np.abs(turned - momentum).max() <= 0.01 * np.linalg.norm(momentum)  # first order in dt
    assert math.isfinite(state.t) and state.t == pytest.approx(2.0)


@pytest.mark.parametrize("lag", [0.0, 0.03])
def test_the_c_step_is_the_python_models(lag):
    """firmware/host/taut_step.c steps a rigid payload as RigidTeam does (its 6 x 6 system by
    Cholesky instead of LU: the same to rounding), over random states and motor commands, with
    ideal and lagging motors: 1e-12 after 20 steps."""
    from cabletrans_cli.physics.taut_native import NativeTeam

    rng = np.random.default_rng(90)
    for _ in range(20):
        python, state, _ = random_team(rng, int(rng.integers(1, 6)), attached=True)
        python.motors = Motors(python.robots, lag)
        native = NativeTeam(python, 1e-3)
        commands = [tuple(rng.uniform(0.0, 0.1, 4)) for _ in python.robots]
        a, b = state, state
        for _ in range(10):
            a, fa = python.step(a, commands, 1e-3, 2)
            b, fb = native.step(b, commands, 1e-3, 2)
        for x, y in ((a.payload.position, b.payload.position), (a.payload.velocity, b.payload.velocity),
                     (a.payload.attitude, b.payload.attitude), (a.payload.body_rate, b.payload.body_rate)):
            assert np.abs(np.subtract(x, y)).max() <= 1e-12 * max(1.0, np.abs(x).max())
        for ra, rb in zip(a.robots, b.robots):
            for x, y in zip(ra, rb):
                assert np.abs(np.subtract(x, y)).max() <= 1e-12 * max(1.0, np.abs(x).max())
        assert np.abs(np.subtract(fa.tensions, fb.tensions)).max() <= 1e-12 * max(1.0, np.abs(fa.tensions).max())
