/* Cable-force allocation: min-norm split or the seed's QP (Eq. 9) with its fallbacks.
   Mirrors cabletrans_cli/control/allocation.py; the QP itself is solved in qp.c. */
#include <string.h>

#include "allocation.h"
#include "ct_math.h"
#include "wrench.h"

/* |mu . d| <= T * TENSION_BOUND for the 3 axes and 4 diagonals: a polytope inside |mu| <= T */
#define INV_SQRT3 0.57735026919f
static const ct_vec3 tension_directions[7] = {
    {1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f},
    {INV_SQRT3, INV_SQRT3, INV_SQRT3}, {INV_SQRT3, INV_SQRT3, -INV_SQRT3},
    {INV_SQRT3, -INV_SQRT3, INV_SQRT3}, {-INV_SQRT3, INV_SQRT3, INV_SQRT3}};
static const float tension_bound = 0.80689822f; /* 1 / |(1, sqrt 3 - 1, 0)| */

static void add_row(ct_qp *qp, int robot, ct_vec3 normal, float bound) {
  if (qp->rows >= CT_QP_MAX_ROWS) return; /* cannot happen within the team limits */
  qp->robot[qp->rows] = robot;
  qp->normal[qp->rows] = normal;
  qp->bound[qp->rows] = bound;
  qp->rows++;
}

/* One separating hyperplane per robot of every pair, from the directions seen from each
   cable's payload end (a rigid payload's attachment points, else its position); see
   pair_hyperplanes in allocation.py. */
static void add_pair_rows(const ct_params *p, const ct_input *in, ct_vec3 force, ct_qp *qp) {
  ct_vec3 dirs[CT_MAX_ROBOTS];
  const int n = p->team_size;
  if (p->payload_type == CT_PAYLOAD_RIGID) {
    const ct_mat3 R = quat_to_mat(in->payload_attitude);
    for (int i = 0; i < n; i++) {
      const ct_vec3 end = vadd(in->payload_position, mat_vec(R.m, p->attachments[i]));
      dirs[i] = vnormalize(vsub(in->team_positions[i], end));
    }
  } else {
    for (int i = 0; i < n; i++) dirs[i] = vnormalize(vsub(in->team_positions[i], in->payload_position));
  }
  float fn = vnorm(force);
  ct_vec3 f = fn > 1e-9f ? vscale(1.0f / fn, force) : v3(0.0f, 0.0f, 1.0f);
  ct_vec3 tilt = vscale(tanf(p->safety_angle), f);
  for (int i = 0; i < n; i++) {
    for (int j = i + 1; j < n; j++) {
      ct_vec3 d = vsub(dirs[j], dirs[i]);
      ct_vec3 m = vsub(d, vscale(vdot(d, f), f));
      float mn = vnorm(m);
      if (mn < 1e-9f) { /* same direction: separate along a fixed axis */
        m = vcross(f, v3(1.0f, 0.0f, 0.0f));
        if (vnorm(m) < 1e-6f) m = vcross(f, v3(0.0f, 1.0f, 0.0f));
        mn = vnorm(m);
      }
      m = vscale(1.0f / mn, m);
      add_row(qp, i, vadd(m, tilt), 0.0f);
      add_row(qp, j, vsub(tilt, m), 0.0f);
    }
  }
}

void ct_qp_build(const ct_params *p, const ct_input *in, ct_vec3 force, const ct_vec3 *previous, ct_qp *qp) {
  const int n = p->team_size;
  qp->team_size = n;
  qp->rows = 0;
  qp->force = force;
  qp->moment = 0;
  qp->smoothing = previous ? p->smoothing : 0.0f;
  for (int i = 0; i < n; i++) qp->previous[i] = previous ? previous[i] : v3(0.0f, 0.0f, 0.0f);
  qp->tolerance = p->qp_tolerance;
  qp->max_iterations = p->qp_max_iterations;
  qp->work_limit = p->qp_work_limit;
  for (int i = 0; i < n; i++)
    for (int k = 0; k < p->hyperplane_count[i]; k++)
      add_row(qp, i, p->hyperplanes[i][k].normal, -p->hyperplanes[i][k].offset);
  if (p->auto_hyperplanes) add_pair_rows(p, in, force, qp);
  if (p->max_tension > 0.0f) {
    const float b = p->max_tension * tension_bound;
    for (int i = 0; i < n; i++)
      for (int k = 0; k < 7; k++) {
        add_row(qp, i, tension_directions[k], b);
        add_row(qp, i, vscale(-1.0f, tension_directions[k]), b);
      }
  }
  if (p->max_lift > 0.0f)
    for (int i = 0; i < n; i++) add_row(qp, i, v3(0.0f, 0.0f, 1.0f), p->max_lift);
}

static void min_norm(int n, ct_vec3 force, ct_vec3 *mu) {
  ct_vec3 share = vscale(1.0f / (float)n, force);
  for (int i = 0; i < n; i++) mu[i] = share;
}

/* A rigid payload's Eq. (3) this tick into s->qp. */
static CT_OUT_OF_LINE void rigid_equality(const ct_params *p, ct_state *s, const ct_input *in, ct_vec3 force,
                                          const ct_vec3 *moment) {
  const ct_mat3 R = quat_to_mat(in->payload_attitude);
  ct_wrench_update(p, &s->wrench);
  ct_wrench_pose(&s->wrench, p->team_size, &R, force, *moment, &s->qp);
}

void ct_allocate(const ct_params *p, ct_state *s, const ct_input *in, ct_vec3 force, const ct_vec3 *moment,
                 ct_output *out) {
  const int n = p->team_size;
  const int rigid = moment != 0;
  out->qp_status = CT_QP_SOLVED;
  out->qp_iterations = 0;
  out->qp_fallback = CT_FALLBACK_NONE;
  if (p->allocation != CT_ALLOC_QP) {
    if (rigid) {
      rigid_equality(p, s, in, force, moment);
      ct_wrench_min_norm(&s->qp, n, out->mu);
    } else {
      min_norm(n, force, out->mu);
    }
    return;
  }
  ct_qp_build(p, in, force, s->have_last_mu ? s->last_mu : 0, &s->qp);
  if (rigid) rigid_equality(p, s, in, force, moment);
  ct_vec3 mu[CT_MAX_ROBOTS];
  out->qp_status = ct_qp_solve(&s->qp, &s->warm, mu, &out->qp_iterations);
  if (out->qp_status == CT_QP_SOLVED) {
    memcpy(out->mu, mu, sizeof(ct_vec3) * (size_t)n);
    memcpy(s->last_mu, mu, sizeof(ct_vec3) * (size_t)n);
    s->have_last_mu = 1;
  } else if (s->have_last_mu) {
    memcpy(out->mu, s->last_mu, sizeof(ct_vec3) * (size_t)n);
    out->qp_fallback = CT_FALLBACK_LAST_FEASIBLE;
  } else {
    if (rigid) ct_wrench_min_norm(&s->qp, n, out->mu);
    else min_norm(n, force, out->mu);
    out->qp_fallback = CT_FALLBACK_MIN_NORM;
  }
}
