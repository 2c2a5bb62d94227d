/*
 * sphnb_take_output(): arrays of a result handed to the caller outlive the
 * next search and the context, hold what the brute force says, and are
 * freed exactly once, by the caller, with the context's allocator (the
 * counting allocator sees every block come back once; run under valgrind
 * for the default malloc / free).
 */
#include "test_common.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

static void make_points(point_set *ps, int n, uint64_t seed)
{
    ps_init(ps);
    rng g = {seed};
    for (int i = 0; i < n; i++) ps_add(ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
}

static void check_taken(const uint32_t *counts, const uint32_t *pairs, const uint64_t *offsets,
                        const uint32_t *indices, const ref_result *ref)
{
    /* a result that shows the taken arrays, checked like any other */
    sphnb_result view;
    memset(&view, 0, sizeof view);
    view.n = ref->n;
    view.pair_count = ref->pair_count;
    view.max_count = ref->max_count;
    view.mean_count = ref->mean_count;
    view.counts = counts;
    view.pairs = pairs;
    view.list_offsets = offsets;
    view.list_indices = indices;
    assert_int_equal(check_result(&view, ref, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, "taken"),
                     0);
}

static void test_outlives_the_context(void **state)
{
    (void)state;
    point_set ps;
    make_points(&ps, 4000, 11);
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    ref_result ref;
    assert_int_equal(ref_search(&pos, 0.05, &ref), 0);

    counting_allocator ca;
    counting_allocator_init(&ca, 0);
    sphnb_allocator alloc = counting_allocator_get(&ca);
    sphnb_context *ctx = make_context(2, &ca);
    const sphnb_result *res = NULL;
    assert_int_equal(sphnb_search(ctx, &pos, 0.05, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, &res),
                     SPHNB_OK);
    void *data[4], *block[4];
    for (int k = 0; k < 4; k++) {
        assert_int_equal(sphnb_take_output(ctx, (sphnb_output)k, &data[k], &block[k]), SPHNB_OK);
        assert_non_null(data[k]);
        assert_non_null(block[k]);
    }
    assert_null(res->counts);
    assert_null(res->pairs);
    assert_null(res->list_offsets);
    assert_null(res->list_indices);
    assert_int_equal(res->pair_count, ref.pair_count); /* the rest of the result stays */

    /* a second search on the context leaves the taken arrays alone */
    assert_int_equal(sphnb_search(ctx, &pos, 0.07, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, &res),
                     SPHNB_OK);
    sphnb_destroy(ctx);
    assert_int_equal(ca.live, 4); /* the four taken blocks, nothing else */
    check_taken(data[0], data[1], data[2], data[3], &ref);
    for (int k = 0; k < 4; k++) alloc.deallocate(block[k], alloc.user);
    assert_int_equal(ca.live, 0);
    assert_int_equal(ca.bad_frees, 0);
    ref_free(&ref);
    ps_free(&ps);
}

/* The default allocator: free() the block (valgrind checks it is the one
 * malloc gave, freed once, and that nothing else leaks). */
static void test_default_allocator(void **state)
{
    (void)state;
    point_set ps;
    make_points(&ps, 3000, 12);
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT32);
    ref_result ref;
    assert_int_equal(ref_search(&pos, 0.06, &ref), 0);
    sphnb_context *ctx = make_context(1, NULL);
    void *pairs = NULL, *block = NULL;
    for (int round = 0; round < 3; round++) { /* the cache hands out a taken block never again */
        const sphnb_result *res = NULL;
        assert_int_equal(sphnb_search(ctx, &pos, 0.06, SPHNB_PAIRS, &res), SPHNB_OK);
        if (round == 1) {
            assert_int_equal(sphnb_take_output(ctx, SPHNB_OUTPUT_PAIRS, &pairs, &block), SPHNB_OK);
            assert_null(res->pairs);
        }
    }
    sphnb_destroy(ctx);
    assert_non_null(pairs);
    sphnb_result view;
    memset(&view, 0, sizeof view);
    view.n = ref.n;
    view.pair_count = ref.pair_count;
    view.max_count = ref.max_count;
    view.mean_count = ref.mean_count;
    view.pairs = pairs;
    assert_int_equal(check_result(&view, &ref, SPHNB_PAIRS, "taken pairs"), 0);
    free(block);
    ref_free(&ref);
    ps_free(&ps);
}

static int drop_pairs(const uint32_t *pairs, size_t count, void *user)
{
    (void)pairs;
    (void)count;
    (void)user;
    return 0;
}

static void test_nothing_to_take(void **state)
{
    (void)state;
    point_set ps;
    make_points(&ps, 500, 13);
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    sphnb_context *ctx = make_context(1, NULL);
    void *data = (void *)&ps, *block = (void *)&ps;
    /* no search yet */
    assert_int_equal(sphnb_take_output(ctx, SPHNB_OUTPUT_PAIRS, &data, &block),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_null(data);
    assert_null(block);
    const sphnb_result *res = NULL;
    assert_int_equal(sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS, &res), SPHNB_OK);
    /* not asked for */
    assert_int_equal(sphnb_take_output(ctx, SPHNB_OUTPUT_PAIRS, &data, &block),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_non_null(strstr(sphnb_last_error(ctx), "holds no pairs"));
    assert_int_equal(sphnb_take_output(ctx, SPHNB_OUTPUT_LIST_INDICES, &data, &block),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(sphnb_take_output(ctx, (sphnb_output)9, &data, &block),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(sphnb_take_output(ctx, SPHNB_OUTPUT_COUNTS, NULL, &block),
                     SPHNB_ERR_INVALID_ARGUMENT);
    /* taken once, not twice */
    assert_int_equal(sphnb_take_output(ctx, SPHNB_OUTPUT_COUNTS, &data, &block), SPHNB_OK);
    void *counts_block = block;
    assert_int_equal(sphnb_take_output(ctx, SPHNB_OUTPUT_COUNTS, &data, &block),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_null(data);
    free(counts_block);
    /* pairs given to a sink are not in the result */
    sphnb_set_pair_sink(ctx, drop_pairs, NULL);
    assert_int_equal(sphnb_search(ctx, &pos, 0.1, SPHNB_PAIRS, &res), SPHNB_OK);
    assert_int_equal(sphnb_take_output(ctx, SPHNB_OUTPUT_PAIRS, &data, &block),
                     SPHNB_ERR_INVALID_ARGUMENT);
    sphnb_set_pair_sink(ctx, NULL, NULL);
    /* a failed search holds nothing */
    assert_int_equal(sphnb_search(ctx, &pos, -1.0, SPHNB_PAIRS, &res), SPHNB_ERR_INVALID_RADIUS);
    assert_int_equal(sphnb_take_output(ctx, SPHNB_OUTPUT_PAIRS, &data, &block),
                     SPHNB_ERR_INVALID_ARGUMENT);
    sphnb_destroy(ctx);
    ps_free(&ps);
}

/* Labelled sets, regrouped: the mapped-back arrays are handed over too. */
static void test_labelled(void **state)
{
    (void)state;
    point_set ps;
    make_points(&ps, 2000, 14);
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    ref_result ref;
    assert_int_equal(ref_search(&pos, 0.06, &ref), 0);
    uint8_t *set_of = malloc(ps.n);
    for (size_t i = 0; i < ps.n; i++) set_of[i] = (uint8_t)(i % 3);
    counting_allocator ca;
    counting_allocator_init(&ca, 0);
    sphnb_allocator alloc = counting_allocator_get(&ca);
    sphnb_context *ctx = make_context(2, &ca);
    const sphnb_result *res = NULL;
    assert_int_equal(sphnb_search_labelled(ctx, &pos, set_of, 3, NULL, NULL, 0.06,
                                           SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, &res),
                     SPHNB_OK);
    void *data[4], *block[4];
    for (int k = 0; k < 4; k++)
        assert_int_equal(sphnb_take_output(ctx, (sphnb_output)k, &data[k], &block[k]), SPHNB_OK);
    sphnb_destroy(ctx);
    check_taken(data[0], data[1], data[2], data[3], &ref);
    for (int k = 0; k < 4; k++) alloc.deallocate(block[k], alloc.user);
    assert_int_equal(ca.live, 0);
    assert_int_equal(ca.bad_frees, 0);
    free(set_of);
    ref_free(&ref);
    ps_free(&ps);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_outlives_the_context),
        cmocka_unit_test(test_default_allocator),
        cmocka_unit_test(test_nothing_to_take),
        cmocka_unit_test(test_labelled),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
