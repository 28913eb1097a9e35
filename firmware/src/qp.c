/*
 * The allocation QP by a dual active-set method (Goldfarb & Idnani 1983), specialised to its
 * structure: the objective is a scaled identity, the only equality is sum_i mu_i = F, and
 * every inequality touches one robot's three forces.
 *
 * With x0 = 2 lambda / (1 + 2 lambda) * previous, the problem is the projection of x0 onto
 * {sum mu_i = F} intersected with the hyperplanes. The equality is removed exactly: y is x0
 * moved onto the affine set (each robot gets an equal share of the residual), and P, the
 * projector onto sum = 0, maps row normals into it. Row r (robot i, normal g) then has
 * Gram entries K_rs = g_r . g_s (delta_{robot r, robot s} - 1/n), so the whole method runs on
 * 3-vectors and a small Cholesky factor of the active rows, with no 3n x 3n matrix anywhere.
 *
 * Iterate: x = y - sum_{r active} lambda_r P a_r with every lambda_r >= 0 (dual feasible).
 * Add the most violated row; step along the part of its normal orthogonal to the active rows,
 * dropping a row whose multiplier would turn negative (partial step) until the new row holds.
 * Infeasibility shows as a violated row that neither a primal nor a dual step can move.
 * Warm start: the previous active set, with its multipliers recomputed and negative ones
 * dropped, is a dual-feasible start, so a slowly changing problem needs few steps.
 *
 * The factor is never recomputed: a row joining the active set appends the row of the factor
 * its step has already computed, a row leaving it is removed by Givens rotations (both O(k^2)
 * for k active rows), and it is kept between solves with the rows it factors, so a warm start
 * on unchanged rows (given hyperplanes) only solves with it.
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "cabletrans.h"
#include "ct_math.h"

#define L_AT(L, i, j) ((L)[(i) * CT_QP_MAX_ACTIVE + (j)])
/* a row whose part outside the active rows' span is below this share of its own Gram entry
   depends on them: float32 rounding leaves about k FLT_EPSILON there */
#define DEPENDENT 1e-6f

typedef struct {
  int n;                          /* robots */
  float share;                    /* 1 / n */
  ct_vec3 y[CT_MAX_ROBOTS];       /* unconstrained optimum on the equality */
  int active[CT_QP_MAX_ACTIVE];   /* active rows, in the factor's order */
  float lambda[CT_QP_MAX_ACTIVE]; /* their multipliers, >= 0 */
  int count;
  int pending;                    /* row being added, -1 if none */
  float lambda_pending;
} solver;

static float gram(const ct_qp *qp, float share, int r, int s) {
  float g = vdot(qp->normal[r], qp->normal[s]);
  return qp->robot[r] == qp->robot[s] ? g * (1.0f - share) : -g * share;
}

/* x = y - sum lambda_r P a_r: per robot, its own rows' pull minus the team's mean pull
   (x holds the own pulls first) */
static void primal(const ct_qp *qp, const solver *sv, ct_vec3 *x) {
  ct_vec3 total = v3(0.0f, 0.0f, 0.0f);
  for (int i = 0; i < sv->n; i++) x[i] = v3(0.0f, 0.0f, 0.0f);
  for (int k = 0; k < sv->count; k++) {
    const int r = sv->active[k];
    if (sv->lambda[k] == 0.0f) continue;
    const ct_vec3 pull = vscale(sv->lambda[k], qp->normal[r]);
    x[qp->robot[r]] = vadd(x[qp->robot[r]], pull);
    total = vadd(total, pull);
  }
  if (sv->pending >= 0 && sv->lambda_pending != 0.0f) {
    const int r = sv->pending;
    const ct_vec3 pull = vscale(sv->lambda_pending, qp->normal[r]);
    x[qp->robot[r]] = vadd(x[qp->robot[r]], pull);
    total = vadd(total, pull);
  }
  ct_vec3 mean = vscale(sv->share, total);
  for (int i = 0; i < sv->n; i++) x[i] = vadd(vsub(sv->y[i], x[i]), mean);
}

/* b = L^-1 b and b = L^-T b for the first k rows of the factor */
static void forward(const float *L, int k, float *b) {
  for (int i = 0; i < k; i++) {
    float sum = b[i];
    for (int m = 0; m < i; m++) sum -= L_AT(L, i, m) * b[m];
    b[i] = sum / L_AT(L, i, i);
  }
}

static void backward(const float *L, int k, float *b) {
  for (int i = k - 1; i >= 0; i--) {
    float sum = b[i];
    for (int m = i + 1; m < k; m++) sum -= L_AT(L, m, i) * b[m];
    b[i] = sum / L_AT(L, i, i);
  }
}

/* Row p joins the active rows with multiplier lambda: l = L^-1 K_Wp (forward() of its Gram
   column) and kpp = K_pp give the factor's new row. Returns 0, changing nothing, when p
   depends on the active rows (or no row is left). */
static int append(ct_qp *qp, solver *sv, int p, float lambda, const float *l, float kpp) {
  const int k = sv->count;
  if (k >= CT_QP_MAX_ACTIVE) return 0;
  float d = kpp;
  for (int m = 0; m < k; m++) d -= l[m] * l[m];
  if (!(d > DEPENDENT * kpp)) return 0;
  memcpy(&L_AT(qp->chol, k, 0), l, sizeof(float) * (size_t)k);
  L_AT(qp->chol, k, k) = sqrtf(d);
  sv->active[k] = p;
  sv->lambda[k] = lambda;
  sv->count++;
  return 1;
}

/* Active row k leaves: the rows below it move up, and Givens rotations of columns j, j + 1
   clear what each moved row holds right of its diagonal. */
static void drop(ct_qp *qp, solver *sv, int k) {
  float *L = qp->chol;
  const int last = sv->count - 1;
  for (int m = k; m < last; m++) {
    sv->active[m] = sv->active[m + 1];
    sv->lambda[m] = sv->lambda[m + 1];
    memcpy(&L_AT(L, m, 0), &L_AT(L, m + 1, 0), sizeof(float) * (size_t)(m + 2));
  }
  for (int j = k; j < last; j++) {
    const float a = L_AT(L, j, j), b = L_AT(L, j, j + 1);
    const float rho = sqrtf(a * a + b * b);
    const float c = a / rho, s = b / rho;
    for (int i = j; i < last; i++) {
      const float u = L_AT(L, i, j), w = L_AT(L, i, j + 1);
      L_AT(L, i, j) = c * u + s * w;
      L_AT(L, i, j + 1) = c * w - s * u;
    }
    L_AT(L, j, j + 1) = 0.0f;
  }
  sv->count = last;
}

/* Row p's Gram column against the active rows and its own entry. */
static float column(const ct_qp *qp, solver *sv, int p, float *kp) {
  for (int k = 0; k < sv->count; k++) kp[k] = gram(qp, sv->share, sv->active[k], p);
  return gram(qp, sv->share, p, p);
}

/* Does the cached factor factor the active rows? Its value depends on their robots and normals. */
static int cached(const ct_qp *qp, const solver *sv) {
  if (qp->cache_count != sv->count || qp->cache_team != qp->team_size) return 0;
  for (int k = 0; k < sv->count; k++) {
    const int r = sv->active[k];
    const ct_vec3 a = qp->cache_normal[k], b = qp->normal[r];
    if (qp->cache_robot[k] != qp->robot[r] || a.x != b.x || a.y != b.y || a.z != b.z) return 0;
  }
  return 1;
}

static void remember(ct_qp *qp, const solver *sv) {
  for (int k = 0; k < sv->count; k++) {
    qp->cache_robot[k] = qp->robot[sv->active[k]];
    qp->cache_normal[k] = qp->normal[sv->active[k]];
  }
  qp->cache_team = qp->team_size;
  qp->cache_count = sv->count;
}

/* The warm rows' factor (cached, or built row by row, skipping dependent rows), then the
   multipliers that make them hold with equality, dropping the most negative until all are >= 0.
   Returns nonzero when the factor is the cached one, unchanged. */
static int warm_start(ct_qp *qp, solver *sv, const ct_qp_warm *warm) {
  sv->count = 0;
  for (int k = 0; k < warm->count && k < CT_QP_MAX_ACTIVE; k++)
    if (warm->rows[k] >= 0 && warm->rows[k] < qp->rows) sv->active[sv->count++] = warm->rows[k];
  int unchanged = cached(qp, sv);
  if (!unchanged) {
    const int wanted = sv->count;
    int rows[CT_QP_MAX_ACTIVE];
    for (int k = 0; k < wanted; k++) rows[k] = sv->active[k];
    sv->count = 0;
    for (int k = 0; k < wanted; k++) {
      float l[CT_QP_MAX_ACTIVE];
      const float kpp = column(qp, sv, rows[k], l);
      forward(qp->chol, sv->count, l);
      append(qp, sv, rows[k], 0.0f, l, kpp);
    }
  }
  qp->cache_count = -1; /* the factor may change from here on */
  while (sv->count > 0) {
    float b[CT_QP_MAX_ACTIVE];
    for (int k = 0; k < sv->count; k++) {
      int r = sv->active[k];
      b[k] = vdot(qp->normal[r], sv->y[qp->robot[r]]) - qp->bound[r];
    }
    forward(qp->chol, sv->count, b);
    backward(qp->chol, sv->count, b);
    int worst = -1;
    for (int k = 0; k < sv->count; k++) {
      if (b[k] < 0.0f && (worst < 0 || b[k] < b[worst])) worst = k;
      sv->lambda[k] = b[k];
    }
    if (worst < 0) return unchanged;
    drop(qp, sv, worst);
    unchanged = 0;
  }
  return unchanged;
}

/* One solve from the active rows in start; warm (may be NULL) receives the next start. */
static int solve_from(ct_qp *qp, const ct_qp_warm *start, ct_qp_warm *warm, ct_vec3 *mu, int *iterations) {
  solver sv;
  const int n = qp->team_size;
  *iterations = 0;
  if (n < 1 || n > CT_MAX_ROBOTS || qp->rows < 0 || qp->rows > CT_QP_MAX_ROWS) return CT_QP_BAD_INPUT;
  sv.n = n;
  sv.share = 1.0f / (float)n;
  sv.pending = -1;
  sv.lambda_pending = 0.0f;

  /* y: the smoothing target moved onto sum mu_i = F by equal shares of the residual */
  if (qp->smoothing != 0.0f) {
    float pull = 2.0f * qp->smoothing / (1.0f + 2.0f * qp->smoothing);
    ct_vec3 residual = qp->force;
    for (int i = 0; i < n; i++) {
      sv.y[i] = vscale(pull, qp->previous[i]);
      residual = vsub(residual, sv.y[i]);
    }
    for (int i = 0; i < n; i++) sv.y[i] = vadd(sv.y[i], vscale(sv.share, residual));
  } else {
    const ct_vec3 even = vscale(sv.share, qp->force);
    for (int i = 0; i < n; i++) sv.y[i] = even;
  }

  int unchanged = warm_start(qp, &sv, start);

  ct_vec3 x[CT_MAX_ROBOTS];
  int status = CT_QP_MAX_ITER;
  while (*iterations < qp->max_iterations) {
    primal(qp, &sv, x);
    if (sv.pending < 0) { /* pick the most violated row */
      float worst = qp->tolerance;
      for (int r = 0; r < qp->rows; r++) {
        float v = vdot(qp->normal[r], x[qp->robot[r]]) - qp->bound[r];
        if (v > worst) { worst = v; sv.pending = r; }
      }
      if (sv.pending < 0) { status = CT_QP_SOLVED; break; }
      sv.lambda_pending = 0.0f;
    }
    (*iterations)++;
    const int p = sv.pending;
    float violation = vdot(qp->normal[p], x[qp->robot[p]]) - qp->bound[p];
    /* r = K_WW^-1 K_Wp: how the active multipliers must shift as row p's grows; l = L^-1 K_Wp
       is the factor's row for p should it join */
    float kp[CT_QP_MAX_ACTIVE], l[CT_QP_MAX_ACTIVE], r[CT_QP_MAX_ACTIVE];
    const float kpp = column(qp, &sv, p, kp);
    memcpy(r, kp, sizeof(float) * (size_t)sv.count);
    forward(qp->chol, sv.count, r);
    memcpy(l, r, sizeof(float) * (size_t)sv.count);
    backward(qp->chol, sv.count, r);
    unchanged = 0;
    if (violation <= qp->tolerance) { /* dual steps alone satisfied it: it joins as it is */
      if (!append(qp, &sv, p, sv.lambda_pending, l, kpp)) {
        /* it depends on the active rows: they take over its pull, lambda_p P a_p = sum lambda_p r_k P a_k */
        for (int k = 0; k < sv.count; k++) {
          const float moved = sv.lambda[k] + sv.lambda_pending * r[k];
          sv.lambda[k] = moved > 0.0f ? moved : 0.0f;
        }
      }
      sv.pending = -1;
      continue;
    }
    float zz = kpp;
    for (int k = 0; k < sv.count; k++) zz -= kp[k] * r[k];

    float t_primal = zz > DEPENDENT * kpp ? violation / zz : INFINITY;
    float t_dual = INFINITY;
    int leaving = -1;
    for (int k = 0; k < sv.count; k++)
      if (r[k] > 0.0f && sv.lambda[k] / r[k] < t_dual) { t_dual = sv.lambda[k] / r[k]; leaving = k; }
    if (isinf(t_primal) && leaving < 0) { status = CT_QP_INFEASIBLE; break; }

    float t = t_primal < t_dual ? t_primal : t_dual;
    for (int k = 0; k < sv.count; k++) sv.lambda[k] -= t * r[k];
    sv.lambda_pending += t;
    if (t_primal <= t_dual) { /* full step: row p holds and joins the active set */
      if (!append(qp, &sv, p, sv.lambda_pending, l, kpp)) { status = CT_QP_INFEASIBLE; break; }
      sv.pending = -1;
    } else { /* partial step: a multiplier reached zero, that row leaves */
      sv.lambda[leaving] = 0.0f;
      drop(qp, &sv, leaving);
    }
  }
  if (status == CT_QP_SOLVED) { /* x is this solution's: the last step's primal() found no violated row */
    /* sum x_i = F holds by construction only up to the rounding of the pulls; numerically
       dependent active rows (an infeasible problem the pivots let through) drive the multipliers
       up until that rounding breaks the equality: report it rather than hand out such a point */
    ct_vec3 sum = v3(0.0f, 0.0f, 0.0f);
    for (int i = 0; i < n; i++) sum = vadd(sum, x[i]);
    ct_vec3 miss = vsub(sum, qp->force);
    float size = fabsf(qp->force.x) + fabsf(qp->force.y) + fabsf(qp->force.z);
    float limit = qp->tolerance + 32.0f * FLT_EPSILON * size;
    if (!(fabsf(miss.x) <= limit && fabsf(miss.y) <= limit && fabsf(miss.z) <= limit))
      status = CT_QP_INFEASIBLE;
  }
  if (status == CT_QP_SOLVED) { /* the next solve starts from this active set and its factor */
    for (int i = 0; i < n; i++) mu[i] = x[i];
    if (unchanged) qp->cache_count = sv.count;
    else remember(qp, &sv);
    if (warm) {
      warm->count = sv.count;
      for (int k = 0; k < sv.count; k++) warm->rows[k] = sv.active[k];
    }
  } else if (warm) {
    warm->count = 0; /* start the next tick cold */
  }
  return status;
}

int ct_qp_solve(ct_qp *qp, ct_qp_warm *warm, ct_vec3 *mu, int *iterations) {
  static const ct_qp_warm cold = {0, {0}};
  const ct_qp_warm *start = warm ? warm : &cold;
  const int warm_started = start->count > 0;
  int status = solve_from(qp, start, warm, mu, iterations);
  if (status == CT_QP_INFEASIBLE && warm_started) {
    /* a warm start carries the rounding of earlier solves in its active set and factor, which
       can make a feasible problem look infeasible: a cold start decides */
    int more;
    status = solve_from(qp, &cold, warm, mu, &more);
    *iterations += more;
  }
  return status;
}
