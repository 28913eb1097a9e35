/*
 * The hybrid physics' part of a control tick in one call: the team's motor forces limited and
 * mixed into MuJoCo's actuators, MuJoCo stepped, and what the simulator reads back gathered
 * into one row of doubles. MuJoCo is reached through its mj_step function and the arrays of
 * one mjData, handed over as pointers, so no MuJoCo header is needed. Host only, compiled into
 * the Python bindings (cabletrans_cli.physics.hybrid) and never into the Crazyflie build.
 */
#ifndef CABLETRANS_MUJOCO_STEP_H
#define CABLETRANS_MUJOCO_STEP_H

#ifdef __cplusplus
extern "C" {
#endif

typedef void (*ct_mj_step)(const void *model, void *data);

typedef struct {
  int n;                    /* robots */
  int state_size;           /* values of the state in a row: 13 per robot, 6 more with a payload */
  int cables;               /* n with a payload, else 0 */
  int pairs;                /* pairs of bodies (the ground, robots, payload) watched for contact */
  int lag;                  /* 1: the actuators lag (produced forces from act), 0: ideal */
  ct_mj_step step;          /* MuJoCo's mj_step */
  const void *model;        /* mjModel* */
  void *data;               /* mjData* */
  int nq;                   /* size of qpos */
  const double *qpos;       /* mjData arrays */
  const double *qvel;
  double *ctrl;             /* 4 per robot: thrust, body torques */
  const double *act;        /* the lagging actuators' state (NULL when ideal) */
  const double *tensions;   /* sensordata: each cable's limit force, N (NULL without cables) */
  const double *contacts;   /* sensordata: each pair's number of contacts */
  const int *gather;        /* per state value: its index in qpos, or nq + its index in qvel */
  const double *mixer;      /* per robot, 4 x 4 row-major: motor forces -> thrust, torques */
  const double *unmixer;    /* per robot, its inverse */
  const double *max_force;  /* N, per robot: each motor's limit */
} ct_mujoco;

/* The row ct_mujoco_step and ct_mujoco_read fill: the state (state_size), then per robot the
   wrench applied (4) and the motor forces produced (4), then each cable's tension, then each
   pair's number of contacts. */
#define CT_MUJOCO_ROW(s) ((s)->state_size + 8 * (s)->n + (s)->cables + (s)->pairs)

/* motor_forces: 4 per robot, N, as commanded. Each is limited to [0, max_force] and mixed into
   ctrl, MuJoCo steps nstep times with it held, and row receives what it then holds (ideal
   motors produce the limited forces, lagging ones what their actuators' state says). */
void ct_mujoco_step(const ct_mujoco *s, const double *motor_forces, int nstep, double *row);

/* row receives what MuJoCo holds now, as after a step; ideal motors' produced forces are left
   as they are in the row (the step writes them). */
void ct_mujoco_read(const ct_mujoco *s, double *row);

#ifdef __cplusplus
}
#endif

#endif
