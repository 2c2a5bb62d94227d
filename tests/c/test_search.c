/*
 * Search results against the brute force, for every flag combination:
 * random, clustered and lattice sets, exact-radius ties, degenerate
 * dimensions, extreme magnitudes, tiny and huge radii, small N, float32 and
 * float64 input, interleaved structs, repeated searches on one context.
 */
#include "test_common.h"

#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

static int group_setup(void **state)
{
    *state = make_context(0, NULL);
    return 0;
}

static int group_teardown(void **state)
{
    sphnb_destroy(*state);
    return 0;
}

/* Both scalar types, every flag combination. */
static void check_both_types(sphnb_context *ctx, point_set *ps, double r, const char *name)
{
    char label[160];
    sphnb_positions p64 = ps_positions(ps, SPHNB_FLOAT64);
    snprintf(label, sizeof label, "%s, float64, r=%.17g", name, r);
    search_all_flags(ctx, &p64, r, label);
    sphnb_positions p32 = ps_positions(ps, SPHNB_FLOAT32);
    snprintf(label, sizeof label, "%s, float32, r=%.17g", name, r);
    search_all_flags(ctx, &p32, r, label);
}

static void check_f64(sphnb_context *ctx, point_set *ps, double r, const char *name)
{
    char label[160];
    sphnb_positions p64 = ps_positions(ps, SPHNB_FLOAT64);
    snprintf(label, sizeof label, "%s, float64, r=%.17g", name, r);
    search_all_flags(ctx, &p64, r, label);
}

/* ---- the cases ---- */

static void test_uniform_random(void **state)
{
    point_set ps;
    ps_init(&ps);
    rng g = {1};
    for (int i = 0; i < 4000; i++)
        ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    check_both_types(*state, &ps, 0.08, "uniform 4000");
    check_both_types(*state, &ps, 0.013, "uniform 4000 sparse");
    /* Not starting at the origin, negative coordinates, non-cubic box. */
    ps_free(&ps);
    for (int i = 0; i < 3000; i++)
        ps_add(&ps, rng_range(&g, -7, -2), rng_range(&g, 3, 3.5), rng_range(&g, -1, 1));
    check_both_types(*state, &ps, 0.09, "uniform box");
    ps_free(&ps);
}

static void test_clustered(void **state)
{
    point_set ps;
    ps_init(&ps);
    rng g = {2};
    /* Blobs of very different density, plus a sparse background. */
    const struct {
        double c[3], sigma;
        int n;
    } blobs[] = {
        {{0.5, 0.5, 0.5}, 0.002, 1500},
        {{0.2, 0.8, 0.3}, 0.02, 1500},
        {{0.9, 0.1, 0.7}, 0.1, 1500},
        {{0.501, 0.5, 0.5}, 0.0005, 300},
    };
    for (size_t b = 0; b < sizeof blobs / sizeof blobs[0]; b++)
        for (int i = 0; i < blobs[b].n; i++)
            ps_add(&ps, blobs[b].c[0] + blobs[b].sigma * rng_gauss(&g),
                   blobs[b].c[1] + blobs[b].sigma * rng_gauss(&g),
                   blobs[b].c[2] + blobs[b].sigma * rng_gauss(&g));
    for (int i = 0; i < 500; i++)
        ps_add(&ps, rng_range(&g, -3, 3), rng_range(&g, -3, 3), rng_range(&g, -3, 3));
    check_both_types(*state, &ps, 0.01, "clustered");
    check_both_types(*state, &ps, 0.0015, "clustered small r");
    ps_free(&ps);
}

static void test_jittered_lattice(void **state)
{
    point_set ps;
    ps_init(&ps);
    rng g = {3};
    for (int i = 0; i < 16; i++)
        for (int j = 0; j < 16; j++)
            for (int k = 0; k < 16; k++)
                ps_add(&ps, i + 0.1 * rng_gauss(&g), j + 0.1 * rng_gauss(&g),
                       k + 0.1 * rng_gauss(&g));
    check_both_types(*state, &ps, 1.0, "jittered lattice");
    check_both_types(*state, &ps, 1.5, "jittered lattice");
    ps_free(&ps);
}

static void test_exact_integer_lattice(void **state)
{
    point_set ps;
    ps_init(&ps);
    for (int i = 0; i < 11; i++)
        for (int j = 0; j < 11; j++)
            for (int k = 0; k < 11; k++) ps_add(&ps, i, j, k);
    /* Integer coordinates are exact in both types: pairs at exactly 1, sqrt 2,
     * sqrt 3 and 2. As doubles, sqrt(2)^2 rounds to 2.0000000000000004 (the
     * face diagonals are in) and sqrt(3)^2 to 2.9999999999999996 (the body
     * diagonals are out): the brute force knows, so must the library. */
    const double radii[] = {1.0, sqrt(2.0), sqrt(3.0), 2.0, nextafter(1.0, 0.0),
                            nextafter(sqrt(3.0), 4.0), 3.0};
    for (size_t r = 0; r < sizeof radii / sizeof radii[0]; r++)
        check_both_types(*state, &ps, radii[r], "integer lattice");

    /* The brute force itself, at an interior point (5,5,5): 6 at r = 1, 18 at
     * sqrt 2 and at sqrt 3 (rounding), 26 just above sqrt 3. */
    ref_result ref;
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    size_t centre = (5 * 11 + 5) * 11 + 5;
    const double r_check[] = {1.0, sqrt(2.0), sqrt(3.0), nextafter(sqrt(3.0), 4.0)};
    const uint32_t expect[] = {6, 18, 18, 26};
    for (int c = 0; c < 4; c++) {
        assert_int_equal(ref_search(&pos, r_check[c], &ref), 0);
        assert_int_equal(ref.counts[centre], expect[c]);
        ref_free(&ref);
    }
    ps_free(&ps);
}

static void test_lattice_spacing_tenth(void **state)
{
    /* float32 lattice, spacing 0.1: coordinates (float)(0.1 * i) are not
     * multiples of anything; the differences in double are near 0.1, some
     * just above, some just below. */
    point_set ps;
    ps_init(&ps);
    for (int i = 0; i < 12; i++)
        for (int j = 0; j < 12; j++)
            for (int k = 0; k < 12; k++) ps_add(&ps, 0.1 * i, 0.1 * j, 0.1 * k);
    const double radii[] = {0.1, (double)0.1f, 0.1 * sqrt(2.0), (double)(0.1f * sqrtf(2.0f)),
                            0.1 * sqrt(3.0), 0.2, (double)0.2f};
    for (size_t r = 0; r < sizeof radii / sizeof radii[0]; r++)
        check_both_types(*state, &ps, radii[r], "lattice 0.1");
    /* Built in float arithmetic, as a float32 simulation would. */
    sphnb_positions p32 = ps_positions(&ps, SPHNB_FLOAT32);
    float *f = ps.xyz32;
    for (int i = 0, m = 0; i < 12; i++)
        for (int j = 0; j < 12; j++)
            for (int k = 0; k < 12; k++, m++) {
                f[3 * m] = (float)i * 0.1f;
                f[3 * m + 1] = (float)j * 0.1f;
                f[3 * m + 2] = (float)k * 0.1f;
            }
    for (size_t r = 0; r < sizeof radii / sizeof radii[0]; r++) {
        char label[96];
        snprintf(label, sizeof label, "float lattice 0.1f, r=%.17g", radii[r]);
        search_all_flags(*state, &p32, radii[r], label);
    }
    ps_free(&ps);
}

static void test_planar_and_linear(void **state)
{
    point_set ps;
    ps_init(&ps);
    rng g = {4};
    /* 2D: z = 0 exactly, random and lattice. */
    for (int i = 0; i < 3000; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), 0.0);
    check_both_types(*state, &ps, 0.03, "2D random z=0");
    ps_free(&ps);
    for (int i = 0; i < 40; i++)
        for (int j = 0; j < 40; j++) ps_add(&ps, 0.025 * i, 0.025 * j, 0.0);
    check_both_types(*state, &ps, 0.025, "2D lattice");
    check_both_types(*state, &ps, 0.025 * sqrt(2.0), "2D lattice");
    check_both_types(*state, &ps, 0.05, "2D lattice");
    ps_free(&ps);
    /* Sheets in the other planes, at a non-zero constant. */
    for (int i = 0; i < 2000; i++) ps_add(&ps, 5.0, rng_uniform(&g), rng_uniform(&g));
    check_both_types(*state, &ps, 0.04, "2D sheet x=5");
    ps_free(&ps);
    for (int i = 0; i < 2000; i++) ps_add(&ps, rng_uniform(&g), -2.5, rng_uniform(&g));
    check_both_types(*state, &ps, 0.04, "2D sheet y=-2.5");
    ps_free(&ps);
    /* 1D: along each axis, random and lattice. */
    for (int a = 0; a < 3; a++) {
        for (int i = 0; i < 2000; i++) {
            double v[3] = {0.0, 0.0, 0.0};
            v[a] = rng_uniform(&g);
            ps_add(&ps, v[0], v[1], v[2]);
        }
        char name[32];
        snprintf(name, sizeof name, "1D random axis %d", a);
        check_both_types(*state, &ps, 0.002, name);
        ps_free(&ps);
    }
    for (int i = 0; i < 2000; i++) ps_add(&ps, 0.0, 1.0, 0.01 * i);
    check_both_types(*state, &ps, 0.01, "1D lattice z");
    check_both_types(*state, &ps, 0.02, "1D lattice z");
    ps_free(&ps);
    /* A diagonal line is 3D to the grid, 1D in fact. */
    for (int i = 0; i < 2000; i++) ps_add(&ps, 0.01 * i, 0.01 * i, 0.01 * i);
    check_both_types(*state, &ps, 0.01 * sqrt(3.0), "diagonal line");
    ps_free(&ps);
}

static void test_all_identical(void **state)
{
    point_set ps;
    ps_init(&ps);
    for (int i = 0; i < 1200; i++) ps_add(&ps, 0.0, 0.0, 0.0);
    uint64_t pairs;
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    pairs = search_all_flags(*state, &pos, 1e-3, "identical at origin");
    assert_int_equal(pairs, 1200ull * 1199ull / 2);
    ps_free(&ps);
    for (int i = 0; i < 1000; i++) ps_add(&ps, 1e6, -3.25, 7.0);
    check_both_types(*state, &ps, 1e-9, "identical off origin");
    check_both_types(*state, &ps, 1e300, "identical, huge r");
    /* The result reports no dimensions: a sanity check only. */
    const sphnb_result *res;
    pos = ps_positions(&ps, SPHNB_FLOAT64);
    assert_int_equal(sphnb_search(*state, &pos, 1.0, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->dimensions, 0);
    ps_free(&ps);
}

static void test_large_offsets(void **state)
{
    rng g = {5};
    const double offsets[] = {1e6, 1e9, -1e9};
    for (size_t o = 0; o < sizeof offsets / sizeof offsets[0]; o++) {
        double off = offsets[o];
        point_set ps;
        ps_init(&ps);
        /* A lattice of spacing 0.01 far from the origin: ties at r that
         * rounding decides one way or the other. */
        for (int i = 0; i < 12; i++)
            for (int j = 0; j < 12; j++)
                for (int k = 0; k < 12; k++)
                    ps_add(&ps, off + 0.01 * i, off + 0.01 * j, off - 0.01 * k);
        char name[64];
        snprintf(name, sizeof name, "lattice at offset %g", off);
        check_f64(*state, &ps, 0.01, name);
        check_f64(*state, &ps, 0.01 * sqrt(2.0), name);
        check_f64(*state, &ps, 0.02, name);
        ps_free(&ps);
        for (int i = 0; i < 3000; i++)
            ps_add(&ps, off + rng_uniform(&g), off + rng_uniform(&g), off + rng_uniform(&g));
        snprintf(name, sizeof name, "uniform at offset %g", off);
        check_f64(*state, &ps, 0.07, name);
        ps_free(&ps);
    }
}

static void test_tiny_radius(void **state)
{
    point_set ps;
    ps_init(&ps);
    rng g = {6};
    /* A 1e6 box with r = 1e-3: 1e9 cells per axis (more than a 63-bit key
     * holds), with close pairs planted so that something is found. */
    for (int i = 0; i < 2000; i++) {
        double x = rng_range(&g, 0, 1e6), y = rng_range(&g, 0, 1e6), z = rng_range(&g, 0, 1e6);
        ps_add(&ps, x, y, z);
        if (i % 3 == 0) ps_add(&ps, x + 6e-4, y - 5e-4, z);
        if (i % 7 == 0) ps_add(&ps, x, y, z + 1e-3);
    }
    uint64_t pairs;
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    pairs = search_all_flags(*state, &pos, 1e-3, "tiny r, 1e6 box");
    assert_true(pairs > 500);
    search_all_flags(*state, &pos, 1e-9, "1e-9 r, 1e6 box");
    ps_free(&ps);
    /* Huge domain and a tiny radius at once. */
    for (int i = 0; i < 1000; i++) {
        double x = rng_range(&g, -1e15, 1e15), y = rng_range(&g, -1e15, 1e15);
        double z = rng_range(&g, -1e15, 1e15);
        ps_add(&ps, x, y, z);
        if (i % 2 == 0) ps_add(&ps, x, y, z);
    }
    pos = ps_positions(&ps, SPHNB_FLOAT64);
    search_all_flags(*state, &pos, 1e-6, "1e15 box, r=1e-6");
    ps_free(&ps);
}

static void test_radius_larger_than_domain(void **state)
{
    point_set ps;
    ps_init(&ps);
    rng g = {7};
    for (int i = 0; i < 1000; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    const double radii[] = {2.0, 10.0, 1e10, 1e200, DBL_MAX};
    for (size_t r = 0; r < sizeof radii / sizeof radii[0]; r++) {
        sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
        uint64_t pairs = search_all_flags(*state, &pos, radii[r], "r > domain");
        assert_int_equal(pairs, 1000ull * 999ull / 2);
        pos = ps_positions(&ps, SPHNB_FLOAT32);
        search_all_flags(*state, &pos, radii[r], "r > domain, float32");
    }
    /* Exactly the diagonal of the box. */
    ps_free(&ps);
    ps_add(&ps, 0, 0, 0);
    ps_add(&ps, 1, 1, 1);
    for (int i = 0; i < 200; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    check_both_types(*state, &ps, sqrt(3.0), "r = box diagonal");
    ps_free(&ps);
}

static void test_radius_squared_overflows(void **state)
{
    /* r > ~1.34e154: r*r is +Inf, so by the definition every pair is a
     * neighbour (any d2, +Inf included, is <= +Inf), also pairs far more
     * than 2r apart. (Was a library bug: the grid lost those pairs.) */
    sphnb_context *ctx = *state;
    assert_true(isinf(1e200 * 1e200));
    const double xyz[] = {0, 0, 0, 1e300, 0, 0, -1e300, 0, 0};
    sphnb_positions pos = {xyz, 3, SPHNB_FLOAT64, 0};
    assert_int_equal(search_all_flags(ctx, &pos, 1e200, "r = 1e200, points 1e300 apart"), 3);
    const double far[] = {-DBL_MAX, 0, 0, DBL_MAX, 0, 0, 0, 0, 0};
    sphnb_positions pf = {far, 3, SPHNB_FLOAT64, 0};
    assert_int_equal(search_all_flags(ctx, &pf, DBL_MAX, "r = DBL_MAX, points at +-DBL_MAX"), 3);
    point_set ps;
    ps_init(&ps);
    rng g = {13};
    for (int i = 0; i < 800; i++)
        ps_add(&ps, rng_range(&g, -1e300, 1e300), rng_range(&g, -1e300, 1e300),
               i % 2 ? 0.0 : rng_range(&g, -1e300, 1e300));
    pos = ps_positions(&ps, SPHNB_FLOAT64);
    assert_int_equal(search_all_flags(ctx, &pos, 1e155, "spread over 1e300, r = 1e155"),
                     800 * 799 / 2);
    /* Just below the overflow, r*r is finite: the usual decision. */
    search_all_flags(ctx, &pos, 1e154, "spread over 1e300, r = 1e154");
    search_all_flags(ctx, &pos, 1e299, "spread over 1e300, r = 1e299");
    ps_free(&ps);
    /* float32 at +-FLT_MAX with r*r overflowing. */
    for (int i = 0; i < 500; i++)
        ps_add(&ps, rng_range(&g, -3e38, 3e38), rng_range(&g, -3e38, 3e38), 1.0);
    ps_add(&ps, -FLT_MAX, -FLT_MAX, -FLT_MAX);
    ps_add(&ps, FLT_MAX, FLT_MAX, FLT_MAX);
    pos = ps_positions(&ps, SPHNB_FLOAT32);
    assert_int_equal(search_all_flags(ctx, &pos, 1e160, "float32 +-FLT_MAX, r = 1e160"),
                     502 * 501 / 2);
    search_all_flags(ctx, &pos, 1e38, "float32 +-FLT_MAX, r = 1e38");
    ps_free(&ps);
}

static void test_one_far_particle(void **state)
{
    point_set ps;
    ps_init(&ps);
    rng g = {8};
    for (int i = 0; i < 10; i++)
        for (int j = 0; j < 10; j++)
            for (int k = 0; k < 10; k++)
                ps_add(&ps, 1e-3 * i + 1e-5 * rng_gauss(&g), 1e-3 * j, 1e-3 * k);
    ps_add(&ps, 1e12, 1e12, 1e12);
    for (int i = 0; i < 1000; i++) ps_add(&ps, rng_range(&g, 0, 0.01), rng_range(&g, 0, 0.01), 0.005);
    check_both_types(*state, &ps, 1e-3, "1e12 outlier");
    /* The outlier first, and in one axis only. */
    ps_free(&ps);
    ps_add(&ps, -1e12, 0, 0);
    for (int i = 0; i < 2000; i++)
        ps_add(&ps, rng_range(&g, 0, 0.02), rng_range(&g, 0, 0.02), rng_range(&g, 0, 0.02));
    check_both_types(*state, &ps, 1e-3, "-1e12 outlier, x only");
    ps_free(&ps);
}

static void test_small_n(void **state)
{
    sphnb_context *ctx = *state;
    const sphnb_result *res;
    /* N = 0, with and without a data pointer. */
    double dummy[3] = {0, 0, 0};
    for (int t = 0; t < 2; t++)
        for (int f = 0; f < 7; f++) {
            sphnb_positions pos = {t ? dummy : NULL, 0, t ? SPHNB_FLOAT64 : SPHNB_FLOAT32, 0};
            assert_int_equal(sphnb_search(ctx, &pos, 1.0, all_flag_sets[f], &res), SPHNB_OK);
            assert_non_null(res);
            assert_int_equal(res->n, 0);
            assert_int_equal(res->pair_count, 0);
            assert_int_equal(res->max_count, 0);
            assert_true(res->mean_count == 0.0);
            if (all_flag_sets[f] & SPHNB_LISTS) {
                assert_non_null(res->list_offsets);
                assert_int_equal(res->list_offsets[0], 0);
            } else {
                assert_null(res->list_offsets);
            }
            if (!(all_flag_sets[f] & SPHNB_COUNTS)) assert_null(res->counts);
            if (!(all_flag_sets[f] & SPHNB_PAIRS)) assert_null(res->pairs);
        }
    point_set ps;
    ps_init(&ps);
    /* N = 1 */
    ps_add(&ps, 0.5, -0.5, 3.0);
    check_both_types(ctx, &ps, 1.0, "N=1");
    check_both_types(ctx, &ps, DBL_MAX, "N=1");
    /* N = 2: at exactly r, just beyond, coincident, far. */
    ps_add(&ps, 1.5, -0.5, 3.0);
    check_both_types(ctx, &ps, 1.0, "N=2 at r");
    check_both_types(ctx, &ps, nextafter(1.0, 0.0), "N=2 beyond r");
    ps.xyz[3] = 0.5;
    check_both_types(ctx, &ps, 1e-300, "N=2 coincident");
    ps.xyz[3] = 1e9;
    check_both_types(ctx, &ps, 1.0, "N=2 far");
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    ps.xyz[3] = 1.5;
    assert_int_equal(sphnb_search(ctx, &pos, 1.0, SPHNB_PAIRS | SPHNB_LISTS, &res), SPHNB_OK);
    assert_int_equal(res->pair_count, 1);
    assert_int_equal(res->pairs[0], 0);
    assert_int_equal(res->pairs[1], 1);
    assert_int_equal(res->list_offsets[2], 2);
    ps_free(&ps);
    /* N = 3 .. 40 along a line with ties. */
    for (int i = 0; i < 40; i++) {
        ps_add(&ps, 0.25 * i, 0, 0);
        check_both_types(ctx, &ps, 0.5, "small line");
    }
    ps_free(&ps);
}

typedef struct particle64 {
    double pos[3];
    double vel[3];
    int id;
} particle64;

typedef struct particle32 {
    int id;
    float rho;
    float pos[3];
    float vel[3];
    float pressure;
} particle32;

static void test_interleaved_structs(void **state)
{
    sphnb_context *ctx = *state;
    rng g = {9};
    enum { N = 3000 };
    point_set ps;
    ps_init(&ps);
    for (int i = 0; i < N; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    particle64 *p64 = calloc(N, sizeof *p64);
    particle32 *p32 = calloc(N, sizeof *p32);
    assert_non_null(p64);
    assert_non_null(p32);
    for (int i = 0; i < N; i++)
        for (int a = 0; a < 3; a++) {
            p64[i].pos[a] = ps.xyz[3 * i + a];
            p64[i].vel[a] = 1e300; /* must never be read as a position */
            p32[i].pos[a] = (float)ps.xyz[3 * i + a];
            p32[i].vel[a] = NAN;
            p32[i].rho = NAN;
            p32[i].pressure = -INFINITY;
            p64[i].id = p32[i].id = i;
        }
    const double r = 0.07;
    ref_result ref;
    sphnb_positions packed = ps_positions(&ps, SPHNB_FLOAT64);
    assert_int_equal(ref_search(&packed, r, &ref), 0);
    sphnb_positions s64 = {p64[0].pos, N, SPHNB_FLOAT64, sizeof(particle64)};
    search_all_flags_ref(ctx, &s64, r, &ref, "struct {double pos[3]; double vel[3]; int id;}");
    /* The reference of the strided view equals that of the packed copy. */
    ref_result ref2;
    assert_int_equal(ref_search(&s64, r, &ref2), 0);
    assert_int_equal(ref2.pair_count, ref.pair_count);
    ref_free(&ref2);
    /* Same data, with stride written out explicitly for a packed array. */
    sphnb_positions explicit64 = {ps.xyz, N, SPHNB_FLOAT64, 3 * sizeof(double)};
    search_all_flags_ref(ctx, &explicit64, r, &ref, "packed, explicit stride");
    ref_free(&ref);

    sphnb_positions s32 = {p32[0].pos, N, SPHNB_FLOAT32, sizeof(particle32)};
    search_all_flags(ctx, &s32, r, "struct {int id; float rho; float pos[3]; ...}");
    /* A float32 array viewed with a stride of 4 floats (xyzw). */
    float *xyzw = malloc(4 * N * sizeof *xyzw);
    assert_non_null(xyzw);
    for (int i = 0; i < N; i++) {
        for (int a = 0; a < 3; a++) xyzw[4 * i + a] = (float)ps.xyz[3 * i + a];
        xyzw[4 * i + 3] = NAN;
    }
    sphnb_positions w32 = {xyzw, N, SPHNB_FLOAT32, 4 * sizeof(float)};
    search_all_flags(ctx, &w32, r, "float xyzw");
    free(xyzw);
    free(p64);
    free(p32);
    ps_free(&ps);
}

static void test_repeated_searches(void **state)
{
    (void)state;
    counting_allocator ca;
    counting_allocator_init(&ca, 0);
    sphnb_context *ctx = make_context(2, &ca);
    rng g = {10};
    point_set a, b;
    ps_init(&a);
    ps_init(&b);
    for (int i = 0; i < 5000; i++) ps_add(&a, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    for (int i = 0; i < 1500; i++) ps_add(&b, rng_uniform(&g), rng_uniform(&g), 0.0);
    sphnb_positions pa = ps_positions(&a, SPHNB_FLOAT64), pb = ps_positions(&b, SPHNB_FLOAT32);
    ref_result ra, rb;
    assert_int_equal(ref_search(&pa, 0.05, &ra), 0);
    assert_int_equal(ref_search(&pb, 0.04, &rb), 0);
    /* Every repeat equals the brute force; the blocks a context keeps
     * between searches (result, reuse cache) stay bounded: a leak of one
     * block per search would show within 24 rounds. */
    const sphnb_result *res;
    unsigned all = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
    long live_max_early = 0;
    for (int round = 0; round < 24; round++) {
        unsigned what_b = all_flag_sets[round % 7];
        assert_int_equal(sphnb_search(ctx, &pa, 0.05, all, &res), SPHNB_OK);
        assert_string_equal(sphnb_last_error(ctx), "");
        assert_int_equal(check_result(res, &ra, all, "repeat a"), 0);
        assert_int_equal(sphnb_search(ctx, &pb, 0.04, what_b, &res), SPHNB_OK);
        assert_int_equal(check_result(res, &rb, what_b, "repeat b"), 0);
        if (round < 8 && ca.live > live_max_early) live_max_early = ca.live;
        if (round >= 8 && ca.live > live_max_early)
            fail_msg("round %d: %ld blocks live, at most %ld in rounds 0-7", round, ca.live,
                     live_max_early);
        if (round == 2 || round == 13) {
            sphnb_reset(ctx);
            assert_int_equal(ca.live, 1); /* the context itself */
        }
    }
    /* A failed search drops the previous result; the next works again. */
    assert_int_equal(sphnb_search(ctx, &pa, -1.0, all, &res), SPHNB_ERR_INVALID_RADIUS);
    assert_null(res);
    sphnb_reset(ctx);
    assert_int_equal(ca.live, 1);
    assert_int_equal(sphnb_search(ctx, &pa, 0.05, all, &res), SPHNB_OK);
    assert_int_equal(check_result(res, &ra, all, "after failure"), 0);
    sphnb_destroy(ctx);
    assert_int_equal(ca.live, 0);
    assert_int_equal(ca.bad_frees, 0);
    assert_int_equal(ca.wrong_thread, 0);
    ref_free(&ra);
    ref_free(&rb);
    ps_free(&a);
    ps_free(&b);
}

static void test_auto_backend(void **state)
{
    (void)state;
    /* Whatever AUTO picks must be exact too. */
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    sphnb_context *ctx;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    point_set ps;
    ps_init(&ps);
    for (int i = 0; i < 10; i++)
        for (int j = 0; j < 10; j++)
            for (int k = 0; k < 10; k++) ps_add(&ps, 0.1 * i, 0.1 * j, 0.1 * k);
    check_both_types(ctx, &ps, 0.1, "auto backend, lattice 0.1");
    const sphnb_result *res;
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    assert_int_equal(sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_true(res->backend == SPHNB_BACKEND_CPU || res->backend == SPHNB_BACKEND_GLSL);
    assert_non_null(res->backend_reason);
    assert_true(res->threads >= 1);
    assert_true(res->cell_size >= 0.1);
    /* Timings are reported (never asserted beyond being sane numbers). */
    assert_true(res->seconds >= 0.0 && isfinite(res->seconds));
    for (int p = 0; p < SPHNB_PHASE_COUNT_OF; p++)
        assert_true(res->phase_seconds[p] >= 0.0 && isfinite(res->phase_seconds[p]));
    assert_int_equal(res->n, ps.n);
    sphnb_destroy(ctx);
    ps_free(&ps);
}

static void test_reference_sweep_matches_quadratic(void **state)
{
    (void)state;
    /* The sorted-sweep brute force (used for large N) against the plain
     * double loop, on sets with ties, outliers and duplicates. */
    point_set ps;
    ps_init(&ps);
    rng g = {11};
    for (int i = 0; i < 8; i++)
        for (int j = 0; j < 8; j++)
            for (int k = 0; k < 8; k++) ps_add(&ps, 0.1 * i, 0.1 * j, 0.1 * k);
    for (int i = 0; i < 1000; i++) ps_add(&ps, rng_gauss(&g) * 0.3, rng_uniform(&g), 0.0);
    for (int i = 0; i < 100; i++) ps_add(&ps, 0.3, 0.3, 0.3);
    ps_add(&ps, 1e12, 0, 0);
    const double radii[] = {0.1, 0.1 * sqrt(2.0), 0.05, 3.0};
    for (int t = 0; t < 2; t++)
        for (int r = 0; r < 4; r++) {
            sphnb_positions pos = ps_positions(&ps, t ? SPHNB_FLOAT32 : SPHNB_FLOAT64);
            ref_result q, s;
            assert_int_equal(ref_search_quadratic(&pos, radii[r], &q), 0);
            assert_int_equal(ref_search_sweep(&pos, radii[r], &s), 0);
            assert_int_equal(q.pair_count, s.pair_count);
            assert_memory_equal(q.counts, s.counts, ps.n * sizeof *q.counts);
            assert_memory_equal(q.offsets, s.offsets, (ps.n + 1) * sizeof *q.offsets);
            assert_memory_equal(q.indices, s.indices, q.offsets[ps.n] * sizeof *q.indices);
            ref_free(&q);
            ref_free(&s);
        }
    ps_free(&ps);
}

static void test_pairs_near_radius(void **state)
{
    /* Partners placed at r * (1 +- ~1e-14) from a base point in random
     * directions (every fifth exactly along x), at offsets up to 3e15 where
     * the spacing of doubles approaches r, in boxes of 30 r to 3000 r (the CPU
     * backend may test in float with a rounding band while the box is small
     * against r, in double otherwise): every decision sits on the edge. */
    const double offsets[] = {0, 1e3, 1e6, 1e9, 1e12, -1e14, 3e15};
    const double radii[] = {1e-3, 0.1, 1, 7.3, 1e4};
    const double boxes[] = {30, 1000, 3000};
    for (int seed = 1; seed <= 2; seed++)
        for (size_t bx = 0; bx < sizeof boxes / sizeof boxes[0]; bx++)
            for (size_t o = 0; o < sizeof offsets / sizeof offsets[0]; o++)
                for (size_t ri = 0; ri < sizeof radii / sizeof radii[0]; ri++) {
                    double r = radii[ri], off = offsets[o], box = boxes[bx] * r;
                    if (off != 0 && r / fabs(off) < 1e-15) continue;
                    rng g = {(uint64_t)(seed * 10000 + bx * 1000 + o * 10 + ri)};
                    point_set ps;
                    ps_init(&ps);
                    int planar = (seed + (int)bx) % 3 == 0;
                    for (int i = 0; i < 250; i++) {
                        double x = off + box * rng_uniform(&g), y = off + box * rng_uniform(&g);
                        double z = planar ? off : off + box * rng_uniform(&g);
                        ps_add(&ps, x, y, z);
                        double ux = rng_gauss(&g), uy = rng_gauss(&g);
                        double uz = planar ? 0 : rng_gauss(&g);
                        double len = sqrt(ux * ux + uy * uy + uz * uz);
                        double f = 1 + (rng_uniform(&g) - 0.5) * 1e-14;
                        if (i % 5 == 0) ux = len, uy = uz = 0, f = 1;
                        ps_add(&ps, x + r * f * ux / len, y + r * f * uy / len,
                               z + r * f * uz / len);
                    }
                    char name[96];
                    snprintf(name, sizeof name, "near-r pairs, seed %d, box %g r, offset %g",
                             seed, boxes[bx], off);
                    check_both_types(*state, &ps, r, name);
                    ps_free(&ps);
                }
}

static void test_dimensions_reported(void **state)
{
    /* sphnb_result::dimensions for sets that are exactly degenerate. */
    sphnb_context *ctx = *state;
    point_set ps;
    ps_init(&ps);
    rng g = {12};
    const sphnb_result *res;
    for (int i = 0; i < 500; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    assert_int_equal(sphnb_search(ctx, &pos, 0.05, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->dimensions, 3);
    for (size_t i = 0; i < ps.n; i++) ps.xyz[3 * i + 2] = 0.0;
    assert_int_equal(sphnb_search(ctx, &pos, 0.05, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->dimensions, 2);
    for (size_t i = 0; i < ps.n; i++) ps.xyz[3 * i] = 1.0;
    assert_int_equal(sphnb_search(ctx, &pos, 0.05, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->dimensions, 1);
    ps_free(&ps);
}

/* The default order with point sets, masks and inactive combinations (fluid
 * in a box of boundary particles): the same pairs and lists as the canonical
 * order once sorted, identical for 1 and 2 threads. */
static void test_any_order_with_sets(void **state)
{
    (void)state;
    point_set fluid, wall;
    ps_init(&fluid);
    ps_init(&wall);
    rng g = {77};
    for (int i = 0; i < 30000; i++)
        ps_add(&fluid, rng_range(&g, 0.1, 0.9), rng_range(&g, 0.1, 0.9), rng_range(&g, 0.1, 0.5));
    for (int i = 0; i < 20000; i++) {
        double u = rng_uniform(&g), v = rng_uniform(&g), w = rng_range(&g, 0.0, 0.1);
        int face = i % 3;
        ps_add(&wall, face == 0 ? w : u, face == 1 ? w : v, face == 2 ? w : (face ? u : v));
    }
    uint8_t *mask = malloc(fluid.n);
    for (size_t i = 0; i < fluid.n; i++)
        mask[i] = i % 7 == 0 ? SPHNB_MASK_CANDIDATE : i % 11 == 0 ? 0 : 3;
    sphnb_point_set sets[2] = {{ps_positions(&fluid, SPHNB_FLOAT64), mask},
                               {ps_positions(&wall, SPHNB_FLOAT32), NULL}};
    const uint8_t tables[3][4] = {{1, 1, 1, 1}, {1, 1, 1, 0}, {0, 1, 0, 0}};
    const unsigned flags[] = {SPHNB_PAIRS, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, SPHNB_LISTS};
    sphnb_context *one = make_context(1, NULL), *two = make_context(2, NULL),
                  *canonical = make_context(2, NULL);
    size_t problems = 0;
    for (int tab = 0; tab < 3; tab++)
        for (size_t f = 0; f < sizeof flags / sizeof flags[0]; f++) {
            const sphnb_result *want, *a, *b;
            char label[96];
            snprintf(label, sizeof label, "any order, table %d, what 0x%x", tab, flags[f]);
            assert_int_equal(sphnb_search_sets(canonical, sets, 2, tables[tab], 0.03,
                                               flags[f] | SPHNB_SORTED, &want),
                             SPHNB_OK);
            assert_int_equal(sphnb_search_sets(one, sets, 2, tables[tab], 0.03,
                                               flags[f], &a),
                             SPHNB_OK);
            assert_int_equal(sphnb_search_sets(two, sets, 2, tables[tab], 0.03,
                                               flags[f], &b),
                             SPHNB_OK);
            assert_true(want->pair_count > 1000);
            problems += compare_any_order(want, a, flags[f], label);
            problems += compare_results(a, b, flags[f], label);
        }
    sphnb_destroy(one);
    sphnb_destroy(two);
    sphnb_destroy(canonical);
    free(mask);
    ps_free(&fluid);
    ps_free(&wall);
    if (problems) fail_msg("%zu problem(s)", problems);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reference_sweep_matches_quadratic),
        cmocka_unit_test(test_uniform_random),
        cmocka_unit_test(test_clustered),
        cmocka_unit_test(test_jittered_lattice),
        cmocka_unit_test(test_exact_integer_lattice),
        cmocka_unit_test(test_lattice_spacing_tenth),
        cmocka_unit_test(test_planar_and_linear),
        cmocka_unit_test(test_all_identical),
        cmocka_unit_test(test_large_offsets),
        cmocka_unit_test(test_tiny_radius),
        cmocka_unit_test(test_radius_larger_than_domain),
        cmocka_unit_test(test_radius_squared_overflows),
        cmocka_unit_test(test_one_far_particle),
        cmocka_unit_test(test_small_n),
        cmocka_unit_test(test_interleaved_structs),
        cmocka_unit_test(test_pairs_near_radius),
        cmocka_unit_test(test_dimensions_reported),
        cmocka_unit_test(test_repeated_searches),
        cmocka_unit_test(test_auto_backend),
        cmocka_unit_test(test_any_order_with_sets),
    };
    return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
