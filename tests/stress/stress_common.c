/* Helpers of the stress tests; see stress_common.h. */
#include "stress_common.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

double sphnb_test_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

sphnb_backend stress_cpu = SPHNB_BACKEND_CPU, stress_glsl = SPHNB_BACKEND_GLSL;

static sphnb_context *glsl_ctx;
static int glsl_tried;
static char glsl_reason[512];

sphnb_context *stress_context(sphnb_backend backend, int threads, uint64_t limit)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = backend;
    cfg.threads = threads;
    cfg.output_limit_bytes = limit;
    if (backend == SPHNB_BACKEND_GLSL && threads == 0 && limit == 0) {
        if (!glsl_tried) {
            glsl_tried = 1;
            if (sphnb_create(&cfg, &glsl_ctx) != SPHNB_OK) {
                snprintf(glsl_reason, sizeof glsl_reason, "%s", sphnb_create_error());
                glsl_ctx = NULL;
            }
        }
        if (!glsl_ctx) {
            print_message("skipped: GLSL backend unavailable (%s)\n", glsl_reason);
            skip();
        }
        return glsl_ctx;
    }
    sphnb_context *ctx = NULL;
    sphnb_status st = sphnb_create(&cfg, &ctx);
    if (st != SPHNB_OK && backend == SPHNB_BACKEND_GLSL) {
        print_message("skipped: GLSL backend unavailable (%s)\n", sphnb_create_error());
        skip();
    }
    if (st != SPHNB_OK)
        fail_msg("sphnb_create: %s: %s", sphnb_status_string(st), sphnb_create_error());
    return ctx;
}

void stress_release(sphnb_context *ctx)
{
    if (ctx != glsl_ctx) sphnb_destroy(ctx);
}

int stress_teardown(void **state)
{
    (void)state;
    sphnb_destroy(glsl_ctx);
    glsl_ctx = NULL;
    glsl_tried = 0;
    return 0;
}

int stress_is_glsl(void **state)
{
    return state && *state && *(const sphnb_backend *)*state == SPHNB_BACKEND_GLSL;
}

const sphnb_result *stress_search(sphnb_context *ctx, sphnb_backend backend,
                                  const sphnb_positions *pos, double r, unsigned what,
                                  const char *label)
{
    const sphnb_result *res = NULL;
    sphnb_status st = sphnb_search(ctx, pos, r, what, &res);
    if (st != SPHNB_OK)
        fail_msg("%s: sphnb_search (%s, r = %.17g): %s: %s", label, sphnb_backend_name(backend),
                 r, sphnb_status_string(st), sphnb_last_error(ctx));
    assert_non_null(res);
    /* Every pair within r is answered by the front end for either backend. */
    if (res->backend != backend && strstr(res->backend_reason, "bounding box") == NULL)
        fail_msg("%s: backend %s ran, %s requested", label, sphnb_backend_name(res->backend),
                 sphnb_backend_name(backend));
    return res;
}

uint64_t stress_check(sphnb_context *ctx, sphnb_backend backend, const sphnb_positions *pos,
                      double r, unsigned what, const char *label)
{
    ref_result ref;
    double t0 = sphnb_test_now();
    assert_int_equal(ref_search(pos, r, &ref), 0);
    double t1 = sphnb_test_now();
    const sphnb_result *res = stress_search(ctx, backend, pos, r, what, label);
    double t2 = sphnb_test_now();
    if (t2 - t0 > 2.0) /* slow cases say where the time went */
        print_message("%s [%s]: brute force %.2f s, search %.2f s (n %zu)\n", label,
                      sphnb_backend_name(backend), t1 - t0, t2 - t1, pos->count);
    char where[200];
    snprintf(where, sizeof where, "%s [%s]", label, sphnb_backend_name(backend));
    size_t problems = check_result(res, &ref, what, where);
    uint64_t pairs = ref.pair_count;
    ref_free(&ref);
    if (problems) fail_msg("%s: %zu differences from the brute force", where, problems);
    return pairs;
}

static void *dup_array(const void *src, size_t bytes)
{
    void *p = malloc(bytes ? bytes : 1);
    assert_non_null(p);
    if (bytes) memcpy(p, src, bytes);
    return p;
}

void result_copy_make(result_copy *c, const sphnb_result *res, unsigned what)
{
    memset(c, 0, sizeof *c);
    c->r = *res;
    if (what & SPHNB_COUNTS) c->counts = dup_array(res->counts, res->n * sizeof *res->counts);
    if (what & SPHNB_PAIRS)
        c->pairs = dup_array(res->pairs, 2 * res->pair_count * sizeof *res->pairs);
    if (what & SPHNB_LISTS) {
        c->offsets = dup_array(res->list_offsets, (res->n + 1) * sizeof *res->list_offsets);
        c->indices = dup_array(res->list_indices, res->list_offsets[res->n] * sizeof *res->list_indices);
    }
    c->r.counts = c->counts;
    c->r.pairs = c->pairs;
    c->r.list_offsets = c->offsets;
    c->r.list_indices = c->indices;
}

void result_copy_free(result_copy *c)
{
    free(c->counts);
    free(c->pairs);
    free(c->offsets);
    free(c->indices);
    memset(c, 0, sizeof *c);
}
