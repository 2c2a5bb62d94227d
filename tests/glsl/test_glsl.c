/*
 * GLSL backend against the CPU backend: every case is searched by both and
 * the counts, pairs and lists must be identical, bit for bit. Cases: uniform,
 * clustered, lattices with pairs at exactly r, 2D sheets, lines, coincident
 * points, offsets of 1e6 and 1e9, N = 1 and N not a power of two, rows longer
 * than K, pairs within 1e-12 r of the radius, real SPH frames from
 * ../shared/data, a caller with its own GL context current, device selection,
 * point sets with activation tables and masks (sphnb_search_sets, and
 * sphnb_search_labelled for particles labelled by set).
 * Without an EGL display every test skips with the reason.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <math.h>
#include <pthread.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include <EGL/egl.h>
#include <EGL/eglext.h>

#include "sphnb/sphnb.h"

/* ---- data ---- */

static uint64_t rng_state;
static double uniform01(void)
{
    rng_state = rng_state * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(rng_state >> 11) * 0x1p-53;
}
static double gauss(void)
{
    double s = 0.0; /* sum of uniforms: bell-shaped enough for clusters */
    for (int k = 0; k < 6; k++) s += uniform01();
    return s - 3.0;
}

typedef struct cloud {
    size_t n;
    double *xyz;
} cloud;

static cloud make_cloud(size_t n)
{
    cloud c = {n, calloc(3 * (n ? n : 1), sizeof(double))};
    assert_non_null(c.xyz);
    return c;
}

static cloud uniform_cloud(size_t n, double side, uint64_t seed)
{
    rng_state = seed;
    cloud c = make_cloud(n);
    for (size_t i = 0; i < 3 * n; i++) c.xyz[i] = side * uniform01();
    return c;
}

/* ---- comparison ---- */

static sphnb_context *glsl_ctx;
static char skip_reason[512];

static int setup(void **state)
{
    (void)state;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    if (sphnb_create(&cfg, &glsl_ctx) != SPHNB_OK) {
        snprintf(skip_reason, sizeof skip_reason, "%s", sphnb_create_error());
        glsl_ctx = NULL;
    }
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    sphnb_destroy(glsl_ctx);
    return 0;
}

#define REQUIRE_GLSL()                                                             \
    do {                                                                           \
        if (!glsl_ctx) {                                                           \
            print_message("skipped: no EGL display (%s)\n", skip_reason);          \
            skip();                                                                \
        }                                                                          \
    } while (0)

static void check_equal(const sphnb_result *a, const sphnb_result *b, unsigned what)
{
    assert_int_equal(a->n, b->n);
    assert_int_equal(a->pair_count, b->pair_count);
    assert_int_equal(a->max_count, b->max_count);
    assert_true(a->mean_count == b->mean_count);
    if (what & SPHNB_COUNTS) {
        assert_non_null(a->counts);
        assert_non_null(b->counts);
        assert_memory_equal(a->counts, b->counts, a->n * sizeof *a->counts);
    }
    if (what & SPHNB_PAIRS) {
        assert_non_null(b->pairs);
        if (a->pair_count)
            assert_memory_equal(a->pairs, b->pairs, 2 * a->pair_count * sizeof *a->pairs);
    }
    if (what & SPHNB_LISTS) {
        assert_memory_equal(a->list_offsets, b->list_offsets,
                            (a->n + 1) * sizeof *a->list_offsets);
        if (a->list_offsets[a->n])
            assert_memory_equal(a->list_indices, b->list_indices,
                                a->list_offsets[a->n] * sizeof *a->list_indices);
    }
}

/* A GLSL context with `threads` (0: all processors) and row width K (0: the
 * default). */
static sphnb_context *glsl_context(int threads, int row_width)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    cfg.threads = threads;
    if (row_width) cfg.glsl_row_width = row_width;
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    return ctx;
}

/* Searches `pos` with the CPU and with `ctx` (GLSL) and compares. */
static const sphnb_result *compare_with(sphnb_context *ctx, const sphnb_positions *pos,
                                        double r, unsigned what)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    sphnb_context *cpu = NULL;
    assert_int_equal(sphnb_create(&cfg, &cpu), SPHNB_OK);
    const sphnb_result *want = NULL, *got = NULL;
    /* sorted: the canonical order, the same on every backend */
    assert_int_equal(sphnb_search(cpu, pos, r, what | SPHNB_SORTED, &want), SPHNB_OK);
    sphnb_status st = sphnb_search(ctx, pos, r, what | SPHNB_SORTED, &got);
    if (st != SPHNB_OK) fail_msg("GLSL search failed: %s", sphnb_last_error(ctx));
    assert_int_equal(got->backend, SPHNB_BACKEND_GLSL);
    check_equal(want, got, what);
    sphnb_destroy(cpu);
    return got;
}

static const sphnb_result *compare(const cloud *c, double r)
{
    sphnb_positions pos = {c->xyz, c->n, SPHNB_FLOAT64, 0};
    return compare_with(glsl_ctx, &pos, r, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS);
}

/* ---- cases ---- */

static void uniform_cases(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    const size_t sizes[] = {2, 3, 17, 1000, 4097, 12345};
    for (size_t k = 0; k < sizeof sizes / sizeof *sizes; k++) {
        cloud c = uniform_cloud(sizes[k], 1.0, 42 + k);
        double r = 0.6 / cbrt((double)sizes[k]); /* ~20 neighbours */
        compare(&c, r);
        free(c.xyz);
    }
}

static void single_particle(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    double p[3] = {1.5, -2.0, 3.25};
    cloud c = {1, p};
    const sphnb_result *res = compare(&c, 1.0);
    assert_int_equal(res->counts[0], 0);
    assert_int_equal(res->pair_count, 0);
}

static void clustered(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    size_t n = 20000;
    cloud c = make_cloud(n);
    rng_state = 7;
    for (size_t i = 0; i < n; i++) {
        int blob = (int)(i % 5);
        double w = blob == 4 ? 1.0 : 0.01 * (blob + 1);
        for (int a = 0; a < 3; a++)
            c.xyz[3 * i + a] =
                blob == 4 ? uniform01() : 0.2 * (blob + 1) + w * gauss();
    }
    const sphnb_result *res = compare(&c, 0.02); /* dense blobs: rows longer than K */
    assert_true(res->glsl->cpu_particles > 0);
    print_message("clustered: max %u, completed on CPU %llu, re-decided %llu\n",
                  res->max_count, (unsigned long long)res->glsl->cpu_particles,
                  (unsigned long long)res->glsl->redecided);
    /* rows widened to up to 16 draws (what a GPU does), the rest on the CPU */
    setenv("SPHNB_GLSL_WIDEN", "1", 1);
    uint64_t on_cpu = res->glsl->cpu_particles;
    res = compare(&c, 0.02);
    assert_true(res->glsl->cpu_particles > 0 && res->glsl->cpu_particles < on_cpu);
    unsetenv("SPHNB_GLSL_WIDEN");
    free(c.xyz);
}

/* Lattices whose spacing equals r: every axis neighbour sits at exactly r in
 * exact arithmetic, so the double decision at the boundary decides. */
static void lattice_at_radius(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    const double spacing[] = {1.0, 0.1, 0.01, 1.0 / 3.0};
    for (int s = 0; s < 4; s++) {
        int m = 24;
        cloud c = make_cloud((size_t)m * m * m);
        size_t i = 0;
        for (int z = 0; z < m; z++)
            for (int y = 0; y < m; y++)
                for (int x = 0; x < m; x++, i++) {
                    c.xyz[3 * i] = x * spacing[s];
                    c.xyz[3 * i + 1] = y * spacing[s];
                    c.xyz[3 * i + 2] = z * spacing[s];
                }
        const sphnb_result *res = compare(&c, spacing[s]);
        assert_true(res->glsl->redecided > 0);
        /* and at the face diagonal, sqrt(2) spacing */
        compare(&c, spacing[s] * 1.4142135623730951);
        free(c.xyz);
    }
}

static void sheet_and_line(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    cloud c = uniform_cloud(9000, 1.0, 3);
    for (size_t i = 0; i < c.n; i++) c.xyz[3 * i + 2] = 0.0; /* z = 0: 2D */
    const sphnb_result *res = compare(&c, 0.02);
    assert_int_equal(res->dimensions, 2);
    for (size_t i = 0; i < c.n; i++) c.xyz[3 * i + 2] = 5.0 + 1e-4 * uniform01(); /* thin slab */
    compare(&c, 0.02);
    for (size_t i = 0; i < c.n; i++) c.xyz[3 * i] = -1.0; /* x and z flat: a line in y */
    for (size_t i = 0; i < c.n; i++) c.xyz[3 * i + 2] = 0.0;
    res = compare(&c, 0.0005);
    assert_int_equal(res->dimensions, 1);
    free(c.xyz);
}

static void identical_points(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    cloud c = make_cloud(151); /* 149 neighbours each: longer than K = 64 */
    for (size_t i = 0; i < c.n; i++) {
        c.xyz[3 * i] = 0.25;
        c.xyz[3 * i + 1] = -7.0;
        c.xyz[3 * i + 2] = 1e9;
    }
    c.xyz[3 * 150 + 2] = 1e9 + 1.0; /* one loner, so that not every pair is within r */
    const sphnb_result *res = compare(&c, 1e-3);
    assert_int_equal(res->max_count, 149);
    assert_int_equal(res->glsl->cpu_particles, 150);
    setenv("SPHNB_GLSL_WIDEN", "1", 1); /* 6 draws of 28: no CPU rows */
    res = compare(&c, 1e-3);
    assert_int_equal(res->glsl->cpu_particles, 0);
    unsetenv("SPHNB_GLSL_WIDEN");
    /* two coincident groups and a few loose points */
    for (size_t i = 0; i < 40; i++) c.xyz[3 * i] = 0.5;
    for (size_t i = 140; i < 150; i++) c.xyz[3 * i + 1] = -7.0 + 1e-3 * (double)(i - 140);
    compare(&c, 1e-3);
    free(c.xyz);
}

static void far_from_origin(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    const double offsets[] = {1e6, -1e6, 1e9};
    for (int k = 0; k < 3; k++) {
        cloud c = uniform_cloud(8000, 1.0, 11 + (uint64_t)k);
        for (size_t i = 0; i < 3 * c.n; i++) c.xyz[i] += offsets[k];
        compare(&c, 0.04);
        /* a lattice at exactly r far from the origin */
        for (size_t i = 0; i < c.n; i++) {
            c.xyz[3 * i] = offsets[k] + 0.125 * (double)(i % 20);
            c.xyz[3 * i + 1] = offsets[k] + 0.125 * (double)((i / 20) % 20);
            c.xyz[3 * i + 2] = offsets[k] + 0.125 * (double)(i / 400);
        }
        compare(&c, 0.125);
        free(c.xyz);
    }
}

static void float32_input(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    size_t n = 30000;
    float *p = malloc(4 * n * sizeof *p); /* strided: x y z w */
    assert_non_null(p);
    rng_state = 99;
    for (size_t i = 0; i < n; i++) {
        for (int a = 0; a < 3; a++) p[4 * i + a] = (float)(1000.0 + uniform01());
        p[4 * i + 3] = -1.0f;
    }
    sphnb_positions pos = {p, n, SPHNB_FLOAT32, 4 * sizeof(float)};
    compare_with(glsl_ctx, &pos, 0.03, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS);
    free(p);
}

/* 2^16 particles of a jittered block (dam-break like), and one more. */
static void dam_break_block(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    const size_t sizes[] = {65536, 65537 - 1000};
    for (int k = 0; k < 2; k++) {
        size_t n = sizes[k];
        cloud c = make_cloud(n);
        rng_state = 5;
        int nx = 32, ny = 64;
        for (size_t i = 0; i < n; i++) {
            size_t ix = i % (size_t)nx, iy = (i / (size_t)nx) % (size_t)ny,
                   iz = i / ((size_t)nx * (size_t)ny);
            c.xyz[3 * i] = 0.01 * ((double)ix + 0.2 * (uniform01() - 0.5));
            c.xyz[3 * i + 1] = 0.01 * ((double)iy + 0.2 * (uniform01() - 0.5));
            c.xyz[3 * i + 2] = 0.01 * ((double)iz + 0.2 * (uniform01() - 0.5));
        }
        const sphnb_result *res = compare(&c, 0.02);
        print_message("n %zu: %.3f s, upload %.3f grid %.3f sort %.3f ranges %.3f reorder %.3f "
                      "map %.3f readback %.3f complete %.3f\n",
                      n, res->seconds, res->glsl->pass_seconds[SPHNB_GLSL_UPLOAD],
                      res->glsl->pass_seconds[SPHNB_GLSL_GRID_MAP],
                      res->glsl->pass_seconds[SPHNB_GLSL_SORT],
                      res->glsl->pass_seconds[SPHNB_GLSL_CELL_RANGES],
                      res->glsl->pass_seconds[SPHNB_GLSL_REORDER],
                      res->glsl->pass_seconds[SPHNB_GLSL_NEIGHBOUR_MAP],
                      res->glsl->pass_seconds[SPHNB_GLSL_READBACK],
                      res->glsl->pass_seconds[SPHNB_GLSL_COMPLETE]);
        free(c.xyz);
    }
}

/* Rows longer than K: K below, at and above the 28-entry draw width. */
static void row_width(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    cloud c = uniform_cloud(6000, 1.0, 21);
    const int widths[] = {1, 8, 27, 28, 29, 56, 57, 200};
    for (int k = 0; k < 8; k++) {
        sphnb_context *ctx = glsl_context(0, widths[k]);
        sphnb_positions pos = {c.xyz, c.n, SPHNB_FLOAT64, 0};
        const sphnb_result *res =
            compare_with(ctx, &pos, 0.1, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS);
        if (widths[k] == 200) assert_int_equal(res->glsl->cpu_particles, 0);
        if (widths[k] < 20) assert_true(res->glsl->cpu_particles > 0);
        setenv("SPHNB_GLSL_WIDEN", "1", 1); /* more draws instead of the CPU */
        res = compare_with(ctx, &pos, 0.1, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS);
        if (widths[k] < 20) assert_true(res->glsl->cpu_particles <= 64);
        unsetenv("SPHNB_GLSL_WIDEN");
        /* each output alone */
        compare_with(ctx, &pos, 0.1, SPHNB_COUNTS);
        compare_with(ctx, &pos, 0.1, SPHNB_PAIRS);
        compare_with(ctx, &pos, 0.1, SPHNB_LISTS);
        sphnb_destroy(ctx);
    }
    free(c.xyz);
}

/* Capped mode: rows longer than K keep K candidates. Every kept neighbour is
 * a true one, rows that fit are exact, and the truncation is reported. */
static void capped_rows(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    cloud c = uniform_cloud(6000, 1.0, 31);
    sphnb_positions pos = {c.xyz, c.n, SPHNB_FLOAT64, 0};
    const double r = 0.1;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    assert_int_equal(cfg.glsl_capped, 0);
    cfg.backend = SPHNB_BACKEND_CPU;
    sphnb_context *cpu = NULL, *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &cpu), SPHNB_OK);
    const sphnb_result *want = NULL, *got = NULL;
    assert_int_equal(sphnb_search(cpu, &pos, r, SPHNB_COUNTS | SPHNB_LISTS | SPHNB_SORTED, &want),
                     SPHNB_OK);
    const int widths[] = {5, 28, 30, 1000};
    for (int w = 0; w < 4; w++) {
        cfg.backend = SPHNB_BACKEND_GLSL;
        cfg.glsl_capped = 1;
        cfg.glsl_row_width = widths[w];
        assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
        assert_int_equal(sphnb_search(ctx, &pos, r, SPHNB_COUNTS | SPHNB_LISTS | SPHNB_PAIRS,
                                      &got),
                         SPHNB_OK);
        uint64_t longer = 0, missing = 0, pairs = 0;
        for (size_t i = 0; i < c.n; i++) {
            uint32_t exact = want->counts[i], kept = got->counts[i];
            const uint32_t *e = want->list_indices + want->list_offsets[i];
            const uint32_t *g = got->list_indices + got->list_offsets[i];
            assert_int_equal(got->list_offsets[i + 1] - got->list_offsets[i], kept);
            /* A row is cut when it has more than K candidates (neighbours
             * plus band), so a particle with up to K neighbours can lose one
             * too: every kept one is a true neighbour, and the losses are
             * within what the result reports. */
            assert_true(kept <= exact && kept <= (uint32_t)widths[w]);
            for (uint32_t q = 0, p = 0; q < kept; q++) { /* g is a subset of e */
                while (p < exact && e[p] < g[q]) p++;
                assert_true(p < exact && e[p] == g[q]);
            }
            longer += kept < exact;
            missing += exact - kept;
            if (got->glsl->truncated_particles == 0) assert_int_equal(kept, exact);
            for (uint32_t q = 0; q < kept; q++) pairs += g[q] > i;
        }
        assert_int_equal(got->pair_count, pairs);
        assert_true(got->glsl->truncated_particles >= longer);
        assert_true(got->glsl->truncated_candidates >= missing);
        assert_int_equal(got->glsl->cpu_particles, 0);
        if (widths[w] == 1000) assert_int_equal(got->glsl->truncated_particles, 0);
        print_message("capped K = %d: %llu particles truncated, %llu candidates cut\n",
                      widths[w], (unsigned long long)got->glsl->truncated_particles,
                      (unsigned long long)got->glsl->truncated_candidates);
        /* counts alone give the same counts and pair count */
        uint64_t pair_count = got->pair_count;
        uint32_t *counts = malloc(c.n * sizeof *counts);
        memcpy(counts, got->counts, c.n * sizeof *counts);
        assert_int_equal(sphnb_search(ctx, &pos, r, SPHNB_COUNTS, &got), SPHNB_OK);
        assert_int_equal(got->pair_count, pair_count);
        assert_memory_equal(got->counts, counts, c.n * sizeof *counts);
        free(counts);
        sphnb_destroy(ctx);
    }
    sphnb_destroy(cpu);
    free(c.xyz);
}

static void repeated_searches(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    const size_t sizes[] = {5000, 300, 5000, 1, 20000};
    for (int k = 0; k < 5; k++) {
        cloud c = uniform_cloud(sizes[k], 2.0, 100 + (uint64_t)k);
        compare(&c, 0.1);
        free(c.xyz);
    }
    sphnb_reset(glsl_ctx);
    cloud c = uniform_cloud(100, 1.0, 1);
    compare(&c, 0.3);
    free(c.xyz);
    /* the host's completion and emission are threaded: any count, same result */
    c = uniform_cloud(40000, 1.0, 2);
    sphnb_positions pos = {c.xyz, c.n, SPHNB_FLOAT64, 0};
    for (int threads = 1; threads <= 3; threads += 2) {
        sphnb_context *ctx = glsl_context(threads, 0);
        const sphnb_result *res =
            compare_with(ctx, &pos, 0.02, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS);
        assert_int_equal(res->threads, threads);
        sphnb_destroy(ctx);
    }
    free(c.xyz);
}

/* A GLSL context with a skin (sphnb_config::skin): the candidates come from
 * the GPU's search at the wider radius and are re-tested on the CPU while
 * the particles move little; every step equals the CPU's fresh answer. */
static void skin_steps(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    cfg.skin = 0.2;
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    cloud c = uniform_cloud(20000, 1.0, 7);
    sphnb_positions pos = {c.xyz, c.n, SPHNB_FLOAT64, 0};
    const double r = 0.03;
    int reused = 0;
    for (int step = 0; step < 4; step++) {
        const sphnb_result *res = compare_with(ctx, &pos, r, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS);
        reused += res->skin_reused;
        for (size_t i = 0; i < 3 * c.n; i++) c.xyz[i] += 0.0004 * sin((double)i);
    }
    assert_int_equal(reused, 3);
    sphnb_destroy(ctx);
    free(c.xyz);
}

/* The caller's thread has its own EGL/GL context current: the search runs on
 * the library's thread and leaves the caller's context current. */
static void foreign_context(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    PFNEGLQUERYDEVICESEXTPROC query =
        (PFNEGLQUERYDEVICESEXTPROC)eglGetProcAddress("eglQueryDevicesEXT");
    PFNEGLGETPLATFORMDISPLAYEXTPROC get_display =
        (PFNEGLGETPLATFORMDISPLAYEXTPROC)eglGetProcAddress("eglGetPlatformDisplayEXT");
    EGLDeviceEXT dev[8];
    EGLint count = 0;
    if (!query || !get_display || !query(8, dev, &count) || count < 1) {
        print_message("skipped: cannot enumerate EGL devices for the caller's context\n");
        skip();
    }
    EGLDisplay d = get_display(EGL_PLATFORM_DEVICE_EXT, dev[count - 1], NULL);
    assert_true(eglInitialize(d, NULL, NULL));
    assert_true(eglBindAPI(EGL_OPENGL_API));
    const EGLint attribs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_SURFACE_TYPE,
                              EGL_PBUFFER_BIT, EGL_NONE};
    EGLConfig config;
    EGLint configs = 0;
    assert_true(eglChooseConfig(d, attribs, &config, 1, &configs) && configs == 1);
    EGLContext mine = eglCreateContext(d, config, EGL_NO_CONTEXT, NULL);
    assert_true(mine != EGL_NO_CONTEXT);
    assert_true(eglMakeCurrent(d, EGL_NO_SURFACE, EGL_NO_SURFACE, mine));

    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    cloud c = uniform_cloud(10000, 1.0, 77);
    sphnb_positions pos = {c.xyz, c.n, SPHNB_FLOAT64, 0};
    compare_with(ctx, &pos, 0.04, SPHNB_COUNTS | SPHNB_PAIRS);
    assert_true(eglGetCurrentContext() == mine);
    sphnb_destroy(ctx);
    assert_true(eglGetCurrentContext() == mine);
    free(c.xyz);
    eglMakeCurrent(d, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(d, mine);
}

static void device_selection(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    sphnb_context *ctx = NULL;
    cfg.glsl_device = 31;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_ERR_BACKEND_UNAVAILABLE);
    print_message("device 31: %s\n", sphnb_create_error());
    assert_non_null(strstr(sphnb_create_error(), "device 31"));
    cfg.glsl_device = -1;
    setenv("SPHNB_EGL_DEVICE", "bogus", 1);
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_ERR_BACKEND_UNAVAILABLE);
    assert_non_null(strstr(sphnb_create_error(), "SPHNB_EGL_DEVICE"));
    setenv("SPHNB_EGL_DEVICE", "software", 1);
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    cloud c = uniform_cloud(3000, 1.0, 8);
    sphnb_positions pos = {c.xyz, c.n, SPHNB_FLOAT64, 0};
    compare_with(ctx, &pos, 0.08, SPHNB_COUNTS | SPHNB_LISTS);
    sphnb_destroy(ctx);
    setenv("SPHNB_EGL_DEVICE", "0", 1);
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    sphnb_destroy(ctx);
    unsetenv("SPHNB_EGL_DEVICE");
    free(c.xyz);
}

/* Pairs placed at r (1 + delta) for deltas from 1e-4 down to 1e-12 and
 * below, in random directions, at several magnitudes: the float test on the
 * GPU cannot decide these, the band must catch every one. */
static void near_radius(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    const double deltas[] = {1e-4, -1e-4, 3e-6, -3e-6, 1e-7, -1e-7, 6e-8, -6e-8,
                             1e-9, -1e-9, 1e-12, -1e-12, 0.0, 2e-16, -2e-16};
    const double bases[] = {0.0, 1e3, 1e6};
    const double r = 0.05;
    size_t per = 15 * 40;
    cloud c = make_cloud(2 * per);
    for (int b = 0; b < 3; b++) {
        rng_state = 1234 + (uint64_t)b;
        size_t i = 0;
        for (int k = 0; k < 40; k++)
            for (int d = 0; d < 15; d++, i += 2) {
                double u[3], len = 0.0;
                for (int a = 0; a < 3; a++) {
                    u[a] = gauss();
                    len += u[a] * u[a];
                }
                len = sqrt(len);
                for (int a = 0; a < 3; a++) {
                    double p0 = bases[b] + 20.0 * uniform01();
                    c.xyz[3 * i + a] = p0;
                    c.xyz[3 * (i + 1) + a] = p0 + r * (1.0 + deltas[d]) * u[a] / len;
                }
            }
        const sphnb_result *res = compare(&c, r);
        print_message("near radius, base %g: %llu pairs, %llu re-decided\n", bases[b],
                      (unsigned long long)res->pair_count,
                      (unsigned long long)res->glsl->redecided);
        assert_true(res->glsl->redecided > 0);
    }
    free(c.xyz);
}

/* ---- real SPH frames (../shared/data), legacy VTK binary POINTS ---- */

static const char *data_folder(void)
{
    const char *env = getenv("SPHNB_SHARED_DATA");
    return env && *env ? env : SPHNB_GLSL_TEST_DATA;
}

/* Appends the POINTS of a legacy binary VTK file (big-endian float) to c. */
static int read_vtk_points(const char *path, cloud *c)
{
    FILE *f = fopen(path, "rb");
    if (!f) return 0;
    char line[256];
    size_t n = 0;
    int found = 0;
    while (fgets(line, sizeof line, f))
        if (sscanf(line, "POINTS %zu float", &n) == 1) {
            found = 1;
            break;
        }
    if (!found) {
        fclose(f);
        return 0;
    }
    unsigned char *raw = malloc(12 * n);
    assert_non_null(raw);
    assert_int_equal(fread(raw, 12, n, f), n);
    fclose(f);
    c->xyz = realloc(c->xyz, 3 * (c->n + n) * sizeof *c->xyz);
    assert_non_null(c->xyz);
    for (size_t k = 0; k < 3 * n; k++) {
        uint32_t bits = (uint32_t)raw[4 * k] << 24 | (uint32_t)raw[4 * k + 1] << 16 |
                        (uint32_t)raw[4 * k + 2] << 8 | raw[4 * k + 3];
        float v;
        memcpy(&v, &bits, sizeof v);
        c->xyz[3 * c->n + k] = v;
    }
    c->n += n;
    free(raw);
    return 1;
}

static void real_frames(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    static const struct {
        const char *files[2];
        double r;
        uint64_t directed; /* from the data folder's README, 0 = not listed */
    } frames[] = {
        {{"splishsplash/dam_break_frame_23_24389_particles.vtk", NULL}, 0.1, 828506},
        {{"dualsphysics/PartFluid_0060.vtk", NULL}, 0.034641, 46468},
        {{"dualsphysics/PartFluid_0060.vtk", "dualsphysics/PartBound_0060.vtk"}, 0.034641, 0},
    };
    int ran = 0;
    for (size_t k = 0; k < sizeof frames / sizeof *frames; k++) {
        cloud c = {0, NULL};
        int ok = 1;
        for (int q = 0; q < 2 && frames[k].files[q]; q++) {
            char path[1024];
            snprintf(path, sizeof path, "%s/%s", data_folder(), frames[k].files[q]);
            ok = ok && read_vtk_points(path, &c);
        }
        if (!ok) {
            print_message("frame %s not found under %s\n", frames[k].files[0], data_folder());
            free(c.xyz);
            continue;
        }
        const sphnb_result *res = compare(&c, frames[k].r);
        print_message("%s: n %zu, directed pairs %llu, max %u, re-decided %llu\n",
                      frames[k].files[0], c.n, 2 * (unsigned long long)res->pair_count,
                      res->max_count, (unsigned long long)res->glsl->redecided);
        if (frames[k].directed) assert_int_equal(2 * res->pair_count, frames[k].directed);
        ran++;
        free(c.xyz);
    }
    if (!ran) {
        print_message("skipped: no SPH frames under %s\n", data_folder());
        skip();
    }
}

/* ---- point sets, activation tables and masks (sphnb_search_sets) ---- */

/* sphnb_search_sets on the CPU and on `ctx` (GLSL), every output together
 * and each alone: identical results, bit for bit. Returns the GLSL result of
 * the last search (each output alone: lists). */
static const sphnb_result *compare_sets_with(sphnb_context *ctx, const sphnb_point_set *sets,
                                             int count, const uint8_t *active, double r)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    sphnb_context *cpu = NULL;
    assert_int_equal(sphnb_create(&cfg, &cpu), SPHNB_OK);
    const unsigned whats[4] = {SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, SPHNB_COUNTS,
                               SPHNB_PAIRS, SPHNB_LISTS};
    const sphnb_result *got = NULL;
    for (int w = 0; w < 4; w++) {
        const sphnb_result *want = NULL;
        assert_int_equal(sphnb_search_sets(cpu, sets, count, active, r,
                                           whats[w] | SPHNB_SORTED, &want),
                         SPHNB_OK);
        sphnb_status st = sphnb_search_sets(ctx, sets, count, active, r, whats[w] | SPHNB_SORTED,
                                            &got);
        if (st != SPHNB_OK) fail_msg("GLSL search failed: %s", sphnb_last_error(ctx));
        assert_int_equal(got->backend, SPHNB_BACKEND_GLSL);
        assert_int_equal(got->set_count, count);
        check_equal(want, got, whats[w]);
    }
    sphnb_destroy(cpu);
    return got;
}

static const sphnb_result *compare_sets(const sphnb_point_set *sets, int count,
                                        const uint8_t *active, double r)
{
    return compare_sets_with(glsl_ctx, sets, count, active, r);
}

/* ---- periodic boxes: images of the particles near the faces ---- */

/* One search of `pos` in `box` (periodic along `axes`) on the CPU backend
 * and on GLSL, labelled by set when `set_of` is given: the same counts,
 * pairs, lists and pair images, bit for bit (sorted). */
static void compare_periodic(const sphnb_positions *pos, const double box[6], unsigned axes,
                             double r, unsigned what, const uint8_t *set_of, int sets,
                             const uint8_t *table, const uint8_t *mask, const char *label)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    sphnb_context *cpu = NULL;
    assert_int_equal(sphnb_create(&cfg, &cpu), SPHNB_OK);
    assert_int_equal(sphnb_set_periodic_box(cpu, box, axes), SPHNB_OK);
    assert_int_equal(sphnb_set_periodic_box(glsl_ctx, box, axes), SPHNB_OK);
    const sphnb_result *want = NULL, *got = NULL;
    what |= SPHNB_SORTED;
    sphnb_status st;
    if (set_of) {
        assert_int_equal(sphnb_search_labelled(cpu, pos, set_of, sets, table, mask, r, what, &want),
                         SPHNB_OK);
        st = sphnb_search_labelled(glsl_ctx, pos, set_of, sets, table, mask, r, what, &got);
    } else {
        assert_int_equal(sphnb_search(cpu, pos, r, what, &want), SPHNB_OK);
        st = sphnb_search(glsl_ctx, pos, r, what, &got);
    }
    if (st != SPHNB_OK) fail_msg("%s: GLSL search failed: %s", label, sphnb_last_error(glsl_ctx));
    assert_int_equal(got->backend, SPHNB_BACKEND_GLSL);
    if (want->pair_count != got->pair_count)
        fail_msg("%s: %llu pairs on the CPU, %llu on GLSL", label,
                 (unsigned long long)want->pair_count, (unsigned long long)got->pair_count);
    check_equal(want, got, what);
    if (what & SPHNB_PAIR_IMAGES)
        assert_memory_equal(want->pair_images, got->pair_images, want->pair_count ? want->pair_count : 1);
    assert_non_null(strstr(got->backend_reason, "images"));
    assert_int_equal(sphnb_set_periodic_box(glsl_ctx, NULL, 0), SPHNB_OK);
    sphnb_destroy(cpu);
}

static void periodic_boxes(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    const unsigned whats[3] = {SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, SPHNB_COUNTS,
                               SPHNB_PAIRS | SPHNB_PAIR_IMAGES};
    const double unit[6] = {0, 1, 0, 1, 0, 1};
    cloud c = uniform_cloud(4000, 1.0, 31);
    for (size_t i = 0; i < 40; i++) { /* some exactly on both faces */
        c.xyz[3 * i + (i % 3)] = i % 2 ? 1.0 : 0.0;
        c.xyz[3 * (i + 40)] = c.xyz[3 * (i + 40) + 1] = i % 2 ? 1.0 : 0.0;
    }
    sphnb_positions pos = {c.xyz, c.n, SPHNB_FLOAT64, 0};
    /* many cells a side, three, and a box exactly 2 r long */
    const double radii[] = {0.07, 0.3, 0.5};
    const unsigned axes[] = {SPHNB_PERIODIC_X | SPHNB_PERIODIC_Y | SPHNB_PERIODIC_Z,
                             SPHNB_PERIODIC_X, SPHNB_PERIODIC_X | SPHNB_PERIODIC_Z};
    char label[96];
    for (int k = 0; k < 3; k++)
        for (int a = 0; a < 3; a++)
            for (int w = 0; w < 3; w++) {
                snprintf(label, sizeof label, "r %g, axes %u, what %u", radii[k], axes[a], whats[w]);
                compare_periodic(&pos, unit, axes[a], radii[k], whats[w], NULL, 0, NULL, NULL,
                                 label);
            }
    /* float32, strided: the same points in a struct of 4 floats */
    float *f = malloc(4 * c.n * sizeof *f);
    assert_non_null(f);
    for (size_t i = 0; i < c.n; i++)
        for (int d = 0; d < 4; d++) f[4 * i + d] = d < 3 ? (float)c.xyz[3 * i + d] : -1.0f;
    for (size_t i = 0; i < c.n; i++) /* back inside after rounding */
        for (int d = 0; d < 3; d++) f[4 * i + d] = f[4 * i + d] > 1.0f ? 1.0f : f[4 * i + d];
    sphnb_positions pos32 = {f, c.n, SPHNB_FLOAT32, 4 * sizeof(float)};
    compare_periodic(&pos32, unit, axes[0], 0.07, whats[0], NULL, 0, NULL, NULL, "float32");
    free(f);
    /* a box far from the origin */
    const double far[6] = {1e6, 1e6 + 1, -3e5, -3e5 + 1, 7, 8};
    for (size_t i = 0; i < c.n; i++) {
        c.xyz[3 * i] += 1e6;
        c.xyz[3 * i + 1] -= 3e5;
        c.xyz[3 * i + 2] += 7;
        for (int d = 0; d < 3; d++) { /* rounding must not leave the box */
            double v = c.xyz[3 * i + d];
            c.xyz[3 * i + d] = v < far[2 * d] ? far[2 * d] : v > far[2 * d + 1] ? far[2 * d + 1] : v;
        }
    }
    compare_periodic(&pos, far, axes[0], 0.07, whats[2], NULL, 0, NULL, NULL, "far box");
    free(c.xyz);
    /* a lattice whose pairs sit exactly at r across the faces */
    cloud l = make_cloud(1000);
    for (size_t i = 0; i < l.n; i++) {
        l.xyz[3 * i] = 0.1 * (double)(i % 10);
        l.xyz[3 * i + 1] = 0.1 * (double)(i / 10 % 10);
        l.xyz[3 * i + 2] = 0.1 * (double)(i / 100);
    }
    sphnb_positions lat = {l.xyz, l.n, SPHNB_FLOAT64, 0};
    const double lbox[6] = {0, 1, 0, 1, 0, 1};
    compare_periodic(&lat, lbox, axes[0], 0.1, whats[0], NULL, 0, NULL, NULL, "lattice at r");
    compare_periodic(&lat, lbox, axes[0], 0.2, whats[2], NULL, 0, NULL, NULL, "lattice at 2r");
    /* sets, a table and masks, labelled */
    uint8_t *set_of = malloc(l.n), *mask = malloc(l.n);
    assert_non_null(set_of);
    assert_non_null(mask);
    for (size_t i = 0; i < l.n; i++) {
        set_of[i] = (uint8_t)(i * 7 % 3);
        mask[i] = (uint8_t)(i % 11 == 0 ? SPHNB_MASK_CANDIDATE : 3);
    }
    const uint8_t table[9] = {1, 1, 0, 1, 0, 1, 1, 1, 1};
    compare_periodic(&lat, lbox, axes[1], 0.15, whats[0], set_of, 3, table, mask, "labelled");
    compare_periodic(&lat, lbox, axes[0], 0.15, whats[2], set_of, 3, table, mask,
                     "labelled, images");
    /* smoothing lengths in the box */
    double *h = malloc(l.n * sizeof *h);
    assert_non_null(h);
    for (size_t i = 0; i < l.n; i++) h[i] = i % 5 == 0 ? 0.21 : 0.1 + 0.01 * (double)(i % 7);
    for (int def = SPHNB_DEFINITION_GATHER; def <= SPHNB_DEFINITION_MEAN; def++) {
        sphnb_context *cpu_h = NULL;
        sphnb_config cfg;
        sphnb_config_init(&cfg);
        cfg.backend = SPHNB_BACKEND_CPU;
        assert_int_equal(sphnb_create(&cfg, &cpu_h), SPHNB_OK);
        const sphnb_result *want, *got;
        for (int b = 0; b < 2; b++) {
            sphnb_context *ctx = b ? glsl_ctx : cpu_h;
            assert_int_equal(sphnb_set_periodic_box(ctx, lbox, axes[0]), SPHNB_OK);
            assert_int_equal(sphnb_set_smoothing_lengths(ctx, h, SPHNB_FLOAT64, 0, 2.0, def),
                             SPHNB_OK);
            assert_int_equal(sphnb_search(ctx, &lat, 0.0,
                                          SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_PAIR_IMAGES |
                                              SPHNB_SORTED,
                                          b ? &got : &want),
                             SPHNB_OK);
        }
        assert_int_equal(got->backend, SPHNB_BACKEND_GLSL);
        check_equal(want, got, SPHNB_COUNTS | SPHNB_PAIRS);
        assert_memory_equal(want->pair_images, got->pair_images, want->pair_count);
        assert_int_equal(sphnb_set_smoothing_lengths(glsl_ctx, NULL, SPHNB_FLOAT64, 0, 1.0,
                                                     SPHNB_DEFINITION_GATHER),
                         SPHNB_OK);
        assert_int_equal(sphnb_set_periodic_box(glsl_ctx, NULL, 0), SPHNB_OK);
        sphnb_destroy(cpu_h);
    }
    free(h);
    free(set_of);
    free(mask);
    free(l.xyz);
}

/* Particles labelled by set (sphnb_search_labelled), interleaved so that the
 * library groups them: GLSL gives the CPU's result in the caller's order. */
static void sets_labelled(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    cloud c = uniform_cloud(12000, 1.0, 77);
    uint8_t *set_of = malloc(c.n), *mask = malloc(c.n);
    assert_non_null(set_of);
    assert_non_null(mask);
    for (size_t i = 0; i < c.n; i++) {
        set_of[i] = (uint8_t)(uniform01() * 4.0);
        mask[i] = (uint8_t)(uniform01() * 4.0);
    }
    const uint8_t active[16] = {1, 1, 0, 1, 1, 0, 0, 0, 0, 1, 1, 0, 1, 0, 0, 0};
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    sphnb_context *cpu = NULL;
    assert_int_equal(sphnb_create(&cfg, &cpu), SPHNB_OK);
    sphnb_positions pos = {c.xyz, c.n, SPHNB_FLOAT64, 0};
    const unsigned whats[3] = {SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED,
                               SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS,
                               SPHNB_COUNTS};
    for (int w = 0; w < 3; w++) {
        const sphnb_result *want = NULL, *got = NULL;
        assert_int_equal(sphnb_search_labelled(cpu, &pos, set_of, 4, active, mask, 0.03,
                                               whats[w], &want),
                         SPHNB_OK);
        sphnb_status st = sphnb_search_labelled(glsl_ctx, &pos, set_of, 4, active, mask, 0.03,
                                                whats[w], &got);
        if (st != SPHNB_OK) fail_msg("GLSL search failed: %s", sphnb_last_error(glsl_ctx));
        assert_int_equal(got->backend, SPHNB_BACKEND_GLSL);
        if (!(whats[w] & SPHNB_SORTED)) /* each backend's own order: compare the counts */
            check_equal(want, got, SPHNB_COUNTS);
        else
            check_equal(want, got, whats[w]);
    }
    sphnb_destroy(cpu);
    free(set_of);
    free(mask);
    free(c.xyz);
}

/* A fluid block in a tank: fluid (jittered lattice, spacing dp) from 2 dp on
 * along every axis, in the corner of the tank's floor and four walls (two
 * layers thick at 0 and dp, and at cells + 2 and cells + 3 dp; height
 * cells / 2 + 4 dp). */
typedef struct tank {
    cloud fluid, wall;
} tank;

static tank make_tank(int fx, int fy, int fz, int cells, double dp, uint64_t seed)
{
    tank t;
    rng_state = seed;
    t.fluid = make_cloud((size_t)fx * (size_t)fy * (size_t)fz);
    size_t i = 0;
    for (int z = 0; z < fz; z++)
        for (int y = 0; y < fy; y++)
            for (int x = 0; x < fx; x++, i++) {
                int v[3] = {x, y, z};
                for (int a = 0; a < 3; a++)
                    t.fluid.xyz[3 * i + a] = dp * (2.0 + v[a] + 0.2 * (uniform01() - 0.5));
            }
    int height = cells / 2 + 4;
    size_t most = (size_t)(cells + 4) * (size_t)(cells + 4) * (size_t)(height + 2);
    t.wall = make_cloud(most);
    i = 0;
    for (int z = 0; z < height; z++)
        for (int y = 0; y < cells + 4; y++)
            for (int x = 0; x < cells + 4; x++) {
                int inside = x >= 2 && x < cells + 2 && y >= 2 && y < cells + 2 && z >= 2;
                if (inside) continue;
                t.wall.xyz[3 * i] = dp * x;
                t.wall.xyz[3 * i + 1] = dp * y;
                t.wall.xyz[3 * i + 2] = dp * z;
                i++;
            }
    t.wall.n = i;
    return t;
}

static void tank_sets(const tank *t, sphnb_point_set sets[2])
{
    sets[0] = (sphnb_point_set){{t->fluid.xyz, t->fluid.n, SPHNB_FLOAT64, 0}, NULL};
    sets[1] = (sphnb_point_set){{t->wall.xyz, t->wall.n, SPHNB_FLOAT64, 0}, NULL};
}

/* Fluid + boundary with boundary -> boundary off, one-directional tables,
 * a set fully inactive, nothing active, and every combination active. */
static void sets_fluid_boundary(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    tank t = make_tank(17, 13, 11, 24, 0.02, 71); /* N = 2431 + walls: not a power of two */
    sphnb_point_set sets[2];
    tank_sets(&t, sets);
    static const struct {
        uint8_t active[4];
        const char *what;
    } tables[] = {
        {{1, 1, 1, 0}, "boundary-boundary off"},
        {{0, 1, 0, 0}, "fluid -> boundary only"},
        {{0, 0, 1, 0}, "boundary -> fluid only"},
        {{1, 1, 0, 0}, "boundary queries nothing"},
        {{1, 0, 0, 0}, "fluid only, boundary inactive"},
        {{0, 0, 0, 1}, "boundary only, fluid inactive"},
        {{0, 0, 0, 0}, "nothing active"},
        {{1, 1, 1, 1}, "everything"},
    };
    for (size_t k = 0; k < sizeof tables / sizeof *tables; k++) {
        const sphnb_result *res = compare_sets(sets, 2, tables[k].active, 0.04);
        print_message("tank %s: n %zu, pairs %llu, max %u\n", tables[k].what, res->n,
                      (unsigned long long)res->pair_count, res->max_count);
        if (k == 6) assert_int_equal(res->pair_count, 0);
        assert_int_equal(res->glsl->cpu_particles, 0); /* all on the GPU */
    }
    /* the sets the other way round, and h = r / 2 cells (dense fluid) */
    sphnb_point_set swapped[2] = {sets[1], sets[0]};
    const uint8_t off[4] = {0, 1, 1, 1};
    compare_sets(swapped, 2, off, 0.04);
    compare_sets(sets, 2, tables[0].active, 0.055);
    free(t.fluid.xyz);
    free(t.wall.xyz);
}

/* Masks: query only, candidate only and 0, mixed over the particles of one
 * set and of two, with and without an inactive combination. */
static void sets_masks(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    cloud a = uniform_cloud(5003, 1.0, 81);
    float *b = malloc(4 * 3001 * sizeof *b); /* float32, strided */
    assert_non_null(b);
    rng_state = 82;
    for (size_t i = 0; i < 4 * 3001; i++) b[i] = (float)(0.4 + 0.8 * uniform01());
    uint8_t *ma = malloc(a.n), *mb = malloc(3001);
    assert_non_null(ma);
    assert_non_null(mb);
    for (int variant = 0; variant < 5; variant++) {
        rng_state = 83 + (uint64_t)variant;
        for (size_t i = 0; i < a.n; i++) {
            /* 0: random; 1: query only; 2: candidate only; 3: all 0; 4: one role each */
            uint8_t m = (uint8_t)(uniform01() * 4.0);
            ma[i] = variant == 0 ? m
                    : variant == 1 ? SPHNB_MASK_QUERY
                    : variant == 2 ? SPHNB_MASK_CANDIDATE
                    : variant == 3 ? 0
                                   : (uint8_t)(i % 2 ? SPHNB_MASK_QUERY : SPHNB_MASK_CANDIDATE);
        }
        for (size_t i = 0; i < 3001; i++) mb[i] = (uint8_t)(uniform01() * 4.0) | 0xF0;
        sphnb_point_set one = {{a.xyz, a.n, SPHNB_FLOAT64, 0}, ma};
        const sphnb_result *res = compare_sets(&one, 1, NULL, 0.05);
        print_message("mask variant %d, one set: pairs %llu, max %u\n", variant,
                      (unsigned long long)res->pair_count, res->max_count);
        if (variant >= 1 && variant <= 3) assert_int_equal(res->pair_count, 0);
        sphnb_point_set two[2] = {{{a.xyz, a.n, SPHNB_FLOAT64, 0}, ma},
                                  {{b, 3001, SPHNB_FLOAT32, 4 * sizeof(float)}, mb}};
        const uint8_t all[4] = {1, 1, 1, 1}, off[4] = {1, 1, 1, 0};
        compare_sets(two, 2, all, 0.05);
        compare_sets(two, 2, off, 0.05);
        two[1].mask = NULL;
        compare_sets(two, 2, off, 0.05);
    }
    free(a.xyz);
    free(b);
    free(ma);
    free(mb);
}

/* 3, 5 and 32 sets with random tables and masks, mixed types; threaded host
 * completion at N >= 16384. */
static void sets_many(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    const int counts[3] = {3, 5, SPHNB_MAX_SETS};
    const size_t total[3] = {7777, 20011, 9000};
    for (int k = 0; k < 3; k++) {
        int count = counts[k];
        cloud c = uniform_cloud(total[k], 1.0, 91 + (uint64_t)k);
        float *f = malloc(3 * c.n * sizeof *f);
        uint8_t *mask = malloc(c.n);
        assert_non_null(f);
        assert_non_null(mask);
        for (size_t i = 0; i < 3 * c.n; i++) f[i] = (float)c.xyz[i];
        for (size_t i = 0; i < c.n; i++) mask[i] = (uint8_t)(1 + uniform01() * 3.0);
        sphnb_point_set sets[SPHNB_MAX_SETS];
        size_t at = 0;
        for (int s = 0; s < count; s++) {
            size_t m = s == count - 1 ? c.n - at : c.n / (size_t)count - (size_t)(s % 3);
            if (s % 2)
                sets[s] = (sphnb_point_set){{f + 3 * at, m, SPHNB_FLOAT32, 0}, mask + at};
            else
                sets[s] = (sphnb_point_set){{c.xyz + 3 * at, m, SPHNB_FLOAT64, 0},
                                            s == 2 ? NULL : mask + at};
            at += m;
        }
        uint8_t active[SPHNB_MAX_SETS * SPHNB_MAX_SETS];
        for (int q = 0; q < count * count; q++) active[q] = uniform01() < 0.4;
        active[1] = active[count] = active[count + 2] = 1; /* 0 -> 1, 1 -> 0, 1 -> 2 */
        active[0] = active[2 * count + 1] = 0;             /* not 0 -> 0, not 2 -> 1 */
        for (int c2 = 0; c2 < count; c2++) active[(count - 1) * count + c2] = 0;
        for (int q2 = 0; q2 < count; q2++) active[q2 * count + count - 1] = 0; /* last: out */
        double r = 0.8 / cbrt((double)c.n);
        const sphnb_result *res = compare_sets(sets, count, active, r);
        print_message("%d sets, n %zu: pairs %llu, max %u\n", count, c.n,
                      (unsigned long long)res->pair_count, res->max_count);
        for (int threads = 1; threads <= 3; threads += 2) {
            sphnb_context *ctx = glsl_context(threads, 0);
            compare_sets_with(ctx, sets, count, active, r);
            sphnb_destroy(ctx);
        }
        free(c.xyz);
        free(f);
        free(mask);
    }
}

/* Rows longer than K under filtering: completed on the CPU, widened to more
 * draws, and capped (kept rows a subset of the exact ones, counts alone
 * agreeing with the full search); a sparse domain (per-cell ranges). */
static void sets_long_rows(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    tank t = make_tank(15, 15, 12, 20, 0.02, 101);
    sphnb_point_set sets[2];
    tank_sets(&t, sets);
    uint8_t *mask = malloc(t.fluid.n);
    assert_non_null(mask);
    for (size_t i = 0; i < t.fluid.n; i++) mask[i] = (uint8_t)(i % 7 ? 3 : 1);
    sets[0].mask = mask;
    const uint8_t off[4] = {1, 1, 1, 0};
    const int widths[] = {1, 8, 28, 30};
    for (int w = 0; w < 4; w++) {
        sphnb_context *ctx = glsl_context(0, widths[w]);
        const sphnb_result *res = compare_sets_with(ctx, sets, 2, off, 0.05);
        print_message("K = %d: completed on CPU %llu\n", widths[w],
                      (unsigned long long)res->glsl->cpu_particles);
        if (widths[w] < 20) assert_true(res->glsl->cpu_particles > 0);
        setenv("SPHNB_GLSL_WIDEN", "1", 1);
        compare_sets_with(ctx, sets, 2, off, 0.05);
        unsetenv("SPHNB_GLSL_WIDEN");
        sphnb_destroy(ctx);
    }
    /* capped */
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    sphnb_context *cpu = NULL, *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &cpu), SPHNB_OK);
    cfg.backend = SPHNB_BACKEND_GLSL;
    cfg.glsl_capped = 1;
    cfg.glsl_row_width = 12;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    const unsigned all = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED;
    const sphnb_result *want = NULL, *got = NULL;
    assert_int_equal(sphnb_search_sets(cpu, sets, 2, off, 0.05, all, &want), SPHNB_OK);
    assert_int_equal(sphnb_search_sets(ctx, sets, 2, off, 0.05, all, &got), SPHNB_OK);
    assert_true(got->glsl->truncated_particles > 0);
    for (size_t i = 0; i < got->n; i++) {
        uint64_t e0 = want->list_offsets[i], e1 = want->list_offsets[i + 1];
        assert_int_equal(got->list_offsets[i + 1] - got->list_offsets[i], got->counts[i]);
        for (uint64_t q = got->list_offsets[i], p = e0; q < got->list_offsets[i + 1]; q++) {
            while (p < e1 && want->list_indices[p] < got->list_indices[q]) p++;
            assert_true(p < e1 && want->list_indices[p] == got->list_indices[q]);
        }
    }
    for (uint64_t q = 0, p = 0; q < got->pair_count; q++) { /* pairs: a subset */
        while (p < want->pair_count &&
               (want->pairs[2 * p] < got->pairs[2 * q] ||
                (want->pairs[2 * p] == got->pairs[2 * q] &&
                 want->pairs[2 * p + 1] < got->pairs[2 * q + 1])))
            p++;
        assert_true(p < want->pair_count && want->pairs[2 * p] == got->pairs[2 * q] &&
                    want->pairs[2 * p + 1] == got->pairs[2 * q + 1]);
    }
    uint64_t pairs = got->pair_count;
    uint32_t *counts = malloc(got->n * sizeof *counts);
    assert_non_null(counts);
    memcpy(counts, got->counts, got->n * sizeof *counts);
    assert_int_equal(sphnb_search_sets(ctx, sets, 2, off, 0.05, SPHNB_COUNTS, &got), SPHNB_OK);
    assert_int_equal(got->pair_count, pairs);
    assert_memory_equal(got->counts, counts, got->n * sizeof *counts);
    free(counts);
    sphnb_destroy(ctx);
    sphnb_destroy(cpu);
    /* sparse: two tanks far apart (per-cell ranges instead of the dense table) */
    tank far = make_tank(6, 6, 6, 8, 0.02, 102);
    for (size_t i = 0; i < 3 * far.fluid.n; i++) far.fluid.xyz[i] += 50.0;
    sphnb_point_set apart[3];
    tank_sets(&t, apart);
    apart[2] = (sphnb_point_set){{far.fluid.xyz, far.fluid.n, SPHNB_FLOAT64, 0}, NULL};
    const uint8_t table[9] = {1, 1, 0, 1, 0, 0, 0, 0, 1};
    const sphnb_result *res = compare_sets(apart, 3, table, 0.05);
    print_message("sparse domain: pairs %llu\n", (unsigned long long)res->pair_count);
    free(mask);
    free(t.fluid.xyz);
    free(t.wall.xyz);
    free(far.fluid.xyz);
    free(far.wall.xyz);
}

/* The DualSPHysics frame: fluid + boundary with boundary -> boundary off,
 * fluid only, and every combination. */
static void sets_real_frame(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    cloud fluid = {0, NULL}, bound = {0, NULL};
    char path[1024];
    snprintf(path, sizeof path, "%s/dualsphysics/PartFluid_0060.vtk", data_folder());
    int ok = read_vtk_points(path, &fluid);
    snprintf(path, sizeof path, "%s/dualsphysics/PartBound_0060.vtk", data_folder());
    ok = ok && read_vtk_points(path, &bound);
    if (!ok) {
        free(fluid.xyz);
        free(bound.xyz);
        print_message("skipped: no DualSPHysics frame under %s\n", data_folder());
        skip();
    }
    sphnb_point_set sets[2] = {{{fluid.xyz, fluid.n, SPHNB_FLOAT64, 0}, NULL},
                               {{bound.xyz, bound.n, SPHNB_FLOAT64, 0}, NULL}};
    const uint8_t tables[3][4] = {{1, 1, 1, 0}, {1, 0, 0, 0}, {1, 1, 1, 1}};
    for (int k = 0; k < 3; k++) {
        const sphnb_result *res = compare_sets(sets, 2, tables[k], 0.034641);
        print_message("DualSPHysics %s: pairs %llu, max %u\n",
                      k == 0 ? "bb off" : k == 1 ? "fluid only" : "all", 
                      (unsigned long long)res->pair_count, res->max_count);
        if (k == 1) assert_int_equal(2 * res->pair_count, 46468); /* the README's count */
    }
    free(fluid.xyz);
    free(bound.xyz);
}

/* ---- allocator, progress, concurrency ---- */

typedef struct counting {
    long live, total;
    pthread_t owner;
    int foreign; /* calls from a thread other than the caller's */
    long fail_at; /* fail the n-th allocation (1-based), 0 = never */
} counting;

static void *count_alloc(size_t size, void *user)
{
    counting *c = user;
    if (!pthread_equal(pthread_self(), c->owner)) c->foreign++;
    if (c->fail_at && ++c->total == c->fail_at) return NULL;
    if (!c->fail_at) c->total++;
    void *p = malloc(size);
    if (p) c->live++;
    return p;
}

static void count_free(void *block, void *user)
{
    counting *c = user;
    if (!pthread_equal(pthread_self(), c->owner)) c->foreign++;
    if (block) c->live--;
    free(block);
}

/* Every block goes back to the allocator, which is only ever called from the
 * caller's thread (never the GL thread); failed allocations at any point
 * fail the search cleanly and leave the context usable. */
static void allocator_use(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    counting c = {0, 0, pthread_self(), 0, 0};
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    cfg.allocator.allocate = count_alloc;
    cfg.allocator.deallocate = count_free;
    cfg.allocator.user = &c;
    cfg.glsl_row_width = 8; /* long rows too */
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    cloud pts = uniform_cloud(3000, 1.0, 4);
    sphnb_positions pos = {pts.xyz, pts.n, SPHNB_FLOAT64, 0};
    const sphnb_result *res = NULL;
    assert_int_equal(
        sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, &res), SPHNB_OK);
    long allocations = c.total;
    assert_true(allocations > 0);
    for (long k = 1; k <= allocations; k += 3) {
        c.fail_at = k;
        c.total = 0;
        sphnb_status st =
            sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, &res);
        if (st != SPHNB_OK) {
            assert_int_equal(st, SPHNB_ERR_OUT_OF_MEMORY);
            assert_null(res);
        }
    }
    c.fail_at = 0;
    compare_with(ctx, &pos, 0.1, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS);
    sphnb_destroy(ctx);
    assert_int_equal(c.live, 0);
    assert_int_equal(c.foreign, 0);
    free(pts.xyz);
}

static int stop_at_count(sphnb_phase phase, double fraction, void *user)
{
    (void)fraction;
    (*(int *)user)++;
    return phase == SPHNB_PHASE_COUNT;
}

static void progress_abort(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    int calls = 0;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    cfg.progress = stop_at_count;
    cfg.progress_user = &calls;
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    cloud pts = uniform_cloud(5000, 1.0, 5);
    sphnb_positions pos = {pts.xyz, pts.n, SPHNB_FLOAT64, 0};
    const sphnb_result *res = NULL;
    assert_int_equal(sphnb_search(ctx, &pos, 0.05, SPHNB_PAIRS, &res), SPHNB_ERR_ABORTED);
    assert_null(res);
    assert_true(calls >= 3);
    sphnb_destroy(ctx);
    free(pts.xyz);
}

typedef struct concurrent_job {
    cloud pts;
    int ok;
} concurrent_job;

static void *concurrent_search(void *arg)
{
    concurrent_job *job = arg;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    sphnb_context *gpu = NULL, *cpu = NULL;
    cfg.backend = SPHNB_BACKEND_GLSL;
    if (sphnb_create(&cfg, &gpu) != SPHNB_OK) return NULL;
    cfg.backend = SPHNB_BACKEND_CPU;
    if (sphnb_create(&cfg, &cpu) != SPHNB_OK) return NULL;
    sphnb_positions pos = {job->pts.xyz, job->pts.n, SPHNB_FLOAT64, 0};
    job->ok = 1;
    for (int k = 0; k < 3; k++) {
        const sphnb_result *a = NULL, *b = NULL;
        if (sphnb_search(gpu, &pos, 0.05, SPHNB_PAIRS | SPHNB_SORTED, &a) != SPHNB_OK ||
            sphnb_search(cpu, &pos, 0.05, SPHNB_PAIRS | SPHNB_SORTED, &b) != SPHNB_OK ||
            a->pair_count != b->pair_count ||
            memcmp(a->pairs, b->pairs, 2 * a->pair_count * sizeof *a->pairs) != 0)
            job->ok = 0;
    }
    sphnb_destroy(gpu);
    sphnb_destroy(cpu);
    return NULL;
}

/* Contexts on different threads search at the same time, each with its own
 * GL thread and EGL context. */
static void concurrent_contexts(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    concurrent_job jobs[3];
    pthread_t threads[3];
    for (int t = 0; t < 3; t++) {
        jobs[t].pts = uniform_cloud(4000 + 1000 * (size_t)t, 1.0, 50 + (uint64_t)t);
        jobs[t].ok = 0;
    }
    for (int t = 0; t < 3; t++)
        assert_int_equal(pthread_create(&threads[t], NULL, concurrent_search, &jobs[t]), 0);
    for (int t = 0; t < 3; t++) pthread_join(threads[t], NULL);
    for (int t = 0; t < 3; t++) {
        assert_true(jobs[t].ok);
        free(jobs[t].pts.xyz);
    }
}

/* AUTO picks GLSL only on a hardware GPU; on llvmpipe it runs the CPU. */
static void auto_choice(void **state)
{
    (void)state;
    REQUIRE_GLSL();
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    cloud c = uniform_cloud(2000, 1.0, 9);
    sphnb_positions pos = {c.xyz, c.n, SPHNB_FLOAT64, 0};
    const sphnb_result *res = NULL;
    assert_int_equal(sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS, &res), SPHNB_OK);
    print_message("auto: %s (%s)\n", sphnb_backend_name(res->backend), res->backend_reason);
    assert_non_null(strstr(res->backend_reason, "auto"));
    if (strstr(res->backend_reason, "software") || strstr(res->backend_reason, "fewer"))
        assert_int_equal(res->backend, SPHNB_BACKEND_CPU);
    sphnb_destroy(ctx);
    free(c.xyz);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(single_particle),   cmocka_unit_test(uniform_cases),
        cmocka_unit_test(clustered),         cmocka_unit_test(lattice_at_radius),
        cmocka_unit_test(sheet_and_line),    cmocka_unit_test(identical_points),
        cmocka_unit_test(far_from_origin),   cmocka_unit_test(float32_input),
        cmocka_unit_test(dam_break_block),   cmocka_unit_test(row_width),
        cmocka_unit_test(repeated_searches), cmocka_unit_test(skin_steps),
        cmocka_unit_test(foreign_context),
        cmocka_unit_test(device_selection),  cmocka_unit_test(auto_choice),
        cmocka_unit_test(near_radius),       cmocka_unit_test(real_frames),
        cmocka_unit_test(capped_rows),       cmocka_unit_test(allocator_use),
        cmocka_unit_test(progress_abort),    cmocka_unit_test(concurrent_contexts),
        cmocka_unit_test(sets_fluid_boundary), cmocka_unit_test(sets_masks),
        cmocka_unit_test(sets_many),         cmocka_unit_test(sets_long_rows),
        cmocka_unit_test(sets_real_frame),   cmocka_unit_test(sets_labelled),
        cmocka_unit_test(periodic_boxes),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
