/*
 * Metamorphic tests: transformations of the input that the neighbour
 * definition maps to a known change of the output, on the CPU backend and on
 * the GLSL backend (skipped with the reason when there is no EGL display;
 * GLSL sets stay small, llvmpipe is slow).
 *
 *   translation   a dyadic set (lattice points and jitter that are multiples
 *                 of 2^-20, |x| < 16) stays exactly representable and keeps
 *                 every difference exactly when translated by 1e3, 1e6, 1e9
 *                 (and -1e9): the outputs must be identical. General data
 *                 translated by 1e3 .. 1e15 must still equal the brute force
 *                 on the translated coordinates (how many pairs the
 *                 rounding changed is printed).
 *   permutation   shuffled input gives the same pairs up to relabelling.
 *   scaling       coordinates and r times 2^s (s = -256 .. 256) are exact
 *                 and scale every d2 by 2^2s exactly: identical outputs, for
 *                 dyadic and for general data.
 *   determinism   1, 2 and 3 threads, repeated searches on one context and a
 *                 fresh context give bitwise identical outputs (GLSL: repeats
 *                 and the CPU's output).
 */
#include "stress_common.h"

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

static sphnb_backend backend_of(void **state) { return *(const sphnb_backend *)*state; }

/* Lattice of spacing 2^-4 in a cube of `side` cells: half the points exactly
 * on the lattice (ties at r = 2^-4 along axes), half jittered by multiples of
 * 2^-20 up to +-2^-6, a few coincident points. Every coordinate is a multiple
 * of 2^-20 below 16 in magnitude. */
static void dyadic_set(point_set *ps, int side, uint64_t seed)
{
    rng g = {seed};
    ps_init(ps);
    const double a = 0x1p-4;
    for (int i = 0; i < side; i++)
        for (int j = 0; j < side; j++)
            for (int k = 0; k < side; k++) {
                ps_add(ps, i * a, j * a, k * a);
                double jit[3];
                for (int c = 0; c < 3; c++)
                    jit[c] = (double)((int64_t)(rng_next(&g) % 32769u) - 16384) * 0x1p-20;
                ps_add(ps, i * a + jit[0], j * a + jit[1], k * a + jit[2]);
            }
    for (int d = 0; d < 5; d++) ps_add(ps, ps->xyz[3 * d], ps->xyz[3 * d + 1], ps->xyz[3 * d + 2]);
}

static void uniform_set(point_set *ps, size_t n, double side, uint64_t seed)
{
    rng g = {seed};
    ps_init(ps);
    for (size_t i = 0; i < n; i++)
        ps_add(ps, rng_range(&g, 0, side), rng_range(&g, 0, side), rng_range(&g, 0, side));
}

static void copy_set(point_set *dst, const point_set *src)
{
    ps_init(dst);
    for (size_t i = 0; i < src->n; i++)
        ps_add(dst, src->xyz[3 * i], src->xyz[3 * i + 1], src->xyz[3 * i + 2]);
}

static void expect_identical(const sphnb_result *a, const sphnb_result *b, unsigned what,
                             const char *label)
{
    size_t d = compare_results(a, b, what, label);
    if (d) fail_msg("%s: %zu differences", label, d);
}

/* ---- translation ---- */

static void translation_dyadic(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    point_set base;
    dyadic_set(&base, stress_is_glsl(state) ? 11 : 18, 61); /* 2667 / 11669 points */
    const double radii[] = {0x1p-4, 0x1.8p-4, 0x1p-5};
    const double shifts[] = {1e3, 1e6, 1e9, -1e9};
    for (size_t ri = 0; ri < sizeof radii / sizeof radii[0]; ri++) {
        double r = radii[ri];
        sphnb_positions p0 = ps_positions(&base, SPHNB_FLOAT64);
        char label[128];
        snprintf(label, sizeof label, "dyadic set, r = %g", r);
        uint64_t pairs = stress_check(ctx, be, &p0, r, ALL_OUTPUTS, label);
        assert_true(pairs > 0);
        result_copy want;
        result_copy_make(&want, stress_search(ctx, be, &p0, r, ALL_OUTPUTS, label), ALL_OUTPUTS);
        for (size_t si = 0; si < sizeof shifts / sizeof shifts[0]; si++)
            for (int axes = 1; axes <= 7; axes += 3) { /* x only; x, y, z; (axes 4: z only) */
                point_set t;
                copy_set(&t, &base);
                for (size_t i = 0; i < t.n; i++)
                    for (int a = 0; a < 3; a++)
                        if (axes & (1 << a)) {
                            double v = t.xyz[3 * i + a] + shifts[si];
                            /* the design's claim: exact after translation */
                            assert_true(v - shifts[si] == t.xyz[3 * i + a]);
                            t.xyz[3 * i + a] = v;
                        }
                sphnb_positions pt = ps_positions(&t, SPHNB_FLOAT64);
                snprintf(label, sizeof label, "dyadic set + %g (axes mask %d), r = %g", shifts[si],
                         axes, r);
                const sphnb_result *res = stress_search(ctx, be, &pt, r, ALL_OUTPUTS, label);
                expect_identical(&want.r, res, ALL_OUTPUTS, label);
                ps_free(&t);
            }
        result_copy_free(&want);
    }
    ps_free(&base);
    stress_release(ctx);
}

static void translation_general(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    point_set base;
    size_t n = stress_is_glsl(state) ? 3000 : 20000;
    uniform_set(&base, n, 1.0, 62);
    const double r = 0.06;
    const double shifts[] = {0.0, 1e3, 1e6, 1e9, 1e12, 1e15};
    uint64_t base_pairs = 0;
    for (size_t si = 0; si < sizeof shifts / sizeof shifts[0]; si++) {
        point_set t;
        copy_set(&t, &base);
        for (size_t k = 0; k < 3 * t.n; k++) t.xyz[k] += shifts[si];
        sphnb_positions pt = ps_positions(&t, SPHNB_FLOAT64);
        char label[96];
        snprintf(label, sizeof label, "uniform set + %g, r = %g", shifts[si], r);
        uint64_t pairs = stress_check(ctx, be, &pt, r, ALL_OUTPUTS, label);
        if (si == 0) base_pairs = pairs;
        print_message("[%s] %s: %llu pairs (untranslated %llu), offset / r = %.3g\n",
                      sphnb_backend_name(be), label, (unsigned long long)pairs,
                      (unsigned long long)base_pairs, shifts[si] / r);
        ps_free(&t);
    }
    ps_free(&base);
    stress_release(ctx);
}

/* ---- permutation ---- */

static int cmp_u64(const void *x, const void *y)
{
    uint64_t a = *(const uint64_t *)x, b = *(const uint64_t *)y;
    return a < b ? -1 : a > b;
}

static int cmp_u32(const void *x, const void *y)
{
    uint32_t a = *(const uint32_t *)x, b = *(const uint32_t *)y;
    return a < b ? -1 : a > b;
}


static void permutation(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    point_set base;
    dyadic_set(&base, stress_is_glsl(state) ? 10 : 17, 63);
    size_t n = base.n;
    rng g = {64};
    uint32_t *perm = malloc(n * sizeof *perm);
    assert_non_null(perm);
    for (size_t i = 0; i < n; i++) perm[i] = (uint32_t)i;
    for (size_t i = n - 1; i > 0; i--) { /* Fisher-Yates */
        size_t j = (size_t)(rng_next(&g) % (i + 1));
        uint32_t t = perm[i];
        perm[i] = perm[j];
        perm[j] = t;
    }
    point_set shuffled;
    ps_init(&shuffled);
    for (size_t k = 0; k < n; k++) /* shuffled[k] = base[perm[k]] */
        ps_add(&shuffled, base.xyz[3 * perm[k]], base.xyz[3 * perm[k] + 1], base.xyz[3 * perm[k] + 2]);
    const double r = 0x1.8p-4;
    sphnb_positions p0 = ps_positions(&base, SPHNB_FLOAT64);
    sphnb_positions p1 = ps_positions(&shuffled, SPHNB_FLOAT64);
    stress_check(ctx, be, &p0, r, ALL_OUTPUTS, "unshuffled");
    result_copy want;
    result_copy_make(&want, stress_search(ctx, be, &p0, r, ALL_OUTPUTS, "unshuffled"), ALL_OUTPUTS);
    const sphnb_result *got = stress_search(ctx, be, &p1, r, ALL_OUTPUTS, "shuffled");
    assert_int_equal(got->pair_count, want.r.pair_count);
    /* counts: shuffled k is original perm[k] */
    for (size_t k = 0; k < n; k++)
        if (got->counts[k] != want.counts[perm[k]])
            fail_msg("count of shuffled %zu (original %u): %u, expected %u", k, perm[k],
                     got->counts[k], want.counts[perm[k]]);
    /* pairs: relabel to original indices, order, sort, compare */
    uint64_t m = got->pair_count;
    uint64_t *mapped = malloc((m ? m : 1) * sizeof *mapped);
    assert_non_null(mapped);
    for (uint64_t q = 0; q < m; q++) {
        uint32_t a = perm[got->pairs[2 * q]], b = perm[got->pairs[2 * q + 1]];
        mapped[q] = a < b ? ((uint64_t)a << 32) | b : ((uint64_t)b << 32) | a;
    }
    qsort(mapped, (size_t)m, sizeof *mapped, cmp_u64);
    for (uint64_t q = 0; q < m; q++) {
        uint64_t w = ((uint64_t)want.pairs[2 * q] << 32) | want.pairs[2 * q + 1];
        if (mapped[q] != w)
            fail_msg("relabelled pair %llu differs", (unsigned long long)q);
    }
    /* lists: the neighbours of shuffled k, relabelled, are those of perm[k] */
    uint32_t *buf = malloc((want.r.max_count + 1) * sizeof *buf);
    assert_non_null(buf);
    for (size_t k = 0; k < n; k++) {
        uint64_t b = got->list_offsets[k], e = got->list_offsets[k + 1];
        uint32_t o = perm[k];
        assert_int_equal(e - b, want.offsets[o + 1] - want.offsets[o]);
        for (uint64_t q = b; q < e; q++) buf[q - b] = perm[got->list_indices[q]];
        qsort(buf, (size_t)(e - b), sizeof *buf, cmp_u32);
        assert_memory_equal(buf, want.indices + want.offsets[o], (size_t)(e - b) * sizeof *buf);
    }
    free(buf);
    free(mapped);
    free(perm);
    result_copy_free(&want);
    ps_free(&shuffled);
    ps_free(&base);
    stress_release(ctx);
}

/* ---- scaling by powers of two ---- */

static void scaling(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    point_set sets[2];
    dyadic_set(&sets[0], stress_is_glsl(state) ? 9 : 16, 65);
    uniform_set(&sets[1], stress_is_glsl(state) ? 2000 : 12000, 1.0, 66);
    const double radii[2] = {0x1p-4, 0.07};
    const int powers[] = {-256, -20, -1, 1, 20, 256};
    for (int s = 0; s < 2; s++) {
        sphnb_positions p0 = ps_positions(&sets[s], SPHNB_FLOAT64);
        stress_check(ctx, be, &p0, radii[s], ALL_OUTPUTS, s ? "uniform, unscaled" : "dyadic, unscaled");
        result_copy want;
        result_copy_make(&want, stress_search(ctx, be, &p0, radii[s], ALL_OUTPUTS, "unscaled"),
                         ALL_OUTPUTS);
        for (size_t k = 0; k < sizeof powers / sizeof powers[0]; k++) {
            point_set t;
            copy_set(&t, &sets[s]);
            for (size_t i = 0; i < 3 * t.n; i++) t.xyz[i] = ldexp(t.xyz[i], powers[k]);
            double r = ldexp(radii[s], powers[k]);
            sphnb_positions pt = ps_positions(&t, SPHNB_FLOAT64);
            char label[96];
            snprintf(label, sizeof label, "%s set times 2^%d", s ? "uniform" : "dyadic", powers[k]);
            expect_identical(&want.r, stress_search(ctx, be, &pt, r, ALL_OUTPUTS, label),
                             ALL_OUTPUTS, label);
            ps_free(&t);
        }
        result_copy_free(&want);
        ps_free(&sets[s]);
    }
    stress_release(ctx);
}

/* ---- determinism ---- */

/* Fluid block with a dense cluster and lattice ties: >= 65536 points so that
 * validation, grid, gather and emission all run threaded on the CPU. */
static void mixed_set(point_set *ps, size_t n_uniform, uint64_t seed)
{
    rng g = {seed};
    uniform_set(ps, n_uniform, 1.0, seed + 1);
    for (int i = 0; i < 2000; i++)
        ps_add(ps, 0.5 + 0.01 * rng_gauss(&g), 0.5 + 0.01 * rng_gauss(&g), 0.5 + 0.01 * rng_gauss(&g));
    for (int i = 0; i < 10; i++)
        for (int j = 0; j < 10; j++)
            for (int k = 0; k < 10; k++) ps_add(ps, 0.02 * i, 0.02 * j, 0.02 * k);
}

static void determinism(void **state)
{
    sphnb_backend be = backend_of(state);
    point_set ps;
    mixed_set(&ps, stress_is_glsl(state) ? 6000 : 70000, 67);
    const double r = 0.02;
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    sphnb_positions pos32 = ps_positions(&ps, SPHNB_FLOAT32);
    sphnb_context *one = stress_context(SPHNB_BACKEND_CPU, 1, 0);
    stress_check(one, SPHNB_BACKEND_CPU, &pos, r, ALL_OUTPUTS, "1 thread");
    result_copy want, want32;
    result_copy_make(&want, stress_search(one, SPHNB_BACKEND_CPU, &pos, r, ALL_OUTPUTS, "1 thread"),
                     ALL_OUTPUTS);
    result_copy_make(&want32,
                     stress_search(one, SPHNB_BACKEND_CPU, &pos32, r, ALL_OUTPUTS, "1 thread, f32"),
                     ALL_OUTPUTS);
    if (be == SPHNB_BACKEND_CPU) {
        for (int threads = 2; threads <= 3; threads++) {
            sphnb_context *ctx = stress_context(be, threads, 0);
            for (int rep = 0; rep < 3; rep++) {
                char label[64];
                snprintf(label, sizeof label, "%d threads, repeat %d", threads, rep);
                const sphnb_result *res = stress_search(ctx, be, &pos, r, ALL_OUTPUTS, label);
                assert_int_equal(res->threads, threads);
                expect_identical(&want.r, res, ALL_OUTPUTS, label);
                res = stress_search(ctx, be, &pos32, r, ALL_OUTPUTS, label);
                expect_identical(&want32.r, res, ALL_OUTPUTS, label);
                /* a counts-only search in between must not disturb the next */
                stress_search(ctx, be, &pos, 0.5 * r, SPHNB_COUNTS, label);
            }
            stress_release(ctx);
        }
    }
    sphnb_context *ctx = stress_context(be, 0, 0);
    for (int rep = 0; rep < 3; rep++) {
        char label[64];
        snprintf(label, sizeof label, "%s, repeat %d", sphnb_backend_name(be), rep);
        expect_identical(&want.r, stress_search(ctx, be, &pos, r, ALL_OUTPUTS, label), ALL_OUTPUTS,
                         label);
        expect_identical(&want32.r, stress_search(ctx, be, &pos32, r, ALL_OUTPUTS, label),
                         ALL_OUTPUTS, label);
    }
    stress_release(ctx);
    /* repeats on the 1-thread context itself, after its other searches */
    expect_identical(&want.r, stress_search(one, SPHNB_BACKEND_CPU, &pos, r, ALL_OUTPUTS, "again"),
                     ALL_OUTPUTS, "1 thread again");
    result_copy_free(&want);
    result_copy_free(&want32);
    stress_release(one);
    ps_free(&ps);
}

#define BOTH(f)                                                                 \
    {#f "_cpu", f, NULL, NULL, &stress_cpu}, {#f "_glsl", f, NULL, NULL, &stress_glsl}

/* An optional argument selects tests by name (CMocka filter, e.g. "one_cell"). */
int main(int argc, char **argv)
{
    if (argc > 1) cmocka_set_test_filter(argv[1]);
    const struct CMUnitTest tests[] = {
        BOTH(translation_dyadic), BOTH(translation_general), BOTH(permutation),
        BOTH(scaling),            BOTH(determinism),
    };
    return cmocka_run_group_tests(tests, NULL, stress_teardown);
}
