/*
 * bench_modes: one search in one output mode on a generated jittered block,
 * for instruction counts under callgrind (repeatable on a shared, noisy
 * machine, where wall-clock times of one refactoring step drown in noise).
 *
 *   bench_modes MODE [N]
 *
 * MODE: counts | pairs | pairs-any | lists | lists-any | sink | sink-any |
 *       sets | skin. N particles (default 125000) on a jittered cubic lattice
 *       of spacing 1, r = 2 (about 33 neighbours each). `sets` splits them
 *       into fluid and a boundary (the lowest 4 layers) with boundary-boundary
 *       off; `skin` (cfg.skin 0.1) searches, moves every particle by 1e-3
 *       and searches again, so the second search re-tests the kept rows.
 * One thread: callgrind runs threads one after the other anyway, and the
 * counts are then those of the work alone. Only public API, so the same
 * file builds against any version of the library (before/after comparisons):
 *
 *   valgrind --tool=callgrind --toggle-collect='sphnb_search*' \
 *            --callgrind-out-file=/dev/null bench_modes pairs
 *
 * Prints N, the pairs found and a checksum of the output, so two builds can
 * also be compared for identical results.
 */
#include "sphnb/sphnb.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static uint64_t sink_sum;
static uint64_t sink_pairs;

static int hash_pairs(const uint32_t *pairs, size_t count, void *user)
{
    (void)user;
    for (size_t k = 0; k < 2 * count; k++) sink_sum = sink_sum * 31u + pairs[k];
    sink_pairs += count;
    return 0;
}

static uint64_t hash_u32(const uint32_t *v, size_t m, uint64_t h)
{
    for (size_t k = 0; k < m; k++) h = h * 31u + v[k];
    return h;
}

/* A deterministic jitter in [-0.25, 0.25) per coordinate. */
static double jitter(uint64_t *state)
{
    *state = *state * 6364136223846793005ull + 1442695040888963407ull;
    return ((double)(*state >> 11) / 9007199254740992.0 - 0.5) * 0.5;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: bench_modes MODE [N]\n");
        return 2;
    }
    const char *mode = argv[1];
    size_t n = argc > 2 ? (size_t)strtoull(argv[2], NULL, 10) : 125000;
    size_t side = (size_t)ceil(cbrt((double)n));
    double *xyz = malloc(3 * n * sizeof *xyz);
    if (!xyz) return 1;
    uint64_t state = 12345;
    for (size_t i = 0; i < n; i++) {
        xyz[3 * i] = (double)(i % side) + jitter(&state);
        xyz[3 * i + 1] = (double)(i / side % side) + jitter(&state);
        xyz[3 * i + 2] = (double)(i / side / side) + jitter(&state);
    }
    unsigned what = SPHNB_COUNTS;
    int sink = 0, sets = 0, skin = 0;
    if (strcmp(mode, "pairs") == 0) what |= SPHNB_PAIRS | SPHNB_SORTED;
    else if (strcmp(mode, "pairs-any") == 0) what |= SPHNB_PAIRS;
    else if (strcmp(mode, "lists") == 0) what |= SPHNB_LISTS | SPHNB_SORTED;
    else if (strcmp(mode, "lists-any") == 0) what |= SPHNB_LISTS;
    else if (strcmp(mode, "sink") == 0) what |= SPHNB_PAIRS | SPHNB_SORTED, sink = 1;
    else if (strcmp(mode, "sink-any") == 0) what |= SPHNB_PAIRS, sink = 1;
    else if (strcmp(mode, "sets") == 0) what |= SPHNB_PAIRS | SPHNB_SORTED, sets = 1;
    else if (strcmp(mode, "skin") == 0) what |= SPHNB_PAIRS | SPHNB_SORTED, skin = 1;
    else if (strcmp(mode, "counts") != 0) {
        fprintf(stderr, "bench_modes: unknown mode %s\n", mode);
        return 2;
    }
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = 1;
    if (skin) cfg.skin = 0.1;
    sphnb_context *ctx;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) {
        fprintf(stderr, "%s\n", sphnb_create_error());
        return 1;
    }
    if (sink) sphnb_set_pair_sink(ctx, hash_pairs, NULL);
    const double r = 2.0;
    const sphnb_result *res = NULL;
    sphnb_status st;
    if (sets) { /* the boundary: the particles of the lowest 4 layers, first */
        size_t boundary = 4 * side * side < n ? 4 * side * side : n / 2;
        sphnb_point_set ps[2] = {
            {{xyz + 3 * boundary, n - boundary, SPHNB_FLOAT64, 0}, NULL},
            {{xyz, boundary, SPHNB_FLOAT64, 0}, NULL},
        };
        const uint8_t active[4] = {1, 1, 1, 0};
        st = sphnb_search_sets(ctx, ps, 2, active, r, what, &res);
    } else {
        sphnb_positions pos = {xyz, n, SPHNB_FLOAT64, 0};
        st = sphnb_search(ctx, &pos, r, what, &res);
        if (st == SPHNB_OK && skin) {
            for (size_t k = 0; k < 3 * n; k++) xyz[k] += 1e-3;
            st = sphnb_search(ctx, &pos, r, what, &res);
        }
    }
    if (st != SPHNB_OK) {
        fprintf(stderr, "%s: %s\n", sphnb_status_string(st), sphnb_last_error(ctx));
        return 1;
    }
    uint64_t h = hash_u32(res->counts, res->n, 0);
    if (res->pairs) h = hash_u32(res->pairs, 2 * (size_t)res->pair_count, h);
    if (res->list_offsets) h = hash_u32(res->list_indices, (size_t)res->list_offsets[res->n], h);
    printf("{\"mode\":\"%s\",\"n\":%zu,\"pairs\":%llu,\"hash\":\"%016llx\",\"sink\":\"%016llx\"}\n",
           mode, res->n, (unsigned long long)res->pair_count, (unsigned long long)h,
           (unsigned long long)sink_sum);
    sphnb_destroy(ctx);
    free(xyz);
    return 0;
}
