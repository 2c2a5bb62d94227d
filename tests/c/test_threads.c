/*
 * Thread counts: threads = 1, 2 and 3 give identical results, each equal to
 * the brute force. N >= 70000, so every phase really runs threaded (the CPU
 * backend uses one thread below 4096 points, and one in some phases below
 * 65536); a mid-size set covers the partly threaded range. Also: separate
 * contexts searching at the same time from different threads.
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

static void run_thread_counts(point_set *ps, sphnb_scalar type, double r, const char *name)
{
    sphnb_positions pos = ps_positions(ps, type);
    ref_result ref;
    assert_int_equal(ref_search(&pos, r, &ref), 0);
    /* In any order, too, the arrays are identical for every thread count. */
    const unsigned flag_sets[] = {SPHNB_COUNTS, SPHNB_PAIRS,
                                  SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS,
                                  SPHNB_PAIRS,
                                  SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS};
    const int thread_counts[] = {1, 2, 3};
    size_t problems = 0;
    for (size_t f = 0; f < sizeof flag_sets / sizeof flag_sets[0]; f++) {
        sphnb_context *first = NULL;
        const sphnb_result *first_res = NULL;
        for (size_t t = 0; t < 3; t++) {
            sphnb_context *ctx = make_context(thread_counts[t], NULL);
            const sphnb_result *res;
            sphnb_status st = sphnb_search(ctx, &pos, r, flag_sets[f], &res);
            char label[128];
            snprintf(label, sizeof label, "%s, %s, threads=%d", name,
                     type == SPHNB_FLOAT32 ? "float32" : "float64", thread_counts[t]);
            if (st != SPHNB_OK) {
                print_error("[%s] %s: %s\n", label, sphnb_status_string(st),
                            sphnb_last_error(ctx));
                problems++;
                sphnb_destroy(ctx);
                continue;
            }
            /* The context was asked for this many and the input is large
             * enough that the backend uses them. */
            if (pos.count >= 65536 && res->threads != thread_counts[t]) {
                print_error("[%s] result reports %d threads\n", label, res->threads);
                problems++;
            }
            problems += check_result(res, &ref, flag_sets[f], label);
            if (!first) {
                first = ctx;
                first_res = res;
            } else {
                problems += compare_results(first_res, res, flag_sets[f], label);
                sphnb_destroy(ctx);
            }
        }
        sphnb_destroy(first);
    }
    ref_free(&ref);
    if (problems) fail_msg("%s: %zu problem(s)", name, problems);
}

static void test_threads_uniform(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {21};
    for (int i = 0; i < 72000; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.03, "uniform 72000");
    run_thread_counts(&ps, SPHNB_FLOAT32, 0.03, "uniform 72000");
    ps_free(&ps);
}

static void test_threads_lattice_and_blobs(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {22};
    /* A lattice with ties at r, a dense blob and a far outlier. */
    for (int i = 0; i < 41; i++)
        for (int j = 0; j < 41; j++)
            for (int k = 0; k < 41; k++) ps_add(&ps, 0.1 * i, 0.1 * j, 0.1 * k);
    for (int i = 0; i < 1500; i++)
        ps_add(&ps, 2.0 + 0.03 * rng_gauss(&g), 2.0 + 0.03 * rng_gauss(&g),
               -1.0 + 0.03 * rng_gauss(&g));
    ps_add(&ps, 1e9, 0, 0);
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.1, "lattice + blob 70422");
    run_thread_counts(&ps, SPHNB_FLOAT32, 0.1, "lattice + blob 70422");
    ps_free(&ps);
}

static void test_threads_scattered_cluster(void **state)
{
    (void)state;
    /* Every 36th particle sits in one dense blob: about 2000 neighbours per
     * blob particle, with indices spread over the whole range (long
     * neighbour segments whose indices differ in high bits). */
    point_set ps;
    ps_init(&ps);
    rng g = {25};
    for (int i = 0; i < 72000; i++) {
        if (i % 36 == 0)
            ps_add(&ps, 0.5 + 0.004 * rng_gauss(&g), 0.5 + 0.004 * rng_gauss(&g),
                   0.5 + 0.004 * rng_gauss(&g));
        else
            ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    }
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.025, "scattered cluster 72000");
    ps_free(&ps);
}

static void test_threads_planar(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {23};
    for (int i = 0; i < 80000; i++) ps_add(&ps, rng_uniform(&g), rng_uniform(&g), 0.0);
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.006, "2D 80000");
    ps_free(&ps);
}

static void test_threads_mid_size(void **state)
{
    (void)state;
    point_set ps;
    ps_init(&ps);
    rng g = {24};
    for (int i = 0; i < 20000; i++)
        ps_add(&ps, rng_uniform(&g), rng_uniform(&g), rng_uniform(&g));
    run_thread_counts(&ps, SPHNB_FLOAT64, 0.05, "uniform 20000");
    ps_free(&ps);
}

/* ---- different contexts searching at the same time ---- */

typedef struct worker_job {
    sphnb_positions pos;
    double r;
    unsigned what;
    int threads;
    sphnb_context *ctx;
    const sphnb_result *res;
    sphnb_status status;
    int wrong_thread; /* progress calls from another thread */
    pthread_t self;
    char create_error[256];
} worker_job;

static int worker_progress(sphnb_phase phase, double fraction, void *user)
{
    (void)phase;
    (void)fraction;
    worker_job *job = user;
    if (!pthread_equal(pthread_self(), job->self)) job->wrong_thread++;
    return 0;
}

static void *worker_main(void *arg)
{
    worker_job *job = arg;
    job->self = pthread_self();
    /* A failing create on this thread: its message is this thread's own. */
    sphnb_config bad;
    sphnb_config_init(&bad);
    bad.threads = -5;
    sphnb_context *none;
    sphnb_create(&bad, &none);
    snprintf(job->create_error, sizeof job->create_error, "%s", sphnb_create_error());
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = job->threads;
    cfg.progress = worker_progress;
    cfg.progress_user = job;
    job->status = sphnb_create(&cfg, &job->ctx);
    if (job->status == SPHNB_OK)
        for (int repeat = 0; repeat < 3 && job->status == SPHNB_OK; repeat++)
            job->status = sphnb_search(job->ctx, &job->pos, job->r, job->what, &job->res);
    return NULL;
}

static void test_concurrent_contexts(void **state)
{
    (void)state;
    enum { WORKERS = 3 };
    point_set ps[WORKERS];
    ref_result ref[WORKERS];
    worker_job jobs[WORKERS];
    pthread_t ids[WORKERS];
    const unsigned whats[WORKERS] = {SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, SPHNB_PAIRS,
                                     SPHNB_COUNTS | SPHNB_LISTS};
    for (int w = 0; w < WORKERS; w++) {
        rng g = {(uint64_t)(40 + w)};
        ps_init(&ps[w]);
        for (int i = 0; i < 20000 + 5000 * w; i++)
            ps_add(&ps[w], rng_uniform(&g), rng_uniform(&g), w == 1 ? 0.0 : rng_uniform(&g));
        memset(&jobs[w], 0, sizeof jobs[w]);
        jobs[w].pos = ps_positions(&ps[w], w == 2 ? SPHNB_FLOAT32 : SPHNB_FLOAT64);
        jobs[w].r = w == 1 ? 0.01 : 0.04;
        jobs[w].what = whats[w];
        jobs[w].threads = 1 + w;
        /* The reference is not thread safe: compute it here. */
        assert_int_equal(ref_search(&jobs[w].pos, jobs[w].r, &ref[w]), 0);
    }
    /* This thread's create error stays empty whatever the workers do. */
    sphnb_context *ok;
    assert_int_equal(sphnb_create(NULL, &ok), SPHNB_OK);
    sphnb_destroy(ok);
    for (int w = 0; w < WORKERS; w++)
        assert_int_equal(pthread_create(&ids[w], NULL, worker_main, &jobs[w]), 0);
    for (int w = 0; w < WORKERS; w++) pthread_join(ids[w], NULL);
    assert_string_equal(sphnb_create_error(), "");
    for (int w = 0; w < WORKERS; w++) {
        char label[64];
        snprintf(label, sizeof label, "concurrent context %d", w);
        if (jobs[w].status != SPHNB_OK)
            fail_msg("%s: %s", label, sphnb_status_string(jobs[w].status));
        assert_true(jobs[w].create_error[0] != '\0');
        assert_int_equal(jobs[w].wrong_thread, 0);
        assert_int_equal(check_result(jobs[w].res, &ref[w], jobs[w].what, label), 0);
        sphnb_destroy(jobs[w].ctx);
        ref_free(&ref[w]);
        ps_free(&ps[w]);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_threads_uniform),
        cmocka_unit_test(test_threads_lattice_and_blobs),
        cmocka_unit_test(test_threads_scattered_cluster),
        cmocka_unit_test(test_threads_planar),
        cmocka_unit_test(test_threads_mid_size),
        cmocka_unit_test(test_concurrent_contexts),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
