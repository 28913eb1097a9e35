/*
 * Steady control ticks of a firmware team on the hybrid physics, all in C: while nothing
 * happens that the simulator would act on or report (no robots coming closer than the collision
 * distance or moving apart again, every allocation solved, no cable going slack or taut, no
 * contact starting or ending, no divergence), the simulator hands whole stretches of ticks to
 * one call instead of going through Python at each. Each tick is exactly what the simulator's
 * loop does: ct_team_update on the state the physics holds, then the physics' step with the
 * motor forces, for either physics in C (MuJoCo's, ct_mujoco_step; the taut cables',
 * ct_taut_step). Host only, never in the Crazyflie build.
 */
#ifndef CABLETRANS_FAST_FORWARD_H
#define CABLETRANS_FAST_FORWARD_H

#include "mujoco_step.h"
#include "taut_step.h"
#include "team.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A physics in C as the fast path sees it: its row holds each robot's state (13 values, its
   position first) at 13 i, the payload's at 13 n, then after state_size values per robot 8
   (the last step's wrench and motor forces), each cable's tension and each watched pair's
   contact count; row_size values in all. */
typedef void (*ct_physics_step)(const void *model, const double *motor_forces, int nstep, double *row);

typedef struct {
  int n;              /* robots */
  int state_size;
  int cables;         /* tensions after the forces (n with a payload, else 0) */
  int pairs;          /* contact counts after the tensions */
  int row_size;
  ct_physics_step step;
  const void *model;  /* what step is given: a ct_mujoco or a ct_taut */
} ct_physics;

/* the two physics' steps in that form */
void ct_mujoco_physics_step(const void *model, const double *motor_forces, int nstep, double *row);
void ct_taut_physics_step(const void *model, const double *motor_forces, int nstep, double *row);

/* what stopped a stretch of ticks */
enum ct_ff_stop {
  CT_FF_DONE = 0,   /* every tick asked for ran and was steady */
  CT_FF_BEFORE = 1, /* the next tick is not steady before its step: nothing of it ran */
  CT_FF_AFTER = 2   /* the last tick that ran was stepped, and its step changed something */
};

typedef struct {
  /* the team, as firmware.team.FirmwareTeam holds it */
  const ct_params *params;
  ct_state *states;
  ct_input *inputs;
  ct_output *outputs;
  ct_state *saved;      /* n: the controllers' states before a tick, to undo one not steady */
  double *out;          /* the team's output block (ct_team_update) */
  double *commands;     /* 4 n: the motor forces handed to the physics */
  /* the watch */
  double collision_distance; /* m: a pair coming closer, or moving apart, is not steady */
  const int *touching;       /* per pair of robots (0-1, 0-2, ..., 1-2, ...): 1 while closer */
  double *closest;           /* per pair: m, its closest approach while closer (updated) */
  double bound;              /* a position or body rate beyond it has diverged (physics.state) */
  int tracked;               /* the row's index of the tracked position (payload, else robot 0) */
  /* what the run has tracked so far; updated tick by tick */
  double sq_error;      /* m^2: sum of the tracking error squared */
  double error_samples; /* ticks with a reference */
  double last_error;    /* m */
  double min_distance;  /* m: closest approach of any pair */
  /* the ticks the simulator logs (a sample every log_every ticks, a scene every scene_every,
     counted from first_tick; 0: none): each one's row before its step, then the team's
     output block, is copied to capture (row_size + n (CT_TEAM_OUTPUT + 3 n) values per tick),
     and its index in the stretch to captured_ticks; captured counts them */
  int log_every, scene_every;
  long first_tick;
  double *capture;
  int *captured_ticks;
  int captured;
} ct_ff;

/* Up to `ticks` ticks from the state in row (as the physics' step leaves it): tick j runs robot
   i's kinds[j n + i] on references[(j n + i) CT_TEAM_REFERENCE ...], with the tracked
   reference position at tracked_references[3 j ...] (NaN: none). A tick to log is captured
   (ct_ff's capture) and runs on, so only what the monitors must see stops a stretch. Returns the ticks that ran
   (their steps taken); *stop says why it ended (enum ct_ff_stop). */
int ct_fast_forward(const ct_physics *s, ct_ff *f, int ticks, int nstep, const int *kinds,
                    const double *references, const double *tracked_references, double *row,
                    int *stop);

#ifdef __cplusplus
}
#endif

#endif
