/*
 * The seed example's allocation QP solved by the firmware's ct_qp_solve, once per simulated
 * control tick: 2 robots, F = payload weight plus a drifting perturbation, one fixed hyperplane
 * per robot (seed_data.h, written by bench/bench_firmware.py from the seed's spec).
 *
 * usage: qp_driver warm|cold WARMUP SOLVES time|count [TABLE]
 * warm keeps the active set between solves, as the controller does; cold starts every solve
 * from the unconstrained optimum. Prints one JSON line.
 */
#define _POSIX_C_SOURCE 199309L

#include "cabletrans.h"
#include "bench_common.h"
#include "seed_qp.h"

static const float normals[2][3] = SEED_NORMALS;
static const float offsets[2] = SEED_OFFSETS;
static ct_qp qp; /* large (the workspace is sized for 10 robots): not on the stack */

int main(int argc, char **argv) {
  bench_args a = parse_args(argc, argv);
  const int total = a.warmup + a.solves;
  const double base[3] = SEED_FORCE;
  float *forces = malloc(sizeof(float) * 3 * (size_t)a.table);
  if (!forces) return 1;
  seed_forces(forces, a.table, base, SEED_WEIGHT);

  seed_qp(&qp);

  ct_qp_warm warm = {0, {0}};
  ct_vec3 mu[2];
  bench_stats s = stats_new(a.solves);
  for (int k = 0; k < total; k++) {
    const float *f = forces + 3 * k;
    int64_t t0 = a.timing ? now_ns() : 0;
    qp.force.x = f[0];
    qp.force.y = f[1];
    qp.force.z = f[2];
    int iterations;
    int status = ct_qp_solve(&qp, a.warm ? &warm : NULL, mu, &iterations);
    if (!a.timing || k < a.warmup) continue;
    int64_t t1 = now_ns();
    s.ns[s.count] = t1 - t0;
    s.iterations[s.count++] = iterations;
    if (status != CT_QP_SOLVED) {
      s.not_solved++;
      continue;
    }
    const float x[6] = {mu[0].x, mu[0].y, mu[0].z, mu[1].x, mu[1].y, mu[1].z};
    check_seed(&s, x, f, normals, offsets);
  }
  report("ct_qp_solve", &a, &s, "");
  return 0;
}
