#ifndef CT_ALLOCATION_H
#define CT_ALLOCATION_H

#include "cabletrans.h"

/* Split the payload force into the team's cable forces (out->mu) and report the QP status. */
void ct_allocate(const ct_params *p, ct_state *s, const ct_input *in, ct_vec3 force, ct_output *out);

#endif
