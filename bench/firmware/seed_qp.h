/*
 * The seed example's allocation QP as the seed drivers pose it (qp_driver.c on the host,
 * m4_seed_qp.c on the Cortex-M4): 2 robots, one given hyperplane each, from seed_data.h, which
 * bench/bench_firmware.py writes from the seed's spec. The force is set per solve.
 */
#ifndef BENCH_SEED_QP_H
#define BENCH_SEED_QP_H

#include "cabletrans.h"
#include "seed_data.h"

static inline void seed_qp(ct_qp *qp) {
  static const float normals[2][3] = SEED_NORMALS;
  static const float offsets[2] = SEED_OFFSETS;
  qp->team_size = 2;
  qp->rows = 2;
  for (int i = 0; i < 2; i++) {
    qp->robot[i] = i;
    qp->normal[i].x = normals[i][0];
    qp->normal[i].y = normals[i][1];
    qp->normal[i].z = normals[i][2];
    qp->bound[i] = -offsets[i];
  }
  qp->smoothing = 0.0f; /* the seed's plain QP: no previous solution in the objective */
  qp->tolerance = SEED_TOLERANCE;
  qp->max_iterations = SEED_MAX_ITERATIONS;
}

#endif
