/* ct_fast_forward: see fast_forward.h. */
#include "fast_forward.h"

#include <math.h>
#include <string.h>

/* a pair of robots comes closer than the collision distance or moves apart again (and the
   closest approaches so far updated) */
static int collision_changes(const ct_physics *s, ct_ff *f, const double *row) {
  int change = 0;
  for (int i = 0, pair = 0; i < s->n; i++)
    for (int j = i + 1; j < s->n; j++, pair++) {
      const double *a = row + 13 * i, *b = row + 13 * j;
      const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
      const double d = sqrt(dx * dx + dy * dy + dz * dz);
      if (d < f->min_distance) f->min_distance = d;
      if ((d < f->collision_distance) != (f->touching[pair] != 0)) change = 1;
      else if (f->touching[pair] && d < f->closest[pair]) f->closest[pair] = d;
    }
  return change;
}

/* an allocation that could not use its QP's answer (AllocationMonitor's qp_failure) */
static int fell_back(const ct_physics *s, const ct_ff *f, const int *kinds) {
  const int stride = CT_TEAM_OUTPUT + 3 * s->n;
  for (int i = 0; i < s->n; i++) {
    const double *x = f->out + i * stride;
    if (kinds[i] == CT_TEAM_PAYLOAD && (x[15] != CT_QP_SOLVED || x[16] != CT_FALLBACK_NONE || x[19] != 1.0))
      return 1;
  }
  return 0;
}

/* the step changed what the monitors watch: a cable slack or taut, a contact, a divergence;
   before: the row's tensions and contacts before the step */
static int changed(const ct_physics *s, const ct_ff *f, const double *before, const double *after) {
  const double *now = after + s->state_size + 8 * s->n;
  for (int i = 0; i < s->cables; i++)
    if ((before[i] <= 0.0) != (now[i] <= 0.0)) return 1;
  for (int i = s->cables; i < s->cables + s->pairs; i++)
    if ((before[i] > 0.0) != (now[i] > 0.0)) return 1;
  for (int i = 0; i < s->n; i++) {
    const double *p = after + 13 * i, *w = p + 10;
    if (!(fabs(p[0]) < f->bound && fabs(p[1]) < f->bound && fabs(p[2]) < f->bound)) return 1;
    if (!(fabs(w[0]) + fabs(w[1]) + fabs(w[2]) < f->bound)) return 1;
  }
  return 0;
}

/* tick j of the stretch is one the simulator logs */
static int logged(const ct_ff *f, int j) {
  const long tick = f->first_tick + j;
  return (f->log_every > 0 && tick % f->log_every == 0) || (f->scene_every > 0 && tick % f->scene_every == 0);
}

int ct_fast_forward(const ct_physics *s, ct_ff *f, int ticks, int nstep, const int *kinds,
                    const double *references, const double *tracked_references, double *row,
                    int *stop) {
  const int n = s->n, stride = CT_TEAM_OUTPUT + 3 * n;
  const int flags = s->cables + s->pairs, watched = s->state_size + 8 * n;
  /* the tensions and contacts before a step: a cable per robot, a pair of every two bodies */
  double before[CT_MAX_ROBOTS + (CT_MAX_ROBOTS + 2) * (CT_MAX_ROBOTS + 1) / 2];
  if (n > CT_MAX_ROBOTS || flags > (int)(sizeof before / sizeof before[0])) {
    *stop = CT_FF_BEFORE;
    return 0;
  }
  f->captured = 0;
  for (int j = 0; j < ticks; j++) {
    const int *k = kinds + j * n;
    if (collision_changes(s, f, row)) {
      *stop = CT_FF_BEFORE;
      return j;
    }
    memcpy(f->saved, f->states, (size_t)n * sizeof *f->states);
    ct_team_update(n, f->params, f->states, f->inputs, f->outputs, k, row,
                   s->cables ? row + 13 * n : 0, 0, 0, references + j * n * CT_TEAM_REFERENCE, f->out);
    if (fell_back(s, f, k)) {
      memcpy(f->states, f->saved, (size_t)n * sizeof *f->states); /* undone: the simulator runs it */
      *stop = CT_FF_BEFORE;
      return j;
    }
    const double *ref = tracked_references + 3 * j;
    if (!isnan(ref[0])) {
      const double *p = row + f->tracked;
      const double dx = p[0] - ref[0], dy = p[1] - ref[1], dz = p[2] - ref[2];
      const double e = sqrt(dx * dx + dy * dy + dz * dz);
      f->sq_error += e * e;
      f->error_samples += 1.0;
      f->last_error = e;
    }
    for (int i = 0; i < n; i++)
      for (int m = 0; m < 4; m++)
        f->commands[4 * i + m] = k[i] == CT_TEAM_OFF ? 0.0 : f->out[i * stride + 4 + m];
    if (logged(f, j)) {
      double *c = f->capture + (size_t)f->captured * (size_t)(s->row_size + n * stride);
      memcpy(c, row, (size_t)s->row_size * sizeof *row);
      memcpy(c + s->row_size, f->out, (size_t)(n * stride) * sizeof *row);
      f->captured_ticks[f->captured++] = j;
    }
    memcpy(before, row + watched, (size_t)flags * sizeof *row);
    s->step(s->model, f->commands, nstep, row);
    if (changed(s, f, before, row)) {
      *stop = CT_FF_AFTER;
      return j + 1;
    }
  }
  *stop = CT_FF_DONE;
  return ticks;
}

void ct_mujoco_physics_step(const void *model, const double *motor_forces, int nstep, double *row) {
  ct_mujoco_step((const ct_mujoco *)model, motor_forces, nstep, row);
}

void ct_taut_physics_step(const void *model, const double *motor_forces, int nstep, double *row) {
  ct_taut_step((const ct_taut *)model, motor_forces, nstep, row);
}
