/*
 * The API's contract outside the happy path: misuse, non-finite positions,
 * invalid radii, too many points, the output limit, injected allocation
 * failure (every allocation in turn), progress abort, status strings and the
 * context lifecycle. Every search that succeeds is still checked against the
 * brute force.
 */
/* MAP_ANONYMOUS (not in POSIX 2008) */
#define _DEFAULT_SOURCE 1
#include "test_common.h"

#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cmocka.h>

static const sphnb_result *const POISON = (const sphnb_result *)(uintptr_t)0x10;

/* A search that must fail with `expect`; *result must be set to NULL and a
 * message left. */
static void expect_failure(sphnb_context *ctx, const sphnb_positions *pos, double r,
                           unsigned what, sphnb_status expect, const char *label)
{
    const sphnb_result *res = POISON;
    sphnb_status st = sphnb_search(ctx, pos, r, what, &res);
    if (st != expect)
        fail_msg("%s: got %s (%s), expected %s", label, sphnb_status_string(st),
                 sphnb_last_error(ctx), sphnb_status_string(expect));
    if (res != NULL) fail_msg("%s: *result not set to NULL on failure", label);
    if (sphnb_last_error(ctx)[0] == '\0') fail_msg("%s: no message in sphnb_last_error", label);
}

static void small_set(point_set *ps, int n, uint64_t seed)
{
    ps_init(ps);
    rng g = {seed};
    for (int i = 0; i < n; i++) ps_add(ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
}

/* ---- names and lifecycle ---- */

static void test_status_strings(void **state)
{
    (void)state;
    const struct {
        sphnb_status code;
        int value;
        const char *name;
    } codes[] = {
        {SPHNB_OK, 0, "SPHNB_OK"},
        {SPHNB_ERR_INVALID_ARGUMENT, 1, "SPHNB_ERR_INVALID_ARGUMENT"},
        {SPHNB_ERR_NONFINITE_POSITION, 2, "SPHNB_ERR_NONFINITE_POSITION"},
        {SPHNB_ERR_INVALID_RADIUS, 3, "SPHNB_ERR_INVALID_RADIUS"},
        {SPHNB_ERR_TOO_MANY_POINTS, 4, "SPHNB_ERR_TOO_MANY_POINTS"},
        {SPHNB_ERR_OUTPUT_TOO_LARGE, 5, "SPHNB_ERR_OUTPUT_TOO_LARGE"},
        {SPHNB_ERR_OUT_OF_MEMORY, 6, "SPHNB_ERR_OUT_OF_MEMORY"},
        {SPHNB_ERR_BACKEND_UNAVAILABLE, 7, "SPHNB_ERR_BACKEND_UNAVAILABLE"},
        {SPHNB_ERR_BACKEND_FAILURE, 8, "SPHNB_ERR_BACKEND_FAILURE"},
        {SPHNB_ERR_ABORTED, 9, "SPHNB_ERR_ABORTED"},
    };
    for (size_t k = 0; k < sizeof codes / sizeof codes[0]; k++) {
        assert_int_equal((int)codes[k].code, codes[k].value); /* fixed values */
        assert_string_equal(sphnb_status_string(codes[k].code), codes[k].name);
    }
    assert_string_equal(sphnb_status_string((sphnb_status)10), "unknown status");
    assert_string_equal(sphnb_status_string((sphnb_status)-1), "unknown status");
    assert_string_equal(sphnb_status_string((sphnb_status)12345), "unknown status");
}

static void test_names_and_version(void **state)
{
    (void)state;
    assert_string_equal(sphnb_backend_name(SPHNB_BACKEND_AUTO), "auto");
    assert_string_equal(sphnb_backend_name(SPHNB_BACKEND_CPU), "cpu");
    assert_string_equal(sphnb_backend_name(SPHNB_BACKEND_GLSL), "glsl");
    assert_int_equal(sphnb_backend_compiled(SPHNB_BACKEND_AUTO), 1);
    assert_int_equal(sphnb_backend_compiled(SPHNB_BACKEND_CPU), 1);
    assert_int_equal(sphnb_backend_compiled(SPHNB_BACKEND_GLSL), SPHNB_HAS_GLSL);
    assert_int_equal(sphnb_backend_compiled((sphnb_backend)42), 0);
    assert_string_equal(sphnb_version(), SPHNB_VERSION_STRING);
}

static void test_config_and_create(void **state)
{
    (void)state;
    sphnb_config cfg;
    memset(&cfg, 0x5a, sizeof cfg);
    sphnb_config_init(&cfg);
    assert_int_equal(cfg.backend, SPHNB_BACKEND_AUTO);
    assert_int_equal(cfg.threads, 0);
    assert_int_equal(cfg.output_limit_bytes, 0);
    assert_null(cfg.allocator.allocate);
    assert_null(cfg.allocator.deallocate);
    assert_null(cfg.progress);
    assert_int_equal(cfg.glsl_device, -1);
    assert_int_equal(cfg.glsl_row_width, 64);

    sphnb_context *ctx = (sphnb_context *)(uintptr_t)0x10;
    assert_int_equal(sphnb_create(NULL, &ctx), SPHNB_OK);
    assert_non_null(ctx);
    assert_string_equal(sphnb_create_error(), "");
    assert_string_equal(sphnb_last_error(ctx), "");
    sphnb_destroy(ctx);

    assert_int_equal(sphnb_create(&cfg, NULL), SPHNB_ERR_INVALID_ARGUMENT);
    assert_true(sphnb_create_error()[0] != '\0');

    sphnb_config c = cfg;
    c.threads = -1;
    ctx = (sphnb_context *)(uintptr_t)0x10;
    assert_int_equal(sphnb_create(&c, &ctx), SPHNB_ERR_INVALID_ARGUMENT);
    assert_null(ctx);
    assert_true(sphnb_create_error()[0] != '\0');

    counting_allocator ca;
    counting_allocator_init(&ca, 0);
    c = cfg;
    c.allocator = counting_allocator_get(&ca);
    c.allocator.deallocate = NULL; /* half an allocator */
    assert_int_equal(sphnb_create(&c, &ctx), SPHNB_ERR_INVALID_ARGUMENT);
    assert_null(ctx);
    c.allocator = counting_allocator_get(&ca);
    c.allocator.allocate = NULL;
    assert_int_equal(sphnb_create(&c, &ctx), SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(ca.calls, 0);

    c = cfg;
    c.backend = (sphnb_backend)17;
    assert_int_equal(sphnb_create(&c, &ctx), SPHNB_ERR_INVALID_ARGUMENT);
    assert_null(ctx);

    if (!sphnb_backend_compiled(SPHNB_BACKEND_GLSL)) {
        c = cfg;
        c.backend = SPHNB_BACKEND_GLSL;
        assert_int_equal(sphnb_create(&c, &ctx), SPHNB_ERR_BACKEND_UNAVAILABLE);
        assert_null(ctx);
        assert_non_null(strstr(sphnb_create_error(), "GLSL"));
    }
    /* A successful create clears the previous message. */
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    assert_string_equal(sphnb_create_error(), "");
    sphnb_destroy(ctx);
}

static void test_destroy_null(void **state)
{
    (void)state;
    sphnb_destroy(NULL);
}

/* ---- invalid search arguments ---- */

static void test_invalid_arguments(void **state)
{
    (void)state;
    sphnb_context *ctx = make_context(1, NULL);
    point_set ps;
    small_set(&ps, 50, 31);
    sphnb_positions good = ps_positions(&ps, SPHNB_FLOAT64);
    const sphnb_result *res;
    sphnb_status st;

    st = sphnb_search(ctx, &good, 0.3, SPHNB_COUNTS, NULL);
    assert_int_equal(st, SPHNB_ERR_INVALID_ARGUMENT);
    assert_true(sphnb_last_error(ctx)[0] != '\0');
    expect_failure(ctx, NULL, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "pos NULL");
    expect_failure(ctx, &good, 0.3, 0, SPHNB_ERR_INVALID_ARGUMENT, "what = 0");
    expect_failure(ctx, &good, 0.3, SPHNB_ANY_ORDER, SPHNB_ERR_INVALID_ARGUMENT,
                   "what = SPHNB_ANY_ORDER alone");
    expect_failure(ctx, &good, 0.3, SPHNB_SORTED, SPHNB_ERR_INVALID_ARGUMENT,
                   "what = SPHNB_SORTED alone");
    expect_failure(ctx, &good, 0.3, SPHNB_PAIRS | SPHNB_SORTED | SPHNB_ANY_ORDER,
                   SPHNB_ERR_INVALID_ARGUMENT, "SPHNB_SORTED with SPHNB_ANY_ORDER");
    assert_non_null(strstr(sphnb_last_error(ctx), "contradict"));
    {   /* SPHNB_ANY_ORDER is the default order, kept for old code: the same result */
        const sphnb_result *res;
        assert_int_equal(sphnb_search(ctx, &good, 0.3, SPHNB_PAIRS, &res), SPHNB_OK);
        uint64_t count = res->pair_count;
        uint32_t *first = malloc(2 * count * sizeof *first + 1);
        memcpy(first, res->pairs, 2 * count * sizeof *first);
        assert_int_equal(sphnb_search(ctx, &good, 0.3, SPHNB_PAIRS | SPHNB_ANY_ORDER, &res),
                         SPHNB_OK);
        assert_int_equal(res->pair_count, count);
        assert_memory_equal(res->pairs, first, 2 * count * sizeof *first);
        free(first);
    }
    expect_failure(ctx, &good, 0.3, SPHNB_COUNTS | (1u << 7), SPHNB_ERR_INVALID_ARGUMENT,
                   "what with an unknown bit");
    expect_failure(ctx, &good, 0.3, ~0u, SPHNB_ERR_INVALID_ARGUMENT, "what = ~0");

    sphnb_positions p = good;
    p.type = (sphnb_scalar)0;
    expect_failure(ctx, &p, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "type 0");
    p.type = (sphnb_scalar)3;
    expect_failure(ctx, &p, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "type 3");
    p.type = (sphnb_scalar)-1;
    expect_failure(ctx, &p, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "type -1");

    p = good;
    p.stride = 2 * sizeof(double);
    expect_failure(ctx, &p, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "stride 16, f64");
    p.stride = 8;
    expect_failure(ctx, &p, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "stride 8, f64");
    p.stride = 3 * sizeof(double) - 8;
    expect_failure(ctx, &p, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "stride 16, f64");
    sphnb_positions p32 = ps_positions(&ps, SPHNB_FLOAT32);
    p32.stride = 8;
    expect_failure(ctx, &p32, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "stride 8, f32");
    p32.stride = 3 * sizeof(float) - 4;
    expect_failure(ctx, &p32, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "stride 8, f32");

    p = good;
    p.data = NULL;
    expect_failure(ctx, &p, 0.3, SPHNB_COUNTS, SPHNB_ERR_INVALID_ARGUMENT, "data NULL, n=50");

    /* After all that, the context still works, and the message is cleared. */
    assert_int_equal(sphnb_search(ctx, &good, 0.3, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_string_equal(sphnb_last_error(ctx), "");
    ref_result ref;
    assert_int_equal(ref_search(&good, 0.3, &ref), 0);
    assert_int_equal(check_result(res, &ref, SPHNB_COUNTS, "after misuse"), 0);
    ref_free(&ref);
    ps_free(&ps);
    sphnb_destroy(ctx);
}

static void expect_nonfinite(sphnb_context *ctx, const sphnb_positions *pos, const char *needle1,
                             const char *needle2, const char *label)
{
    expect_failure(ctx, pos, 0.3, SPHNB_COUNTS | SPHNB_PAIRS, SPHNB_ERR_NONFINITE_POSITION,
                   label);
    const char *msg = sphnb_last_error(ctx);
    if (!strstr(msg, needle1) || (needle2 && !strstr(msg, needle2)))
        fail_msg("%s: message \"%s\" should contain \"%s\"%s%s", label, msg, needle1,
                 needle2 ? " and " : "", needle2 ? needle2 : "");
}

static void test_nonfinite_positions(void **state)
{
    (void)state;
    sphnb_context *ctx = make_context(3, NULL);
    point_set ps;
    small_set(&ps, 10, 32);
    sphnb_positions p64 = ps_positions(&ps, SPHNB_FLOAT64);

    ps.xyz[3 * 5 + 1] = NAN;
    expect_nonfinite(ctx, &p64, "positions[5].y is NaN", NULL, "NaN at 5.y");
    sphnb_positions p32 = ps_positions(&ps, SPHNB_FLOAT32);
    expect_nonfinite(ctx, &p32, "positions[5].y is NaN", NULL, "float32 NaN at 5.y");
    ps.xyz[3 * 5 + 1] = 0.5;

    ps.xyz[0] = INFINITY;
    expect_nonfinite(ctx, &p64, "positions[0].x", "Inf", "+Inf at 0.x");
    ps.xyz[0] = 0.5;
    ps.xyz[3 * 9 + 2] = -INFINITY;
    expect_nonfinite(ctx, &p64, "positions[9].z", "Inf", "-Inf at 9.z");
    p32 = ps_positions(&ps, SPHNB_FLOAT32);
    expect_nonfinite(ctx, &p32, "positions[9].z", "Inf", "float32 -Inf at 9.z");
    /* The first bad coordinate is named, in index order then axis. */
    ps.xyz[3 * 7 + 0] = NAN;
    ps.xyz[3 * 3 + 2] = NAN;
    ps.xyz[3 * 3 + 1] = INFINITY;
    expect_nonfinite(ctx, &p64, "positions[3].y", "Inf", "first of several");
    ps_free(&ps);

    /* In a struct, the stride counts; NaNs outside the positions do not. */
    struct {
        double pos[3];
        double vel[3];
        int id;
    } parts[20];
    for (int i = 0; i < 20; i++) {
        for (int a = 0; a < 3; a++) {
            parts[i].pos[a] = 0.1 * i;
            parts[i].vel[a] = NAN;
        }
        parts[i].id = i;
    }
    sphnb_positions sp = {parts[0].pos, 20, SPHNB_FLOAT64, sizeof parts[0]};
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, &sp, 0.2, SPHNB_COUNTS, &res), SPHNB_OK);
    parts[12].pos[2] = NAN;
    expect_nonfinite(ctx, &sp, "positions[12].z is NaN", NULL, "NaN in struct 12.z");

    /* Large enough for threaded validation: the lowest index still wins. */
    small_set(&ps, 100000, 33);
    p64 = ps_positions(&ps, SPHNB_FLOAT64);
    ps.xyz[3 * 99999 + 0] = NAN;
    ps.xyz[3 * 70001 + 2] = -INFINITY;
    ps.xyz[3 * 40000 + 1] = NAN;
    expect_nonfinite(ctx, &p64, "positions[40000].y is NaN", NULL, "threaded validation");
    ps_free(&ps);
    sphnb_destroy(ctx);
}

static void test_invalid_radius(void **state)
{
    (void)state;
    sphnb_context *ctx = make_context(1, NULL);
    point_set ps;
    small_set(&ps, 30, 34);
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    const double bad[] = {0.0, -0.0, -1.0, -DBL_MIN, NAN, -NAN, INFINITY, -INFINITY};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        char label[64];
        snprintf(label, sizeof label, "radius %g", bad[k]);
        expect_failure(ctx, &pos, bad[k], SPHNB_COUNTS, SPHNB_ERR_INVALID_RADIUS, label);
        sphnb_positions empty = {NULL, 0, SPHNB_FLOAT64, 0};
        expect_failure(ctx, &empty, bad[k], SPHNB_PAIRS, SPHNB_ERR_INVALID_RADIUS, label);
    }
    /* The smallest positive radii are valid. */
    search_all_flags(ctx, &pos, 4.9406564584124654e-324, "denormal radius");
    search_all_flags(ctx, &pos, DBL_MIN, "DBL_MIN radius");
    ps_free(&ps);
    sphnb_destroy(ctx);
}

static void test_too_many_points(void **state)
{
    (void)state;
    counting_allocator ca;
    counting_allocator_init(&ca, 0);
    sphnb_context *ctx = make_context(1, &ca);
    long page = sysconf(_SC_PAGESIZE);
    /* Any read of the data would fault. */
    void *guard = mmap(NULL, (size_t)page, PROT_NONE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    assert_true(guard != MAP_FAILED);
    long calls = ca.calls;
    const size_t counts[] = {SPHNB_MAX_POINTS + 1, (size_t)UINT32_MAX, (size_t)UINT32_MAX + 7,
                             SIZE_MAX / 24, SIZE_MAX};
    for (size_t k = 0; k < sizeof counts / sizeof counts[0]; k++)
        for (int t = 0; t < 2; t++) {
            sphnb_positions pos = {guard, counts[k], t ? SPHNB_FLOAT32 : SPHNB_FLOAT64, 0};
            char label[64];
            snprintf(label, sizeof label, "count %zu", counts[k]);
            expect_failure(ctx, &pos, 1.0, SPHNB_COUNTS, SPHNB_ERR_TOO_MANY_POINTS, label);
        }
    assert_int_equal(ca.calls, calls); /* nothing allocated either */
    munmap(guard, (size_t)page);
    sphnb_destroy(ctx);
    assert_int_equal(ca.live, 0);
}

/* ---- output limit ---- */

static void test_output_limit(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {35};
    for (int i = 0; i < 2000; i++)
        ps_add(&ps, 0.01 * rng_uniform(&g), 0.01 * rng_uniform(&g), 0.01 * rng_uniform(&g));
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    const double r = 0.1; /* everything within r: 1999000 pairs, 16 MB of pairs */
    ref_result ref;
    assert_int_equal(ref_search(&pos, r, &ref), 0);
    assert_int_equal(ref.pair_count, 1999000);

    counting_allocator ca;
    counting_allocator_init(&ca, 0);
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = 2;
    cfg.output_limit_bytes = 1u << 20; /* 1 MiB */
    cfg.allocator = counting_allocator_get(&ca);
    sphnb_context *ctx;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);

    const unsigned too_big[] = {SPHNB_PAIRS, SPHNB_LISTS, SPHNB_COUNTS | SPHNB_PAIRS,
                                SPHNB_COUNTS | SPHNB_LISTS,
                                SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS};
    for (size_t k = 0; k < sizeof too_big / sizeof too_big[0]; k++) {
        ca.peak_bytes = ca.live_bytes;
        expect_failure(ctx, &pos, r, too_big[k], SPHNB_ERR_OUTPUT_TOO_LARGE, "dense set");
        /* The output itself was never allocated. */
        if (ca.peak_bytes >= 8 * (size_t)ref.pair_count)
            fail_msg("output limit: %zu bytes were allocated at the peak", ca.peak_bytes);
    }
    /* Counts alone still work, and are right. */
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, &pos, r, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(check_result(res, &ref, SPHNB_COUNTS, "counts under the output limit"), 0);
    /* A sparse search fits within the limit. */
    search_all_flags(ctx, &pos, 1e-4, "sparse under the output limit");
    sphnb_destroy(ctx);
    assert_int_equal(ca.live, 0);

    /* Twice what the pairs need: pairs fit. */
    cfg.output_limit_bytes = 2 * 8 * ref.pair_count;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    assert_int_equal(sphnb_search(ctx, &pos, r, SPHNB_PAIRS, &res), SPHNB_OK);
    assert_int_equal(check_result(res, &ref, SPHNB_PAIRS, "pairs within the limit"), 0);
    sphnb_destroy(ctx);
    assert_int_equal(ca.live, 0);

    /* One byte less than the pairs alone need: no. */
    cfg.output_limit_bytes = 8 * ref.pair_count - 1;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    expect_failure(ctx, &pos, r, SPHNB_PAIRS, SPHNB_ERR_OUTPUT_TOO_LARGE, "1 byte short");
    sphnb_destroy(ctx);
    ref_free(&ref);
    ps_free(&ps);
}

/* ---- allocation failure ---- */

typedef struct alloc_case {
    const char *name;
    int threads;
    unsigned what;
    int kind; /* 0 uniform, 1 huge sparse domain (axis compression), 2 empty */
    int n;
} alloc_case;

static void fill_case(point_set *ps, const alloc_case *c)
{
    ps_init(ps);
    rng g = {36};
    for (int i = 0; i < c->n; i++) {
        if (c->kind == 1) {
            double x = rng_range(&g, 0, 1e9), y = rng_range(&g, 0, 1e9), z = rng_range(&g, 0, 1e9);
            ps_add(ps, x, y, z);
            ps_add(ps, x + 1e-4, y, z);
            i++;
        } else {
            ps_add(ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
        }
    }
}

static void test_allocation_failures(void **state)
{
    (void)state;
    const alloc_case cases[] = {
        {"all outputs, 1 thread", 1, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, 0, 3000},
        {"counts, 1 thread", 1, SPHNB_COUNTS, 0, 3000},
        {"pairs, 2 threads", 2, SPHNB_PAIRS, 0, 6000},
        {"lists, 3 threads", 3, SPHNB_LISTS, 0, 6000},
        {"all, 2 threads", 2, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, 0, 5000},
        {"compressed axes", 2, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, 1, 5000},
        {"empty input", 1, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, 2, 0},
    };
    const double r = 0.05;
    /* Mode 0 fails the k-th allocation only (the library may retry it);
     * mode 1 fails the k-th and every later one. */
    for (int mode = 0; mode < 2; mode++)
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        point_set ps;
        fill_case(&ps, &cases[c]);
        sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
        ref_result ref;
        assert_int_equal(ref_search(&pos, r, &ref), 0);
        int succeeded = 0;
        long k;
        for (k = 1; k <= 2000 && !succeeded; k++) {
            counting_allocator ca;
            counting_allocator_init(&ca, k);
            ca.fail_after = mode;
            sphnb_config cfg;
            sphnb_config_init(&cfg);
            cfg.backend = SPHNB_BACKEND_CPU;
            cfg.threads = cases[c].threads;
            cfg.allocator = counting_allocator_get(&ca);
            sphnb_context *ctx = (sphnb_context *)(uintptr_t)0x10;
            sphnb_status st = sphnb_create(&cfg, &ctx);
            if (st != SPHNB_OK) {
                if (st != SPHNB_ERR_OUT_OF_MEMORY || ctx != NULL || ca.live != 0 ||
                    sphnb_create_error()[0] == '\0')
                    fail_msg("%s, fail_at=%ld: create gave %s, live %ld", cases[c].name, k,
                             sphnb_status_string(st), ca.live);
                continue;
            }
            const sphnb_result *res = POISON;
            st = sphnb_search(ctx, &pos, r, cases[c].what, &res);
            if (st == SPHNB_OK) {
                if (check_result(res, &ref, cases[c].what, cases[c].name))
                    fail_msg("%s, fail_at=%ld: wrong result", cases[c].name, k);
                succeeded = ca.failures == 0;
            } else {
                if (st != SPHNB_ERR_OUT_OF_MEMORY)
                    fail_msg("%s, fail_at=%ld: %s (%s), expected SPHNB_ERR_OUT_OF_MEMORY",
                             cases[c].name, k, sphnb_status_string(st), sphnb_last_error(ctx));
                if (res != NULL) fail_msg("%s, fail_at=%ld: result not NULL", cases[c].name, k);
                if (sphnb_last_error(ctx)[0] == '\0')
                    fail_msg("%s, fail_at=%ld: no message", cases[c].name, k);
                if (ca.failures < 1)
                    fail_msg("%s, fail_at=%ld: failed without an allocation failing",
                             cases[c].name, k);
                /* Beyond what the context caches, nothing is left: reset
                 * returns everything but the context itself. */
                ca.fail_at = 0;
                sphnb_reset(ctx);
                if (ca.live != 1)
                    fail_msg("%s, fail_at=%ld: %ld blocks live after failure + reset",
                             cases[c].name, k, ca.live);
                /* ... and it is still usable. */
                st = sphnb_search(ctx, &pos, r, cases[c].what, &res);
                if (st != SPHNB_OK)
                    fail_msg("%s, fail_at=%ld: search after the failure: %s", cases[c].name, k,
                             sphnb_last_error(ctx));
                if (check_result(res, &ref, cases[c].what, cases[c].name))
                    fail_msg("%s, fail_at=%ld: wrong result after the failure", cases[c].name,
                             k);
            }
            sphnb_destroy(ctx);
            if (ca.live != 0 || ca.bad_frees != 0 || ca.wrong_thread != 0)
                fail_msg("%s, fail_at=%ld: live %ld, bad frees %ld, wrong thread %ld",
                         cases[c].name, k, ca.live, ca.bad_frees, ca.wrong_thread);
        }
        if (!succeeded) fail_msg("%s: never succeeded", cases[c].name);
        print_message("allocation failure (%s): %s: %ld allocations each failed in turn\n",
                      mode ? "k-th and later" : "k-th only", cases[c].name, k - 2);
        ref_free(&ref);
        ps_free(&ps);
    }
}

static void test_allocation_failure_second_search(void **state)
{
    (void)state;
    /* A result from an earlier search, then a failing one: the earlier result
     * is released, nothing leaks, the next search works. */
    point_set a, b;
    small_set(&a, 2000, 37);
    small_set(&b, 3000, 38);
    sphnb_positions pa = ps_positions(&a, SPHNB_FLOAT64), pb = ps_positions(&b, SPHNB_FLOAT32);
    ref_result rb;
    assert_int_equal(ref_search(&pb, 0.06, &rb), 0);
    unsigned all = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
    for (long extra = 1; extra < 200; extra++) {
        counting_allocator ca;
        counting_allocator_init(&ca, 0);
        sphnb_context *ctx = make_context(2, &ca);
        const sphnb_result *res;
        assert_int_equal(sphnb_search(ctx, &pa, 0.06, all, &res), SPHNB_OK);
        ca.fail_at = ca.calls + extra;
        sphnb_status st = sphnb_search(ctx, &pb, 0.06, all, &res);
        int done = ca.failures == 0;
        if (st != SPHNB_OK) {
            assert_int_equal(st, SPHNB_ERR_OUT_OF_MEMORY);
            assert_null(res);
            ca.fail_at = 0;
            assert_int_equal(sphnb_search(ctx, &pb, 0.06, all, &res), SPHNB_OK);
        }
        assert_int_equal(check_result(res, &rb, all, "second search"), 0);
        sphnb_destroy(ctx);
        assert_int_equal(ca.live, 0);
        assert_int_equal(ca.bad_frees, 0);
        if (done) break;
    }
    ref_free(&rb);
    ps_free(&a);
    ps_free(&b);
}

/* ---- progress ---- */

typedef struct progress_log {
    int calls;
    int abort_at; /* call number (1-based) that returns non-zero; 0 = never */
    sphnb_phase phase[64];
    double fraction[64];
    int wrong_thread;
    pthread_t owner;
} progress_log;

static int progress_cb(sphnb_phase phase, double fraction, void *user)
{
    progress_log *log = user;
    if (!pthread_equal(pthread_self(), log->owner)) log->wrong_thread++;
    if (log->calls < 64) {
        log->phase[log->calls] = phase;
        log->fraction[log->calls] = fraction;
    }
    log->calls++;
    return log->abort_at && log->calls == log->abort_at;
}

static sphnb_context *progress_context(int threads, progress_log *log, counting_allocator *ca)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = threads;
    cfg.progress = progress_cb;
    cfg.progress_user = log;
    cfg.allocator = counting_allocator_get(ca);
    sphnb_context *ctx;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    return ctx;
}

static void test_progress_abort(void **state)
{
    (void)state;
    const int sizes[] = {2000, 70000};
    const int threads[] = {1, 3};
    const unsigned all = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
    for (int s = 0; s < 2; s++) {
        point_set ps;
        small_set(&ps, sizes[s], 39);
        sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
        const double r = s ? 0.03 : 0.08;
        ref_result ref;
        assert_int_equal(ref_search(&pos, r, &ref), 0);

        /* A callback that never aborts: sane calls, correct result. */
        progress_log log;
        memset(&log, 0, sizeof log);
        log.owner = pthread_self();
        counting_allocator ca;
        counting_allocator_init(&ca, 0);
        sphnb_context *ctx = progress_context(threads[s], &log, &ca);
        const sphnb_result *res;
        assert_int_equal(sphnb_search(ctx, &pos, r, all, &res), SPHNB_OK);
        assert_int_equal(check_result(res, &ref, all, "with progress"), 0);
        assert_true(log.calls >= 2);
        assert_int_equal(log.wrong_thread, 0);
        for (int k = 0; k < log.calls && k < 64; k++) {
            assert_true(log.phase[k] >= SPHNB_PHASE_VALIDATE && log.phase[k] < SPHNB_PHASE_COUNT_OF);
            assert_true(log.fraction[k] >= 0.0 && log.fraction[k] <= 1.0);
            if (k) assert_true(log.phase[k] >= log.phase[k - 1]); /* phases in order */
        }
        int total_calls = log.calls;
        sphnb_destroy(ctx);

        /* Abort at every call in turn. */
        for (int k = 1; k <= total_calls; k++) {
            memset(&log, 0, sizeof log);
            log.owner = pthread_self();
            log.abort_at = k;
            counting_allocator_init(&ca, 0);
            ctx = progress_context(threads[s], &log, &ca);
            char label[64];
            snprintf(label, sizeof label, "abort at progress call %d of %d", k, total_calls);
            expect_failure(ctx, &pos, r, all, SPHNB_ERR_ABORTED, label);
            assert_int_equal(log.calls, k); /* no call after the abort */
            /* Usable afterwards. */
            log.abort_at = 0;
            assert_int_equal(sphnb_search(ctx, &pos, r, SPHNB_COUNTS, &res), SPHNB_OK);
            assert_int_equal(check_result(res, &ref, SPHNB_COUNTS, "after abort"), 0);
            sphnb_reset(ctx); /* drops the result and the reuse cache */
            assert_int_equal(ca.live, 1);
            sphnb_destroy(ctx);
            assert_int_equal(ca.live, 0);
        }
        ref_free(&ref);
        ps_free(&ps);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_status_strings),
        cmocka_unit_test(test_names_and_version),
        cmocka_unit_test(test_config_and_create),
        cmocka_unit_test(test_destroy_null),
        cmocka_unit_test(test_invalid_arguments),
        cmocka_unit_test(test_nonfinite_positions),
        cmocka_unit_test(test_invalid_radius),
        cmocka_unit_test(test_too_many_points),
        cmocka_unit_test(test_output_limit),
        cmocka_unit_test(test_allocation_failures),
        cmocka_unit_test(test_allocation_failure_second_search),
        cmocka_unit_test(test_progress_abort),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
