/* ct_team_update: see team.h. */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include "team.h"

#include <math.h>
#include <time.h>

static ct_vec3 vec3_at(const double *x) {
  ct_vec3 v = {(float)x[0], (float)x[1], (float)x[2]};
  return v;
}

static ct_quat quat_at(const double *x) {
  ct_quat q = {(float)x[0], (float)x[1], (float)x[2], (float)x[3]};
  return q;
}

static double seconds(void) {
  struct timespec now;
  clock_gettime(CLOCK_MONOTONIC, &now);
  return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

static void put3(double *x, ct_vec3 v) {
  x[0] = (double)v.x;
  x[1] = (double)v.y;
  x[2] = (double)v.z;
}

void ct_team_update(int n, const ct_params *params, ct_state *states, ct_input *inputs,
                    ct_output *outputs, const int *kinds, const double *robots,
                    const double *payload, int payload_stride, const double *team,
                    const double *references, double *out) {
  const int stride = CT_TEAM_OUTPUT + 3 * n;
  for (int i = 0; i < n; i++) {
    if (kinds[i] == CT_TEAM_OFF) continue;
    ct_input *in = &inputs[i];
    ct_output *o = &outputs[i];
    const double *r = robots + i * CT_TEAM_STATE;
    in->position = vec3_at(r);
    in->velocity = vec3_at(r + 3);
    in->attitude = quat_at(r + 6);
    in->body_rate = vec3_at(r + 10);
    if (payload) {
      const double *b = payload + i * payload_stride;
      in->payload_position = vec3_at(b);
      in->payload_velocity = vec3_at(b + 3);
      if (params[i].payload_type == CT_PAYLOAD_RIGID) {
        in->payload_attitude = quat_at(b + 6);
        in->payload_body_rate = vec3_at(b + 10);
      }
    }
    for (int k = 0; k < n; k++)
      in->team_positions[k] = team ? vec3_at(team + 3 * (n * i + k)) : vec3_at(robots + k * CT_TEAM_STATE);
    const double *ref = references + i * CT_TEAM_REFERENCE;
    in->command = CT_COMMAND_TRACK;
    in->ref_position = vec3_at(ref);
    in->ref_velocity = vec3_at(ref + 3);
    in->ref_acceleration = vec3_at(ref + 6);
    in->ref_yaw = (float)ref[9];
    in->ref_attitude = quat_at(ref + 10);
    in->ref_body_rate = vec3_at(ref + 14);

    double solve_us = 0.0;
    if (kinds[i] == CT_TEAM_PAYLOAD) {
      const double start = seconds();
      ct_payload_update(&params[i], &states[i], in, o);
      solve_us = 1e6 * (seconds() - start);
    } else {
      ct_single_update(&params[i], &states[i], in, o);
    }

    double *x = out + i * stride;
    x[0] = (double)o->thrust;
    put3(x + 1, o->torque);
    for (int m = 0; m < 4; m++) x[4 + m] = (double)o->motor_forces[m];
    x[8] = (double)o->q_desired.x;
    x[9] = (double)o->q_desired.y;
    x[10] = (double)o->q_desired.z;
    x[11] = (double)o->q_desired.w;
    put3(x + 12, o->mu_desired);
    x[15] = (double)o->qp_status;
    x[16] = (double)o->qp_fallback;
    x[17] = (double)o->qp_iterations;
    x[18] = solve_us;
    int finite = 1;
    for (int k = 0; k < n; k++) {
      put3(x + CT_TEAM_OUTPUT + 3 * k, o->mu[k]);
      finite = finite && isfinite(o->mu[k].x) && isfinite(o->mu[k].y) && isfinite(o->mu[k].z);
    }
    x[19] = finite ? 1.0 : 0.0;
  }
}
