/*
 * Binary compatibility of sphnb_config: a caller compiled against an older,
 * smaller sphnb_config (its `size` set by that header's inline
 * sphnb_config_init) still works with this library, which reads only the
 * caller's bytes and gives the missing fields their defaults; a size no
 * version of the struct has is a clear error. The result's phase times (and
 * the GLSL statistics' stage times) are pointers with a count, so that
 * adding a phase keeps the layout.
 *
 * The older callers are simulated by structs laid out like a prefix of
 * today's sphnb_config, allocated with exactly their own size, so that a
 * library reading past them shows under valgrind and the sanitizers.
 */
#include "test_common.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

/* A caller built before the GLSL fields and the skin existed. */
typedef struct config_core {
    size_t size;
    sphnb_backend backend;
    int threads;
    uint64_t output_limit_bytes;
    sphnb_allocator allocator;
    sphnb_progress_fn progress;
    void *progress_user;
} config_core;

/* The smallest version: up to the allocator. */
typedef struct config_min {
    size_t size;
    sphnb_backend backend;
    int threads;
    uint64_t output_limit_bytes;
    sphnb_allocator allocator;
} config_min;

/* A caller built before `skin` (up to glsl_row_width; the struct's padding
 * covers where glsl_capped now lies, which the library must not read). */
typedef struct config_glsl {
    size_t size;
    sphnb_backend backend;
    int threads;
    uint64_t output_limit_bytes;
    sphnb_allocator allocator;
    sphnb_progress_fn progress;
    void *progress_user;
    int glsl_device;
    int glsl_row_width;
} config_glsl;

static void check_search(sphnb_context *ctx)
{
    point_set ps;
    ps_init(&ps);
    rng g = {17};
    for (int i = 0; i < 3000; i++)
        ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    search_all_flags(ctx, &pos, 0.06, "old config");
    ps_free(&ps);
}

static int progress_calls;
static int count_progress(sphnb_phase phase, double fraction, void *user)
{
    (void)phase;
    (void)fraction;
    assert_ptr_equal(user, &progress_calls);
    progress_calls++;
    return 0;
}

static void test_prefix_layouts_match(void **state)
{
    (void)state;
    /* The simulated old structs really are prefixes of today's. */
    assert_int_equal(offsetof(config_core, progress_user), offsetof(sphnb_config, progress_user));
    assert_int_equal(offsetof(config_glsl, glsl_row_width), offsetof(sphnb_config, glsl_row_width));
    assert_true(sizeof(config_min) == SPHNB_CONFIG_MIN_SIZE);
    assert_true(sizeof(config_core) < sizeof(sphnb_config));
    assert_true(sizeof(config_glsl) < sizeof(sphnb_config));
}

static void test_init_writes_only_the_callers_bytes(void **state)
{
    (void)state;
    unsigned char buffer[sizeof(sphnb_config) + 16];
    memset(buffer, 0x5a, sizeof buffer);
    assert_int_equal(sphnb_config_init_size((sphnb_config *)(void *)buffer, sizeof(config_core)),
                     SPHNB_OK);
    for (size_t k = sizeof(config_core); k < sizeof buffer; k++)
        assert_int_equal(buffer[k], 0x5a);
    config_core core;
    memcpy(&core, buffer, sizeof core);
    assert_int_equal(core.size, sizeof(config_core));
    assert_int_equal(core.backend, SPHNB_BACKEND_AUTO);
    assert_int_equal(core.threads, 0);
    assert_null(core.allocator.allocate);

    sphnb_config full;
    memset(&full, 0x5a, sizeof full);
    sphnb_config_init(&full);
    assert_int_equal(full.size, sizeof(sphnb_config));
    assert_int_equal(full.glsl_row_width, 64);
}

static void test_old_callers_work(void **state)
{
    (void)state;
    /* core: threads and the progress callback from the old struct, the GLSL
     * fields and the skin from the defaults */
    config_core *core = malloc(sizeof *core);
    assert_non_null(core);
    assert_int_equal(sphnb_config_init_size((sphnb_config *)(void *)core, sizeof *core), SPHNB_OK);
    core->backend = SPHNB_BACKEND_CPU;
    core->threads = 2;
    core->progress = count_progress;
    core->progress_user = &progress_calls;
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create((const sphnb_config *)(const void *)core, &ctx), SPHNB_OK);
    free(core); /* copied by create */
    progress_calls = 0;
    check_search(ctx);
    assert_true(progress_calls > 0);
    sphnb_destroy(ctx);

    config_min *min = malloc(sizeof *min);
    assert_non_null(min);
    assert_int_equal(sphnb_config_init_size((sphnb_config *)(void *)min, sizeof *min), SPHNB_OK);
    counting_allocator ca;
    counting_allocator_init(&ca, 0);
    min->allocator = counting_allocator_get(&ca);
    min->threads = 1;
    assert_int_equal(sphnb_create((const sphnb_config *)(const void *)min, &ctx), SPHNB_OK);
    free(min);
    check_search(ctx);
    sphnb_destroy(ctx);
    assert_true(ca.calls > 0);
    assert_int_equal(ca.live, 0);

    config_glsl *glsl = malloc(sizeof *glsl);
    assert_non_null(glsl);
    assert_int_equal(sphnb_config_init_size((sphnb_config *)(void *)glsl, sizeof *glsl), SPHNB_OK);
    glsl->backend = SPHNB_BACKEND_CPU;
    assert_int_equal(glsl->glsl_row_width, 64);
    assert_int_equal(sphnb_create((const sphnb_config *)(const void *)glsl, &ctx), SPHNB_OK);
    free(glsl);
    check_search(ctx);
    sphnb_destroy(ctx);
}

static void expect_bad_size(size_t size, const char *needle)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.size = size;
    sphnb_context *ctx = (sphnb_context *)(uintptr_t)0x10;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_ERR_INVALID_ARGUMENT);
    assert_null(ctx);
    if (!strstr(sphnb_create_error(), needle)) fail_msg("'%s' lacks '%s'", sphnb_create_error(), needle);
    assert_non_null(strstr(sphnb_create_error(), "cfg->size"));
}

static void test_bad_sizes(void **state)
{
    (void)state;
    expect_bad_size(0, "sphnb_config_init()"); /* never filled */
    expect_bad_size(SPHNB_CONFIG_MIN_SIZE - 8, "no version");
    expect_bad_size(SPHNB_CONFIG_MIN_SIZE + 1, "no version");  /* not on the alignment */
    expect_bad_size(offsetof(sphnb_config, allocator) + 8, "no version"); /* cuts a field */
    expect_bad_size(sizeof(sphnb_config) + 8, "newer sphnb.h");
    expect_bad_size((size_t)0x5a5a5a5a5a5a5a5a, "newer sphnb.h"); /* garbage */

    sphnb_config cfg;
    memset(&cfg, 0x5a, sizeof cfg);
    assert_int_equal(sphnb_config_init_size(&cfg, 12), SPHNB_ERR_INVALID_ARGUMENT);
    assert_non_null(strstr(sphnb_create_error(), "12 bytes"));
    assert_int_equal(((unsigned char *)&cfg)[0], 0x5a); /* nothing written */
}

/* The result keeps its layout when phases are added: the phase arrays are
 * pointers with a count, not arrays sized by the enums. */
static void test_result_phases(void **state)
{
    (void)state;
    _Static_assert(sizeof(((sphnb_result *)0)->phase_seconds) == sizeof(double *),
                   "phase_seconds is a pointer");
    _Static_assert(sizeof(((sphnb_glsl_stats *)0)->pass_seconds) == sizeof(double *),
                   "the GLSL stage times are a pointer");
    point_set ps;
    ps_init(&ps);
    rng g = {5};
    for (int i = 0; i < 2000; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    sphnb_positions pos = ps_positions(&ps, SPHNB_FLOAT64);
    sphnb_context *ctx = make_context(1, NULL);
    const sphnb_result *res = NULL;
    assert_int_equal(sphnb_search(ctx, &pos, 0.08, SPHNB_PAIRS, &res), SPHNB_OK);
    assert_int_equal(res->phase_count, SPHNB_PHASE_COUNT_OF);
    assert_non_null(res->phase_seconds);
    double sum = 0.0;
    for (int k = 0; k < res->phase_count; k++) {
        assert_true(res->phase_seconds[k] >= 0.0);
        sum += res->phase_seconds[k];
    }
    assert_true(sum > 0.0 && sum <= res->seconds * 1.01 + 1e-6);
    /* the CPU ran: the GLSL statistics are there, and zero */
    assert_non_null(res->glsl);
    assert_int_equal(res->glsl->pass_count, SPHNB_GLSL_PASS_COUNT_OF);
    for (int k = 0; k < res->glsl->pass_count; k++) assert_true(res->glsl->pass_seconds[k] == 0.0);
    assert_true(res->glsl->redecided == 0 && res->glsl->cpu_particles == 0);
    sphnb_destroy(ctx);
    ps_free(&ps);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_prefix_layouts_match),
        cmocka_unit_test(test_init_writes_only_the_callers_bytes),
        cmocka_unit_test(test_old_callers_work),
        cmocka_unit_test(test_bad_sizes),
        cmocka_unit_test(test_result_phases),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
