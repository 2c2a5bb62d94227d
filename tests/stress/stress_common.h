/*
 * Helpers of the stress tests (tests/stress): a context per backend (the GLSL
 * one created once per process, NULL with the reason when no EGL display can
 * be initialised), searches that fail the test on error, and comparisons
 * with the brute force of tests/c/test_common.h.
 */
#ifndef SPHNB_STRESS_COMMON_H
#define SPHNB_STRESS_COMMON_H

#include "test_common.h"

/* The backend of a test, passed as its CMocka prestate. */
extern sphnb_backend stress_cpu, stress_glsl;

/* A context on `backend` with `threads` (CPU) and an output limit (0 = the
 * default). GLSL: the process-wide context (threads and limit must be 0),
 * or skip() with the reason when GLSL cannot run here. Release with
 * stress_release(). */
sphnb_context *stress_context(sphnb_backend backend, int threads, uint64_t limit);
void stress_release(sphnb_context *ctx);
/* Destroys the shared GLSL context (group teardown). */
int stress_teardown(void **state);

/* 1 when the backend of the test is GLSL. */
int stress_is_glsl(void **state);

/* Searches and fails the test (with the library's message) unless OK; also
 * checks that the requested backend ran. */
const sphnb_result *stress_search(sphnb_context *ctx, sphnb_backend backend,
                                  const sphnb_positions *pos, double r, unsigned what,
                                  const char *label);

/* Search + brute force + comparison for `what`; returns the pair count. */
uint64_t stress_check(sphnb_context *ctx, sphnb_backend backend, const sphnb_positions *pos,
                      double r, unsigned what, const char *label);

/* A private deep copy of a result's arrays (the context's result dies at
 * the next search). */
typedef struct result_copy {
    sphnb_result r;
    uint32_t *counts, *pairs, *indices;
    uint64_t *offsets;
} result_copy;
void result_copy_make(result_copy *c, const sphnb_result *res, unsigned what);
void result_copy_free(result_copy *c);

/* Monotonic seconds. */
double sphnb_test_now(void);

/* Sorted: the stress checks compare outputs bit for bit across transforms. */
#define ALL_OUTPUTS (SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED)

#endif
