/*
 * The drivers' repeatable random numbers and the seed example's force sequence, in plain C99
 * with no clock or file: shared by the host drivers (bench_common.h) and the Cortex-M4 ones.
 */
#ifndef BENCH_RANDOM_H
#define BENCH_RANDOM_H

#include <math.h>
#include <stdint.h>

/* xorshift64*: the same sequence on every machine and libc, unlike rand() */
static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static inline double uniform01(void) {
  rng_state ^= rng_state >> 12;
  rng_state ^= rng_state << 25;
  rng_state ^= rng_state >> 27;
  return (double)((rng_state * 0x2545F4914F6CDD1Dull) >> 11) * (1.0 / 9007199254740992.0);
}
static inline double normal01(void) { /* Box-Muller */
  double u = uniform01(), w = uniform01();
  return sqrt(-2.0 * log(1.0 - u)) * cos(6.283185307179586 * w);
}

/*
 * The seed example's payload force with a drifting perturbation, as consecutive control ticks
 * see it: per axis a mean-reverting random walk x <- (1 - r) x + N(0, (s W)^2), s = 2 % of the
 * weight W per tick, r = 0.05 (stationary spread about 6 % of W), like bench/bench_qp.py.
 * forces holds 3 floats per solve.
 */
static inline void seed_forces(float *forces, int count, const double base[3], double weight) {
  double x[3] = {0.0, 0.0, 0.0};
  for (int k = 0; k < count; k++)
    for (int a = 0; a < 3; a++) {
      x[a] = 0.95 * x[a] + normal01() * 0.02 * weight;
      forces[3 * k + a] = (float)(base[a] + x[a]);
    }
}

#endif
