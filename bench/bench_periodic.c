/*
 * bench_periodic: what a periodic box costs against the same search without
 * one, side by side in one run (issue 15: at most 1.1x on a 1M fully
 * periodic uniform box).
 *
 *   bench_periodic [--n N] [--neighbours K] [--reps R] [--threads T] [--float32]
 *
 * N uniform random particles in the unit cube, r chosen for K neighbours on
 * average (default 1M, 40). For each output (counts; sorted pairs; pairs in
 * any order to a pair sink) the open and the fully periodic search run
 * alternately R times (default 5) on one context each; prints the median
 * seconds, the ratio and the pair counts (the periodic one has the pairs
 * across the faces more).
 */
#include <sphnb/sphnb.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_timing.h"

static int discard(const uint32_t *pairs, size_t count, void *user)
{
    (void)pairs;
    *(uint64_t *)user += count;
    return 0;
}

int main(int argc, char **argv)
{
    size_t n = 1000000;
    double neighbours = 40.0;
    int reps = 5, threads = 0, f32 = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--n") && i + 1 < argc)
            n = (size_t)strtoull(argv[++i], NULL, 10);
        else if (!strcmp(argv[i], "--neighbours") && i + 1 < argc)
            neighbours = atof(argv[++i]);
        else if (!strcmp(argv[i], "--reps") && i + 1 < argc)
            reps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--threads") && i + 1 < argc)
            threads = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--float32"))
            f32 = 1;
        else {
            fprintf(stderr, "usage: bench_periodic [--n N] [--neighbours K] [--reps R] "
                            "[--threads T] [--float32]\n");
            return 2;
        }
    }
    if (reps < 1 || reps > 99 || n < 2) return 2;
    double *xyz = malloc(3 * n * sizeof *xyz);
    float *xyz32 = malloc(3 * n * sizeof *xyz32);
    if (!xyz || !xyz32) return 1;
    uint64_t state = 42;
    for (size_t i = 0; i < 3 * n; i++) { /* splitmix64, floats exactly so both types agree */
        uint64_t z = (state += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        z ^= z >> 31;
        xyz32[i] = (float)((double)(z >> 40) * 0x1p-24); /* [0, 1) in float */
        xyz[i] = xyz32[i];
    }
    const double r = cbrt(neighbours / ((double)n * 4.0 / 3.0 * 3.14159265358979323846));
    const double box[6] = {0, 1, 0, 1, 0, 1};
    sphnb_positions pos = {f32 ? (const void *)xyz32 : (const void *)xyz, n,
                           f32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64, 0};
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = threads;
    sphnb_context *ctx[2];
    for (int p = 0; p < 2; p++)
        if (sphnb_create(&cfg, &ctx[p]) != SPHNB_OK) return 1;
    sphnb_set_periodic_box(ctx[1], box, SPHNB_PERIODIC_X | SPHNB_PERIODIC_Y | SPHNB_PERIODIC_Z);
    printf("n=%zu r=%.6g %s, %d repetitions, medians\n\n", n, r, f32 ? "float32" : "float64",
           reps);
    printf("| output | open s | periodic s | periodic / open | pairs open | pairs periodic |\n");
    printf("|---|---|---|---|---|---|\n");
    const char *names[3] = {"counts", "pairs (sorted)", "pairs, grid order, sink"};
    const unsigned whats[3] = {SPHNB_COUNTS, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_SORTED,
                               SPHNB_PAIRS};
    for (int m = 0; m < 3; m++) {
        double t[2][99];
        uint64_t pairs[2] = {0, 0};
        for (int rep = 0; rep < reps; rep++)
            for (int k = 0; k < 2; k++) {
                int p = (rep & 1) ? 1 - k : k; /* alternate which runs first */
                uint64_t sunk = 0;
                sphnb_set_pair_sink(ctx[p], m == 2 ? discard : NULL, &sunk);
                const sphnb_result *res;
                double t0 = now();
                if (sphnb_search(ctx[p], &pos, r, whats[m], &res) != SPHNB_OK) {
                    fprintf(stderr, "search failed: %s\n", sphnb_last_error(ctx[p]));
                    return 1;
                }
                t[p][rep] = now() - t0;
                pairs[p] = res->pair_count;
            }
        double open = median(t[0], reps), periodic = median(t[1], reps);
        printf("| %s | %.4f | %.4f | %.3f | %llu | %llu |\n", names[m], open, periodic,
               periodic / open, (unsigned long long)pairs[0], (unsigned long long)pairs[1]);
    }
    for (int p = 0; p < 2; p++) sphnb_destroy(ctx[p]);
    free(xyz);
    free(xyz32);
    return 0;
}
