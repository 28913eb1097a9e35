/* Geometric controllers: single robot (Lee 2010) and the payload cascade (seed Sec. II-C).
   Mirrors cabletrans_cli/control/lee.py and cascade.py line by line, in float32. */
#include <string.h>

#include "allocation.h"
#include "cabletrans.h"
#include "ct_math.h"

void ct_reset(ct_state *state) { memset(state, 0, sizeof(*state)); }

void ct_track_reset(ct_track *track) { memset(track, 0, sizeof(*track)); }

static ct_vec3 filtered(const ct_track *track, float alpha, ct_vec3 last, ct_vec3 quotient) {
  return track->count > 1 ? vadd(vscale(alpha, last), vscale(1.0f - alpha, quotient)) : quotient;
}

void ct_track_update(ct_track *track, float alpha, ct_vec3 position, float dt) {
  if (track->count > 0) {
    if (!(dt > 0.0f)) return; /* no time between them: nothing to difference */
    track->velocity = filtered(track, alpha, track->velocity, vscale(1.0f / dt, vsub(position, track->position)));
  }
  track->position = position;
  if (track->count < 2) track->count++;
}

/* The rotation vector (rad, a's body frame) that turns a into b: log(a^-1 b). */
static ct_vec3 turn(ct_quat a, ct_quat b) {
  /* a^-1 b, a conjugated */
  float x = a.w * b.x - a.x * b.w - a.y * b.z + a.z * b.y;
  float y = a.w * b.y + a.x * b.z - a.y * b.w - a.z * b.x;
  float z = a.w * b.z - a.x * b.y + a.y * b.x - a.z * b.w;
  float w = a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z;
  if (w < 0.0f) { x = -x; y = -y; z = -z; w = -w; } /* the shorter way round */
  const float s = sqrtf(x * x + y * y + z * z);
  if (s < 1e-12f) return v3(2.0f * x, 2.0f * y, 2.0f * z);
  const float k = 2.0f * atan2f(s, w) / s;
  return v3(k * x, k * y, k * z);
}

void ct_track_update_pose(ct_track *track, float alpha, ct_vec3 position, ct_quat attitude, float dt) {
  if (track->count > 0) {
    if (!(dt > 0.0f)) return;
    track->body_rate = filtered(track, alpha, track->body_rate, vscale(1.0f / dt, turn(track->attitude, attitude)));
  }
  track->attitude = attitude;
  ct_track_update(track, alpha, position, dt);
}

/* Body z along the desired force, body x as close to the heading as it can be. */
static ct_mat3 desired_rotation(ct_vec3 force, float yaw) {
  float fn = vnorm(force);
  ct_vec3 b3 = fn > 1e-9f ? vscale(1.0f / fn, force) : v3(0.0f, 0.0f, 1.0f);
  ct_vec3 b2 = vcross(b3, v3(cosf(yaw), sinf(yaw), 0.0f));
  float n2 = vnorm(b2);
  if (n2 < 1e-6f) { /* force horizontal along the heading: any b2 in the plane works */
    b2 = vcross(b3, v3(-sinf(yaw), cosf(yaw), 0.0f));
    n2 = vnorm(b2);
  }
  b2 = vscale(1.0f / n2, b2);
  return mat_from_columns(vcross(b2, b3), b2, b3);
}

/* Attitude torques towards Rd with zero desired rates, then the mixer. */
static void attitude_and_mix(const ct_params *p, const ct_input *in, const ct_mat3 *R, const ct_mat3 *Rd,
                             float thrust, ct_output *out) {
  ct_mat3 S = mat_t_mat(Rd, R); /* R_d^T R;  e_R = vee(S - S^T) / 2 */
  ct_vec3 e_r = v3(0.5f * (S.m[7] - S.m[5]), 0.5f * (S.m[2] - S.m[6]), 0.5f * (S.m[3] - S.m[1]));
  ct_vec3 w = in->body_rate;
  ct_vec3 jw = vmul(p->inertia, w);
  out->torque = vadd(vsub(vscale(-1.0f, vmul(p->kr, e_r)), vmul(p->komega, w)), vcross(w, jw));
  out->thrust = thrust > 0.0f ? thrust : 0.0f;
  out->q_desired = mat_to_quat(Rd);

  ct_mix(p, out->thrust, out->torque, out->motor_forces);
}

void ct_mix(const ct_params *p, float thrust, ct_vec3 torque, float motor_forces[4]) {
  /* x configuration, Crazyflie motor order */
  const float k4 = 4.0f * p->arm_length / sqrtf(2.0f);
  const float c4 = 4.0f * p->torque_thrust_ratio;
  const float base = 0.25f * thrust;
  const float tx = torque.x / k4, ty = torque.y / k4, tz = torque.z / c4;
  float f[4] = {base - tx - ty + tz, base - tx + ty - tz, base + tx + ty + tz, base + tx - ty - tz};
  if (p->saturation == CT_SATURATION_CRAZYFLIE) {
    /* powerDistributionForceTorque, then powerDistributionCap: negative motors to 0, then every
       motor lowered by the largest one's excess (the torques are kept, thrust given up) */
    float highest = 0.0f;
    for (int i = 0; i < 4; i++) {
      if (f[i] < 0.0f) f[i] = 0.0f;
      if (f[i] > highest) highest = f[i];
    }
    const float excess = highest > p->max_motor_force ? highest - p->max_motor_force : 0.0f;
    for (int i = 0; i < 4; i++) {
      const float v = f[i] - excess;
      motor_forces[i] = v < 0.0f ? 0.0f : v;
    }
    return;
  }
  for (int i = 0; i < 4; i++) { /* each motor clipped to [0, max] */
    float v = f[i] < 0.0f ? 0.0f : f[i];
    motor_forces[i] = v > p->max_motor_force ? p->max_motor_force : v;
  }
}

/* Thrust: the desired force along the current body z, body z turning towards the force. */
static void finish(const ct_params *p, const ct_input *in, ct_vec3 force, float yaw, ct_output *out) {
  ct_mat3 R = quat_to_mat(in->attitude);
  ct_mat3 Rd = desired_rotation(force, yaw);
  attitude_and_mix(p, in, &R, &Rd, force.x * R.m[2] + force.y * R.m[5] + force.z * R.m[8], out);
}

/* R = Rz(yaw) Ry(pitch) Rx(roll) */
static ct_mat3 rotation_of_angles(float roll, float pitch, float yaw) {
  const float cr = cosf(roll), sr = sinf(roll), cp = cosf(pitch), sp = sinf(pitch);
  const float cy = cosf(yaw), sy = sinf(yaw);
  ct_mat3 r = {{cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
                sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
                -sp, cp * sr, cp * cr}};
  return r;
}

/* Carries out STOP and ATTITUDE; returns nonzero when it did, so TRACK is the caller's. */
static int command_done(const ct_params *p, ct_state *s, const ct_input *in, ct_output *out) {
  if (in->command == CT_COMMAND_STOP) {
    ct_reset(s);
    return 1;
  }
  if (in->command == CT_COMMAND_ATTITUDE) {
    ct_mat3 R = quat_to_mat(in->attitude);
    ct_mat3 Rd = rotation_of_angles(in->ref_roll, in->ref_pitch, in->ref_yaw);
    attitude_and_mix(p, in, &R, &Rd, in->ref_thrust, out);
    return 1;
  }
  return 0;
}

static float yaw_of(ct_quat q) {
  return atan2f(2.0f * (q.w * q.z + q.x * q.y), 1.0f - 2.0f * (q.y * q.y + q.z * q.z));
}

#define CT_DEG (3.14159265358979f / 180.0f)

/* one axis of a TRACK reference (ct_setpoint_input) */
static void track_axis(int mode, float position, float velocity, float acceleration, float tracked,
                       float *ref_p, float *ref_v, float *ref_a) {
  *ref_p = mode == CT_MODE_ABS ? position : tracked;
  *ref_v = mode == CT_MODE_DISABLE ? 0.0f : velocity;
  *ref_a = mode == CT_MODE_ABS ? acceleration : 0.0f;
}

void ct_setpoint_input(const ct_params *p, const ct_setpoint *sp, ct_vec3 tracked, ct_input *in) {
  const float yaw_now = yaw_of(in->attitude);
  if (sp->mode_yaw == CT_MODE_VELOCITY) {
    in->ref_yaw = yaw_now + sp->yaw_rate * CT_DEG * p->dt;
  } else if (sp->mode_yaw == CT_MODE_ABS) {
    in->ref_yaw = sp->yaw * CT_DEG;
  } else if (sp->mode_quat == CT_MODE_ABS) {
    in->ref_yaw = yaw_of(sp->quaternion);
  } else {
    in->ref_yaw = 0.0f;
  }
  in->ref_roll = in->ref_pitch = in->ref_thrust = 0.0f;
  const int any_axis = sp->mode_x != CT_MODE_DISABLE || sp->mode_y != CT_MODE_DISABLE || sp->mode_z != CT_MODE_DISABLE;
  if (any_axis) {
    ct_vec3 velocity = sp->velocity;
    if (sp->velocity_body) { /* body x, y: turned by the heading */
      const float c = cosf(yaw_now), s = sinf(yaw_now);
      velocity = v3(c * sp->velocity.x - s * sp->velocity.y, s * sp->velocity.x + c * sp->velocity.y, sp->velocity.z);
    }
    in->command = CT_COMMAND_TRACK;
    track_axis(sp->mode_x, sp->position.x, velocity.x, sp->acceleration.x, tracked.x,
               &in->ref_position.x, &in->ref_velocity.x, &in->ref_acceleration.x);
    track_axis(sp->mode_y, sp->position.y, velocity.y, sp->acceleration.y, tracked.y,
               &in->ref_position.y, &in->ref_velocity.y, &in->ref_acceleration.y);
    track_axis(sp->mode_z, sp->position.z, velocity.z, sp->acceleration.z, tracked.z,
               &in->ref_position.z, &in->ref_velocity.z, &in->ref_acceleration.z);
    return;
  }
  in->ref_position = tracked;
  in->ref_velocity = in->ref_acceleration = v3(0.0f, 0.0f, 0.0f);
  if (sp->thrust < 1000.0f) {
    in->command = CT_COMMAND_STOP;
    return;
  }
  in->command = CT_COMMAND_ATTITUDE;
  in->ref_roll = sp->roll * CT_DEG;
  in->ref_pitch = -sp->pitch * CT_DEG;
  in->ref_thrust = sp->thrust / 65535.0f * 4.0f * p->max_motor_force;
}

/* a_r - g + Kp e_p + Kd e_v + Ki int e_p, integrating the position error */
static ct_vec3 feedback(ct_state *s, float dt, ct_vec3 kp, ct_vec3 kd, ct_vec3 ki, float gravity,
                        ct_vec3 position, ct_vec3 velocity, const ct_input *in) {
  ct_vec3 e_p = vsub(in->ref_position, position);
  ct_vec3 e_v = vsub(in->ref_velocity, velocity);
  s->integral = vadd(s->integral, vscale(dt, e_p));
  return vadd(vadd(in->ref_acceleration, v3(0.0f, 0.0f, gravity)),
              vadd(vadd(vmul(kp, e_p), vmul(kd, e_v)), vmul(ki, s->integral)));
}

void ct_single_update(const ct_params *p, ct_state *s, const ct_input *in, ct_output *out) {
  memset(out, 0, sizeof(*out));
  if (command_done(p, s, in, out)) return;
  ct_vec3 acc = feedback(s, p->dt, p->kp, p->kd, p->ki, p->gravity, in->position, in->velocity, in);
  finish(p, in, vscale(p->mass, acc), in->ref_yaw, out);
}

/* a0 - g as this robot believes it: the payload's acceleration is not measured */
static ct_vec3 acceleration_minus_gravity(const ct_params *p, ct_state *s, const ct_input *in) {
  ct_vec3 up = v3(0.0f, 0.0f, p->gravity);
  if (p->acceleration == CT_ACC_REFERENCE) return vadd(in->ref_acceleration, up);
  if (p->acceleration == CT_ACC_ZERO) return up;
  ct_vec3 last = s->last_payload_velocity;
  int had = s->have_last_payload_velocity;
  s->last_payload_velocity = in->payload_velocity;
  s->have_last_payload_velocity = 1;
  if (!had) return up;
  const float a = p->payload_acceleration_alpha;
  ct_vec3 difference = vscale(1.0f / p->dt, vsub(in->payload_velocity, last));
  s->payload_acceleration = vadd(vscale(a, s->payload_acceleration), vscale(1.0f - a, difference));
  return vadd(s->payload_acceleration, up);
}

/* u = u_par + u_perp from the measured cable state (its payload end at `end`, moving at
   `end_velocity`) and the desired cable force */
static ct_vec3 cable_force(const ct_params *p, ct_vec3 mu, const ct_input *in, ct_vec3 end, ct_vec3 end_velocity,
                           ct_vec3 acc) {
  const float m = p->mass, l = p->cable_length;
  ct_vec3 q = vnormalize(vsub(end, in->position));
  ct_vec3 dq = vscale(1.0f / l, vsub(end_velocity, in->velocity));
  dq = vsub(dq, vscale(vdot(dq, q), q)); /* only the part that turns the cable */
  ct_vec3 w = vcross(q, dq);
  float q_acc = vdot(q, acc);
  ct_vec3 u_par = vscale(vdot(q, mu) + m * l * vdot(w, w) + m * q_acc, q);

  float mu_norm = vnorm(mu);
  /* no desired direction without a desired force (massless payload): no cable error */
  ct_vec3 e_q = mu_norm > 1e-9f ? vcross(vscale(-1.0f / mu_norm, mu), q) : v3(0.0f, 0.0f, 0.0f);
  ct_vec3 correction = vscale(-1.0f, vadd(vmul(p->kq, e_q), vmul(p->kw, w)));
  /* u_perp = m l hat(q) correction - m hat(q)^2 acc, with -hat(q)^2 acc = acc - q (q . acc) */
  ct_vec3 u_perp = vadd(vscale(m * l, vcross(q, correction)), vscale(m, vsub(acc, vscale(q_acc, q))));
  return vadd(u_par, u_perp);
}

/* A rigid payload's M_d (N m, body frame) towards ref_attitude turning at ref_body_rate (Lee's
   geometric attitude loop): -kR e_R - kW e_W + W x J W - J (W x R^T R_r W_r);
   control/rigid.py attitude_moment. */
static CT_OUT_OF_LINE ct_vec3 payload_moment(const ct_params *p, const ct_input *in) {
  const ct_mat3 R = quat_to_mat(in->payload_attitude), Rr = quat_to_mat(in->ref_attitude);
  const ct_mat3 E = mat_t_mat(&Rr, &R); /* R_r^T R */
  const ct_vec3 e_r = v3(0.5f * (E.m[7] - E.m[5]), 0.5f * (E.m[2] - E.m[6]), 0.5f * (E.m[3] - E.m[1]));
  const ct_vec3 w = in->payload_body_rate;
  const ct_vec3 carried = mat_t_vec(E.m, in->ref_body_rate); /* the reference's rate in this body frame */
  const ct_vec3 e_w = vsub(w, carried);
  const ct_vec3 gyroscopic = vcross(w, vmul(p->payload_inertia, w));
  const ct_vec3 feedback_moment = vadd(vmul(p->payload_kr, e_r), vmul(p->payload_komega, e_w));
  return vsub(vsub(gyroscopic, feedback_moment), vmul(p->payload_inertia, vcross(w, carried)));
}

/* cable_force for a rigid payload's cable, whose end is the attachment point: p0 + R r,
   moving at v0 + W x R r, with W x (W x R r) added to a0 - g. */
static CT_OUT_OF_LINE ct_vec3 attached_cable_force(const ct_params *p, ct_vec3 mu, const ct_input *in, ct_vec3 acc) {
  const ct_mat3 R = quat_to_mat(in->payload_attitude);
  const ct_vec3 arm = mat_vec(R.m, p->attachments[p->index]);
  const ct_vec3 spin = mat_vec(R.m, in->payload_body_rate); /* world frame */
  return cable_force(p, mu, in, vadd(in->payload_position, arm), vadd(in->payload_velocity, vcross(spin, arm)),
                     vadd(acc, vcross(spin, vcross(spin, arm))));
}

void ct_payload_update(const ct_params *p, ct_state *s, const ct_input *in, ct_output *out) {
  memset(out, 0, sizeof(*out));
  if (command_done(p, s, in, out)) return;
  ct_vec3 payload_acc = feedback(s, p->dt, p->payload_kp, p->payload_kd, p->payload_ki, p->gravity,
                                 in->payload_position, in->payload_velocity, in);
  ct_vec3 force = vscale(p->payload_mass, payload_acc);
  const int rigid = p->payload_type == CT_PAYLOAD_RIGID;
  if (rigid) {
    const ct_vec3 moment = payload_moment(p, in);
    ct_allocate(p, s, in, force, &moment, out);
  } else {
    ct_allocate(p, s, in, force, 0, out);
  }
  ct_vec3 mu = out->mu[p->index];
  ct_vec3 acc = acceleration_minus_gravity(p, s, in);
  ct_vec3 u = rigid ? attached_cable_force(p, mu, in, acc)
                    : cable_force(p, mu, in, in->payload_position, in->payload_velocity, acc);
  out->mu_desired = mu;
  finish(p, in, u, in->ref_yaw, out);
}
