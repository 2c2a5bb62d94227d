/*
 * Bad input through the C API on both backends (tests/c/test_api.c covers the
 * CPU and AUTO contexts in depth; this runs the same kinds of misuse on a GLSL
 * context too and checks that every context stays usable): NaN / +-Inf
 * positions (the first one named), zero / negative / NaN / infinite radii,
 * empty input with every output, strides smaller than a point or not a
 * multiple of the scalar, float data declared as double (garbage but
 * finite, or NaN: an answer or a clear error, never a crash), a NULL
 * result pointer. After each, a good search must equal the brute force.
 */
#include "stress_common.h"

#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

static sphnb_backend backend_of(void **state) { return *(const sphnb_backend *)*state; }

static void expect_status(sphnb_context *ctx, const sphnb_positions *pos, double r, unsigned what,
                          sphnb_status want, const char *needle, const char *label)
{
    const sphnb_result *res = (const sphnb_result *)1;
    sphnb_status st = sphnb_search(ctx, pos, r, what, &res);
    const char *msg = sphnb_last_error(ctx);
    if (st != want)
        fail_msg("%s: %s (%s), expected %s", label, sphnb_status_string(st), msg,
                 sphnb_status_string(want));
    assert_null(res);
    if (!msg[0] || (needle && !strstr(msg, needle)))
        fail_msg("%s: message \"%s\" should name \"%s\"", label, msg, needle ? needle : "");
}

static void good_again(sphnb_context *ctx, sphnb_backend be, point_set *good, const char *label)
{
    sphnb_positions pos = ps_positions(good, SPHNB_FLOAT64);
    stress_check(ctx, be, &pos, 0.12, ALL_OUTPUTS, label);
    assert_string_equal(sphnb_last_error(ctx), "");
}

static void bad_input(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    rng g = {121};
    point_set good;
    ps_init(&good);
    for (int i = 0; i < 1500; i++) ps_add(&good, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    good_again(ctx, be, &good, "first good search");

    /* non-finite positions, float64 and float32 */
    const double bad_values[] = {NAN, INFINITY, -INFINITY};
    const char *names[] = {"NaN", "+Inf", "-Inf"};
    for (int k = 0; k < 3; k++)
        for (int t = 0; t < 2; t++) {
            point_set ps;
            ps_init(&ps);
            for (size_t i = 0; i < good.n; i++)
                ps_add(&ps, good.xyz[3 * i], good.xyz[3 * i + 1], good.xyz[3 * i + 2]);
            ps.xyz[3 * 1234 + (size_t)k] = bad_values[k];
            ps.xyz[3 * 1400 + 0] = NAN; /* a later one is not the one named */
            sphnb_positions pos = ps_positions(&ps, t ? SPHNB_FLOAT32 : SPHNB_FLOAT64);
            char needle[64], label[64];
            snprintf(needle, sizeof needle, "positions[1234].%c is %s", "xyz"[k], names[k]);
            snprintf(label, sizeof label, "%s position (%s)", names[k], t ? "f32" : "f64");
            expect_status(ctx, &pos, 0.12, ALL_OUTPUTS, SPHNB_ERR_NONFINITE_POSITION, needle, label);
            ps_free(&ps);
            good_again(ctx, be, &good, label);
        }

    /* radii */
    sphnb_positions pos = ps_positions(&good, SPHNB_FLOAT64);
    const double radii[] = {0.0, -0.0, -1.0, NAN, INFINITY, -INFINITY, -DBL_MIN};
    for (size_t k = 0; k < sizeof radii / sizeof radii[0]; k++) {
        char label[64];
        snprintf(label, sizeof label, "radius %g", radii[k]);
        expect_status(ctx, &pos, radii[k], SPHNB_COUNTS, SPHNB_ERR_INVALID_RADIUS, "radius", label);
    }
    good_again(ctx, be, &good, "after bad radii");

    /* empty input, every output combination */
    sphnb_positions empty = {NULL, 0, SPHNB_FLOAT64, 0};
    for (int k = 0; k < 7; k++) {
        const sphnb_result *res = NULL;
        assert_int_equal(sphnb_search(ctx, &empty, 0.1, all_flag_sets[k], &res), SPHNB_OK);
        assert_int_equal(res->n, 0);
        assert_int_equal(res->pair_count, 0);
        if (all_flag_sets[k] & SPHNB_LISTS) assert_int_equal(res->list_offsets[0], 0);
    }
    good_again(ctx, be, &good, "after empty input");

    /* strides */
    sphnb_positions p = pos;
    const size_t strides[] = {8, 16, 23, 25, 3 * sizeof(double) + 4};
    for (size_t k = 0; k < sizeof strides / sizeof strides[0]; k++) {
        p.stride = strides[k];
        char label[64];
        snprintf(label, sizeof label, "stride %zu", strides[k]);
        expect_status(ctx, &p, 0.12, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "stride", label);
    }
    /* a stride of two points: every other particle, exactly */
    p.stride = 6 * sizeof(double);
    p.count = good.n / 2;
    point_set half;
    ps_init(&half);
    for (size_t i = 0; i < good.n / 2; i++)
        ps_add(&half, good.xyz[6 * i], good.xyz[6 * i + 1], good.xyz[6 * i + 2]);
    ref_result ref;
    sphnb_positions hp = ps_positions(&half, SPHNB_FLOAT64);
    assert_int_equal(ref_search(&hp, 0.12, &ref), 0);
    const sphnb_result *res = stress_search(ctx, be, &p, 0.12, ALL_OUTPUTS, "stride of two points");
    assert_int_equal(check_result(res, &ref, ALL_OUTPUTS, "stride of two points"), 0);
    ref_free(&ref);
    ps_free(&half);
    /* float data declared as double (half as many points): no crash */
    sphnb_positions f32 = ps_positions(&good, SPHNB_FLOAT32);
    sphnb_positions lie = {f32.data, good.n / 2, SPHNB_FLOAT64, 0};
    res = NULL;
    sphnb_status st = sphnb_search(ctx, &lie, 0.12, SPHNB_COUNTS, &res);
    assert_true(st == SPHNB_OK || st == SPHNB_ERR_NONFINITE_POSITION);
    if (st == SPHNB_OK) {
        assert_int_equal(ref_search(&lie, 0.12, &ref), 0);
        assert_int_equal(check_result(res, &ref, SPHNB_COUNTS, "floats read as doubles"), 0);
        ref_free(&ref);
    }
    /* doubles declared as float: twice the points, finite garbage */
    sphnb_positions lie2 = {good.xyz, good.n, SPHNB_FLOAT32, 0};
    st = sphnb_search(ctx, &lie2, 0.12, SPHNB_COUNTS | SPHNB_PAIRS, &res);
    assert_true(st == SPHNB_OK || st == SPHNB_ERR_NONFINITE_POSITION ||
                st == SPHNB_ERR_OUTPUT_TOO_LARGE);
    print_message("[%s] doubles read as floats: %s\n", sphnb_backend_name(be), sphnb_status_string(st));
    /* NULL result pointer, NULL data */
    assert_int_equal(sphnb_search(ctx, &pos, 0.12, SPHNB_COUNTS, NULL), SPHNB_ERR_INVALID_ARGUMENT);
    sphnb_positions nodata = {NULL, 10, SPHNB_FLOAT64, 0};
    expect_status(ctx, &nodata, 0.12, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "NULL", "NULL data");
    good_again(ctx, be, &good, "after stride and type misuse");
    ps_free(&good);
    stress_release(ctx);
}

#define BOTH(f)                                                                 \
    {#f "_cpu", f, NULL, NULL, &stress_cpu}, {#f "_glsl", f, NULL, NULL, &stress_glsl}

int main(int argc, char **argv)
{
    if (argc > 1) cmocka_set_test_filter(argv[1]);
    const struct CMUnitTest tests[] = {BOTH(bad_input)};
    return cmocka_run_group_tests(tests, NULL, stress_teardown);
}
