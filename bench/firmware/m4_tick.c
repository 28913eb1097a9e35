/*
 * One robot's payload tick (ct_payload_update) on the Crazyflie's processor, over a recorded
 * closed-loop run: bench/bench_m4.py records every robot's ct_input at every tick through the
 * firmware's bindings and builds this driver for the shared instruction counter. Each robot
 * replays the run from a fresh ct_state, robot after robot, so every timed call is one tick
 * exactly as that robot ran it.
 *
 * -DPARAMS="path" ROBOTS ct_params records, -DINPUTS="path" ROBOTS x TICKS ct_input records
 * (robot-major, PARAMS_SIZE and INPUT_SIZE bytes each), read through semihosting outside the
 * timed calls; CALLS = ROBOTS x TICKS is
 * the counter's -k. bench_report prints each call's timer span ("TICKS ..."): the counter's own
 * figures are these spans less one constant, which bench_m4.py takes from their minimum and
 * checks on the median and maximum.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "cabletrans.h"
#include "semihost.h"

#define TIM2_CNT (*(volatile uint32_t *)0x40000024u)
#define SYS_OPEN 0x01
#define SYS_READ 0x06

/* the records are the host's structs: the same layout on the M4 (4-byte fields only) */
typedef char params_as_recorded[sizeof(ct_params) == PARAMS_SIZE ? 1 : -1];
typedef char input_as_recorded[sizeof(ct_input) == INPUT_SIZE ? 1 : -1];

static ct_params params;
static ct_state state; /* holds the QP workspace: large, so static */
static ct_input input;
static ct_output out;
static uint32_t spans[CALLS];
static int handle, call, solved, infeasible, fallbacks, iterations_max;
static uint32_t started;

static int semihost(int op, void *arg) {
  register int r0 __asm("r0") = op;
  register void *r1 __asm("r1") = arg;
  __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

static int open_file(const char *path) {
  uint32_t args[3] = {(uint32_t)path, 1 /* "rb" */, (uint32_t)strlen(path)};
  int h = semihost(SYS_OPEN, args);
  if (h < 0) {
    sh_printf("m4_tick: cannot open %s\n", path);
    sh_exit(2);
  }
  return h;
}

static void read_record(int h, void *into, uint32_t size) {
  uint32_t args[3] = {(uint32_t)h, (uint32_t)into, size};
  if (semihost(SYS_READ, args) != 0) { /* SYS_READ returns the bytes it did not read */
    sh_printf("m4_tick: a record file is shorter than ROBOTS x TICKS records\n");
    sh_exit(2);
  }
}

static int params_handle;

void bench_setup(void) {
  params_handle = open_file(PARAMS);
  handle = open_file(INPUTS);
}

void bench_pre(void) {
  if (call % TICKS == 0) { /* the next robot's replay */
    read_record(params_handle, &params, sizeof(params));
    ct_reset(&state);
  }
  read_record(handle, &input, sizeof(input));
  started = TIM2_CNT;
}

void bench_run(void) { ct_payload_update(&params, &state, &input, &out); }

void bench_post(void) {
  spans[call++] = TIM2_CNT - started;
  solved += out.qp_status == CT_QP_SOLVED;
  infeasible += out.qp_status == CT_QP_INFEASIBLE;
  fallbacks += out.qp_fallback != CT_FALLBACK_NONE;
  if (out.qp_iterations > iterations_max) iterations_max = out.qp_iterations;
}

static int ascending(const void *a, const void *b) {
  uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
  return (x > y) - (x < y);
}

void bench_report(void) {
  qsort(spans, CALLS, sizeof(spans[0]), ascending);
  sh_printf("TICKS calls=%d min=%lu median=%lu p99=%lu max=%lu solved=%d infeasible=%d fallbacks=%d iterations_max=%d\n",
            CALLS, (unsigned long)spans[0], (unsigned long)spans[CALLS / 2],
            (unsigned long)spans[(99 * (CALLS - 1)) / 100], (unsigned long)spans[CALLS - 1], solved, infeasible,
            fallbacks, iterations_max);
}
