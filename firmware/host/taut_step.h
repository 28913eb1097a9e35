/*
 * The taut-cable physics (cabletrans_cli/physics/taut.py, the readable reference) in C: the
 * same equations in the same order of operations, so a step gives the Python model's numbers.
 * The state lives in one row of doubles; a step reads and rewrites it. Host only, compiled
 * into the Python bindings and never into the Crazyflie build.
 */
#ifndef CABLETRANS_TAUT_STEP_H
#define CABLETRANS_TAUT_STEP_H

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
  int n;                     /* robots */
  int payload;               /* 1: a point-mass payload on cables, 2: a rigid one, 0: free robots */
  double gravity;            /* m/s^2 */
  double payload_mass;       /* kg */
  double lag;                /* per physics step, 1 - exp(-dt / time constant); 0: ideal motors */
  double dt;                 /* s, one physics step */
  const double *mass;        /* kg, per robot */
  const double *inertia;     /* kg m^2, 3 per robot (diagonal) */
  const double *length;      /* m, per robot's cable */
  const double *arm_length;  /* m, per robot */
  const double *torque_ratio;/* m, per robot */
  const double *max_force;   /* N, per robot: each motor's limit */
  /* a rigid payload's (physics/rigid.py): its inertia (9, body frame, row-major) and each
     robot's attachment point (3 per robot, body frame); unused otherwise */
  const double *payload_inertia;
  const double *attachment;
} ct_taut;

/* The row: per robot position, velocity, attitude (x, y, z, w), body rate (13); with a
   payload its position and velocity (6; a rigid one's then its attitude and body rate, 13 in
   all), then per robot the cable direction q and rate w (6);
   per robot the motors' forces (4, what they produce now); that is the state. Then per robot
   the thrust and body torque of the last step (4) and its motor forces (4); with a payload
   each cable's tension, then the payload's acceleration (3). */
#define CT_TAUT_PAYLOAD(payload) ((payload) == 2 ? 13 : (payload) ? 6 : 0)
#define CT_TAUT_STATE(n, payload) (13 * (n) + CT_TAUT_PAYLOAD(payload) + ((payload) ? 6 * (n) : 0) + 4 * (n))
#define CT_TAUT_ROW(n, payload) (CT_TAUT_STATE(n, payload) + 8 * (n) + ((payload) ? (n) + 3 : 0))

/* motor_forces: 4 per robot, N, as commanded, held for nstep steps of s->dt. */
void ct_taut_step(const ct_taut *s, const double *motor_forces, int nstep, double *row);

#ifdef __cplusplus
}
#endif

#endif
