/*
 * Per-pass timings of the GLSL backend (bench/GLSL_TIMINGS.md).
 *
 *   sphnb_glsl_timings RADIUS REPEATS FILE.f32 [FILE.f32 ...]
 *
 * For each file of little-endian float32 x y z triples (data/generate.py),
 * runs one warm-up search (shader JIT) and REPEATS timed searches asking for
 * counts and pairs, checks the result against the CPU backend, and prints a
 * Markdown row with the median total and per-pass times in milliseconds, and
 * the median process CPU time of a search (all threads, llvmpipe's too).
 */
#include "sphnb/sphnb.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* CPU time of the whole process (llvmpipe's threads included), seconds: a
 * figure that a loaded machine inflates far less than wall time. */
static double process_cpu_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int by_value(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int m)
{
    qsort(v, (size_t)m, sizeof *v, by_value);
    return m % 2 ? v[m / 2] : 0.5 * (v[m / 2 - 1] + v[m / 2]);
}

int main(int argc, char **argv)
{
    if (argc < 4) {
        fprintf(stderr, "usage: %s RADIUS REPEATS FILE.f32 ...\n", argv[0]);
        return 2;
    }
    double r = atof(argv[1]);
    int repeats = atoi(argv[2]);
    if (repeats < 1 || repeats > 99) repeats = 5;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    sphnb_context *glsl = NULL, *cpu = NULL;
    if (sphnb_create(&cfg, &glsl) != SPHNB_OK) {
        fprintf(stderr, "GLSL: %s\n", sphnb_create_error());
        return 1;
    }
    cfg.backend = SPHNB_BACKEND_CPU;
    sphnb_create(&cfg, &cpu);
    printf("| N | total ms | fps | CPU ms | upload | grid map | sort | cell ranges | reorder | "
           "neighbour map | readback | CPU completion | emit | re-decided | CPU rows |\n");
    printf("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (int f = 3; f < argc; f++) {
        FILE *in = fopen(argv[f], "rb");
        if (!in) {
            perror(argv[f]);
            return 1;
        }
        fseek(in, 0, SEEK_END);
        long bytes = ftell(in);
        fseek(in, 0, SEEK_SET);
        size_t n = (size_t)bytes / 12;
        float *xyz = malloc((size_t)bytes);
        if (!xyz || fread(xyz, 12, n, in) != n) return 1;
        fclose(in);
        sphnb_positions pos = {xyz, n, SPHNB_FLOAT32, 0};
        const unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_SORTED; /* as the CPU's */
        const sphnb_result *res;
        double total[99], pass[SPHNB_GLSL_PASS_COUNT_OF][99], emit[99], cpu_time[99];
        uint64_t redecided = 0, cpu_rows = 0;
        for (int k = -1; k < repeats; k++) {
            double c0 = process_cpu_seconds();
            if (sphnb_search(glsl, &pos, r, what, &res) != SPHNB_OK) {
                fprintf(stderr, "GLSL: %s\n", sphnb_last_error(glsl));
                return 1;
            }
            if (k < 0) { /* warm-up: shader JIT (first file), texture allocation */
                fprintf(stderr, "%s: first search %.1f ms\n", argv[f], 1e3 * res->seconds);
                continue;
            }
            cpu_time[k] = process_cpu_seconds() - c0;
            total[k] = res->seconds;
            emit[k] = res->phase_seconds[SPHNB_PHASE_EMIT];
            for (int p = 0; p < SPHNB_GLSL_PASS_COUNT_OF; p++)
                pass[p][k] = res->glsl->pass_seconds[p];
            redecided = res->glsl->redecided;
            cpu_rows = res->glsl->cpu_particles;
        }
        uint64_t pairs = res->pair_count;
        uint32_t *copy = malloc(2 * pairs * sizeof *copy + 1);
        memcpy(copy, res->pairs, 2 * pairs * sizeof *copy);
        const sphnb_result *want;
        sphnb_search(cpu, &pos, r, what, &want);
        if (want->pair_count != pairs || memcmp(want->pairs, copy, 2 * pairs * sizeof *copy)) {
            fprintf(stderr, "%s: GLSL and CPU results differ\n", argv[f]);
            return 1;
        }
        free(copy);
        double t = median(total, repeats);
        printf("| %zu | %.1f | %.1f | %.1f |", n, 1e3 * t, 1.0 / t,
               1e3 * median(cpu_time, repeats));
        for (int p = 0; p < SPHNB_GLSL_PASS_COUNT_OF; p++)
            printf(" %.1f |", 1e3 * median(pass[p], repeats));
        printf(" %.1f | %llu | %llu |\n", 1e3 * median(emit, repeats),
               (unsigned long long)redecided, (unsigned long long)cpu_rows);
        fflush(stdout);
        free(xyz);
    }
    sphnb_destroy(glsl);
    sphnb_destroy(cpu);
    return 0;
}
