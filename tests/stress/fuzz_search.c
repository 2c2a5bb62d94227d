/*
 * Fuzz target of the C API: LLVMFuzzerTestOneInput decodes a search from the
 * bytes and checks the outcome against the double-precision brute force
 * (tests/c/test_reference.c). Built with libFuzzer under clang
 * (scripts/fuzz.sh) and with the standalone driver fuzz_driver.c under any
 * compiler (ctest stress_fuzz: corpus replay + bounded random mutation).
 *
 * Input: a 12-byte header, then coordinates.
 *   byte 0   bits 0-1 coordinate mode: 0 raw float64, 1 lattice float64,
 *            2 raw float32, 3 lattice float32;
 *            bits 2-4 outputs (COUNTS/PAIRS/LISTS; 0 means all three);
 *            bit 5 backend threads 2 (else 1); bit 6 interleaved stride
 *            (one padding scalar per point); bit 7 raw radius.
 *   bytes 1-8  raw radius (bit 7) or: byte 1 mantissa m, byte 2 exponent e:
 *            r = (1 + m / 16) * 2^(e - 128) -- lattice-friendly radii.
 *   byte 9   bits 0-2: lattice offset index (0, 1e3, 1e6, 1e9, -1e12, 1e15, 0.1,
 *            3e15); bits 3-5: per-particle smoothing lengths with the
 *            definition 1 gather, 2 scatter, 3 symmetric, 4 mean (else
 *            none), h_i = r * 2^((first byte of point i's data % 8) - 4)
 *            (128x, with ties), K = 1, float32 h with bit 7; bit 6 strict;
 *            checked against the brute force of the definition (not with a
 *            box or a skin; directed definitions: counts and lists)
 *   byte 10  lattice exponent: unit 2^-(byte % 48)
 *   byte 11  bit 0: SPHNB_SORTED (else the output is compared once sorted);
 *            bit 1: then a context with a skin (sphnb_config::skin, in the
 *            periodic box of bits 6-7 if any, moved points wrapped back)
 *            0.1 * (1 + bits 4-5)) searches the points, and again after
 *            every point moved by 0.25, 0.5, 0.999 or 1.5 (bits 2-3) times
 *            the (R - r) / 2 it may move while the kept candidates serve;
 *            that second result is checked against the brute force too;
 *            environment tweaks are not fuzzed (set them on the driver);
 *            bits 6-7: a periodic box (1: x, 2: x and z, 3: all axes)
 *            from the points' bounds, each periodic axis stretched to at
 *            least 2r, checked against the brute force over every image
 *            (ref_search_periodic) instead
 *   rest     raw: 8 (or 4) bytes a coordinate; lattice: int16 a coordinate,
 *            coordinate = offset + v * unit.
 * At most 2048 points. Outcomes checked:
 *   radius not finite or <= 0        -> SPHNB_ERR_INVALID_RADIUS
 *   else a non-finite coordinate     -> SPHNB_ERR_NONFINITE_POSITION naming
 *                                       the first one (index, axis)
 *   else                             -> SPHNB_OK and identical to the brute
 *                                       force for the requested outputs.
 * Inputs whose extent / r exceeds double range are searched too (the
 * libFuzzer finding reproduced by tests/stress/bug_cell_size_inf.c, fixed).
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

#define FUZZ_MAX_POINTS 2048

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static sphnb_context *contexts[2];

static sphnb_context *context_for(int threads)
{
    sphnb_context **c = &contexts[threads - 1];
    if (!*c) {
        sphnb_config cfg;
        sphnb_config_init(&cfg);
        cfg.backend = SPHNB_BACKEND_CPU;
        cfg.threads = threads;
        if (sphnb_create(&cfg, c) != SPHNB_OK) {
            fprintf(stderr, "fuzz: sphnb_create failed: %s\n", sphnb_create_error());
            abort();
        }
    }
    return *c;
}

static void check_skin(uint8_t flags, void *buf, double *xyz, const sphnb_positions *pos,
                       double r, unsigned what, int threads, size_t per_point,
                       const double *box, unsigned axes);
static void check_smoothing(uint8_t flags, const uint8_t *point_bytes, size_t in_width,
                            const double *xyz, const sphnb_positions *pos, double r,
                            unsigned what, int threads);

#define FUZZ_FAIL(...)                                                                   \
    do {                                                                                 \
        fprintf(stderr, "fuzz_search: ");                                                \
        fprintf(stderr, __VA_ARGS__);                                                    \
        fprintf(stderr, "\n");                                                           \
        abort();                                                                         \
    } while (0)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 12) return 0;
    const unsigned mode = data[0] & 3u;
    unsigned what = (data[0] >> 2) & 7u;
    if (!what) what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
    if (data[11] & 1u) what |= SPHNB_SORTED; /* else checked once sorted */
    const int threads = (data[0] & 0x20) ? 2 : 1;
    const int padded = (data[0] & 0x40) != 0;
    double r;
    if (data[0] & 0x80)
        memcpy(&r, data + 1, sizeof r);
    else
        r = ldexp(1.0 + data[1] / 16.0, (int)data[2] - 128);
    static const double offsets[8] = {0.0, 1e3, 1e6, 1e9, -1e12, 1e15, 0.1, 3e15};
    const double offset = offsets[data[9] & 7u];
    const double unit = ldexp(1.0, -(int)(data[10] % 48u));
    const uint8_t *p = data + 12;
    size_t rest = size - 12;

    const int f32 = mode >= 2, lattice = mode & 1;
    const size_t in_width = lattice ? 2 : (f32 ? 4 : 8);
    size_t n = rest / (3 * in_width);
    if (n > FUZZ_MAX_POINTS) n = FUZZ_MAX_POINTS;
    const size_t per_point = padded ? 4 : 3;
    const size_t scalar = f32 ? sizeof(float) : sizeof(double);
    void *buf = calloc(n * per_point + 1, scalar);
    double *xyz = malloc((3 * n + 1) * sizeof *xyz); /* packed doubles for the reference */
    if (!buf || !xyz) abort();
    for (size_t i = 0; i < n; i++)
        for (int a = 0; a < 3; a++) {
            const uint8_t *q = p + (3 * i + (size_t)a) * in_width;
            double v;
            if (lattice) {
                int16_t s;
                memcpy(&s, q, 2);
                v = offset + s * unit;
                if (f32) v = (float)v;
            } else if (f32) {
                float f;
                memcpy(&f, q, 4);
                v = f;
            } else {
                memcpy(&v, q, 8);
            }
            xyz[3 * i + a] = v;
            if (f32)
                ((float *)buf)[per_point * i + a] = (float)v;
            else
                ((double *)buf)[per_point * i + a] = v;
        }
    sphnb_positions pos = {buf, n, f32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64, padded ? 4 * scalar : 0};
    sphnb_context *ctx = context_for(threads);
    const sphnb_result *res = NULL;

    size_t bad_i = SIZE_MAX;
    int bad_a = 0;
    for (size_t i = 0; i < n && bad_i == SIZE_MAX; i++)
        for (int a = 0; a < 3; a++)
            if (!isfinite(xyz[3 * i + a])) {
                bad_i = i;
                bad_a = a;
                break;
            }
    /* A periodic box around the points (finite inputs and radius only). */
    static const unsigned box_axes[4] = {0, SPHNB_PERIODIC_X, SPHNB_PERIODIC_X | SPHNB_PERIODIC_Z,
                                         SPHNB_PERIODIC_X | SPHNB_PERIODIC_Y | SPHNB_PERIODIC_Z};
    unsigned axes = box_axes[data[11] >> 6];
    double box[6] = {0, 1, 0, 1, 0, 1};
    if (axes && n > 0 && bad_i == SIZE_MAX && r > 0.0 && isfinite(r)) {
        for (int a = 0; a < 3; a++) {
            double lo = INFINITY, hi = -INFINITY;
            for (size_t i = 0; i < n; i++) {
                lo = fmin(lo, xyz[3 * i + a]);
                hi = fmax(hi, xyz[3 * i + a]);
            }
            if (hi - lo < 2.0 * r) hi = lo + 2.0 * r; /* may round: checked below */
            if (!(hi - lo >= 2.0 * r) || !isfinite(hi - lo) || !(hi > lo)) axes &= ~(1u << a);
            box[2 * a] = lo;
            box[2 * a + 1] = hi;
        }
    } else {
        axes = 0;
    }
    if (axes && sphnb_set_periodic_box(ctx, box, axes) != SPHNB_OK)
        FUZZ_FAIL("box refused: %s", sphnb_last_error(ctx));
    sphnb_status st = sphnb_search(ctx, &pos, r, what, &res);
    if (!(r > 0.0) || !isfinite(r)) {
        if (st != SPHNB_ERR_INVALID_RADIUS)
            FUZZ_FAIL("radius %g: %s, expected SPHNB_ERR_INVALID_RADIUS", r, sphnb_status_string(st));
        if (res) FUZZ_FAIL("result not NULL on error");
    } else if (bad_i != SIZE_MAX) {
        char needle[64];
        snprintf(needle, sizeof needle, "positions[%zu].%c", bad_i, "xyz"[bad_a]);
        if (st != SPHNB_ERR_NONFINITE_POSITION || !strstr(sphnb_last_error(ctx), needle))
            FUZZ_FAIL("non-finite %s: %s (%s)", needle, sphnb_status_string(st),
                      sphnb_last_error(ctx));
    } else if (st != SPHNB_OK) {
        FUZZ_FAIL("n %zu, r %.17g: %s: %s", n, r, sphnb_status_string(st), sphnb_last_error(ctx));
    } else {
        sphnb_positions ref_pos = {xyz, n, SPHNB_FLOAT64, 0};
        ref_result ref;
        int ref_failed = axes ? ref_search_periodic(&ref_pos, r, box, axes, &ref)
                              : ref_search_quadratic(&ref_pos, r, &ref);
        if (ref_failed) abort();
        size_t problems = check_result(res, &ref, what, "fuzz");
        ref_free(&ref);
        if (problems)
            FUZZ_FAIL("n %zu, r %.17g, mode %u, what %u, threads %d, periodic %u: %zu differences "
                      "from the brute force",
                      n, r, mode, what, threads, axes, problems);
        if (axes) sphnb_set_periodic_box(ctx, NULL, 0);
        if (data[11] & 2u)
            check_skin(data[11], buf, xyz, &pos, r, what, threads, per_point, box, axes);
        else if (!axes && n > 0)
            check_smoothing(data[9], p, 3 * in_width, xyz, &pos, r, what, threads);
    }
    if (axes) sphnb_set_periodic_box(ctx, NULL, 0);
    free(buf);
    free(xyz);
    return 0;
}

/* Byte 11 bit 1: the same points through a context with a skin, then moved
 * (each along one axis, alternately up and down) and searched again. */
static void check_skin(uint8_t flags, void *buf, double *xyz, const sphnb_positions *pos,
                       double r, unsigned what, int threads, size_t per_point,
                       const double *box, unsigned axes)
{
    static const double moves[4] = {0.25, 0.5, 0.999, 1.5};
    const double skin = 0.1 * (1 + ((flags >> 4) & 3u));
    const double step = moves[(flags >> 2) & 3u] * r * skin / 2.0;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = threads;
    cfg.skin = skin;
    sphnb_context *ctx;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) abort();
    if (axes && sphnb_set_periodic_box(ctx, box, axes) != SPHNB_OK) abort();
    const sphnb_result *res;
    sphnb_status st = sphnb_search(ctx, pos, r, what, &res);
    if (st != SPHNB_OK) FUZZ_FAIL("skin %g, first search: %s: %s", skin, sphnb_status_string(st), sphnb_last_error(ctx));
    for (size_t i = 0; i < pos->count; i++) {
        const size_t a = i % 3;
        double v = xyz[3 * i + a] + ((i / 3) % 2 ? -step : step);
        if (!isfinite(v)) continue;
        if (axes >> a & 1u) { /* out through a face: wrapped back, as a solver does */
            const double lo = box[2 * a], hi = box[2 * a + 1], L = hi - lo;
            if (v > hi) v -= L;
            if (v < lo) v += L;
            v = v < lo ? lo : (v > hi ? hi : v);
            if (pos->type == SPHNB_FLOAT32 && !((float)v >= lo && (float)v <= hi)) continue;
        }
        if (pos->type == SPHNB_FLOAT32) {
            float f = (float)v;
            if (!isfinite(f)) continue;
            ((float *)buf)[per_point * i + a] = f;
            xyz[3 * i + a] = f;
        } else {
            ((double *)buf)[per_point * i + a] = v;
            xyz[3 * i + a] = v;
        }
    }
    st = sphnb_search(ctx, pos, r, what, &res);
    if (st != SPHNB_OK) FUZZ_FAIL("skin %g, moved: %s: %s", skin, sphnb_status_string(st), sphnb_last_error(ctx));
    sphnb_positions ref_pos = {xyz, pos->count, SPHNB_FLOAT64, 0};
    ref_result ref;
    if ((axes ? ref_search_periodic(&ref_pos, r, box, axes, &ref)
              : ref_search_quadratic(&ref_pos, r, &ref)) != 0)
        abort();
    size_t problems = check_result(res, &ref, what, "fuzz, skin");
    ref_free(&ref);
    if (problems)
        FUZZ_FAIL("skin %g, moved %g (re-tested %d): n %zu, r %.17g: %zu differences from the brute force",
                  skin, step, res->skin_reused, pos->count, r, problems);
    sphnb_destroy(ctx);
}

/* Byte 9 bits 3-7: the same points with per-particle smoothing lengths,
 * against a brute force of the definition (sphnb.h), in double, no FMA. */
static void check_smoothing(uint8_t flags, const uint8_t *point_bytes, size_t in_width,
                            const double *xyz, const sphnb_positions *pos, double r,
                            unsigned what, int threads)
{
    const int definition = (flags >> 3) & 7u, strict = (flags >> 6) & 1u, h32 = flags >> 7;
    if (definition < SPHNB_DEFINITION_GATHER || definition > SPHNB_DEFINITION_MEAN) return;
    const size_t n = pos->count;
    double *h = malloc((n + 1) * sizeof *h);
    float *hf = malloc((n + 1) * sizeof *hf);
    double *R = malloc((n + 1) * sizeof *R);
    uint32_t *counts = calloc(n + 1, sizeof *counts);
    uint64_t *offsets = calloc(n + 2, sizeof *offsets);
    if (!h || !hf || !R || !counts || !offsets) abort();
    for (size_t i = 0; i < n; i++) {
        h[i] = ldexp(r, (int)(point_bytes[i * in_width] % 8u) - 4);
        hf[i] = (float)h[i];
        if (h32) h[i] = hf[i];
        R[i] = 1.0 * h[i];
    }
    int h_usable = 1; /* h itself out of range (0 or Inf once scaled or rounded): not fuzzed */
    for (size_t i = 0; i < n; i++) h_usable &= h[i] > 0.0 && isfinite(h[i]);
    if (!h_usable) {
        free(h), free(hf), free(R), free(counts), free(offsets);
        return;
    }
    /* i counts j (the definition), lists ascending */
    for (int pass = 0; pass < 2; pass++) {
        uint32_t *indices = pass ? malloc((offsets[n] + 1) * sizeof *indices) : NULL;
        if (pass && !indices) abort();
        for (size_t i = 0; i < n; i++) {
            uint64_t at = pass ? offsets[i] : 0;
            for (size_t j = 0; j < n; j++) {
                if (j == i) continue;
                double dx = xyz[3 * i] - xyz[3 * j], dy = xyz[3 * i + 1] - xyz[3 * j + 1],
                       dz = xyz[3 * i + 2] - xyz[3 * j + 2];
                double d2 = dx * dx + dy * dy + dz * dz, b;
                int in_i = strict ? d2 < R[i] * R[i] : d2 <= R[i] * R[i];
                int in_j = strict ? d2 < R[j] * R[j] : d2 <= R[j] * R[j];
                int rel;
                switch (definition) {
                case SPHNB_DEFINITION_GATHER: rel = in_i; break;
                case SPHNB_DEFINITION_SCATTER: rel = in_j; break;
                case SPHNB_DEFINITION_SYMMETRIC: rel = in_i || in_j; break;
                default:
                    b = 0.5 * (R[i] + R[j]);
                    rel = strict ? d2 < b * b : d2 <= b * b;
                    break;
                }
                if (!rel) continue;
                if (pass)
                    indices[at++] = (uint32_t)j;
                else
                    counts[i]++;
            }
        }
        if (!pass) {
            for (size_t i = 0; i < n; i++) offsets[i + 1] = offsets[i] + counts[i];
            continue;
        }
        ref_result ref = {n, 0, 0, 0.0, counts, offsets, indices};
        uint32_t max = 0;
        for (size_t i = 0; i < n; i++) max = counts[i] > max ? counts[i] : max;
        ref.max_count = max;
        ref.pair_count = offsets[n] / 2;
        ref.mean_count = n ? (double)offsets[n] / (double)n : 0.0;
        unsigned asked = what;
        if (definition == SPHNB_DEFINITION_GATHER || definition == SPHNB_DEFINITION_SCATTER) {
            asked &= ~(unsigned)SPHNB_PAIRS; /* ordered pairs: counts and lists */
            if (!(asked & (SPHNB_COUNTS | SPHNB_LISTS))) asked |= SPHNB_COUNTS;
        }
        sphnb_context *ctx = context_for(threads);
        if (sphnb_set_smoothing_lengths(ctx, h32 ? (const void *)hf : (const void *)h,
                                        h32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64, 0, 1.0,
                                        (sphnb_definition)definition) != SPHNB_OK)
            FUZZ_FAIL("smoothing lengths refused: %s", sphnb_last_error(ctx));
        sphnb_set_strict(ctx, strict);
        const sphnb_result *res = NULL;
        sphnb_status st = sphnb_search(ctx, pos, 0.0, asked, &res);
        if (st != SPHNB_OK)
            FUZZ_FAIL("smoothing n %zu, r %.17g, definition %d: %s: %s", n, r, definition,
                      sphnb_status_string(st), sphnb_last_error(ctx));
        /* the result's pair_count counts ordered pairs for gather / scatter */
        if (definition == SPHNB_DEFINITION_GATHER || definition == SPHNB_DEFINITION_SCATTER)
            ref.pair_count = offsets[n];
        size_t problems = check_result(res, &ref, asked, "fuzz h");
        sphnb_set_smoothing_lengths(ctx, NULL, SPHNB_FLOAT64, 0, 1.0, SPHNB_DEFINITION_FIXED);
        sphnb_set_strict(ctx, 0);
        /* the same through a skin: the search that keeps the pairs within
         * (1 + s) max R, then one that decides the kept pairs again */
        sphnb_config cfg;
        sphnb_config_init(&cfg);
        cfg.backend = SPHNB_BACKEND_CPU;
        cfg.threads = threads;
        cfg.skin = 0.25;
        sphnb_context *skin;
        if (sphnb_create(&cfg, &skin) != SPHNB_OK) abort();
        if (sphnb_set_smoothing_lengths(skin, h32 ? (const void *)hf : (const void *)h,
                                        h32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64, 0, 1.0,
                                        (sphnb_definition)definition) != SPHNB_OK)
            abort();
        sphnb_set_strict(skin, strict);
        int kept = 0;
        for (int k = 0; k < 2 && !problems; k++) {
            st = sphnb_search(skin, pos, 0.0, asked, &res);
            if (st != SPHNB_OK)
                FUZZ_FAIL("smoothing skin, search %d: %s: %s", k, sphnb_status_string(st),
                          sphnb_last_error(skin));
            problems += check_result(res, &ref, asked, k ? "fuzz h skin, kept pairs" : "fuzz h skin");
            /* pairs kept at these very positions cover a search at them */
            if (k == 0) kept = res->backend_reason && strstr(res->backend_reason, "skin") != NULL;
            if (k == 1 && kept && !res->skin_reused)
                FUZZ_FAIL("smoothing skin: the kept pairs did not serve the same positions");
        }
        sphnb_destroy(skin);
        free(indices);
        if (problems)
            FUZZ_FAIL("smoothing n %zu, r %.17g, definition %d, strict %d, h32 %d, what %u: %zu "
                      "differences from the brute force",
                      n, r, definition, strict, h32, asked, problems);
    }
    free(h), free(hf), free(R), free(counts), free(offsets);
}
