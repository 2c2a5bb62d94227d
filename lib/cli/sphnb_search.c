/*
 * sphnb-search: fixed-radius neighbour search from the command line.
 *
 *   sphnb-search --radius R [--backend auto|cpu|glsl] [--threads T]
 *                [--counts OUT] [--pairs OUT] [--order grid|sorted]
 *                [--format f32|f64|text]
 *                [--box XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX --periodic AXES] INPUT
 *   sphnb-search --smoothing-length H.bin --support K
 *                --definition gather|scatter|symmetric|mean [--strict] ... INPUT
 *
 * With --smoothing-length each particle has its own kernel radius K * h
 * (sphnb_set_smoothing_lengths); --radius is then not given. --strict makes
 * every comparison < instead of <= (with --radius too).
 *
 * With --box and --periodic the search is periodic along AXES (any of x, y,
 * z) in that box (sphnb_set_periodic_box); a bad box, a radius over half
 * the box or a point outside it is an error, and no output file is left.
 *
 * With --sets / --active / --mask the particles are labelled by set
 * (sphnb_search_labelled, which groups them and maps the results back);
 * counts and pairs stay in INPUT's numbering.
 *
 * Prints one JSON line with the statistics of the search; writes counts
 * (N little-endian uint32) and pairs (uint32 i, j with i < j, in the
 * backend's order, or with --order sorted by i then j) when asked. Exit status 0 on success, 1 on bad input or a failed
 * search (one line on stderr says why), 2 on bad usage.
 */
#include "read_points.h"
#include "sphnb/sphnb.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

static const char usage[] =
    "usage: sphnb-search --radius R [--backend auto|cpu|glsl] [--threads T]\n"
    "                    [--counts OUT] [--pairs OUT] [--order grid|sorted]\n"
    "                    [--format f32|f64|text]\n"
    "                    [--sets IDS] [--active Q:C[,Q:C...]] [--mask MASK]\n"
    "                    [--box XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX --periodic AXES] INPUT\n"
    "       sphnb-search --smoothing-length H.bin --support K\n"
    "                    --definition gather|scatter|symmetric|mean [--strict] ... INPUT\n"
    "\n"
    "Finds, for every particle of INPUT, the others within distance R\n"
    "(|xi - xj| <= R, decided exactly in double precision, self excluded).\n"
    "\n"
    "  INPUT            raw little-endian x y z triples (.f32 / .f64), or text:\n"
    "                   CSV or whitespace columns x y z, one header line allowed;\n"
    "                   '-' reads standard input\n"
    "  --radius R       search radius, > 0\n"
    "  --backend B      auto (default), cpu or glsl\n"
    "  --threads T      worker threads, 0 = all processors (default)\n"
    "  --counts OUT     write N little-endian uint32 neighbour counts\n"
    "  --pairs OUT      write pairs as little-endian uint32 i, j (i < j); with\n"
    "                   only --counts no pair list is built\n"
    "  --order O        grid (default): in the order the backend finds them (the\n"
    "                   CPU's grid order, cell by cell), the same for every\n"
    "                   thread count; sorted: by i then j (1.5-3x slower); any\n"
    "                   is another name for grid\n"
    "  --format F       f32, f64 or text (default: from the file name)\n"
    "  --sets IDS       N little-endian uint32 set ids (0..31), one per particle\n"
    "  --active LIST    only these (query set:candidate set) combinations are\n"
    "                   searched, e.g. 0:0,0:1 for fluid 0 / boundary 1 without\n"
    "                   boundary-boundary (separated by commas, semicolons or\n"
    "                   blanks; * = every set); 'all' or 'auto': every\n"
    "                   combination, the default\n"
    "  --mask MASK      N bytes, 0 = inactive as query and candidate; counts then\n"
    "                   count, for each particle, its neighbours in the sets it\n"
    "                   is active against (0 for an inactive particle)\n"
    "  --box B          the periodic box, six numbers xmin,xmax,ymin,ymax,zmin,zmax\n"
    "  --periodic AXES  periodic along AXES, any of x y z (e.g. xz), in --box: the\n"
    "                   nearest image counts (exact in double); points must lie\n"
    "                   in [min, max] on those axes and 2R <= max - min\n"
    "  --smoothing-length H.bin  one h per particle, in the positions' format\n"
    "                   (raw f32 / f64, or text: one number a line); each particle's\n"
    "                   kernel radius is R = K * h, and --radius is not given\n"
    "  --support K      K, > 0 (Gadget hsml: 1; Phantom cubic spline: 2; SWIFT h:\n"
    "                   its kernel gamma, 1.825742 for the cubic spline in 3D)\n"
    "  --definition D   gather (j in i's kernel, d <= R_i), scatter (d <= R_j),\n"
    "                   symmetric (either), mean (d <= (R_i + R_j) / 2); gather and\n"
    "                   scatter write ordered pairs (i, j), j a neighbour of i, and\n"
    "                   \"pairs\" counts them (the sum of the counts)\n"
    "  --strict         < instead of <= in every comparison (also with --radius)\n"
    "  --version        print the version\n"
    "\n"
    "stdout: one JSON line {\"n\",\"radius\",\"pairs\",\"max_count\",\"mean_count\",\n"
    "\"backend\",\"backend_reason\",\"threads\",\"seconds\",\"write_seconds\",\"phases\"};\n"
    "seconds is the search alone: pairs are written to OUT while it runs, and the\n"
    "time spent writing them (write_seconds) is not counted in it.\n";

static void free_input(points *pts, void *h)
{
    free(h);
    free_points(pts);
}

static int fail(const char *fmt, const char *arg)
{
    fprintf(stderr, "sphnb-search: ");
    fprintf(stderr, fmt, arg);
    fputc('\n', stderr);
    return 1;
}

/* Writes `count` values little-endian, whatever the host (a little-endian
 * host writes the array as it is). Returns 1 on success. */
static int put_u32(FILE *f, const uint32_t *values, size_t count)
{
    const uint16_t one = 1;
    int ok = 1;
    size_t done = 0;
    if (*(const unsigned char *)&one == 1) {
        ok = fwrite(values, sizeof(uint32_t), count, f) == count;
        done = count;
    }
    uint32_t chunk[4096];
    while (ok && done < count) {
        size_t m = count - done < 4096 ? count - done : 4096;
        for (size_t k = 0; k < m; k++) {
            uint32_t v = values[done + k];
            unsigned char *b = (unsigned char *)&chunk[k];
            b[0] = (unsigned char)v;
            b[1] = (unsigned char)(v >> 8);
            b[2] = (unsigned char)(v >> 16);
            b[3] = (unsigned char)(v >> 24);
        }
        ok = fwrite(chunk, sizeof(uint32_t), m, f) == m;
        done += m;
    }
    return ok;
}

static int write_u32(const char *path, const uint32_t *values, size_t count)
{
    FILE *f = fopen(path, "wb");
    if (!f) return fail("cannot write %s", path);
    int ok = put_u32(f, values, count);
    if (fclose(f) != 0) ok = 0;
    if (!ok) return fail("cannot write %s", path);
    return 0;
}

/* Pairs go straight from the search to the file (sphnb_set_pair_sink), so
 * the pair list is never held in memory as a whole. */
typedef struct pair_file {
    FILE *f;
    int ok;
    double seconds; /* spent writing, taken out of the search's time */
} pair_file;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int write_pairs(const uint32_t *pairs, size_t count, void *user)
{
    pair_file *out = user;
    double start = now();
    out->ok = out->ok && put_u32(out->f, pairs, 2 * count);
    out->seconds += now() - start;
    return !out->ok; /* stops the search when the file cannot take more */
}

/* ---- point sets from --sets / --active / --mask ---- */

/* The particles' sets, table and mask for sphnb_search_labelled(), in
 * INPUT's order: the library groups the sets and maps the results back. */
typedef struct labels {
    uint8_t *set_of;  /* set id of each particle, NULL: one set */
    int set_count;
    uint8_t active[SPHNB_MAX_SETS * SPHNB_MAX_SETS];
    int has_table;
    uint8_t *mask;    /* SPHNB_MASK_* of each particle, or NULL */
} labels;

static void free_labels(labels *lb)
{
    free(lb->set_of);
    free(lb->mask);
}

/* Reads exactly `bytes` from path. */
static int read_exact(const char *path, void *out, size_t bytes, const char *what, char *error,
                      size_t cap)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(error, cap, "cannot open %s %s: %s", what, path, strerror(errno));
        return 1;
    }
    size_t got = fread(out, 1, bytes, f);
    int extra = fgetc(f) != EOF;
    fclose(f);
    if (got != bytes || extra) {
        snprintf(error, cap, "%s %s must hold %zu bytes (one entry per particle)", what, path,
                 bytes);
        return 1;
    }
    return 0;
}

static int make_labels(size_t n, const char *sets_path, const char *active_text,
                       const char *mask_path, labels *lb, char *error, size_t cap)
{
    memset(lb, 0, sizeof *lb);
    lb->set_count = 1;
    if (sets_path) {
        uint32_t *ids = malloc(n * sizeof *ids + 1);
        lb->set_of = malloc(n + 1);
        if (!ids || !lb->set_of) {
            free(ids);
            return snprintf(error, cap, "out of memory"), 1;
        }
        if (read_exact(sets_path, ids, n * sizeof *ids, "--sets", error, cap)) {
            free(ids);
            return 1;
        }
        for (size_t i = 0; i < n; i++) {
            const unsigned char *b = (const unsigned char *)&ids[i];
            uint32_t id = (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 |
                          (uint32_t)b[3] << 24;
            if (id >= SPHNB_MAX_SETS) {
                snprintf(error, cap, "--sets %s: particle %zu has set %u; sets are 0..%d",
                         sets_path, i, id, SPHNB_MAX_SETS - 1);
                free(ids);
                return 1;
            }
            lb->set_of[i] = (uint8_t)id;
            if ((int)id + 1 > lb->set_count) lb->set_count = (int)id + 1;
        }
        free(ids);
    }
    if (mask_path) {
        lb->mask = malloc(n + 1);
        if (!lb->mask) return snprintf(error, cap, "out of memory"), 1;
        if (read_exact(mask_path, lb->mask, n, "--mask", error, cap)) return 1;
        for (size_t i = 0; i < n; i++) /* 0: out as query and candidate; else both roles */
            lb->mask[i] = lb->mask[i] ? SPHNB_MASK_QUERY | SPHNB_MASK_CANDIDATE : 0;
    }
    if (active_text) {
        char why[256];
        int unmatched = 0;
        if (sphnb_parse_table(active_text, NULL, lb->set_count, lb->active, NULL, &unmatched, why,
                              sizeof why) != SPHNB_OK ||
            unmatched) {
            snprintf(error, cap, "--active '%s': %s (sets 0..%d)", active_text, why,
                     lb->set_count - 1);
            return 1;
        }
        lb->has_table = 1;
    }
    return 0;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    *out = strtod(s, &end);
    return end != s && *end == '\0';
}

/* "XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX": six numbers (NaN and Inf parse, and the
 * library then refuses them on a periodic axis). */
static int parse_box(const char *s, double box[6])
{
    for (int k = 0; k < 6; k++) {
        char *end;
        box[k] = strtod(s, &end);
        if (end == s || *end != (k < 5 ? ',' : '\0')) return 0;
        s = end + 1;
    }
    return 1;
}

/* Any of x, y, z, at least one, each once. */
static int parse_axes(const char *s, unsigned *axes)
{
    *axes = 0;
    for (; *s; s++) {
        const char *at = strchr("xyz", *s);
        if (!at) return 0; /* the loop stops before the terminator */
        unsigned bit = 1u << (at - "xyz");
        if (*axes & bit) return 0;
        *axes |= bit;
    }
    return *axes != 0;
}

int main(int argc, char **argv)
{
    const char *input = NULL, *counts_path = NULL, *pairs_path = NULL;
    const char *radius_text = NULL;
    const char *sets_path = NULL, *active_text = NULL, *mask_path = NULL;
    const char *box_text = NULL, *axes_text = NULL;
    const char *h_path = NULL, *support_text = NULL, *definition_text = NULL;
    sphnb_backend backend = SPHNB_BACKEND_AUTO;
    int threads = 0, sorted = 0, strict = 0;
    points_format format = POINTS_AUTO;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *value = i + 1 < argc ? argv[i + 1] : NULL;
        int takes_value = strcmp(a, "--radius") == 0 || strcmp(a, "--backend") == 0 ||
                          strcmp(a, "--threads") == 0 || strcmp(a, "--counts") == 0 ||
                          strcmp(a, "--pairs") == 0 || strcmp(a, "--format") == 0 ||
                          strcmp(a, "--sets") == 0 || strcmp(a, "--active") == 0 ||
                          strcmp(a, "--mask") == 0 || strcmp(a, "--order") == 0 ||
                          strcmp(a, "--box") == 0 || strcmp(a, "--periodic") == 0 ||
                          strcmp(a, "--smoothing-length") == 0 ||
                          strcmp(a, "--support") == 0 || strcmp(a, "--definition") == 0;
        if (takes_value && !value) {
            fprintf(stderr, "sphnb-search: %s needs a value (see --help)\n", a);
            return 2;
        }
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            fputs(usage, stdout);
            return 0;
        } else if (strcmp(a, "--version") == 0) {
            printf("sphnb-search %s\n", sphnb_version());
            return 0;
        } else if (strcmp(a, "--radius") == 0) {
            radius_text = value;
        } else if (strcmp(a, "--backend") == 0) {
            if (strcmp(value, "auto") == 0)
                backend = SPHNB_BACKEND_AUTO;
            else if (strcmp(value, "cpu") == 0)
                backend = SPHNB_BACKEND_CPU;
            else if (strcmp(value, "glsl") == 0)
                backend = SPHNB_BACKEND_GLSL;
            else {
                fprintf(stderr, "sphnb-search: unknown backend '%s' (auto, cpu, glsl)\n", value);
                return 2;
            }
        } else if (strcmp(a, "--threads") == 0) {
            char *end;
            long t = strtol(value, &end, 10);
            if (*value == '\0' || *end != '\0' || t < 0 || t > 1024) {
                fprintf(stderr, "sphnb-search: --threads '%s' is not a count from 0 to 1024\n",
                        value);
                return 2;
            }
            threads = (int)t;
        } else if (strcmp(a, "--counts") == 0) {
            counts_path = value;
        } else if (strcmp(a, "--pairs") == 0) {
            pairs_path = value;
        } else if (strcmp(a, "--order") == 0) {
            if (strcmp(value, "sorted") == 0 || strcmp(value, "grid") == 0 ||
                strcmp(value, "any") == 0) {
                sorted = strcmp(value, "sorted") == 0;
            } else {
                fprintf(stderr, "sphnb-search: unknown order '%s' (grid, sorted)\n", value);
                return 2;
            }
        } else if (strcmp(a, "--sets") == 0) {
            sets_path = value;
        } else if (strcmp(a, "--active") == 0) {
            active_text = value;
        } else if (strcmp(a, "--mask") == 0) {
            mask_path = value;
        } else if (strcmp(a, "--smoothing-length") == 0) {
            h_path = value;
        } else if (strcmp(a, "--support") == 0) {
            support_text = value;
        } else if (strcmp(a, "--definition") == 0) {
            definition_text = value;
        } else if (strcmp(a, "--strict") == 0) {
            strict = 1;
        } else if (strcmp(a, "--box") == 0) {
            box_text = value;
        } else if (strcmp(a, "--periodic") == 0) {
            axes_text = value;
        } else if (strcmp(a, "--format") == 0) {
            if (strcmp(value, "f32") == 0)
                format = POINTS_F32;
            else if (strcmp(value, "f64") == 0)
                format = POINTS_F64;
            else if (strcmp(value, "text") == 0 || strcmp(value, "csv") == 0)
                format = POINTS_TEXT;
            else {
                fprintf(stderr, "sphnb-search: unknown format '%s' (f32, f64, text)\n", value);
                return 2;
            }
        } else if (a[0] == '-' && a[1] != '\0') {
            fprintf(stderr, "sphnb-search: unknown option '%s' (see --help)\n", a);
            return 2;
        } else if (!input) {
            input = a;
            continue;
        } else {
            fprintf(stderr, "sphnb-search: more than one INPUT ('%s', '%s')\n", input, a);
            return 2;
        }
        if (takes_value) i++;
    }
    if (!input || (!radius_text && !h_path)) {
        fprintf(stderr, "sphnb-search: %s is required (see --help)\n",
                input ? "--radius R (or --smoothing-length H.bin)" : "INPUT");
        return 2;
    }
    if (radius_text && h_path) {
        fprintf(stderr, "sphnb-search: --radius and --smoothing-length exclude each other: "
                        "the radii are K * h (see --help)\n");
        return 2;
    }
    if (!h_path != (!support_text || !definition_text) || (!h_path && (support_text ||
                                                                        definition_text))) {
        fprintf(stderr, "sphnb-search: --smoothing-length, --support and --definition go "
                        "together (see --help)\n");
        return 2;
    }
    double radius = 0.0, support = 0.0;
    if (radius_text && !parse_double(radius_text, &radius))
        return fail("--radius '%s' is not a number", radius_text);
    if (support_text && (!parse_double(support_text, &support) || !(support > 0.0) ||
                         !isfinite(support)))
        return fail("--support '%s' is not a finite number > 0", support_text);
    sphnb_definition definition = SPHNB_DEFINITION_FIXED;
    if (definition_text) {
        static const char *const names[] = {"gather", "scatter", "symmetric", "mean"};
        for (int d = 0; d < 4; d++)
            if (strcmp(definition_text, names[d]) == 0)
                definition = (sphnb_definition)(SPHNB_DEFINITION_GATHER + d);
        if (definition == SPHNB_DEFINITION_FIXED) {
            fprintf(stderr, "sphnb-search: --definition '%s' is not gather, scatter, symmetric "
                            "or mean\n", definition_text);
            return 2;
        }
    }
    double box[6];
    unsigned axes = 0;
    if (!box_text != !axes_text) {
        fprintf(stderr, "sphnb-search: --box and --periodic go together (see --help)\n");
        return 2;
    }
    if (box_text && !parse_box(box_text, box)) {
        fprintf(stderr, "sphnb-search: --box '%s' is not six numbers "
                        "XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX\n", box_text);
        return 2;
    }
    if (axes_text && !parse_axes(axes_text, &axes)) {
        fprintf(stderr, "sphnb-search: --periodic '%s' is not a set of axes x, y, z "
                        "(e.g. xz)\n", axes_text);
        return 2;
    }

    points pts;
    char error[512];
    if (read_points(input, format, &pts, error, sizeof error)) return fail("%s", error);

    /* The smoothing lengths, in the positions' format. */
    void *h = NULL;
    points_format h_format = POINTS_F64;
    if (h_path) {
        points_format wanted = format;
        if (wanted == POINTS_AUTO)
            wanted = pts.format == POINTS_F32 ? POINTS_F32
                     : (strlen(input) > 4 && strcmp(input + strlen(input) - 4, ".f64") == 0)
                         ? POINTS_F64
                         : POINTS_TEXT;
        if (read_values(h_path, wanted, pts.n, &h, &h_format, error, sizeof error)) {
            free_points(&pts);
            return fail("--smoothing-length: %s", error);
        }
    }

    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = backend;
    cfg.threads = threads;
    sphnb_context *ctx;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) {
        free_input(&pts, h);
        return fail("%s", sphnb_create_error());
    }
    sphnb_set_strict(ctx, strict);
    if (h && sphnb_set_smoothing_lengths(ctx, h, h_format == POINTS_F32 ? SPHNB_FLOAT32
                                                                        : SPHNB_FLOAT64,
                                         0, support, definition) != SPHNB_OK) {
        fprintf(stderr, "sphnb-search: --smoothing-length: %s\n", sphnb_last_error(ctx));
        sphnb_destroy(ctx);
        free_input(&pts, h);
        return 1;
    }
    /* The box is checked before any output file is opened. */
    if (axes && sphnb_set_periodic_box(ctx, box, axes) != SPHNB_OK) {
        fprintf(stderr, "sphnb-search: --box: %s\n", sphnb_last_error(ctx));
        sphnb_destroy(ctx);
        free_input(&pts, h);
        return 1;
    }
    for (int a = 0; a < 3; a++)
        if ((axes >> a & 1u) && !(2.0 * radius <= box[2 * a + 1] - box[2 * a])) {
            fprintf(stderr,
                    "sphnb-search: --radius %.17g is more than half the periodic box length "
                    "%.17g along %c: a pair would need several images (2R <= L is required)\n",
                    radius, box[2 * a + 1] - box[2 * a], "xyz"[a]);
            sphnb_destroy(ctx);
            free_input(&pts, h);
            return 1;
        }
    /* Points outside the box fail the search, which may have started writing
     * --pairs: refuse them here, before any output file is opened. */
    for (size_t i = 0; axes && i < pts.n; i++)
        for (int a = 0; a < 3; a++) {
            if (!(axes >> a & 1u)) continue;
            double v = pts.format == POINTS_F32 ? (double)((const float *)pts.data)[3 * i + a]
                                                : ((const double *)pts.data)[3 * i + a];
            if (v >= box[2 * a] && v <= box[2 * a + 1]) continue;
            fprintf(stderr,
                    "sphnb-search: %s: positions[%zu].%c = %.17g is outside the periodic box "
                    "[%.17g, %.17g]; wrap it into the box first\n",
                    input, i, "xyz"[a], v, box[2 * a], box[2 * a + 1]);
            sphnb_destroy(ctx);
            free_input(&pts, h);
            return 1;
        }
    unsigned what = SPHNB_COUNTS;
    if (pairs_path) what |= SPHNB_PAIRS;
    if (sorted) what |= SPHNB_SORTED;
    labels lb;
    if (make_labels(pts.n, sets_path, active_text, mask_path, &lb, error, sizeof error)) {
        free_labels(&lb); /* whatever it had allocated before failing */
        sphnb_destroy(ctx);
        free_input(&pts, h);
        return fail("%s", error);
    }
    /* Pairs go to the file as the search hands them over, in INPUT's
     * numbering (the library maps --sets groupings back itself). */
    pair_file streamed = {NULL, 1, 0.0};
    if (pairs_path) {
        streamed.f = fopen(pairs_path, "wb");
        if (!streamed.f) {
            free_labels(&lb);
            sphnb_destroy(ctx);
            free_input(&pts, h);
            return fail("cannot write %s", pairs_path);
        }
        sphnb_set_pair_sink(ctx, write_pairs, &streamed);
    }
    const sphnb_positions pos = {pts.data, pts.n,
                                 pts.format == POINTS_F32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64, 0};
    const sphnb_result *res;
    sphnb_status st = sphnb_search_labelled(ctx, &pos, lb.set_of, lb.set_count,
                                            lb.has_table ? lb.active : NULL, lb.mask, radius,
                                            what, &res);
    if (streamed.f && fclose(streamed.f) != 0) streamed.ok = 0;
    if (st != SPHNB_OK || !streamed.ok) {
        if (!streamed.ok)
            fprintf(stderr, "sphnb-search: cannot write %s\n", pairs_path);
        else
            fprintf(stderr, "sphnb-search: %s: %s\n", input, sphnb_last_error(ctx));
        /* No partial output left behind: a regular file only (never
         * /dev/full or a pipe the caller named). */
        struct stat info;
        if (pairs_path && stat(pairs_path, &info) == 0 && S_ISREG(info.st_mode)) remove(pairs_path);
        free_labels(&lb);
        sphnb_destroy(ctx);
        free_input(&pts, h);
        return 1;
    }
    int rc = 0;
    if (counts_path) rc |= write_u32(counts_path, res->counts, res->n);
    if (!rc) {
        /* Streamed pairs were written while the search ran (in its last
         * phase): that time is the file's, not the search's. */
        double phase[SPHNB_PHASE_COUNT_OF];
        memcpy(phase, res->phase_seconds, sizeof phase);
        int last = phase[SPHNB_PHASE_EMIT] > 0.0 ? SPHNB_PHASE_EMIT : SPHNB_PHASE_COUNT;
        phase[last] = phase[last] > streamed.seconds ? phase[last] - streamed.seconds : 0.0;
        double seconds = res->seconds > streamed.seconds ? res->seconds - streamed.seconds : 0.0;
        printf("{\"n\":%zu,\"radius\":%.17g,\"pairs\":%llu,\"max_count\":%u,\"mean_count\":%.6f,"
               "\"backend\":\"%s\",\"backend_reason\":\"%s\",\"threads\":%d,\"dimensions\":%d,"
               "\"seconds\":%.6f,\"write_seconds\":%.6f,\"phases\":{\"validate\":%.6f,"
               "\"grid\":%.6f,\"sort\":%.6f,\"count\":%.6f,\"emit\":%.6f},"
               "\"definition\":\"%s\",\"strict\":%d}\n",
               res->n, radius, (unsigned long long)res->pair_count, res->max_count,
               res->mean_count, sphnb_backend_name(res->backend), res->backend_reason,
               res->threads, res->dimensions, seconds, streamed.seconds,
               phase[SPHNB_PHASE_VALIDATE], phase[SPHNB_PHASE_GRID], phase[SPHNB_PHASE_SORT],
               phase[SPHNB_PHASE_COUNT], phase[SPHNB_PHASE_EMIT],
               definition_text ? definition_text : "fixed", strict);
    }
    free_labels(&lb);
    sphnb_destroy(ctx);
    free_input(&pts, h);
    return rc;
}
