"""The payload cascade of the seed (Sec. II-C), one instance per robot.

1. payload force  F_d = m0 (a_r - g + Kp e_p + Kd e_v + Ki int e_p)
2. allocation     mu_d = allocate(F_d)   (this robot keeps its own row mu_id)
3. cable loop     u = u_par + u_perp tracks q_d = -mu_id / |mu_id|
4. thrust and attitude from u (the single-robot inner loop, `lee.attitude_control`)

An instance sees only what the robot would measure in flight: the payload's position and
velocity, its own full state, and the other robots' positions (for constraint-based
allocation). Desired cable rates and their derivatives are taken as zero, as on board.
"""

from __future__ import annotations

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import AttitudeGains, CableGains, PayloadAcceleration, PositionGains
from cabletrans_cli.control.interface import ControlOutput, Measurement
from cabletrans_cli.control.lee import PositionLoop, finish
from cabletrans_cli.control.trajectory import Reference
from cabletrans_cli.model import RobotModel
from cabletrans_cli.state import PayloadState, RobotState
from cabletrans_cli.vec3 import Vec


class PayloadController:
    def __init__(
        self,
        index: int,
        model: RobotModel,
        cable_length: float,
        payload_mass: float,
        allocator,
        payload_gains: PositionGains,
        cable_gains: CableGains,
        attitude_gains: AttitudeGains,
        acceleration: PayloadAcceleration,
        gravity: float,
        dt: float,
        acceleration_filter: float = 0.0,
    ):
        self.index = index
        self.model = model
        self.length = cable_length
        self.payload_mass = payload_mass
        self.allocator = allocator
        self.loop = PositionLoop(payload_gains, gravity, dt)
        self.cable_gains = cable_gains
        self.attitude_gains = attitude_gains
        self.acceleration = PayloadAcceleration(acceleration)
        self.gravity = gravity
        self.dt = dt
        self.acceleration_filter = acceleration_filter
        self._last_payload_velocity: Vec | None = None
        self._payload_acceleration: Vec = v.ZERO  # m/s^2, the estimate (acceleration estimated)

    def payload_force(self, payload: PayloadState, reference: Reference) -> Vec:
        return v.scale(self.payload_mass, self.loop.acceleration(payload.position, payload.velocity, reference))

    def _acceleration_minus_gravity(self, payload: PayloadState, reference: Reference) -> Vec:
        """a0 - g as this robot believes it (the payload's acceleration is not measured)."""
        up = (0.0, 0.0, self.gravity)
        if self.acceleration is PayloadAcceleration.reference:
            return v.add(reference.acceleration, up)
        if self.acceleration is PayloadAcceleration.zero:
            return up
        last, self._last_payload_velocity = self._last_payload_velocity, payload.velocity
        if last is None:
            return up
        # the velocity's difference quotient, low-pass filtered (weight a of the last estimate)
        a = self.acceleration_filter
        difference = v.scale(1.0 / self.dt, v.sub(payload.velocity, last))
        self._payload_acceleration = v.add(v.scale(a, self._payload_acceleration), v.scale(1.0 - a, difference))
        return v.add(self._payload_acceleration, up)

    def update(self, t: float, measurement: Measurement, reference: Reference) -> ControlOutput:
        payload, me = measurement.payload, measurement.robot
        force = self.payload_force(payload, reference)
        allocation = self.allocator.allocate(force, measurement.team, payload.position)
        mu = allocation.mu[self.index]
        u = self.cable_force(mu, me, payload, self._acceleration_minus_gravity(payload, reference))
        return ControlOutput(finish(u, reference.yaw, me, self.model, self.attitude_gains, mu), allocation)

    def cable_force(self, mu: Vec, me: RobotState, payload: PayloadState, acc: Vec) -> Vec:
        """u_i = u_par + u_perp from the measured cable state (q, w) and the desired cable force."""
        m, l = self.model.mass, self.length
        q = v.normalize(v.sub(payload.position, me.position))
        dq = v.scale(1.0 / l, v.sub(payload.velocity, me.velocity))
        dq = v.sub(dq, v.scale(v.dot(dq, q), q))  # only the part that turns the cable
        w = v.cross(q, dq)
        q_acc = v.dot(q, acc)
        u_par = v.scale(v.dot(q, mu) + m * l * v.dot(w, w) + m * q_acc, q)

        mu_norm = v.norm(mu)
        # No desired direction without a desired force (a massless payload): no cable error.
        e_q = v.cross(v.scale(-1.0 / mu_norm, mu), q) if mu_norm > 1e-9 else v.ZERO
        g = self.cable_gains
        correction = v.scale(-1.0, v.add(v.mul(g.kq, e_q), v.mul(g.kw, w)))
        # u_perp = m l hat(q) correction - m hat(q)^2 acc, with -hat(q)^2 acc = acc - q (q . acc)
        u_perp = v.add(v.scale(m * l, v.cross(q, correction)), v.scale(m, v.sub(acc, v.scale(q_acc, q))))
        return v.add(u_par, u_perp)
