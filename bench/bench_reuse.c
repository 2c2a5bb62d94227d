/*
 * bench_reuse: what sphnb_config::reuse_order saves, by the share of
 * particles that changed cell since the previous search.
 *
 *   bench_reuse [N] [REPEATS]      (defaults 216000, 15)
 *
 * A jittered lattice (spacing 0.01, r = 0.02) is searched, then a copy in
 * which a fraction f of the particles took another particle's place (so the
 * bounding box, and with it the grid, stays the same: every one of them is a
 * mover). Each repeat searches the pair (lattice, copy) with a context kept
 * with reuse_order (the copy's search reuses the lattice's order) and with
 * one kept without it, counts only, 2 threads. Prints a markdown table: the
 * fastest sort phase and the fastest whole search of the copy, for each f.
 */
#include <sphnb/sphnb.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void die(const char *what)
{
    fprintf(stderr, "bench_reuse: %s\n", what);
    exit(1);
}

/* splitmix64, for a repeatable choice of movers */
static uint64_t next(uint64_t *s)
{
    uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

static sphnb_context *context(int reuse)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = 2;
    cfg.reuse_order = reuse;
    sphnb_context *ctx;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) die(sphnb_create_error());
    return ctx;
}

int main(int argc, char **argv)
{
    size_t n = argc > 1 ? (size_t)strtoul(argv[1], NULL, 10) : 216000;
    int repeats = argc > 2 ? atoi(argv[2]) : 15;
    if (n < 8 || repeats < 1) die("usage: bench_reuse [N >= 8] [REPEATS >= 1]");
    size_t side = (size_t)ceil(cbrt((double)n));
    double *lattice = malloc(3 * n * sizeof *lattice), *moved = malloc(3 * n * sizeof *moved);
    if (!lattice || !moved) die("out of memory");
    uint64_t seed = 42;
    for (size_t i = 0; i < n; i++) {
        size_t c[3] = {i % side, (i / side) % side, i / (side * side)};
        for (int a = 0; a < 3; a++)
            lattice[3 * i + a] = 0.01 * ((double)c[a] + 0.2 * ((double)(next(&seed) >> 11) * 0x1p-53 - 0.5));
    }
    const double fractions[] = {0.005, 0.01, 0.03, 0.06, 0.10, 0.15, 0.24};
    sphnb_context *with = context(1), *without = context(0);
    sphnb_positions a = {lattice, n, SPHNB_FLOAT64, 0}, b = {moved, n, SPHNB_FLOAT64, 0};
    printf("%zu particles (jittered lattice, spacing 0.01), r = 0.02, counts only, 2 threads; a "
           "fraction of the particles takes other particles' places between two searches; fastest of "
           "%d repeats.\n\n",
           n, repeats);
    printf("| movers | sort phase, reuse_order | sort phase, fresh sort | search, reuse_order | "
           "search, fresh sort | reuse saves |\n|---:|---:|---:|---:|---:|---:|\n");
    for (size_t f = 0; f < sizeof fractions / sizeof fractions[0]; f++) {
        memcpy(moved, lattice, 3 * n * sizeof *moved);
        uint64_t pick = 7;
        for (size_t i = 0; i < n; i++)
            if ((double)(next(&pick) >> 11) * 0x1p-53 < fractions[f]) {
                size_t j = (size_t)(next(&pick) % n);
                for (int k = 0; k < 3; k++) moved[3 * i + k] = lattice[3 * j + k] + (k ? 0.0 : 1e-4);
            }
        double sort[2] = {1e9, 1e9}, total[2] = {1e9, 1e9};
        uint64_t movers = 0;
        int reused = 1;
        for (int r = 0; r < repeats; r++)
            for (int k = 0; k < 2; k++) {
                sphnb_context *ctx = k ? without : with;
                const sphnb_result *res;
                if (sphnb_search(ctx, &a, 0.02, SPHNB_COUNTS, &res) != SPHNB_OK ||
                    sphnb_search(ctx, &b, 0.02, SPHNB_COUNTS, &res) != SPHNB_OK)
                    die(sphnb_last_error(ctx));
                if (k == 0) {
                    reused &= res->sort_reused;
                    movers = res->sort_movers;
                }
                double s = res->phase_seconds[SPHNB_PHASE_SORT];
                sort[k] = s < sort[k] ? s : sort[k];
                total[k] = res->seconds < total[k] ? res->seconds : total[k];
            }
        printf("| %llu (%.1f%%)%s | %.5f s | %.5f s | %.4f s | %.4f s | %.2fx |\n",
               (unsigned long long)movers, 100.0 * (double)movers / (double)n,
               reused ? "" : " (not reused)", sort[0], sort[1], total[0], total[1],
               total[1] / total[0]);
    }
    sphnb_destroy(with);
    sphnb_destroy(without);
    free(lattice);
    free(moved);
    return 0;
}
