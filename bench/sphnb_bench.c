/*
 * sphnb_bench: one timed sphnb search through the C API, for
 * bench/run_benchmarks.py (the CLI has no flag for every setting measured).
 *
 *   sphnb_bench --radius R [--backend cpu|glsl] [--threads T] [--row-width K]
 *               [--capped] [--what counts|pairs|lists] [--sorted] [--sink] [--warmup]
 *               [--counts-out F] [--pairs-out F] INPUT.f32|INPUT.f64
 *
 * Loads INPUT (little-endian x y z triples), then runs one search from the
 * positions in memory (a fresh context: allocation included; with --warmup
 * two untimed searches on the same context come before, e.g. for the GLSL
 * backend's shader compilation and the context's block cache). Environment switches of the library
 * (SPHNB_CPU_PRECISION, SPHNB_EGL_DEVICE; SPHNB_CPU_BAND in a library built
 * with -DSPHNB_INEXACT_SWITCHES=ON) apply as usual.
 *
 * Prints one JSON line: the result's statistics, total and per-phase seconds,
 * the GLSL per-pass seconds, the CPU seconds (all threads) and minor page
 * faults of the search (getrusage), the process's resident memory after loading and
 * its peak (VmHWM) right after the search, and the library's own peak of
 * allocated bytes (counted through sphnb_config::allocator). Only then are
 * the counts (N uint32) and pairs (uint32 i, j, sorted by i then j; sorted
 * here if the backend's order was different) written, when asked for.
 * --capped sets sphnb_config::glsl_capped (Zhao's fixed-width rows);
 * --sorted adds SPHNB_SORTED to the search (--any-order: the default order,
 * kept for old scripts); --sink hands the pairs to a
 * pair sink that only counts them (no pair array; --pairs-out then writes
 * nothing).
 */
#include "sphnb/sphnb.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

#include "bench_timing.h"

static int count_pairs(const uint32_t *pairs, size_t count, void *user)
{
    (void)pairs;
    *(uint64_t *)user += count;
    return 0;
}

typedef struct counting {
    size_t current, peak;
} counting;

/* Each block carries its size in a 16-byte header (keeps 16-byte alignment). */
static void *count_alloc(size_t size, void *user)
{
    counting *c = user;
    unsigned char *p = malloc(size + 16);
    if (!p) return NULL;
    memcpy(p, &size, sizeof size);
    c->current += size;
    if (c->current > c->peak) c->peak = c->current;
    return p + 16;
}

static void count_free(void *block, void *user)
{
    counting *c = user;
    if (!block) return;
    unsigned char *p = (unsigned char *)block - 16;
    size_t size;
    memcpy(&size, p, sizeof size);
    c->current -= size;
    free(p);
}

/* VmRSS or VmHWM of this process in KiB, -1 if unknown. */
static long status_kib(const char *field)
{
    FILE *f = fopen("/proc/self/status", "r");
    if (!f) return -1;
    char line[256];
    long v = -1;
    size_t len = strlen(field);
    while (fgets(line, sizeof line, f))
        if (strncmp(line, field, len) == 0 && line[len] == ':') {
            v = strtol(line + len + 1, NULL, 10);
            break;
        }
    fclose(f);
    return v;
}

/* CPU seconds (user + system, all threads) and minor page faults so far. */
static void usage_now(double *cpu, long *faults)
{
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    *cpu = (double)ru.ru_utime.tv_sec + 1e-6 * (double)ru.ru_utime.tv_usec +
           (double)ru.ru_stime.tv_sec + 1e-6 * (double)ru.ru_stime.tv_usec;
    *faults = ru.ru_minflt;
}

static int write_file(const char *path, const void *data, size_t bytes)
{
    FILE *f = fopen(path, "wb");
    if (!f) return 1;
    int ok = bytes == 0 || fwrite(data, 1, bytes, f) == bytes;
    return (fclose(f) != 0 || !ok);
}

static int by_key(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

/* Writes pairs sorted by i then j (a copy is sorted if they were not). */
static int write_pairs(const char *path, const uint32_t *pairs, size_t count)
{
    int sorted = 1;
    for (size_t k = 1; k < count && sorted; k++)
        sorted = pairs[2 * k - 2] < pairs[2 * k] ||
                 (pairs[2 * k - 2] == pairs[2 * k] && pairs[2 * k - 1] < pairs[2 * k + 1]);
    if (sorted) return write_file(path, pairs, 2 * count * sizeof(uint32_t));
    uint64_t *keys = malloc(count * sizeof *keys + 1);
    uint32_t *out = malloc(2 * count * sizeof *out + 1);
    if (!keys || !out) return 1;
    for (size_t k = 0; k < count; k++)
        keys[k] = ((uint64_t)pairs[2 * k] << 32) | pairs[2 * k + 1];
    qsort(keys, count, sizeof *keys, by_key);
    for (size_t k = 0; k < count; k++) {
        out[2 * k] = (uint32_t)(keys[k] >> 32);
        out[2 * k + 1] = (uint32_t)keys[k];
    }
    int rc = write_file(path, out, 2 * count * sizeof(uint32_t));
    free(keys);
    free(out);
    return rc;
}

static int usage(void)
{
    fprintf(stderr, "usage: sphnb_bench --radius R [--backend cpu|glsl] [--threads T] "
                    "[--row-width K] [--capped] [--what counts|pairs|lists] [--sorted] [--sink] [--warmup] "
                    "[--counts-out F] "
                    "[--pairs-out F] INPUT.f32|INPUT.f64\n");
    return 2;
}

int main(int argc, char **argv)
{
    double radius = 0.0;
    const char *input = NULL, *counts_out = NULL, *pairs_out = NULL;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    unsigned what = SPHNB_COUNTS | SPHNB_PAIRS;
    int warmup = 0, sorted = 0, use_sink = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--warmup") == 0 || strcmp(a, "--capped") == 0 ||
            strcmp(a, "--any-order") == 0 || strcmp(a, "--sink") == 0 ||
            strcmp(a, "--sorted") == 0) {
            if (a[2] == 'w')
                warmup = 1;
            else if (a[2] == 'a')
                continue; /* the default order */
            else if (strcmp(a, "--sorted") == 0)
                sorted = 1;
            else if (a[2] == 's')
                use_sink = 1;
            else
                cfg.glsl_capped = 1;
            continue;
        }
        if (a[0] != '-') {
            input = a;
            continue;
        }
        if (!v) return usage();
        i++;
        if (strcmp(a, "--radius") == 0)
            radius = atof(v);
        else if (strcmp(a, "--backend") == 0)
            cfg.backend = strcmp(v, "glsl") == 0 ? SPHNB_BACKEND_GLSL : SPHNB_BACKEND_CPU;
        else if (strcmp(a, "--threads") == 0)
            cfg.threads = atoi(v);
        else if (strcmp(a, "--row-width") == 0)
            cfg.glsl_row_width = atoi(v);
        else if (strcmp(a, "--what") == 0)
            what = strcmp(v, "counts") == 0  ? SPHNB_COUNTS
                   : strcmp(v, "lists") == 0 ? SPHNB_COUNTS | SPHNB_LISTS
                                             : SPHNB_COUNTS | SPHNB_PAIRS;
        else if (strcmp(a, "--counts-out") == 0)
            counts_out = v;
        else if (strcmp(a, "--pairs-out") == 0)
            pairs_out = v;
        else
            return usage();
    }
    if (!input || !(radius > 0.0)) return usage();
    size_t len = strlen(input);
    int f64 = len > 4 && strcmp(input + len - 4, ".f64") == 0;
    size_t point_bytes = f64 ? 24 : 12;

    double t_load = now();
    FILE *f = fopen(input, "rb");
    if (!f) {
        perror(input);
        return 1;
    }
    fseek(f, 0, SEEK_END);
    long bytes = ftell(f);
    fseek(f, 0, SEEK_SET);
    size_t n = (size_t)bytes / point_bytes;
    void *xyz = malloc(n * point_bytes + 1);
    if (!xyz || fread(xyz, point_bytes, n, f) != n) {
        fprintf(stderr, "sphnb_bench: cannot read %s\n", input);
        return 1;
    }
    fclose(f);
    t_load = now() - t_load;
    long rss_loaded = status_kib("VmRSS");

    counting mem = {0, 0};
    cfg.allocator.allocate = count_alloc;
    cfg.allocator.deallocate = count_free;
    cfg.allocator.user = &mem;
    sphnb_context *ctx;
    double t_create = now();
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) {
        fprintf(stderr, "sphnb_bench: %s\n", sphnb_create_error());
        return 1;
    }
    t_create = now() - t_create;
    sphnb_positions pos = {xyz, n, f64 ? SPHNB_FLOAT64 : SPHNB_FLOAT32, 0};
    const sphnb_result *res;
    if (sorted) what |= SPHNB_SORTED;
    uint64_t sunk = 0;
    if (use_sink) sphnb_set_pair_sink(ctx, count_pairs, &sunk);
    /* Two untimed searches: the second lets the context's block cache settle
     * (the first search's blocks are handed out anew once), as in a solver's
     * steady state. */
    for (int w = 0; w < 2 * warmup; w++)
        if (sphnb_search(ctx, &pos, radius, what, &res) != SPHNB_OK) {
            fprintf(stderr, "sphnb_bench: %s\n", sphnb_last_error(ctx));
            return 1;
        }
    double cpu0, cpu1;
    long faults0, faults1;
    usage_now(&cpu0, &faults0);
    double t0 = now();
    sphnb_status st = sphnb_search(ctx, &pos, radius, what, &res);
    double wall = now() - t0;
    usage_now(&cpu1, &faults1);
    long hwm = status_kib("VmHWM");
    if (st != SPHNB_OK) {
        fprintf(stderr, "sphnb_bench: %s: %s\n", sphnb_status_string(st), sphnb_last_error(ctx));
        return 1;
    }
    printf("{\"n\":%zu,\"radius\":%.17g,\"pairs\":%llu,\"max_count\":%u,\"mean_count\":%.6f,"
           "\"backend\":\"%s\",\"threads\":%d,\"dimensions\":%d,\"cell_size\":%.17g,"
           "\"seconds\":%.6f,\"wall_seconds\":%.6f,\"cpu_seconds\":%.6f,\"search_faults\":%ld,\"load_seconds\":%.6f,\"create_seconds\":%.6f,"
           "\"phases\":{\"validate\":%.6f,\"grid\":%.6f,\"sort\":%.6f,\"count\":%.6f,"
           "\"emit\":%.6f},",
           res->n, radius, (unsigned long long)res->pair_count, res->max_count, res->mean_count,
           sphnb_backend_name(res->backend), res->threads, res->dimensions, res->cell_size,
           res->seconds, wall, cpu1 - cpu0, faults1 - faults0, t_load, t_create, res->phase_seconds[SPHNB_PHASE_VALIDATE],
           res->phase_seconds[SPHNB_PHASE_GRID], res->phase_seconds[SPHNB_PHASE_SORT],
           res->phase_seconds[SPHNB_PHASE_COUNT], res->phase_seconds[SPHNB_PHASE_EMIT]);
    static const char *const pass_names[SPHNB_GLSL_PASS_COUNT_OF] = {
        "upload", "grid_map", "sort", "cell_ranges", "reorder", "neighbour_map", "readback",
        "complete"};
    printf("\"glsl_passes\":{");
    for (int p = 0; p < SPHNB_GLSL_PASS_COUNT_OF; p++)
        printf("%s\"%s\":%.6f", p ? "," : "", pass_names[p], res->glsl->pass_seconds[p]);
    printf("},\"glsl_redecided\":%llu,\"glsl_cpu_particles\":%llu,\"glsl_row_width\":%d,"
           "\"glsl_capped\":%d,\"glsl_truncated_particles\":%llu,"
           "\"glsl_truncated_candidates\":%llu,\"rss_loaded_kib\":%ld,\"hwm_kib\":%ld,\"lib_peak_bytes\":%zu}\n",
           (unsigned long long)res->glsl->redecided, (unsigned long long)res->glsl->cpu_particles,
           cfg.glsl_row_width, cfg.glsl_capped,
           (unsigned long long)res->glsl->truncated_particles,
           (unsigned long long)res->glsl->truncated_candidates, rss_loaded, hwm, mem.peak);
    fflush(stdout);
    int rc = 0;
    if (counts_out) rc |= write_file(counts_out, res->counts, res->n * sizeof(uint32_t));
    if (pairs_out && res->pairs)
        rc |= write_pairs(pairs_out, res->pairs, (size_t)res->pair_count);
    if (rc) fprintf(stderr, "sphnb_bench: cannot write the outputs\n");
    sphnb_destroy(ctx);
    free(xyz);
    return rc;
}
