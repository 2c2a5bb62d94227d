/*
 * The searching half of the exit-path tests (test_exit_paths.c), built as a
 * shared library that the test program dlopen()s, the way ParaView loads a
 * plugin: libsphnb and libEGL come in with it, after the program's own
 * libraries, so they are finalised before those at exit.
 *
 * exit_module_search() creates a GLSL context, searches a fixed cloud and
 * checks counts and pairs against a CPU context, bit for bit. The contexts
 * it returns are kept in globals too, so LeakSanitizer sees them as
 * reachable when a test leaves one alive on purpose.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sphnb/sphnb.h"

#include "exit_module.h"

#define CLOUD_N 3000
#define CLOUD_RADIUS 0.06

static double cloud[3 * CLOUD_N];
static sphnb_context *kept[8];
static int kept_count;

static void make_cloud(void)
{
    uint64_t s = 12345;
    for (int i = 0; i < 3 * CLOUD_N; i++) {
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        cloud[i] = (double)(s >> 11) * 0x1p-53;
    }
}

static int search(sphnb_context *ctx, const sphnb_result **res, char *why, size_t why_size)
{
    sphnb_positions pos = {cloud, CLOUD_N, SPHNB_FLOAT64, 0};
    sphnb_status st =
        sphnb_search(ctx, &pos, CLOUD_RADIUS, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_SORTED, res);
    if (st != SPHNB_OK) snprintf(why, why_size, "%s: %s", sphnb_status_string(st),
                                 sphnb_last_error(ctx));
    return st == SPHNB_OK;
}

int exit_module_search(exit_context **out, char *why, size_t why_size)
{
    *out = NULL;
    make_cloud();
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    sphnb_context *gpu = NULL;
    if (sphnb_create(&cfg, &gpu) != SPHNB_OK) {
        snprintf(why, why_size, "%s", sphnb_create_error());
        return EXIT_MODULE_NO_GLSL;
    }
    cfg.backend = SPHNB_BACKEND_CPU;
    sphnb_context *cpu = NULL;
    if (sphnb_create(&cfg, &cpu) != SPHNB_OK) {
        snprintf(why, why_size, "CPU context: %s", sphnb_create_error());
        sphnb_destroy(gpu);
        return EXIT_MODULE_FAILED;
    }
    const sphnb_result *a, *b;
    int ok = search(gpu, &a, why, why_size) && search(cpu, &b, why, why_size);
    if (ok && (a->pair_count != b->pair_count || a->pair_count == 0 ||
               memcmp(a->counts, b->counts, CLOUD_N * sizeof *a->counts) != 0 ||
               memcmp(a->pairs, b->pairs, 2 * a->pair_count * sizeof *a->pairs) != 0)) {
        snprintf(why, why_size, "GLSL and CPU differ (%llu and %llu pairs)",
                 (unsigned long long)a->pair_count, (unsigned long long)b->pair_count);
        ok = 0;
    }
    if (ok) printf("search ok: %llu pairs on GLSL equal the CPU's\n",
                   (unsigned long long)a->pair_count);
    sphnb_destroy(cpu);
    if (!ok) {
        sphnb_destroy(gpu);
        return EXIT_MODULE_FAILED;
    }
    if (kept_count < 8) kept[kept_count++] = gpu;
    *out = (exit_context *)gpu;
    return EXIT_MODULE_OK;
}

int exit_module_search_again(exit_context *ctx, char *why, size_t why_size)
{
    const sphnb_result *res;
    return search((sphnb_context *)ctx, &res, why, why_size) ? EXIT_MODULE_OK
                                                              : EXIT_MODULE_FAILED;
}

int exit_module_create_glsl(char *why, size_t why_size)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    sphnb_context *ctx = NULL;
    sphnb_status st = sphnb_create(&cfg, &ctx);
    if (st != SPHNB_OK) {
        snprintf(why, why_size, "%s: %s", sphnb_status_string(st), sphnb_create_error());
        return EXIT_MODULE_FAILED;
    }
    sphnb_destroy(ctx);
    return EXIT_MODULE_OK;
}

void exit_module_destroy(exit_context *ctx)
{
    for (int k = 0; k < kept_count; k++)
        if (kept[k] == (sphnb_context *)ctx) kept[k] = NULL;
    sphnb_destroy((sphnb_context *)ctx);
}
