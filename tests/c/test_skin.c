/*
 * Candidates kept between searches (sphnb_config::skin): a context with a
 * skin that searches particles which moved a little re-tests the kept
 * candidates. Every result must equal a fresh context's bit for bit (and the
 * brute force's), whether the candidates were re-tested or kept anew: on an
 * advected block, with point sets, asymmetric tables and masks, at the
 * displacement bound, with float32 and strided input, a smaller radius, a
 * pair sink, and bad input between steps.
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

static const unsigned everything = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED;

static sphnb_context *skin_context(double skin, int threads)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = threads;
    cfg.skin = skin;
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    return ctx;
}

static double *jittered_block(int side, double spacing, uint64_t seed)
{
    size_t n = (size_t)side * side * side;
    double *p = malloc(3 * n * sizeof *p);
    rng g = {seed};
    for (size_t i = 0; i < n; i++) {
        p[3 * i] = 0.1 + spacing * (double)(i % side) + rng_range(&g, -0.1, 0.1) * spacing;
        p[3 * i + 1] = 0.1 + spacing * (double)((i / side) % side) + rng_range(&g, -0.1, 0.1) * spacing;
        p[3 * i + 2] = 0.1 + spacing * (double)(i / ((size_t)side * side)) + rng_range(&g, -0.1, 0.1) * spacing;
    }
    return p;
}

/* One search on `ctx` against a fresh context without a skin (bit for bit,
 * the sorted order included; as sets when the default order was asked of the skin);
 * returns skin_reused. */
static int same_as_fresh(sphnb_context *ctx, const sphnb_point_set *sets, int set_count,
                         const uint8_t *table, double r, unsigned what, const char *label)
{
    const sphnb_result *res, *f;
    assert_int_equal(sphnb_search_sets(ctx, sets, set_count, table, r, what, &res), SPHNB_OK);
    int reused = res->skin_reused;
    assert_true(res->skin_candidates >= res->pair_count);
    sphnb_context *fresh = make_context(2, NULL);
    assert_int_equal(sphnb_search_sets(fresh, sets, set_count, table, r, what | SPHNB_SORTED, &f),
                     SPHNB_OK);
    assert_int_equal(f->skin_reused, 0);
    char text[160];
    snprintf(text, sizeof text, "%s (reused %d, moved %g)", label, reused, res->skin_displacement);
    if (!(what & SPHNB_SORTED))
        assert_int_equal(compare_any_order(f, res, what | SPHNB_SORTED, text), 0);
    else
        assert_int_equal(compare_results(res, f, what, text), 0);
    assert_true(res->pair_count == f->pair_count && res->max_count == f->max_count);
    sphnb_destroy(fresh);
    return reused;
}

static void advected_block(void **state)
{
    (void)state;
    const int side = 22;
    const double spacing = 0.5 / side, r = 2.0 * spacing;
    size_t n = (size_t)side * side * side;
    double *p = jittered_block(side, spacing, 17);
    sphnb_context *ctx = skin_context(0.2, 2);
    sphnb_point_set set = {{p, n, SPHNB_FLOAT64, 0}, NULL};
    int reused = 0;
    for (int step = 0; step < 12; step++) {
        const sphnb_result *res;
        unsigned what = step % 3 == 2 ? (everything & ~SPHNB_SORTED) : everything;
        assert_int_equal(sphnb_search(ctx, &set.positions, r, what, &res), SPHNB_OK);
        ref_result ref;
        assert_int_equal(ref_search(&set.positions, r, &ref), 0);
        char label[64];
        snprintf(label, sizeof label, "Enright step %d (reused %d)", step, res->skin_reused);
        assert_int_equal(check_result(res, &ref, what, label), 0);
        ref_free(&ref);
        reused += res->skin_reused;
        if (step == 0) assert_int_equal(res->skin_reused, 0);
        /* and the same bits as a fresh context, for counts alone */
        same_as_fresh(ctx, &set, 1, NULL, r, SPHNB_COUNTS, label);
        /* the field's speed is at most ~2: a step moves a particle up to
         * 0.001, and (R - r) / 2 is 0.0045, so candidates last a few steps */
        enright_step(p, n, 0.0005);
    }
    assert_true(reused >= 6);
    /* one particle jumps: candidates kept anew, still exact */
    p[0] += 3.0 * r;
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, r, everything, "a jump"), 0);
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, r, everything, "after the jump"), 1);
    /* another radius reuses while r + 2 D <= R = 1.2 r */
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, 0.7 * r, everything, "smaller r"), 1);
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, 1.05 * r, everything, "larger r"), 1);
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, 1.25 * r, everything, "beyond R"), 0);
    /* reset forgets the candidates */
    sphnb_reset(ctx);
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, r, SPHNB_PAIRS, "after reset"), 0);
    sphnb_destroy(ctx);
    free(p);
}

/* Candidates kept for counts come in the backend's own order: they serve
 * default-order outputs (as sets of pairs and list entries), and a search
 * that wants sorted output keeps sorted ones first. Thread counts 1 and 3
 * give the same any-order result. */
static void order_of_kept_candidates(void **state)
{
    (void)state;
    const int side = 18;
    const double spacing = 0.5 / side, r = 2.0 * spacing;
    size_t n = (size_t)side * side * side;
    double *p = jittered_block(side, spacing, 11);
    sphnb_point_set set = {{p, n, SPHNB_FLOAT64, 0}, NULL};
    const unsigned any = everything & ~SPHNB_SORTED;
    sphnb_context *one = skin_context(0.2, 1), *three = skin_context(0.2, 3);
    assert_int_equal(same_as_fresh(one, &set, 1, NULL, r, SPHNB_COUNTS, "counts first"), 0);
    assert_int_equal(same_as_fresh(three, &set, 1, NULL, r, SPHNB_COUNTS, "counts first"), 0);
    enright_step(p, n, 0.0005);
    assert_int_equal(same_as_fresh(one, &set, 1, NULL, r, any, "any order, backend's rows"), 1);
    assert_int_equal(same_as_fresh(three, &set, 1, NULL, r, any, "any order, 3 threads"), 1);
    const sphnb_result *a, *b;
    assert_int_equal(sphnb_search(one, &set.positions, r, any, &a), SPHNB_OK);
    assert_int_equal(sphnb_search(three, &set.positions, r, any, &b), SPHNB_OK);
    assert_int_equal(a->skin_reused + b->skin_reused, 2);
    assert_int_equal(compare_results(a, b, everything, "any order, 1 against 3 threads"), 0);
    assert_int_equal(same_as_fresh(one, &set, 1, NULL, r, everything, "sorted wanted"), 0);
    assert_int_equal(same_as_fresh(one, &set, 1, NULL, r, any, "sorted rows serve any order"), 1);
    sphnb_destroy(one);
    sphnb_destroy(three);
    free(p);
}

/* Two particles just outside R when the candidates are kept, moved towards
 * each other: by less than (R - r) / 2 each they stay apart and the
 * candidates are re-tested; by a little more they become neighbours, and
 * the context must search again instead. */
static void displacement_bound(void **state)
{
    (void)state;
    const double r = 1.0, skin = 0.25, R = r * (1.0 + skin);
    double p[3 * 4] = {0, 0, 0, R * (1 + 1e-12), 0, 0, 10, 10, 10, 10.5, 10, 10};
    sphnb_point_set set = {{p, 4, SPHNB_FLOAT64, 0}, NULL};
    sphnb_context *ctx = skin_context(skin, 1);
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, r, everything, "kept"), 0);
    double allowed = (R - r) / 2.0 * (1.0 - 1e-6);
    p[0] += allowed;
    p[3] -= allowed;
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, r, everything, "inside the bound"), 1);
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, &set.positions, r, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->counts[0], 0);
    p[0] += 1e-3;
    p[3] -= 1e-3; /* now 1.25 - 0.25 - 0.002 < r: neighbours */
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, r, everything, "past the bound"), 0);
    assert_int_equal(sphnb_search(ctx, &set.positions, r, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->counts[0], 1);
    assert_int_equal(res->counts[2], 1);
    sphnb_destroy(ctx);
}

/* Sets with an asymmetric table and masks with single roles: the kept rows
 * hold both directions, the re-test applies the caller's rules; a changed
 * mask or table keeps new candidates. */
static void sets_tables_and_masks(void **state)
{
    (void)state;
    const int side = 20;
    const double spacing = 0.5 / side, r = 2.1 * spacing;
    size_t n = (size_t)side * side * side, nf = n / 2, nb = n - nf;
    double *p = jittered_block(side, spacing, 5);
    uint8_t *mask = malloc(nb);
    for (size_t i = 0; i < nb; i++) mask[i] = (uint8_t)(i % 7 == 0 ? SPHNB_MASK_QUERY
                                                      : i % 5 == 0 ? SPHNB_MASK_CANDIDATE
                                                      : i % 11 == 0 ? 0 : 3);
    sphnb_point_set sets[2] = {{{p, nf, SPHNB_FLOAT64, 0}, NULL},
                               {{p + 3 * nf, nb, SPHNB_FLOAT64, 0}, mask}};
    const uint8_t fluid_sees_boundary[4] = {1, 1, 0, 0}; /* 0 -> 0, 0 -> 1 only */
    const uint8_t no_bb[4] = {1, 1, 1, 0};
    sphnb_context *ctx = skin_context(0.3, 3);
    assert_int_equal(same_as_fresh(ctx, sets, 2, fluid_sees_boundary, r, everything, "asym"), 0);
    for (int step = 0; step < 3; step++) {
        enright_step(p, n, 0.0004);
        assert_int_equal(same_as_fresh(ctx, sets, 2, fluid_sees_boundary, r,
                                       step == 1 ? (everything & ~SPHNB_SORTED) : everything,
                                       "asym, moved"),
                         1);
    }
    /* counts and pairs without lists: each pair tested once, in its lower row */
    assert_int_equal(same_as_fresh(ctx, sets, 2, fluid_sees_boundary, r, SPHNB_COUNTS | SPHNB_PAIRS,
                                   "asym, upper parts"),
                     1);
    assert_int_equal(same_as_fresh(ctx, sets, 2, fluid_sees_boundary, r, SPHNB_COUNTS, "asym, counts"),
                     1);
    assert_int_equal(same_as_fresh(ctx, sets, 2, no_bb, r, everything, "another table"), 0);
    assert_int_equal(same_as_fresh(ctx, sets, 2, no_bb, r, SPHNB_PAIRS, "same table"), 1);
    mask[3] ^= SPHNB_MASK_CANDIDATE;
    assert_int_equal(same_as_fresh(ctx, sets, 2, no_bb, r, everything, "a mask changed"), 0);
    assert_int_equal(same_as_fresh(ctx, sets, 2, no_bb, r, everything, "unchanged again"), 1);
    /* one set fewer: another particle count */
    assert_int_equal(same_as_fresh(ctx, sets, 1, NULL, r, everything, "one set"), 0);
    sphnb_destroy(ctx);
    free(mask);
    free(p);
}

/* float32 and strided positions, a pair sink, and bad input between steps. */
typedef struct collected {
    uint32_t *pairs;
    size_t count;
} collected;

static int collect(const uint32_t *pairs, size_t count, void *user)
{
    collected *c = user;
    c->pairs = realloc(c->pairs, 2 * (c->count + count) * sizeof *c->pairs);
    memcpy(c->pairs + 2 * c->count, pairs, 2 * count * sizeof *pairs);
    c->count += count;
    return 0;
}

static void float_strided_sink_and_bad_input(void **state)
{
    (void)state;
    const int side = 14;
    const size_t n = (size_t)side * side * side;
    const double spacing = 0.04, r = 2.0 * spacing;
    double *block = jittered_block(side, spacing, 9);
    struct particle {
        float x, y, z, density;
    } *particles = malloc(n * sizeof *particles);
    for (size_t i = 0; i < n; i++) {
        particles[i].x = (float)block[3 * i];
        particles[i].y = (float)block[3 * i + 1];
        particles[i].z = (float)block[3 * i + 2];
        particles[i].density = 1000.0f;
    }
    sphnb_point_set set = {{particles, n, SPHNB_FLOAT32, sizeof *particles}, NULL};
    sphnb_context *ctx = skin_context(0.1, 3);
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, r, everything, "float32, strided"), 0);
    for (size_t i = 0; i < n; i++) particles[i].y += (float)(0.001 * spacing * (double)(i % 3));
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, r, everything, "float32, moved"), 1);

    /* a pair sink gets the array's pairs */
    collected c = {NULL, 0};
    const sphnb_result *res;
    assert_int_equal(sphnb_set_pair_sink(ctx, collect, &c), SPHNB_OK);
    assert_int_equal(sphnb_search(ctx, &set.positions, r, SPHNB_PAIRS | SPHNB_SORTED, &res), SPHNB_OK);
    assert_int_equal(res->skin_reused, 1);
    assert_null(res->pairs);
    assert_int_equal(sphnb_set_pair_sink(ctx, NULL, NULL), SPHNB_OK);
    const sphnb_result *a;
    sphnb_context *fresh = make_context(2, NULL);
    assert_int_equal(sphnb_search(fresh, &set.positions, r, SPHNB_PAIRS | SPHNB_SORTED, &a), SPHNB_OK);
    assert_int_equal(c.count, a->pair_count);
    assert_memory_equal(c.pairs, a->pairs, 2 * c.count * sizeof *c.pairs);
    sphnb_destroy(fresh);
    free(c.pairs);

    /* NaN between steps: the error names it, the next search is exact */
    float saved = particles[77].z;
    particles[77].z = NAN;
    assert_int_equal(sphnb_search(ctx, &set.positions, r, SPHNB_COUNTS, &res),
                     SPHNB_ERR_NONFINITE_POSITION);
    assert_non_null(strstr(sphnb_last_error(ctx), "positions[77].z is NaN"));
    particles[77].z = saved;
    same_as_fresh(ctx, &set, 1, NULL, r, everything, "after a NaN");
    /* an empty set, then the particles again */
    sphnb_positions none = {particles, 0, SPHNB_FLOAT32, sizeof *particles};
    assert_int_equal(sphnb_search(ctx, &none, r, everything, &res), SPHNB_OK);
    assert_int_equal(res->pair_count, 0);
    same_as_fresh(ctx, &set, 1, NULL, r, everything, "after an empty search");
    sphnb_destroy(ctx);
    free(particles);
    free(block);
}

/* Every allocation of a skin context's searches failing in turn (keeping
 * candidates, then re-testing them): SPHNB_ERR_OUT_OF_MEMORY with a message,
 * nothing leaked, and the context still gives the exact answer. */
static void allocation_failures(void **state)
{
    (void)state;
    const int side = 12;
    const size_t n = (size_t)side * side * side;
    const double spacing = 0.05, r = 2.0 * spacing;
    double *start = jittered_block(side, spacing, 3), *p = malloc(3 * n * sizeof *p);
    const uint8_t table[4] = {1, 1, 1, 0};
    for (int mode = 0; mode < 2; mode++)
        for (int sets = 1; sets <= 2; sets++) {
            int succeeded = 0;
            long k;
            for (k = 1; k <= 400 && !succeeded; k++) {
                memcpy(p, start, 3 * n * sizeof *p);
                sphnb_point_set set[2] = {{{p, n / 2, SPHNB_FLOAT64, 0}, NULL},
                                          {{p + 3 * (n / 2), n - n / 2, SPHNB_FLOAT64, 0}, NULL}};
                if (sets == 1) set[0].positions.count = n;
                counting_allocator ca;
                counting_allocator_init(&ca, 0);
                sphnb_config cfg;
                sphnb_config_init(&cfg);
                cfg.backend = SPHNB_BACKEND_CPU;
                cfg.threads = 2;
                cfg.skin = 0.2;
                cfg.allocator = counting_allocator_get(&ca);
                sphnb_context *ctx;
                assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
                ca.fail_at = ca.calls + k;
                ca.fail_after = mode;
                sphnb_status st = SPHNB_OK;
                const sphnb_result *res = NULL;
                for (int step = 0; step < 2 && st == SPHNB_OK; step++) {
                    st = sphnb_search_sets(ctx, set, sets, sets == 2 ? table : NULL, r,
                                           everything, &res);
                    for (size_t i = 0; i < 3 * n; i += 3) p[i] += 0.002 * spacing;
                }
                if (st == SPHNB_OK) {
                    succeeded = ca.failures == 0;
                } else {
                    if (st != SPHNB_ERR_OUT_OF_MEMORY || res != NULL ||
                        sphnb_last_error(ctx)[0] == '\0')
                        fail_msg("fail_at=%ld: %s (%s)", k, sphnb_status_string(st),
                                 sphnb_last_error(ctx));
                    ca.fail_at = 0;
                    sphnb_reset(ctx);
                    if (ca.live != 1) fail_msg("fail_at=%ld: %ld blocks live after reset", k, ca.live);
                }
                ca.fail_at = 0;
                same_as_fresh(ctx, set, sets, sets == 2 ? table : NULL, r, everything,
                              "after an allocation failure");
                sphnb_destroy(ctx);
                if (ca.live != 0 || ca.bad_frees != 0)
                    fail_msg("fail_at=%ld: live %ld, bad frees %ld", k, ca.live, ca.bad_frees);
            }
            assert_true(succeeded);
            print_message("skin, %d set(s), %s: %ld allocations failed in turn\n", sets,
                          mode ? "k-th and later" : "k-th only", k - 2);
        }
    free(p);
    free(start);
}

/* Re-tested pairs go to a pair sink in parts (several rounds of threads),
 * plain and with sets: the blocks, joined, are the array; a sink that stops
 * ends the search with SPHNB_ERR_ABORTED, and the context goes on. */
static void sink_in_parts(void **state)
{
    (void)state;
    const int side = 38; /* ~700k pairs: three parts of at most 2^18, two rounds */
    const size_t n = (size_t)side * side * side;
    const double spacing = 0.5 / side, r = 2.0 * spacing;
    double *p = jittered_block(side, spacing, 21);
    const uint8_t no_bb[4] = {1, 1, 1, 0};
    for (int sets = 1; sets <= 2; sets++) {
        const size_t nf = n - n / 8; /* a boundary of an eighth */
        sphnb_point_set set[2] = {{{p, sets == 1 ? n : nf, SPHNB_FLOAT64, 0}, NULL},
                                  {{p + 3 * nf, n - nf, SPHNB_FLOAT64, 0}, NULL}};
        const uint8_t *table = sets == 2 ? no_bb : NULL;
        sphnb_context *ctx = skin_context(0.1, 2), *fresh = make_context(2, NULL);
        const sphnb_result *res, *a;
        assert_int_equal(sphnb_search_sets(ctx, set, sets, table, r, SPHNB_PAIRS | SPHNB_SORTED, &res), SPHNB_OK);
        collected c = {NULL, 0};
        assert_int_equal(sphnb_set_pair_sink(ctx, collect, &c), SPHNB_OK);
        assert_int_equal(sphnb_search_sets(ctx, set, sets, table, r,
                                           SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_SORTED, &res),
                         SPHNB_OK);
        assert_int_equal(res->skin_reused, 1);
        assert_null(res->pairs);
        if (res->pair_count <= ((uint64_t)1 << 19))
            fail_msg("%d set(s): only %llu pairs", sets, (unsigned long long)res->pair_count);
        assert_int_equal(sphnb_search_sets(fresh, set, sets, table, r,
                                           SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_SORTED, &a),
                         SPHNB_OK);
        expect_sunk_pairs(c.pairs, c.count, a, res, n);
        free(c.pairs);
        int calls = 0;
        assert_int_equal(sphnb_set_pair_sink(ctx, sink_stop_at_second, &calls), SPHNB_OK);
        assert_int_equal(sphnb_search_sets(ctx, set, sets, table, r, SPHNB_PAIRS | SPHNB_SORTED, &res), SPHNB_ERR_ABORTED);
        assert_int_equal(calls, 2);
        assert_int_equal(sphnb_set_pair_sink(ctx, NULL, NULL), SPHNB_OK);
        assert_int_equal(same_as_fresh(ctx, set, sets, table, r, everything, "after the stop"), 1);
        sphnb_destroy(fresh);
        sphnb_destroy(ctx);
    }
    free(p);
}

/* A dense cluster (every pair a neighbour: the CPU backend builds the array
 * rather than streaming such cells) and a box within r (no backend at all):
 * the candidates still come through, and stay exact. */
static void dense_cluster(void **state)
{
    (void)state;
    const size_t n = 4000, dense = 3000; /* 4.5M pairs in one cell */
    double *p = malloc(3 * n * sizeof *p);
    rng g = {13};
    for (size_t i = 0; i < n; i++)
        for (int a = 0; a < 3; a++) p[3 * i + a] = i < dense ? 0.5 : rng_range(&g, 0.0, 1.0);
    sphnb_point_set set = {{p, n, SPHNB_FLOAT64, 0}, NULL};
    sphnb_context *ctx = skin_context(0.1, 2);
    for (int step = 0; step < 3; step++) {
        assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, 0.05, everything, "cluster"), step > 0);
        assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, 0.05, SPHNB_COUNTS | SPHNB_PAIRS,
                                       "cluster, any order"),
                         1);
        for (size_t i = 0; i < dense; i++) p[3 * i] += 1e-5;
    }
    set.positions.count = dense; /* all within r: the bounding box says so */
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, 0.05, everything, "box within r"), 0);
    assert_int_equal(same_as_fresh(ctx, &set, 1, NULL, 0.05, everything, "box within r, again"), 1);
    sphnb_destroy(ctx);
    free(p);
}

static void bad_skin(void **state)
{
    (void)state;
    const double bad[] = {-0.1, 1.5, NAN, INFINITY};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        sphnb_config cfg;
        sphnb_config_init(&cfg);
        cfg.skin = bad[k];
        sphnb_context *ctx = (sphnb_context *)&cfg;
        assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_ERR_INVALID_ARGUMENT);
        assert_null(ctx);
        assert_non_null(strstr(sphnb_create_error(), "skin"));
    }
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    assert_true(cfg.skin == 0.0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(bad_skin),
        cmocka_unit_test(advected_block),
        cmocka_unit_test(displacement_bound),
        cmocka_unit_test(order_of_kept_candidates),
        cmocka_unit_test(sets_tables_and_masks),
        cmocka_unit_test(float_strided_sink_and_bad_input),
        cmocka_unit_test(allocation_failures),
        cmocka_unit_test(dense_cluster),
        cmocka_unit_test(sink_in_parts),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
