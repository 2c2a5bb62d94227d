/*
 * Run with __EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent (set by ctest): no EGL
 * implementation at all. Asking for GLSL must fail with
 * SPHNB_ERR_BACKEND_UNAVAILABLE and a message; AUTO must run the CPU and
 * say why.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "sphnb/sphnb.h"

static void glsl_is_unavailable(void **state)
{
    (void)state;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    sphnb_context *ctx = (sphnb_context *)1;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_ERR_BACKEND_UNAVAILABLE);
    assert_null(ctx);
    const char *msg = sphnb_create_error();
    print_message("message: %s\n", msg);
    assert_non_null(strstr(msg, "GLSL"));
    assert_non_null(strstr(msg, "EGL"));
}

static void auto_falls_back_to_cpu(void **state)
{
    (void)state;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    size_t n = 300000; /* above AUTO's GLSL threshold: the reason must be EGL's */
    double *xyz = malloc(3 * n * sizeof *xyz);
    assert_non_null(xyz);
    for (size_t i = 0; i < 3 * n; i++) xyz[i] = (double)((i * 2654435761u) % 1000003u) * 1e-6;
    sphnb_positions pos = {xyz, n, SPHNB_FLOAT64, 0};
    const sphnb_result *res = NULL;
    assert_int_equal(sphnb_search(ctx, &pos, 0.01, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->backend, SPHNB_BACKEND_CPU);
    print_message("reason: %s\n", res->backend_reason);
    assert_non_null(strstr(res->backend_reason, "EGL"));
    sphnb_destroy(ctx);
    free(xyz);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(glsl_is_unavailable),
        cmocka_unit_test(auto_falls_back_to_cpu),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
