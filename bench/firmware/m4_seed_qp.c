/*
 * The seed example's allocation QP on the Crazyflie's processor: ct_qp_solve as built for the
 * Cortex-M4F, timed call by call by the shared instruction counter (bench/bench_m4.py builds
 * and runs it). The problem is bench_firmware.py's: 2 robots, one given hyperplane each
 * (seed_data.h), F = the payload weight plus a drifting perturbation per solve.
 *
 * -DWARM=1 keeps the active set (and its factor) between solves, as the controller does;
 * -DWARM=0 starts every solve from the unconstrained optimum. WARMUP untimed solves first.
 * CALLS is the counter's -k (the timed calls). Prints one line "SEED solved=S of=K iterations_max=I".
 */
#include "bench_random.h"
#include "seed_qp.h"
#include "semihost.h"

#ifndef WARMUP
#define WARMUP 100
#endif

static float forces[3 * (WARMUP + CALLS)];
static ct_qp qp; /* large (the workspace is sized for 10 robots): not on the stack */
static ct_qp_warm warm;
static ct_vec3 mu[2];
static int next, status, iterations, solved, iterations_max;

static void set_force(void) {
  qp.force.x = forces[3 * next];
  qp.force.y = forces[3 * next + 1];
  qp.force.z = forces[3 * next + 2];
  next++;
}

void bench_run(void) { status = ct_qp_solve(&qp, WARM ? &warm : 0, mu, &iterations); }

void bench_setup(void) {
  const double base[3] = SEED_FORCE;
  seed_forces(forces, WARMUP + CALLS, base, SEED_WEIGHT);
  seed_qp(&qp);
  for (int k = 0; k < WARMUP; k++) {
    set_force();
    bench_run();
  }
}

void bench_pre(void) { set_force(); }

void bench_post(void) {
  solved += status == CT_QP_SOLVED;
  if (iterations > iterations_max) iterations_max = iterations;
}

void bench_report(void) { sh_printf("SEED solved=%d of=%d iterations_max=%d\n", solved, CALLS, iterations_max); }
