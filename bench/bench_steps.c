/*
 * bench_steps: what skipping saves (point sets with an activation table) and
 * what reuse between steps saves, measured side by side in one run.
 *
 *   bench_steps [--fluid SIDE] [--layers L] [--steps S] [--threads T]
 *
 * 1. Tank: a jittered fluid block of SIDE^3 particles (spacing 0.01) in an
 *    open tank with L layers of boundary particles, r = 0.02. Searched as one
 *    set, and as fluid + boundary sets with boundary->boundary off (and with
 *    only fluid->fluid). Each filtered result is checked against the
 *    unfiltered pair list with the same rules applied.
 * 2. Steps: the fluid block advected by Enright's velocity field for S
 *    steps; each step searched by a fresh context and by one context that
 *    keeps its order between steps. Both results are compared.
 * Prints markdown tables (medians of 5 for the tank).
 */
#include <sphnb/sphnb.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static uint64_t rng_state = 42;
static double uniform(void)
{
    rng_state = rng_state * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(rng_state >> 11) * 0x1p-53;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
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
           "%.0f%% boundary), r = %g, %d threads; medians of 5. Pairs are checked against the "
           "unfiltered pair list with the same rules applied.\n\n", nf, nb, layers,
           100.0 * (double)nb / (double)(nf + nb), r, threads);
    printf("| searched | counts only s | pairs s | pairs | vs everything | exact |\n|---|---:|---:|---:|---:|---|\n");
    double base_pairs = 0;
    for (int c = 0; c < 3; c++) {
        double tc[5], tp[5];
        uint64_t pc = 0;
        int exact = 1;
        for (int rep = 0; rep < 5; rep++) {
            if (sphnb_search_sets(ctx, sets, 2, configs[c].table, r, SPHNB_COUNTS, &res) != SPHNB_OK) die(ctx, "tank");
            tc[rep] = res->seconds;
            if (sphnb_search_sets(ctx, sets, 2, configs[c].table, r, SPHNB_PAIRS, &res) != SPHNB_OK) die(ctx, "tank");
            tp[rep] = res->seconds;
            pc = res->pair_count;
        }
        /* exactness: the reference pairs passing the rules, in order */
        size_t k = 0;
        for (size_t p = 0; p < pairs_all; p++) {
            int si = ref_pairs[2 * p] >= nf, sj = ref_pairs[2 * p + 1] >= nf;
            if (!configs[c].table[si * 2 + sj] && !configs[c].table[sj * 2 + si]) continue;
            if (k >= pc || res->pairs[2 * k] != ref_pairs[2 * p] || res->pairs[2 * k + 1] != ref_pairs[2 * p + 1]) exact = 0;
            k++;
        }
        if (k != pc) exact = 0;
        double mp = median(tp, 5), mc = median(tc, 5);
        if (c == 0) base_pairs = mp;
        printf("| %s | %.4f | %.4f | %llu | %.2fx | %s |\n", configs[c].name, mc, mp,
               (unsigned long long)pc, base_pairs / mp, exact ? "yes" : "NO");
    }
    (void)n;
    free(ref_pairs);

    /* ---- 2. steps ---- */
    printf("\n### Reuse between steps: Enright's vortex\n\n%zu particles advected for %d steps "
           "(dt = 0.002, domain scaled to the unit cube), r = %g, all pairs each step, %d threads. "
           "Fresh: a new context every step; reused: one context, which starts its sort from the "
           "previous order.\n\n", nf, steps, r, threads);
    double scale = 1.0 / (spacing * side) * 0.5; /* block to [0, 0.5]^3, offset 0.25 */
    for (size_t i = 0; i < 3 * nf; i++) fluid[i] = 0.25 + fluid[i] * scale;
    double rr = r * scale;
    const double pi = 3.14159265358979323846;
    sphnb_context *keep;
    if (sphnb_create(&cfg, &keep) != SPHNB_OK) die(NULL, sphnb_create_error());
    double fresh_total = 0, fresh_sort = 0, kept_total = 0, kept_sort = 0;
    uint64_t movers = 0;
    int reused = 0, same = 1;
    sphnb_positions pos = {fluid, nf, SPHNB_FLOAT64, 0};
    for (int s = 0; s < steps; s++) {
        sphnb_context *fresh;
        if (sphnb_create(&cfg, &fresh) != SPHNB_OK) die(NULL, sphnb_create_error());
        const sphnb_result *a, *b;
        double t0 = now();
        if (sphnb_search(fresh, &pos, rr, SPHNB_PAIRS, &a) != SPHNB_OK) die(fresh, "fresh");
        double t1 = now();
        if (sphnb_search(keep, &pos, rr, SPHNB_PAIRS, &b) != SPHNB_OK) die(keep, "kept");
        double t2 = now();
        if (s > 0) { /* step 0 has nothing to reuse */
            fresh_total += t1 - t0;
            kept_total += t2 - t1;
            fresh_sort += a->phase_seconds[SPHNB_PHASE_SORT];
            kept_sort += b->phase_seconds[SPHNB_PHASE_SORT];
            reused += b->sort_reused;
            movers += b->sort_movers;
        }
        if (a->pair_count != b->pair_count ||
            memcmp(a->pairs, b->pairs, 2 * (size_t)a->pair_count * sizeof(uint32_t)) != 0)
            same = 0;
        sphnb_destroy(fresh);
        for (size_t i = 0; i < nf; i++) {
            double x = fluid[3 * i], y = fluid[3 * i + 1], z = fluid[3 * i + 2];
            fluid[3 * i] += 0.002 * 2.0 * sin(pi * x) * sin(pi * x) * sin(2 * pi * y) * sin(2 * pi * z);
            fluid[3 * i + 1] -= 0.002 * sin(2 * pi * x) * sin(pi * y) * sin(pi * y) * sin(2 * pi * z);
            fluid[3 * i + 2] -= 0.002 * sin(2 * pi * x) * sin(2 * pi * y) * sin(pi * z) * sin(pi * z);
        }
    }
    int m = steps - 1;
    printf("| context | search s / step (incl. allocation) | sort phase s / step | steps reused | movers / step |\n|---|---:|---:|---:|---:|\n");
    printf("| fresh each step | %.4f | %.4f | 0 | - |\n", fresh_total / m, fresh_sort / m);
    printf("| kept between steps | %.4f | %.4f | %d of %d | %.0f (%.1f%%) |\n", kept_total / m,
           kept_sort / m, reused, m, (double)movers / (m > 0 ? m : 1),
           100.0 * (double)movers / (double)(m > 0 ? m : 1) / (double)nf);
    printf("\nResults of both identical every step: %s. Speed-up of a kept context: %.2fx "
           "(sort phase %.2fx).\n", same ? "yes" : "NO", fresh_total / kept_total, fresh_sort / kept_sort);
    sphnb_destroy(keep);
    sphnb_destroy(ctx);
    free(fluid);
    free(bound);
    return same ? 0 : 1;
}
