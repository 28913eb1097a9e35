"""QP cable-force allocation (seed Eq. 9): optimality against independent solvers, limits,
fallbacks, solver reuse, automatic hyperplanes and the hover check of a spec."""

import math
from pathlib import Path

import numpy as np
import osqp
import pytest
import yaml
from scipy.optimize import minimize

from cabletrans_cli.config import Hyperplane, resolve
from cabletrans_cli.control.allocation import (
    TENSION_BOUND,
    TENSION_DIRECTIONS,
    MinNorm,
    QpAllocator,
    make_allocator,
    pair_hyperplanes,
)
from cabletrans_cli.physics import Team
from cabletrans_cli.errors import InputError
from cabletrans_cli.inputs import check
from cabletrans_cli.spec import parse_spec

G = 9.81
ORIGIN = (0.0, 0.0, 0.0)
N1 = (0.0194, -0.1091, 0.04)
N2 = (-0.0194, 0.1091, 0.04)
SEED_QP = Path(__file__).resolve().parent.parent / "experiments" / "paper_hover_qp.yaml"


def up(n):
    """Robot positions straight above the payload (only the auto hyperplanes look at them)."""
    return ((0.0, 0.0, 1.0),) * n


# ---------------------------------------------------------------------------------------------
# optimality against scipy on random feasible problems


def random_problem(rng, n):
    """A feasible QP: force, hyperplanes (unit normals), limits, smoothing and previous solution.

    Every constraint holds strictly at a random split mu_star of the force, so the problem is
    feasible; half of the normals point from mu_star toward the min-norm split so that they cut
    it off and some constraints are active at the optimum.
    """
    force = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.05, 0.5)])
    spread = rng.normal(scale=0.4 * np.linalg.norm(force) / n, size=(n, 3))
    mu_star = force / n + spread - spread.mean(axis=0)
    scale = np.linalg.norm(force) / n
    hyperplanes = []
    for i in range(n):
        spaces = []
        for _ in range(rng.integers(0, 4)):
            normal = rng.normal(size=3)
            if rng.random() < 0.5:
                normal = force / n - mu_star[i] + 0.3 * scale * rng.normal(size=3)
            normal /= np.linalg.norm(normal)
            slack = rng.uniform(0.001, 0.1) * scale
            spaces.append(Hyperplane(tuple(normal), float(-normal @ mu_star[i] - slack)))
        hyperplanes.append(spaces)
    problem = dict(force=force, hyperplanes=hyperplanes, smoothing=0.0, previous=None, max_tension=None, max_lift=None)
    if rng.random() < 0.5:
        problem["smoothing"] = float(rng.uniform(0.1, 2.0))
        problem["previous"] = mu_star + rng.normal(scale=scale, size=(n, 3))
    if rng.random() < 0.5:
        # the largest polytope value at mu_star sets how small the limit may be
        need = max(abs(np.dot(m, d)) for m in mu_star for d in TENSION_DIRECTIONS) / TENSION_BOUND
        problem["max_tension"] = float(need * rng.uniform(1.01, 1.5))
    if rng.random() < 0.5:
        problem["max_lift"] = float(mu_star[:, 2].max() * rng.uniform(1.01, 1.5))
    return problem


def constraint_rows(problem, n):
    """The exact constraint set as (A_eq, b_eq) and (A_ub, b_ub) with A_ub x <= b_ub, in N."""
    a_eq = np.hstack([np.eye(3)] * n)
    rows, bounds = [], []

    def row(i, d, b):
        r = np.zeros(3 * n)
        r[3 * i : 3 * i + 3] = d
        rows.append(r)
        bounds.append(b)

    for i, spaces in enumerate(problem["hyperplanes"]):
        for h in spaces:
            row(i, np.array(h.normal), -h.offset)
    if problem["max_tension"] is not None:
        b = problem["max_tension"] * TENSION_BOUND
        for i in range(n):
            for d in TENSION_DIRECTIONS:
                row(i, np.array(d), b)
                row(i, -np.array(d), b)
    if problem["max_lift"] is not None:
        for i in range(n):
            row(i, np.array([0.0, 0.0, 1.0]), problem["max_lift"])
    a_ub = np.array(rows).reshape(-1, 3 * n)
    return (a_eq, problem["force"]), (a_ub, np.array(bounds))


def objective(problem):
    lam, prev = problem["smoothing"], problem["previous"]

    def f(x):
        value = 0.5 * x @ x
        if prev is not None:
            d = x - prev.ravel()
            value += lam * d @ d
        return value

    return f


def scipy_solution(problem, n):
    """SLSQP on the same problem, in units of the force magnitude so its tolerances mean something."""
    (a_eq, b_eq), (a_ub, b_ub) = constraint_rows(problem, n)
    s = np.linalg.norm(problem["force"])
    lam, prev = problem["smoothing"], problem["previous"]
    p = None if prev is None else prev.ravel() / s

    def fun(y):
        value = 0.5 * y @ y
        grad = y.copy()
        if p is not None:
            value += lam * (y - p) @ (y - p)
            grad += 2.0 * lam * (y - p)
        return value, grad

    constraints = [{"type": "eq", "fun": lambda y: a_eq @ y - b_eq / s, "jac": lambda y: a_eq}]
    if len(b_ub):
        constraints.append({"type": "ineq", "fun": lambda y: b_ub / s - a_ub @ y, "jac": lambda y: -a_ub})
    y0 = np.tile(problem["force"] / (n * s), n)
    result = minimize(fun, y0, jac=True, method="SLSQP", constraints=constraints,
                      options={"ftol": 1e-15, "maxiter": 1000})
    assert result.success, result.message
    return result.x * s


def solve_qp(problem, n):
    allocator = QpAllocator(
        n,
        hyperplanes=problem["hyperplanes"],
        smoothing=problem["smoothing"],
        max_tension=problem["max_tension"],
        max_lift=problem["max_lift"],
    )
    if problem["previous"] is not None:
        # the smoothing term pulls toward the instance's last feasible solution
        allocator.last_feasible = tuple(tuple(m) for m in problem["previous"])
    return allocator.allocate(tuple(problem["force"]), up(n), ORIGIN)


@pytest.mark.parametrize("n", range(2, 11))
def test_qp_matches_scipy_on_random_feasible_problems(n):
    rng = np.random.default_rng(100 + n)
    active_seen = 0
    for _ in range(5):
        problem = random_problem(rng, n)
        allocation = solve_qp(problem, n)
        assert allocation.status == "solved"
        x = np.array(allocation.mu).ravel()
        reference = scipy_solution(problem, n)
        (a_eq, b_eq), (a_ub, b_ub) = constraint_rows(problem, n)
        # every constraint holds (unit normals, so the residuals are in N)
        assert np.abs(a_eq @ x - b_eq).max() <= 1e-6
        if len(b_ub):
            excess = a_ub @ x - b_ub
            assert excess.max() <= 1e-6
            active_seen += int(np.sum(np.abs(a_ub @ reference - b_ub) < 1e-9))
        assert np.abs(x - reference).max() <= 1e-5
        # neither solution beats the other by more than the solvers' tolerances
        f = objective(problem)
        assert f(x) == pytest.approx(f(reference), rel=1e-6, abs=1e-12)
        if problem["max_tension"] is not None:
            tensions = np.linalg.norm(x.reshape(n, 3), axis=1)
            assert tensions.max() <= problem["max_tension"] + 1e-9
    assert active_seen > 0  # the problems exercise active constraints, not only the min-norm split


def test_tension_polytope_is_inside_the_ball_and_admits_81_percent():
    # vertices of {|mu . d| <= b} for the 7 directions: brute force over direction triples
    b = TENSION_BOUND
    dirs = np.array(TENSION_DIRECTIONS)
    farthest, count = 0.0, 0
    for i in range(7):
        for j in range(i + 1, 7):
            for k in range(j + 1, 7):
                a = dirs[[i, j, k]]
                if abs(np.linalg.det(a)) < 1e-9:
                    continue
                for signs in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
                    x = np.linalg.solve(a, signs * b)
                    if np.all(np.abs(dirs @ x) <= b + 1e-12):
                        farthest = max(farthest, np.linalg.norm(x))
                        count += 1
    assert count > 0 and farthest == pytest.approx(1.0, abs=1e-12)
    # the inscribed radius is the distance to the nearest face: b itself
    assert b >= 0.8 and b == pytest.approx(1.0 / 1.2393, abs=1e-4)


# ---------------------------------------------------------------------------------------------
# the seed example, closed form


def least_norm_on_active_set(force, normals):
    """Least-norm (mu_1..mu_n) with sum = force and n_i . mu_i = 0: the KKT linear system."""
    n = len(normals)
    a = np.zeros((3 + n, 3 * n))
    a[:3] = np.hstack([np.eye(3)] * n)
    for i, normal in enumerate(normals):
        a[3 + i, 3 * i : 3 * i + 3] = normal
    b = np.concatenate([force, np.zeros(n)])
    m = a.shape[0]
    kkt = np.block([[np.eye(3 * n), a.T], [a, np.zeros((m, m))]])
    solution = np.linalg.solve(kkt, np.concatenate([np.zeros(3 * n), b]))
    return solution[: 3 * n].reshape(n, 3)


def test_seed_example_matches_the_closed_form():
    force = np.array([0.0, 0.0, 0.01 * G])
    allocation = QpAllocator(2, [[Hyperplane(N1)], [Hyperplane(N2)]]).allocate(tuple(force), up(2), ORIGIN)
    assert allocation.status == "solved"
    mu = np.array(allocation.mu)
    expected = least_norm_on_active_set(force, [N1, N2])
    assert np.abs(mu - expected).max() <= 1e-7
    # both hyperplanes active, both cables about 20 degrees from vertical, on +y and -y
    assert abs(np.dot(N1, mu[0])) <= 1e-8 and abs(np.dot(N2, mu[1])) <= 1e-8
    for m in mu:
        assert math.degrees(math.acos(m[2] / np.linalg.norm(m))) == pytest.approx(20.0, abs=0.3)
    assert mu[0] == pytest.approx([-0.0031, 0.0174, 0.0491], abs=1e-4)
    assert mu[1] == pytest.approx(-mu[0] * [1, 1, -1], abs=1e-12)
    # the min-norm split breaks both hyperplanes: the QP had to move
    assert np.dot(N1, force / 2) > 0 and np.dot(N2, force / 2) > 0


# ---------------------------------------------------------------------------------------------
# limits and fallbacks


def test_without_active_hyperplanes_the_qp_is_the_min_norm_split():
    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 6):
        force = (rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.05, 0.5))
        share = np.array(force) / n
        # hyperplanes that the equal split holds with room to spare
        inactive = []
        for _ in range(n):
            normal = rng.normal(size=3)
            inactive.append([Hyperplane(tuple(normal), float(-normal @ share - 0.05))])
        for spaces in (None, inactive):
            mu = QpAllocator(n, spaces).allocate(force, up(n), ORIGIN).mu
            assert np.abs(np.array(mu) - share).max() <= 1e-7
            assert np.allclose(mu, MinNorm(n).allocate(force, up(n), ORIGIN).mu, atol=1e-7)


def lift_at_least(fraction_of_force):
    """-mu_z + c <= 0, i.e. mu_z >= c, on both robots (offset in N)."""
    return [[Hyperplane((0.0, 0.0, -1.0), fraction_of_force)] for _ in range(2)]


def test_infeasible_qp_falls_back_to_min_norm_then_to_the_last_feasible_solution():
    fz = 0.1
    force = (0.02, -0.01, fz)

    fresh = QpAllocator(2, lift_at_least(0.6 * fz))
    allocation = fresh.allocate(force, up(2), ORIGIN)
    assert allocation.status != "solved" and "using min_norm" in allocation.status
    assert np.array_equal(allocation.mu, MinNorm(2).allocate(force, up(2), ORIGIN).mu)
    assert np.all(np.isfinite(allocation.mu))

    allocator = QpAllocator(2, lift_at_least(0.6 * fz))
    feasible = allocator.allocate((0.0, 0.0, 2.0 * fz), up(2), ORIGIN)  # each robot can lift 0.6 fz
    assert feasible.status == "solved"
    assert np.allclose(feasible.mu, [(0.0, 0.0, fz)] * 2, atol=1e-7)
    for _ in range(3):  # repeated failures keep the same answer, never NaN
        failed = allocator.allocate(force, up(2), ORIGIN)
        assert failed.status != "solved" and "using last feasible" in failed.status
        assert failed.mu == feasible.mu
        assert np.all(np.isfinite(failed.mu))
    # and the instance recovers once the problem is feasible again
    again = allocator.allocate((0.0, 0.0, 3.0 * fz), up(2), ORIGIN)
    assert again.status == "solved" and np.allclose(np.sum(again.mu, axis=0), (0.0, 0.0, 3.0 * fz), atol=1e-7)


# ---------------------------------------------------------------------------------------------
# solver reuse


def test_solver_is_set_up_once_and_warm_started(monkeypatch):
    calls = []
    original = osqp.OSQP.setup

    def counting_setup(self, *args, **kwargs):
        calls.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(osqp.OSQP, "setup", counting_setup)
    rng = np.random.default_rng(3)
    n = 3
    azimuths = np.radians([90.0, 210.0, 330.0])
    allocators = [QpAllocator(n, auto_hyperplanes=True, safety_angle=math.radians(10)), QpAllocator(n, lift_at_least(0.0))]
    for allocator in allocators:
        for tick in range(200):
            force = (0.02 * math.sin(tick / 20), 0.02 * math.cos(tick / 30), 0.15 + 0.02 * rng.random())
            turn = tick / 100
            positions = tuple(
                (0.5 * math.cos(a + turn), 0.5 * math.sin(a + turn), 0.8 + 0.01 * rng.random()) for a in azimuths
            )
            assert allocator.allocate(force, positions, ORIGIN).status == "solved"
    assert len(calls) == 2 and calls[0] is not calls[1]

    # the same problem twice: the second solve starts from the first one's answer
    allocator = QpAllocator(2, [[Hyperplane(N1)], [Hyperplane(N2)]])
    cold = allocator.allocate((0.0, 0.0, 0.0981), up(2), ORIGIN)
    warm = allocator.allocate((0.0, 0.0, 0.0981), up(2), ORIGIN)
    assert warm.status == cold.status == "solved"
    assert warm.iterations <= cold.iterations


# ---------------------------------------------------------------------------------------------
# automatic hyperplanes


def spread_layout(rng, n, length=1.0):
    """n robots around the payload: one tilt for the team, azimuths evenly spread with jitter."""
    tilt = rng.uniform(math.radians(20), math.radians(45))
    azimuths = rng.uniform(0, 2 * math.pi) + 2 * math.pi * np.arange(n) / n + rng.uniform(-0.3, 0.3, n) * math.pi / n
    return [length * np.array([math.sin(tilt) * math.cos(a), math.sin(tilt) * math.sin(a), math.cos(tilt)])
            for a in azimuths]


def test_auto_hyperplanes_separate_every_pair_by_the_safety_angle():
    rng = np.random.default_rng(11)
    for trial in range(40):
        n = int(rng.integers(3, 7))
        alpha = math.radians(rng.uniform(3.0, 15.0))
        payload = rng.uniform(-1, 1, 3)
        directions = spread_layout(rng, n)
        positions = tuple(tuple(payload + d) for d in directions)
        fz = rng.uniform(0.05, 0.5)
        force = np.array([rng.uniform(-0.2, 0.2) * fz, rng.uniform(-0.2, 0.2) * fz, fz])
        allocation = QpAllocator(n, auto_hyperplanes=True, safety_angle=alpha).allocate(tuple(force), positions, tuple(payload))
        assert allocation.status == "solved", (trial, allocation.status)
        mu = np.array(allocation.mu)
        assert np.all(np.isfinite(mu)) and np.allclose(mu.sum(axis=0), force, atol=1e-7)
        f = force / np.linalg.norm(force)
        for i in range(n):
            # every cable pulls up along the force (no slack or pushing cable)
            assert f @ mu[i] > 0.05 * np.linalg.norm(force) / n
            for j in range(i + 1, n):
                d = directions[j] - directions[i]
                m = d - (d @ f) * f
                m /= np.linalg.norm(m)
                for k, side in ((i, -1.0), (j, 1.0)):
                    # in the plane spanned by f and m, the cable leans at least alpha past the
                    # bisecting plane, on its own robot's side
                    lean = math.atan2(side * (m @ mu[k]), f @ mu[k])
                    assert lean >= alpha - 1e-6, (trial, i, j, k, lean, alpha)
                    # so the robot keeps l tan(alpha) cos(tilt from f) from the plane
                    u = mu[k] / np.linalg.norm(mu[k])
                    assert side * (m @ u) >= math.tan(alpha) * (f @ u) - 1e-7


def test_auto_hyperplanes_for_robots_seen_in_the_same_direction():
    force = (0.01, 0.0, 0.15)
    for positions in (
        ((0.0, 0.0, 1.0), (0.0, 0.0, 1.0)),
        ((0.3, 0.2, 0.9), (0.3, 0.2, 0.9), (-0.4, 0.1, 0.9)),
    ):
        n = len(positions)
        allocator = QpAllocator(n, auto_hyperplanes=True, safety_angle=math.radians(10))
        allocation = allocator.allocate(force, positions, ORIGIN)
        assert allocation.status == "solved"
        mu = np.array(allocation.mu)
        assert np.all(np.isfinite(mu)) and np.allclose(mu.sum(axis=0), force, atol=1e-7)
        # the coincident pair is pulled apart all the same, along the fixed axis f x e1
        f = np.array(force) / np.linalg.norm(force)
        m = np.cross(f, (1.0, 0.0, 0.0))
        m /= np.linalg.norm(m)
        assert math.atan2(-m @ mu[0], f @ mu[0]) >= math.radians(10) - 1e-6
        assert math.atan2(m @ mu[1], f @ mu[1]) >= math.radians(10) - 1e-6


def test_pair_hyperplanes_rows():
    directions = ((0.0, 0.6, 0.8), (0.0, -0.6, 0.8), (0.6, 0.0, 0.8))
    rows = pair_hyperplanes(directions, (0.0, 0.0, 2.0), math.radians(20))
    assert [r for r, _ in rows] == [0, 1, 0, 2, 1, 2]
    # robot 0 (on +y) against robot 1 (on -y): m points to -y, the row leans mu_0 toward +y
    assert rows[0][1] == pytest.approx((0.0, -1.0, math.tan(math.radians(20))))
    assert rows[1][1] == pytest.approx((0.0, 1.0, math.tan(math.radians(20))))


# ---------------------------------------------------------------------------------------------
# the spec side: hover check and default safety angle


def seed_qp_dict():
    return yaml.safe_load(SEED_QP.read_text())


def config_of(data):
    return resolve(parse_spec(yaml.safe_dump(data, sort_keys=False), source="x.yaml"))


def hover_error(data):
    config = config_of(data)
    with pytest.raises(InputError) as info:
        check(config, "x.yaml")
    message = str(info.value)
    assert len(message.splitlines()) == 1, message
    return message


def test_shipped_qp_spec_passes_the_hover_check():
    config = resolve(parse_spec(SEED_QP.read_text(), source=str(SEED_QP)))
    check(config, str(SEED_QP))
    state = Team.from_config(config)[1]
    positions = tuple(r.position for r in state.robots)
    weight = (0.0, 0.0, config.payload.mass * config.gravity)
    allocation = make_allocator(config).allocate(weight, positions, ORIGIN)
    assert allocation.status == "solved"
    assert allocation.mu[0][1] > 0 > allocation.mu[1][1]  # cf1 on +y, cf2 on -y


def test_hover_check_rejects_constraints_that_cannot_hold():
    data = seed_qp_dict()
    data["controller"]["qp"]["max_weight_share"] = 0.4
    message = hover_error(data)
    assert message.startswith("x.yaml: controller.qp.max_weight_share:")

    data = seed_qp_dict()
    data["controller"]["qp"]["max_tension"] = 0.04  # two cables, 0.098 N payload
    assert hover_error(data).startswith("x.yaml: controller.qp.max_tension:")

    # each robot must lift more than 60 % of the weight: contradictory
    data = seed_qp_dict()
    for robot in data["robots"]:
        robot["hyperplanes"] = [{"normal": [0, 0, -1], "offset": 0.6 * 0.01 * G}]
    message = hover_error(data)
    assert message.startswith("x.yaml: controller.qp:") and "robots' hyperplanes" in message

    # a share that is only just enough still passes
    data = seed_qp_dict()
    data["controller"]["qp"]["max_weight_share"] = 0.5
    check(config_of(data), "x.yaml")


def test_hover_check_ignores_min_norm_specs():
    data = seed_qp_dict()
    data["controller"]["allocation"] = "min_norm"
    data["controller"]["qp"]["max_weight_share"] = 0.4
    check(config_of(data), "x.yaml")


def test_default_safety_angle_comes_from_the_collision_distance():
    data = seed_qp_dict()
    data["controller"]["qp"] = {"hyperplanes": "auto"}
    data["robots"][1]["cable"]["length"] = 0.7
    data["collision_distance"] = 0.1
    config = config_of(data)
    assert config.controller.qp.safety_angle == pytest.approx(math.asin(0.1 / 0.7), abs=1e-15)
    assert make_allocator(config).safety_angle == pytest.approx(math.asin(0.1 / 0.7), abs=1e-15)

    data["controller"]["qp"]["safety_angle"] = 12.5
    assert config_of(data).controller.qp.safety_angle == pytest.approx(math.radians(12.5), abs=1e-15)

    # a collision distance longer than the cable caps the angle at 90 degrees instead of failing
    data["controller"]["qp"] = {"hyperplanes": "auto"}
    data["collision_distance"] = 2.0
    assert config_of(data).controller.qp.safety_angle == pytest.approx(math.pi / 2)

    # given hyperplanes: no automatic rows at all
    assert make_allocator(resolve(parse_spec(SEED_QP.read_text()))).auto_hyperplanes is False


@pytest.mark.parametrize("n", [3, 5, 8, 10])
def test_a_ring_settles_where_its_hyperplanes_lean_its_cable_forces(n):
    """n robots evenly spaced in a ring at hover: the QP leans every cable force by
    atan(tan(alpha) / sin(180 deg / n)) from F_d (docs/spec.md, "Rings of robots"), whatever
    the ring's cable angle, and the safety angle atan(tan(theta) sin(180 deg / n)) leans them
    exactly along cables theta from vertical, so that ring stays where it is."""
    weight = 0.005 * n * 9.81
    alpha = math.radians(5.74)
    theta = math.radians(35.0)
    held = math.atan(math.tan(theta) * math.sin(math.pi / n))
    for safety, lean in ((alpha, math.atan(math.tan(alpha) / math.sin(math.pi / n))), (held, theta)):
        for from_vertical in (math.radians(20.0), theta, math.radians(50.0)):
            azimuths = [2.0 * math.pi * i / n for i in range(n)]
            positions = tuple((math.sin(from_vertical) * math.cos(a), math.sin(from_vertical) * math.sin(a),
                               math.cos(from_vertical)) for a in azimuths)
            allocation = QpAllocator(n, auto_hyperplanes=True, safety_angle=safety).allocate(
                (0.0, 0.0, weight), positions, (0.0, 0.0, 0.0))
            assert allocation.status == "solved"
            for mu, a in zip(allocation.mu, azimuths):
                outward = mu[0] * math.cos(a) + mu[1] * math.sin(a)
                assert math.atan2(outward, mu[2]) == pytest.approx(lean, abs=1e-5)
                assert abs(mu[1] * math.cos(a) - mu[0] * math.sin(a)) < 1e-6  # no sideways pull


# -- rigid payloads: the seed's Eq. (3) -------------------------------------------------------


def rotation_of(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def wrench_of(mu, attachments, attitude):
    """The force (world) and the moment (body frame) the cable forces exert on the payload."""
    R = rotation_of(attitude)
    mu = np.asarray(mu)
    return mu.sum(axis=0), sum(np.cross(r, R.T @ m) for r, m in zip(attachments, mu))


def random_rigid(rng, n):
    attitude = rng.normal(size=4)
    attitude /= np.linalg.norm(attitude)
    attachments = [tuple(rng.uniform(-0.15, 0.15, 3)) for _ in range(n)]
    force = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.2, 0.6)])
    moment = rng.uniform(-0.005, 0.005, 3)
    return tuple(attitude), attachments, tuple(force), tuple(moment)


@pytest.mark.parametrize("n", [3, 4, 6])
def test_rigid_min_norm_exerts_the_wrench_with_the_least_force(n):
    """Eq. (4): the cable forces exert F_d and M_d (Eq. 3) and are the least-squares smallest
    such forces: orthogonal to every force split that exerts nothing."""
    rng = np.random.default_rng(200 + n)
    for _ in range(20):
        attitude, attachments, force, moment = random_rigid(rng, n)
        mu = np.array(MinNorm(n, attachments).allocate(force, (), ORIGIN, moment, attitude).mu)
        F, M = wrench_of(mu, attachments, attitude)
        assert np.abs(F - force).max() <= 1e-12 and np.abs(M - np.array(moment)).max() <= 1e-12
        R = rotation_of(attitude)
        # the null space of Eq. (3): body-frame splits with no net force or moment
        P = np.vstack([np.hstack([np.eye(3)] * n),
                       np.hstack([np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]) for r in attachments])])
        null = np.linalg.svd(P)[2][6:]
        body = np.concatenate([R.T @ m for m in mu])
        assert np.abs(null @ body).max() <= 1e-12


def test_a_bar_exerts_the_moments_it_can():
    """Two attachment points: no moment about the line through them; the allocation exerts the
    force and the rest of the moment."""
    attachments = [(-0.1, 0.0, 0.0), (0.1, 0.0, 0.0)]
    attitude = (0.0, 0.0, math.sin(0.3), math.cos(0.3))
    force, moment = (0.01, -0.02, 0.3), (0.004, 0.002, -0.001)
    for allocator in (MinNorm(2, attachments), QpAllocator(2, attachments=attachments)):
        allocation = allocator.allocate(force, ((0, 0.5, 1), (0, -0.5, 1)), ORIGIN, moment, attitude)
        assert allocation.status == "solved"
        F, M = wrench_of(allocation.mu, attachments, attitude)
        assert np.abs(F - force).max() <= 1e-6
        assert np.abs(M - (0.0, 0.002, -0.001)).max() <= 1e-6  # the bar's own axis is body x


def test_with_every_cable_at_the_centre_the_rigid_allocation_is_the_point_masss():
    rng = np.random.default_rng(210)
    centre = [(0.0, 0.0, 0.0)] * 3
    for _ in range(10):
        attitude, _, force, _ = random_rigid(rng, 3)
        positions = tuple(tuple(rng.uniform(-1, 1, 2)) + (1.0,) for _ in range(3))
        point = QpAllocator(3, auto_hyperplanes=True, safety_angle=0.2).allocate(force, positions, ORIGIN)
        rigid = QpAllocator(3, auto_hyperplanes=True, safety_angle=0.2, attachments=centre).allocate(
            force, positions, ORIGIN, (0.0, 0.0, 0.0), attitude)
        assert point.status == rigid.status == "solved"
        assert np.abs(np.array(point.mu) - np.array(rigid.mu)).max() <= 1e-6
        split = MinNorm(3, centre).allocate(force, positions, ORIGIN, (0.0, 0.0, 0.0), attitude).mu
        assert np.abs(np.array(split) - np.array(force) / 3).max() <= 1e-12


@pytest.mark.parametrize("n", [3, 4, 5])
def test_rigid_qp_matches_quadprog_on_random_feasible_problems(n):
    """The QP with Eq. (3) as its equality and given hyperplanes (some of them active), against
    quadprog's dual active-set solve of the same problem in double."""
    quadprog = pytest.importorskip("quadprog")
    rng = np.random.default_rng(220 + n)
    active = compared = 0
    for _ in range(20):
        attitude, attachments, force, moment = random_rigid(rng, n)
        split = np.array(MinNorm(n, attachments).allocate(force, (), ORIGIN, moment, attitude).mu)
        # one hyperplane per robot through a point short of its min-norm force: it cuts that off
        planes = []
        for m in split:
            normal = rng.normal(size=3)
            normal /= np.linalg.norm(normal)
            normal = normal if normal @ m > 0 else -normal
            planes.append([Hyperplane(tuple(normal), float(-(normal @ m) + 0.02 * np.linalg.norm(m)))])
        allocation = QpAllocator(n, planes, attachments=attachments).allocate(force, (), ORIGIN, moment, attitude)
        R = rotation_of(attitude)
        A_eq = np.vstack([np.hstack([np.eye(3)] * n),
                          np.hstack([np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]) @ R.T
                                     for r in attachments])])
        b_eq = np.concatenate([force, moment])
        A_ub = np.zeros((n, 3 * n))
        b_ub = np.zeros(n)
        for i, (h,) in enumerate(planes):
            A_ub[i, 3 * i : 3 * i + 3] = h.normal
            b_ub[i] = -h.offset
        try:  # quadprog: min 1/2 x^T G x - a^T x s.t. C^T x >= b, the first meq equalities
            reference = quadprog.solve_qp(np.eye(3 * n), np.zeros(3 * n), np.vstack([A_eq, -A_ub]).T,
                                          np.concatenate([b_eq, -b_ub]), meq=6)[0]
        except ValueError:  # quadprog finds it infeasible: nothing to compare with
            continue
        compared += 1
        assert allocation.status == "solved"
        x = np.array(allocation.mu).ravel()
        assert np.abs(A_eq @ x - b_eq).max() <= 1e-6 and (A_ub @ x - b_ub).max() <= 1e-6
        assert np.abs(x - reference).max() <= 1e-5
        active += int(np.sum(np.abs(A_ub @ reference - b_ub) < 1e-9))
    assert compared >= 15 and active > 0
