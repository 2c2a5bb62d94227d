/*
 * Periodic boxes (sphnb_set_periodic_box) against the brute force over every
 * image (ref_search_periodic): fully periodic cubes, one and two periodic
 * axes, boxes far from the origin, a box exactly 2r long, points on both
 * faces, a lattice whose pairs sit exactly at r across the faces, float32
 * and float64, sets and masks, sorted and any order, a pair sink, several
 * threads, shifted-and-wrapped inputs; and the errors of bad boxes.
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

/* Every flag combination against the periodic brute force. */
static void check_periodic(sphnb_context *ctx, point_set *ps, sphnb_scalar type, double r,
                           const double box[6], unsigned axes, const char *name)
{
    char label[200];
    sphnb_positions pos = ps_positions(ps, type);
    snprintf(label, sizeof label, "%s, %s, r=%.17g, axes=%u", name,
             type == SPHNB_FLOAT32 ? "float32" : "float64", r, axes);
    assert_int_equal(sphnb_set_periodic_box(ctx, box, axes), SPHNB_OK);
    ref_result ref;
    assert_int_equal(ref_search_periodic(&pos, r, box, axes, &ref), 0);
    search_all_flags_ref(ctx, &pos, r, &ref, label);
    ref_free(&ref);
    assert_int_equal(sphnb_set_periodic_box(ctx, NULL, 0), SPHNB_OK);
}

/* Points that are floats exactly, so both scalar types search the same. */
static void add_float_point(point_set *ps, double x, double y, double z)
{
    ps_add(ps, (double)(float)x, (double)(float)y, (double)(float)z);
}

static void uniform_box(point_set *ps, size_t n, const double box[6], uint64_t seed)
{
    rng g = {seed};
    for (size_t i = 0; i < n; i++) {
        double p[3];
        for (int a = 0; a < 3; a++) {
            p[a] = rng_range(&g, box[2 * a], box[2 * a + 1]);
            float f = (float)p[a]; /* stay inside after rounding to float */
            if (f > box[2 * a + 1]) f = nextafterf(f, -INFINITY);
            if (f < box[2 * a]) f = nextafterf(f, INFINITY);
            p[a] = f;
        }
        ps_add(ps, p[0], p[1], p[2]);
    }
}

static void test_cube_fully_periodic(void **state)
{
    const double box[6] = {0, 1, 0, 1, 0, 1};
    point_set ps;
    ps_init(&ps);
    uniform_box(&ps, 3000, box, 11);
    /* ~40 neighbours; and radii with 3, 4 and many cells a side */
    const double radii[] = {0.147, 0.3, 0.24, 0.05};
    for (size_t k = 0; k < sizeof radii / sizeof *radii; k++) {
        check_periodic(*state, &ps, SPHNB_FLOAT64, radii[k], box, 7, "cube");
        check_periodic(*state, &ps, SPHNB_FLOAT32, radii[k], box, 7, "cube");
    }
    ps_free(&ps);
}

static void test_some_axes_periodic(void **state)
{
    const double box[6] = {-2, 3, 0, 1.5, 1, 2.25};
    point_set ps;
    ps_init(&ps);
    uniform_box(&ps, 2500, box, 12);
    for (unsigned axes = 1; axes < 8; axes++) {
        check_periodic(*state, &ps, SPHNB_FLOAT64, 0.18, box, axes, "box, some axes");
        check_periodic(*state, &ps, SPHNB_FLOAT32, 0.18, box, axes, "box, some axes");
    }
    ps_free(&ps);
}

/* A channel periodic in x (open in y, z) and a sheet periodic in x and y. */
static void test_channel_and_sheet(void **state)
{
    point_set ps;
    ps_init(&ps);
    rng g = {13};
    const double channel[6] = {0, 4, 0, 1, 0, 1};
    for (int i = 0; i < 2500; i++)
        add_float_point(&ps, rng_range(&g, 0, 4), rng_range(&g, 0, 1), rng_range(&g, 0, 1));
    check_periodic(*state, &ps, SPHNB_FLOAT64, 0.15, channel, SPHNB_PERIODIC_X, "channel");
    check_periodic(*state, &ps, SPHNB_FLOAT32, 0.15, channel, SPHNB_PERIODIC_X, "channel");
    ps_free(&ps);
    ps_init(&ps);
    const double sheet[6] = {0, 1, 0, 1, NAN, NAN}; /* bounds of open axes are ignored */
    for (int i = 0; i < 2500; i++)
        add_float_point(&ps, rng_uniform(&g), rng_uniform(&g), 0.5);
    check_periodic(*state, &ps, SPHNB_FLOAT64, 0.04, sheet, SPHNB_PERIODIC_X | SPHNB_PERIODIC_Y,
                   "sheet");
    check_periodic(*state, &ps, SPHNB_FLOAT32, 0.04, sheet, SPHNB_PERIODIC_X | SPHNB_PERIODIC_Y,
                   "sheet");
    ps_free(&ps);
}

static void test_far_from_origin(void **state)
{
    const double box[6] = {1e6, 1e6 + 1, -1e6 - 2, -1e6, 1e6, 1e6 + 0.5};
    point_set ps;
    ps_init(&ps);
    rng g = {14};
    for (int i = 0; i < 2500; i++)
        ps_add(&ps, rng_range(&g, box[0], box[1]), rng_range(&g, box[2], box[3]),
               rng_range(&g, box[4], box[5]));
    check_periodic(*state, &ps, SPHNB_FLOAT64, 0.1, box, 7, "offset 1e6");
    check_periodic(*state, &ps, SPHNB_FLOAT64, 0.1, box, SPHNB_PERIODIC_Y, "offset 1e6");
    ps_free(&ps);
}

/* L = 2r exactly on every axis (and on one): a pair may be within r through
 * two images (x_i - x_j = r), and counts once. */
static void test_box_exactly_2r(void **state)
{
    const double box[6] = {0, 1, 0, 1, 0, 1};
    point_set ps;
    ps_init(&ps);
    rng g = {15};
    for (int i = 0; i < 400; i++)
        add_float_point(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    /* lattice points at 0, 0.5 and 1: pairs exactly at r both ways */
    for (int i = 0; i <= 2; i++)
        for (int j = 0; j <= 2; j++) ps_add(&ps, 0.5 * i, 0.5 * j, 0.25);
    check_periodic(*state, &ps, SPHNB_FLOAT64, 0.5, box, 7, "L = 2r");
    check_periodic(*state, &ps, SPHNB_FLOAT32, 0.5, box, 7, "L = 2r");
    check_periodic(*state, &ps, SPHNB_FLOAT64, 0.5, box, SPHNB_PERIODIC_Z, "L = 2r, z");
    const double mixed[6] = {0, 1, 0, 4, 0, 4}; /* x 2r long, y and z many cells */
    check_periodic(*state, &ps, SPHNB_FLOAT64, 0.5, mixed, 7, "L = 2r along x only");
    check_periodic(*state, &ps, SPHNB_FLOAT32, 0.5, mixed, 7, "L = 2r along x only");
    ps_free(&ps);
}

/* x == min and x == max are the same place: distance 0, neighbours. */
static void test_points_on_both_faces(void **state)
{
    sphnb_context *ctx = *state;
    const double box[6] = {0, 1, 0, 1, 0, 1};
    point_set ps;
    ps_init(&ps);
    ps_add(&ps, 0.0, 0.5, 0.5);
    ps_add(&ps, 1.0, 0.5, 0.5);
    ps_add(&ps, 0.5, 0.0, 0.0);
    ps_add(&ps, 0.5, 1.0, 1.0);
    ps_add(&ps, 0.0, 0.0, 0.0);
    ps_add(&ps, 1.0, 1.0, 1.0);
    rng g = {16};
    for (int i = 0; i < 300; i++) {
        double f[3];
        for (int a = 0; a < 3; a++) f[a] = rng_uniform(&g) < 0.3 ? (rng_uniform(&g) < 0.5 ? 0 : 1)
                                                                  : rng_uniform(&g);
        ps_add(&ps, f[0], f[1], f[2]);
    }
    check_periodic(ctx, &ps, SPHNB_FLOAT64, 0.1, box, 7, "both faces");
    check_periodic(ctx, &ps, SPHNB_FLOAT32, 0.1, box, 7, "both faces");
    /* the first two are the same place */
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    assert_int_equal(sphnb_set_periodic_box(ctx, box, SPHNB_PERIODIC_X), SPHNB_OK);
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, &pos, 0.01, SPHNB_PAIRS | SPHNB_SORTED, &res), SPHNB_OK);
    assert_true(res->pair_count >= 1);
    assert_int_equal(res->pairs[0], 0);
    assert_int_equal(res->pairs[1], 1);
    assert_int_equal(sphnb_set_periodic_box(ctx, NULL, 0), SPHNB_OK);
    ps_free(&ps);
}

/* An exact lattice of spacing 1 in [0, 10): every neighbour at exactly r,
 * the pairs across the faces included (9 - 0 - 10 = -1). */
static void test_lattice_exactly_at_r(void **state)
{
    const double box[6] = {0, 10, 0, 10, 0, 6};
    point_set ps;
    ps_init(&ps);
    for (int i = 0; i < 10; i++)
        for (int j = 0; j < 10; j++)
            for (int k = 0; k < 6; k++) ps_add(&ps, i, j, k);
    check_periodic(*state, &ps, SPHNB_FLOAT64, 1.0, box, 7, "lattice at r");
    check_periodic(*state, &ps, SPHNB_FLOAT32, 1.0, box, 7, "lattice at r");
    check_periodic(*state, &ps, SPHNB_FLOAT64, sqrt(2.0), box, 7, "lattice at sqrt 2");
    check_periodic(*state, &ps, SPHNB_FLOAT64, 1.0, box, 5, "lattice at r, x z");
    /* every particle has its 6 axis neighbours, the faces wrapped */
    sphnb_context *ctx = *state;
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    assert_int_equal(sphnb_set_periodic_box(ctx, box, 7), SPHNB_OK);
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, &pos, 1.0, SPHNB_COUNTS, &res), SPHNB_OK);
    for (size_t i = 0; i < ps.n; i++) assert_int_equal(res->counts[i], 6);
    assert_int_equal(sphnb_set_periodic_box(ctx, NULL, 0), SPHNB_OK);
    ps_free(&ps);
}

/* A radius tiny against the box: periodic axes capped at PERIODIC_CELLS_MAX
 * cells (wider cells, still exact), and an open axis so wide that its cells
 * are rank-compressed beside the periodic ones. */
static void test_huge_boxes(void **state)
{
    point_set ps;
    ps_init(&ps);
    rng g = {23};
    const double box[6] = {0, 1, 0, 1, 0, 1};
    for (int i = 0; i < 1500; i++) {
        double x = rng_uniform(&g), y = rng_uniform(&g), z = rng_uniform(&g);
        ps_add(&ps, x, y, z);
        ps_add(&ps, x + 3e-7 > 1 ? x - 3e-7 : x + 3e-7, y, z); /* a close partner */
    }
    ps_add(&ps, 0.0, 0.5, 0.5);
    ps_add(&ps, 1.0 - 1e-7, 0.5, 0.5); /* across the x face, 1e-7 apart */
    check_periodic(*state, &ps, SPHNB_FLOAT64, 4e-7, box, 7, "tiny radius");
    ps_free(&ps);
    ps_init(&ps);
    const double wide[6] = {0, 1, NAN, NAN, 0, 1}; /* y open, 1e15 wide */
    for (int i = 0; i < 1500; i++) {
        double x = rng_uniform(&g), y = rng_range(&g, -1e15, 1e15), z = rng_uniform(&g);
        ps_add(&ps, x, y, z);
        ps_add(&ps, x < 0.5 ? 1.0 - x * 1e-6 : x, y + 0.5, z); /* partners, some across x */
    }
    check_periodic(*state, &ps, SPHNB_FLOAT64, 0.5, wide, SPHNB_PERIODIC_X | SPHNB_PERIODIC_Z,
                   "wide open y");
    check_periodic(*state, &ps, SPHNB_FLOAT64, 1e-3, wide, SPHNB_PERIODIC_X, "wide open y, x");
    ps_free(&ps);
}

/* Thread counts give the same exact answer (N above the single-thread
 * threshold). */
static void test_threads(void **state)
{
    (void)state;
    const double box[6] = {0, 1, 0, 1, 0, 1};
    point_set ps;
    ps_init(&ps);
    uniform_box(&ps, 6000, box, 17);
    for (int threads = 1; threads <= 3; threads++) {
        sphnb_context *ctx = make_context(threads, NULL);
        char name[64];
        snprintf(name, sizeof name, "threads=%d", threads);
        check_periodic(ctx, &ps, SPHNB_FLOAT32, 0.12, box, 7, name);
        sphnb_destroy(ctx);
    }
    ps_free(&ps);
}

/* Shifting every point by a vector and wrapping it back into the box (in
 * double) gives the reference of the wrapped coordinates. */
static void test_shift_and_wrap(void **state)
{
    const double box[6] = {0, 2, -1, 1, 0, 1.5};
    const double len[3] = {2, 2, 1.5};
    point_set ps, moved;
    ps_init(&ps);
    ps_init(&moved);
    uniform_box(&ps, 2500, box, 18);
    const double shifts[3][3] = {{0.3, -0.7, 1.1}, {1.999, 0.001, -1.4999}, {-0.25, 1.75, 0.5}};
    for (int v = 0; v < 3; v++) {
        ps_free(&moved);
        ps_init(&moved);
        for (size_t i = 0; i < ps.n; i++) {
            double p[3];
            for (int a = 0; a < 3; a++) {
                p[a] = ps.xyz[3 * i + a] + shifts[v][a];
                if (p[a] > box[2 * a + 1]) p[a] -= len[a];
                if (p[a] < box[2 * a]) p[a] += len[a];
                if (p[a] > box[2 * a + 1]) p[a] = box[2 * a + 1]; /* rounding at the face */
                if (p[a] < box[2 * a]) p[a] = box[2 * a];
            }
            ps_add(&moved, p[0], p[1], p[2]);
        }
        check_periodic(*state, &moved, SPHNB_FLOAT64, 0.13, box, 7, "shifted and wrapped");
    }
    ps_free(&ps);
    ps_free(&moved);
}

/* Two sets, boundary-boundary off, masks: counts and pairs against a
 * filtered brute force. */
static void test_sets_and_masks(void **state)
{
    sphnb_context *ctx = *state;
    const double box[6] = {0, 1, 0, 1, 0, 1};
    point_set a, b;
    ps_init(&a);
    ps_init(&b);
    uniform_box(&a, 1500, box, 19);
    uniform_box(&b, 800, box, 20);
    uint8_t *mask = malloc(b.n);
    for (size_t i = 0; i < b.n; i++) mask[i] = (uint8_t)(i % 4); /* every role combination */
    const uint8_t active[4] = {1, 1, 1, 0};
    const double r = 0.12;
    for (int type = 0; type < 2; type++) {
        sphnb_scalar st = type ? SPHNB_FLOAT32 : SPHNB_FLOAT64;
        sphnb_point_set sets[2] = {{ps_positions(&a, st), NULL}, {ps_positions(&b, st), mask}};
        assert_int_equal(sphnb_set_periodic_box(ctx, box, 7), SPHNB_OK);
        for (int order = 0; order < 2; order++) {
            unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | (order ? 0u : SPHNB_SORTED);
            const sphnb_result *res;
            assert_int_equal(sphnb_search_sets(ctx, sets, 2, active, r, what, &res), SPHNB_OK);
            size_t n = a.n + b.n;
            uint32_t *counts = calloc(n, sizeof *counts);
            uint64_t pairs = 0;
            for (size_t i = 0; i < n; i++)
                for (size_t j = i + 1; j < n; j++) {
                    int si = i >= a.n, sj = j >= a.n;
                    const double *pi = si ? b.xyz + 3 * (i - a.n) : a.xyz + 3 * i;
                    const double *pj = sj ? b.xyz + 3 * (j - a.n) : a.xyz + 3 * j;
                    unsigned mi = si ? mask[i - a.n] : 3u, mj = sj ? mask[j - a.n] : 3u;
                    int ij = active[si * 2 + sj] && (mi & 1u) && (mj & 2u);
                    int ji = active[sj * 2 + si] && (mj & 1u) && (mi & 2u);
                    if (!(ij || ji)) continue;
                    if (!ref_is_periodic_neighbour(pi, pj, r, box, 7)) continue;
                    counts[i] += (uint32_t)ij;
                    counts[j] += (uint32_t)ji;
                    pairs++;
                }
            assert_int_equal(res->pair_count, pairs);
            for (size_t i = 0; i < n; i++) assert_int_equal(res->counts[i], counts[i]);
            free(counts);
        }
        assert_int_equal(sphnb_set_periodic_box(ctx, NULL, 0), SPHNB_OK);
    }
    free(mask);
    ps_free(&a);
    ps_free(&b);
}

typedef struct collected {
    uint32_t *v;
    size_t len, cap;
} collected;

static int collect(const uint32_t *pairs, size_t count, void *user)
{
    collected *c = user;
    if (c->len + 2 * count > c->cap) {
        c->cap = 2 * (c->len + 2 * count);
        c->v = realloc(c->v, c->cap * sizeof *c->v);
    }
    memcpy(c->v + c->len, pairs, 2 * count * sizeof *pairs);
    c->len += 2 * count;
    return 0;
}

static int cmp_pair(const void *x, const void *y)
{
    const uint32_t *a = x, *b = y;
    if (a[0] != b[0]) return a[0] < b[0] ? -1 : 1;
    return (a[1] > b[1]) - (a[1] < b[1]);
}

/* A pair sink, sorted and in any order (the one-pass count-and-stream). */
static void test_pair_sink(void **state)
{
    (void)state;
    const double box[6] = {0, 1, 0, 1, 0, 1};
    point_set ps;
    ps_init(&ps);
    uniform_box(&ps, 5000, box, 21);
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT32);
    ref_result ref;
    const double r = 0.1;
    assert_int_equal(ref_search_periodic(&pos, r, box, 7, &ref), 0);
    sphnb_context *ctx = make_context(2, NULL);
    assert_int_equal(sphnb_set_periodic_box(ctx, box, 7), SPHNB_OK);
    for (int order = 0; order < 2; order++) {
        collected c = {0};
        sphnb_set_pair_sink(ctx, collect, &c);
        const sphnb_result *res;
        unsigned what = SPHNB_PAIRS | (order ? 0u : SPHNB_SORTED);
        assert_int_equal(sphnb_search(ctx, &pos, r, what, &res), SPHNB_OK);
        assert_int_equal(res->pair_count, ref.pair_count);
        assert_int_equal(c.len, 2 * ref.pair_count);
        if (order) qsort(c.v, c.len / 2, 2 * sizeof *c.v, cmp_pair);
        size_t k = 0;
        for (size_t i = 0; i < ref.n; i++)
            for (uint64_t e = ref.offsets[i]; e < ref.offsets[i + 1]; e++) {
                if (ref.indices[e] <= i) continue;
                assert_int_equal(c.v[k], i);
                assert_int_equal(c.v[k + 1], ref.indices[e]);
                k += 2;
            }
        free(c.v);
        sphnb_set_pair_sink(ctx, NULL, NULL);
    }
    sphnb_destroy(ctx);
    ref_free(&ref);
    ps_free(&ps);
}

/* A context with a skin and a plain one kept across steps search periodic
 * boxes exactly; the skin serves across steps in which particles cross the
 * faces (wrapped back into the box: a small move by the nearest image). */
static void test_skin_and_reuse(void **state)
{
    (void)state;
    const double box[6] = {0, 1, 0, 1, 0, 1};
    point_set ps;
    ps_init(&ps);
    uniform_box(&ps, 3000, box, 22);
    for (int mode = 0; mode < 2; mode++) {
        sphnb_config cfg;
        sphnb_config_init(&cfg);
        if (!mode) cfg.skin = 0.2;
        sphnb_context *ctx;
        assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
        for (int step = 0; step < 3; step++) {
            for (size_t i = 0; i < ps.n; i++) { /* a small move, wrapped */
                double *x = &ps.xyz[3 * i];
                *x += 0.004;
                if (*x > 1.0) *x -= 1.0;
            }
            assert_int_equal(sphnb_set_periodic_box(ctx, box, 7), SPHNB_OK);
            sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
            const sphnb_result *res;
            /* the skin measures by the nearest image: the particles that
             * crossed the x faces moved 0.004 too, and the kept rows serve */
            assert_int_equal(sphnb_search(ctx, &pos, 0.1, SPHNB_PAIRS, &res),
                             SPHNB_OK);
            if (!mode && step > 0) {
                assert_int_equal(res->skin_reused, 1);
                /* at least this step's move, at most the moves since the rows were kept */
                if (!(res->skin_displacement > 0.0039 && res->skin_displacement < 0.0041 * step))
                    fail_msg("displacement %.17g", res->skin_displacement);
            }
            if (mode) assert_int_equal(res->skin_reused, 0);
            assert_int_equal(sphnb_set_periodic_box(ctx, NULL, 0), SPHNB_OK);
            /* every mode against the brute force, the skin's retests included */
            check_periodic(ctx, &ps, SPHNB_FLOAT64, 0.1, box, 7, mode ? "kept context" : "skin");
        }
        sphnb_destroy(ctx);
    }
    ps_free(&ps);
}

static void expect_error(sphnb_context *ctx, sphnb_status got, sphnb_status want,
                         const char *fragment)
{
    if (got != want || !strstr(sphnb_last_error(ctx), fragment))
        fail_msg("expected %s with \"%s\", got %s: \"%s\"", sphnb_status_string(want), fragment,
                 sphnb_status_string(got), sphnb_last_error(ctx));
}

static void test_bad_boxes(void **state)
{
    sphnb_context *ctx = *state;
    const double good[6] = {0, 1, 0, 1, 0, 1};
    double box[6];
    memcpy(box, good, sizeof box);
    box[2] = NAN;
    expect_error(ctx, sphnb_set_periodic_box(ctx, box, SPHNB_PERIODIC_Y),
                 SPHNB_ERR_INVALID_ARGUMENT, "must be finite");
    box[2] = 0;
    box[5] = INFINITY;
    expect_error(ctx, sphnb_set_periodic_box(ctx, box, 7), SPHNB_ERR_INVALID_ARGUMENT,
                 "must be finite");
    /* an open axis's bounds are not looked at */
    assert_int_equal(sphnb_set_periodic_box(ctx, box, 3), SPHNB_OK);
    memcpy(box, good, sizeof box);
    box[1] = 0;
    expect_error(ctx, sphnb_set_periodic_box(ctx, box, 1), SPHNB_ERR_INVALID_ARGUMENT,
                 "must be greater than");
    box[1] = -1;
    expect_error(ctx, sphnb_set_periodic_box(ctx, box, 1), SPHNB_ERR_INVALID_ARGUMENT,
                 "must be greater than");
    expect_error(ctx, sphnb_set_periodic_box(ctx, good, 8), SPHNB_ERR_INVALID_ARGUMENT,
                 "SPHNB_PERIODIC_X");
    expect_error(ctx, sphnb_set_periodic_box(ctx, NULL, 1), SPHNB_ERR_INVALID_ARGUMENT,
                 "NULL");

    double pts[3 * 3] = {0.5, 0.5, 0.5, 0.2, 0.2, 0.2, 0.9, 1.0000001, 0.1};
    sphnb_positions pos = {pts, 3, SPHNB_FLOAT64, 0};
    const sphnb_result *res;
    assert_int_equal(sphnb_set_periodic_box(ctx, good, 7), SPHNB_OK);
    expect_error(ctx, sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS, &res),
                 SPHNB_ERR_INVALID_ARGUMENT, "positions[2].y");
    assert_null(res);
    pts[7] = 1.0;
    assert_int_equal(sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS, &res), SPHNB_OK);
    expect_error(ctx, sphnb_search(ctx, &pos, 0.5000001, SPHNB_COUNTS, &res),
                 SPHNB_ERR_INVALID_RADIUS, "several images");
    assert_int_equal(sphnb_search(ctx, &pos, 0.5, SPHNB_COUNTS, &res), SPHNB_OK);
    /* open along y: the point may lie anywhere there */
    pts[7] = 7.0;
    assert_int_equal(sphnb_set_periodic_box(ctx, good, 5), SPHNB_OK);
    assert_int_equal(sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS, &res), SPHNB_OK);
    /* sets name the set */
    assert_int_equal(sphnb_set_periodic_box(ctx, good, 7), SPHNB_OK);
    sphnb_point_set sets[2] = {{{pts, 2, SPHNB_FLOAT64, 0}, NULL}, {{pts + 6, 1, SPHNB_FLOAT64, 0}, NULL}};
    expect_error(ctx, sphnb_search_sets(ctx, sets, 2, NULL, 0.1, SPHNB_COUNTS, &res),
                 SPHNB_ERR_INVALID_ARGUMENT, "sets[1].positions[0].y");
    assert_int_equal(sphnb_set_periodic_box(ctx, NULL, 0), SPHNB_OK);
    assert_int_equal(sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS, &res), SPHNB_OK);
}

/* The GLSL backend refuses a box; AUTO runs it on the CPU. */
static void test_backends(void **state)
{
    (void)state;
    const double box[6] = {0, 1, 0, 1, 0, 1};
    double pts[6] = {0.05, 0.5, 0.5, 0.95, 0.5, 0.5};
    sphnb_positions pos = {pts, 2, SPHNB_FLOAT64, 0};
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    sphnb_context *ctx;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    assert_int_equal(sphnb_set_periodic_box(ctx, box, 1), SPHNB_OK);
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, &pos, 0.2, SPHNB_PAIRS, &res), SPHNB_OK);
    assert_int_equal(res->backend, SPHNB_BACKEND_CPU);
    assert_int_equal(res->pair_count, 1);
    sphnb_destroy(ctx);
    if (!sphnb_backend_compiled(SPHNB_BACKEND_GLSL)) return;
    cfg.backend = SPHNB_BACKEND_GLSL;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) return; /* no EGL here */
    /* GLSL by name: through the images of the particles near the faces
     * (tests/glsl covers every mode against the CPU) */
    assert_int_equal(sphnb_set_periodic_box(ctx, box, 1), SPHNB_OK);
    assert_int_equal(sphnb_search(ctx, &pos, 0.2, SPHNB_PAIRS | SPHNB_PAIR_IMAGES, &res), SPHNB_OK);
    assert_int_equal(res->backend, SPHNB_BACKEND_GLSL);
    assert_int_equal(res->pair_count, 1);
    assert_int_equal(SPHNB_PAIR_IMAGE_K(res->pair_images[0], 0), 1); /* 0.05 - 0.95 + 1 */
    assert_non_null(strstr(res->backend_reason, "images"));
    sphnb_destroy(ctx);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_cube_fully_periodic),
        cmocka_unit_test(test_some_axes_periodic),
        cmocka_unit_test(test_channel_and_sheet),
        cmocka_unit_test(test_far_from_origin),
        cmocka_unit_test(test_box_exactly_2r),
        cmocka_unit_test(test_points_on_both_faces),
        cmocka_unit_test(test_lattice_exactly_at_r),
        cmocka_unit_test(test_huge_boxes),
        cmocka_unit_test(test_threads),
        cmocka_unit_test(test_shift_and_wrap),
        cmocka_unit_test(test_sets_and_masks),
        cmocka_unit_test(test_pair_sink),
        cmocka_unit_test(test_skin_and_reuse),
        cmocka_unit_test(test_bad_boxes),
        cmocka_unit_test(test_backends),
    };
    return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
