/*
 * bench_steps: what skipping saves (point sets with an activation table) and
 * what a context kept between steps saves, measured side by side in one run.
 *
 *   bench_steps [--fluid SIDE] [--layers L] [--steps S] [--threads T]
 *
 * (--steps 0: the tank part only.)
 *
 * 1. Tank: a jittered fluid block of SIDE^3 particles (spacing 0.01) in an
 *    open tank with L layers of boundary particles, r = 0.02. Searched as one
 *    set, and as fluid + boundary sets with boundary->boundary off (and with
 *    only fluid->fluid). Each filtered result is checked against the
 *    unfiltered pair list with the same rules applied.
 * 2. Steps: the fluid block advected by Enright's velocity field for S
 *    steps; each step searched by a fresh context and by one context kept
 *    between steps (which reuses its memory), in an order that alternates
 *    from step to step. Every result is compared with the first of the step.
 * Prints markdown tables: medians (and CPU seconds of the process, both
 * threads, which the other users of a shared machine disturb less).
 */
#include <sphnb/sphnb.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <sys/resource.h>

#include "bench_timing.h"

#define REPS 7

static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static long page_faults(void)
{
    struct rusage u;
    getrusage(RUSAGE_SELF, &u);
    return u.ru_minflt + u.ru_majflt;
}

static uint64_t rng_state = 42;
static double uniform(void)
{
    rng_state = rng_state * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(rng_state >> 11) * 0x1p-53;
}

static void die(sphnb_context *ctx, const char *what)
{
    fprintf(stderr, "bench_steps: %s: %s\n", what, ctx ? sphnb_last_error(ctx) : "");
    exit(1);
}

int main(int argc, char **argv)
{
    int side = 60, layers = 3, steps = 50, threads = 2;
    for (int i = 1; i + 1 < argc; i += 2) {
        if (!strcmp(argv[i], "--fluid")) side = atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--layers")) layers = atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--steps")) steps = atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--threads")) threads = atoi(argv[i + 1]);
    }
    const double spacing = 0.01, r = 0.02;
    size_t nf = (size_t)side * side * side;
    double *fluid = malloc(3 * nf * sizeof *fluid);
    for (size_t i = 0; i < nf; i++) {
        fluid[3 * i] = spacing * (0.5 + (double)(i % side)) + spacing * 0.2 * (uniform() - 0.5);
        fluid[3 * i + 1] = spacing * (0.5 + (double)((i / side) % side)) + spacing * 0.2 * (uniform() - 0.5);
        fluid[3 * i + 2] = spacing * (0.5 + (double)(i / ((size_t)side * side))) + spacing * 0.2 * (uniform() - 0.5);
    }
    size_t cap = (size_t)(side + 2 * layers) * (side + 2 * layers) * (side + layers), nb = 0;
    double *bound = malloc(3 * cap * sizeof *bound);
    for (int z = -layers; z < side; z++)
        for (int y = -layers; y < side + layers; y++)
            for (int x = -layers; x < side + layers; x++) {
                if (x >= 0 && x < side && y >= 0 && y < side && z >= 0) continue;
                bound[3 * nb] = spacing * (x + 0.5);
                bound[3 * nb + 1] = spacing * (y + 0.5);
                bound[3 * nb + 2] = spacing * (z + 0.5);
                nb++;
            }
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = threads;
    sphnb_context *ctx;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) die(NULL, sphnb_create_error());

    /* ---- 1. tank ---- */
    sphnb_point_set sets[2] = {{{fluid, nf, SPHNB_FLOAT64, 0}, NULL},
                               {{bound, nb, SPHNB_FLOAT64, 0}, NULL}};
    const uint8_t all[4] = {1, 1, 1, 1}, no_bb[4] = {1, 1, 1, 0}, ff_only[4] = {1, 0, 0, 0};
    struct { const char *name; const uint8_t *table; } configs[3] = {
        {"everything (one search)", all}, {"boundary-boundary off", no_bb}, {"fluid-fluid only", ff_only}};
    /* reference: the unfiltered pairs, rules applied afterwards */
    const sphnb_result *res;
    if (sphnb_search_sets(ctx, sets, 2, all, r, SPHNB_PAIRS | SPHNB_COUNTS, &res) != SPHNB_OK) die(ctx, "tank");
    size_t n = res->n, pairs_all = (size_t)res->pair_count;
    uint32_t *ref_pairs = malloc(2 * pairs_all * sizeof *ref_pairs);
    memcpy(ref_pairs, res->pairs, 2 * pairs_all * sizeof *ref_pairs);
    printf("### Skipping: fluid in a tank\n\n%zu fluid + %zu boundary particles (%d boundary layers, "
           "%.0f%% boundary), r = %g, %d threads; medians of %d (wall; CPU: seconds of the process, "
           "all threads). Pairs are checked against the unfiltered pair list with the same rules "
           "applied.\n\n", nf, nb, layers, 100.0 * (double)nb / (double)(nf + nb), r, threads, REPS);
    printf("| searched | counts only s | counts only CPU s | pairs s | pairs CPU s | pairs | "
           "counts vs everything | pairs vs everything | exact |\n"
           "|---|---:|---:|---:|---:|---:|---:|---:|---|\n");
    double base_counts = 0, base_pairs = 0;
    int tank_exact = 1;
    for (int c = 0; c < 3; c++) {
        double tc[REPS], tp[REPS], cc[REPS], cp[REPS];
        uint64_t pc = 0, pc_counts = 0;
        int exact = 1;
        for (int rep = 0; rep < REPS; rep++) {
            double c0 = cpu_now();
            if (sphnb_search_sets(ctx, sets, 2, configs[c].table, r, SPHNB_COUNTS, &res) != SPHNB_OK) die(ctx, "tank");
            cc[rep] = cpu_now() - c0;
            tc[rep] = res->seconds;
            pc_counts = res->pair_count;
            c0 = cpu_now();
            if (sphnb_search_sets(ctx, sets, 2, configs[c].table, r, SPHNB_PAIRS, &res) != SPHNB_OK) die(ctx, "tank");
            cp[rep] = cpu_now() - c0;
            tp[rep] = res->seconds;
            pc = res->pair_count;
        }
        if (pc_counts != pc) exact = 0; /* counts alone report the same pair count */
        /* exactness: the reference pairs passing the rules, in order */
        size_t k = 0;
        for (size_t p = 0; p < pairs_all; p++) {
            int si = ref_pairs[2 * p] >= nf, sj = ref_pairs[2 * p + 1] >= nf;
            if (!configs[c].table[si * 2 + sj] && !configs[c].table[sj * 2 + si]) continue;
            if (k >= pc || res->pairs[2 * k] != ref_pairs[2 * p] || res->pairs[2 * k + 1] != ref_pairs[2 * p + 1]) exact = 0;
            k++;
        }
        if (k != pc) exact = 0;
        tank_exact &= exact;
        double mp = median(tp, REPS), mc = median(tc, REPS);
        if (c == 0) {
            base_counts = mc;
            base_pairs = mp;
        }
        printf("| %s | %.4f | %.4f | %.4f | %.4f | %llu | %.2fx | %.2fx | %s |\n", configs[c].name,
               mc, median(cc, REPS), mp, median(cp, REPS), (unsigned long long)pc,
               base_counts / mc, base_pairs / mp, exact ? "yes" : "NO");
    }
    (void)n;
    free(ref_pairs);
    if (steps < 1) { /* the tank only */
        sphnb_destroy(ctx);
        free(fluid);
        free(bound);
        return tank_exact ? 0 : 1;
    }

    /* ---- 2. steps ---- */
    printf("\n### A context kept between steps: Enright's vortex\n\n%zu particles advected for "
           "%d steps (dt = 0.002, domain scaled to the unit cube), r = %g, all pairs each step, %d "
           "threads. Fresh: a new context every step (created and destroyed outside the timing); "
           "kept: one context for all steps (its memory is reused). The two run in an order that "
           "alternates from step to step; per step: median (min) of the %d steps after the "
           "first.\n\n", nf, steps, r, threads, steps - 1);
    double scale = 1.0 / (spacing * side) * 0.5; /* block to [0, 0.5]^3, offset 0.25 */
    for (size_t i = 0; i < 3 * nf; i++) fluid[i] = 0.25 + fluid[i] * scale;
    double rr = r * scale;
    const double pi = 3.14159265358979323846;
    enum { FRESH, KEPT, KINDS };
    static const char *kind_name[KINDS] = {"fresh each step", "kept between steps"};
    sphnb_context *kept[KINDS] = {NULL, NULL};
    if (sphnb_create(&cfg, &kept[KEPT]) != SPHNB_OK) die(NULL, sphnb_create_error());
    int m = steps > 1 ? steps - 1 : 1;
    double *wall[KINDS], *cpu[KINDS], *sort[KINDS], *count[KINDS];
    for (int k = 0; k < KINDS; k++) {
        wall[k] = calloc((size_t)m, sizeof(double));
        cpu[k] = calloc((size_t)m, sizeof(double));
        sort[k] = calloc((size_t)m, sizeof(double));
        count[k] = calloc((size_t)m, sizeof(double));
    }
    long faults[KINDS] = {0, 0};
    int same = 1;
    uint32_t *first = NULL;
    size_t first_cap = 0;
    uint64_t first_count = 0;
    sphnb_positions pos = {fluid, nf, SPHNB_FLOAT64, 0};
    for (int s = 0; s < steps; s++) {
        for (int o = 0; o < KINDS; o++) {
            int k = (s + o) % KINDS;
            sphnb_context *c = kept[k];
            if (k == FRESH && sphnb_create(&cfg, &c) != SPHNB_OK) die(NULL, sphnb_create_error());
            const sphnb_result *res;
            long f0 = page_faults();
            double c0 = cpu_now(), t0 = now();
            /* sorted: the kinds' results are compared bit for bit */
            if (sphnb_search(c, &pos, rr, SPHNB_PAIRS | SPHNB_SORTED, &res) != SPHNB_OK)
                die(c, kind_name[k]);
            double t1 = now(), c1 = cpu_now();
            long f1 = page_faults();
            if (s > 0) { /* step 0 has nothing to reuse */
                wall[k][s - 1] = t1 - t0;
                cpu[k][s - 1] = c1 - c0;
                sort[k][s - 1] = res->phase_seconds[SPHNB_PHASE_SORT];
                count[k][s - 1] = res->phase_seconds[SPHNB_PHASE_COUNT];
                faults[k] += f1 - f0;
            }
            size_t words = 2 * (size_t)res->pair_count;
            if (o == 0) { /* the step's first result: kept for the others */
                if (words > first_cap) {
                    first_cap = words + words / 4;
                    free(first);
                    first = malloc(first_cap * sizeof *first);
                    if (!first) die(NULL, "out of memory");
                }
                memcpy(first, res->pairs, words * sizeof *first);
                first_count = res->pair_count;
            } else if (res->pair_count != first_count ||
                       memcmp(first, res->pairs, words * sizeof *first) != 0) {
                same = 0;
            }
            if (k == FRESH) sphnb_destroy(c);
        }
        for (size_t i = 0; i < nf; i++) {
            double x = fluid[3 * i], y = fluid[3 * i + 1], z = fluid[3 * i + 2];
            fluid[3 * i] += 0.002 * 2.0 * sin(pi * x) * sin(pi * x) * sin(2 * pi * y) * sin(2 * pi * z);
            fluid[3 * i + 1] -= 0.002 * sin(2 * pi * x) * sin(pi * y) * sin(pi * y) * sin(2 * pi * z);
            fluid[3 * i + 2] -= 0.002 * sin(2 * pi * x) * sin(2 * pi * y) * sin(pi * z) * sin(pi * z);
        }
    }
    printf("| context | search s / step | CPU s / step | sort phase s | count phase s | "
           "page faults / step |\n"
           "|---|---:|---:|---:|---:|---:|\n");
    double med_wall[KINDS], med_cpu[KINDS], med_sort[KINDS];
    for (int k = 0; k < KINDS; k++) {
        double min_wall = wall[k][0];
        for (int i = 1; i < m; i++) min_wall = wall[k][i] < min_wall ? wall[k][i] : min_wall;
        med_wall[k] = median(wall[k], m);
        med_cpu[k] = median(cpu[k], m);
        med_sort[k] = median(sort[k], m);
        printf("| %s | %.4f (%.4f) | %.4f | %.4f | %.4f | %.0f |\n", kind_name[k], med_wall[k],
               min_wall, med_cpu[k], med_sort[k], median(count[k], m), (double)faults[k] / m);
    }
    printf("\nResults identical every step: %s. A kept context against a fresh one: %.2fx "
           "(CPU %.2fx, sort phase %.2fx).\n",
           same ? "yes" : "NO", med_wall[FRESH] / med_wall[KEPT], med_cpu[FRESH] / med_cpu[KEPT],
           med_sort[FRESH] / med_sort[KEPT]);
    for (int k = 0; k < KINDS; k++) {
        free(wall[k]);
        free(cpu[k]);
        free(sort[k]);
        free(count[k]);
    }
    free(first);
    sphnb_destroy(kept[KEPT]);
    sphnb_destroy(ctx);
    free(fluid);
    free(bound);
    return same && tank_exact ? 0 : 1;
}
