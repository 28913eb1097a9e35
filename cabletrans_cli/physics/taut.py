"""The taut-cable backend: n quadrotors, optionally carrying a point-mass payload on cables
that are rigid rods (the seed's model, exact while every cable is taut).

Conventions (docs/physics.md): world z up, gravity (0, 0, -g); q_i is the unit vector from
robot i to the payload, w_i the cable's angular velocity (w_i . q_i = 0); cable i pulls the
payload with mu_i = -T_i q_i. Cables are rigid rods (always taut), so the configuration is
(p0, q_1..q_n) and robot i sits at p0 - l_i q_i: cable lengths hold by construction, and the
integrator keeps |q_i| = 1 by rotating q_i instead of adding to it.

Coupled point-mass equations (Lee, Sreenath & Kumar 2013, rewritten for z up and q towards
the payload), with u_i = f_i R_i e3 the thrust vector of robot i:
    M0 (a0 - g) = sum_i q_i (q_i . u_i - m_i l_i |w_i|^2),   M0 = m0 I + sum_i m_i q_i q_i^T
    dw_i/dt     = q_i x (a0 - g) / l_i - q_i x u_i / (m_i l_i)
    T_i         = m_i (q_i . (a0 - g) + l_i |w_i|^2) - q_i . u_i
Robot attitude: dR/dt = R hat(Omega), J dOmega/dt = tau - Omega x J Omega.
"""

from __future__ import annotations

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import TeamConfig
from cabletrans_cli.model import MotorForces, RobotModel
from cabletrans_cli.physics.motors import Motors
from cabletrans_cli.physics.state import Forces, State
from cabletrans_cli.state import PayloadState, RobotState
from cabletrans_cli.vec3 import Quat, Vec


class Team:
    """Parameters of the flying system and its integrator (semi-implicit Euler, fixed step)."""

    def __init__(
        self,
        robots: list[RobotModel],
        gravity: float = 9.81,
        payload_mass: float | None = None,
        cable_lengths: list[float] | None = None,
        motors: Motors | None = None,
    ):
        if (payload_mass is None) != (cable_lengths is None):
            raise ValueError("a payload needs one cable per robot")
        if cable_lengths is not None and len(cable_lengths) != len(robots):
            raise ValueError("a payload needs one cable per robot")
        self.robots = robots
        self.gravity = gravity
        self.payload_mass = payload_mass
        self.cable_lengths = cable_lengths
        self.motors = motors or Motors(robots)
        self._g: Vec = (0.0, 0.0, -gravity)

    @property
    def has_payload(self) -> bool:
        return self.payload_mass is not None

    @classmethod
    def from_config(cls, config: TeamConfig) -> tuple["Team", "State"]:
        """The flying system and its initial state (cables taut and at rest, robots level)."""
        models = [r.model for r in config.robots]
        motors = Motors(models, config.motors.time_constant)
        if config.payload is None:
            team = cls(models, config.gravity, motors=motors)
            return team, team.initial_state(robot_positions=[r.start_position for r in config.robots])
        team = cls(models, config.gravity, config.payload.mass, [r.cable.length for r in config.robots], motors)
        state = team.initial_state(
            config.payload.position, config.payload.velocity, [r.cable.direction for r in config.robots]
        )
        return team, state

    def initial_state(
        self,
        payload_position: Vec | None = None,
        payload_velocity: Vec = v.ZERO,
        cable_directions: list[Vec] | None = None,
        robot_positions: list[Vec] | None = None,
    ) -> State:
        """A state at rest (cables at rest, level robots)."""
        level = v.IDENTITY_QUAT
        if not self.has_payload:
            positions = robot_positions or [v.ZERO] * len(self.robots)
            robots = tuple(RobotState(tuple(p), v.ZERO, level, v.ZERO) for p in positions)
            return State(0.0, robots)
        assert payload_position is not None and cable_directions is not None
        qs = tuple(v.normalize(tuple(q)) for q in cable_directions)
        rates = tuple(v.ZERO for _ in qs)
        payload = PayloadState(tuple(payload_position), tuple(payload_velocity))
        robots = tuple(
            RobotState(
                v.sub(payload.position, v.scale(l, q)), payload.velocity, level, v.ZERO
            )
            for q, l in zip(qs, self.cable_lengths)
        )
        return State(0.0, robots, payload, qs, rates)

    def step(
        self, state: State, motor_commands: list[MotorForces], dt: float, substeps: int = 1
    ) -> tuple[State, Forces]:
        """Advance by substeps * dt with the motor commands held (the motors' limits and lag
        between command and force, physics/motors.py)."""
        motors = self.motors
        produced = state.motors
        tensions, a0 = (), None
        for k in range(substeps):
            if k == 0 or not motors.ideal:  # ideal motors give the same forces every substep
                produced = motors.produce(motor_commands, produced, dt)
                wrenches = [model.wrench(f) for model, f in zip(self.robots, produced)]
                thrusts = [w[0] for w in wrenches]
                torques = [w[1] for w in wrenches]
            thrust_vectors = [v.scale(f, v.quat_body_z(r.attitude)) for f, r in zip(thrusts, state.robots)]
            if self.has_payload:
                state, tensions, a0 = self._step_with_payload(state, thrust_vectors, torques, dt)
            else:
                state = self._step_free(state, thrust_vectors, torques, dt)
        if not motors.ideal:
            state = state._replace(motors=produced)
        return state, Forces(tuple(thrusts), tuple(torques), tensions, a0, produced)

    def hold(self, state: State, dt: float) -> State:
        """dt passes and nothing moves (the SITL's stand, a frozen team)."""
        return state._replace(t=state.t + dt)

    def accelerations(self, state: State, thrust_vectors: list[Vec]) -> tuple[Vec, list[Vec], list[float]]:
        """Payload acceleration a0, cable angular accelerations dw_i and tensions T_i."""
        m0, g = self.payload_mass, self._g
        # M0 = m0 I + sum m_i q_i q_i^T (symmetric) and the right-hand side.
        s00 = s01 = s02 = s11 = s12 = s22 = 0.0
        rhs = [0.0, 0.0, 0.0]
        for model, l, q, w, u in zip(
            self.robots, self.cable_lengths, state.cable_directions, state.cable_rates, thrust_vectors
        ):
            m = model.mass
            qx, qy, qz = q
            s00 += m * qx * qx
            s01 += m * qx * qy
            s02 += m * qx * qz
            s11 += m * qy * qy
            s12 += m * qy * qz
            s22 += m * qz * qz
            along = v.dot(q, u) - m * l * v.dot(w, w)
            rhs[0] += qx * along
            rhs[1] += qy * along
            rhs[2] += qz * along
        M0 = (m0 + s00, s01, s02, s01, m0 + s11, s12, s02, s12, m0 + s22)
        a0_minus_g = v.solve_sym(M0, tuple(rhs))
        ax, ay, az = a0_minus_g
        dws, tensions = [], []
        for model, l, q, w, u in zip(
            self.robots, self.cable_lengths, state.cable_directions, state.cable_rates, thrust_vectors
        ):
            m = model.mass
            # dw = (q x (a0 - g)) / l - (q x u) / (m l)
            bx, by, bz = ax - u[0] / m, ay - u[1] / m, az - u[2] / m
            qx, qy, qz = q
            dws.append(((qy * bz - qz * by) / l, (qz * bx - qx * bz) / l, (qx * by - qy * bx) / l))
            tensions.append(m * (qx * bx + qy * by + qz * bz + l * v.dot(w, w)))
        return v.add(a0_minus_g, g), dws, tensions

    def _step_with_payload(self, state, thrust_vectors, torques, dt):
        a0, dws, tensions = self.accelerations(state, thrust_vectors)
        p = state.payload
        v0 = v.add(p.velocity, v.scale(dt, a0))
        p0 = v.add(p.position, v.scale(dt, v0))
        qs, ws, robots = [], [], []
        for model, l, q, w, dw, robot, torque in zip(
            self.robots, self.cable_lengths, state.cable_directions, state.cable_rates, dws, state.robots, torques
        ):
            q, w = turn_cable(q, w, dw, dt)
            qs.append(q)
            ws.append(w)
            attitude, rate = rotate_robot(model, robot, torque, dt)
            dq = v.cross(w, q)
            robots.append(
                RobotState(
                    (p0[0] - l * q[0], p0[1] - l * q[1], p0[2] - l * q[2]),
                    (v0[0] - l * dq[0], v0[1] - l * dq[1], v0[2] - l * dq[2]),
                    attitude,
                    rate,
                )
            )
        new_state = State(state.t + dt, tuple(robots), PayloadState(p0, v0), tuple(qs), tuple(ws))
        return new_state, tuple(tensions), a0

    def _step_free(self, state, thrust_vectors, torques, dt):
        robots = []
        for model, robot, u, torque in zip(self.robots, state.robots, thrust_vectors, torques):
            acc = v.add(self._g, v.scale(1.0 / model.mass, u))
            vel = v.add(robot.velocity, v.scale(dt, acc))
            pos = v.add(robot.position, v.scale(dt, vel))
            attitude, rate = rotate_robot(model, robot, torque, dt)
            robots.append(RobotState(pos, vel, attitude, rate))
        return State(state.t + dt, tuple(robots))


def turn_cable(q: Vec, w: Vec, dw: Vec, dt: float) -> tuple[Vec, Vec]:
    """A cable's rate advanced by its angular acceleration dw over dt (kept perpendicular to q
    against rounding), then its direction q turned by the new rate: (q, w) after the step."""
    wx, wy, wz = w[0] + dt * dw[0], w[1] + dt * dw[1], w[2] + dt * dw[2]
    along = wx * q[0] + wy * q[1] + wz * q[2]
    w = (wx - along * q[0], wy - along * q[1], wz - along * q[2])
    return v.rotate_about(q, (dt * w[0], dt * w[1], dt * w[2])), w


def rotate_robot(model: RobotModel, robot: RobotState, torque: Vec, dt: float) -> tuple[Quat, Vec]:
    """Euler's rotation equation for a diagonal inertia, then the exact attitude update."""
    jx, jy, jz = model.inertia
    wx, wy, wz = robot.body_rate
    # J dOmega = tau - Omega x (J Omega)
    dwx = (torque[0] - (wy * jz * wz - wz * jy * wy)) / jx
    dwy = (torque[1] - (wz * jx * wx - wx * jz * wz)) / jy
    dwz = (torque[2] - (wx * jy * wy - wy * jx * wx)) / jz
    rate = (wx + dt * dwx, wy + dt * dwy, wz + dt * dwz)
    return v.quat_integrate(robot.attitude, rate, dt), rate
