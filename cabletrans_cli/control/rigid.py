"""The payload cascade for a rigid-body payload (the seed's Sec. II-C.2, after Lee 2018), one
instance per robot: the point mass's cascade (control/cascade.py) with the payload's attitude.

1. payload force   F_d = m0 (a_r - g + Kp e_p + Kd e_v + Ki int e_p), as for the point mass
   payload moment  M_d = -kR e_R - kW e_W + W0 x J0 W0 - J0 (W0 x R0^T R_r W_r) (body frame;
                   the reference attitude R_r turning at the steady body rate W_r),
                   e_R = vee(R_r^T R0 - R0^T R_r) / 2, e_W = W0 - R0^T R_r W_r
2. allocation      mu_d from Eq. (3): min-norm (Eq. 4) or the QP with Eq. (3) as its equality
3. cable loop      the point mass's, on this robot's attachment point: its position
                   p0 + R0 r_i and velocity v0 + R0 (W0 x r_i) in place of the payload's, its
                   acceleration less gravity a0 - g + R0 (W0 x (W0 x r_i)) (the payload's
                   angular acceleration taken as zero, as the cable rates' derivatives are)
4. thrust and attitude from u, as for the point mass.

With the attachment point at the centre and no moment asked for, it is the point mass's cascade.
"""

from __future__ import annotations

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import AttitudeGains
from cabletrans_cli.control.cascade import PayloadController
from cabletrans_cli.control.interface import ControlOutput, Measurement
from cabletrans_cli.control.lee import finish
from cabletrans_cli.control.trajectory import Reference, payload_attitude_at
from cabletrans_cli.state import PayloadState
from cabletrans_cli.vec3 import Mat, Quat, Vec


def attitude_moment(attitude: Quat, body_rate: Vec, target: Quat, target_rate: Vec, inertia: Mat,
                    gains: AttitudeGains) -> Vec:
    """M_d (N m, body frame) tracking the attitude `target` turning at the steady body rate
    `target_rate` (Lee's geometric attitude loop)."""
    R, Rr = v.quat_to_matrix(attitude), v.quat_to_matrix(target)
    E = v.mat_t_mat(Rr, R)  # R_r^T R
    # vee(E - E^T) / 2
    e_r = (0.5 * (E[7] - E[5]), 0.5 * (E[2] - E[6]), 0.5 * (E[3] - E[1]))
    carried = v.mat_t_vec(E, target_rate)  # R^T R_r W_r: the target's rate in this body frame
    e_w = v.sub(body_rate, carried)
    gyroscopic = v.cross(body_rate, v.mat_vec(inertia, body_rate))
    feedback = v.add(v.mul(gains.kr, e_r), v.mul(gains.komega, e_w))
    return v.sub(v.sub(gyroscopic, feedback), v.mat_vec(inertia, v.cross(body_rate, carried)))


class RigidPayloadController(PayloadController):
    def __init__(self, *args, attachment: Vec, inertia: Mat, payload_attitude_gains: AttitudeGains,
                 attitude: Quat = v.IDENTITY_QUAT, attitude_rate: Vec = v.ZERO, **kwargs):
        """PayloadController's arguments, and: attachment (m, body frame) of this robot's cable,
        inertia (kg m^2, body frame, row-major), the payload's attitude gains, and the attitude
        it holds at t = 0, turning at the steady body rate attitude_rate (rad/s)."""
        super().__init__(*args, **kwargs)
        self.attachment = tuple(attachment)
        self.inertia = tuple(inertia)
        self.payload_attitude_gains = payload_attitude_gains
        self.attitude = tuple(attitude)
        self.attitude_rate = tuple(attitude_rate)

    def update(self, t: float, measurement: Measurement, reference: Reference) -> ControlOutput:
        payload, me = measurement.payload, measurement.robot
        force = self.payload_force(payload, reference)
        target, target_rate = payload_attitude_at(reference, self.attitude, self.attitude_rate, t)
        moment = attitude_moment(payload.attitude, payload.body_rate, target, target_rate, self.inertia,
                                 self.payload_attitude_gains)
        allocation = self.allocator.allocate(force, measurement.team, payload.position, moment, payload.attitude)
        mu = allocation.mu[self.index]
        R = v.quat_to_matrix(payload.attitude)
        arm = v.mat_vec(R, self.attachment)
        spin = v.mat_vec(R, payload.body_rate)  # world frame
        point = PayloadState(v.add(payload.position, arm), v.add(payload.velocity, v.cross(spin, arm)))
        acc = v.add(self._acceleration_minus_gravity(payload, reference), v.cross(spin, v.cross(spin, arm)))
        u = self.cable_force(mu, me, point, acc)
        return ControlOutput(finish(u, reference.yaw, me, self.model, self.attitude_gains, mu), allocation)
