"""Cable-force allocation: split the payload force F_d into desired cable forces mu_i.

Every allocator answers with all robots' forces; each robot's controller instance runs its
own allocator and applies its own row, so the team needs no coordinator.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import AllocationMethod, Hyperplane, TeamConfig
from cabletrans_cli.control.interface import LAST_FEASIBLE, MIN_NORM, SOLVED, Allocation, fallback_status
from cabletrans_cli.vec3 import Quat, Vec


class Wrench:
    """The seed's Eq. (3) for a rigid payload with cables attached at r_i (body frame):
    P [R0^T mu_1; ...; R0^T mu_n] = [R0^T F_d; M_d], P = [I ... I; hat(r_1) ... hat(r_n)].

    About the attachment points' centroid c (arms d_i = r_i - c, sum d_i = 0) the force and the
    moment decouple: sum mu_i = F_d and sum d_i x R0^T mu_i = M_d - c x R0^T F_d, the moment
    rows' Gram matrix being J = sum |d_i|^2 I - d_i d_i^T, fixed by the attachments. Where J is
    singular (points on a line: no moment about it; all at one point: none), the moment about
    c that the cables cannot exert is dropped and the force kept, as the firmware does
    (firmware/src/wrench.c)."""

    RANK_FLOOR = 1e-5  # J's eigenvalues below this share of the largest count as zero

    def __init__(self, attachments: Sequence[Vec]):
        self.attachments = [tuple(float(c) for c in r) for r in attachments]
        r = np.array(self.attachments, dtype=float)
        centroid = r.mean(axis=0)
        arms = r - centroid
        J = sum(np.dot(d, d) * np.eye(3) - np.outer(d, d) for d in arms)
        lam, V = np.linalg.eigh(J)
        kept = lam > self.RANK_FLOOR * max(lam.max(), 0.0)
        # as tuples: each tick's few 3-vector products are faster in plain Python than in numpy
        self.centroid = tuple(centroid.tolist())
        self.arms = [tuple(d.tolist()) for d in arms]
        self.inverse = tuple(((V[:, kept] / lam[kept]) @ V[:, kept].T).ravel().tolist())  # J^+, row-major
        self.range = tuple((V[:, kept] @ V[:, kept].T).ravel().tolist())  # J J^+: the moments about c the cables can exert

    def _about_centroid(self, force: Vec, moment: Vec, attitude: Quat):
        """(R0, R0^T F_d, M_d - c x R0^T F_d)."""
        R = v.quat_to_matrix(attitude)
        body_force = v.mat_t_vec(R, force)
        return R, body_force, v.sub(moment, v.cross(self.centroid, body_force))

    def target(self, force: Vec, moment: Vec, attitude: Quat) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R0, the force and the moment the cables can exert closest to (F_d, M_d): world force,
        body moment about the payload's centre)."""
        R, body_force, about = self._about_centroid(force, moment, attitude)
        reachable = v.add(v.mat_vec(self.range, about), v.cross(self.centroid, body_force))
        return np.array(R).reshape(3, 3), np.asarray(force, dtype=float), np.array(reachable)

    def min_norm(self, force: Vec, moment: Vec, attitude: Quat) -> tuple[Vec, ...]:
        """Seed Eq. (4), the minimum-norm solution: mu_i = R0 (R0^T F_d / n + (J^+ M_c) x d_i)."""
        R, body_force, about = self._about_centroid(force, moment, attitude)
        z = v.mat_vec(self.inverse, about)
        share = v.scale(1.0 / len(self.attachments), body_force)
        return tuple(v.mat_vec(R, v.add(share, v.cross(z, d))) for d in self.arms)


def hat(r: Sequence[float]) -> np.ndarray:
    """The cross-product matrix: hat(r) x = r x x."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class MinNorm:
    """Minimum-norm allocation (seed Eq. 4): F_d / n each for a point mass; with a rigid
    payload's attachment points, the minimum-norm solution of Eq. (3)."""

    method = AllocationMethod.min_norm.value

    def __init__(self, team_size: int, attachments: Sequence[Vec] | None = None):
        self.team_size = team_size
        self.wrench = Wrench(attachments) if attachments is not None else None

    def allocate(self, force: Vec, robot_positions: tuple[Vec, ...], payload_position: Vec,
                 moment: Vec | None = None, attitude: Quat | None = None) -> Allocation:
        """moment (N m, body frame) and attitude (the payload's): a rigid payload's only."""
        if self.wrench is not None:
            return Allocation(self.wrench.min_norm(force, moment, attitude), self.method, SOLVED)
        share = v.scale(1.0 / self.team_size, force)
        return Allocation(tuple(share for _ in range(self.team_size)), self.method, SOLVED)


# A polytope inside the ball |mu| <= T: |mu . d| <= b for the 3 axes and 4 diagonals d.
# Its farthest vertex, (b, (sqrt 3 - 1) b, 0) and permutations, lies at 1.2393 b, so
# b = T / 1.2393 keeps |mu| <= T while admitting at least 81 % of T in any direction.
TENSION_DIRECTIONS = tuple(
    v.normalize(d)
    for d in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1), (1, 1, -1), (1, -1, 1), (-1, 1, 1))
)
TENSION_BOUND = 1.0 / math.sqrt(1.0 + (math.sqrt(3.0) - 1.0) ** 2)


def pair_hyperplanes(
    directions: tuple[Vec, ...], force: Vec, safety_angle: float
) -> list[tuple[int, Vec]]:
    """Separating hyperplanes for every pair of robots, from their directions seen from the payload.

    For robots i and j the plane contains the payload force direction f and bisects the two
    robots; robot i's force must lean away from j by at least safety_angle beyond that plane:
    (m_ij + tan(safety_angle) f) . mu_i <= 0, with m_ij the unit vector from i towards j
    perpendicular to f. Returns (robot, normal) rows, offsets zero.
    """
    fn = v.norm(force)
    f = v.scale(1.0 / fn, force) if fn > 1e-9 else v.E3
    tilt = v.scale(math.tan(safety_angle), f)
    rows = []
    for i in range(len(directions)):
        for j in range(i + 1, len(directions)):
            d = v.sub(directions[j], directions[i])
            m = v.sub(d, v.scale(v.dot(d, f), f))
            mn = v.norm(m)
            if mn < 1e-9:  # robots seen in the same direction: separate them along a fixed axis
                m = v.cross(f, (1.0, 0.0, 0.0))
                if v.norm(m) < 1e-6:
                    m = v.cross(f, (0.0, 1.0, 0.0))
                mn = v.norm(m)
            m = v.scale(1.0 / mn, m)
            rows.append((i, v.add(m, tilt)))
            rows.append((j, v.sub(tilt, m)))
    return rows


class QpAllocator:
    """The seed's QP (Eq. 9) solved with OSQP, set up once and updated every tick:

        minimise   1/2 sum |mu_i|^2 + smoothing sum |mu_i - mu_i,previous|^2
        subject to sum_i mu_i = F_d,  n^T mu_i + a <= 0 for every hyperplane of robot i,
                   |mu_i| <= max_tension (polytope), e3 . mu_i <= max_lift (weight limit).

    An infeasible or unconverged solve never reaches the motors: the last feasible solution
    is reused (else the min-norm split) and the status says so.
    """

    method = AllocationMethod.qp.value

    def __init__(
        self,
        team_size: int,
        hyperplanes: list[list[Hyperplane]] | None = None,
        auto_hyperplanes: bool = False,
        safety_angle: float = 0.0,
        smoothing: float = 0.0,
        max_tension: float | None = None,
        max_lift: float | None = None,
        tolerance: float = 1e-7,
        max_iterations: int = 4000,
        attachments: Sequence[Vec] | None = None,
    ):
        """attachments: a rigid payload's cable attachment points (m, body frame): the equality
        is then Eq. (3), the force's and the moment's 6 rows; None: a point mass, sum mu_i = F_d."""
        import osqp
        import scipy.sparse as sparse

        self.n = n = team_size
        self.hyperplanes = hyperplanes or [[] for _ in range(n)]
        self.auto_hyperplanes = auto_hyperplanes
        self.safety_angle = safety_angle
        self.smoothing = smoothing
        self.min_norm = MinNorm(n, attachments)
        self.wrench = self.min_norm.wrench
        self.last_feasible: tuple[Vec, ...] | None = None
        self.tolerance = tolerance

        # Constraint rows as (robot or None for the equality, normal, lower, upper); the auto
        # rows' normals change every tick, their sparsity pattern does not.
        rows: list[tuple[int | None, Vec, float, float]] = [
            (None, axis, 0.0, 0.0) for axis in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        ]
        if self.wrench is not None:  # the moment's rows: each robot's coefficients turn with the payload
            rows += [(None, (1.0, 1.0, 1.0), 0.0, 0.0)] * 3
        self._equalities = len(rows)
        for i, spaces in enumerate(self.hyperplanes):
            rows += [(i, tuple(h.normal), -math.inf, -h.offset) for h in spaces]
        self._auto_start = len(rows)
        if auto_hyperplanes:
            rows += [(i, v.E3, -math.inf, 0.0) for i, _ in pair_hyperplanes(((0.0, 0.0, 1.0),) * n, v.E3, 0.0)]
        self._auto_rows = [r[0] for r in rows[self._auto_start :]]
        if max_tension is not None:
            bound = max_tension * TENSION_BOUND
            rows += [(i, d, -bound, bound) for i in range(n) for d in TENSION_DIRECTIONS]
        if max_lift is not None:
            rows += [(i, v.E3, -math.inf, max_lift) for i in range(n)]

        # CSC data in a fixed order: entry (row r, column 3 i + k). The equality rows span all
        # robots; every other row touches one robot's three columns.
        entries = []
        for r, (robot, normal, _, _) in enumerate(rows):
            for i in range(n) if robot is None else (robot,):
                entries += [(r, 3 * i + k, normal[k]) for k in range(3)]
        r_idx = np.array([e[0] for e in entries])
        c_idx = np.array([e[1] for e in entries])
        values = np.array([e[2] for e in entries])
        order = np.lexsort((r_idx, c_idx))  # CSC order: by column, then row
        self._slot = np.empty(len(entries), dtype=int)
        self._slot[order] = np.arange(len(entries))  # entry -> position in the CSC data
        # Built by hand so explicit zeros stay: the pattern must not change between ticks.
        indptr = np.searchsorted(c_idx[order], np.arange(3 * n + 1))
        A = sparse.csc_matrix((values[order], r_idx[order], indptr), shape=(len(rows), 3 * n))
        self._Ax = A.data  # CSC values handed to OSQP; the auto rows rewrite theirs
        self._dense = A.toarray()  # the same rows, dense: cheap to check a solution against
        # bounds as OSQP takes them (infinite ones at its OSQP_INFTY): handed to it every tick
        infinity = osqp.constant("OSQP_INFTY")
        self._lower = np.array([max(r[2], -infinity) for r in rows])
        self._upper = np.array([min(r[3], infinity) for r in rows])
        self._auto_first_entry = self._equalities * 3 * n + 3 * sum(len(s) for s in self.hyperplanes)
        # the moment rows' entries: row 3 + k, robot i, column 3 i + j at entry 9 n + 3 n k + 3 i + j
        self._moment_slots = self._slot[9 * n : 18 * n] if self.wrench is not None else None
        P = sparse.identity(3 * n, format="csc") * (1.0 + 2.0 * smoothing)
        self._solver = osqp.OSQP()
        self._solver.setup(
            P,
            np.zeros(3 * n),
            A,
            self._lower,
            self._upper,
            verbose=False,
            eps_abs=tolerance,
            eps_rel=tolerance,
            max_iter=max_iterations,
            polishing=True,
            warm_starting=True,
        )
        # The compiled solver under OSQP's Python interface, called directly every tick: the
        # same update and solve, without the interface's per-call checks and result objects
        # (twice the solve's own time at this size).
        self._core = self._solver._solver

    def allocate(self, force: Vec, robot_positions: tuple[Vec, ...], payload_position: Vec,
                 moment: Vec | None = None, attitude: Quat | None = None) -> Allocation:
        """moment (N m, body frame) and attitude (the payload's): a rigid payload's only."""
        lower, upper = self._lower, self._upper
        points = [payload_position] * self.n
        if self.wrench is None:
            lower[:3] = force
            upper[:3] = force
        else:
            R, reachable_force, reachable_moment = self.wrench.target(force, moment, attitude)
            lower[:3] = upper[:3] = reachable_force
            lower[3:6] = upper[3:6] = R @ reachable_moment  # sum (R0 r_i) x mu_i = R0 M_d
            arms = [R @ np.array(r) for r in self.wrench.attachments]
            coefficients = np.concatenate([np.concatenate([hat(arm)[k] for arm in arms]) for k in range(3)])
            self._Ax[self._moment_slots] = coefficients
            self._dense[3:6] = coefficients.reshape(3, 3 * self.n)
            points = [tuple(np.add(payload_position, arm).tolist()) for arm in arms]
        q = None
        if self.auto_hyperplanes:
            directions = tuple(v.normalize(v.sub(p, point)) for p, point in zip(robot_positions, points))
            k = self._auto_first_entry
            for row, (i, normal) in enumerate(pair_hyperplanes(directions, force, self.safety_angle), self._auto_start):
                self._Ax[self._slot[k : k + 3]] = normal
                self._dense[row, 3 * i : 3 * i + 3] = normal
                k += 3
        if self.auto_hyperplanes or self.wrench is not None:
            self._core.update_data_mat(P_x=None, P_i=None, A_x=self._Ax, A_i=None)
        if self.smoothing > 0.0 and self.last_feasible is not None:
            q = -2.0 * self.smoothing * np.array(self.last_feasible).ravel()
        self._core.update_data_vec(q=q, l=lower, u=upper)
        self._core.solve()
        info = self._core.info
        x = self._core.solution.x
        status = info.status
        if info.status_val in (1, 2) and x is not None and np.isfinite(x).all():
            violation = self.violation(x)
            if violation <= 1e-6:
                mu = tuple(tuple(x[3 * i : 3 * i + 3].tolist()) for i in range(self.n))
                self.last_feasible = mu
                return Allocation(mu, self.method, SOLVED, info.iter, info.solve_time * 1e6)
            status = f"violates constraints by {violation:.2g} N"
        fallback = LAST_FEASIBLE if self.last_feasible is not None else MIN_NORM
        mu = self.last_feasible or self.min_norm.allocate(force, robot_positions, payload_position, moment, attitude).mu
        return Allocation(mu, self.method, fallback_status(status, fallback), info.iter, info.solve_time * 1e6)

    def violation(self, x: np.ndarray) -> float:
        """Largest constraint violation of x (N): equality residual or inequality excess."""
        ax = self._dense @ x
        return float(max(np.maximum(ax - self._upper, self._lower - ax).max(), 0.0))


def make_allocator(config: TeamConfig):
    """A fresh allocator for one robot's controller instance."""
    n = len(config.robots)
    attachments = [r.attachment for r in config.robots] if config.has_rigid_payload else None
    if config.controller.allocation is AllocationMethod.min_norm:
        return MinNorm(n, attachments)
    qp = config.controller.qp
    return QpAllocator(
        n,
        hyperplanes=[list(r.hyperplanes) for r in config.robots],
        auto_hyperplanes=qp.auto_hyperplanes,
        safety_angle=qp.safety_angle,
        smoothing=qp.smoothing,
        max_tension=qp.max_tension,
        max_lift=qp.max_lift,
        tolerance=qp.tolerance,
        max_iterations=qp.max_iterations,
        attachments=attachments,
    )


def hover_problem(config: TeamConfig) -> str | None:
    """Why the QP cannot hold the payload at hover from the start formation, or None when it
    can (or the run allocates by min-norm): one sentence naming the spec field."""
    if config.payload is None or config.controller.allocation is not AllocationMethod.qp:
        return None
    n = len(config.robots)
    weight = config.payload.mass * config.gravity
    qp = config.controller.qp
    if qp.max_weight_share is not None and qp.max_weight_share * n < 1.0:
        return (
            f"controller.qp.max_weight_share: {n} robots with at most {qp.max_weight_share:g} of the payload weight each "
            f"cannot carry the payload (need a share of at least {1.0 / n:.3g})"
        )
    if qp.max_tension is not None and qp.max_tension * n < weight:
        return (
            f"controller.qp.max_tension: {n} cables of at most {qp.max_tension:g} N cannot hold the payload's "
            f"weight of {weight:.4g} N"
        )
    positions = tuple(r.formation for r in config.robots)
    rigid = config.payload.rigid
    allocation = make_allocator(config).allocate((0.0, 0.0, weight), positions, config.payload.position,
                                                 *((v.ZERO, rigid.attitude) if rigid is not None else ()))
    if allocation.status == SOLVED:
        return None
    if allocation.status.startswith("maximum iterations"):
        return (f"controller.qp.max_iterations: the solver stops after {qp.max_iterations} before it has solved "
                f"even the hover at the initial formation; allow more")
    what = "the automatic hyperplanes" if qp.auto_hyperplanes else "the robots' hyperplanes"
    return (
        f"controller.qp: {what} and force limits leave no way to hold the payload at hover from the "
        f"initial formation (solver: {allocation.status.split(';')[0]})"
    )
