"""The firmware's float32 QP on 10,000 random feasible allocations of every kind ct_qp_build makes
(given hyperplanes, the pairs' automatic ones, the tension polytope, the lift limit, smoothing),
for teams of 2 to 10, cold and warm started, against double precision (quadprog, Goldfarb and
Idnani's dual method in float64):

- none is reported infeasible (or stopped): zero false infeasibilities;
- every answer holds every row to 1e-6 N as a distance (the excess over the row's bound divided
  by its normal's length) and delivers sum mu_i = F (to float32's rounding of the sum);
- it is the optimum, to 1e-4 of |F|.

An instance counts when it is feasible with room (some split holds every row with 1e-4 of |F|
to spare, found in double) and well conditioned: the optimum's multipliers,
the objective's sensitivity to each row's bound, are at most |F|. Above that the optimum pits
the cable forces against each other, the pulls' rounding in float32 is larger than the rows'
tolerance, and the solver must say so rather than answer wrongly: on every other feasible
instance met on the way, an answer it gives holds the rows and the sum as above, and is as
close to the optimum as 1e-4 of |F| times the multipliers' ratio to |F|.
"""

import math

import numpy as np
import quadprog

from cabletrans_cli.firmware.native import ffi, lib

INSTANCES = 10_000
MARGIN = 1e-4  # of |F|: what counts as feasible
DISTANCE = 1e-6  # N, rows held to
EQUALITY_ABS, EQUALITY_REL = 1e-7, 1e-5  # |sum mu_i - F| per axis: N, of |F| (float32 sums)
AGREEMENT = 1e-4  # of |F|, against OSQP in double


def set_vec(target, values):
    target.x, target.y, target.z = (float(c) for c in values)


def random_build(rng):
    """ct_params and ct_input for ct_qp_build: n robots about a payload at the origin, the force
    about the weight, each kind of row drawn at random. Returns (params, input, force, previous)."""
    n = int(rng.integers(2, 11))
    p = ffi.new("ct_params *")
    p.team_size = n
    p.allocation = lib.CT_ALLOC_QP
    p.qp_tolerance = 1e-7
    p.qp_max_iterations = 4000
    weight = 0.005 * n * 9.81
    force = np.array([0.0, 0.0, weight]) + rng.normal(scale=0.15 * weight, size=3)
    azimuth = np.sort(rng.uniform(0.0, 2.0 * math.pi, size=n))
    polar = np.radians(rng.uniform(15.0, 50.0, size=n))
    cables = np.stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)], axis=1)
    share = weight / n
    for i in range(n):
        count = int(rng.integers(0, lib.CT_MAX_HYPERPLANES + 1)) if rng.random() < 0.5 else 0
        p.hyperplane_count[i] = count
        for k in range(count):
            normal = rng.normal(size=3)
            normal /= np.linalg.norm(normal)
            # the even split's share along this cable holds with room to spare
            set_vec(p.hyperplanes[i][k].normal, normal)
            p.hyperplanes[i][k].offset = -(float(normal @ (share * cables[i])) + rng.uniform(0.05, 1.0) * share)
    p.auto_hyperplanes = int(rng.random() < 0.6)
    p.safety_angle = math.radians(rng.uniform(0.0, 20.0))
    p.max_tension = float(rng.uniform(1.2, 4.0) * share) if rng.random() < 0.4 else 0.0
    p.max_lift = float(rng.uniform(1.2, 4.0) * share) if rng.random() < 0.4 else 0.0
    previous = None
    if rng.random() < 0.5:
        p.smoothing = float(rng.uniform(0.1, 2.0))
        previous = share * cables + rng.normal(scale=0.3 * share, size=(n, 3))
    inp = ffi.new("ct_input *")
    set_vec(inp.payload_position, (0.0, 0.0, 0.0))
    for i in range(n):
        set_vec(inp.team_positions[i], cables[i] + rng.normal(scale=0.05, size=3))
    return p, inp, force, previous


def build(p, inp, force, previous, qp=None):
    """ct_qp_build's rows, into qp (a new one by default; the solver's cache in it is kept)."""
    qp = qp if qp is not None else ffi.new("ct_qp *")
    prev = ffi.NULL
    if previous is not None:
        prev = ffi.new("ct_vec3[]", lib.CT_MAX_ROBOTS)
        for i, v in enumerate(previous):
            set_vec(prev[i], v)
    f = ffi.new("ct_vec3 *")
    set_vec(f, force)
    lib.ct_qp_build(p, inp, f[0], prev, qp)
    return qp


def arrays(qp):
    """The built problem in double: (n, force, robot, normal, bound, smoothing, previous)."""
    n, m = qp.team_size, qp.rows
    robot = np.array([qp.robot[r] for r in range(m)], dtype=int)
    normal = np.array([[qp.normal[r].x, qp.normal[r].y, qp.normal[r].z] for r in range(m)]).reshape(-1, 3)
    bound = np.array([qp.bound[r] for r in range(m)])
    force = np.array([qp.force.x, qp.force.y, qp.force.z])
    previous = np.array([[qp.previous[i].x, qp.previous[i].y, qp.previous[i].z] for i in range(n)])
    return n, force, robot, normal, bound, float(qp.smoothing), previous


def dense(n, robot, normal):
    a = np.zeros((len(robot), 3 * n))
    for r, (i, g) in enumerate(zip(robot, normal)):
        a[r, 3 * i : 3 * i + 3] = g
    return np.hstack([np.eye(3)] * n), a


def roomy(n, force, robot, normal, bound, room):
    """Does some split hold every row with room (N) to spare, room |normal_r| below its bound?
    In double: quadprog finds a point of the rows moved in by that much, or none."""
    a_eq, a_ub = dense(n, robot, normal)
    tightened = bound - room * np.linalg.norm(normal, axis=1)
    try:
        quadprog.solve_qp(np.eye(3 * n), np.zeros(3 * n), np.vstack([a_eq, -a_ub]).T, np.r_[force, -tightened], meq=3)
    except ValueError:  # "constraints are inconsistent, no solution"
        return False
    return True


def reference(n, force, robot, normal, bound, smoothing, previous):
    """(optimum, largest multiplier of a row) in double, by quadprog."""
    a_eq, a_ub = dense(n, robot, normal)
    hessian = np.eye(3 * n) * (1.0 + 2.0 * smoothing)
    linear = 2.0 * smoothing * previous.ravel()
    # quadprog: minimise 1/2 x G x - a x subject to C^T x >= b, the first meq with equality
    constraints = np.vstack([a_eq, -a_ub]).T
    result = quadprog.solve_qp(hessian, linear, constraints, np.r_[force, -bound], meq=3)
    # the objective's gradient scaled like ours (1/2 |mu|^2 + smoothing |mu - prev|^2)
    return result[0].reshape(n, 3), float(np.max(result[4][3:], initial=0.0))


def solve(qp, warm):
    mu = ffi.new("ct_vec3[]", lib.CT_MAX_ROBOTS)
    iterations = ffi.new("int *")
    status = lib.ct_qp_solve(qp, warm, mu, iterations)
    return status, np.array([[mu[i].x, mu[i].y, mu[i].z] for i in range(qp.team_size)])


def answer_error(problem, mu, solution, conditioning=1.0):
    """Why the answer misses (None if it meets every bound); the distance from the optimum may
    grow with the conditioning, the largest multiplier over |F| (at least 1)."""
    n, force, robot, normal, bound, _, _ = problem
    distance = ((normal * mu[robot]).sum(axis=1) - bound) / np.linalg.norm(normal, axis=1)
    if distance.max(initial=0.0) > DISTANCE:
        return f"a row broken by {distance.max():.3g} N"
    miss = np.abs(mu.sum(axis=0) - force).max()
    if miss > EQUALITY_ABS + EQUALITY_REL * np.linalg.norm(force):
        return f"sum mu misses F by {miss:.3g} N"
    error = np.abs(mu - solution).max() / np.linalg.norm(force)
    if error > AGREEMENT * conditioning:
        return f"{error:.3g} of |F| from the double-precision optimum"
    return None


def solve_both(p, inp, force, previous, qp, rng):
    """(status, mu) cold, then warm as the controller runs: the last tick's active set and
    factor, from the same rows built for a force a little elsewhere."""
    cold = solve(qp, ffi.NULL)
    warm = ffi.new("ct_qp_warm *")
    nearby = force + rng.normal(scale=0.02 * np.linalg.norm(force), size=3)
    ticks = build(p, inp, nearby, previous)
    solve(ticks, warm)
    return {"cold": cold, "warm": solve(build(p, inp, force, previous, ticks), warm)}


def test_qp_solves_ten_thousand_random_feasible_allocations_cold_and_warm():
    rng = np.random.default_rng(2026)
    counted = ill = reported = active = 0
    kinds = {"given": 0, "auto": 0, "tension": 0, "lift": 0, "smoothing": 0}
    while counted < INSTANCES:
        p, inp, force, previous = random_build(rng)
        qp = build(p, inp, force, previous)
        problem = arrays(qp)
        n, f, robot, normal, bound, smoothing, _ = problem
        if not roomy(n, f, robot, normal, bound, MARGIN * np.linalg.norm(f)):
            continue
        solution, multiplier = reference(*problem)
        conditioning = max(1.0, multiplier / np.linalg.norm(f))
        well = conditioning == 1.0
        for start, (status, mu) in solve_both(p, inp, force, previous, qp, rng).items():
            what = f"instance {counted + ill + 1} ({n} robots, {start})"
            if well:
                assert status == lib.CT_QP_SOLVED, f"{what}: status {status} on a feasible problem"
            if status == lib.CT_QP_SOLVED:
                why = answer_error(problem, mu, solution, conditioning)
                assert why is None, f"{what}: {why}"
            else:
                reported += 1
        if not well:
            ill += 1
            continue
        counted += 1
        kinds["given"] += sum(p.hyperplane_count[i] for i in range(n)) > 0
        kinds["auto"] += p.auto_hyperplanes
        kinds["tension"] += p.max_tension > 0.0
        kinds["lift"] += p.max_lift > 0.0
        kinds["smoothing"] += smoothing > 0.0
        active += int(np.sum((normal * solution[robot]).sum(axis=1) > bound - 1e-9)) if len(bound) else 0
    assert min(kinds.values()) >= INSTANCES // 5, kinds  # every kind of row is well represented
    assert active >= INSTANCES  # on average an active row or more: not the even split
    assert ill <= INSTANCES // 2, ill  # most random instances are well conditioned
