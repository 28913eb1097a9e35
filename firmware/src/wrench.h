/* A rigid payload's Eq. (3): the cable geometry from the attachment points, and each tick's
   equality in the world frame (see wrench.c). */
#ifndef CT_WRENCH_H
#define CT_WRENCH_H

#include "cabletrans.h"
#include "ct_math.h"

/* w computed from p's attachment points, unless it already is. */
void ct_wrench_update(const ct_params *p, ct_wrench *w);

/* This tick's equality into qp (moment, arm, arm_inverse, moment_target): the payload at
   attitude R, the force F (N, world) and the moment M_d (N m, body frame) it is asked for,
   the part of the moment about the centroid the cables cannot exert dropped. */
void ct_wrench_pose(const ct_wrench *w, int n, const ct_mat3 *R, ct_vec3 force, ct_vec3 moment, ct_qp *qp);

/* The minimum-norm solution of qp's equality (Eq. 4): F / n + (J^+ M) x arm_i. */
void ct_wrench_min_norm(const ct_qp *qp, int n, ct_vec3 *mu);

/* x_i += z x arm_i for every robot, less their mean: the arms sum to zero only up to float32
   rounding, and a large z (points close together) would make that rounding give up force */
void ct_wrench_turn(const ct_qp *qp, int n, ct_vec3 z, ct_vec3 *x);

#endif
