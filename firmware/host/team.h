/*
 * The simulator's side of the firmware: every robot's controller of a team in one call per
 * control tick, from and to flat arrays of doubles. Host only, compiled into the Python
 * bindings and never into the Crazyflie build; each robot still runs its own ct_params,
 * ct_state, ct_input and ct_output, exactly as through ct_single_update and ct_payload_update.
 */
#ifndef CABLETRANS_TEAM_H
#define CABLETRANS_TEAM_H

#include "cabletrans.h"

#ifdef __cplusplus
extern "C" {
#endif

/* what a robot runs this tick */
enum ct_team_kind { CT_TEAM_OFF = 0, CT_TEAM_SINGLE = 1, CT_TEAM_PAYLOAD = 2 };

#define CT_TEAM_STATE 13     /* per robot in: position, velocity, attitude (x, y, z, w), body rate */
#define CT_TEAM_PAYLOAD_STATE 6 /* in: payload position, velocity */
#define CT_TEAM_RIGID_STATE 13 /* in: a rigid payload's position, velocity, attitude (x, y, z, w), body rate */
/* per robot in: reference position, velocity, acceleration, yaw; a rigid payload's reference
   attitude (x, y, z, w) and steady body rate */
#define CT_TEAM_REFERENCE 17
/* per robot out: thrust, torque[3], motor_forces[4], q_desired[4], mu_desired[3], qp_status,
   qp_fallback, qp_iterations, solve time (us; payload kind only), 1 if every mu is finite
   (else 0), then mu[team_size][3] */
#define CT_TEAM_OUTPUT 20

/* For each robot i of n with kind[i] != CT_TEAM_OFF: its ct_input from robots[i], the payload
   at payload + i * payload_stride (stride 0: the same for every robot; payload NULL without
   one; CT_TEAM_RIGID_STATE values for a robot whose params carry a rigid payload), the team's positions (team + 3 n i, every robot's; team NULL: each robot's own from
   robots) and references[i] (command TRACK), then its kind's update;
   out[i * (CT_TEAM_OUTPUT + 3 n) ...] receives its output. Robots that are off are skipped:
   their outputs are left as they are. */
void ct_team_update(int n, const ct_params *params, ct_state *states, ct_input *inputs,
                    ct_output *outputs, const int *kinds, const double *robots,
                    const double *payload, int payload_stride, const double *team,
                    const double *references, double *out);

#ifdef __cplusplus
}
#endif

#endif
