/*
 * sphnb-search: fixed-radius neighbour search from the command line.
 *
 *   sphnb-search --radius R [--backend auto|cpu|glsl] [--threads T]
 *                [--counts OUT] [--pairs OUT] [--format f32|f64|text] INPUT
 *
 * Prints one JSON line with the statistics of the search; writes counts
 * (N little-endian uint32) and pairs (uint32 i, j with i < j, sorted by i
 * then j) when asked. Exit status 0 on success, 1 on bad input or a failed
 * search (one line on stderr says why), 2 on bad usage.
 */
#include "read_points.h"
#include "sphnb/sphnb.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char usage[] =
    "usage: sphnb-search --radius R [--backend auto|cpu|glsl] [--threads T]\n"
    "                    [--counts OUT] [--pairs OUT] [--format f32|f64|text] INPUT\n"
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
    "  --pairs OUT      write pairs as little-endian uint32 i, j (i < j), sorted\n"
    "                   by i then j; with only --counts no pair list is built\n"
    "  --format F       f32, f64 or text (default: from the file name)\n"
    "  --version        print the version\n"
    "\n"
    "stdout: one JSON line {\"n\",\"radius\",\"pairs\",\"max_count\",\"mean_count\",\n"
    "\"backend\",\"backend_reason\",\"threads\",\"seconds\",\"phases\"}; seconds is the\n"
    "search alone.\n";

static int fail(const char *fmt, const char *arg)
{
    fprintf(stderr, "sphnb-search: ");
    fprintf(stderr, fmt, arg);
    fputc('\n', stderr);
    return 1;
}

static int write_u32(const char *path, const uint32_t *values, size_t count)
{
    FILE *f = fopen(path, "wb");
    if (!f) return fail("cannot write %s", path);
    /* Little-endian on disk whatever the host. */
    uint32_t chunk[4096];
    size_t done = 0;
    int ok = 1;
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
    if (fclose(f) != 0) ok = 0;
    if (!ok) return fail("cannot write %s", path);
    return 0;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    *out = strtod(s, &end);
    return end != s && *end == '\0';
}

int main(int argc, char **argv)
{
    const char *input = NULL, *counts_path = NULL, *pairs_path = NULL;
    const char *radius_text = NULL;
    sphnb_backend backend = SPHNB_BACKEND_AUTO;
    int threads = 0;
    points_format format = POINTS_AUTO;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *value = i + 1 < argc ? argv[i + 1] : NULL;
        int takes_value = strcmp(a, "--radius") == 0 || strcmp(a, "--backend") == 0 ||
                          strcmp(a, "--threads") == 0 || strcmp(a, "--counts") == 0 ||
                          strcmp(a, "--pairs") == 0 || strcmp(a, "--format") == 0;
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
    if (!input || !radius_text) {
        fprintf(stderr, "sphnb-search: %s is required (see --help)\n",
                input ? "--radius R" : "INPUT");
        return 2;
    }
    double radius;
    if (!parse_double(radius_text, &radius))
        return fail("--radius '%s' is not a number", radius_text);

    points pts;
    char error[512];
    if (read_points(input, format, &pts, error, sizeof error)) return fail("%s", error);

    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = backend;
    cfg.threads = threads;
    sphnb_context *ctx;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) {
        free_points(&pts);
        return fail("%s", sphnb_create_error());
    }
    unsigned what = SPHNB_COUNTS;
    if (pairs_path) what |= SPHNB_PAIRS;
    sphnb_positions pos = {pts.data, pts.n, pts.format == POINTS_F32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64,
                           0};
    const sphnb_result *res;
    sphnb_status st = sphnb_search(ctx, &pos, radius, what, &res);
    if (st != SPHNB_OK) {
        fprintf(stderr, "sphnb-search: %s: %s\n", input, sphnb_last_error(ctx));
        sphnb_destroy(ctx);
        free_points(&pts);
        return 1;
    }
    int rc = 0;
    if (counts_path) rc |= write_u32(counts_path, res->counts, res->n);
    if (pairs_path && !rc) rc |= write_u32(pairs_path, res->pairs, 2 * (size_t)res->pair_count);
    if (!rc) {
        printf("{\"n\":%zu,\"radius\":%.17g,\"pairs\":%llu,\"max_count\":%u,\"mean_count\":%.6f,"
               "\"backend\":\"%s\",\"backend_reason\":\"%s\",\"threads\":%d,\"dimensions\":%d,"
               "\"seconds\":%.6f,\"phases\":{\"validate\":%.6f,\"grid\":%.6f,\"sort\":%.6f,"
               "\"count\":%.6f,\"emit\":%.6f}}\n",
               res->n, radius, (unsigned long long)res->pair_count, res->max_count,
               res->mean_count, sphnb_backend_name(res->backend), res->backend_reason,
               res->threads, res->dimensions, res->seconds,
               res->phase_seconds[SPHNB_PHASE_VALIDATE], res->phase_seconds[SPHNB_PHASE_GRID],
               res->phase_seconds[SPHNB_PHASE_SORT], res->phase_seconds[SPHNB_PHASE_COUNT],
               res->phase_seconds[SPHNB_PHASE_EMIT]);
    }
    sphnb_destroy(ctx);
    free_points(&pts);
    return rc;
}
