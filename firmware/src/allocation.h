#ifndef CT_ALLOCATION_H
#define CT_ALLOCATION_H

#include "cabletrans.h"

/* Split the payload force (N, world) into the team's cable forces (out->mu) and report the QP
   status; with a moment (N m, a rigid payload's body frame; NULL for a point mass), by Eq. (3). */
void ct_allocate(const ct_params *p, ct_state *s, const ct_input *in, ct_vec3 force, const ct_vec3 *moment,
                 ct_output *out);

#endif
