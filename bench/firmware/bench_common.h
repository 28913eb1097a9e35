/*
 * Shared by the host benchmark drivers (bench/bench_firmware.py builds and runs them): the
 * clock, order statistics, the record files and the command line (the random numbers and the
 * seed example's forces are in bench_random.h). Driver code only, never linked into the firmware.
 *
 * The drivers run in one of two modes: "time" (a clock read and a constraint check around
 * every call, outside the timed span) or "count" (neither, for callgrind: the per-call
 * instructions are the difference of two runs, so everything outside the loop cancels).
 */
#ifndef BENCH_COMMON_H
#define BENCH_COMMON_H

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_random.h"

static inline int64_t now_ns(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}

static inline int compare_i64(const void *a, const void *b) {
  int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
  return (x > y) - (x < y);
}

/* Linear interpolation between order statistics, as numpy.percentile does; sorts v. */
static inline double quantile(int64_t *v, int n, double q) {
  qsort(v, (size_t)n, sizeof(int64_t), compare_i64);
  double position = q * (double)(n - 1);
  int lo = (int)position;
  if (lo >= n - 1) return (double)v[n - 1];
  return (double)v[lo] + (position - (double)lo) * (double)(v[lo + 1] - v[lo]);
}

/* What one pair of clock reads costs: every timed call includes it once. */
static inline double timer_overhead_ns(void) {
  enum { PAIRS = 10001 };
  static int64_t d[PAIRS];
  for (int k = 0; k < PAIRS; k++) {
    int64_t t0 = now_ns();
    d[k] = now_ns() - t0;
  }
  return quantile(d, PAIRS, 0.5);
}

/* Reads the whole file at path: its size must be a whole number of records; who names the
   driver in error messages. */
static inline void *read_records(const char *who, const char *path, size_t record, size_t *count) {
  FILE *f = fopen(path, "rb");
  if (!f) {
    fprintf(stderr, "%s: cannot open %s\n", who, path);
    exit(2);
  }
  fseek(f, 0, SEEK_END);
  long size = ftell(f);
  fseek(f, 0, SEEK_SET);
  if (size <= 0 || (size_t)size % record != 0) {
    fprintf(stderr, "%s: %s holds %ld bytes, not a multiple of %zu (built from another header?)\n", who, path,
            size, record);
    exit(2);
  }
  void *data = malloc((size_t)size);
  if (!data || fread(data, 1, (size_t)size, f) != (size_t)size) {
    fprintf(stderr, "%s: cannot read %s\n", who, path);
    exit(2);
  }
  fclose(f);
  *count = (size_t)size / record;
  return data;
}

typedef struct {
  int warm;    /* reuse the last solution (active set or ADMM iterate) */
  int warmup;  /* untimed solves first */
  int solves;  /* timed solves */
  int timing;  /* 1: "time" mode, 0: "count" mode */
  int table;   /* forces generated, >= warmup + solves: equal in two count runs, so it cancels */
} bench_args;

/* argv: warm|cold WARMUP SOLVES time|count [TABLE] */
static inline bench_args parse_args(int argc, char **argv) {
  bench_args a = {1, 0, 0, 1, 0};
  if ((argc != 5 && argc != 6) || (strcmp(argv[1], "warm") && strcmp(argv[1], "cold")) ||
      (strcmp(argv[4], "time") && strcmp(argv[4], "count"))) {
    fprintf(stderr, "usage: %s warm|cold WARMUP SOLVES time|count [TABLE]\n", argv[0]);
    exit(2);
  }
  a.warm = strcmp(argv[1], "warm") == 0;
  a.warmup = atoi(argv[2]);
  a.solves = atoi(argv[3]);
  a.timing = strcmp(argv[4], "time") == 0;
  a.table = argc == 6 ? atoi(argv[5]) : 0;
  if (a.warmup < 0 || a.solves < 1) {
    fprintf(stderr, "%s: WARMUP must be >= 0 and SOLVES >= 1\n", argv[0]);
    exit(2);
  }
  if (a.table < a.warmup + a.solves) a.table = a.warmup + a.solves;
  return a;
}

/* Per-solve results of a timed run, summarised as one JSON line by report(). */
typedef struct {
  int64_t *ns;
  int64_t *iterations;
  int count;
  int not_solved;
  double max_violation;         /* N, max over solves and hyperplanes of n . mu + offset, >= 0 */
  double max_equality_residual; /* N, max |sum mu - F| over axes */
} bench_stats;

static inline bench_stats stats_new(int solves) {
  bench_stats s;
  memset(&s, 0, sizeof(s));
  s.ns = calloc((size_t)solves, sizeof(int64_t));
  s.iterations = calloc((size_t)solves, sizeof(int64_t));
  if (!s.ns || !s.iterations) {
    fprintf(stderr, "out of memory\n");
    exit(1);
  }
  return s;
}

/* The seed example's constraints for 2 robots' forces mu (6 floats), checked in double. */
static inline void check_seed(bench_stats *s, const float *mu, const float *force, const float normals[2][3],
                       const float offsets[2]) {
  for (int i = 0; i < 2; i++) {
    double v = offsets[i];
    for (int a = 0; a < 3; a++) v += (double)normals[i][a] * (double)mu[3 * i + a];
    if (v > s->max_violation) s->max_violation = v;
  }
  for (int a = 0; a < 3; a++) {
    double r = fabs((double)mu[a] + (double)mu[3 + a] - (double)force[a]);
    if (r > s->max_equality_residual) s->max_equality_residual = r;
  }
}

/* One JSON line; extra (may be empty) holds further ", \"key\": value" fields. */
static inline void report(const char *solver, const bench_args *a, bench_stats *s, const char *extra) {
  printf("{\"solver\": \"%s\", \"start\": \"%s\", \"solves\": %d", solver, a->warm ? "warm" : "cold", a->solves);
  if (a->timing) {
    double timer = timer_overhead_ns();
    int64_t iter_max = 0;
    for (int k = 0; k < s->count; k++) iter_max = s->iterations[k] > iter_max ? s->iterations[k] : iter_max;
    double median = quantile(s->ns, s->count, 0.5), p99 = quantile(s->ns, s->count, 0.99);
    double iter_median = quantile(s->iterations, s->count, 0.5);
    /* quantile() sorted ns: its last entry is the slowest */
    printf(", \"median_ns\": %.1f, \"p99_ns\": %.1f, \"max_ns\": %.1f, \"timer_ns\": %.1f", median, p99,
           (double)s->ns[s->count - 1], timer);
    printf(", \"iterations_median\": %.1f, \"iterations_max\": %lld", iter_median, (long long)iter_max);
    printf(", \"not_solved\": %d, \"max_violation\": %.6g, \"max_equality_residual\": %.6g", s->not_solved,
           s->max_violation, s->max_equality_residual);
  }
  printf("%s}\n", extra);
}

#endif
