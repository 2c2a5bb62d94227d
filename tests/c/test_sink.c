/*
 * Pair sink (sphnb_set_pair_sink): the blocks a sink receives, put together,
 * are exactly the pair array the same search gives without a sink, in
 * sorted order and with SPHNB_ANY_ORDER, for 1 and 2 threads, with lists and
 * counts alongside, with point sets and masks; the result then has no pair
 * array. A sink that stops the search gets SPHNB_ERR_ABORTED and leaks
 * nothing; searches without pairs never call it.
 */
#include "test_common.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

typedef struct collected {
    uint32_t *pairs;
    uint64_t count, capacity;
    long calls;
    long stop_at_call; /* 0 = never stop */
} collected;

static int collect(const uint32_t *pairs, size_t count, void *user)
{
    collected *c = user;
    c->calls++;
    if (c->stop_at_call && c->calls >= c->stop_at_call) return 1;
    if (c->count + count > c->capacity) {
        c->capacity = 2 * (c->count + count);
        c->pairs = realloc(c->pairs, 2 * c->capacity * sizeof *c->pairs);
        assert_non_null(c->pairs);
    }
    memcpy(c->pairs + 2 * c->count, pairs, 2 * count * sizeof *pairs);
    c->count += count;
    return 0;
}

/* A fluid block over a floor of boundary particles, 70k in all (so every
 * phase runs threaded and a streamed search has many parts). */
static void make_scene(point_set *fluid, point_set *floor_ps)
{
    ps_init(fluid);
    ps_init(floor_ps);
    rng g = {5};
    for (int i = 0; i < 60000; i++)
        ps_add(fluid, rng_range(&g, 0, 1), rng_range(&g, 0, 1), rng_range(&g, 0.05, 0.4));
    for (int i = 0; i < 10000; i++)
        ps_add(floor_ps, rng_range(&g, 0, 1), rng_range(&g, 0, 1), rng_range(&g, 0, 0.05));
}

static void check_sink_equals_array(int threads, unsigned what, const uint8_t *active,
                                    const uint8_t *mask, const char *label)
{
    point_set fluid, floor_ps;
    make_scene(&fluid, &floor_ps);
    sphnb_point_set sets[2] = {{ps_positions(&fluid, SPHNB_FLOAT32), mask},
                               {ps_positions(&floor_ps, SPHNB_FLOAT64), NULL}};
    sphnb_context *plain = make_context(threads, NULL);
    counting_allocator ca;
    counting_allocator_init(&ca, 0);
    sphnb_context *sunk = make_context(threads, &ca);
    collected got = {NULL, 0, 0, 0, 0};
    assert_int_equal(sphnb_set_pair_sink(sunk, collect, &got), SPHNB_OK);
    const sphnb_result *want, *res;
    assert_int_equal(sphnb_search_sets(plain, sets, 2, active, 0.02, what, &want), SPHNB_OK);
    assert_int_equal(sphnb_search_sets(sunk, sets, 2, active, 0.02, what, &res), SPHNB_OK);
    assert_true(want->pair_count > 100000);
    assert_null(res->pairs);
    assert_int_equal(res->pair_count, want->pair_count);
    assert_int_equal(got.count, want->pair_count);
    assert_true(got.calls > 1); /* in blocks, not one array at the end */
    if (memcmp(got.pairs, want->pairs, 2 * got.count * sizeof *got.pairs) != 0)
        fail_msg("%s: the sink's pairs differ from the array's", label);
    if (what & SPHNB_COUNTS)
        assert_memory_equal(res->counts, want->counts, res->n * sizeof *res->counts);
    if (what & SPHNB_LISTS) {
        assert_memory_equal(res->list_offsets, want->list_offsets,
                            (res->n + 1) * sizeof *res->list_offsets);
        assert_memory_equal(res->list_indices, want->list_indices,
                            res->list_offsets[res->n] * sizeof *res->list_indices);
    }
    sphnb_destroy(plain);
    sphnb_destroy(sunk);
    assert_int_equal(ca.live, 0);
    free(got.pairs);
    ps_free(&fluid);
    ps_free(&floor_ps);
}

static void test_sink_sorted(void **state)
{
    (void)state;
    for (int threads = 1; threads <= 2; threads++) {
        check_sink_equals_array(threads, SPHNB_PAIRS, NULL, NULL, "sorted");
        check_sink_equals_array(threads, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, NULL, NULL,
                                "sorted, with counts and lists");
    }
}

static void test_sink_any_order(void **state)
{
    (void)state;
    for (int threads = 1; threads <= 2; threads++) {
        check_sink_equals_array(threads, SPHNB_PAIRS, NULL, NULL, "any order");
        check_sink_equals_array(threads,
                                SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, NULL,
                                NULL, "any order, with counts and lists");
    }
}

static void test_sink_with_sets_and_masks(void **state)
{
    (void)state;
    const uint8_t no_floor_floor[4] = {1, 1, 1, 0};
    uint8_t *mask = malloc(60000);
    for (int i = 0; i < 60000; i++) mask[i] = i % 5 == 0 ? SPHNB_MASK_QUERY : 3;
    for (int threads = 1; threads <= 2; threads++)
        for (int any = 0; any < 2; any++) {
            unsigned order = any ? 0u : SPHNB_SORTED;
            check_sink_equals_array(threads, SPHNB_PAIRS | order, no_floor_floor, NULL,
                                    "floor-floor off");
            check_sink_equals_array(threads, SPHNB_COUNTS | SPHNB_PAIRS | order, no_floor_floor,
                                    mask, "floor-floor off, masks");
        }
    free(mask);
}

/* The sink stops the search: SPHNB_ERR_ABORTED, a message, nothing leaked,
 * and the context searches normally afterwards. */
static void test_sink_stops(void **state)
{
    (void)state;
    point_set fluid, floor_ps;
    make_scene(&fluid, &floor_ps);
    sphnb_positions pos = ps_positions(&fluid, SPHNB_FLOAT64);
    const unsigned orders[2] = {SPHNB_SORTED, 0u};
    for (int o = 0; o < 2; o++) {
        counting_allocator ca;
        counting_allocator_init(&ca, 0);
        sphnb_context *ctx = make_context(2, &ca);
        collected got = {NULL, 0, 0, 0, 2};
        sphnb_set_pair_sink(ctx, collect, &got);
        const sphnb_result *res = (const sphnb_result *)&got; /* must become NULL */
        assert_int_equal(sphnb_search(ctx, &pos, 0.02, SPHNB_PAIRS | orders[o], &res),
                         SPHNB_ERR_ABORTED);
        assert_null(res);
        assert_non_null(strstr(sphnb_last_error(ctx), "pair sink"));
        assert_int_equal(got.calls, 2);
        /* back to arrays */
        sphnb_set_pair_sink(ctx, NULL, NULL);
        assert_int_equal(sphnb_search(ctx, &pos, 0.02, SPHNB_PAIRS | orders[o], &res), SPHNB_OK);
        assert_non_null(res->pairs);
        assert_int_equal(got.calls, 2);
        sphnb_destroy(ctx);
        assert_int_equal(ca.live, 0);
        free(got.pairs);
    }
    ps_free(&fluid);
    ps_free(&floor_ps);
}

/* No pairs asked for: the sink is never called. Empty input, no pairs at
 * all, and every pair within r (no grid): the sink gets exactly the pairs. */
static void test_sink_edge_cases(void **state)
{
    (void)state;
    sphnb_context *ctx = make_context(2, NULL);
    collected got = {NULL, 0, 0, 0, 0};
    sphnb_set_pair_sink(ctx, collect, &got);
    const sphnb_result *res;
    double xyz[3 * 4] = {0, 0, 0, 0.1, 0, 0, 0, 0.1, 0, 5, 5, 5};
    sphnb_positions pos = {xyz, 4, SPHNB_FLOAT64, 0};
    assert_int_equal(sphnb_search(ctx, &pos, 0.5, SPHNB_COUNTS | SPHNB_LISTS, &res), SPHNB_OK);
    assert_int_equal(got.calls, 0);
    assert_int_equal(res->pair_count, 3);

    assert_int_equal(sphnb_search(ctx, &pos, 0.5, SPHNB_PAIRS, &res), SPHNB_OK);
    assert_null(res->pairs);
    assert_int_equal(got.count, 3);
    const uint32_t want[6] = {0, 1, 0, 2, 1, 2};
    assert_memory_equal(got.pairs, want, sizeof want);

    got.count = 0;
    assert_int_equal(sphnb_search(ctx, &pos, 100.0, SPHNB_PAIRS, &res), SPHNB_OK);
    assert_int_equal(res->pair_count, 6); /* every pair within r */
    assert_int_equal(got.count, 6);

    got.count = 0;
    assert_int_equal(sphnb_search(ctx, &pos, 0.01, SPHNB_PAIRS, &res), SPHNB_OK);
    assert_int_equal(res->pair_count, 0);
    assert_int_equal(got.count, 0);

    pos.count = 0;
    assert_int_equal(sphnb_search(ctx, &pos, 0.5, SPHNB_PAIRS, &res), SPHNB_OK);
    assert_int_equal(res->pair_count, 0);
    assert_null(res->pairs);
    sphnb_destroy(ctx);
    free(got.pairs);
}

/* Dense clusters: every particle at one place, so one cell holds them all.
 * A part's buffer would need m^2 / 2 pairs: the sink still gets exactly the
 * array's pairs (the one pass gives way to two passes, those to the array
 * handed over in blocks, and sorted parts are cut by their pair count). */
static void test_sink_dense_cluster(void **state)
{
    (void)state;
    const size_t sizes[2] = {2000, 3000}; /* 2.0M pairs and 4.5M pairs, all within r */
    for (size_t z = 0; z < 2; z++) {
        point_set ps;
        ps_init(&ps);
        rng g = {99};
        for (size_t i = 0; i < sizes[z]; i++)
            ps_add(&ps, 0.5 + 1e-9 * rng_uniform(&g), 0.5, 0.5);
        ps_add(&ps, 5.0, 5.0, 5.0); /* far away: the box is not within r */
        sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
        const unsigned orders[2] = {SPHNB_SORTED, 0u};
        for (int o = 0; o < 2; o++) {
            sphnb_context *plain = make_context(2, NULL), *sunk = make_context(2, NULL);
            collected got = {NULL, 0, 0, 0, 0};
            sphnb_set_pair_sink(sunk, collect, &got);
            const sphnb_result *want, *res;
            assert_int_equal(sphnb_search(plain, &pos, 0.01, SPHNB_COUNTS | SPHNB_PAIRS | orders[o],
                                          &want),
                             SPHNB_OK);
            assert_int_equal(sphnb_search(sunk, &pos, 0.01, SPHNB_COUNTS | SPHNB_PAIRS | orders[o],
                                          &res),
                             SPHNB_OK);
            assert_int_equal(want->pair_count, (uint64_t)sizes[z] * (sizes[z] - 1) / 2);
            assert_int_equal(got.count, want->pair_count);
            assert_null(res->pairs);
            if (memcmp(got.pairs, want->pairs, 2 * got.count * sizeof *got.pairs) != 0)
                fail_msg("dense cluster of %zu, order %u: the sink's pairs differ", sizes[z],
                         orders[o]);
            assert_memory_equal(res->counts, want->counts, res->n * sizeof *res->counts);
            sphnb_destroy(plain);
            sphnb_destroy(sunk);
            free(got.pairs);
        }
        ps_free(&ps);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sink_sorted),
        cmocka_unit_test(test_sink_any_order),
        cmocka_unit_test(test_sink_with_sets_and_masks),
        cmocka_unit_test(test_sink_stops),
        cmocka_unit_test(test_sink_edge_cases),
        cmocka_unit_test(test_sink_dense_cluster),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
