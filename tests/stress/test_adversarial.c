/*
 * Adversarial geometry on the CPU and the GLSL backend (GLSL sets small), each
 * checked against the double-precision brute force:
 *
 *   one_cell        all N particles in one cell: N^2 pairs. Under a small
 *                   output limit pairs and lists fail with
 *                   SPHNB_ERR_OUTPUT_TOO_LARGE and a message with the size,
 *                   counts alone still work; both through the "every pair is
 *                   within r" front end and through the backend's grid.
 *   ties            pairs at exactly r along axes and along integer
 *                   diagonals (3,4,0), (1,2,2), (2,3,6), (1,4,8), (4,4,7)
 *                   scaled by powers of two and offset by 1e6; r, and the
 *                   doubles either side of r.
 *   cell_boundaries points exactly on the grid's cell boundaries (k * h as
 *                   reported by cell_size), one ulp either side, and at k * r.
 *   denormals       coordinates and radii in the subnormal range (r*r = 0:
 *                   every pair whose d2 underflows is a neighbour).
 *   far_clusters    two clusters 1e12 apart (and +-1e12) with r = 2^-11.
 *   radius_extremes r = 1e-30 and r = 1e30.
 *   lines           1D lines along x, y, z and a diagonal, far from the origin.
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

/* GLSL contexts with an output limit are not shared: made here. */
static sphnb_context *limited_context(sphnb_backend be, uint64_t limit)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = be;
    cfg.output_limit_bytes = limit;
    sphnb_context *ctx = NULL;
    sphnb_status st = sphnb_create(&cfg, &ctx);
    if (st != SPHNB_OK && be == SPHNB_BACKEND_GLSL) {
        print_message("skipped: GLSL backend unavailable (%s)\n", sphnb_create_error());
        skip();
    }
    assert_int_equal(st, SPHNB_OK);
    return ctx;
}

static void cube(point_set *ps, size_t n, double lo, double side, uint64_t seed)
{
    rng g = {seed};
    ps_init(ps);
    for (size_t i = 0; i < n; i++)
        ps_add(ps, lo + side * rng_uniform(&g), lo + side * rng_uniform(&g),
               lo + side * rng_uniform(&g));
}

/* ---- all particles in one cell ---- */

static void expect_too_large(sphnb_context *ctx, const sphnb_positions *pos, double r,
                             unsigned what, const char *label)
{
    const sphnb_result *res = (const sphnb_result *)1;
    sphnb_status st = sphnb_search(ctx, pos, r, what, &res);
    if (st != SPHNB_ERR_OUTPUT_TOO_LARGE)
        fail_msg("%s: %s (%s), expected SPHNB_ERR_OUTPUT_TOO_LARGE", label,
                 sphnb_status_string(st), sphnb_last_error(ctx));
    assert_null(res);
    const char *msg = sphnb_last_error(ctx);
    if (!strstr(msg, "would need") || !strstr(msg, "output limit") || !strstr(msg, "counts only"))
        fail_msg("%s: unclear message \"%s\"", label, msg);
    print_message("%s: %s\n", label, msg);
}

static void one_cell(void **state)
{
    sphnb_backend be = backend_of(state);
    int glsl = stress_is_glsl(state);
    sphnb_context *ctx = limited_context(be, (uint64_t)16 << 20); /* 16 MiB */
    const double r = 1.0;
    for (int through_grid = 0; through_grid < 2; through_grid++) {
        /* side 0.5 r: the box is within r (front end); 0.9 r: one grid cell,
         * the box diagonal 1.56 r, so the backend decides every pair. */
        size_t n = glsl ? 4000 : (through_grid ? 6000 : 30000);
        point_set ps;
        cube(&ps, n, 3.0, through_grid ? 0.9 * r : 0.5 * r, 71 + through_grid);
        sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
        char label[96];
        snprintf(label, sizeof label, "%zu particles in one cell (%s)", n,
                 through_grid ? "grid" : "box within r");
        expect_too_large(ctx, &pos, r, SPHNB_PAIRS, label);
        expect_too_large(ctx, &pos, r, SPHNB_LISTS, label);
        expect_too_large(ctx, &pos, r, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, label);
        if (!through_grid) {
            /* every pair: no brute force needed (its lists would be N^2) */
            const sphnb_result *res = stress_search(ctx, be, &pos, r, SPHNB_COUNTS, label);
            assert_int_equal(res->pair_count, (uint64_t)n * (n - 1) / 2);
            for (size_t i = 0; i < n; i++) assert_int_equal(res->counts[i], n - 1);
        } else {
            uint64_t pairs = stress_check(ctx, be, &pos, r, SPHNB_COUNTS, label);
            assert_true(pairs > (uint64_t)n * (n - 1) / 4); /* most pairs */
            const sphnb_result *res = stress_search(ctx, be, &pos, r, SPHNB_COUNTS, label);
            /* CPU cells are >= r; GLSL may use cells of r/2 (5^3 stencil) */
            if (!(res->cell_size >= (be == SPHNB_BACKEND_CPU ? r : 0.5 * r)))
                fail_msg("%s: cell_size %.17g < r = %g (%s backend, %s)", label, res->cell_size, r,
                         sphnb_backend_name(res->backend), res->backend_reason);
        }
        /* float input too */
        sphnb_positions pos32 = ps_positions(&ps, SPHNB_FLOAT32);
        expect_too_large(ctx, &pos32, r, SPHNB_PAIRS, label);
        if (through_grid) stress_check(ctx, be, &pos32, r, SPHNB_COUNTS, label);
        ps_free(&ps);
    }
    /* the context still gives pairs for what fits */
    point_set small;
    cube(&small, 700, -1.0, 0.9 * r, 73);
    sphnb_positions pos = ps_positions(&small, SPHNB_FLOAT64);
    stress_check(ctx, be, &pos, r, ALL_OUTPUTS, "one cell, fits the limit");
    ps_free(&small);
    sphnb_destroy(ctx);
}

/* ---- ties at exactly r ---- */

static const int diag[][4] = { /* r, v: |v| = r exactly in integers */
    {1, 1, 0, 0}, {5, 3, 4, 0}, {3, 1, 2, 2}, {7, 2, 3, 6}, {9, 1, 4, 8}, {9, 4, 4, 7},
};

/* Centre points on a coarse grid, each with every signed permutation of v. */
static size_t tie_set(point_set *ps, const int *v, double scale, double offset, int centres)
{
    static const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    ps_init(ps);
    size_t per_centre = 0;
    for (int c = 0; c < centres; c++) {
        double cx = offset + 40.0 * v[0] * scale * c, cy = offset, cz = offset - 40.0 * scale * c;
        ps_add(ps, cx, cy, cz);
        size_t before = ps->n;
        for (int p = 0; p < 6; p++)
            for (int s = 0; s < 8; s++) {
                double d[3];
                for (int a = 0; a < 3; a++) d[a] = v[1 + perms[p][a]] * ((s >> a) & 1 ? -1 : 1);
                int dup = 0; /* zero components and repeated values give duplicates */
                for (size_t q = before; q < ps->n; q++)
                    if (ps->xyz[3 * q] == cx + d[0] * scale && ps->xyz[3 * q + 1] == cy + d[1] * scale &&
                        ps->xyz[3 * q + 2] == cz + d[2] * scale)
                        dup = 1;
                if (!dup) ps_add(ps, cx + d[0] * scale, cy + d[1] * scale, cz + d[2] * scale);
            }
        per_centre = ps->n - before;
    }
    return per_centre;
}

static void ties(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    const double scales[] = {1.0, 0x1p-10, 0x1p-30, 0x1p20};
    const double offsets[] = {0.0, 1e6, -1e3};
    int centres = stress_is_glsl(state) ? 20 : 200;
    for (size_t d = 0; d < sizeof diag / sizeof diag[0]; d++)
        for (size_t s = 0; s < sizeof scales / sizeof scales[0]; s++)
            for (size_t o = 0; o < sizeof offsets / sizeof offsets[0]; o++) {
                if (offsets[o] != 0.0 && scales[s] < 0x1p-20) continue; /* not exact */
                point_set ps;
                size_t per = tie_set(&ps, diag[d], scales[s], offsets[o], centres);
                double r = diag[d][0] * scales[s];
                sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
                char label[128];
                snprintf(label, sizeof label, "ties |(%d,%d,%d)| = %d, scale %g, offset %g",
                         diag[d][1], diag[d][2], diag[d][3], diag[d][0], scales[s], offsets[o]);
                stress_check(ctx, be, &pos, r, ALL_OUTPUTS, label);
                /* the centre has every tie point, exactly at r */
                const sphnb_result *res = stress_search(ctx, be, &pos, r, SPHNB_COUNTS, label);
                for (int c = 0; c < centres; c++)
                    if (res->counts[(size_t)c * (per + 1)] != per)
                        fail_msg("%s: centre %d has %u neighbours, expected the %zu at r", label, c,
                                 res->counts[(size_t)c * (per + 1)], per);
                /* one double below r they are all gone */
                double below = nextafter(r, 0.0);
                stress_check(ctx, be, &pos, below, ALL_OUTPUTS, label);
                res = stress_search(ctx, be, &pos, below, SPHNB_COUNTS, label);
                for (int c = 0; c < centres; c++)
                    assert_int_equal(res->counts[(size_t)c * (per + 1)], 0);
                stress_check(ctx, be, &pos, nextafter(r, INFINITY), SPHNB_COUNTS | SPHNB_PAIRS,
                             label);
                sphnb_positions pos32 = ps_positions(&ps, SPHNB_FLOAT32);
                stress_check(ctx, be, &pos32, r, SPHNB_COUNTS | SPHNB_PAIRS, label);
                ps_free(&ps);
            }
    /* Non-dyadic ties: (0.06, 0.08, 0) at r = 0.1 are decided by rounding. */
    point_set ps;
    const int v[4] = {10, 6, 8, 0};
    tie_set(&ps, v, 0.01, 0.0, centres);
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    stress_check(ctx, be, &pos, 0.1, ALL_OUTPUTS, "non-dyadic (0.06, 0.08, 0), r = 0.1");
    ps_free(&ps);
    stress_release(ctx);
}

/* ---- cell boundaries ---- */

static void cell_boundaries(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    const double radii[] = {1.0, 0.1, 0.7};
    for (size_t ri = 0; ri < sizeof radii / sizeof radii[0]; ri++) {
        double r = radii[ri], E = 10.0;
        point_set ps;
        ps_init(&ps);
        ps_add(&ps, 0, 0, 0);
        ps_add(&ps, E, E, E);
        sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
        /* cell_size depends on the box and r only: the anchors fix the box */
        double h = stress_search(ctx, be, &pos, r, SPHNB_COUNTS, "anchors")->cell_size;
        if (be == SPHNB_BACKEND_CPU) assert_true(h >= r && h <= r * (1.0 + 1e-6));
        int kmax = (int)(E / r);
        for (int k = 0; k <= kmax; k++) {
            double xs[5] = {k * h, nextafter(k * h, -INFINITY), nextafter(k * h, INFINITY), k * r,
                            nextafter(k * r, INFINITY)};
            for (int q = 0; q < 5; q++) {
                if (!(xs[q] >= 0.0 && xs[q] <= E)) continue;
                double y = (k % 3) * h, z = (k % 5) * r;
                if (y > E) y = E;
                if (z > E) z = E;
                ps_add(&ps, xs[q], 0.0, 0.0);
                ps_add(&ps, 0.0, xs[q], 0.0);
                ps_add(&ps, 0.0, 0.0, xs[q]);
                ps_add(&ps, xs[q], y, z);
                ps_add(&ps, z, xs[q], y);
                ps_add(&ps, xs[q], xs[q], xs[q]);
            }
        }
        pos = ps_positions(&ps, SPHNB_FLOAT64);
        char label[96];
        snprintf(label, sizeof label, "cell boundaries, r = %g, h = %.17g", r, h);
        assert_true(stress_search(ctx, be, &pos, r, SPHNB_COUNTS, label)->cell_size == h);
        stress_check(ctx, be, &pos, r, ALL_OUTPUTS, label);
        stress_check(ctx, be, &pos, h, ALL_OUTPUTS, label);
        ps_free(&ps);
    }
    stress_release(ctx);
}

/* ---- subnormal numbers ---- */

static void denormals(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    const double tiny = 0x1p-1074; /* smallest subnormal */
    rng g = {81};
    point_set ps;
    /* a: all coordinates subnormal: d2 underflows to 0 = r*r, every pair is a neighbour */
    ps_init(&ps);
    for (int i = 0; i < 400; i++)
        ps_add(&ps, (double)(rng_next(&g) % 1000) * tiny, (double)(rng_next(&g) % 1000) * tiny,
               (double)(rng_next(&g) % 1000) * tiny);
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    /* the box is within r (every d2 is 0): the front end answers */
    const double radii[] = {5 * tiny, DBL_MIN, 1e-300, 1e-160, 1.0};
    for (size_t k = 0; k < sizeof radii / sizeof radii[0]; k++) {
        char label[64];
        snprintf(label, sizeof label, "subnormal coordinates, r = %g", radii[k]);
        stress_check(ctx, be, &pos, radii[k], ALL_OUTPUTS, label);
    }
    /* b: subnormals beside normal numbers. Below r = 2^-511, r*r is
     * subnormal or 0 and the definition admits pairs farther apart than r
     * (bug_tiny_radius.c; fixed in c16378b / 55c1acf). */
    for (int i = 0; i < 400; i++)
        ps_add(&ps, rng_uniform(&g), (double)(rng_next(&g) % 1000) * tiny, rng_uniform(&g) * 1e-300);
    pos = ps_positions(&ps, SPHNB_FLOAT64);
    const double radii_b[] = {5 * tiny, DBL_MIN, 1e-300, 1e-160, 0x1p-510, 1e-150, 1e-100, 1e-3, 0.05};
    for (size_t k = 0; k < sizeof radii_b / sizeof radii_b[0]; k++) {
        char label[64];
        snprintf(label, sizeof label, "subnormal and normal, r = %g", radii_b[k]);
        stress_check(ctx, be, &pos, radii_b[k], ALL_OUTPUTS, label);
    }
    ps_free(&ps);
    /* c: coordinates around 1e-150 (differences far above the subnormals) */
    ps_init(&ps);
    for (int i = 0; i < 2000; i++)
        ps_add(&ps, rng_uniform(&g) * 1e-150, rng_uniform(&g) * 1e-150, rng_uniform(&g) * 1e-150);
    pos = ps_positions(&ps, SPHNB_FLOAT64);
    stress_check(ctx, be, &pos, 1e-151, ALL_OUTPUTS, "coordinates 1e-150, r = 1e-151");
    for (size_t i = 0; i < 3 * ps.n; i++) ps.xyz[i] *= 1e-10; /* d2 subnormal: r*r = 20 * 2^-1074 */
    stress_check(ctx, be, &pos, 1e-161, ALL_OUTPUTS, "coordinates 1e-160, r = 1e-161");
    /* d: float32 subnormals (widened exactly) */
    sphnb_positions pos32 = ps_positions(&ps, SPHNB_FLOAT32); /* all round to 0 in float */
    stress_check(ctx, be, &pos32, 1e-45, ALL_OUTPUTS, "float32 zeros");
    float *f = ps.xyz32;
    for (size_t i = 0; i < 3 * ps.n; i++) f[i] = (float)(rng_next(&g) % 64) * 0x1p-149f;
    stress_check(ctx, be, &pos32, 3 * 0x1p-149, ALL_OUTPUTS, "float32 subnormals, r = 3 * 2^-149");
    stress_check(ctx, be, &pos32, 0x1p-126, ALL_OUTPUTS, "float32 subnormals, r = FLT_MIN");
    ps_free(&ps);
    stress_release(ctx);
}

/* ---- two clusters 1e12 apart ---- */

static void far_clusters(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    const double a = 0x1p-11; /* multiples are exact next to 1e12 (ulp 2^-13) */
    int side = stress_is_glsl(state) ? 9 : 12;
    const double centre[][3] = {{0, 0, 0}, {1e12, 0, 0}, {-1e12, 1e12, 0}, {5e11, 5e11, -1e12}};
    for (int variant = 0; variant < 2; variant++) {
        point_set ps;
        ps_init(&ps);
        rng g = {91};
        for (int c = 0; c < (variant ? 4 : 2); c++)
            for (int i = 0; i < side; i++)
                for (int j = 0; j < side; j++)
                    for (int k = 0; k < side; k++) {
                        ps_add(&ps, centre[c][0] + i * a, centre[c][1] + j * a, centre[c][2] + k * a);
                        ps_add(&ps, centre[c][0] + (i + rng_uniform(&g)) * a,
                               centre[c][1] + (j + rng_uniform(&g)) * a,
                               centre[c][2] + (k + rng_uniform(&g)) * a);
                    }
        sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
        const double radii[] = {a, 1.5 * a, 1e-3, 0.9 * a};
        for (size_t k = 0; k < sizeof radii / sizeof radii[0]; k++) {
            char label[96];
            snprintf(label, sizeof label, "%d clusters 1e12 apart, r = %g (extent / r = %.2g)",
                     variant ? 4 : 2, radii[k], 2e12 / radii[k]);
            uint64_t pairs = stress_check(ctx, be, &pos, radii[k], ALL_OUTPUTS, label);
            assert_true(pairs > 0);
        }
        /* the same clusters as float32: ulp 2^16 at 1e12, so a cluster far
         * away collapses onto a few points (dense, but exact widening) */
        if (!variant) {
            sphnb_positions pos32 = ps_positions(&ps, SPHNB_FLOAT32);
            stress_check(ctx, be, &pos32, 1e-3, SPHNB_COUNTS | SPHNB_PAIRS, "far clusters float32");
        }
        ps_free(&ps);
    }
    stress_release(ctx);
}

/* ---- r = 1e-30 and r = 1e30 ---- */

static void radius_extremes(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    size_t n = stress_is_glsl(state) ? 3000 : 20000;
    point_set ps;
    /* r = 1e-30 at the scale of the data */
    cube(&ps, n, 0.0, 1e-28, 101);
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    stress_check(ctx, be, &pos, 1e-30, ALL_OUTPUTS, "r = 1e-30, box 1e-28");
    stress_check(ctx, be, &pos, 4e-30, ALL_OUTPUTS, "r = 4e-30, box 1e-28");
    ps_free(&ps);
    /* r = 1e-30 against coordinates of order 1: only coincident points */
    cube(&ps, n, 1.0, 1.0, 102);
    for (size_t i = 0; i < 50; i++) ps_add(&ps, ps.xyz[3 * i], ps.xyz[3 * i + 1], ps.xyz[3 * i + 2]);
    ps_add(&ps, 1.5, 1.5, 1.5);
    ps_add(&ps, nextafter(1.5, 2.0), 1.5, 1.5);
    pos = ps_positions(&ps, SPHNB_FLOAT64);
    assert_int_equal(stress_check(ctx, be, &pos, 1e-30, ALL_OUTPUTS, "r = 1e-30, box 1"), 50);
    ps_free(&ps);
    /* r = 1e30 over a box of 1e32 */
    cube(&ps, n, -5e31, 1e32, 103);
    pos = ps_positions(&ps, SPHNB_FLOAT64);
    stress_check(ctx, be, &pos, 1e30, ALL_OUTPUTS, "r = 1e30, box 1e32");
    stress_check(ctx, be, &pos, 6e30, SPHNB_COUNTS | SPHNB_PAIRS, "r = 6e30, box 1e32");
    ps_free(&ps);
    /* r = 1e30 over a box of 1: every pair */
    cube(&ps, stress_is_glsl(state) ? 500 : 2000, 0.0, 1.0, 104);
    pos = ps_positions(&ps, SPHNB_FLOAT64);
    uint64_t m = ps.n;
    assert_int_equal(stress_check(ctx, be, &pos, 1e30, ALL_OUTPUTS, "r = 1e30, box 1"),
                     m * (m - 1) / 2);
    ps_free(&ps);
    stress_release(ctx);
}

/* ---- 1D lines ---- */

static void lines(void **state)
{
    sphnb_backend be = backend_of(state);
    sphnb_context *ctx = stress_context(be, 0, 0);
    size_t n = stress_is_glsl(state) ? 4000 : 6000;
    const double offsets[] = {0.0, 1e9};
    rng g = {111};
    for (int dir = 0; dir < 4; dir++)
        for (size_t o = 0; o < 2; o++)
            for (int jitter = 0; jitter < 2; jitter++) {
                point_set ps;
                ps_init(&ps);
                for (size_t i = 0; i < n; i++) {
                    double t = 0.01 * (double)i + (jitter ? 0.004 * rng_uniform(&g) : 0.0);
                    double p[3] = {offsets[o], offsets[o] - 7.0, offsets[o] + 3.0};
                    if (dir < 3)
                        p[dir] += t;
                    else
                        for (int a = 0; a < 3; a++) p[a] += t;
                    ps_add(&ps, p[0], p[1], p[2]);
                }
                sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
                char label[96];
                snprintf(label, sizeof label, "line along %s, offset %g%s",
                         dir < 3 ? (const char *[]){"x", "y", "z"}[dir] : "(1,1,1)", offsets[o],
                         jitter ? ", jittered" : "");
                stress_check(ctx, be, &pos, 0.01, ALL_OUTPUTS, label);
                stress_check(ctx, be, &pos, 0.025, SPHNB_COUNTS | SPHNB_PAIRS, label);
                const sphnb_result *res = stress_search(ctx, be, &pos, 0.01, SPHNB_COUNTS, label);
                if (dir < 3 && o == 0) assert_int_equal(res->dimensions, 1);
                ps_free(&ps);
            }
    stress_release(ctx);
}

#define BOTH(f)                                                                 \
    {#f "_cpu", f, NULL, NULL, &stress_cpu}, {#f "_glsl", f, NULL, NULL, &stress_glsl}

/* An optional argument selects tests by name (CMocka filter, e.g. "one_cell"). */
int main(int argc, char **argv)
{
    if (argc > 1) cmocka_set_test_filter(argv[1]);
    const struct CMUnitTest tests[] = {
        BOTH(one_cell),   BOTH(ties),         BOTH(cell_boundaries), BOTH(denormals),
        BOTH(far_clusters), BOTH(radius_extremes), BOTH(lines),
    };
    return cmocka_run_group_tests(tests, NULL, stress_teardown);
}
