/*
 * Particles labelled by set (sphnb_search_labelled): one position array, a
 * set id per particle, the activation table and a mask, all in the caller's
 * order; every result, in that order, is compared with a brute force that
 * applies the rules of sphnb_search_sets() -- i finds j when d2 <= r*r, i is
 * a query, j a candidate and (set(i), set(j)) is active; a pair is reported
 * when either direction is.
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

typedef struct labelled {
    size_t n;
    double *xyz;     /* [3n] */
    float *xyz32;    /* [3n] rounded from xyz */
    uint8_t *set_of; /* [n] */
    uint8_t *mask;   /* [n] or NULL */
    int set_count;
    uint8_t active[SPHNB_MAX_SETS * SPHNB_MAX_SETS];
    int use_table;   /* 0: pass NULL (all combinations) */
    sphnb_scalar type;
} labelled;

static void lb_init(labelled *lb, size_t n, int set_count, rng *g)
{
    memset(lb, 0, sizeof *lb);
    lb->n = n;
    lb->set_count = set_count;
    lb->type = SPHNB_FLOAT64;
    lb->xyz = malloc(3 * (n ? n : 1) * sizeof *lb->xyz);
    lb->xyz32 = malloc(3 * (n ? n : 1) * sizeof *lb->xyz32);
    lb->set_of = calloc(n ? n : 1, 1);
    for (size_t i = 0; i < 3 * n; i++) {
        lb->xyz[i] = rng_uniform(g);
        lb->xyz32[i] = (float)lb->xyz[i];
    }
    memset(lb->active, 1, sizeof lb->active);
}

static void lb_free(labelled *lb)
{
    free(lb->xyz);
    free(lb->xyz32);
    free(lb->set_of);
    free(lb->mask);
}

static sphnb_positions lb_positions(const labelled *lb)
{
    sphnb_positions pos = {lb->type == SPHNB_FLOAT32 ? (const void *)lb->xyz32
                                                     : (const void *)lb->xyz,
                           lb->n, lb->type, 0};
    return pos;
}

static double lb_coord(const labelled *lb, size_t i, int a)
{
    return lb->type == SPHNB_FLOAT32 ? (double)lb->xyz32[3 * i + a] : lb->xyz[3 * i + a];
}

/* The rule-applying brute force in the caller's order: counts, ascending
 * lists, pairs sorted by i then j. */
typedef struct expected {
    uint32_t *counts;
    uint64_t *offsets;
    uint32_t *indices;
    uint32_t *pairs;
    uint64_t pair_count;
} expected;

static void expect_free(expected *e)
{
    free(e->counts);
    free(e->offsets);
    free(e->indices);
    free(e->pairs);
}

static void brute_force(const labelled *lb, double r, expected *e)
{
    const size_t n = lb->n;
    size_t cap_l = 1024, cap_p = 1024;
    e->counts = calloc(n ? n : 1, sizeof *e->counts);
    e->offsets = calloc(n + 1, sizeof *e->offsets);
    e->indices = malloc(cap_l * sizeof *e->indices);
    e->pairs = malloc(2 * cap_p * sizeof *e->pairs);
    e->pair_count = 0;
    uint64_t at = 0;
    for (size_t i = 0; i < n; i++) {
        const unsigned ri = lb->mask ? lb->mask[i] & 3u : 3u;
        for (size_t j = 0; j < n; j++) {
            if (i == j) continue;
            if (!ref_is_neighbour(lb_coord(lb, i, 0), lb_coord(lb, i, 1), lb_coord(lb, i, 2),
                                  lb_coord(lb, j, 0), lb_coord(lb, j, 1), lb_coord(lb, j, 2), r))
                continue;
            const unsigned rj = lb->mask ? lb->mask[j] & 3u : 3u;
            const int S = lb->set_count;
            const int ij = (ri & SPHNB_MASK_QUERY) && (rj & SPHNB_MASK_CANDIDATE) &&
                           (!lb->use_table || lb->active[lb->set_of[i] * S + lb->set_of[j]]);
            const int ji = (rj & SPHNB_MASK_QUERY) && (ri & SPHNB_MASK_CANDIDATE) &&
                           (!lb->use_table || lb->active[lb->set_of[j] * S + lb->set_of[i]]);
            if (ij) {
                if (at == cap_l) e->indices = realloc(e->indices, (cap_l *= 2) * sizeof *e->indices);
                e->indices[at++] = (uint32_t)j;
                e->counts[i]++;
            }
            if (j > i && (ij || ji)) {
                if (e->pair_count == cap_p)
                    e->pairs = realloc(e->pairs, 2 * (cap_p *= 2) * sizeof *e->pairs);
                e->pairs[2 * e->pair_count] = (uint32_t)i;
                e->pairs[2 * e->pair_count + 1] = (uint32_t)j;
                e->pair_count++;
            }
        }
        e->offsets[i + 1] = at;
    }
}

static int compare_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

static int compare_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

/* Checks `res` against `e`; with any_order, pairs and lists are compared
 * once sorted (and pairs must still be i < j). */
static void check(const sphnb_result *res, const expected *e, const labelled *lb, unsigned what,
                  const char *label)
{
    const size_t n = lb->n;
    const int any = !(what & SPHNB_SORTED);
    size_t problems = 0;
    assert_int_equal(res->n, n);
    assert_int_equal(res->set_count, lb->set_count);
    assert_null(res->set_offsets);
    if (res->pair_count != e->pair_count) {
        fprintf(stderr, "%s: %llu pairs, expected %llu\n", label,
                (unsigned long long)res->pair_count, (unsigned long long)e->pair_count);
        problems++;
    }
    if (what & SPHNB_COUNTS)
        for (size_t i = 0; i < n; i++)
            if (res->counts[i] != e->counts[i] && problems++ < 5)
                fprintf(stderr, "%s: count of %zu is %u, expected %u\n", label, i,
                        res->counts[i], e->counts[i]);
    if (what & SPHNB_LISTS) {
        for (size_t i = 0; i <= n && !problems; i++)
            if (res->list_offsets[i] != e->offsets[i] && problems++ < 5)
                fprintf(stderr, "%s: list offset %zu is %llu, expected %llu\n", label, i,
                        (unsigned long long)res->list_offsets[i],
                        (unsigned long long)e->offsets[i]);
        if (!problems) {
            uint64_t m = e->offsets[n];
            uint32_t *copy = malloc((m ? m : 1) * sizeof *copy);
            memcpy(copy, res->list_indices, m * sizeof *copy);
            for (size_t i = 0; any && i < n; i++)
                qsort(copy + e->offsets[i], (size_t)(e->offsets[i + 1] - e->offsets[i]),
                      sizeof *copy, compare_u32);
            for (uint64_t k = 0; k < m; k++)
                if (copy[k] != e->indices[k] && problems++ < 5)
                    fprintf(stderr, "%s: list entry %llu is %u, expected %u\n", label,
                            (unsigned long long)k, copy[k], e->indices[k]);
            free(copy);
        }
    }
    if ((what & SPHNB_PAIRS) && res->pair_count == e->pair_count) {
        uint64_t m = e->pair_count;
        uint64_t *keys = malloc((m ? m : 1) * sizeof *keys);
        for (uint64_t k = 0; k < m; k++) {
            if (res->pairs[2 * k] >= res->pairs[2 * k + 1] && problems++ < 5)
                fprintf(stderr, "%s: pair %llu is not i < j\n", label, (unsigned long long)k);
            keys[k] = (uint64_t)res->pairs[2 * k] << 32 | res->pairs[2 * k + 1];
        }
        if (any) qsort(keys, (size_t)m, sizeof *keys, compare_u64);
        for (uint64_t k = 0; k < m; k++)
            if (keys[k] != ((uint64_t)e->pairs[2 * k] << 32 | e->pairs[2 * k + 1]) &&
                problems++ < 5)
                fprintf(stderr, "%s: pair %llu is (%u, %u), expected (%u, %u)\n", label,
                        (unsigned long long)k, (unsigned)(keys[k] >> 32), (unsigned)keys[k],
                        e->pairs[2 * k], e->pairs[2 * k + 1]);
        free(keys);
    }
    if (problems) fail_msg("%s: %zu mismatches against the brute force", label, problems);
}

static const sphnb_result *run(sphnb_context *ctx, const labelled *lb, double r, unsigned what)
{
    sphnb_positions pos = lb_positions(lb);
    const sphnb_result *res = NULL;
    sphnb_status st = sphnb_search_labelled(ctx, &pos, lb->set_of, lb->set_count,
                                            lb->use_table ? lb->active : NULL, lb->mask, r, what,
                                            &res);
    if (st != SPHNB_OK)
        fail_msg("sphnb_search_labelled: %s: %s", sphnb_status_string(st), sphnb_last_error(ctx));
    return res;
}

/* Every flag combination, sorted and in any order, floats and doubles. */
static void check_everything(sphnb_context *ctx, labelled *lb, double r, const char *label)
{
    for (int type = 0; type < 2; type++) {
        lb->type = type ? SPHNB_FLOAT32 : SPHNB_FLOAT64;
        expected e;
        brute_force(lb, r, &e);
        for (int f = 0; f < 7; f++)
            for (int any = 0; any < 2; any++) {
                unsigned what = all_flag_sets[f] | (any ? 0u : SPHNB_SORTED);
                char name[160];
                snprintf(name, sizeof name, "%s, %s, what 0x%x", label,
                         type ? "float" : "double", what);
                check(run(ctx, lb, r, what), &e, lb, what, name);
            }
        expect_free(&e);
    }
    lb->type = SPHNB_FLOAT64;
}

static void random_table_and_mask(labelled *lb, rng *g)
{
    lb->use_table = 1;
    for (int k = 0; k < lb->set_count * lb->set_count; k++) lb->active[k] = rng_uniform(g) < 0.6;
    lb->mask = malloc(lb->n ? lb->n : 1);
    for (size_t i = 0; i < lb->n; i++) {
        double u = rng_uniform(g);
        lb->mask[i] = u < 0.1 ? 0 : u < 0.2 ? SPHNB_MASK_QUERY : u < 0.3 ? SPHNB_MASK_CANDIDATE : 3;
    }
}

static void test_many_sets_shuffled(void **state)
{
    sphnb_context *ctx = *state;
    rng g = {101};
    labelled lb;
    lb_init(&lb, 1500, SPHNB_MAX_SETS, &g);
    for (size_t i = 0; i < lb.n; i++) lb.set_of[i] = (uint8_t)(rng_next(&g) % SPHNB_MAX_SETS);
    check_everything(ctx, &lb, 0.09, "32 sets, shuffled, every combination");
    random_table_and_mask(&lb, &g);
    check_everything(ctx, &lb, 0.09, "32 sets, shuffled, table and mask");
    lb_free(&lb);
}

static void test_empty_sets(void **state)
{
    sphnb_context *ctx = *state;
    rng g = {7};
    labelled lb;
    lb_init(&lb, 1200, 6, &g); /* sets 1, 3 and 5 stay empty */
    for (size_t i = 0; i < lb.n; i++) lb.set_of[i] = (uint8_t)(2 * (rng_next(&g) % 3));
    check_everything(ctx, &lb, 0.1, "empty sets, shuffled");
    random_table_and_mask(&lb, &g);
    lb.active[0 * 6 + 2] = 1; /* a one-way relation */
    lb.active[2 * 6 + 0] = 0;
    check_everything(ctx, &lb, 0.1, "empty sets, table and mask");
    lb_free(&lb);

    lb_init(&lb, 0, 3, &g); /* no particles at all */
    expected e;
    brute_force(&lb, 0.1, &e);
    check(run(ctx, &lb, 0.1, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS), &e, &lb,
          SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, "no particles");
    expect_free(&e);
    lb_free(&lb);
}

/* Sets in runs are searched in place: ascending runs, runs in another order
 * (the table follows them), a single set. */
static void test_runs(void **state)
{
    sphnb_context *ctx = *state;
    rng g = {55};
    labelled lb;
    lb_init(&lb, 1400, 4, &g);
    for (size_t i = 0; i < lb.n; i++) lb.set_of[i] = (uint8_t)(i * 4 / lb.n);
    check_everything(ctx, &lb, 0.1, "ascending runs");
    for (size_t i = 0; i < lb.n; i++) lb.set_of[i] = (uint8_t)(3 - i * 3 / lb.n); /* 3, 2, 1 */
    random_table_and_mask(&lb, &g);
    lb.active[3 * 4 + 1] = 1;
    lb.active[1 * 4 + 3] = 0;
    check_everything(ctx, &lb, 0.1, "descending runs, set 0 empty, table and mask");
    memset(lb.set_of, 0, lb.n);
    lb.set_count = 1;
    lb.active[0] = 1;
    check_everything(ctx, &lb, 0.1, "one set");
    lb_free(&lb);
}

/* set_of NULL, one set: sphnb_search()'s answer, bit for bit. */
static void test_matches_plain_search(void **state)
{
    sphnb_context *ctx = *state;
    rng g = {3};
    labelled lb;
    lb_init(&lb, 3000, 1, &g);
    sphnb_positions pos = lb_positions(&lb);
    ref_result ref;
    assert_int_equal(ref_search(&pos, 0.07, &ref), 0);
    for (int f = 0; f < 7; f++) {
        const sphnb_result *res = NULL;
        assert_int_equal(sphnb_search_labelled(ctx, &pos, NULL, 1, NULL, NULL, 0.07,
                                               all_flag_sets[f], &res),
                         SPHNB_OK);
        assert_int_equal(check_result(res, &ref, all_flag_sets[f], "set_of NULL"), 0);
    }
    ref_free(&ref);
    lb_free(&lb);
}

static void test_bad_input(void **state)
{
    sphnb_context *ctx = *state;
    rng g = {9};
    labelled lb;
    lb_init(&lb, 100, 3, &g);
    for (size_t i = 0; i < lb.n; i++) lb.set_of[i] = (uint8_t)(i % 3);
    lb.set_of[57] = 3;
    lb.set_of[80] = 200;
    sphnb_positions pos = lb_positions(&lb);
    const sphnb_result *res = (const sphnb_result *)(uintptr_t)0x10;
    assert_int_equal(sphnb_search_labelled(ctx, &pos, lb.set_of, 3, NULL, NULL, 0.1,
                                           SPHNB_COUNTS, &res),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_null(res);
    assert_string_equal(sphnb_last_error(ctx),
                        "sphnb_search_labelled: set_of[57] is 3, but set_count is 3 "
                        "(set ids are 0 .. 2)");
    lb.set_of[57] = lb.set_of[80] = 1;
    assert_int_equal(sphnb_search_labelled(ctx, &pos, lb.set_of, 0, NULL, NULL, 0.1,
                                           SPHNB_COUNTS, &res),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_non_null(strstr(sphnb_last_error(ctx), "set_count is 0"));
    assert_int_equal(sphnb_search_labelled(ctx, &pos, lb.set_of, SPHNB_MAX_SETS + 1, NULL, NULL,
                                           0.1, SPHNB_COUNTS, &res),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(sphnb_search_labelled(ctx, &pos, lb.set_of, 3, NULL, NULL, -1.0,
                                           SPHNB_COUNTS, &res),
                     SPHNB_ERR_INVALID_RADIUS);
    assert_int_equal(sphnb_search_labelled(ctx, &pos, lb.set_of, 3, NULL, NULL, 0.1, 0u, &res),
                     SPHNB_ERR_INVALID_ARGUMENT);
    lb.xyz[3 * 42 + 1] = NAN; /* named by the caller's index, not the grouped one */
    assert_int_equal(sphnb_search_labelled(ctx, &pos, lb.set_of, 3, NULL, NULL, 0.1,
                                           SPHNB_COUNTS, &res),
                     SPHNB_ERR_NONFINITE_POSITION);
    assert_string_equal(sphnb_last_error(ctx), "positions[42].y is NaN");
    lb.xyz[3 * 42 + 1] = 0.5;
    assert_int_equal(sphnb_search_labelled(ctx, &pos, lb.set_of, 3, NULL, NULL, 0.1,
                                           SPHNB_COUNTS, &res),
                     SPHNB_OK);
    assert_string_equal(sphnb_last_error(ctx), "");
    lb_free(&lb);
}

typedef struct collected {
    uint32_t *pairs;
    uint64_t count, capacity;
    int calls;
} collected;

static int collect(const uint32_t *pairs, size_t count, void *user)
{
    collected *c = user;
    if (c->count + count > c->capacity) {
        c->capacity = 2 * (c->count + count);
        c->pairs = realloc(c->pairs, 2 * c->capacity * sizeof *c->pairs);
    }
    memcpy(c->pairs + 2 * c->count, pairs, 2 * count * sizeof *pairs);
    c->count += count;
    c->calls++;
    return 0;
}

/* A pair sink gets what result->pairs would hold, in the caller's numbering. */
static void test_pair_sink(void **state)
{
    sphnb_context *ctx = *state;
    rng g = {21};
    labelled lb;
    lb_init(&lb, 2000, 5, &g);
    for (int shuffled = 0; shuffled < 2; shuffled++) {
        for (size_t i = 0; i < lb.n; i++)
            lb.set_of[i] = (uint8_t)(shuffled ? rng_next(&g) % 5 : i * 5 / lb.n);
        lb.use_table = 1;
        lb.active[4 * 5 + 4] = 0;
        expected e;
        brute_force(&lb, 0.08, &e);
        for (int any = 0; any < 2; any++) {
            unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | (any ? 0u : SPHNB_SORTED);
            collected c = {NULL, 0, 0, 0};
            sphnb_set_pair_sink(ctx, collect, &c);
            const sphnb_result *res = run(ctx, &lb, 0.08, what);
            sphnb_set_pair_sink(ctx, NULL, NULL);
            assert_null(res->pairs);
            assert_int_equal(c.count, res->pair_count);
            assert_true(c.calls > 0);
            /* check() reads res->pairs: give it the collected ones */
            sphnb_result copy = *res;
            copy.pairs = c.pairs;
            check(&copy, &e, &lb, what, shuffled ? "sink, shuffled" : "sink, runs");
            free(c.pairs);
        }
        expect_free(&e);
    }
    lb_free(&lb);
}

/* Every allocation failure is reported, leaks nothing, and the context works
 * afterwards. */
static void test_allocation_failures(void **state)
{
    (void)state;
    rng g = {77};
    labelled lb;
    lb_init(&lb, 800, 3, &g);
    for (size_t i = 0; i < lb.n; i++) lb.set_of[i] = (uint8_t)(rng_next(&g) % 3);
    expected e;
    brute_force(&lb, 0.1, &e);
    const unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
    int failed = 0;
    for (long k = 1; k < 200; k++) {
        counting_allocator ca;
        counting_allocator_init(&ca, 0);
        sphnb_context *ctx = make_context(1, &ca);
        ca.fail_at = ca.calls + k; /* from the k-th allocation of the search on, all fail */
        ca.fail_after = 1;
        sphnb_positions pos = lb_positions(&lb);
        const sphnb_result *res = NULL;
        sphnb_status st = sphnb_search_labelled(ctx, &pos, lb.set_of, 3, NULL, NULL, 0.1, what,
                                                &res);
        if (st == SPHNB_ERR_OUT_OF_MEMORY) {
            failed++;
            assert_null(res);
            assert_non_null(strstr(sphnb_last_error(ctx), "out of memory"));
            ca.fail_at = 0;
            res = run(ctx, &lb, 0.1, what);
        } else {
            assert_int_equal(st, SPHNB_OK);
        }
        check(res, &e, &lb, what, "after an allocation failure");
        sphnb_destroy(ctx);
        assert_int_equal(ca.live, 0);
        assert_int_equal(ca.bad_frees, 0);
        if (ca.failures == 0) break; /* past the last allocation */
    }
    assert_true(failed > 3);
    expect_free(&e);
    lb_free(&lb);
}

/* With a skin the context keeps candidates between searches; labelled
 * particles that move a little are re-tested, exactly, in the caller's order. */
static void test_skin_steps(void **state)
{
    (void)state;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = 2;
    cfg.skin = 0.2;
    sphnb_context *ctx = NULL;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    rng g = {31};
    for (int shuffled = 0; shuffled < 2; shuffled++) {
        labelled lb;
        lb_init(&lb, 1500, 4, &g);
        for (size_t i = 0; i < lb.n; i++)
            lb.set_of[i] = (uint8_t)(shuffled ? rng_next(&g) % 4 : i * 4 / lb.n);
        random_table_and_mask(&lb, &g);
        int reused = 0;
        for (int step = 0; step < 4; step++) {
            expected e;
            brute_force(&lb, 0.09, &e);
            const unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
            const sphnb_result *res = run(ctx, &lb, 0.09, what);
            reused += res->skin_reused;
            check(res, &e, &lb, what, shuffled ? "skin, shuffled" : "skin, runs");
            expect_free(&e);
            for (size_t k = 0; k < 3 * lb.n; k++) { /* move by up to 0.5% of r an axis */
                lb.xyz[k] += 0.09 * 0.005 * (2.0 * rng_uniform(&g) - 1.0);
                lb.xyz32[k] = (float)lb.xyz[k];
            }
        }
        assert_true(reused >= 2); /* the candidates were re-tested, not searched again */
        lb_free(&lb);
    }
    sphnb_destroy(ctx);
}

static int setup(void **state)
{
    *state = make_context(2, NULL);
    return *state ? 0 : -1;
}

static int teardown(void **state)
{
    sphnb_destroy(*state);
    return 0;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_many_sets_shuffled),
        cmocka_unit_test(test_empty_sets),
        cmocka_unit_test(test_runs),
        cmocka_unit_test(test_matches_plain_search),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_pair_sink),
        cmocka_unit_test(test_allocation_failures),
        cmocka_unit_test(test_skin_steps),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
