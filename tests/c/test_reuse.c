/*
 * Reuse between steps: a context with sphnb_config::reuse_order that
 * searches particles which moved a little starts its sort from the previous
 * order. The result must equal a fresh context's (and the brute force's) bit
 * for bit, whether the order was reused, partly invalid (many movers) or
 * meaningless (a shuffled set). Without reuse_order (the default) a context
 * never reuses.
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

/* A CPU context with reuse_order set. */
static sphnb_context *reusing_context(int threads)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = threads;
    cfg.reuse_order = 1;
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    return ctx;
}

static void advected_block(void **state)
{
    (void)state;
    const int side = 24;
    const double spacing = 0.5 / side, r = 2.0 * spacing;
    size_t n = (size_t)side * side * side;
    double *p = malloc(3 * n * sizeof *p);
    rng g = {17};
    for (size_t i = 0; i < n; i++) {
        p[3 * i] = 0.1 + spacing * (double)(i % side) + rng_range(&g, -0.05, 0.05) * spacing;
        p[3 * i + 1] = 0.1 + spacing * (double)((i / side) % side) + rng_range(&g, -0.05, 0.05) * spacing;
        p[3 * i + 2] = 0.1 + spacing * (double)(i / (side * side)) + rng_range(&g, -0.05, 0.05) * spacing;
    }
    sphnb_context *reusing = reusing_context(2);
    sphnb_positions pos = {p, n, SPHNB_FLOAT64, 0};
    unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
    int reused = 0;
    for (int step = 0; step < 8; step++) {
        const sphnb_result *res;
        assert_int_equal(sphnb_search(reusing, &pos, r, what, &res), SPHNB_OK);
        if (step > 0) reused += res->sort_reused;
        if (getenv("SPHNB_TEST_VERBOSE"))
            fprintf(stderr, "step %d: reused %d, movers %llu of %zu\n", step, res->sort_reused,
                    (unsigned long long)res->sort_movers, n);

        ref_result ref;
        assert_int_equal(ref_search(&pos, r, &ref), 0);
        char label[64];
        snprintf(label, sizeof label, "Enright step %d (reused %d, movers %llu)", step,
                 res->sort_reused, (unsigned long long)res->sort_movers);
        assert_int_equal(check_result(res, &ref, what, label), 0);
        ref_free(&ref);
        /* and the same bits as a fresh context */
        sphnb_context *fresh = make_context(2, NULL);
        const sphnb_result *f;
        assert_int_equal(sphnb_search(fresh, &pos, r, what, &f), SPHNB_OK);
        assert_int_equal(f->sort_reused, 0);
        assert_int_equal(compare_results(res, f, what, label), 0);
        sphnb_destroy(fresh);
        enright_step(p, n, 0.002);
    }
    /* small steps: the previous order is nearly sorted. (The first steps
     * move more than the tenth of the particles reuse takes: half the
     * lattice planes start within the jitter of a cell boundary.) */
    assert_true(reused >= 4);
    sphnb_destroy(reusing);
    free(p);
}

static void shuffled_and_resized(void **state)
{
    (void)state;
    rng g = {23};
    size_t n = 30000;
    double *p = malloc(3 * n * sizeof *p);
    for (size_t i = 0; i < 3 * n; i++) p[i] = rng_uniform(&g);
    sphnb_context *ctx = reusing_context(2);
    const sphnb_result *res;
    sphnb_positions pos = {p, n, SPHNB_FLOAT64, 0};
    assert_int_equal(sphnb_search(ctx, &pos, 0.03, SPHNB_PAIRS, &res), SPHNB_OK);
    /* a shuffled set: the old order is useless, the result still exact */
    for (size_t i = n - 1; i > 0; i--) {
        size_t j = (size_t)(rng_next(&g) % (i + 1));
        for (int a = 0; a < 3; a++) {
            double t = p[3 * i + a];
            p[3 * i + a] = p[3 * j + a];
            p[3 * j + a] = t;
        }
    }
    search_all_flags(ctx, &pos, 0.03, "shuffled after a search");
    /* fewer particles: no reuse, still exact */
    pos.count = n / 2;
    search_all_flags(ctx, &pos, 0.03, "half the particles");
    /* the same set twice: reused, zero movers */
    assert_int_equal(sphnb_search(ctx, &pos, 0.03, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(sphnb_search(ctx, &pos, 0.03, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->sort_reused, 1);
    assert_int_equal(res->sort_movers, 0);
    sphnb_reset(ctx); /* forgets the order */
    assert_int_equal(sphnb_search(ctx, &pos, 0.03, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->sort_reused, 0);
    sphnb_destroy(ctx);
    free(p);
}

/* One search of a kept context, checked against the brute force and a
 * fresh context; returns whether it reused the previous order. */
static int step_exact(sphnb_context *ctx, const sphnb_positions *pos, double r, const char *label)
{
    const unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, pos, r, what, &res), SPHNB_OK);
    int reused = res->sort_reused;
    ref_result ref;
    assert_int_equal(ref_search(pos, r, &ref), 0);
    assert_int_equal(check_result(res, &ref, what, label), 0);
    ref_free(&ref);
    sphnb_context *fresh = make_context(2, NULL);
    const sphnb_result *f;
    assert_int_equal(sphnb_search(fresh, pos, r, what, &f), SPHNB_OK);
    assert_int_equal(compare_results(res, f, what, label), 0);
    sphnb_destroy(fresh);
    return reused;
}

/* Particles leaving the box on either side (the origin then moves by whole
 * cells, down or up: every kept particle's key shifts by the same amount),
 * every particle a mover, a fifth jumping, and sets searched by a kept
 * context. */
static void leaving_the_box_and_all_movers(void **state)
{
    (void)state;
    rng g = {29};
    const size_t n = 20000;
    const double r = 0.05;
    double *p = malloc(3 * n * sizeof *p);
    for (size_t i = 0; i < 3 * n; i++) p[i] = rng_uniform(&g);
    sphnb_positions pos = {p, n, SPHNB_FLOAT64, 0};
    sphnb_context *ctx = reusing_context(2);
    assert_int_equal(step_exact(ctx, &pos, r, "first"), 0);
    for (size_t i = 0; i < n; i += 40) p[3 * i] += 0.31; /* beyond the top of the box */
    assert_int_equal(step_exact(ctx, &pos, r, "2.5% leave the box upwards"), 1);
    for (size_t i = 7; i < n; i += 50) p[3 * i + 1] -= 0.26; /* below it: the origin moves */
    assert_int_equal(step_exact(ctx, &pos, r, "2% leave the box downwards"), 1);
    for (size_t i = 0; i < 3 * n; i += 3) p[i] += 1.5 * r; /* everything changes cell */
    assert_int_equal(step_exact(ctx, &pos, r, "all movers"), 0);
    /* the lowest particles rise: the box bottom, and with it the origin, goes
     * up by whole cells, and the keys of the others go down */
    double lo_y = 1e9;
    for (size_t i = 0; i < n; i++) lo_y = fmin(lo_y, p[3 * i + 1]);
    for (size_t i = 0; i < n; i++)
        if (p[3 * i + 1] < lo_y + 2.5 * r) p[3 * i + 1] += 0.4;
    assert_int_equal(step_exact(ctx, &pos, r, "box bottom rose by cells"), 1);
    for (size_t i = 0; i < n / 5; i++) { /* 20%: still reused (at most a quarter) */
        size_t k = (size_t)(rng_next(&g) % n);
        p[3 * k + 2] = 4.0 * r + rng_uniform(&g);
    }
    step_exact(ctx, &pos, r, "20% jumped");
    /* a kept context searching sets with boundary -> boundary off between steps */
    uint8_t table[4] = {1, 1, 1, 0};
    sphnb_point_set sets[2] = {{{p, n / 2, SPHNB_FLOAT64, 0}, NULL},
                               {{p + 3 * (n / 2), n - n / 2, SPHNB_FLOAT64, 0}, NULL}};
    const sphnb_result *a;
    assert_int_equal(sphnb_search_sets(ctx, sets, 2, table, r, SPHNB_PAIRS, &a), SPHNB_OK);
    uint64_t pairs = a->pair_count;
    for (size_t i = 0; i < n; i += 97) p[3 * i] += 0.3 * r;
    assert_int_equal(sphnb_search_sets(ctx, sets, 2, table, r, SPHNB_COUNTS | SPHNB_PAIRS, &a),
                     SPHNB_OK);
    assert_int_equal(a->sort_reused, 1);
    sphnb_context *fresh = make_context(2, NULL);
    const sphnb_result *f;
    assert_int_equal(sphnb_search_sets(fresh, sets, 2, table, r, SPHNB_COUNTS | SPHNB_PAIRS, &f),
                     SPHNB_OK);
    assert_int_equal(compare_results(a, f, SPHNB_COUNTS | SPHNB_PAIRS, "sets, reused"), 0);
    assert_true(pairs > 0);
    sphnb_destroy(fresh);
    sphnb_destroy(ctx);
    free(p);
}

/* The default context sorts afresh every time: same positions twice, no
 * reuse, and nothing of the order kept between searches. */
static void default_never_reuses(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {23};
    for (int i = 0; i < 20000; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    sphnb_context *ctx = make_context(2, NULL);
    const sphnb_result *res;
    for (int k = 0; k < 2; k++) {
        assert_int_equal(sphnb_search(ctx, &pos, 0.03, SPHNB_COUNTS, &res), SPHNB_OK);
        assert_int_equal(res->sort_reused, 0);
        assert_int_equal(res->sort_movers, 0);
    }
    sphnb_destroy(ctx);
    ps_free(&ps);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(default_never_reuses),
        cmocka_unit_test(advected_block),
        cmocka_unit_test(shuffled_and_resized),
        cmocka_unit_test(leaving_the_box_and_all_movers),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
