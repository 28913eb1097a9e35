/* ct_mujoco_step, ct_mujoco_read: see mujoco_step.h. */
#include "mujoco_step.h"

static double clip(double f, double max) { return f < 0.0 ? 0.0 : (f > max ? max : f); }

/* out = m x, m 4 x 4 row-major */
static void apply4(const double *m, const double *x, double *out) {
  for (int r = 0; r < 4; r++)
    out[r] = m[4 * r] * x[0] + m[4 * r + 1] * x[1] + m[4 * r + 2] * x[2] + m[4 * r + 3] * x[3];
}

void ct_mujoco_read(const ct_mujoco *s, double *row) {
  for (int k = 0; k < s->state_size; k++) {
    const int i = s->gather[k];
    row[k] = i < s->nq ? s->qpos[i] : s->qvel[i - s->nq];
  }
  const double *wrench = s->lag ? s->act : s->ctrl;
  double *out = row + s->state_size;
  for (int i = 0; i < s->n; i++, out += 8) {
    for (int k = 0; k < 4; k++) out[k] = wrench[4 * i + k];
    if (s->lag) apply4(s->unmixer + 16 * i, wrench + 4 * i, out + 4);
  }
  for (int i = 0; i < s->cables; i++) *out++ = s->tensions[i];
  for (int i = 0; i < s->pairs; i++) *out++ = s->contacts[i];
}

void ct_mujoco_step(const ct_mujoco *s, const double *motor_forces, int nstep, double *row) {
  for (int i = 0; i < s->n; i++) {
    /* limited in the row's place for what ideal motors produce (lag: overwritten by the read) */
    double *limited = row + s->state_size + 8 * i + 4;
    for (int k = 0; k < 4; k++) limited[k] = clip(motor_forces[4 * i + k], s->max_force[i]);
    apply4(s->mixer + 16 * i, limited, s->ctrl + 4 * i);
  }
  for (int k = 0; k < nstep; k++) s->step(s->model, s->data);
  ct_mujoco_read(s, row);
}
