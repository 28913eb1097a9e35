"""Taut cables on a rigid-body payload (the seed's Sec. II-B, after Lee 2018): the readable
reference of its equations of motion and their integrator, beside physics/taut.py's point mass.

Conventions as physics/taut.py: world z up, gravity (0, 0, -g); q_i is the unit vector from
robot i to its cable's attachment point, w_i the cable's angular velocity (w_i . q_i = 0), and
cable i pulls the payload at that point with -T_i q_i. The payload has mass m0, inertia J0
(body frame, symmetric positive definite), attitude R0 (body to world), body angular velocity
W0, and robot i's cable is attached at r_i (body frame). Robot i sits at p0 + R0 r_i - l_i q_i,
so the cables keep their lengths by construction: the state is (p0, v0, R0, W0, q_i, w_i), the
seed's 13 + 6n, with each robot's attitude and body rate.

With u_i = f_i R_i e3 the thrust vector of robot i, s_i = R0^T q_i, k_i = r_i x s_i (body
frame), c_i = R0 (W0 x (W0 x r_i)) and d_i = m_i (q_i . c_i + l_i |w_i|^2) - q_i . u_i:
    T_i     = m_i q_i . (a0 - g) + m_i k_i . dW0 + d_i
    [m0 I + sum m_i q_i q_i^T    sum m_i q_i k_i^T       ] [a0 - g]   [-sum d_i q_i                ]
    [sum m_i k_i q_i^T           J0 + sum m_i k_i k_i^T  ] [dW0   ] = [-W0 x J0 W0 - sum d_i k_i   ]
    dw_i/dt = q_i x b_i / l_i,   b_i = a0 + R0 (dW0 x r_i) + c_i + l_i |w_i|^2 q_i - (u_i + T_i q_i) / m_i - g
With every r_i = 0, k_i = c_i = 0: the point mass's equations, and the payload turns freely.
docs/physics.md has the derivation.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import TeamConfig
from cabletrans_cli.model import RobotModel
from cabletrans_cli.physics.motors import Motors
from cabletrans_cli.physics.state import State
from cabletrans_cli.physics.taut import Team, rotate_robot, turn_cable
from cabletrans_cli.state import PayloadState, RobotState
from cabletrans_cli.vec3 import Mat, Quat, Vec


class RigidTeam(Team):
    """n robots carrying a rigid body on taut cables; integrated as Team integrates the point
    mass (semi-implicit Euler, the cables and the payload's attitude turned exactly)."""

    def __init__(
        self,
        robots: list[RobotModel],
        payload_mass: float,
        inertia: Mat,
        attachments: Sequence[Vec],
        cable_lengths: list[float],
        gravity: float = 9.81,
        motors: Motors | None = None,
    ):
        """inertia: kg m^2, body frame, row-major; attachments: m, body frame, one per robot."""
        super().__init__(robots, gravity, payload_mass, cable_lengths, motors)
        if len(attachments) != len(robots):
            raise ValueError("a rigid payload needs one attachment point per robot")
        self.inertia = np.array(inertia, dtype=float).reshape(3, 3)
        self.attachments = [tuple(float(c) for c in r) for r in attachments]

    @classmethod
    def from_config(cls, config: TeamConfig) -> tuple["RigidTeam", State]:
        """The team of a config whose payload is rigid, and its initial state (cables taut and at
        rest relative to the payload, robots level)."""
        body = config.payload.rigid
        models = [r.model for r in config.robots]
        team = cls(models, config.payload.mass, body.inertia, [r.attachment for r in config.robots],
                   [r.cable.length for r in config.robots], config.gravity,
                   Motors(models, config.motors.time_constant))
        state = team.initial_state(config.payload.position, config.payload.velocity,
                                   [r.cable.direction for r in config.robots],
                                   payload_attitude=body.attitude, payload_body_rate=body.body_rate)
        return team, state

    def attachment_points(self, payload: PayloadState) -> list[Vec]:
        """Where each cable meets the payload (m, world)."""
        rotation = v.quat_to_matrix(payload.attitude)
        return [v.add(payload.position, v.mat_vec(rotation, r)) for r in self.attachments]

    def initial_state(
        self,
        payload_position: Vec | None = None,
        payload_velocity: Vec = v.ZERO,
        cable_directions: list[Vec] | None = None,
        robot_positions: list[Vec] | None = None,
        payload_attitude: Quat = v.IDENTITY_QUAT,
        payload_body_rate: Vec = v.ZERO,
    ) -> State:
        """A state with the cables at rest relative to the payload (robots moving with its
        attachment points) and the robots level."""
        assert payload_position is not None and cable_directions is not None
        qs = tuple(v.normalize(tuple(q)) for q in cable_directions)
        payload = PayloadState(tuple(payload_position), tuple(payload_velocity), tuple(payload_attitude),
                               tuple(payload_body_rate))
        rates = tuple(v.ZERO for _ in qs)
        state = State(0.0, (), payload, qs, rates)
        n = len(qs)
        return state._replace(robots=self._robots(state, [v.IDENTITY_QUAT] * n, [v.ZERO] * n))

    def _robots(self, state: State, attitudes, body_rates) -> tuple[RobotState, ...]:
        """Each robot's position and velocity from the payload's and its cable's."""
        rotation = v.quat_to_matrix(state.payload.attitude)
        spin = state.payload.body_rate
        out = []
        for r, l, q, w, attitude, rate in zip(self.attachments, self.cable_lengths, state.cable_directions,
                                              state.cable_rates, attitudes, body_rates):
            arm = v.mat_vec(rotation, r)
            point = v.add(state.payload.position, arm)
            point_velocity = v.add(state.payload.velocity, v.mat_vec(rotation, v.cross(spin, r)))
            out.append(RobotState(v.sub(point, v.scale(l, q)), v.sub(point_velocity, v.scale(l, v.cross(w, q))),
                                  attitude, rate))
        return tuple(out)

    def rigid_accelerations(self, state: State, thrust_vectors: list[Vec]):
        """(payload acceleration a0 (world), its angular acceleration dW0 (body), the cables'
        angular accelerations dw_i, tensions T_i)."""
        g = np.array(self._g)
        rotation = np.array(v.quat_to_matrix(state.payload.attitude)).reshape(3, 3)
        spin = np.array(state.payload.body_rate)
        J0 = self.inertia
        A = np.zeros((6, 6))
        A[:3, :3] = self.payload_mass * np.eye(3)
        A[3:, 3:] = J0
        rhs = np.zeros(6)
        rhs[3:] = -np.cross(spin, J0 @ spin)
        parts = []
        for model, l, r, q, w, u in zip(self.robots, self.cable_lengths, self.attachments, state.cable_directions,
                                        state.cable_rates, thrust_vectors):
            m, r, q, w, u = model.mass, np.array(r), np.array(q), np.array(w), np.array(u)
            k = np.cross(r, rotation.T @ q)
            c = rotation @ np.cross(spin, np.cross(spin, r))
            d = m * (q @ c + l * (w @ w)) - q @ u
            A[:3, :3] += m * np.outer(q, q)
            A[:3, 3:] += m * np.outer(q, k)
            A[3:, :3] += m * np.outer(k, q)
            A[3:, 3:] += m * np.outer(k, k)
            rhs[:3] -= d * q
            rhs[3:] -= d * k
            parts.append((m, l, r, q, w, u, k, c, d))
        x = np.linalg.solve(A, rhs)
        a0_minus_g, spin_rate = x[:3], x[3:]
        a0 = a0_minus_g + g
        dws, tensions = [], []
        for m, l, r, q, w, u, k, c, d in parts:
            tension = m * (q @ a0_minus_g) + m * (k @ spin_rate) + d
            b = a0 + rotation @ np.cross(spin_rate, r) + c + l * (w @ w) * q - (u + tension * q) / m - g
            dws.append(tuple(np.cross(q, b) / l))
            tensions.append(float(tension))
        return tuple(a0), tuple(spin_rate), dws, tensions

    def _step_with_payload(self, state, thrust_vectors, torques, dt):
        a0, spin_rate, dws, tensions = self.rigid_accelerations(state, thrust_vectors)
        p = state.payload
        v0 = v.add(p.velocity, v.scale(dt, a0))
        p0 = v.add(p.position, v.scale(dt, v0))
        spin = v.add(p.body_rate, v.scale(dt, spin_rate))
        attitude = v.quat_integrate(p.attitude, spin, dt)
        qs, ws, turned = [], [], []
        for q, w, dw, robot, model, torque in zip(state.cable_directions, state.cable_rates, dws, state.robots,
                                                  self.robots, torques):
            q, w = turn_cable(q, w, dw, dt)
            qs.append(q)
            ws.append(w)
            turned.append(rotate_robot(model, robot, torque, dt))
        new_state = State(state.t + dt, (), PayloadState(p0, v0, attitude, spin), tuple(qs), tuple(ws))
        robots = self._robots(new_state, [a for a, _ in turned], [w for _, w in turned])
        return new_state._replace(robots=robots), tuple(tensions), a0
