/*
 * One robot's full controller tick, ct_payload_update with QP allocation, over a recorded
 * sequence of ticks. bench/bench_firmware.py writes both files with the firmware's own Python
 * bindings, so the driver runs exactly what the simulator's firmware controller would:
 *   PARAMS  one ct_params, filled by cabletrans_cli.firmware.parameters(exp, 0, payload=True)
 *   INPUTS  ct_input records, one per tick (robot 0's view of the team and the payload)
 *
 * usage: tick_driver PARAMS INPUTS WARMUP TICKS time|count
 * Runs WARMUP + TICKS ticks from the start of INPUTS and prints one JSON line; the checksum
 * (thrust and mu_desired summed over every tick run) lets the caller compare it with the
 * bindings on the same inputs.
 */
#define _POSIX_C_SOURCE 199309L

#include "cabletrans.h"
#include "bench_common.h"

static ct_params params;
static ct_state state; /* holds the QP workspace: large, so static */
static ct_output out;

/* Largest violation of this tick's QP rows and of sum mu = F by the team's allocation, in double. */
static void check_tick(bench_stats *s, const ct_qp *qp, const ct_vec3 *mu) {
  for (int r = 0; r < qp->rows; r++) {
    const ct_vec3 n = qp->normal[r], m = mu[qp->robot[r]];
    double v = (double)n.x * (double)m.x + (double)n.y * (double)m.y + (double)n.z * (double)m.z - (double)qp->bound[r];
    if (v > s->max_violation) s->max_violation = v;
  }
  double sum[3] = {-(double)qp->force.x, -(double)qp->force.y, -(double)qp->force.z};
  for (int i = 0; i < qp->team_size; i++) {
    sum[0] += (double)mu[i].x;
    sum[1] += (double)mu[i].y;
    sum[2] += (double)mu[i].z;
  }
  for (int a = 0; a < 3; a++)
    if (fabs(sum[a]) > s->max_equality_residual) s->max_equality_residual = fabs(sum[a]);
}

int main(int argc, char **argv) {
  if (argc != 6 || (strcmp(argv[5], "time") && strcmp(argv[5], "count"))) {
    fprintf(stderr, "usage: %s PARAMS INPUTS WARMUP TICKS time|count\n", argv[0]);
    return 2;
  }
  size_t count;
  ct_params *p = read_records("tick_driver", argv[1], sizeof(ct_params), &count);
  if (count != 1) {
    fprintf(stderr, "tick_driver: %s must hold exactly one ct_params\n", argv[1]);
    return 2;
  }
  params = *p;
  const ct_input *inputs = read_records("tick_driver", argv[2], sizeof(ct_input), &count);
  const int warmup = atoi(argv[3]), ticks = atoi(argv[4]), timing = strcmp(argv[5], "time") == 0;
  if (warmup < 0 || ticks < 1 || (size_t)warmup + (size_t)ticks > count) {
    fprintf(stderr, "tick_driver: need 0 <= WARMUP, 1 <= TICKS, WARMUP + TICKS <= %zu recorded ticks\n", count);
    return 2;
  }

  ct_reset(&state);
  bench_stats s = stats_new(ticks);
  int fallbacks = 0, stopped = 0; /* stopped: by the QP's work bound (ctrlQp.work), flying its fallback */
  long long iterations_total = 0;
  double checksum = 0.0;
  for (int k = 0; k < warmup + ticks; k++) {
    int64_t t0 = timing ? now_ns() : 0;
    ct_payload_update(&params, &state, &inputs[k], &out);
    if (!timing) continue;
    int64_t t1 = now_ns();
    iterations_total += out.qp_iterations;
    checksum += (double)out.thrust;
    checksum += (double)out.mu_desired.x;
    checksum += (double)out.mu_desired.y;
    checksum += (double)out.mu_desired.z;
    if (k < warmup) continue;
    s.ns[s.count] = t1 - t0;
    s.iterations[s.count++] = out.qp_iterations;
    fallbacks += out.qp_fallback != 0;
    if (out.qp_status != CT_QP_SOLVED) {
      if (out.qp_status == CT_QP_MAX_ITER) stopped++;
      else s.not_solved++;
      continue;
    }
    check_tick(&s, &state.qp, out.mu);
  }
  bench_args a = {1, warmup, ticks, timing, warmup + ticks};
  char name[64], extra[192];
  snprintf(name, sizeof(name), "ct_payload_update, %d robots", params.team_size);
  snprintf(extra, sizeof(extra),
           ", \"qp_rows\": %d, \"fallbacks\": %d, \"stopped\": %d, \"iterations_total\": %lld, \"checksum\": %.17g",
           state.qp.rows, fallbacks, stopped, iterations_total, checksum);
  report(name, &a, &s, extra);
  return 0;
}
