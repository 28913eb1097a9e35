/* A rigid payload's Eq. (3) about the centroid c of the attachment points r_i: with arms
   d_i = r_i - c (sum d_i = 0), sum mu_i = F and sum d_i x mu_i = M - c x F decouple, and the
   moment rows' Gram matrix is J = sum |d_i|^2 I - d_i d_i^T, which depends on the
   attachments alone (computed once). J is singular when the points lie on a line (no moment
   about it) or coincide (none at all): its pseudo-inverse, from its eigenvectors, then drops
   the moment the cables cannot exert and keeps the force. */
#include <string.h>

#include "wrench.h"

/* eigenvalues below this share of the largest are taken as zero: float32's rounding of a
   line of points leaves about 1e-7 */
#define RANK_FLOOR 1e-5f

/* J = V diag(lambda) V^T by cyclic Jacobi rotations (columns of v: the eigenvectors) */
static void eigen(const float *J, float *lambda, float *v) {
  float a[9];
  memcpy(a, J, sizeof(a));
  static const float identity[9] = {1.0f, 0.0f, 0.0f, 0.0f, 1.0f, 0.0f, 0.0f, 0.0f, 1.0f};
  memcpy(v, identity, sizeof(identity));
  static const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  for (int sweep = 0; sweep < 10; sweep++) {
    const float off = a[1] * a[1] + a[2] * a[2] + a[5] * a[5];
    const float diagonal = a[0] * a[0] + a[4] * a[4] + a[8] * a[8];
    if (!(off > 1e-14f * diagonal)) break;
    for (int k = 0; k < 3; k++) {
      const int p = pairs[k][0], q = pairs[k][1];
      const float apq = a[3 * p + q];
      if (apq == 0.0f) continue;
      /* tan of the angle that clears a_pq: the smaller root of t^2 + 2 theta t - 1 */
      const float theta = (a[3 * q + q] - a[3 * p + p]) / (2.0f * apq);
      const float t = (theta >= 0.0f ? 1.0f : -1.0f) / (fabsf(theta) + sqrtf(theta * theta + 1.0f));
      const float c = 1.0f / sqrtf(t * t + 1.0f), s = t * c;
      for (int m = 0; m < 3; m++) { /* columns p, q of a and v */
        const float ap = a[3 * m + p], aq = a[3 * m + q];
        a[3 * m + p] = c * ap - s * aq;
        a[3 * m + q] = s * ap + c * aq;
        const float vp = v[3 * m + p], vq = v[3 * m + q];
        v[3 * m + p] = c * vp - s * vq;
        v[3 * m + q] = s * vp + c * vq;
      }
      for (int m = 0; m < 3; m++) { /* rows p, q of a */
        const float ap = a[3 * p + m], aq = a[3 * q + m];
        a[3 * p + m] = c * ap - s * aq;
        a[3 * q + m] = s * ap + c * aq;
      }
    }
  }
  for (int k = 0; k < 3; k++) lambda[k] = a[4 * k];
}

void ct_wrench_update(const ct_params *p, ct_wrench *w) {
  const int n = p->team_size;
  if (w->team_size == n && memcmp(w->attachments, p->attachments, sizeof(ct_vec3) * (size_t)n) == 0) return;
  w->team_size = n;
  memcpy(w->attachments, p->attachments, sizeof(ct_vec3) * (size_t)n);
  ct_vec3 c = v3(0.0f, 0.0f, 0.0f);
  for (int i = 0; i < n; i++) c = vadd(c, p->attachments[i]);
  c = vscale(1.0f / (float)n, c);
  w->centroid = c;
  float J[9] = {0.0f};
  for (int i = 0; i < n; i++) {
    const ct_vec3 d = vsub(p->attachments[i], c);
    const float dd = vdot(d, d);
    const float e[3] = {d.x, d.y, d.z};
    for (int r = 0; r < 3; r++)
      for (int s = 0; s < 3; s++) J[3 * r + s] += (r == s ? dd : 0.0f) - e[r] * e[s];
  }
  float lambda[3], v[9];
  eigen(J, lambda, v);
  const float largest = fmaxf(lambda[0], fmaxf(lambda[1], lambda[2]));
  memset(w->inverse, 0, sizeof(w->inverse));
  memset(w->range, 0, sizeof(w->range));
  for (int k = 0; k < 3; k++) {
    if (!(lambda[k] > RANK_FLOOR * largest)) continue;
    for (int r = 0; r < 3; r++)
      for (int s = 0; s < 3; s++) {
        const float outer = v[3 * r + k] * v[3 * s + k];
        w->inverse[3 * r + s] += outer / lambda[k];
        w->range[3 * r + s] += outer;
      }
  }
}

void ct_wrench_pose(const ct_wrench *w, int n, const ct_mat3 *R, ct_vec3 force, ct_vec3 moment, ct_qp *qp) {
  qp->moment = 1;
  qp->force = force;
  for (int i = 0; i < n; i++) qp->arm[i] = mat_vec(R->m, vsub(w->attachments[i], w->centroid));
  /* R J^+ R^T */
  ct_mat3 JR; /* J^+ R^T */
  for (int r = 0; r < 3; r++)
    for (int s = 0; s < 3; s++)
      JR.m[3 * r + s] = w->inverse[3 * r] * R->m[3 * s] + w->inverse[3 * r + 1] * R->m[3 * s + 1] +
                        w->inverse[3 * r + 2] * R->m[3 * s + 2];
  for (int r = 0; r < 3; r++)
    for (int s = 0; s < 3; s++)
      qp->arm_inverse[3 * r + s] = R->m[3 * r] * JR.m[s] + R->m[3 * r + 1] * JR.m[3 + s] + R->m[3 * r + 2] * JR.m[6 + s];
  const ct_vec3 about_centroid = vsub(moment, vcross(w->centroid, mat_t_vec(R->m, force)));
  qp->moment_target = mat_vec(R->m, mat_vec(w->range, about_centroid));
}

void ct_wrench_turn(const ct_qp *qp, int n, ct_vec3 z, ct_vec3 *x) {
  ct_vec3 mean = v3(0.0f, 0.0f, 0.0f);
  for (int i = 0; i < n; i++) mean = vadd(mean, vcross(z, qp->arm[i]));
  mean = vscale(1.0f / (float)n, mean);
  for (int i = 0; i < n; i++) x[i] = vadd(x[i], vsub(vcross(z, qp->arm[i]), mean));
}

void ct_wrench_min_norm(const ct_qp *qp, int n, ct_vec3 *mu) {
  const ct_vec3 share = vscale(1.0f / (float)n, qp->force);
  for (int i = 0; i < n; i++) mu[i] = share;
  ct_wrench_turn(qp, n, mat_vec(qp->arm_inverse, qp->moment_target), mu);
}
