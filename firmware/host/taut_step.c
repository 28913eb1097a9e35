/* ct_taut_step: see taut_step.h. Each expression follows physics/taut.py and vec3.py term by
   term (left to right, as Python evaluates), so the two give the same doubles. */
#include "taut_step.h"

#include <math.h>

static double clip(double f, double top) {
  const double low = f < 0.0 ? 0.0 : f; /* Python's max(f, 0.0) and min(.., top) */
  return top < low ? top : low;
}

static void cross(const double *a, const double *b, double *out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* vec3.rotate_about: v turned by the rotation vector aa (Rodrigues) */
static void rotate_about(double *v, const double *aa) {
  const double angle = sqrt(aa[0] * aa[0] + aa[1] * aa[1] + aa[2] * aa[2]);
  double out[3];
  if (angle < 1e-12) {
    double c[3];
    cross(aa, v, c);
    for (int i = 0; i < 3; i++) out[i] = v[i] + c[i];
  } else {
    const double inv = 1.0 / angle;
    const double k[3] = {inv * aa[0], inv * aa[1], inv * aa[2]};
    const double c = cos(angle), s = sin(angle);
    double kv[3];
    cross(k, v, kv);
    const double kdv = dot(k, v) * (1.0 - c);
    for (int i = 0; i < 3; i++) out[i] = v[i] * c + kv[i] * s + k[i] * kdv;
  }
  for (int i = 0; i < 3; i++) v[i] = out[i];
}

/* vec3.quat_integrate: q (x, y, z, w) advanced by the body rate w over dt, normalised */
static void quat_integrate(double *q, const double *w, double dt) {
  const double angle = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) * dt;
  double b[4];
  if (angle < 1e-12) {
    b[0] = 0.5 * w[0] * dt, b[1] = 0.5 * w[1] * dt, b[2] = 0.5 * w[2] * dt, b[3] = 1.0;
  } else {
    const double s = sin(0.5 * angle) * dt / angle;
    b[0] = w[0] * s, b[1] = w[1] * s, b[2] = w[2] * s, b[3] = cos(0.5 * angle);
  }
  const double ax = q[0], ay = q[1], az = q[2], aw = q[3];
  const double x = aw * b[0] + ax * b[3] + ay * b[2] - az * b[1];
  const double y = aw * b[1] - ax * b[2] + ay * b[3] + az * b[0];
  const double z = aw * b[2] + ax * b[1] - ay * b[0] + az * b[3];
  const double ww = aw * b[3] - ax * b[0] - ay * b[1] - az * b[2];
  const double norm = sqrt(x * x + y * y + z * z + ww * ww);
  q[0] = x / norm, q[1] = y / norm, q[2] = z / norm, q[3] = ww / norm;
}

/* taut._rotate: Euler's rotation equation for a diagonal inertia, then the attitude */
static void rotate(const double *j, const double *torque, double dt, double *attitude, double *rate) {
  const double wx = rate[0], wy = rate[1], wz = rate[2];
  const double dwx = (torque[0] - (wy * j[2] * wz - wz * j[1] * wy)) / j[0];
  const double dwy = (torque[1] - (wz * j[0] * wx - wx * j[2] * wz)) / j[1];
  const double dwz = (torque[2] - (wx * j[1] * wy - wy * j[0] * wx)) / j[2];
  rate[0] = wx + dt * dwx, rate[1] = wy + dt * dwy, rate[2] = wz + dt * dwz;
  quat_integrate(attitude, rate, dt);
}

/* motors.Motors.produce then RobotModel.wrench, for robot i */
static void produce(const ct_taut *s, int i, const double *command, double *motors, double *wrench) {
  const double top = s->max_force[i];
  for (int m = 0; m < 4; m++) {
    const double limited = clip(command[m], top);
    motors[m] = s->lag > 0.0 ? motors[m] + s->lag * (limited - motors[m]) : limited;
  }
  const double f1 = motors[0], f2 = motors[1], f3 = motors[2], f4 = motors[3];
  const double k = s->arm_length[i] / sqrt(2.0), c = s->torque_ratio[i];
  wrench[0] = f1 + f2 + f3 + f4;
  wrench[1] = k * (-f1 - f2 + f3 + f4);
  wrench[2] = k * (-f1 + f2 + f3 - f4);
  wrench[3] = c * (f1 - f2 + f3 - f4);
}

static void thrust_vector(const double *q, double f, double *u) {
  const double x = q[0], y = q[1], z = q[2], w = q[3];
  u[0] = f * (2.0 * (x * z + w * y));
  u[1] = f * (2.0 * (y * z - w * x));
  u[2] = f * (1.0 - 2.0 * (x * x + y * y));
}

/* vec3.solve_sym (Cramer's rule) */
static void solve_sym(const double *m, const double *b, double *x) {
  const double a00 = m[0], a01 = m[1], a02 = m[2], a11 = m[4], a12 = m[5], a22 = m[8];
  const double c00 = a11 * a22 - a12 * a12, c01 = a02 * a12 - a01 * a22, c02 = a01 * a12 - a02 * a11;
  const double c11 = a00 * a22 - a02 * a02, c12 = a01 * a02 - a00 * a12, c22 = a00 * a11 - a01 * a01;
  const double det = a00 * c00 + a01 * c01 + a02 * c02;
  x[0] = (c00 * b[0] + c01 * b[1] + c02 * b[2]) / det;
  x[1] = (c01 * b[0] + c11 * b[1] + c12 * b[2]) / det;
  x[2] = (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det;
}

/* a cable's rate advanced by its angular acceleration dw over dt (kept perpendicular to q
   against rounding), then its direction q turned by the new rate (physics/taut.py turn_cable) */
static void turn_cable(double *q, double *w, const double *dw, double dt) {
  const double wx = w[0] + dt * dw[0], wy = w[1] + dt * dw[1], wz = w[2] + dt * dw[2];
  const double along = wx * q[0] + wy * q[1] + wz * q[2];
  w[0] = wx - along * q[0], w[1] = wy - along * q[1], w[2] = wz - along * q[2];
  const double turn[3] = {dt * w[0], dt * w[1], dt * w[2]};
  rotate_about(q, turn);
}

/* one physics step with a payload (taut.Team._step_with_payload) */
static void step_with_payload(const ct_taut *s, double *row, const double *u, const double *torques,
                              double *tensions, double *a0) {
  const int n = s->n;
  const double dt = s->dt, m0 = s->payload_mass;
  double *p = row + 13 * n, *cables = p + 6;
  double s00 = 0.0, s01 = 0.0, s02 = 0.0, s11 = 0.0, s12 = 0.0, s22 = 0.0, rhs[3] = {0.0, 0.0, 0.0};
  for (int i = 0; i < n; i++) {
    const double m = s->mass[i], l = s->length[i], *q = cables + 6 * i, *w = q + 3;
    s00 += m * q[0] * q[0];
    s01 += m * q[0] * q[1];
    s02 += m * q[0] * q[2];
    s11 += m * q[1] * q[1];
    s12 += m * q[1] * q[2];
    s22 += m * q[2] * q[2];
    const double along = dot(q, u + 3 * i) - m * l * dot(w, w);
    for (int k = 0; k < 3; k++) rhs[k] += q[k] * along;
  }
  const double M0[9] = {m0 + s00, s01, s02, s01, m0 + s11, s12, s02, s12, m0 + s22};
  double g[3];
  solve_sym(M0, rhs, g); /* a0 - g */
  double dws[3 * n];
  for (int i = 0; i < n; i++) {
    const double m = s->mass[i], l = s->length[i], *q = cables + 6 * i, *w = q + 3, *ui = u + 3 * i;
    const double bx = g[0] - ui[0] / m, by = g[1] - ui[1] / m, bz = g[2] - ui[2] / m;
    dws[3 * i] = (q[1] * bz - q[2] * by) / l;
    dws[3 * i + 1] = (q[2] * bx - q[0] * bz) / l;
    dws[3 * i + 2] = (q[0] * by - q[1] * bx) / l;
    tensions[i] = m * (q[0] * bx + q[1] * by + q[2] * bz + l * dot(w, w));
  }
  a0[0] = g[0] + 0.0, a0[1] = g[1] + 0.0, a0[2] = g[2] + -s->gravity;
  double v0[3], p0[3];
  for (int k = 0; k < 3; k++) v0[k] = p[3 + k] + dt * a0[k];
  for (int k = 0; k < 3; k++) p0[k] = p[k] + dt * v0[k];
  for (int i = 0; i < n; i++) {
    const double l = s->length[i];
    double *q = cables + 6 * i, *w = q + 3, *r = row + 13 * i;
    turn_cable(q, w, dws + 3 * i, dt);
    rotate(s->inertia + 3 * i, torques + 3 * i, dt, r + 6, r + 10);
    double dq[3];
    cross(w, q, dq);
    for (int k = 0; k < 3; k++) r[k] = p0[k] - l * q[k];
    for (int k = 0; k < 3; k++) r[3 + k] = v0[k] - l * dq[k];
  }
  for (int k = 0; k < 3; k++) p[k] = p0[k], p[3 + k] = v0[k];
}

/* the payload's rotation matrix (vec3.quat_to_matrix), row-major */
static void rotation(const double *q, double *m) {
  const double x = q[0], y = q[1], z = q[2], w = q[3];
  m[0] = 1.0 - 2.0 * (y * y + z * z), m[1] = 2.0 * (x * y - w * z), m[2] = 2.0 * (x * z + w * y);
  m[3] = 2.0 * (x * y + w * z), m[4] = 1.0 - 2.0 * (x * x + z * z), m[5] = 2.0 * (y * z - w * x);
  m[6] = 2.0 * (x * z - w * y), m[7] = 2.0 * (y * z + w * x), m[8] = 1.0 - 2.0 * (x * x + y * y);
}

static void mat_vec(const double *m, const double *v, double *out) {
  for (int k = 0; k < 3; k++) out[k] = m[3 * k] * v[0] + m[3 * k + 1] * v[1] + m[3 * k + 2] * v[2];
}

/* x = A^-1 b for a symmetric positive definite 6 x 6 A (Cholesky; A is overwritten) */
static void solve6(double *A, const double *b, double *x) {
  for (int j = 0; j < 6; j++) {
    double d = A[6 * j + j];
    for (int k = 0; k < j; k++) d -= A[6 * j + k] * A[6 * j + k];
    A[6 * j + j] = sqrt(d);
    for (int i = j + 1; i < 6; i++) {
      double v = A[6 * i + j];
      for (int k = 0; k < j; k++) v -= A[6 * i + k] * A[6 * j + k];
      A[6 * i + j] = v / A[6 * j + j];
    }
  }
  for (int i = 0; i < 6; i++) {
    double v = b[i];
    for (int k = 0; k < i; k++) v -= A[6 * i + k] * x[k];
    x[i] = v / A[6 * i + i];
  }
  for (int i = 5; i >= 0; i--) {
    double v = x[i];
    for (int k = i + 1; k < 6; k++) v -= A[6 * k + i] * x[k];
    x[i] = v / A[6 * i + i];
  }
}

/* one physics step with a rigid payload (rigid.RigidTeam._step_with_payload: the same
   equations; its 6 x 6 system solved by Cholesky instead of numpy's LU) */
static void step_rigid(const ct_taut *s, double *row, const double *u, const double *torques, double *tensions,
                       double *a0) {
  const int n = s->n;
  const double dt = s->dt, m0 = s->payload_mass, *J = s->payload_inertia;
  double *p = row + 13 * n, *quat = p + 6, *spin = p + 10, *cables = p + 13;
  double R[9], A[36] = {0.0}, rhs[6] = {0.0}, Jw[3], gyro[3];
  rotation(quat, R);
  for (int k = 0; k < 3; k++) A[7 * k] = m0;
  for (int a = 0; a < 3; a++)
    for (int b = 0; b < 3; b++) A[6 * (3 + a) + 3 + b] = J[3 * a + b];
  mat_vec(J, spin, Jw);
  cross(spin, Jw, gyro);
  for (int k = 0; k < 3; k++) rhs[3 + k] = -gyro[k];
  double ks[3 * n], cs[3 * n], ds[n];
  for (int i = 0; i < n; i++) {
    const double m = s->mass[i], l = s->length[i], *r = s->attachment + 3 * i, *q = cables + 6 * i, *w = q + 3;
    double body_q[3], spun[3], spun2[3], *k = ks + 3 * i, *c = cs + 3 * i;
    for (int a = 0; a < 3; a++) body_q[a] = R[a] * q[0] + R[3 + a] * q[1] + R[6 + a] * q[2]; /* R^T q */
    cross(r, body_q, k);
    cross(spin, r, spun);
    cross(spin, spun, spun2);
    mat_vec(R, spun2, c);
    ds[i] = m * (dot(q, c) + l * dot(w, w)) - dot(q, u + 3 * i);
    for (int a = 0; a < 3; a++) {
      for (int b = 0; b < 3; b++) {
        A[6 * a + b] += m * q[a] * q[b];
        A[6 * a + 3 + b] += m * q[a] * k[b];
        A[6 * (3 + a) + b] += m * k[a] * q[b];
        A[6 * (3 + a) + 3 + b] += m * k[a] * k[b];
      }
      rhs[a] -= ds[i] * q[a];
      rhs[3 + a] -= ds[i] * k[a];
    }
  }
  double x[6];
  solve6(A, rhs, x); /* (a0 - g, dW0) */
  const double *spin_rate = x + 3;
  a0[0] = x[0], a0[1] = x[1], a0[2] = x[2] - s->gravity;
  double dws[3 * n];
  for (int i = 0; i < n; i++) {
    const double m = s->mass[i], l = s->length[i], *r = s->attachment + 3 * i, *q = cables + 6 * i, *w = q + 3;
    const double *ui = u + 3 * i, *k = ks + 3 * i, *c = cs + 3 * i;
    tensions[i] = m * dot(q, x) + m * dot(k, spin_rate) + ds[i];
    double turn[3], arm[3], b[3];
    cross(spin_rate, r, turn);
    mat_vec(R, turn, arm);
    const double ww = l * dot(w, w);
    b[0] = a0[0] + arm[0] + c[0] + ww * q[0] - (ui[0] + tensions[i] * q[0]) / m;
    b[1] = a0[1] + arm[1] + c[1] + ww * q[1] - (ui[1] + tensions[i] * q[1]) / m;
    b[2] = a0[2] + arm[2] + c[2] + ww * q[2] - (ui[2] + tensions[i] * q[2]) / m + s->gravity;
    cross(q, b, dws + 3 * i);
    for (int a = 0; a < 3; a++) dws[3 * i + a] /= l;
  }
  for (int k = 0; k < 3; k++) p[3 + k] += dt * a0[k];
  for (int k = 0; k < 3; k++) p[k] += dt * p[3 + k];
  for (int k = 0; k < 3; k++) spin[k] += dt * spin_rate[k];
  quat_integrate(quat, spin, dt);
  rotation(quat, R);
  for (int i = 0; i < n; i++) {
    const double l = s->length[i], *r = s->attachment + 3 * i;
    double *q = cables + 6 * i, *w = q + 3, *robot = row + 13 * i;
    turn_cable(q, w, dws + 3 * i, dt);
    rotate(s->inertia + 3 * i, torques + 3 * i, dt, robot + 6, robot + 10);
    double arm[3], spun[3], moving[3], dq[3];
    mat_vec(R, r, arm);
    cross(spin, r, spun);
    mat_vec(R, spun, moving);
    cross(w, q, dq);
    for (int k = 0; k < 3; k++) robot[k] = p[k] + arm[k] - l * q[k];
    for (int k = 0; k < 3; k++) robot[3 + k] = p[3 + k] + moving[k] - l * dq[k];
  }
}

/* one physics step of free robots (taut.Team._step_free) */
static void step_free(const ct_taut *s, double *row, const double *u, const double *torques) {
  const double dt = s->dt, g[3] = {0.0, 0.0, -s->gravity};
  for (int i = 0; i < s->n; i++) {
    double *r = row + 13 * i;
    const double inv = 1.0 / s->mass[i];
    for (int k = 0; k < 3; k++) {
      const double acc = g[k] + inv * u[3 * i + k];
      r[3 + k] = r[3 + k] + dt * acc;
      r[k] = r[k] + dt * r[3 + k];
    }
    rotate(s->inertia + 3 * i, torques + 3 * i, dt, r + 6, r + 10);
  }
}

void ct_taut_step(const ct_taut *s, const double *motor_forces, int nstep, double *row) {
  const int n = s->n;
  double *motors = row + CT_TAUT_STATE(n, s->payload) - 4 * n, *forces = motors + 4 * n;
  double *tensions = forces + 8 * n, *a0 = tensions + n;
  double u[3 * n], torques[3 * n], wrench[4];
  for (int k = 0; k < nstep; k++) {
    for (int i = 0; i < n; i++) {
      if (k == 0 || s->lag > 0.0) { /* ideal motors give the same forces every step */
        produce(s, i, motor_forces + 4 * i, motors + 4 * i, wrench);
        for (int m = 0; m < 4; m++) forces[8 * i + m] = wrench[m], forces[8 * i + 4 + m] = motors[4 * i + m];
        for (int m = 0; m < 3; m++) torques[3 * i + m] = wrench[1 + m];
      }
      thrust_vector(row + 13 * i + 6, forces[8 * i], u + 3 * i);
    }
    if (s->payload == 2)
      step_rigid(s, row, u, torques, tensions, a0);
    else if (s->payload)
      step_with_payload(s, row, u, torques, tensions, a0);
    else
      step_free(s, row, u, torques);
  }
}
