/*
 * The output limit (sphnb_config::output_limit_bytes) refuses exactly the
 * same searches on the CPU and the GLSL backend: pairs and lists are checked
 * together, by one rule of what was asked for (12 bytes a sorted pair, 8 in
 * any order, 4 / 0 with a pair sink; 8 bytes a list entry), whichever backend
 * produces them. Each case is searched at the limit (accepted) and one byte
 * under it (refused with SPHNB_ERR_OUTPUT_TOO_LARGE), on both backends.
 * Skips with a reason when no EGL display can be initialised.
 */
#include "sphnb/sphnb.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#define N 3000
static double xyz[3 * N];
static const double radius = 0.12;

static void make_points(void)
{
    uint64_t state = 99;
    for (size_t k = 0; k < 3 * N; k++) {
        state = state * 6364136223846793005ull + 1442695040888963407ull;
        xyz[k] = (double)(state >> 11) / 9007199254740992.0;
    }
}

static int ignore_pairs(const uint32_t *pairs, size_t count, void *user)
{
    (void)pairs, (void)count, (void)user;
    return 0;
}

/* The status of one search on `backend` under `limit` bytes. */
static sphnb_status search_under(sphnb_backend backend, uint64_t limit, unsigned what, int sink)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = backend;
    cfg.threads = 2;
    cfg.output_limit_bytes = limit;
    sphnb_context *ctx;
    sphnb_status st = sphnb_create(&cfg, &ctx);
    if (st != SPHNB_OK) {
        print_message("skipped: GLSL backend unavailable (%s)\n", sphnb_create_error());
        skip();
    }
    if (sink) sphnb_set_pair_sink(ctx, ignore_pairs, NULL);
    sphnb_positions pos = {xyz, N, SPHNB_FLOAT64, 0};
    const sphnb_result *res;
    st = sphnb_search(ctx, &pos, radius, what, &res);
    if (st != SPHNB_OK && st != SPHNB_ERR_OUTPUT_TOO_LARGE)
        fail_msg("%s: %s (%s)", sphnb_backend_name(backend), sphnb_status_string(st),
                 sphnb_last_error(ctx));
    sphnb_destroy(ctx);
    return st;
}

static void expect_same_limit(uint64_t limit, unsigned what, int sink, const char *label)
{
    const sphnb_backend backends[2] = {SPHNB_BACKEND_CPU, SPHNB_BACKEND_GLSL};
    for (int b = 0; b < 2; b++) {
        if (search_under(backends[b], limit, what, sink) != SPHNB_OK)
            fail_msg("%s, %s: refused at its limit of %llu bytes", label,
                     sphnb_backend_name(backends[b]), (unsigned long long)limit);
        if (search_under(backends[b], limit - 1, what, sink) != SPHNB_ERR_OUTPUT_TOO_LARGE)
            fail_msg("%s, %s: accepted one byte under its limit of %llu bytes", label,
                     sphnb_backend_name(backends[b]), (unsigned long long)limit);
    }
}

static void same_limit_on_both_backends(void **state)
{
    (void)state;
    make_points();
    sphnb_context *ctx;
    assert_int_equal(sphnb_create(NULL, &ctx), SPHNB_OK);
    sphnb_positions pos = {xyz, N, SPHNB_FLOAT64, 0};
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, &pos, radius, SPHNB_COUNTS, &res), SPHNB_OK);
    const uint64_t pairs = res->pair_count, entries = 2 * pairs;
    sphnb_destroy(ctx);
    assert_true(pairs > 10 * N / 2);

    expect_same_limit(12 * pairs, SPHNB_PAIRS | SPHNB_SORTED, 0, "sorted pairs");
    expect_same_limit(8 * pairs, SPHNB_PAIRS, 0, "pairs in any order");
    expect_same_limit(8 * entries, SPHNB_LISTS, 0, "lists");
    expect_same_limit(12 * pairs + 8 * entries, SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED, 0,
                      "sorted pairs and lists");
    expect_same_limit(8 * pairs + 8 * entries, SPHNB_PAIRS | SPHNB_LISTS, 0,
                      "pairs and lists in any order");
    expect_same_limit(4 * pairs + 8 * entries, SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED, 1,
                      "sorted pairs to a sink, and lists");
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(same_limit_on_both_backends)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
