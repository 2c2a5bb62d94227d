/*
 * Point sets with an activation table and per-particle masks
 * (sphnb_search_sets): every result is compared with a brute force that
 * applies the same rules -- i finds j when d2 <= r*r, i is a query, j a
 * candidate and (set(i), set(j)) is active; a pair is reported when either
 * direction is active.
 */
#include "test_common.h"

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#define MAX_TEST_SETS 10

typedef struct scene {
    int set_count;
    point_set ps[MAX_TEST_SETS];
    uint8_t *mask[MAX_TEST_SETS]; /* NULL or one byte per particle */
    uint8_t active[MAX_TEST_SETS * MAX_TEST_SETS];
    sphnb_scalar type[MAX_TEST_SETS];
} scene;

static void scene_init(scene *sc, int set_count)
{
    memset(sc, 0, sizeof *sc);
    sc->set_count = set_count;
    for (int s = 0; s < set_count; s++) {
        ps_init(&sc->ps[s]);
        sc->type[s] = SPHNB_FLOAT64;
    }
    memset(sc->active, 1, sizeof sc->active);
}

static void scene_free(scene *sc)
{
    for (int s = 0; s < sc->set_count; s++) {
        ps_free(&sc->ps[s]);
        free(sc->mask[s]);
    }
}

/* The rule-applying brute force, in the numbering of the result (set after
 * set). Checks counts, lists and pairs exactly. */
static void check_sets(const sphnb_result *res, scene *sc, double r, unsigned what,
                       const char *label)
{
    size_t n = 0, offset[MAX_TEST_SETS + 1];
    for (int s = 0; s < sc->set_count; s++) {
        offset[s] = n;
        n += sc->ps[s].n;
    }
    offset[sc->set_count] = n;
    assert_int_equal(res->n, n);
    assert_int_equal(res->set_count, sc->set_count);
    for (int s = 0; s <= sc->set_count; s++) assert_int_equal(res->set_offsets[s], offset[s]);
    double *xyz = malloc(3 * (n ? n : 1) * sizeof *xyz);
    int *set = malloc((n ? n : 1) * sizeof *set);
    unsigned *role = malloc((n ? n : 1) * sizeof *role);
    for (int s = 0; s < sc->set_count; s++)
        for (size_t k = 0; k < sc->ps[s].n; k++) {
            size_t g = offset[s] + k;
            for (int a = 0; a < 3; a++)
                xyz[3 * g + a] = sc->type[s] == SPHNB_FLOAT32 ? (double)sc->ps[s].xyz32[3 * k + a]
                                                              : sc->ps[s].xyz[3 * k + a];
            set[g] = s;
            role[g] = sc->mask[s] ? sc->mask[s][k] & 3u : 3u;
        }
    size_t problems = 0;
    uint64_t pairs = 0, list_at = 0;
    for (size_t i = 0; i < n; i++) {
        uint32_t count = 0;
        for (size_t j = 0; j < n; j++) {
            if (i == j) continue;
            if (!ref_is_neighbour(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2], xyz[3 * j],
                                  xyz[3 * j + 1], xyz[3 * j + 2], r))
                continue;
            int ij = (role[i] & SPHNB_MASK_QUERY) && (role[j] & SPHNB_MASK_CANDIDATE) &&
                     sc->active[set[i] * sc->set_count + set[j]];
            int ji = (role[j] & SPHNB_MASK_QUERY) && (role[i] & SPHNB_MASK_CANDIDATE) &&
                     sc->active[set[j] * sc->set_count + set[i]];
            if (ij) {
                if ((what & SPHNB_LISTS) &&
                    (list_at >= res->list_offsets[n] || res->list_indices[list_at] != j) &&
                    problems++ < 5)
                    fprintf(stderr, "%s: list of %zu lacks %zu\n", label, i, j);
                list_at++;
                count++;
            }
            if (j > i && (ij || ji)) {
                if ((what & SPHNB_PAIRS) &&
                    (pairs >= res->pair_count || res->pairs[2 * pairs] != i ||
                     res->pairs[2 * pairs + 1] != j) &&
                    problems++ < 5)
                    fprintf(stderr, "%s: pair %llu should be (%zu, %zu)\n", label,
                            (unsigned long long)pairs, i, j);
                pairs++;
            }
        }
        if ((what & SPHNB_COUNTS) && res->counts[i] != count && problems++ < 5)
            fprintf(stderr, "%s: count of %zu is %u, expected %u\n", label, i, res->counts[i],
                    count);
        if ((what & SPHNB_LISTS) && res->list_offsets[i + 1] != list_at && problems++ < 5)
            fprintf(stderr, "%s: list %zu ends at %llu, expected %llu\n", label, i,
                    (unsigned long long)res->list_offsets[i + 1], (unsigned long long)list_at);
    }
    if (res->pair_count != pairs && problems++ < 50) /* filled for counts alone too */
        fprintf(stderr, "%s: %llu pairs, expected %llu\n", label,
                (unsigned long long)res->pair_count, (unsigned long long)pairs);
    free(xyz);
    free(set);
    free(role);
    if (problems) fail_msg("%s: %zu mismatches against the rule-applying brute force", label,
                           problems);
}

static const sphnb_result *run_sets(sphnb_context *ctx, scene *sc, double r, unsigned what)
{
    sphnb_point_set sets[MAX_TEST_SETS];
    for (int s = 0; s < sc->set_count; s++) {
        sets[s].positions = ps_positions(&sc->ps[s], sc->type[s]);
        sets[s].mask = sc->mask[s];
    }
    const sphnb_result *res = NULL;
    /* sorted, as the checker walks the pairs */
    sphnb_status st = sphnb_search_sets(ctx, sets, sc->set_count, sc->active, r,
                                        what | SPHNB_SORTED, &res);
    if (st != SPHNB_OK) fail_msg("sphnb_search_sets: %s: %s", sphnb_status_string(st),
                                 sphnb_last_error(ctx));
    return res;
}

static void check_all_flags(sphnb_context *ctx, scene *sc, double r, const char *label)
{
    for (int f = 0; f < 7; f++) {
        const sphnb_result *res = run_sets(ctx, sc, r, all_flag_sets[f]);
        check_sets(res, sc, r, all_flag_sets[f], label);
    }
}

/* A fluid blob inside a tank with `layers` layers of boundary particles. */
static void fluid_in_tank(scene *sc, rng *g, double spacing, int side, int layers)
{
    scene_init(sc, 2);
    for (int z = 0; z < side; z++)
        for (int y = 0; y < side; y++)
            for (int x = 0; x < side; x++)
                ps_add(&sc->ps[0], (x + 0.5) * spacing + rng_range(g, -0.1, 0.1) * spacing,
                       (y + 0.5) * spacing + rng_range(g, -0.1, 0.1) * spacing,
                       (z + 0.5) * spacing + rng_range(g, -0.1, 0.1) * spacing);
    int lo = -layers, hi = side + layers;
    for (int z = lo; z < hi; z++)
        for (int y = lo; y < hi; y++)
            for (int x = lo; x < hi; x++) {
                int inside = x >= 0 && x < side && y >= 0 && y < side && z >= 0;
                if (inside) continue; /* open at the top: no lid */
                if (z >= side) continue;
                ps_add(&sc->ps[1], (x + 0.5) * spacing, (y + 0.5) * spacing, (z + 0.5) * spacing);
            }
}

static void default_table_equals_one_search(void **state)
{
    (void)state;
    rng g = {7};
    scene sc;
    fluid_in_tank(&sc, &g, 0.1, 8, 2);
    sphnb_context *ctx = make_context(2, NULL);
    check_all_flags(ctx, &sc, 0.2, "all active");
    /* the concatenation through sphnb_search gives the same counts */
    point_set all;
    ps_init(&all);
    for (int s = 0; s < 2; s++)
        for (size_t k = 0; k < sc.ps[s].n; k++)
            ps_add(&all, sc.ps[s].xyz[3 * k], sc.ps[s].xyz[3 * k + 1], sc.ps[s].xyz[3 * k + 2]);
    search_all_flags(ctx, &(sphnb_positions){all.xyz, all.n, SPHNB_FLOAT64, 0}, 0.2,
                     "concatenated");
    ps_free(&all);
    sphnb_destroy(ctx);
    scene_free(&sc);
}

static void boundary_boundary_off(void **state)
{
    (void)state;
    rng g = {11};
    scene sc;
    fluid_in_tank(&sc, &g, 0.1, 9, 3); /* three layers: boundary is most particles */
    sc.active[1 * 2 + 1] = 0;          /* boundary -> boundary */
    sphnb_context *ctx = make_context(2, NULL);
    check_all_flags(ctx, &sc, 0.2, "bb off");
    /* every particle a query, some boundary particles not candidates: a
     * fluid query is then not active with every particle */
    sc.mask[1] = malloc(sc.ps[1].n);
    for (size_t k = 0; k < sc.ps[1].n; k++)
        sc.mask[1][k] = (uint8_t)(k % 5 == 0 ? SPHNB_MASK_QUERY : 3);
    check_all_flags(ctx, &sc, 0.2, "bb off, boundary masks");
    free(sc.mask[1]);
    sc.mask[1] = NULL;
    /* and fluid only sees boundary, boundary sees nothing */
    sc.active[1 * 2 + 0] = 0;
    check_all_flags(ctx, &sc, 0.2, "fluid queries only");
    /* nothing active: no pair, every count 0 */
    memset(sc.active, 0, sizeof sc.active);
    const sphnb_result *res = run_sets(ctx, &sc, 0.2, SPHNB_COUNTS | SPHNB_PAIRS);
    assert_int_equal(res->pair_count, 0);
    assert_int_equal(res->max_count, 0);
    sphnb_destroy(ctx);
    scene_free(&sc);
}

static void masks(void **state)
{
    (void)state;
    rng g = {5};
    scene sc;
    scene_init(&sc, 1);
    for (int k = 0; k < 3000; k++)
        ps_add(&sc.ps[0], rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    sc.mask[0] = malloc(3000);
    for (int k = 0; k < 3000; k++) sc.mask[0][k] = (uint8_t)(rng_next(&g) & 0xFF);
    sphnb_context *ctx = make_context(1, NULL);
    check_all_flags(ctx, &sc, 0.08, "random masks (upper bits ignored)");
    sc.type[0] = SPHNB_FLOAT32;
    check_all_flags(ctx, &sc, 0.08, "random masks, float32");
    sphnb_destroy(ctx);
    scene_free(&sc);
}

static void three_sets_mixed_types(void **state)
{
    (void)state;
    rng g = {3};
    scene sc;
    scene_init(&sc, 3);
    for (int s = 0; s < 3; s++)
        for (int k = 0; k < 1500; k++)
            ps_add(&sc.ps[s], rng_range(&g, 0, 1) + 1e6, rng_range(&g, 0, 1),
                   s == 2 ? 0.0 : rng_range(&g, 0, 0.5));
    sc.type[1] = SPHNB_FLOAT32;
    sc.type[0] = SPHNB_FLOAT64;
    sc.type[2] = SPHNB_FLOAT64;
    const uint8_t table[9] = {1, 0, 1, 1, 1, 0, 0, 1, 0};
    memcpy(sc.active, table, sizeof table);
    sc.mask[2] = malloc(1500);
    for (int k = 0; k < 1500; k++) sc.mask[2][k] = (uint8_t)(k % 4);
    sphnb_context *ctx = make_context(2, NULL);
    check_all_flags(ctx, &sc, 0.05, "three sets, asymmetric table, offset 1e6");
    sphnb_destroy(ctx);
    scene_free(&sc);
}

/* SPHNB_ANY_ORDER gives the pairs in the order the grid finds them; the
 * pieces a query skips (groups of a cell that cannot pair with it) hold no
 * active pair, so a filtered search must give exactly the pairs of the
 * unfiltered one that pass the rules, in the same order. */
static void check_any_order_is_filtered_sequence(sphnb_context *ctx, sphnb_context *plain,
                                                 scene *sc, double r, const char *label)
{
    size_t offset[MAX_TEST_SETS + 1] = {0};
    for (int s = 0; s < sc->set_count; s++) offset[s + 1] = offset[s] + sc->ps[s].n;
    sphnb_point_set sets[MAX_TEST_SETS];
    uint8_t all[MAX_TEST_SETS * MAX_TEST_SETS];
    memset(all, 1, sizeof all);
    for (int s = 0; s < sc->set_count; s++) {
        sets[s].positions = ps_positions(&sc->ps[s], sc->type[s]);
        sets[s].mask = NULL;
    }
    const sphnb_result *every = NULL, *res = NULL;
    assert_int_equal(sphnb_search_sets(plain, sets, sc->set_count, all, r,
                                       SPHNB_PAIRS, &every),
                     SPHNB_OK);
    for (int s = 0; s < sc->set_count; s++) sets[s].mask = sc->mask[s];
    assert_int_equal(sphnb_search_sets(ctx, sets, sc->set_count, sc->active, r,
                                       SPHNB_PAIRS, &res),
                     SPHNB_OK);
    uint64_t k = 0;
    size_t problems = 0;
    for (uint64_t p = 0; p < every->pair_count; p++) {
        uint32_t ij[2] = {every->pairs[2 * p], every->pairs[2 * p + 1]};
        int set[2];
        unsigned role[2];
        for (int e = 0; e < 2; e++) {
            set[e] = 0;
            while (ij[e] >= offset[set[e] + 1]) set[e]++;
            const uint8_t *mask = sc->mask[set[e]];
            role[e] = mask ? mask[ij[e] - offset[set[e]]] & 3u : 3u;
        }
        int n = sc->set_count;
        int a_b = (role[0] & SPHNB_MASK_QUERY) && (role[1] & SPHNB_MASK_CANDIDATE) &&
                  sc->active[set[0] * n + set[1]];
        int b_a = (role[1] & SPHNB_MASK_QUERY) && (role[0] & SPHNB_MASK_CANDIDATE) &&
                  sc->active[set[1] * n + set[0]];
        if (!a_b && !b_a) continue;
        if ((k >= res->pair_count || res->pairs[2 * k] != ij[0] ||
             res->pairs[2 * k + 1] != ij[1]) &&
            problems++ < 5)
            fprintf(stderr, "%s: any-order pair %llu should be (%u, %u)\n", label,
                    (unsigned long long)k, ij[0], ij[1]);
        k++;
    }
    if (k != res->pair_count && problems++ < 5)
        fprintf(stderr, "%s: %llu any-order pairs, expected %llu\n", label,
                (unsigned long long)res->pair_count, (unsigned long long)k);
    if (problems) fail_msg("%s: any-order pairs not the unfiltered ones in order", label);
}

/* Cells that mix sets and roles: the per-cell role summaries let rows be
 * trimmed to the cells that can pair with a query, and rows whose pairs are
 * all active are tested without role tests. Here boundary and fluid share
 * cells (one boundary layer inside each fluid cell layer), a third set is
 * sprinkled over everything, and some particles are masked, so every kind
 * of row occurs: all active, trimmed, mixed, skipped whole, and cells whose
 * groups of one set are skipped while the others are tested (a boundary
 * query's boundary neighbours in a mixed cell when boundary-boundary is
 * off). Any order too: the same pairs in the same order as unfiltered. */
static void mixed_cells(void **state)
{
    (void)state;
    rng g = {19};
    scene sc;
    fluid_in_tank(&sc, &g, 0.05, 12, 3); /* spacing r / 2: walls 1.5 cells thick */
    sc.set_count = 3;
    ps_init(&sc.ps[2]);
    sc.type[2] = SPHNB_FLOAT32;
    for (int k = 0; k < 400; k++)
        ps_add(&sc.ps[2], rng_range(&g, -0.15, 0.75), rng_range(&g, -0.15, 0.75),
               rng_range(&g, -0.15, 0.6));
    const double r = 0.1; /* two lattice spacings */
    sphnb_context *ctx = make_context(2, NULL), *plain = make_context(2, NULL);
    static const uint8_t tables[][9] = {
        {1, 1, 1, 1, 0, 1, 1, 1, 1}, /* boundary -> boundary off */
        {1, 0, 0, 0, 0, 0, 0, 0, 0}, /* fluid -> fluid only */
        {1, 0, 0, 0, 0, 0, 0, 0, 1}, /* each set only with itself, boundary not at all */
        {0, 1, 0, 1, 0, 0, 0, 0, 0}, /* fluid <-> boundary only */
        {1, 1, 1, 0, 0, 1, 0, 0, 0}, /* one way: boundary never a query of fluid */
    };
    for (size_t t = 0; t < sizeof tables / sizeof tables[0]; t++) {
        memcpy(sc.active, tables[t], 9);
        char label[64];
        snprintf(label, sizeof label, "mixed cells, table %zu", t);
        check_all_flags(ctx, &sc, r, label);
        check_any_order_is_filtered_sequence(ctx, plain, &sc, r, label);
        /* masks on part of the fluid: mixed roles inside uniform-set cells */
        sc.mask[0] = malloc(sc.ps[0].n);
        for (size_t k = 0; k < sc.ps[0].n; k++) sc.mask[0][k] = (uint8_t)(k % 7 == 0 ? k % 4 : 3);
        snprintf(label, sizeof label, "mixed cells, table %zu, fluid masks", t);
        check_all_flags(ctx, &sc, r, label);
        check_any_order_is_filtered_sequence(ctx, plain, &sc, r, label);
        free(sc.mask[0]);
        sc.mask[0] = NULL;
    }
    sphnb_destroy(plain);
    sphnb_destroy(ctx);
    scene_free(&sc);
}

/* Many sets in every cell (ten sets over a few cells, about three particles
 * of each set a cell): with a checkerboard table a query keeps every other
 * group of a cell, more pieces than a row may hold, so rows fall back to
 * pieces reaching over the groups they skip; also as a 2D sheet (fewer rows,
 * more pieces each), with masks, and in any order. */
static void many_sets_share_cells(void **state)
{
    (void)state;
    rng g = {23};
    scene sc;
    scene_init(&sc, MAX_TEST_SETS);
    for (int s = 0; s < MAX_TEST_SETS; s++)
        for (int k = 0; k < 400; k++)
            ps_add(&sc.ps[s], rng_range(&g, 0, 0.5), rng_range(&g, 0, 0.5), rng_range(&g, 0, 0.5));
    const double r = 0.1;
    sphnb_context *ctx = make_context(2, NULL), *plain = make_context(2, NULL);
    for (int sheet = 0; sheet < 2; sheet++) {
        if (sheet)
            for (int s = 0; s < MAX_TEST_SETS; s++)
                for (size_t k = 0; k < sc.ps[s].n; k++) sc.ps[s].xyz[3 * k + 2] = 0.25;
        for (int i = 0; i < MAX_TEST_SETS; i++)
            for (int j = 0; j < MAX_TEST_SETS; j++) sc.active[i * MAX_TEST_SETS + j] = (i + j) % 2;
        char label[64];
        snprintf(label, sizeof label, "ten sets%s, checkerboard", sheet ? ", sheet" : "");
        check_all_flags(ctx, &sc, r, label);
        check_any_order_is_filtered_sequence(ctx, plain, &sc, r, label);
        /* one way only, some sets with masks */
        for (int i = 0; i < MAX_TEST_SETS; i++)
            for (int j = 0; j < MAX_TEST_SETS; j++)
                sc.active[i * MAX_TEST_SETS + j] = (rng_next(&g) & 3u) == 0;
        for (int s = 0; s < MAX_TEST_SETS; s += 3) {
            sc.mask[s] = malloc(sc.ps[s].n);
            for (size_t k = 0; k < sc.ps[s].n; k++) sc.mask[s][k] = (uint8_t)(rng_next(&g) & 3u);
        }
        snprintf(label, sizeof label, "ten sets%s, random table, masks", sheet ? ", sheet" : "");
        check_all_flags(ctx, &sc, r, label);
        check_any_order_is_filtered_sequence(ctx, plain, &sc, r, label);
        for (int s = 0; s < MAX_TEST_SETS; s += 3) {
            free(sc.mask[s]);
            sc.mask[s] = NULL;
        }
    }
    sphnb_destroy(ctx);
    sphnb_destroy(plain);
    scene_free(&sc);
}

/* A pair belongs to its lower index even when only the other direction is
 * active: here particle 0 finds nobody while 3000 particles around it each
 * find only it, so it owns 3000 pairs with a count of 0 and the largest count
 * is 1. The sorted pairs must still come out (the sort of a particle's pair
 * segment once used scratch sized from the largest count). */
static void pairs_owned_beyond_counts(void **state)
{
    (void)state;
    rng g = {29};
    scene sc;
    scene_init(&sc, 2);
    ps_add(&sc.ps[0], 0.5, 0.5, 0.5);
    for (int k = 0; k < 3000; k++)
        ps_add(&sc.ps[1], rng_range(&g, 0.45, 0.55), rng_range(&g, 0.45, 0.55),
               rng_range(&g, 0.45, 0.55));
    const uint8_t table[4] = {0, 0, 1, 0}; /* only set 1 -> set 0 */
    memcpy(sc.active, table, sizeof table);
    sphnb_context *ctx = make_context(2, NULL);
    check_all_flags(ctx, &sc, 0.2, "pairs owned beyond counts");
    const sphnb_result *res = run_sets(ctx, &sc, 0.2, SPHNB_PAIRS | SPHNB_COUNTS);
    assert_int_equal(res->pair_count, 3000);
    assert_int_equal(res->max_count, 1);
    sphnb_destroy(ctx);
    scene_free(&sc);
}

static void threads_identical(void **state)
{
    (void)state;
    rng g = {13};
    scene sc;
    fluid_in_tank(&sc, &g, 0.01, 36, 3); /* 46656 fluid + ~33k boundary */
    sc.active[3] = 0;
    const sphnb_result *res;
    sphnb_context *one = make_context(1, NULL), *two = make_context(2, NULL);
    unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
    const sphnb_result *a = run_sets(one, &sc, 0.02, what);
    res = run_sets(two, &sc, 0.02, what);
    assert_int_equal(compare_results(a, res, what, "1 vs 2 threads"), 0);
    assert_true(res->threads == 2);
    sphnb_destroy(one);
    sphnb_destroy(two);
    scene_free(&sc);
}

static void errors(void **state)
{
    (void)state;
    sphnb_context *ctx = make_context(1, NULL);
    const sphnb_result *res;
    double ok[] = {0, 0, 0, 1, 0, 0}, bad[] = {0, 0, 0, 0, NAN, 0};
    sphnb_point_set sets[2] = {{{ok, 2, SPHNB_FLOAT64, 0}, NULL}, {{bad, 2, SPHNB_FLOAT64, 0}, NULL}};
    assert_int_equal(sphnb_search_sets(ctx, sets, 2, NULL, 1.0, SPHNB_COUNTS, &res),
                     SPHNB_ERR_NONFINITE_POSITION);
    assert_string_equal(sphnb_last_error(ctx), "sets[1].positions[1].y is NaN");
    assert_null(res);
    assert_int_equal(sphnb_search_sets(ctx, sets, 0, NULL, 1.0, SPHNB_COUNTS, &res),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(sphnb_search_sets(ctx, sets, SPHNB_MAX_SETS + 1, NULL, 1.0, SPHNB_COUNTS, &res),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(sphnb_search_sets(ctx, NULL, 1, NULL, 1.0, SPHNB_COUNTS, &res),
                     SPHNB_ERR_INVALID_ARGUMENT);
    sets[1].positions.stride = 8;
    assert_int_equal(sphnb_search_sets(ctx, sets, 2, NULL, 1.0, SPHNB_COUNTS, &res),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_non_null(strstr(sphnb_last_error(ctx), "sets[1].positions"));
    /* empty sets are fine */
    sphnb_point_set empty[2] = {{{ok, 0, SPHNB_FLOAT64, 0}, NULL}, {{ok, 2, SPHNB_FLOAT64, 0}, NULL}};
    assert_int_equal(sphnb_search_sets(ctx, empty, 2, NULL, 1.0, SPHNB_PAIRS, &res), SPHNB_OK);
    assert_int_equal(res->pair_count, 1);
    assert_int_equal(res->pairs[0], 0);
    assert_int_equal(res->pairs[1], 1);
    sphnb_destroy(ctx);
    if (sphnb_backend_compiled(SPHNB_BACKEND_GLSL)) {
        sphnb_config cfg;
        sphnb_config_init(&cfg);
        cfg.backend = SPHNB_BACKEND_GLSL;
        sphnb_context *glsl;
        if (sphnb_create(&cfg, &glsl) == SPHNB_OK) {
            uint8_t table[4] = {1, 1, 1, 0};
            sets[1].positions = (sphnb_positions){ok, 2, SPHNB_FLOAT64, 0};
            /* the GLSL backend takes activation tables too */
            assert_int_equal(sphnb_search_sets(glsl, sets, 2, table, 1.0, SPHNB_COUNTS, &res),
                             SPHNB_OK);
            assert_int_equal(res->backend, SPHNB_BACKEND_GLSL);
            assert_int_equal(res->pair_count, 5);
            const uint32_t counts[4] = {3, 3, 2, 2};
            assert_memory_equal(res->counts, counts, sizeof counts);
            sphnb_destroy(glsl);
        }
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(default_table_equals_one_search),
        cmocka_unit_test(boundary_boundary_off),
        cmocka_unit_test(masks),
        cmocka_unit_test(three_sets_mixed_types),
        cmocka_unit_test(mixed_cells),
        cmocka_unit_test(many_sets_share_cells),
        cmocka_unit_test(pairs_owned_beyond_counts),
        cmocka_unit_test(threads_identical),
        cmocka_unit_test(errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
