/*
 * Thread counts: threads = 1, 2 and 3 give identical results, each equal to
 * the brute force. N >= 70000, so every phase really runs threaded (the CPU
 * backend uses one thread below 4096 points, and one in some phases below
 * 65536); a mid-size set covers the partly threaded range.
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

static void run_thread_counts(point_set *ps, sphnb_scalar type, double r, const char *name)
{
    sphnb_positions pos = ps_positions(ps, type);
    ref_result ref;
    assert_int_equal(ref_search(&pos, r, &ref), 0);
    const unsigned flag_sets[] = {SPHNB_COUNTS, SPHNB_PAIRS,
                                  SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS};
    const int thread_counts[] = {1, 2, 3};
    size_t problems = 0;
    for (size_t f = 0; f < sizeof flag_sets / sizeof flag_sets[0]; f++) {
        sphnb_context *first = NULL;
        const sphnb_result *first_res = NULL;
        for (size_t t = 0; t < 3; t++) {
            sphnb_context *ctx = make_context(thread_counts[t], NULL);
            const sphnb_result *res;
            sphnb_status st = sphnb_search(ctx, &pos, r, flag_sets[f], &res);
            char label[128];
            snprintf(label, sizeof label, "%s, %s, threads=%d", name,
                     type == SPHNB_FLOAT32 ? "float32" : "float64", thread_counts[t]);
            if (st != SPHNB_OK) {
                print_error("[%s] %s: %s\n", label, sphnb_status_string(st),
                            sphnb_last_error(ctx));
                problems++;
                sphnb_destroy(ctx);
                continue;
            }
            /* The context was asked for this many and the input is large
             * enough that the backend uses them. */
            if (pos.count >= 65536 && res->threads != thread_counts[t]) {
                print_error("[%s] result reports %d threads\n", label, res->threads);
                problems++;
            }
            problems += check_result(res, &ref, flag_sets[f], label);
            if (!first) {
                first = ctx;
                first_res = res;
            } else {
                problems += compare_results(first_res, res, flag_sets[f], label);
                sphnb_destroy(ctx);
            }
        }
        sphnb_destroy(first);
    }
    ref_free(&ref);
    if (problems) fail_msg("%s: %zu problem(s)", name, problems);
}

static void test_threads_uniform(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {21};
    for (int i = 0; i < 72000; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.03, "uniform 72000");
    run_thread_counts(&ps, SPHNB_FLOAT32, 0.03, "uniform 72000");
    ps_free(&ps);
}

static void test_threads_lattice_and_blobs(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {22};
    /* A lattice with ties at r, a dense blob and a far outlier. */
    for (int i = 0; i < 41; i++)
        for (int j = 0; j < 41; j++)
            for (int k = 0; k < 41; k++) ps_add(&ps, 0.1 * i, 0.1 * j, 0.1 * k);
    for (int i = 0; i < 1500; i++)
        ps_add(&ps, 2.0 + 0.03 * rng_gauss(&g), 2.0 + 0.03 * rng_gauss(&g),
               -1.0 + 0.03 * rng_gauss(&g));
    ps_add(&ps, 1e9, 0, 0);
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.1, "lattice + blob 70422");
    run_thread_counts(&ps, SPHNB_FLOAT32, 0.1, "lattice + blob 70422");
    ps_free(&ps);
}

static void test_threads_scattered_cluster(void **state)
{
    (void)state;
    /* Every 36th particle sits in one dense blob: about 2000 neighbours per
     * blob particle, with indices spread over the whole range (long
     * neighbour segments whose indices differ in high bits). */
    point_set ps;
    ps_init(&ps);
    rng g = {25};
    for (int i = 0; i < 72000; i++) {
        if (i % 36 == 0)
            ps_add(&ps, 0.5 + 0.004 * rng_gauss(&g), 0.5 + 0.004 * rng_gauss(&g),
                   0.5 + 0.004 * rng_gauss(&g));
        else
            ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    }
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.025, "scattered cluster 72000");
    ps_free(&ps);
}

static void test_threads_planar(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {23};
    for (int i = 0; i < 80000; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), 0.0);
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.006, "2D 80000");
    ps_free(&ps);
}

static void test_threads_mid_size(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {24};
    for (int i = 0; i < 20000; i++)
        ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.05, "uniform 20000");
    ps_free(&ps);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_threads_uniform),
        cmocka_unit_test(test_threads_lattice_and_blobs),
        cmocka_unit_test(test_threads_scattered_cluster),
        cmocka_unit_test(test_threads_planar),
        cmocka_unit_test(test_threads_mid_size),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
