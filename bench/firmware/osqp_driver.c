/*
 * The seed example's allocation QP solved by OSQP's generated C code (embedded, vector
 * updates), once per simulated control tick, exactly as qp_driver.c poses it to ct_qp_solve.
 * bench/bench_firmware.py generates the solver into the build folder at benchmark time
 * (variables mu_1, mu_2; rows: sum mu = F, then n_i . mu_i <= -offset_i) as seed_workspace.c.
 *
 * usage: osqp_driver warm|cold WARMUP SOLVES time|count [TABLE]
 * warm keeps OSQP's iterate between solves (warm_starting, as the seed's firmware ran it);
 * cold resets it before every solve. Prints one JSON line.
 */
#define _POSIX_C_SOURCE 199309L

#include "osqp.h"
#include "seed_workspace.h"
#include "bench_common.h"
#include "seed_data.h"

static const float normals[2][3] = SEED_NORMALS;
static const float offsets[2] = SEED_OFFSETS;

int main(int argc, char **argv) {
  bench_args a = parse_args(argc, argv);
  const int total = a.warmup + a.solves;
  const double base[3] = SEED_FORCE;
  float *forces = malloc(sizeof(float) * 3 * (size_t)a.table);
  if (!forces) return 1;
  seed_forces(forces, a.table, base, SEED_WEIGHT);

  OSQPSolver *solver = &seed_solver;
  OSQPInt m, n;
  osqp_get_dimensions(solver, &m, &n);
  if (m != 5 || n != 6) {
    fprintf(stderr, "osqp_driver: generated problem is %d x %d, expected 5 x 6\n", (int)m, (int)n);
    return 1;
  }
  /* only the equality rows change between ticks */
  OSQPFloat l[5] = {0, 0, 0, -OSQP_INFTY, -OSQP_INFTY};
  OSQPFloat u[5] = {0, 0, 0, -offsets[0], -offsets[1]};

  bench_stats s = stats_new(a.solves);
  for (int k = 0; k < total; k++) {
    const float *f = forces + 3 * k;
    int64_t t0 = a.timing ? now_ns() : 0;
    for (int r = 0; r < 3; r++) l[r] = u[r] = f[r];
    if (osqp_update_data_vec(solver, OSQP_NULL, l, u) != 0) {
      fprintf(stderr, "osqp_driver: osqp_update_data_vec failed\n");
      return 1;
    }
    if (!a.warm) osqp_cold_start(solver);
    OSQPInt error = osqp_solve(solver);
    if (!a.timing || k < a.warmup) continue;
    int64_t t1 = now_ns();
    s.ns[s.count] = t1 - t0;
    s.iterations[s.count++] = solver->info->iter;
    if (error != 0 || solver->info->status_val != OSQP_SOLVED) {
      s.not_solved++;
      continue;
    }
    float x[6];
    for (int j = 0; j < 6; j++) x[j] = (float)solver->solution->x[j];
    check_seed(&s, x, f, normals, offsets);
  }
  report("osqp_codegen", &a, &s, "");
  return 0;
}
