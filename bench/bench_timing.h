/*
 * Timing helpers shared by the benchmark programs in bench/ (not part of the
 * library): a monotonic wall clock and the median of repeated timings.
 */
#ifndef SPHNB_BENCH_TIMING_H
#define SPHNB_BENCH_TIMING_H

#include <math.h>
#include <stdlib.h>
#include <time.h>

/* Monotonic wall clock, seconds. */
static inline double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static inline int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Median of v[0..n) (sorted in place); NAN when n is 0. */
static inline double median(double *v, int n)
{
    if (n == 0) return NAN;
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

#endif
