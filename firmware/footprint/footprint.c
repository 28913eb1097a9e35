/* The controller as the Crazyflie would hold it: one robot's parameters, memory, input and
   output in static RAM, one tick per call. Linked only to measure flash and RAM. */
#include "cabletrans.h"

static ct_params params;
static ct_state state;
static ct_input input;
static ct_output output;

int main(void) {
  ct_reset(&state);
  params.team_size = 2;
  params.allocation = CT_ALLOC_QP;
  for (;;) {
    ct_payload_update(&params, &state, &input, &output);
    ct_single_update(&params, &state, &input, &output);
  }
}
