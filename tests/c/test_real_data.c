/*
 * Real SPH frames (see shared/data/README.md), read from their folder in
 * place and never copied into the repository:
 *   splishsplash/dam_break_frame_23_24389_particles.vtk  legacy VTK, BINARY
 *   dualsphysics/PartFluid_0060.vtk, PartBound_0060.vtk  legacy VTK, BINARY
 *   trixiparticles/fluid_1_0.vtu                         XML, appended raw, zlib
 * Each is checked against the numbers in that README and against the brute
 * force. The folder is $SPHNB_SHARED_DATA, else the one CMake was configured
 * with (SPHNB_SHARED_DATA cache variable); tests skip when it is absent.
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

#if SPHNB_TEST_HAVE_ZLIB
#include <zlib.h>
#endif

static const char *data_dir;
static int skipped; /* tests skipped for missing data */

static char *read_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    size_t cap = 1 << 16, n = 0;
    char *buf = malloc(cap + 1);
    size_t got;
    while (buf && (got = fread(buf + n, 1, cap - n, f)) > 0) {
        n += got;
        if (n == cap) {
            char *b = realloc(buf, 2 * cap + 1);
            if (!b) {
                free(buf);
                buf = NULL;
                break;
            }
            buf = b;
            cap *= 2;
        }
    }
    fclose(f);
    if (buf) buf[n] = '\0';
    *len = n;
    return buf;
}

/* Reads the file or skips the current test with a message. */
static char *read_or_skip(const char *rel, size_t *len, char *path, size_t cap)
{
    if (!data_dir) {
        print_message("no shared data folder (set SPHNB_SHARED_DATA or configure with "
                      "-DSPHNB_SHARED_DATA=...): skipping %s\n", rel);
        skipped++;
        skip();
    }
    snprintf(path, cap, "%s/%s", data_dir, rel);
    char *buf = read_file(path, len);
    if (!buf) {
        print_message("%s not found: skipping\n", path);
        skipped++;
        skip();
    }
    return buf;
}

static uint32_t be32(const unsigned char *p)
{
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3];
}

/* Legacy VTK (ASCII or BINARY, big-endian): the POINTS array as doubles
 * (float input is widened exactly) plus whether it was float. */
static int parse_legacy_vtk(const char *buf, size_t len, point_set *ps, int *was_float)
{
    /* Header lines: title, then ASCII|BINARY on line 3. */
    const char *p = buf;
    int line = 0, binary = -1;
    while (p < buf + len && line < 3) {
        const char *e = memchr(p, '\n', (size_t)(buf + len - p));
        if (!e) return 1;
        line++;
        if (line == 3) {
            if (!strncmp(p, "BINARY", 6)) binary = 1;
            if (!strncmp(p, "ASCII", 5)) binary = 0;
        }
        p = e + 1;
    }
    if (binary < 0) return 1;
    /* The first line starting with POINTS (before any binary data). */
    const char *at = NULL;
    for (const char *q = p; q + 7 < buf + len; q++)
        if ((q == p || q[-1] == '\n') && !strncmp(q, "POINTS ", 7)) {
            at = q;
            break;
        }
    if (!at) return 1;
    unsigned long n;
    char type[16];
    if (sscanf(at, "POINTS %lu %15s", &n, type) != 2) return 1;
    int is_float = !strcmp(type, "float"), is_double = !strcmp(type, "double");
    if (!is_float && !is_double) return 1;
    *was_float = is_float;
    const char *d = memchr(at, '\n', (size_t)(buf + len - at));
    if (!d) return 1;
    d++;
    ps_init(ps);
    if (binary) {
        size_t width = is_float ? 4 : 8;
        if ((size_t)(buf + len - d) < 3 * n * width) return 1;
        const unsigned char *u = (const unsigned char *)d;
        for (unsigned long i = 0; i < n; i++) {
            double v[3];
            for (int a = 0; a < 3; a++) {
                const unsigned char *b = u + (3 * i + a) * width;
                if (is_float) {
                    uint32_t bits = be32(b);
                    float f;
                    memcpy(&f, &bits, 4);
                    v[a] = f;
                } else {
                    uint64_t bits = (uint64_t)be32(b) << 32 | be32(b + 4);
                    memcpy(&v[a], &bits, 8);
                }
            }
            ps_add(ps, v[0], v[1], v[2]);
        }
    } else {
        char *end;
        for (unsigned long i = 0; i < n; i++) {
            double v[3];
            for (int a = 0; a < 3; a++) {
                v[a] = strtod(d, &end);
                if (end == d) return 1;
                d = end;
            }
            ps_add(ps, v[0], v[1], v[2]);
        }
    }
    return 0;
}

/* Value of attribute `name` in the tag starting at `tag` (up to '>'). */
static int attribute(const char *tag, const char *name, char *out, size_t cap)
{
    const char *end = strchr(tag, '>');
    size_t nl = strlen(name);
    for (const char *q = tag; q && q < end; q++) {
        if (strncmp(q, name, nl) || q[nl] != '=' || q[nl + 1] != '"' ||
            (q > tag && q[-1] != ' ' && q[-1] != '\n' && q[-1] != '\t'))
            continue;
        const char *v = q + nl + 2, *ve = strchr(v, '"');
        if (!ve || (size_t)(ve - v) >= cap) return 1;
        memcpy(out, v, (size_t)(ve - v));
        out[ve - v] = '\0';
        return 0;
    }
    return 1;
}

/* VTK XML unstructured grid with the Points array appended raw (optionally
 * zlib-compressed, the vtkZLibDataCompressor block layout). Returns 0 on
 * success, 1 on a parse error, 2 when the layout is not supported here
 * (message in `why`). */
static int parse_vtu(const char *buf, size_t len, point_set *ps, char *why, size_t cap)
{
    char header_type[32] = "UInt32", compressor[64] = "", v[64];
    const char *file = strstr(buf, "<VTKFile");
    if (!file) return 1;
    attribute(file, "header_type", header_type, sizeof header_type);
    attribute(file, "compressor", compressor, sizeof compressor);
    if (attribute(file, "byte_order", v, sizeof v) || strcmp(v, "LittleEndian")) {
        snprintf(why, cap, "byte order is not LittleEndian");
        return 2;
    }
    const char *piece = strstr(buf, "<Piece");
    if (!piece || attribute(piece, "NumberOfPoints", v, sizeof v)) return 1;
    size_t n = strtoul(v, NULL, 10);
    const char *points = strstr(buf, "<Points>");
    const char *arr = points ? strstr(points, "<DataArray") : NULL;
    if (!arr) return 1;
    if (attribute(arr, "format", v, sizeof v) || strcmp(v, "appended")) {
        snprintf(why, cap, "Points format is not \"appended\"");
        return 2;
    }
    char type[32];
    if (attribute(arr, "type", type, sizeof type) || attribute(arr, "offset", v, sizeof v))
        return 1;
    size_t offset = strtoul(v, NULL, 10);
    int is_f32 = !strcmp(type, "Float32");
    if (!is_f32 && strcmp(type, "Float64")) return 1;
    const char *app = strstr(buf, "<AppendedData");
    if (!app) return 1;
    if (!attribute(app, "encoding", v, sizeof v) && strcmp(v, "raw")) {
        snprintf(why, cap, "appended encoding \"%s\" is not raw", v);
        return 2;
    }
    const char *underscore = strchr(app, '_');
    if (!underscore) return 1;
    const unsigned char *base = (const unsigned char *)underscore + 1 + offset;
    const unsigned char *limit = (const unsigned char *)buf + len;
    size_t hw = !strcmp(header_type, "UInt64") ? 8 : 4;
#define HEADER_INT(k) \
    (hw == 8 ? (uint64_t)base[8 * (k)] | (uint64_t)base[8 * (k) + 1] << 8 | \
                   (uint64_t)base[8 * (k) + 2] << 16 | (uint64_t)base[8 * (k) + 3] << 24 | \
                   (uint64_t)base[8 * (k) + 4] << 32 | (uint64_t)base[8 * (k) + 5] << 40 | \
                   (uint64_t)base[8 * (k) + 6] << 48 | (uint64_t)base[8 * (k) + 7] << 56 \
             : (uint64_t)base[4 * (k)] | (uint64_t)base[4 * (k) + 1] << 8 | \
                   (uint64_t)base[4 * (k) + 2] << 16 | (uint64_t)base[4 * (k) + 3] << 24)
    size_t width = is_f32 ? 4 : 8, want = 3 * n * width;
    unsigned char *raw = malloc(want ? want : 1);
    if (!raw) return 1;
    if (compressor[0] == '\0') {
        if (base + hw > limit || HEADER_INT(0) != want || base + hw + want > limit) {
            free(raw);
            return 1;
        }
        memcpy(raw, base + hw, want);
    } else if (!strcmp(compressor, "vtkZLibDataCompressor")) {
#if SPHNB_TEST_HAVE_ZLIB
        if (base + 3 * hw > limit) {
            free(raw);
            return 1;
        }
        uint64_t blocks = HEADER_INT(0), block_size = HEADER_INT(1), last = HEADER_INT(2);
        const unsigned char *data = base + (3 + blocks) * hw;
        size_t done = 0;
        for (uint64_t b = 0; b < blocks; b++) {
            uint64_t csize = HEADER_INT(3 + b);
            uLongf out = (uLongf)(b + 1 == blocks && last ? last : block_size);
            if (data + csize > limit || done + out > want ||
                uncompress(raw + done, &out, data, (uLong)csize) != Z_OK) {
                free(raw);
                return 1;
            }
            done += out;
            data += csize;
        }
        if (done != want) {
            free(raw);
            return 1;
        }
#else
        free(raw);
        snprintf(why, cap, "zlib-compressed and the tests were built without zlib");
        return 2;
#endif
    } else {
        free(raw);
        snprintf(why, cap, "compressor %s is not supported", compressor);
        return 2;
    }
#undef HEADER_INT
    ps_init(ps);
    for (size_t i = 0; i < n; i++) {
        double c[3];
        for (int a = 0; a < 3; a++) {
            if (is_f32) {
                float f;
                memcpy(&f, raw + (3 * i + a) * 4, 4);
                c[a] = f;
            } else {
                memcpy(&c[a], raw + (3 * i + a) * 8, 8);
            }
        }
        ps_add(ps, c[0], c[1], c[2]);
    }
    free(raw);
    return 0;
}

/* The README's numbers, then every flag combination against the brute
 * force, with 1 and 2 threads. */
static void check_frame(point_set *ps, sphnb_scalar type, double r, size_t n,
                        uint64_t directed, double mean2dp, uint32_t max, const char *name)
{
    assert_int_equal(ps->n, n);
    sphnb_positions pos = ps_positions(ps, type);
    ref_result ref;
    assert_int_equal(ref_search(&pos, r, &ref), 0);
    /* The brute force reproduces the README first. */
    if (ref.pair_count * 2 != directed || ref.max_count != max ||
        fabs(ref.mean_count - mean2dp) > 0.005 + 1e-9)
        fail_msg("%s: brute force gives %llu directed pairs, mean %.4f, max %u; README says "
                 "%llu, %.2f, %u", name, (unsigned long long)(2 * ref.pair_count),
                 ref.mean_count, ref.max_count, (unsigned long long)directed, mean2dp, max);
    for (int threads = 1; threads <= 2; threads++) {
        sphnb_context *ctx = make_context(threads, NULL);
        const sphnb_result *res;
        assert_int_equal(sphnb_search(ctx, &pos, r, SPHNB_COUNTS, &res), SPHNB_OK);
        if (res->pair_count * 2 != directed || res->max_count != max ||
            fabs(res->mean_count - mean2dp) > 0.005 + 1e-9)
            fail_msg("%s: library gives %llu directed pairs, mean %.4f, max %u; README says "
                     "%llu, %.2f, %u", name, (unsigned long long)(2 * res->pair_count),
                     res->mean_count, res->max_count, (unsigned long long)directed, mean2dp,
                     max);
        char label[128];
        snprintf(label, sizeof label, "%s, threads=%d", name, threads);
        search_all_flags_ref(ctx, &pos, r, &ref, label);
        sphnb_destroy(ctx);
    }
    ref_free(&ref);
}

/* The pairs of `all` (fluid then boundary, sorted) without the
 * boundary-boundary ones, in order: what a search with boundary->boundary
 * off must give. */
static void expect_no_bb(const sphnb_result *all, size_t nf, uint32_t **out, uint64_t *count)
{
    *out = malloc((2 * all->pair_count + 1) * sizeof **out);
    *count = 0;
    for (uint64_t k = 0; k < all->pair_count; k++)
        if (all->pairs[2 * k] < nf) { /* i < j: i in the fluid keeps the pair */
            (*out)[2 * *count] = all->pairs[2 * k];
            (*out)[2 * *count + 1] = all->pairs[2 * k + 1];
            ++*count;
        }
}

/* Fluid and boundary as two point sets with boundary->boundary off: the
 * pairs are the unfiltered search's minus the boundary-boundary ones; then a
 * context with a skin over three steps of small moves (the boundary still,
 * as in a solver) gives every step what a fresh context gives. */
static void check_frame_sets(const point_set *fluid, const point_set *bound, double r)
{
    const uint8_t no_bb[4] = {1, 1, 1, 0};
    point_set all;
    ps_init(&all);
    for (size_t i = 0; i < fluid->n; i++)
        ps_add(&all, fluid->xyz[3 * i], fluid->xyz[3 * i + 1], fluid->xyz[3 * i + 2]);
    for (size_t i = 0; i < bound->n; i++)
        ps_add(&all, bound->xyz[3 * i], bound->xyz[3 * i + 1], bound->xyz[3 * i + 2]);
    sphnb_context *plain = make_context(2, NULL);
    sphnb_positions pos = ps_positions(&all, SPHNB_FLOAT64);
    const sphnb_result *u;
    assert_int_equal(sphnb_search(plain, &pos, r, SPHNB_PAIRS | SPHNB_SORTED, &u), SPHNB_OK);
    uint32_t *want;
    uint64_t want_count;
    expect_no_bb(u, fluid->n, &want, &want_count);
    sphnb_point_set sets[2] = {{{all.xyz, fluid->n, SPHNB_FLOAT64, 0}, NULL},
                               {{all.xyz + 3 * fluid->n, bound->n, SPHNB_FLOAT64, 0}, NULL}};
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = 2;
    cfg.skin = 0.1;
    sphnb_context *skin;
    assert_int_equal(sphnb_create(&cfg, &skin), SPHNB_OK);
    const unsigned everything = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED;
    int reused = 0;
    for (int step = 0; step < 4; step++) {
        const sphnb_result *f, *k;
        assert_int_equal(sphnb_search_sets(plain, sets, 2, no_bb, r, everything, &f), SPHNB_OK);
        if (step == 0) {
            assert_int_equal(f->pair_count, want_count);
            assert_memory_equal(f->pairs, want, 2 * want_count * sizeof *want);
        }
        assert_int_equal(sphnb_search_sets(skin, sets, 2, no_bb, r, everything, &k), SPHNB_OK);
        reused += k->skin_reused;
        char label[64];
        snprintf(label, sizeof label, "DualSPHysics sets, skin step %d", step);
        /* the skin's result against the plain one's, searched again */
        const sphnb_result *again;
        sphnb_context *fresh = make_context(2, NULL);
        assert_int_equal(sphnb_search_sets(fresh, sets, 2, no_bb, r, everything, &again), SPHNB_OK);
        assert_int_equal(compare_results(k, again, everything, label), 0);
        sphnb_destroy(fresh);
        for (size_t i = 0; i < fluid->n; i++) /* the fluid moves 0.1% of r a step */
            all.xyz[3 * i + 2] -= 0.001 * r * (double)(1 + i % 2);
    }
    assert_int_equal(reused, 3);
    free(want);
    sphnb_destroy(skin);
    sphnb_destroy(plain);
    ps_free(&all);
}

static void test_splishsplash_dam_break(void **state)
{
    (void)state;
    char path[1024];
    size_t len;
    char *buf =
        read_or_skip("splishsplash/dam_break_frame_23_24389_particles.vtk", &len, path, sizeof path);
    point_set ps;
    int was_float = 0;
    int rc = parse_legacy_vtk(buf, len, &ps, &was_float);
    free(buf);
    if (rc) fail_msg("%s: cannot parse the legacy VTK points", path);
    assert_true(was_float);
    check_frame(&ps, SPHNB_FLOAT32, 0.1, 24389, 828506, 33.97, 48, "SPlisHSPlasH dam break");
    ps_free(&ps);
}

static void test_dualsphysics_fluid_and_boundary(void **state)
{
    (void)state;
    char path[1024];
    size_t len;
    char *buf = read_or_skip("dualsphysics/PartFluid_0060.vtk", &len, path, sizeof path);
    point_set fluid, bound;
    int was_float = 0;
    int rc = parse_legacy_vtk(buf, len, &fluid, &was_float);
    free(buf);
    if (rc) fail_msg("%s: cannot parse the legacy VTK points", path);
    assert_true(was_float);
    const double r = 0.034641;
    check_frame(&fluid, SPHNB_FLOAT32, r, 592, 46468, 78.49, 176, "DualSPHysics fluid");

    buf = read_or_skip("dualsphysics/PartBound_0060.vtk", &len, path, sizeof path);
    rc = parse_legacy_vtk(buf, len, &bound, &was_float);
    free(buf);
    if (rc) fail_msg("%s: cannot parse the legacy VTK points", path);
    assert_int_equal(bound.n, 2193);
    /* Fluid and boundary in one search: brute force only (no README numbers). */
    point_set all;
    ps_init(&all);
    for (size_t i = 0; i < fluid.n; i++)
        ps_add(&all, fluid.xyz[3 * i], fluid.xyz[3 * i + 1], fluid.xyz[3 * i + 2]);
    for (size_t i = 0; i < bound.n; i++)
        ps_add(&all, bound.xyz[3 * i], bound.xyz[3 * i + 1], bound.xyz[3 * i + 2]);
    sphnb_context *ctx = make_context(2, NULL);
    sphnb_positions pos = ps_positions(&all, SPHNB_FLOAT32);
    search_all_flags(ctx, &pos, r, "DualSPHysics fluid + boundary");
    pos = ps_positions(&bound, SPHNB_FLOAT32);
    search_all_flags(ctx, &pos, r, "DualSPHysics boundary (a lattice: ties at r)");
    sphnb_destroy(ctx);
    check_frame_sets(&fluid, &bound, r);
    ps_free(&all);
    ps_free(&fluid);
    ps_free(&bound);
}

static void test_trixiparticles_2d(void **state)
{
    (void)state;
    char path[1024], why[160] = "";
    size_t len;
    char *buf = read_or_skip("trixiparticles/fluid_1_0.vtu", &len, path, sizeof path);
    point_set ps;
    int rc = parse_vtu(buf, len, &ps, why, sizeof why);
    free(buf);
    if (rc == 2) {
        print_message("%s: %s: skipping\n", path, why);
        skipped++;
        skip();
    }
    if (rc) fail_msg("%s: cannot parse the VTU points", path);
    for (size_t i = 0; i < ps.n; i++) assert_true(ps.xyz[3 * i + 2] == 0.0); /* 2D */
    check_frame(&ps, SPHNB_FLOAT64, 0.048, 1250, 23370, 18.70, 20, "TrixiParticles 2D");
    ps_free(&ps);
}

int main(int argc, char **argv)
{
    const char *candidates[] = {getenv("SPHNB_SHARED_DATA"),
                                getenv("SPHNB_SHARED_DATA_CONFIGURED"),
                                argc > 1 ? argv[1] : NULL};
    for (int k = 0; k < 3 && !data_dir; k++)
        if (candidates[k] && candidates[k][0]) data_dir = candidates[k];
    if (data_dir) print_message("shared data: %s\n", data_dir);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_splishsplash_dam_break),
        cmocka_unit_test(test_dualsphysics_fluid_and_boundary),
        cmocka_unit_test(test_trixiparticles_2d),
    };
    int failed = cmocka_run_group_tests(tests, NULL, NULL);
    /* 77: ctest reports the test as skipped (SKIP_RETURN_CODE) when nothing ran. */
    if (!failed && skipped == (int)(sizeof tests / sizeof tests[0])) return 77;
    return failed;
}
