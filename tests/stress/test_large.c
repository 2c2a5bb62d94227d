/*
 * 10 million particles, counts only (ctest stress_large, LABELS large): a
 * jittered 216^3 lattice (spacing a, jitter in [0, a/4) per axis) offset by
 * 1e3, r = 1.2 a, searched with the default threads. Only particles one
 * lattice step apart can be within r, so the exact reference count of every
 * particle comes from its 26 lattice neighbours with the brute force's own
 * decision (ref_is_neighbour); every one of the 10M counts is compared.
 * Reports the time and the library's peak memory (counting allocator).
 * Also asks for pairs under a 64 MiB output limit: a clear
 * SPHNB_ERR_OUTPUT_TOO_LARGE, after which counts still work.
 * Measured here (2 loaded cores): 2.3 s search, ~10 s in all, 1.2 GB resident,
 * so it runs in every ctest (no SPHNB_LARGE_TESTS gate needed).
 */
#include "stress_common.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#define SIDE 216 /* 216^3 = 10,077,696 */

static void ten_million_counts(void **state)
{
    (void)state;
    const size_t n = (size_t)SIDE * SIDE * SIDE;
    const double a = 0.01, r = 1.2 * a, offset = 1e3;
    double *xyz = malloc(3 * n * sizeof *xyz);
    assert_non_null(xyz);
    rng g = {2024};
    for (size_t i = 0; i < SIDE; i++)
        for (size_t j = 0; j < SIDE; j++)
            for (size_t k = 0; k < SIDE; k++) {
                size_t p = (i * SIDE + j) * SIDE + k;
                xyz[3 * p] = offset + (i + 0.25 * rng_uniform(&g)) * a;
                xyz[3 * p + 1] = offset + (j + 0.25 * rng_uniform(&g)) * a;
                xyz[3 * p + 2] = offset + (k + 0.25 * rng_uniform(&g)) * a;
            }
    counting_allocator ca;
    counting_allocator_init(&ca, 0);
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.allocator = counting_allocator_get(&ca);
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    sphnb_positions pos = {xyz, n, SPHNB_FLOAT64, 0};
    const sphnb_result *res = NULL;
    double t0 = sphnb_test_now();
    sphnb_status st = sphnb_search(ctx, &pos, r, SPHNB_COUNTS, &res);
    double t1 = sphnb_test_now();
    if (st != SPHNB_OK) fail_msg("%s: %s", sphnb_status_string(st), sphnb_last_error(ctx));
    print_message("10M counts: %.2f s, %d threads, %llu pairs, max %u, peak library memory %.0f MiB "
                  "(input %.0f MiB)\n",
                  t1 - t0, res->threads, (unsigned long long)res->pair_count, res->max_count,
                  (double)ca.peak_bytes / 1048576.0, 3.0 * n * sizeof(double) / 1048576.0);
    uint64_t sum = 0;
    size_t bad = 0;
    for (int i = 0; i < SIDE; i++)
        for (int j = 0; j < SIDE; j++)
            for (int k = 0; k < SIDE; k++) {
                size_t p = ((size_t)i * SIDE + j) * SIDE + k;
                uint32_t c = 0;
                for (int di = -1; di <= 1; di++)
                    for (int dj = -1; dj <= 1; dj++)
                        for (int dk = -1; dk <= 1; dk++) {
                            int u = i + di, v = j + dj, w = k + dk;
                            if ((!di && !dj && !dk) || u < 0 || v < 0 || w < 0 || u >= SIDE ||
                                v >= SIDE || w >= SIDE)
                                continue;
                            size_t q = ((size_t)u * SIDE + v) * SIDE + w;
                            c += (uint32_t)ref_is_neighbour(xyz[3 * p], xyz[3 * p + 1], xyz[3 * p + 2],
                                                            xyz[3 * q], xyz[3 * q + 1], xyz[3 * q + 2], r);
                        }
                sum += c;
                if (res->counts[p] != c && bad++ < 5)
                    print_error("count of %zu is %u, reference %u\n", p, res->counts[p], c);
            }
    assert_int_equal(bad, 0);
    assert_int_equal(res->pair_count, sum / 2);
    assert_true(sum > 6 * (uint64_t)n / 2); /* not a trivial answer */

    /* pairs would be ~ 100 MiB and more: refused under 64 MiB, counts still fine */
    sphnb_destroy(ctx);
    cfg.output_limit_bytes = (uint64_t)64 << 20;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    st = sphnb_search(ctx, &pos, r, SPHNB_PAIRS, &res);
    assert_int_equal(st, SPHNB_ERR_OUTPUT_TOO_LARGE);
    print_message("pairs under 64 MiB: %s\n", sphnb_last_error(ctx));
    assert_int_equal(sphnb_search(ctx, &pos, r, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->pair_count, sum / 2);
    sphnb_destroy(ctx);
    assert_int_equal(ca.live, 0);
    free(xyz);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(ten_million_counts)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
