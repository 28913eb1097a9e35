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
 * 3-vectors and a factor of the active rows' K, with no 3n x 3n matrix anywhere.
 *
 * A rigid payload's moment rows (Eq. 3 about the attachment points' centroid, wrench.c:
 * sum d_i x mu_i = M with sum d_i = 0) add to P the projection along the moments: with
 * h_r = d_{robot r} x g_r and J^+ the pseudo-inverse of sum |d_i|^2 I - d_i d_i^T,
 * K_rs gains -h_r . J^+ h_s, the pulls' x_i gains (J^+ sum lambda_r h_r) x d_i, and y its
 * share of the moment residual. Such a QP is always factored densely.
 *
 * Iterate: x = y - sum_{r active} lambda_r P a_r with every lambda_r >= 0 (dual feasible).
 * Add the most violated row; step along the part of its normal orthogonal to the active rows,
 * dropping a row whose multiplier would turn negative (partial step) until the new row holds.
 * Infeasibility shows as a violated row that neither a primal nor a dual step can move.
 * Warm start: the previous active set, with its multipliers recomputed and negative ones
 * dropped, is a dual-feasible start, so a slowly changing problem needs few steps.
 *
 * The factor is never recomputed within a solve, and is one of two kinds:
 * - point-mass teams of up to CT_QP_DENSE_TEAM robots (at most 6 active rows) and every rigid
 *   payload's team (at most CT_QP_DENSE_ACTIVE): the Cholesky factor of K.
 *   A row that joins appends the factor row its step has computed, a row that leaves goes by
 *   Givens rotations, and the factor is kept between solves with the rows it factors, so a warm
 *   start on unchanged rows (given hyperplanes) only solves with it;
 * - larger teams: K = B - C C^T / n, with B block diagonal by robot (the Gram matrix of each
 *   robot's active normals, at most 3 x 3) and C the active normals stacked. By the
 *   Sherman-Morrison-Woodbury identity a solve needs each robot's block and one 3 x 3 matrix,
 *   M = n I - sum_i Pi_i (Pi_i the projector onto robot i's active normals): O(k + n) work for
 *   k active rows, and a row that joins or leaves refactors only its robot's block and M.
 *
 * A solve's work is bounded (qp->work_limit, its warm start included): past the bound it stops
 * between rows (a tick's first row is always added), and the next solve goes on from its
 * active set. An answer is handed out only if its active rows and the sum hold to float32's
 * rounding (where the optimum's multipliers are far above |F| they cannot), else it is
 * reported. docs/firmware.md has the figures.
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "cabletrans.h"
#include "ct_math.h"
#include "wrench.h"

#define DENSE CT_QP_DENSE_ACTIVE /* the dense factor's row stride; the blocks' is 3 */
#define L_AT(L, i, j) ((L)[(i) * DENSE + (j)])
/* a row whose part outside the active rows' span is below this share of its own Gram entry
   depends on them: float32 rounding leaves about k FLT_EPSILON there */
#define DEPENDENT 1e-6f

typedef ct_qp_solver solver;

static float gram(const ct_qp *qp, float share, int r, int s) {
  float g = vdot(qp->normal[r], qp->normal[s]);
  return qp->robot[r] == qp->robot[s] ? g * (1.0f - share) : -g * share;
}

/* h_r: row r's moment about the centroid per unit multiplier (moment rows only) */
static ct_vec3 twist(const ct_qp *qp, int r) { return vcross(qp->arm[qp->robot[r]], qp->normal[r]); }

/* primal()'s moment part: x_i += (J^+ sum lambda_r h_r) x d_i */
static CT_OUT_OF_LINE void moment_pulls(const ct_qp *qp, const solver *sv, ct_vec3 *x) {
  ct_vec3 turn = v3(0.0f, 0.0f, 0.0f);
  for (int k = 0; k < sv->count; k++) turn = vadd(turn, vscale(sv->lambda[k], twist(qp, sv->active[k])));
  if (sv->pending >= 0) turn = vadd(turn, vscale(sv->lambda_pending, twist(qp, sv->pending)));
  ct_wrench_turn(qp, sv->n, mat_vec(qp->arm_inverse, turn), x);
}

/* x = y - sum lambda_r P a_r: per robot, its own rows' pull minus the team's mean pull
   (x holds the own pulls first), and with moment rows their part (moment_pulls) */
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
  if (qp->moment) moment_pulls(qp, sv, x);
}

/* b = L^-1 b and b = L^-T b for the first k rows of a lower-triangular factor, row-major with
   the given row stride */
static void forward(const float *L, int stride, int k, float *b) {
  for (int i = 0; i < k; i++) {
    float sum = b[i];
    for (int m = 0; m < i; m++) sum -= L[i * stride + m] * b[m];
    b[i] = sum / L[i * stride + i];
  }
}

static void backward(const float *L, int stride, int k, float *b) {
  for (int i = k - 1; i >= 0; i--) {
    float sum = b[i];
    for (int m = i + 1; m < k; m++) sum -= L[m * stride + i] * b[m];
    b[i] = sum / L[i * stride + i];
  }
}

/* b = (L L^T)^-1 b */
static void factor_solve(const float *L, int stride, int k, float *b) {
  forward(L, stride, k, b);
  backward(L, stride, k, b);
}

/* The dense factor's row for a row joining the k active rows: l = L^-1 K_Wp (forward() of
   its Gram column) and kpp = K_pp. Returns 0, changing nothing, when the row depends on them
   (or no row is left). */
static int dense_append(ct_qp *qp, int k, const float *l, float kpp) {
  if (k >= CT_QP_DENSE_ACTIVE) return 0;
  float d = kpp;
  for (int m = 0; m < k; m++) d -= l[m] * l[m];
  if (!(d > DEPENDENT * kpp)) return 0;
  memcpy(&L_AT(qp->chol, k, 0), l, sizeof(float) * (size_t)k);
  L_AT(qp->chol, k, k) = sqrtf(d);
  return 1;
}

/* Active row k of count leaves the dense factor: the rows below it move up, and Givens
   rotations of columns j, j + 1 clear what each moved row holds right of its diagonal. */
static void dense_drop(ct_qp *qp, int count, int k) {
  float *L = qp->chol;
  const int last = count - 1;
  for (int m = k; m < last; m++) memcpy(&L_AT(L, m, 0), &L_AT(L, m + 1, 0), sizeof(float) * (size_t)(m + 2));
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
}

/* column()'s moment part: K_rp less h_r . J^+ h_p */
static CT_OUT_OF_LINE float moment_column(const ct_qp *qp, const solver *sv, int p, float *kp, float kpp) {
  const ct_vec3 hp = twist(qp, p), jhp = mat_vec(qp->arm_inverse, hp);
  for (int k = 0; k < sv->count; k++) kp[k] -= vdot(twist(qp, sv->active[k]), jhp);
  return kpp - vdot(hp, jhp);
}

/* Row p's Gram column against the active rows and its own entry. */
static float column(const ct_qp *qp, const solver *sv, int p, float *kp) {
  for (int k = 0; k < sv->count; k++) kp[k] = gram(qp, sv->share, sv->active[k], p);
  const float kpp = gram(qp, sv->share, p, p);
  return qp->moment ? moment_column(qp, sv, p, kp, kpp) : kpp;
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

/* ---- larger teams: the active rows robot by robot ---- */

/* Robot i's block from its rows by Gram-Schmidt: orthonormal q_a with g_a = sum_b L_ab q_b, so
   L is the Cholesky factor of N N^T and sum_a q_a q_a^T the projector onto the rows. Returns 0
   when a row depends on the ones before it. */
static int block_factor(ct_qp *qp, int i) {
  float *L = qp->block_chol[i];
  float *pi = qp->block_projector[i];
  ct_vec3 *q = qp->block_basis[i];
  for (int e = 0; e < 6; e++) pi[e] = 0.0f;
  for (int a = 0; a < qp->block_count[i]; a++) {
    const ct_vec3 g = qp->normal[qp->block_rows[i][a]];
    ct_vec3 rest = g;
    for (int b = 0; b < a; b++) {
      L[3 * a + b] = vdot(rest, q[b]);
      rest = vsub(rest, vscale(L[3 * a + b], q[b]));
    }
    const float d = vdot(rest, rest);
    if (!(d > DEPENDENT * vdot(g, g))) return 0;
    L[3 * a + a] = sqrtf(d);
    q[a] = vscale(1.0f / L[3 * a + a], rest);
    pi[0] += q[a].x * q[a].x;
    pi[1] += q[a].x * q[a].y;
    pi[2] += q[a].x * q[a].z;
    pi[3] += q[a].y * q[a].y;
    pi[4] += q[a].y * q[a].z;
    pi[5] += q[a].z * q[a].z;
  }
  return 1;
}

/* M = n I - sum_i Pi_i and its Cholesky factor; 0 when M is (numerically) singular: every
   robot's rows then hold a common direction, and the team's forces cannot shift along it. */
static int coupling_factor(ct_qp *qp, const solver *sv) {
  const float n = (float)sv->n;
  float m[6] = {n, 0.0f, 0.0f, n, 0.0f, n}; /* xx, xy, xz, yy, yz, zz */
  for (int i = 0; i < sv->n; i++)
    if (qp->block_count[i] > 0)
      for (int e = 0; e < 6; e++) m[e] -= qp->block_projector[i][e];
  float *L = qp->coupling_chol;
  const float floor = DEPENDENT * n;
  if (!(m[0] > floor)) return 0;
  L[0] = sqrtf(m[0]);
  L[3] = m[1] / L[0];
  L[6] = m[2] / L[0];
  const float d1 = m[3] - L[3] * L[3];
  if (!(d1 > floor)) return 0;
  L[4] = sqrtf(d1);
  L[7] = (m[4] - L[6] * L[3]) / L[4];
  const float d2 = m[5] - L[6] * L[6] - L[7] * L[7];
  if (!(d2 > floor)) return 0;
  L[8] = sqrtf(d2);
  return 1;
}

/* v = K^-1 v by Woodbury, K^-1 = B^-1 + B^-1 C M^-1 C^T B^-1, with each robot's rows N = L Q
   (Q its orthonormal basis): w = L^-1 v, c = M^-1 sum Q^T w, v = L^-T (w + Q c). */
static void block_solve(const ct_qp *qp, const solver *sv, float *v) {
  float w[CT_MAX_ROBOTS][3];
  for (int k = 0; k < sv->count; k++) w[qp->robot[sv->active[k]]][sv->slot[k]] = v[k];
  float c[3] = {0.0f, 0.0f, 0.0f};
  for (int i = 0; i < sv->n; i++) {
    const int m = qp->block_count[i];
    if (m == 0) continue;
    forward(qp->block_chol[i], 3, m, w[i]);
    for (int a = 0; a < m; a++) {
      const ct_vec3 q = qp->block_basis[i][a];
      c[0] += w[i][a] * q.x;
      c[1] += w[i][a] * q.y;
      c[2] += w[i][a] * q.z;
    }
  }
  factor_solve(qp->coupling_chol, 3, 3, c);
  const ct_vec3 cv = v3(c[0], c[1], c[2]);
  for (int i = 0; i < sv->n; i++) {
    const int m = qp->block_count[i];
    if (m == 0) continue;
    for (int a = 0; a < m; a++) w[i][a] += vdot(qp->block_basis[i][a], cv);
    backward(qp->block_chol[i], 3, m, w[i]);
  }
  for (int k = 0; k < sv->count; k++) v[k] = w[qp->robot[sv->active[k]]][sv->slot[k]];
}

/* Row p joins robot i's block; 0, changing nothing, when it depends on the active rows. */
static int block_join(ct_qp *qp, const solver *sv, int p) {
  const int i = qp->robot[p];
  if (qp->block_count[i] >= 3) return 0;
  qp->block_rows[i][qp->block_count[i]++] = p;
  if (block_factor(qp, i) && coupling_factor(qp, sv)) return 1;
  qp->block_count[i]--; /* the factors as they were */
  block_factor(qp, i);
  coupling_factor(qp, sv);
  return 0;
}

/* Active row k leaves its robot's block (a subset of independent rows stays independent). */
static void block_leave(ct_qp *qp, solver *sv, int k) {
  const int i = qp->robot[sv->active[k]];
  const int from = sv->slot[k];
  const int m = --qp->block_count[i];
  for (int a = from; a < m; a++) qp->block_rows[i][a] = qp->block_rows[i][a + 1];
  for (int s = 0; s < sv->count; s++)
    if (qp->robot[sv->active[s]] == i && sv->slot[s] > from) sv->slot[s]--;
  block_factor(qp, i);
  coupling_factor(qp, sv);
}

/* ---- either factor ---- */

/* How row p stands to the active rows: r = K_WW^-1 K_Wp (how their multipliers shift as p's
   grows) and the return value zz, the square of the part of P a_p outside their span; l is
   the dense factor's row for p (unused with the blocks), kpp = K_pp. */
static float relate(const ct_qp *qp, solver *sv, int p, float *r, float *l, float *kpp) {
  float kp[CT_QP_MAX_ACTIVE];
  *kpp = column(qp, sv, p, kp);
  for (int k = 0; k < sv->count; k++) r[k] = kp[k];
  if (sv->dense) {
    forward(qp->chol, DENSE, sv->count, r);
    for (int k = 0; k < sv->count; k++) l[k] = r[k];
    backward(qp->chol, DENSE, sv->count, r);
    float zz = *kpp;
    for (int k = 0; k < sv->count; k++) zz -= kp[k] * r[k];
    return zz;
  }
  block_solve(qp, sv, r);
  /* z = P a_p - P A_W^T r per robot: its own part minus the team's mean; zz = |z|^2 >= 0 */
  ct_vec3 own[CT_MAX_ROBOTS];
  for (int i = 0; i < sv->n; i++) own[i] = v3(0.0f, 0.0f, 0.0f);
  const ct_vec3 g = qp->normal[p];
  own[qp->robot[p]] = g;
  ct_vec3 total = g;
  for (int k = 0; k < sv->count; k++) {
    const int s = sv->active[k];
    const ct_vec3 pull = vscale(r[k], qp->normal[s]);
    own[qp->robot[s]] = vsub(own[qp->robot[s]], pull);
    total = vsub(total, pull);
  }
  const ct_vec3 mean = vscale(sv->share, total);
  float zz = 0.0f;
  for (int i = 0; i < sv->n; i++) {
    const ct_vec3 z = vsub(own[i], mean);
    zz += vdot(z, z);
  }
  return zz;
}

/* Row p joins the active rows with multiplier lambda (l, kpp: relate()'s, for the dense
   factor); 0, changing nothing, if it depends on them. */
static int join(ct_qp *qp, solver *sv, int p, float lambda, const float *l, float kpp) {
  if (sv->dense) {
    if (!dense_append(qp, sv->count, l, kpp)) return 0;
  } else {
    if (sv->count >= CT_QP_MAX_ACTIVE || !block_join(qp, sv, p)) return 0;
    sv->slot[sv->count] = qp->block_count[qp->robot[p]] - 1;
  }
  sv->active[sv->count] = p;
  sv->lambda[sv->count++] = lambda;
  return 1;
}

/* Active row k leaves. */
static void leave(ct_qp *qp, solver *sv, int k) {
  if (sv->dense) dense_drop(qp, sv->count, k);
  else block_leave(qp, sv, k);
  for (int m = k; m < sv->count - 1; m++) {
    sv->active[m] = sv->active[m + 1];
    sv->lambda[m] = sv->lambda[m + 1];
    sv->slot[m] = sv->slot[m + 1];
  }
  sv->count--;
}

/* The multipliers that make the active rows hold with equality at y: K_WW^-1 (A_W y - b_W). */
static void equality_multipliers(const ct_qp *qp, const solver *sv, float *b) {
  for (int k = 0; k < sv->count; k++) {
    int r = sv->active[k];
    b[k] = vdot(qp->normal[r], sv->y[qp->robot[r]]) - qp->bound[r];
  }
  if (sv->dense) factor_solve(qp->chol, DENSE, sv->count, b);
  else block_solve(qp, sv, b);
}

/* The warm rows' multipliers, making them hold with equality: the most negative dropped, one
   at a time, until all are >= 0 (the dense factor: its drops are cheap). */
static void dense_multipliers(ct_qp *qp, solver *sv, int *unchanged) {
  while (sv->count > 0) {
    float b[CT_QP_MAX_ACTIVE];
    equality_multipliers(qp, sv, b);
    int worst = -1;
    for (int k = 0; k < sv->count; k++) {
      if (b[k] < 0.0f && (worst < 0 || b[k] < b[worst])) worst = k;
      sv->lambda[k] = b[k];
    }
    if (worst < 0) return;
    leave(qp, sv, worst);
    *unchanged = 0;
  }
}

/* The blocks of the rows in sv->active (at most 3 a robot; a robot whose rows depend loses
   them, and all do if M is singular), the active rows put in block order. */
static void block_start(ct_qp *qp, solver *sv) {
  const int wanted = sv->count;
  for (int i = 0; i < sv->n; i++) qp->block_count[i] = 0;
  for (int k = 0; k < wanted; k++) {
    const int r = sv->active[k], i = qp->robot[r];
    if (qp->block_count[i] < 3) qp->block_rows[i][qp->block_count[i]++] = r;
  }
  for (int i = 0; i < sv->n; i++)
    if (!block_factor(qp, i)) qp->block_count[i] = 0;
  if (!coupling_factor(qp, sv)) {
    for (int i = 0; i < sv->n; i++) qp->block_count[i] = 0;
    coupling_factor(qp, sv);
  }
  sv->count = 0;
  for (int i = 0; i < sv->n; i++)
    for (int a = 0; a < qp->block_count[i]; a++) {
      sv->slot[sv->count] = a;
      sv->active[sv->count++] = qp->block_rows[i][a];
    }
}

/* The warm rows' multipliers with the blocks: every negative one dropped at once and the
   blocks rebuilt, until all are >= 0; each round's work counts. A start that would pass the
   work bound starts cold instead (no rows: dual feasible as well). */
static void block_multipliers(ct_qp *qp, solver *sv, int *work) {
  for (;;) {
    block_start(qp, sv);
    *work += 10 * sv->n + 4 * sv->count;
    if (sv->count == 0) return;
    float b[CT_QP_MAX_ACTIVE];
    equality_multipliers(qp, sv, b);
    int kept = 0;
    for (int k = 0; k < sv->count; k++)
      if (b[k] >= 0.0f) {
        sv->active[kept] = sv->active[k];
        sv->lambda[kept++] = b[k];
      }
    if (kept == sv->count) return;
    sv->count = qp->work_limit > 0 && *work > qp->work_limit ? 0 : kept;
  }
}

/* The warm rows' factor (the dense one cached, or built row by row, skipping dependent rows;
   or the blocks) and multipliers: a dual-feasible start. Returns nonzero when the factor is
   the dense one cached, unchanged. */
static int warm_start(ct_qp *qp, solver *sv, const ct_qp_warm *warm, int *work) {
  sv->count = 0;
  for (int k = 0; k < warm->count && k < CT_QP_MAX_ACTIVE; k++)
    if (warm->rows[k] >= 0 && warm->rows[k] < qp->rows) sv->active[sv->count++] = warm->rows[k];
  if (!sv->dense) {
    block_multipliers(qp, sv, work);
    return 0;
  }
  const int wanted = sv->count;
  int unchanged = cached(qp, sv);
  if (!unchanged) {
    int *rows = sv->wanted;
    for (int k = 0; k < wanted && k < CT_QP_DENSE_ACTIVE; k++) rows[k] = sv->active[k];
    sv->count = 0;
    for (int k = 0; k < wanted && k < CT_QP_DENSE_ACTIVE; k++) {
      float *l = sv->factor_row;
      const float kpp = column(qp, sv, rows[k], l);
      forward(qp->chol, DENSE, sv->count, l);
      join(qp, sv, rows[k], 0.0f, l, kpp);
    }
  }
  qp->cache_count = -1; /* the factor may change from here on */
  dense_multipliers(qp, sv, &unchanged);
  *work += 10 * sv->n + 4 * sv->count;
  return unchanged;
}

/* y's share of the moment residual: y_i += (J^+ (M - sum d_j x y_j)) x d_i */
static CT_OUT_OF_LINE void moment_share(const ct_qp *qp, solver *sv) {
  ct_vec3 residual = qp->moment_target;
  for (int i = 0; i < sv->n; i++) residual = vsub(residual, vcross(qp->arm[i], sv->y[i]));
  ct_wrench_turn(qp, sv->n, mat_vec(qp->arm_inverse, residual), sv->y);
}

/* Does sum d_i x x_i = M hold, to the sum's rounding (limit) times the arms? */
static CT_OUT_OF_LINE int moment_holds(const ct_qp *qp, const ct_vec3 *x, float limit) {
  ct_vec3 exerted = v3(0.0f, 0.0f, 0.0f);
  float reach = 0.0f;
  for (int i = 0; i < qp->team_size; i++) {
    exerted = vadd(exerted, vcross(qp->arm[i], x[i]));
    reach = fmaxf(reach, vnorm(qp->arm[i]));
  }
  const ct_vec3 off = vsub(exerted, qp->moment_target), m = qp->moment_target;
  const float bound = reach * limit + 32.0f * FLT_EPSILON * (fabsf(m.x) + fabsf(m.y) + fabsf(m.z));
  return fabsf(off.x) <= bound && fabsf(off.y) <= bound && fabsf(off.z) <= bound;
}

/* One solve from the active rows in start; warm (may be NULL) receives the next start. *work
   counts the tick's work so far (updated); with free_row, the first row is added even past the
   bound, so every tick progresses. */
static int solve_from(ct_qp *qp, const ct_qp_warm *start, ct_qp_warm *warm, ct_vec3 *mu, int *iterations,
                      int *work, int free_row) {
  solver *sv = &qp->solver;
  const int n = qp->team_size;
  *iterations = 0;
  if (n < 1 || n > CT_MAX_ROBOTS || qp->rows < 0 || qp->rows > CT_QP_MAX_ROWS) return CT_QP_BAD_INPUT;
  sv->n = n;
  sv->dense = n <= CT_QP_DENSE_TEAM || qp->moment;
  if (qp->moment && n > CT_RIGID_MAX_ROBOTS) return CT_QP_BAD_INPUT;
  sv->share = 1.0f / (float)n;
  sv->pending = -1;
  sv->lambda_pending = 0.0f;

  /* y: the smoothing target moved onto sum mu_i = F by equal shares of the residual */
  if (qp->smoothing != 0.0f) {
    float pull = 2.0f * qp->smoothing / (1.0f + 2.0f * qp->smoothing);
    ct_vec3 residual = qp->force;
    for (int i = 0; i < n; i++) {
      sv->y[i] = vscale(pull, qp->previous[i]);
      residual = vsub(residual, sv->y[i]);
    }
    for (int i = 0; i < n; i++) sv->y[i] = vadd(sv->y[i], vscale(sv->share, residual));
  } else {
    const ct_vec3 even = vscale(sv->share, qp->force);
    for (int i = 0; i < n; i++) sv->y[i] = even;
  }
  if (qp->moment) moment_share(qp, sv);

  int unchanged = warm_start(qp, sv, start, work);

  ct_vec3 x[CT_MAX_ROBOTS];
  int status = CT_QP_MAX_ITER;
  int joined = 0; /* rows this solve has added */
  while (*iterations < qp->max_iterations) {
    primal(qp, sv, x);
    if (sv->pending < 0) { /* pick the most violated row that is not active */
      /* an active row holds by construction: what rounding shows of it (large multipliers
         make it 1e-6 N) is not a violation, and picking it would cycle */
      for (int k = 0; k < sv->count; k++) qp->held[sv->active[k]] = 1;
      float worst = qp->tolerance;
      for (int r = 0; r < qp->rows; r++) {
        float v = vdot(qp->normal[r], x[qp->robot[r]]) - qp->bound[r];
        if (v > worst && !qp->held[r]) { worst = v; sv->pending = r; }
      }
      for (int k = 0; k < sv->count; k++) qp->held[sv->active[k]] = 0;
      if (sv->pending < 0) { status = CT_QP_SOLVED; break; }
      /* a new row only within the work bound: stopped here, the iterate solves the problem on
         the active rows, and the next solve goes on from them */
      if (qp->work_limit > 0 && *work > qp->work_limit && !(free_row && joined == 0)) {
        sv->pending = -1;
        break;
      }
      sv->lambda_pending = 0.0f;
    }
    /* this step: the scan, primal(), relate(), a join or a leave. Past twice the bound, a row
       being added is given up too (its multiplier dropped: what is left is dual feasible),
       unless it is the tick's first: each tick adds a row, so ticks in turn make progress */
    *work += qp->rows + 4 * sv->count + 10 * sv->n;
    if (qp->work_limit > 0 && *work > 2 * qp->work_limit && !(free_row && joined == 0)) {
      sv->pending = -1;
      break;
    }
    (*iterations)++;
    const int p = sv->pending;
    float violation = vdot(qp->normal[p], x[qp->robot[p]]) - qp->bound[p];
    float r[CT_QP_MAX_ACTIVE], *l = sv->factor_row, kpp;
    const float zz = relate(qp, sv, p, r, l, &kpp);
    unchanged = 0;
    if (violation <= qp->tolerance) { /* dual steps alone satisfied it: it joins as it is */
      if (!join(qp, sv, p, sv->lambda_pending, l, kpp)) {
        /* it depends on the active rows: they take over its pull, lambda_p P a_p = sum lambda_p r_k P a_k */
        for (int k = 0; k < sv->count; k++) {
          const float moved = sv->lambda[k] + sv->lambda_pending * r[k];
          sv->lambda[k] = moved > 0.0f ? moved : 0.0f;
        }
      }
      sv->pending = -1;
      joined++;
      continue;
    }

    float t_primal = zz > DEPENDENT * kpp ? violation / zz : INFINITY;
    float t_dual = INFINITY;
    int leaving = -1;
    for (int k = 0; k < sv->count; k++)
      if (r[k] > 0.0f && sv->lambda[k] / r[k] < t_dual) { t_dual = sv->lambda[k] / r[k]; leaving = k; }
    if (isinf(t_primal) && leaving < 0) { status = CT_QP_INFEASIBLE; break; }

    float t = t_primal < t_dual ? t_primal : t_dual;
    for (int k = 0; k < sv->count; k++) sv->lambda[k] -= t * r[k];
    sv->lambda_pending += t;
    if (t_primal <= t_dual) { /* full step: row p holds and joins the active set */
      if (!join(qp, sv, p, sv->lambda_pending, l, kpp)) { status = CT_QP_INFEASIBLE; break; }
      sv->pending = -1;
      joined++;
    } else { /* partial step: a multiplier reached zero, that row leaves */
      sv->lambda[leaving] = 0.0f;
      leave(qp, sv, leaving);
    }
  }
  if (status == CT_QP_SOLVED) { /* x is this solution's: the last step's primal() found no violated row */
    /* sum x_i = F and the active rows' equalities hold by construction only up to the rounding
       of the pulls. Where the optimum needs multipliers far above |F| (rows nearly dependent,
       or an infeasible problem the pivots let through), that rounding breaks them: x is then
       neither the optimum nor always feasible, and float32 cannot do better, so report it
       rather than hand out such a point (the controller flies its fallback) */
    ct_vec3 sum = v3(0.0f, 0.0f, 0.0f);
    for (int i = 0; i < n; i++) sum = vadd(sum, x[i]);
    ct_vec3 miss = vsub(sum, qp->force);
    float size = fabsf(qp->force.x) + fabsf(qp->force.y) + fabsf(qp->force.z);
    float limit = qp->tolerance + 32.0f * FLT_EPSILON * size;
    if (!(fabsf(miss.x) <= limit && fabsf(miss.y) <= limit && fabsf(miss.z) <= limit))
      status = CT_QP_INFEASIBLE;
    if (qp->moment && !moment_holds(qp, x, limit)) status = CT_QP_INFEASIBLE;
    const float held = qp->tolerance + 8.0f * FLT_EPSILON * size; /* a row sums 3 terms, not n */
    for (int k = 0; k < sv->count && status == CT_QP_SOLVED; k++) {
      const int r = sv->active[k];
      const ct_vec3 g = qp->normal[r];
      const float off = vdot(g, x[qp->robot[r]]) - qp->bound[r];
      if (!(off * off <= held * held * vdot(g, g))) status = CT_QP_INFEASIBLE; /* |off| <= held |g| */
    }
  }
  if (status == CT_QP_SOLVED) for (int i = 0; i < n; i++) mu[i] = x[i];
  if (status == CT_QP_SOLVED || status == CT_QP_MAX_ITER) {
    /* the next solve starts from this active set and its factor: the solution's or, out of
       steps or work, one it goes on from */
    if (sv->dense) { /* the blocks are rebuilt at every warm start: O(n) */
      if (qp->moment) qp->cache_count = -1; /* moment rows turn with the payload: their factor is never kept */
      else if (unchanged) qp->cache_count = sv->count;
      else remember(qp, sv);
    }
    const int kept = unchanged && start == warm && warm->count == sv->count; /* it holds them already */
    if (warm && !kept) {
      warm->count = sv->count;
      for (int k = 0; k < sv->count; k++) warm->rows[k] = sv->active[k];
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
  int work = 0;
  int status = solve_from(qp, start, warm, mu, iterations, &work, 1);
  if (status == CT_QP_INFEASIBLE && warm_started) {
    /* a warm start carries the rounding of earlier solves in its active set and factor, which
       can make a feasible problem look infeasible: a cold start decides, within what is left
       of the work bound (else the next tick starts cold) */
    int more;
    status = solve_from(qp, &cold, warm, mu, &more, &work, 0);
    *iterations += more;
  }
  return status;
}
