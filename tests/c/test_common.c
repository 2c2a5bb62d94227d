/* Helpers shared by the C tests; see test_common.h. */
#include "test_common.h"

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

const unsigned all_flag_sets[7] = {
    SPHNB_COUNTS,
    SPHNB_PAIRS,
    SPHNB_LISTS,
    SPHNB_COUNTS | SPHNB_PAIRS,
    SPHNB_COUNTS | SPHNB_LISTS,
    SPHNB_PAIRS | SPHNB_LISTS,
    SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS,
};

/* ---- result checks ---- */

#define MAX_REPORTS 5

static size_t report(size_t problems, const char *label, const char *fmt, ...)
{
    if (problems < MAX_REPORTS) {
        char msg[512];
        va_list args;
        va_start(args, fmt);
        vsnprintf(msg, sizeof msg, fmt, args);
        va_end(args);
        print_error("[%s] %s\n", label, msg);
    }
    return problems + 1;
}

static const char *flag_text(unsigned what)
{
    static char buf[64];
    snprintf(buf, sizeof buf, "%s%s%s%s", (what & SPHNB_COUNTS) ? "C" : "",
             (what & SPHNB_PAIRS) ? "P" : "", (what & SPHNB_LISTS) ? "L" : "",
             (what & SPHNB_SORTED) ? " sorted" : "");
    return buf;
}

static int compare_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return x < y ? -1 : x > y;
}

static int compare_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return x < y ? -1 : x > y;
}

/* SPHNB_ANY_ORDER: the pairs sorted by i then j, each checked to have i < j
 * (NULL, and *bad set, if one has not), in a new array. */
static uint32_t *canonical_pairs(const uint32_t *pairs, uint64_t count, size_t *bad)
{
    uint64_t *keys = malloc((count ? count : 1) * sizeof *keys);
    uint32_t *out = malloc((count ? 2 * count : 1) * sizeof *out);
    assert_non_null(keys);
    assert_non_null(out);
    for (uint64_t k = 0; k < count; k++) {
        if (pairs[2 * k] >= pairs[2 * k + 1]) *bad = k;
        keys[k] = (uint64_t)pairs[2 * k] << 32 | pairs[2 * k + 1];
    }
    qsort(keys, count, sizeof *keys, compare_u64);
    for (uint64_t k = 0; k < count; k++) {
        out[2 * k] = (uint32_t)(keys[k] >> 32);
        out[2 * k + 1] = (uint32_t)keys[k];
    }
    free(keys);
    return out;
}

/* SPHNB_ANY_ORDER: every list sorted ascending, in a new array. */
static uint32_t *canonical_lists(const uint64_t *offsets, const uint32_t *indices, size_t n)
{
    uint32_t *out = malloc((offsets[n] ? offsets[n] : 1) * sizeof *out);
    assert_non_null(out);
    if (offsets[n]) memcpy(out, indices, offsets[n] * sizeof *out);
    for (size_t i = 0; i < n; i++)
        qsort(out + offsets[i], (size_t)(offsets[i + 1] - offsets[i]), sizeof *out, compare_u32);
    return out;
}

size_t check_result(const sphnb_result *res, const ref_result *ref, unsigned what,
                    const char *label)
{
    size_t p = 0;
    char where[160];
    snprintf(where, sizeof where, "%s, what=%s", label, flag_text(what));
    if (!res) return report(p, where, "result is NULL");
    if (res->n != ref->n) p = report(p, where, "n is %zu, expected %zu", res->n, ref->n);
    if (res->pair_count != ref->pair_count)
        p = report(p, where, "pair_count is %llu, brute force %llu",
                   (unsigned long long)res->pair_count, (unsigned long long)ref->pair_count);
    if (res->max_count != ref->max_count)
        p = report(p, where, "max_count is %u, brute force %u", res->max_count, ref->max_count);
    if (!(fabs(res->mean_count - ref->mean_count) <= 1e-12 * fmax(1.0, ref->mean_count)))
        p = report(p, where, "mean_count is %.17g, brute force %.17g", res->mean_count,
                   ref->mean_count);
    if (p) return p; /* the arrays would only repeat it */
    size_t n = ref->n;
    /* In any order: the same pairs and lists once sorted. */
    const int any_order = !(what & SPHNB_SORTED); /* the default order */
    uint32_t *sorted_pairs = NULL, *sorted_lists = NULL;
    const uint32_t *pairs = res->pairs, *list_indices = res->list_indices;
    if (any_order && res->pairs) {
        size_t bad = SIZE_MAX;
        pairs = sorted_pairs = canonical_pairs(res->pairs, res->pair_count, &bad);
        if (bad != SIZE_MAX)
            p = report(p, where, "pairs[%zu] is (%u, %u): not i < j", bad, res->pairs[2 * bad],
                       res->pairs[2 * bad + 1]);
    }
    if (any_order && res->list_offsets && res->list_indices)
        list_indices = sorted_lists = canonical_lists(res->list_offsets, res->list_indices, n);

    if (what & SPHNB_COUNTS) {
        if (!res->counts && n)
            p = report(p, where, "counts is NULL though asked for");
        else
            for (size_t i = 0; i < n; i++)
                if (res->counts[i] != ref->counts[i])
                    p = report(p, where, "counts[%zu] is %u, brute force %u", i, res->counts[i],
                               ref->counts[i]);
    } else if (res->counts) {
        p = report(p, where, "counts is not NULL though not asked for");
    }

    if (what & SPHNB_PAIRS) {
        if (!res->pairs && ref->pair_count) {
            p = report(p, where, "pairs is NULL though asked for");
        } else {
            uint64_t k = 0;
            for (size_t i = 0; i < n && p < MAX_REPORTS; i++)
                for (uint64_t e = ref->offsets[i]; e < ref->offsets[i + 1]; e++) {
                    uint32_t j = ref->indices[e];
                    if (j <= i) continue;
                    /* k < pair_count here: the totals agree */
                    if (pairs[2 * k] != i || pairs[2 * k + 1] != j)
                        p = report(p, where, "%spairs[%llu] is (%u, %u), brute force (%zu, %u)",
                                   any_order ? "sorted " : "", (unsigned long long)k,
                                   pairs[2 * k], pairs[2 * k + 1], i, j);
                    k++;
                }
        }
    } else if (res->pairs) {
        p = report(p, where, "pairs is not NULL though not asked for");
    }

    if (what & SPHNB_LISTS) {
        if (!res->list_offsets) {
            p = report(p, where, "list_offsets is NULL though asked for");
        } else if (!res->list_indices && ref->offsets[n]) {
            p = report(p, where, "list_indices is NULL though asked for");
        } else {
            for (size_t i = 0; i <= n; i++)
                if (res->list_offsets[i] != ref->offsets[i]) {
                    p = report(p, where, "list_offsets[%zu] is %llu, brute force %llu", i,
                               (unsigned long long)res->list_offsets[i],
                               (unsigned long long)ref->offsets[i]);
                    break; /* indices would be shifted: compare no further */
                }
            if (!p)
                for (size_t i = 0; i < n; i++)
                    for (uint64_t e = ref->offsets[i]; e < ref->offsets[i + 1]; e++)
                        if (list_indices[e] != ref->indices[e]) {
                            p = report(p, where,
                                       "%sneighbour %llu of particle %zu is %u, brute force %u",
                                       any_order ? "sorted " : "",
                                       (unsigned long long)(e - ref->offsets[i]), i,
                                       list_indices[e], ref->indices[e]);
                            break;
                        }
        }
    } else if (res->list_offsets || res->list_indices) {
        p = report(p, where, "lists are not NULL though not asked for");
    }
    free(sorted_pairs);
    free(sorted_lists);
    return p;
}

size_t compare_results(const sphnb_result *a, const sphnb_result *b, unsigned what,
                       const char *label)
{
    size_t p = 0;
    if (a->n != b->n || a->pair_count != b->pair_count || a->max_count != b->max_count ||
        a->mean_count != b->mean_count)
        return report(p, label, "statistics differ: n %zu/%zu pairs %llu/%llu max %u/%u", a->n,
                      b->n, (unsigned long long)a->pair_count,
                      (unsigned long long)b->pair_count, a->max_count, b->max_count);
    if ((what & SPHNB_COUNTS) && memcmp(a->counts, b->counts, a->n * sizeof *a->counts))
        p = report(p, label, "counts differ");
    if ((what & SPHNB_PAIRS) &&
        memcmp(a->pairs, b->pairs, 2 * (size_t)a->pair_count * sizeof *a->pairs))
        p = report(p, label, "pairs differ");
    if ((what & SPHNB_LISTS) &&
        (memcmp(a->list_offsets, b->list_offsets, (a->n + 1) * sizeof *a->list_offsets) ||
         memcmp(a->list_indices, b->list_indices,
                (size_t)a->list_offsets[a->n] * sizeof *a->list_indices)))
        p = report(p, label, "lists differ");
    return p;
}

size_t compare_any_order(const sphnb_result *sorted, const sphnb_result *any, unsigned what,
                         const char *label)
{
    size_t p = 0, bad = SIZE_MAX;
    if (sorted->n != any->n || sorted->pair_count != any->pair_count)
        return report(p, label, "statistics differ: n %zu/%zu pairs %llu/%llu", sorted->n,
                      any->n, (unsigned long long)sorted->pair_count,
                      (unsigned long long)any->pair_count);
    if ((what & SPHNB_COUNTS) && memcmp(sorted->counts, any->counts, any->n * sizeof *any->counts))
        p = report(p, label, "counts differ");
    if (what & SPHNB_PAIRS) {
        uint32_t *pairs = canonical_pairs(any->pairs, any->pair_count, &bad);
        if (bad != SIZE_MAX) p = report(p, label, "pair %zu is not i < j", bad);
        if (memcmp(pairs, sorted->pairs, 2 * (size_t)any->pair_count * sizeof *pairs))
            p = report(p, label, "pairs differ once sorted");
        free(pairs);
    }
    if (what & SPHNB_LISTS) {
        if (memcmp(sorted->list_offsets, any->list_offsets, (any->n + 1) * sizeof *any->list_offsets))
            return report(p, label, "list offsets differ");
        uint32_t *lists = canonical_lists(any->list_offsets, any->list_indices, any->n);
        if (memcmp(lists, sorted->list_indices,
                   (size_t)any->list_offsets[any->n] * sizeof *lists))
            p = report(p, label, "lists differ once sorted");
        free(lists);
    }
    return p;
}

void search_all_flags_ref(sphnb_context *ctx, const sphnb_positions *pos, double r,
                          const ref_result *ref, const char *label)
{
    size_t problems = 0;
    /* every combination, and those with pairs or lists sorted too */
    for (int f = 0; f < 14; f++) {
        unsigned what = all_flag_sets[f % 7] | (f >= 7 ? SPHNB_SORTED : 0u);
        if (what == (SPHNB_COUNTS | SPHNB_SORTED)) continue;
        const sphnb_result *res = NULL;
        sphnb_status st = sphnb_search(ctx, pos, r, what, &res);
        if (st != SPHNB_OK) {
            print_error("[%s, what=%s] sphnb_search: %s: %s\n", label, flag_text(what),
                        sphnb_status_string(st), sphnb_last_error(ctx));
            problems++;
            continue;
        }
        problems += check_result(res, ref, what, label);
    }
    if (problems) fail_msg("%s: %zu mismatch(es) against the brute force", label, problems);
}

uint64_t search_all_flags(sphnb_context *ctx, const sphnb_positions *pos, double r,
                          const char *label)
{
    ref_result ref;
    assert_int_equal(ref_search(pos, r, &ref), 0);
    search_all_flags_ref(ctx, pos, r, &ref, label);
    uint64_t pairs = ref.pair_count;
    ref_free(&ref);
    return pairs;
}

/* ---- point sets ---- */

void enright_step(double *p, size_t n, double dt)
{
    const double pi = 3.14159265358979323846;
    for (size_t i = 0; i < n; i++) {
        double x = p[3 * i], y = p[3 * i + 1], z = p[3 * i + 2];
        double u = 2.0 * sin(pi * x) * sin(pi * x) * sin(2 * pi * y) * sin(2 * pi * z);
        double v = -sin(2 * pi * x) * sin(pi * y) * sin(pi * y) * sin(2 * pi * z);
        double w = -sin(2 * pi * x) * sin(2 * pi * y) * sin(pi * z) * sin(pi * z);
        p[3 * i] += dt * u;
        p[3 * i + 1] += dt * v;
        p[3 * i + 2] += dt * w;
    }
}

void ps_init(point_set *ps) { memset(ps, 0, sizeof *ps); }

void ps_free(point_set *ps)
{
    free(ps->xyz);
    free(ps->xyz32);
    memset(ps, 0, sizeof *ps);
}

void ps_add(point_set *ps, double x, double y, double z)
{
    if (ps->n == ps->capacity) {
        size_t cap = ps->capacity ? 2 * ps->capacity : 256;
        double *v = realloc(ps->xyz, 3 * cap * sizeof *v);
        assert_non_null(v);
        ps->xyz = v;
        ps->capacity = cap;
    }
    ps->xyz[3 * ps->n] = x;
    ps->xyz[3 * ps->n + 1] = y;
    ps->xyz[3 * ps->n + 2] = z;
    ps->n++;
}

sphnb_positions ps_positions(point_set *ps, sphnb_scalar type)
{
    sphnb_positions pos = {ps->xyz, ps->n, SPHNB_FLOAT64, 0};
    if (type == SPHNB_FLOAT32) {
        free(ps->xyz32);
        ps->xyz32 = malloc((3 * ps->n + 1) * sizeof(float));
        assert_non_null(ps->xyz32);
        for (size_t k = 0; k < 3 * ps->n; k++) ps->xyz32[k] = (float)ps->xyz[k];
        pos.data = ps->xyz32;
        pos.type = SPHNB_FLOAT32;
    }
    return pos;
}

uint64_t rng_next(rng *g)
{
    uint64_t z = (g->s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

double rng_uniform(rng *g) { return (double)(rng_next(g) >> 11) * 0x1p-53; }

double rng_range(rng *g, double a, double b) { return a + (b - a) * rng_uniform(g); }

double rng_gauss(rng *g)
{
    double u = rng_uniform(g), v = rng_uniform(g);
    return sqrt(-2.0 * log(1.0 - u)) * cos(6.283185307179586 * v);
}

/* ---- counting allocator ---- */

#define BLOCK_MAGIC 0x5350484e42u /* "SPHNB" */
typedef struct block_header {
    uint64_t magic;
    size_t size;
    max_align_t pad[1];
} block_header;

static void *ca_allocate(size_t size, void *user)
{
    counting_allocator *ca = user;
    if (!pthread_equal(pthread_self(), ca->owner)) ca->wrong_thread++;
    ca->calls++;
    if (ca->fail_at && (ca->calls == ca->fail_at || (ca->fail_after && ca->calls > ca->fail_at))) {
        ca->failures++;
        return NULL;
    }
    if (size > SIZE_MAX - sizeof(block_header)) return NULL;
    block_header *h = malloc(sizeof(block_header) + size);
    if (!h) return NULL;
    h->magic = BLOCK_MAGIC;
    h->size = size;
    ca->live++;
    ca->live_bytes += size;
    if (ca->live_bytes > ca->peak_bytes) ca->peak_bytes = ca->live_bytes;
    return h + 1;
}

static void ca_deallocate(void *block, void *user)
{
    counting_allocator *ca = user;
    if (!pthread_equal(pthread_self(), ca->owner)) ca->wrong_thread++;
    if (!block) return;
    block_header *h = (block_header *)block - 1;
    if (h->magic != BLOCK_MAGIC) {
        ca->bad_frees++;
        return;
    }
    h->magic = 0;
    ca->live--;
    ca->live_bytes -= h->size;
    free(h);
}

void counting_allocator_init(counting_allocator *ca, long fail_at)
{
    memset(ca, 0, sizeof *ca);
    ca->fail_at = fail_at;
    ca->owner = pthread_self();
}

sphnb_allocator counting_allocator_get(counting_allocator *ca)
{
    sphnb_allocator a = {ca_allocate, ca_deallocate, ca};
    return a;
}

sphnb_context *make_context(int threads, counting_allocator *ca)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = threads;
    if (ca) cfg.allocator = counting_allocator_get(ca);
    sphnb_context *ctx = NULL;
    sphnb_status st = sphnb_create(&cfg, &ctx);
    if (st != SPHNB_OK)
        fail_msg("sphnb_create: %s: %s", sphnb_status_string(st), sphnb_create_error());
    assert_non_null(ctx);
    return ctx;
}

int sink_stop_at_second(const uint32_t *pairs, size_t count, void *user)
{
    (void)pairs;
    (void)count;
    return ++*(int *)user >= 2;
}

void expect_sunk_pairs(const uint32_t *pairs, size_t count, const sphnb_result *array,
                       const sphnb_result *sunk, size_t n)
{
    assert_int_equal(count, array->pair_count);
    assert_int_equal(sunk->pair_count, array->pair_count);
    assert_null(sunk->pairs);
    if (count) assert_memory_equal(pairs, array->pairs, 2 * count * sizeof *pairs);
    if (array->counts && sunk->counts)
        assert_memory_equal(sunk->counts, array->counts, n * sizeof *array->counts);
}
