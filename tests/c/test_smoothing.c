/*
 * Per-particle smoothing lengths (sphnb_set_smoothing_lengths), strict
 * inequality (sphnb_set_strict) and pair flags (SPHNB_PAIR_FLAGS) against a
 * double brute force written here from the header's definitions: gather,
 * scatter, symmetric and mean, inclusive and strict; counts, pairs (ordered
 * for the directed definitions), lists and flags; float32 and float64; ties
 * on a lattice with two h levels, h varying 100x, one huge h among tiny ones,
 * h from the k-th neighbour's distance (that neighbour exactly at R), point
 * sets and masks, periodic boxes, a pair sink, any order, constant h against
 * the fixed radius, threads; and the errors of bad h.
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

/* ---- the brute force ---- */

static int compare_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

static void sort_u32_for_test(uint32_t *v, size_t m) { qsort(v, m, sizeof *v, compare_u32); }

static int compare_u64_for_test(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

typedef struct h_case {
    const double *xyz; /* [3n] exact coordinates (the caller's, as doubles) */
    size_t n;
    const double *h;   /* [n] exact smoothing lengths (NULL: fixed radius) */
    double support, radius;
    int definition, strict;
    /* periodic box */
    unsigned axes;
    double len[3];
    /* sets (set of each particle), table[q * sets + c], masks; NULL: none */
    const int *set_of;
    int sets;
    const uint8_t *table, *mask;
} h_case;

typedef struct h_ref {
    uint32_t *counts;
    uint64_t unordered;          /* pairs either direction relates */
    uint32_t *pairs;             /* [2 unordered] i < j, sorted */
    uint8_t *flags;              /* [unordered] */
    uint64_t *offsets;           /* [n + 1] directed lists */
    uint32_t *lists;
} h_ref;

static double kernel(const h_case *c, size_t i)
{
    return c->h ? c->support * c->h[i] : c->radius;
}

static int in_bound(double d2, double b, int strict) { return strict ? d2 < b : d2 <= b; }

static int active(const h_case *c, size_t i, size_t j)
{
    if (c->mask && (!(c->mask[i] & SPHNB_MASK_QUERY) || !(c->mask[j] & SPHNB_MASK_CANDIDATE)))
        return 0;
    return !c->table || c->table[c->set_of[i] * c->sets + c->set_of[j]];
}

/* The bits of pair i < j: 1 j in i's kernel, 2 i in j's, 4 i counts j,
 * 8 j counts i (roles applied). */
static unsigned pair_bits(const h_case *c, size_t i, size_t j)
{
    double t[3];
    for (int a = 0; a < 3; a++) {
        double d = c->xyz[3 * i + a] - c->xyz[3 * j + a];
        if (c->axes >> a & 1u) { /* the nearest image */
            double up = d + c->len[a], down = d - c->len[a];
            if (fabs(up) < fabs(d)) d = up;
            if (fabs(down) < fabs(d)) d = down;
        }
        t[a] = d;
    }
    double d2 = t[0] * t[0] + t[1] * t[1] + t[2] * t[2];
    double Ri = kernel(c, i), Rj = kernel(c, j);
    int in_i = in_bound(d2, Ri * Ri, c->strict), in_j = in_bound(d2, Rj * Rj, c->strict);
    int i_counts_j, j_counts_i;
    switch (c->definition) {
    case SPHNB_DEFINITION_SCATTER: i_counts_j = in_j, j_counts_i = in_i; break;
    case SPHNB_DEFINITION_SYMMETRIC: i_counts_j = j_counts_i = in_i || in_j; break;
    case SPHNB_DEFINITION_MEAN: {
        double m = 0.5 * (Ri + Rj);
        i_counts_j = j_counts_i = in_bound(d2, m * m, c->strict);
        break;
    }
    default: i_counts_j = in_i, j_counts_i = in_j; break;
    }
    int ij = active(c, i, j), ji = active(c, j, i);
    return (unsigned)((in_i && ij) | (in_j && ji) << 1 | (i_counts_j && ij) << 2 |
                      (j_counts_i && ji) << 3);
}

static void h_ref_make(const h_case *c, h_ref *ref)
{
    const size_t n = c->n;
    memset(ref, 0, sizeof *ref);
    ref->counts = calloc(n ? n : 1, sizeof *ref->counts);
    ref->offsets = calloc(n + 1, sizeof *ref->offsets);
    size_t cap = 1024;
    ref->pairs = malloc(2 * cap * sizeof *ref->pairs);
    ref->flags = malloc(cap);
    uint8_t *bits = malloc(cap);
    for (size_t i = 0; i < n; i++)
        for (size_t j = i + 1; j < n; j++) {
            unsigned b = pair_bits(c, i, j);
            if (!(b & 12u)) continue;
            if (ref->unordered == cap) {
                cap *= 2;
                ref->pairs = realloc(ref->pairs, 2 * cap * sizeof *ref->pairs);
                ref->flags = realloc(ref->flags, cap);
                bits = realloc(bits, cap);
            }
            ref->pairs[2 * ref->unordered] = (uint32_t)i;
            ref->pairs[2 * ref->unordered + 1] = (uint32_t)j;
            ref->flags[ref->unordered] = (uint8_t)(b & 3u);
            bits[ref->unordered++] = (uint8_t)b;
            ref->counts[i] += (b & 4u) != 0;
            ref->counts[j] += (b & 8u) != 0;
        }
    for (size_t i = 0; i < n; i++) ref->offsets[i + 1] = ref->offsets[i] + ref->counts[i];
    ref->lists = malloc((ref->offsets[n] + 1) * sizeof *ref->lists);
    uint64_t *cursor = malloc((n + 1) * sizeof *cursor);
    memcpy(cursor, ref->offsets, (n + 1) * sizeof *cursor);
    /* pairs come sorted by (i, j): the entries below a list's particle first,
     * ascending, then those above */
    for (uint64_t p = 0; p < ref->unordered; p++) {
        uint32_t i = ref->pairs[2 * p], j = ref->pairs[2 * p + 1];
        if (bits[p] & 8u) ref->lists[cursor[j]++] = i;
    }
    for (uint64_t p = 0; p < ref->unordered; p++) {
        uint32_t i = ref->pairs[2 * p], j = ref->pairs[2 * p + 1];
        if (bits[p] & 4u) ref->lists[cursor[i]++] = j;
    }
    free(cursor);
    free(bits);
}

static void h_ref_free(h_ref *ref)
{
    free(ref->counts);
    free(ref->pairs);
    free(ref->flags);
    free(ref->offsets);
    free(ref->lists);
}

static int directed(int definition)
{
    return definition == SPHNB_DEFINITION_GATHER || definition == SPHNB_DEFINITION_SCATTER;
}

/* Compares one result with the reference; returns the mismatches. */
static size_t check_h(const sphnb_result *res, const h_ref *ref, const h_case *c, unsigned what,
                      const char *label)
{
    size_t bad = 0;
    const size_t n = c->n;
    assert_int_equal(res->n, n);
    if (what & SPHNB_COUNTS)
        for (size_t i = 0; i < n; i++)
            if (res->counts[i] != ref->counts[i] && bad++ < 5)
                print_error("%s: count[%zu] = %u, expected %u\n", label, i, res->counts[i],
                            ref->counts[i]);
    uint64_t sum = ref->offsets[n];
    if (what & SPHNB_LISTS) {
        for (size_t i = 0; i <= n; i++)
            if (res->list_offsets[i] != ref->offsets[i] && bad++ < 5)
                print_error("%s: list_offsets[%zu] = %llu, expected %llu\n", label, i,
                            (unsigned long long)res->list_offsets[i],
                            (unsigned long long)ref->offsets[i]);
        if (!bad) {
            for (size_t i = 0; i < n; i++) {
                uint64_t b = ref->offsets[i], m = ref->offsets[i + 1] - b;
                uint32_t *got = malloc((m + 1) * sizeof *got);
                memcpy(got, res->list_indices + b, m * sizeof *got);
                if (!(what & SPHNB_SORTED)) sort_u32_for_test(got, m);
                if (memcmp(got, ref->lists + b, m * sizeof *got) && bad++ < 5)
                    print_error("%s: list %zu differs\n", label, i);
                free(got);
            }
        }
    }
    if (what & SPHNB_PAIRS) {
        const int flags = (what & SPHNB_PAIR_FLAGS) != 0;
        if (flags || !directed(c->definition)) {
            if (res->pair_count != ref->unordered) {
                print_error("%s: %llu pairs, expected %llu\n", label,
                            (unsigned long long)res->pair_count,
                            (unsigned long long)ref->unordered);
                return bad + 1;
            }
            /* without SPHNB_SORTED in the order they were found: compared
             * sorted (i << 32 | j, the flags beside) */
            uint64_t *got = malloc((ref->unordered + 1) * sizeof *got);
            for (uint64_t p = 0; p < ref->unordered; p++)
                got[p] = ((uint64_t)res->pairs[2 * p] << 40) | ((uint64_t)res->pairs[2 * p + 1] << 8) |
                         (flags ? res->pair_flags[p] : 0u);
            if (!(what & SPHNB_SORTED)) qsort(got, ref->unordered, sizeof *got, compare_u64_for_test);
            for (uint64_t p = 0; p < ref->unordered; p++) {
                const uint32_t i = (uint32_t)(got[p] >> 40), j = (uint32_t)(got[p] >> 8 & 0xFFFFFFFFu);
                const unsigned f = (unsigned)(got[p] & 0xFFu);
                if ((i != ref->pairs[2 * p] || j != ref->pairs[2 * p + 1]) && bad++ < 5)
                    print_error("%s: pair %llu = (%u, %u), expected (%u, %u)\n", label,
                                (unsigned long long)p, i, j, ref->pairs[2 * p], ref->pairs[2 * p + 1]);
                if (flags && f != ref->flags[p] && bad++ < 5)
                    print_error("%s: flags of pair %llu = %u, expected %u\n", label,
                                (unsigned long long)p, f, ref->flags[p]);
            }
            free(got);
        } else {
            if (res->pair_count != sum) {
                print_error("%s: %llu ordered pairs, expected %llu\n", label,
                            (unsigned long long)res->pair_count, (unsigned long long)sum);
                return bad + 1;
            }
            uint64_t p = 0;
            for (size_t i = 0; i < n; i++)
                for (uint64_t k = ref->offsets[i]; k < ref->offsets[i + 1]; k++, p++)
                    if ((res->pairs[2 * p] != i || res->pairs[2 * p + 1] != ref->lists[k]) &&
                        bad++ < 5)
                        print_error("%s: ordered pair %llu = (%u, %u), expected (%zu, %u)\n",
                                    label, (unsigned long long)p, res->pairs[2 * p],
                                    res->pairs[2 * p + 1], i, ref->lists[k]);
        }
    } else {
        uint64_t expect =
            directed(c->definition) && !(what & SPHNB_PAIR_FLAGS) ? sum : ref->unordered;
        if (c->h && res->pair_count != expect && bad++ < 5)
            print_error("%s: pair_count %llu, expected %llu\n", label,
                        (unsigned long long)res->pair_count, (unsigned long long)expect);
    }
    return bad;
}

/* Positions and h of a case in the given types (float32: values that are
 * floats exactly, so both types search the same). */
typedef struct h_data {
    double *xyz, *h;
    float *xyz32, *h32;
    size_t n;
} h_data;

static void h_data_init(h_data *d, size_t n)
{
    d->n = n;
    d->xyz = calloc(3 * n + 1, sizeof *d->xyz);
    d->h = calloc(n + 1, sizeof *d->h);
    d->xyz32 = calloc(3 * n + 1, sizeof *d->xyz32);
    d->h32 = calloc(n + 1, sizeof *d->h32);
}

static void h_data_floats(h_data *d)
{
    for (size_t k = 0; k < 3 * d->n; k++) d->xyz[k] = (double)(d->xyz32[k] = (float)d->xyz[k]);
    for (size_t k = 0; k < d->n; k++) d->h[k] = (double)(d->h32[k] = (float)d->h[k]);
}

static void h_data_free(h_data *d)
{
    free(d->xyz);
    free(d->h);
    free(d->xyz32);
    free(d->h32);
}

static const unsigned output_modes[] = {
    SPHNB_COUNTS,
    /* symmetric: the pairs the CPU kernels decide themselves (exact_pairs) */
    SPHNB_COUNTS | SPHNB_PAIRS,
    SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED,
    /* sorted pairs without lists: the lists writer's own lists (write_exact_lists) */
    SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_SORTED,
    SPHNB_PAIRS | SPHNB_PAIR_FLAGS | SPHNB_SORTED,
    SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_PAIR_FLAGS,
    SPHNB_LISTS,
};

/* Every definition, inclusive and strict, both scalar types, every output
 * mode, against the brute force. */
static void check_types(sphnb_context *ctx, h_data *d, double support, const char *name,
                        int types)
{
    for (int def = SPHNB_DEFINITION_GATHER; def <= SPHNB_DEFINITION_MEAN; def++)
        for (int strict = 0; strict <= 1; strict++) {
            h_case c = {d->xyz, d->n, d->h, support, 0.0, def, strict, 0, {0, 0, 0},
                        NULL, 0, NULL, NULL};
            h_ref ref;
            h_ref_make(&c, &ref);
            for (int type = 0; type < 2; type++) {
                const int f32 = type == 1;
                if (!(types >> type & 1)) continue;
                sphnb_positions pos = {f32 ? (const void *)d->xyz32 : (const void *)d->xyz, d->n,
                                       f32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64, 0};
                assert_int_equal(sphnb_set_smoothing_lengths(
                                     ctx, f32 ? (const void *)d->h32 : (const void *)d->h,
                                     f32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64, 0, support, def),
                                 SPHNB_OK);
                sphnb_set_strict(ctx, strict);
                for (size_t m = 0; m < sizeof output_modes / sizeof *output_modes; m++) {
                    char label[160];
                    snprintf(label, sizeof label, "%s, definition %d, strict %d, %s, what 0x%x",
                             name, def, strict, f32 ? "float32" : "float64", output_modes[m]);
                    const sphnb_result *res;
                    sphnb_status st = sphnb_search(ctx, &pos, 0.0, output_modes[m], &res);
                    if (st != SPHNB_OK) print_error("%s: %s\n", label, sphnb_last_error(ctx));
                    assert_int_equal(st, SPHNB_OK);
                    assert_int_equal(res->definition, def);
                    assert_int_equal(check_h(res, &ref, &c, output_modes[m], label), 0);
                }
            }
            h_ref_free(&ref);
        }
    sphnb_set_strict(ctx, 0);
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, NULL, SPHNB_FLOAT64, 0, 1.0, 0), SPHNB_OK);
}

static void check_all(sphnb_context *ctx, h_data *d, double support, const char *name)
{
    check_types(ctx, d, support, name, 3);
}

/* ---- cases ---- */

static int group_setup(void **state)
{
    *state = make_context(0, NULL);
    return 0;
}

static int group_teardown(void **state)
{
    sphnb_destroy(*state);
    return 0;
}

/* h log-uniform over 100x in a clustered cloud. */
static void test_h_varying_100x(void **state)
{
    h_data d;
    h_data_init(&d, 900);
    rng g = {7};
    for (size_t i = 0; i < d.n; i++) {
        double s = i % 3 == 0 ? 0.05 : 0.3; /* two clusters of different density */
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = (i % 2 ? 0.5 : 0.0) + s * rng_gauss(&g);
        d.h[i] = 0.004 * pow(100.0, rng_uniform(&g));
    }
    h_data_floats(&d);
    check_all(*state, &d, 1.0, "h varying 100x");
    check_all(*state, &d, 2.0, "h varying 100x, support 2");
    h_data_free(&d);
}

/* A unit lattice with two h levels whose R fall exactly on lattice
 * distances: inclusive and strict differ on every tie. */
/* A side^3 lattice of spacing 1 in d (made here). */
static void lattice(h_data *d, int side)
{
    h_data_init(d, (size_t)side * side * side);
    size_t k = 0;
    for (int x = 0; x < side; x++)
        for (int y = 0; y < side; y++)
            for (int z = 0; z < side; z++, k++)
                d->xyz[3 * k] = x, d->xyz[3 * k + 1] = y, d->xyz[3 * k + 2] = z;
}

static void test_lattice_ties(void **state)
{
    h_data d;
    lattice(&d, 8);
    for (size_t k = 0; k < d.n; k++) /* R = 1 or 2, K = 1 */
        d.h[k] = (int)(d.xyz[3 * k] + d.xyz[3 * k + 1] + d.xyz[3 * k + 2]) % 2 ? 1.0 : 2.0;
    h_data_floats(&d);
    check_all(*state, &d, 1.0, "lattice ties");
    /* R = sqrt(2) * 1.5 / 1.5 ... a support that makes R hit sqrt 2 and sqrt 3 */
    for (size_t i = 0; i < d.n; i++) d.h[i] = d.h[i] == 1.0 ? sqrt(2.0) : sqrt(3.0);
    for (size_t i = 0; i < d.n; i++) d.h32[i] = (float)d.h[i];
    for (size_t i = 0; i < d.n; i++) d.h[i] = d.h32[i];
    check_all(*state, &d, 1.0, "lattice ties at sqrt 2 / sqrt 3");
    h_data_free(&d);
}

/* h varying less than the ratio of the levels (1.6): every particle in one
 * level, the slots in the caller's order (no level order is made), in a
 * cloud whose order is random in space. */
static void test_one_level(void **state)
{
    h_data d;
    h_data_init(&d, 800);
    rng g = {17};
    for (size_t i = 0; i < d.n; i++) {
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_uniform(&g);
        d.h[i] = 0.06 * pow(1.5, rng_uniform(&g));
    }
    h_data_floats(&d);
    check_all(*state, &d, 1.0, "one level");
    h_data_free(&d);
    /* ties at one level: a lattice with R = 1 or 1.5 (within 1.6x), so
     * that R = 1 falls exactly on the nearest lattice distance (and the
     * mean of two R = 1 too), and with R = 1 or the float nearest sqrt 2 */
    lattice(&d, 6);
    for (size_t k = 0; k < d.n; k++)
        d.h[k] = (int)(d.xyz[3 * k] + 2 * d.xyz[3 * k + 1] + d.xyz[3 * k + 2]) % 3 ? 1.0 : 1.5;
    h_data_floats(&d);
    check_all(*state, &d, 1.0, "lattice ties at one level");
    for (size_t i = 0; i < d.n; i++) d.h32[i] = d.h[i] == 1.0 ? 1.0f : (float)sqrt(2.0);
    for (size_t i = 0; i < d.n; i++) d.h[i] = d.h32[i];
    check_all(*state, &d, 1.0, "lattice ties at one level, 1 and sqrt 2");
    h_data_free(&d);
}

/* One huge h among tiny ones: its count is everyone, the others' few. */
static void test_one_huge_h(void **state)
{
    h_data d;
    h_data_init(&d, 700);
    rng g = {11};
    for (size_t i = 0; i < d.n; i++) {
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_uniform(&g);
        d.h[i] = 0.03 + 0.01 * rng_uniform(&g);
    }
    d.h[123] = 1e3;
    h_data_floats(&d);
    check_all(*state, &d, 1.0, "one huge h");
    h_data_free(&d);
}

/* h from the distance of the 8th nearest neighbour: that neighbour lies
 * exactly at R_i, a hard exactness case. */
static void test_h_from_kth_neighbour(void **state)
{
    h_data d;
    h_data_init(&d, 600);
    rng g = {19};
    for (size_t i = 0; i < d.n; i++)
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = (float)(rng_gauss(&g) * (i % 4 ? 1 : 0.1));
    for (size_t i = 0; i < 3 * d.n; i++) d.xyz32[i] = (float)d.xyz[i];
    double *dist = malloc(d.n * sizeof *dist);
    for (size_t i = 0; i < d.n; i++) {
        size_t m = 0;
        for (size_t j = 0; j < d.n; j++) {
            if (j == i) continue;
            double dx = d.xyz[3 * i] - d.xyz[3 * j], dy = d.xyz[3 * i + 1] - d.xyz[3 * j + 1],
                   dz = d.xyz[3 * i + 2] - d.xyz[3 * j + 2];
            dist[m++] = sqrt(dx * dx + dy * dy + dz * dz);
        }
        for (int k = 0; k < 8; k++) /* partial selection of the 8 smallest */
            for (size_t j = k + 1; j < m; j++)
                if (dist[j] < dist[k]) {
                    double t = dist[j];
                    dist[j] = dist[k];
                    dist[k] = t;
                }
        d.h[i] = dist[7];
        d.h32[i] = (float)d.h[i];
    }
    free(dist);
    check_types(*state, &d, 1.0, "h from the 8th neighbour (float64 h)", 1);
    for (size_t i = 0; i < d.n; i++) d.h[i] = d.h32[i]; /* the float32 h, one bit off */
    check_all(*state, &d, 1.0, "h from the 8th neighbour (float32 h)");
    h_data_free(&d);
}

/* Constant h: the fixed-radius search's answer. */
static void test_constant_h_is_fixed_radius(void **state)
{
    sphnb_context *ctx = *state;
    h_data d;
    h_data_init(&d, 2000);
    rng g = {23};
    for (size_t i = 0; i < d.n; i++) {
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_uniform(&g);
        d.h[i] = 0.04;
    }
    h_data_floats(&d);
    check_all(ctx, &d, 2.5, "constant h");
    /* and the same counts as sphnb_search at r = K h */
    sphnb_positions pos = {d.xyz, d.n, SPHNB_FLOAT64, 0};
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, &pos, 2.5 * d.h[0], SPHNB_COUNTS, &res), SPHNB_OK);
    uint32_t *fixed = malloc(d.n * sizeof *fixed);
    memcpy(fixed, res->counts, d.n * sizeof *fixed);
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, d.h, SPHNB_FLOAT64, 0, 2.5,
                                                 SPHNB_DEFINITION_SYMMETRIC),
                     SPHNB_OK);
    assert_int_equal(sphnb_search(ctx, &pos, 0.0, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_memory_equal(res->counts, fixed, d.n * sizeof *fixed);
    free(fixed);
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, NULL, SPHNB_FLOAT64, 0, 1.0, 0), SPHNB_OK);
    h_data_free(&d);
}

/* Strict with a fixed radius, and pair flags with a fixed radius. */
static void test_strict_fixed_radius_and_flags(void **state)
{
    sphnb_context *ctx = *state;
    h_data d;
    h_data_init(&d, 6 * 6 * 6);
    size_t k = 0;
    for (int x = 0; x < 6; x++)
        for (int y = 0; y < 6; y++)
            for (int z = 0; z < 6; z++, k++)
                d.xyz[3 * k] = x * 0.5, d.xyz[3 * k + 1] = y * 0.5, d.xyz[3 * k + 2] = z * 0.5;
    for (int strict = 0; strict <= 1; strict++) {
        h_case c = {d.xyz, d.n, NULL, 1.0, 0.5, SPHNB_DEFINITION_FIXED, strict, 0, {0, 0, 0},
                    NULL, 0, NULL, NULL};
        h_ref ref;
        h_ref_make(&c, &ref);
        sphnb_set_strict(ctx, strict);
        sphnb_positions pos = {d.xyz, d.n, SPHNB_FLOAT64, 0};
        const unsigned modes[] = {SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED,
                                  SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_PAIR_FLAGS | SPHNB_SORTED,
                                  SPHNB_PAIRS | SPHNB_LISTS};
        for (int m = 0; m < 3; m++) {
            const sphnb_result *res;
            assert_int_equal(sphnb_search(ctx, &pos, 0.5, modes[m], &res), SPHNB_OK);
            assert_int_equal(res->strict, strict);
            /* any order pairs: compare as a set via counts and lists only */
            unsigned what = modes[m] & SPHNB_SORTED ? modes[m] : (modes[m] & ~SPHNB_PAIRS);
            assert_int_equal(check_h(res, &ref, &c, what, strict ? "strict r" : "r"), 0);
        }
        /* the lattice at spacing r: strict has no neighbours at all */
        if (strict) assert_int_equal(ref.unordered, 0);
        h_ref_free(&ref);
    }
    sphnb_set_strict(ctx, 0);
    h_data_free(&d);
}

/* Point sets with an activation table and masks, per direction. */
static void test_sets_and_masks(void **state)
{
    sphnb_context *ctx = *state;
    const size_t n0 = 300, n1 = 200;
    h_data d;
    h_data_init(&d, n0 + n1);
    rng g = {31};
    int *set_of = malloc(d.n * sizeof *set_of);
    uint8_t *mask = malloc(d.n);
    for (size_t i = 0; i < d.n; i++) {
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_uniform(&g);
        d.h[i] = rng_uniform(&g);
        set_of[i] = i < n0 ? 0 : 1;
        mask[i] = (uint8_t)(i % 7 == 0 ? SPHNB_MASK_QUERY : i % 11 == 0 ? SPHNB_MASK_CANDIDATE : 3);
    }
    const uint8_t table[4] = {1, 1, 1, 0}; /* set 1 with itself off */
    double *u = malloc(d.n * sizeof *u);
    memcpy(u, d.h, d.n * sizeof *u);
    /* h over 10x (levels), then over 1.5x (one level) */
    for (int k = 0; k < 2 * SPHNB_DEFINITION_MEAN; k++) {
        const int def = SPHNB_DEFINITION_GATHER + k % SPHNB_DEFINITION_MEAN;
        for (size_t i = 0; i < d.n; i++)
            d.h[i] = k >= SPHNB_DEFINITION_MEAN ? 0.06 * pow(1.5, u[i]) : 0.03 * pow(10.0, u[i]);
        h_case c = {d.xyz, d.n, d.h, 1.0, 0.0, def, 0, 0, {0, 0, 0}, set_of, 2, table, mask};
        h_ref ref;
        h_ref_make(&c, &ref);
        sphnb_point_set sets[2] = {{{d.xyz, n0, SPHNB_FLOAT64, 0}, mask},
                                   {{d.xyz + 3 * n0, n1, SPHNB_FLOAT64, 0}, mask + n0}};
        assert_int_equal(sphnb_set_smoothing_lengths(ctx, d.h, SPHNB_FLOAT64, 0, 1.0, def),
                         SPHNB_OK);
        const sphnb_result *res;
        const unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
        assert_int_equal(sphnb_search_sets(ctx, sets, 2, table, 0.0, what, &res), SPHNB_OK);
        assert_int_equal(check_h(res, &ref, &c, what, "sets and masks"), 0);
        assert_int_equal(sphnb_search_sets(ctx, sets, 2, table, 0.0, what | SPHNB_PAIR_FLAGS,
                                           &res),
                         SPHNB_OK);
        assert_int_equal(check_h(res, &ref, &c, what | SPHNB_PAIR_FLAGS, "sets, flags"), 0);
        h_ref_free(&ref);
    }
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, NULL, SPHNB_FLOAT64, 0, 1.0, 0), SPHNB_OK);
    free(u);
    free(set_of);
    free(mask);
    h_data_free(&d);
}

/* Particles labelled by set in interleaved order (sphnb_search_labelled
 * groups them and maps back): ordered pairs, flags and lists in the
 * caller's numbering. */
static void test_labelled(void **state)
{
    sphnb_context *ctx = *state;
    h_data d;
    h_data_init(&d, 700);
    rng g = {47};
    int *set_of = malloc(d.n * sizeof *set_of);
    uint8_t *labels = malloc(d.n), *mask = malloc(d.n);
    for (size_t i = 0; i < d.n; i++) {
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_uniform(&g);
        d.h[i] = 0.03 * pow(6.0, rng_uniform(&g));
        set_of[i] = (int)(rng_next(&g) % 3);
        labels[i] = (uint8_t)set_of[i];
        mask[i] = (uint8_t)(i % 13 == 0 ? SPHNB_MASK_CANDIDATE : 3);
    }
    const uint8_t table[9] = {1, 1, 0, 1, 0, 1, 1, 1, 1};
    const unsigned modes[] = {SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS | SPHNB_SORTED,
                              SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_PAIR_FLAGS | SPHNB_SORTED,
                              SPHNB_PAIRS | SPHNB_PAIR_FLAGS | SPHNB_LISTS};
    for (int def = SPHNB_DEFINITION_GATHER; def <= SPHNB_DEFINITION_MEAN; def++) {
        h_case c = {d.xyz, d.n, d.h, 1.0, 0.0, def, 0, 0, {0, 0, 0}, set_of, 3, table, mask};
        h_ref ref;
        h_ref_make(&c, &ref);
        assert_int_equal(sphnb_set_smoothing_lengths(ctx, d.h, SPHNB_FLOAT64, 0, 1.0, def),
                         SPHNB_OK);
        sphnb_positions pos = {d.xyz, d.n, SPHNB_FLOAT64, 0};
        for (int m = 0; m < 3; m++) {
            const sphnb_result *res;
            sphnb_status st = sphnb_search_labelled(ctx, &pos, labels, 3, table, mask, 0.0,
                                                    modes[m], &res);
            if (st != SPHNB_OK) print_error("%s\n", sphnb_last_error(ctx));
            assert_int_equal(st, SPHNB_OK);
            /* the default order: pairs compared only when sorted */
            unsigned what = modes[m] & SPHNB_SORTED ? modes[m]
                                                    : SPHNB_LISTS | SPHNB_PAIR_FLAGS;
            assert_int_equal(check_h(res, &ref, &c, what, "labelled"), 0);
        }
        h_ref_free(&ref);
    }
    /* a bad h is named by the caller's index */
    d.h[401] = NAN;
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, d.h, SPHNB_FLOAT64, 0, 1.0,
                                                 SPHNB_DEFINITION_GATHER),
                     SPHNB_OK);
    sphnb_positions pos = {d.xyz, d.n, SPHNB_FLOAT64, 0};
    const sphnb_result *res;
    assert_int_equal(sphnb_search_labelled(ctx, &pos, labels, 3, table, mask, 0.0, SPHNB_COUNTS,
                                           &res),
                     SPHNB_ERR_INVALID_RADIUS);
    assert_non_null(strstr(sphnb_last_error(ctx), "h[401]"));
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, NULL, SPHNB_FLOAT64, 0, 1.0, 0), SPHNB_OK);
    free(set_of);
    free(labels);
    free(mask);
    h_data_free(&d);
}

/* A fully periodic box and a channel periodic in x, with h. */
static void test_periodic(void **state)
{
    sphnb_context *ctx = *state;
    h_data d;
    h_data_init(&d, 800);
    rng g = {37};
    for (size_t i = 0; i < d.n; i++) {
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_uniform(&g);
        d.h[i] = 0.02 * pow(10.0, rng_uniform(&g));
    }
    d.xyz[0] = 0.0, d.xyz[3] = 1.0; /* on both faces */
    const double box[6] = {0, 1, 0, 1, 0, 1};
    const unsigned axes_cases[2] = {7u, 1u};
    for (int ac = 0; ac < 2; ac++)
        for (int def = SPHNB_DEFINITION_GATHER; def <= SPHNB_DEFINITION_MEAN; def++) {
            h_case c = {d.xyz, d.n, d.h, 1.0, 0.0, def, 0, axes_cases[ac], {1, 1, 1},
                        NULL, 0, NULL, NULL};
            h_ref ref;
            h_ref_make(&c, &ref);
            assert_int_equal(sphnb_set_periodic_box(ctx, box, axes_cases[ac]), SPHNB_OK);
            assert_int_equal(sphnb_set_smoothing_lengths(ctx, d.h, SPHNB_FLOAT64, 0, 1.0, def),
                             SPHNB_OK);
            sphnb_positions pos = {d.xyz, d.n, SPHNB_FLOAT64, 0};
            const sphnb_result *res;
            const unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
            sphnb_status st = sphnb_search(ctx, &pos, 0.0, what, &res);
            if (st != SPHNB_OK) print_error("%s\n", sphnb_last_error(ctx));
            assert_int_equal(st, SPHNB_OK);
            assert_int_equal(check_h(res, &ref, &c, what, "periodic"), 0);
            h_ref_free(&ref);
        }
    /* Pairs through an image only: a few coarse particles against the
     * x = 0 face, many fine ones against x = 1, far apart directly (the
     * finer particles a level can reach include those near a face) */
    {
        h_data e;
        h_data_init(&e, 440);
        for (size_t i = 0; i < e.n; i++) {
            const int coarse = i < 40;
            e.xyz[3 * i] = coarse ? 0.02 * rng_uniform(&g) : 1.0 - 0.02 * rng_uniform(&g);
            for (int a = 1; a < 3; a++) e.xyz[3 * i + a] = 0.4 + 0.2 * rng_uniform(&g);
            e.h[i] = coarse ? 0.05 : 0.004 * pow(1.5, rng_uniform(&g));
        }
        for (int def = SPHNB_DEFINITION_GATHER; def <= SPHNB_DEFINITION_MEAN; def++) {
            h_case c = {e.xyz, e.n, e.h, 1.0, 0.0, def, 0, 1u, {1, 1, 1}, NULL, 0, NULL, NULL};
            h_ref ref;
            h_ref_make(&c, &ref);
            assert_int_equal(sphnb_set_periodic_box(ctx, box, 1u), SPHNB_OK);
            assert_int_equal(sphnb_set_smoothing_lengths(ctx, e.h, SPHNB_FLOAT64, 0, 1.0, def),
                             SPHNB_OK);
            sphnb_positions pos = {e.xyz, e.n, SPHNB_FLOAT64, 0};
            for (size_t m = 0; m < sizeof output_modes / sizeof *output_modes; m++) {
                const sphnb_result *res;
                assert_int_equal(sphnb_search(ctx, &pos, 0.0, output_modes[m], &res), SPHNB_OK);
                assert_int_equal(check_h(res, &ref, &c, output_modes[m], "through the x image"), 0);
            }
            h_ref_free(&ref);
        }
        h_data_free(&e);
    }
    /* the image of every pair: the nearest one, k = 0 on open axes, and
     * the same pairs as without images */
    for (int ac = 0; ac < 2; ac++) {
        const unsigned axes = axes_cases[ac];
        assert_int_equal(sphnb_set_periodic_box(ctx, box, axes), SPHNB_OK);
        assert_int_equal(sphnb_set_smoothing_lengths(ctx, d.h, SPHNB_FLOAT64, 0, 1.0,
                                                     SPHNB_DEFINITION_SYMMETRIC),
                         SPHNB_OK);
        sphnb_positions pos = {d.xyz, d.n, SPHNB_FLOAT64, 0};
        const sphnb_result *res;
        assert_int_equal(sphnb_search(ctx, &pos, 0.0, SPHNB_PAIRS | SPHNB_PAIR_IMAGES, &res),
                         SPHNB_OK);
        assert_non_null(res->pair_images);
        size_t across = 0;
        for (uint64_t k = 0; k < res->pair_count; k++) {
            const uint32_t i = res->pairs[2 * k], j = res->pairs[2 * k + 1];
            double d2 = 0.0;
            for (int a = 0; a < 3; a++) {
                const int kk = SPHNB_PAIR_IMAGE_K(res->pair_images[k], a);
                const double t = (d.xyz[3 * i + a] - d.xyz[3 * j + a]) + kk * 1.0;
                if (!(axes >> a & 1u)) assert_int_equal(kk, 0);
                assert_true(fabs(t) <= 0.5); /* the nearest image (L = 1) */
                d2 += t * t;
                across += kk != 0;
            }
            const double Ri = d.h[i], Rj = d.h[j];
            assert_true(d2 <= Ri * Ri || d2 <= Rj * Rj);
        }
        assert_true(across > 0);
        /* fixed radius too */
        assert_int_equal(sphnb_set_smoothing_lengths(ctx, NULL, SPHNB_FLOAT64, 0, 1.0, 0),
                         SPHNB_OK);
        assert_int_equal(sphnb_search(ctx, &pos, 0.05, SPHNB_PAIRS | SPHNB_PAIR_IMAGES, &res),
                         SPHNB_OK);
        const uint64_t with_images = res->pair_count;
        for (uint64_t k = 0; k < res->pair_count; k++)
            for (int a = 0; a < 3; a++) {
                const int kk = SPHNB_PAIR_IMAGE_K(res->pair_images[k], a);
                const uint32_t i = res->pairs[2 * k], j = res->pairs[2 * k + 1];
                assert_true(fabs((d.xyz[3 * i + a] - d.xyz[3 * j + a]) + kk * 1.0) <= 0.05);
            }
        assert_int_equal(sphnb_search(ctx, &pos, 0.05, SPHNB_PAIRS, &res), SPHNB_OK);
        assert_int_equal(res->pair_count, with_images);
    }
    /* 2 max R > L is refused */
    d.h[5] = 0.6;
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, d.h, SPHNB_FLOAT64, 0, 1.0,
                                                 SPHNB_DEFINITION_GATHER),
                     SPHNB_OK);
    sphnb_positions pos = {d.xyz, d.n, SPHNB_FLOAT64, 0};
    const sphnb_result *res;
    assert_int_equal(sphnb_search(ctx, &pos, 0.0, SPHNB_COUNTS, &res), SPHNB_ERR_INVALID_RADIUS);
    assert_non_null(strstr(sphnb_last_error(ctx), "periodic"));
    assert_int_equal(sphnb_set_periodic_box(ctx, NULL, 0), SPHNB_OK);
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, NULL, SPHNB_FLOAT64, 0, 1.0, 0), SPHNB_OK);
    h_data_free(&d);
}

typedef struct sink_copy {
    uint32_t *pairs;
    size_t count;
} sink_copy;

static int copy_pairs(const uint32_t *pairs, size_t count, void *user)
{
    sink_copy *s = user;
    s->pairs = realloc(s->pairs, 2 * (s->count + count) * sizeof *s->pairs + 8);
    memcpy(s->pairs + 2 * s->count, pairs, 2 * count * sizeof *pairs);
    s->count += count;
    return 0;
}

/* A pair sink gets the pairs the array would hold; threads 1 and 2 agree
 * on a large set. */
/* The skin with smoothing lengths: steps that move the particles and change
 * h a little decide the kept pairs again (skin_reused), a step beyond the
 * skin keeps new ones; every step, every definition and output mode, in an
 * open and in a periodic box, the brute force's answer. */
static void test_skin_steps(void **state)
{
    (void)state;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.skin = 0.2;
    sphnb_context *ctx;
    assert_int_equal(sphnb_create(&cfg, &ctx), SPHNB_OK);
    h_data d;
    h_data_init(&d, 1500);
    const double box[6] = {0, 1, 0, 1, 0, 1};
    /* open, periodic, and two sets with masks (open; set 1 with itself
     * off), whose masks change at step 5: no reuse across that change */
    const size_t n0 = 900;
    int *set_of = malloc(d.n * sizeof *set_of);
    uint8_t *mask = malloc(d.n);
    const uint8_t table[4] = {1, 1, 1, 0};
    for (int variant = 0; variant <= 2; variant++) {
        const int periodic = variant == 1, filtered = variant == 2;
        rng g = {41};
        for (size_t i = 0; i < d.n; i++) {
            for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_uniform(&g);
            d.h[i] = 0.03 * pow(4.0, rng_uniform(&g));
        }
        assert_int_equal(sphnb_set_periodic_box(ctx, periodic ? box : NULL, periodic ? 7u : 0u),
                         SPHNB_OK);
        int reused = 0;
        for (int step = 0; step < 7; step++) {
            /* small moves (across the faces too, wrapped back), h grows 0.5 %;
             * step 4 jumps beyond the skin */
            const double move = step == 4 ? 0.05 : 0.002;
            for (size_t i = 0; step > 0 && i < d.n; i++) {
                for (int a = 0; a < 3; a++) {
                    double v = d.xyz[3 * i + a] + move * (rng_uniform(&g) - 0.5);
                    if (periodic) v = v < 0.0 ? v + 1.0 : v > 1.0 ? v - 1.0 : v;
                    else v = v < 0.0 ? 0.0 : v > 1.0 ? 1.0 : v;
                    d.xyz[3 * i + a] = v;
                }
                d.h[i] *= 1.005;
            }
            for (size_t i = 0; i < d.n; i++) {
                set_of[i] = i < n0 ? 0 : 1;
                mask[i] = (uint8_t)((i + (step >= 5)) % 7 == 0   ? SPHNB_MASK_QUERY
                                    : (i + (step >= 5)) % 11 == 0 ? SPHNB_MASK_CANDIDATE
                                                                  : 3);
            }
            sphnb_point_set sets[2] = {{{d.xyz, n0, SPHNB_FLOAT64, 0}, mask},
                                       {{d.xyz + 3 * n0, d.n - n0, SPHNB_FLOAT64, 0}, mask + n0}};
            for (int order = 0; order < 4; order++) {
                /* the step's first search keeps when the skin no longer
                 * covers: each definition first in some step */
                const int def = SPHNB_DEFINITION_GATHER + (order + step) % 4;
                h_case c = {d.xyz, d.n, d.h, 1.0, 0.0, def, step % 2, periodic ? 7u : 0u,
                            {1, 1, 1}, filtered ? set_of : NULL, filtered ? 2 : 0,
                            filtered ? table : NULL, filtered ? mask : NULL};
                h_ref ref;
                h_ref_make(&c, &ref);
                assert_int_equal(sphnb_set_smoothing_lengths(ctx, d.h, SPHNB_FLOAT64, 0, 1.0, def),
                                 SPHNB_OK);
                sphnb_set_strict(ctx, step % 2);
                sphnb_positions pos = {d.xyz, d.n, SPHNB_FLOAT64, 0};
                for (size_t m = 0; m < sizeof output_modes / sizeof *output_modes; m++) {
                    const sphnb_result *res;
                    char label[120];
                    snprintf(label, sizeof label, "skin, variant %d, step %d, definition %d, 0x%x",
                             variant, step, def, output_modes[m]);
                    sphnb_status st =
                        filtered ? sphnb_search_sets(ctx, sets, 2, table, 0.0, output_modes[m], &res)
                                 : sphnb_search(ctx, &pos, 0.0, output_modes[m], &res);
                    if (st != SPHNB_OK) print_error("%s: %s\n", label, sphnb_last_error(ctx));
                    assert_int_equal(st, SPHNB_OK);
                    assert_int_equal(check_h(res, &ref, &c, output_modes[m], label), 0);
                    if ((step == 4 || (filtered && step == 5)) && order == 0 && m == 0)
                        assert_int_equal(res->skin_reused, 0); /* beyond the skin, new masks */
                    if (res->skin_reused) { /* 0 within the step that kept them */
                        assert_true(res->skin_displacement >= 0.0 &&
                                    res->skin_displacement < 0.01);
                        assert_non_null(strstr(res->backend_reason, "skin"));
                    }
                    reused += res->skin_reused;
                }
                h_ref_free(&ref);
            }
        }
        /* most searches after the first (and after the jump) re-decide */
        if (reused < 6 * 4 * 5 / 2) fail_msg("variant %d: only %d reused", variant, reused);
    }
    sphnb_set_strict(ctx, 0);
    free(set_of);
    free(mask);
    h_data_free(&d);
    sphnb_destroy(ctx);
}

static void test_sink_and_threads(void **state)
{
    (void)state;
    const size_t n = 120000;
    double *xyz = malloc(3 * n * sizeof *xyz), *h = malloc(n * sizeof *h);
    rng g = {41};
    for (size_t i = 0; i < n; i++) {
        double s = i % 5 ? 1.0 : 0.2;
        for (int a = 0; a < 3; a++) xyz[3 * i + a] = s * rng_gauss(&g);
        h[i] = 0.02 * pow(20.0, rng_uniform(&g)) * s;
    }
    sphnb_positions pos = {xyz, n, SPHNB_FLOAT64, 0};
    sphnb_context *one = make_context(1, NULL), *two = make_context(2, NULL);
    const int definitions[] = {SPHNB_DEFINITION_GATHER, SPHNB_DEFINITION_SYMMETRIC,
                               SPHNB_DEFINITION_MEAN};
    for (int d = 0; d < 3; d++) {
        const int def = definitions[d];
        assert_int_equal(sphnb_set_smoothing_lengths(one, h, SPHNB_FLOAT64, 0, 1.0, def),
                         SPHNB_OK);
        assert_int_equal(sphnb_set_smoothing_lengths(two, h, SPHNB_FLOAT64, 0, 1.0, def),
                         SPHNB_OK);
        const unsigned what = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
        const sphnb_result *a, *b;
        assert_int_equal(sphnb_search(one, &pos, 0.0, what, &a), SPHNB_OK);
        assert_int_equal(sphnb_search(two, &pos, 0.0, what, &b), SPHNB_OK);
        assert_int_equal(compare_results(a, b, what, "threads 1 / 2"), 0);
        /* pairs alone: in the order found (unordered definitions), the same
         * for every thread count; sorted, the canonical order */
        assert_int_equal(sphnb_search(one, &pos, 0.0, SPHNB_PAIRS, &a), SPHNB_OK);
        assert_int_equal(sphnb_search(two, &pos, 0.0, SPHNB_PAIRS, &b), SPHNB_OK);
        assert_int_equal(compare_results(a, b, SPHNB_PAIRS, "pairs in the order found, 1 / 2"), 0);
        assert_int_equal(sphnb_search(one, &pos, 0.0, what, &a), SPHNB_OK);
        sink_copy s = {NULL, 0};
        assert_int_equal(sphnb_set_pair_sink(two, copy_pairs, &s), SPHNB_OK);
        assert_int_equal(sphnb_search(two, &pos, 0.0, SPHNB_PAIRS | SPHNB_SORTED, &b), SPHNB_OK);
        assert_int_equal(s.count, a->pair_count);
        assert_memory_equal(s.pairs, a->pairs, 2 * s.count * sizeof *s.pairs);
        free(s.pairs);
        /* and in the order found: the sink gets the array's order */
        assert_int_equal(sphnb_search(one, &pos, 0.0, SPHNB_PAIRS, &a), SPHNB_OK);
        s = (sink_copy){NULL, 0};
        assert_int_equal(sphnb_search(two, &pos, 0.0, SPHNB_PAIRS, &b), SPHNB_OK);
        assert_int_equal(s.count, a->pair_count);
        assert_memory_equal(s.pairs, a->pairs, 2 * s.count * sizeof *s.pairs);
        free(s.pairs);
        /* with counts (symmetric and mean pairs stream as the levels find
         * them: more than one block here) */
        assert_int_equal(sphnb_search(one, &pos, 0.0, SPHNB_COUNTS | SPHNB_PAIRS, &a), SPHNB_OK);
        s = (sink_copy){NULL, 0};
        assert_int_equal(sphnb_search(two, &pos, 0.0, SPHNB_COUNTS | SPHNB_PAIRS, &b), SPHNB_OK);
        assert_true(a->pair_count > ((uint64_t)1 << 20));
        expect_sunk_pairs(s.pairs, s.count, a, b, n);
        free(s.pairs);
        /* a sink that stops the search: aborted, said so */
        int calls = 0;
        assert_int_equal(sphnb_set_pair_sink(two, sink_stop_at_second, &calls), SPHNB_OK);
        assert_int_equal(sphnb_search(two, &pos, 0.0, SPHNB_COUNTS | SPHNB_PAIRS, &b),
                         SPHNB_ERR_ABORTED);
        assert_non_null(strstr(sphnb_last_error(two), "pair sink"));
        assert_int_equal(calls, 2);
        assert_int_equal(sphnb_set_pair_sink(two, NULL, NULL), SPHNB_OK);
    }
    sphnb_destroy(one);
    sphnb_destroy(two);
    free(xyz);
    free(h);
}

/* Bad h and bad settings: clear errors naming what is wrong. */
static void test_bad_h(void **state)
{
    sphnb_context *ctx = *state;
    double xyz[3 * 40], h[40];
    for (int i = 0; i < 40; i++) {
        xyz[3 * i] = i * 0.1, xyz[3 * i + 1] = xyz[3 * i + 2] = 0.0;
        h[i] = 0.15;
    }
    sphnb_positions pos = {xyz, 40, SPHNB_FLOAT64, 0};
    const sphnb_result *res;
    const double bad[] = {0.0, -1.0, NAN, INFINITY, 1e300};
    for (size_t b = 0; b < sizeof bad / sizeof *bad; b++) {
        h[17] = bad[b];
        assert_int_equal(sphnb_set_smoothing_lengths(ctx, h, SPHNB_FLOAT64, 0, 1e10,
                                                     SPHNB_DEFINITION_GATHER),
                         SPHNB_OK);
        assert_int_equal(sphnb_search(ctx, &pos, 0.0, SPHNB_COUNTS, &res),
                         SPHNB_ERR_INVALID_RADIUS);
        assert_null(res);
        assert_non_null(strstr(sphnb_last_error(ctx), "h[17]"));
    }
    h[17] = 0.15;
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, h, SPHNB_FLOAT64, 0, 1.0,
                                                 SPHNB_DEFINITION_GATHER),
                     SPHNB_OK);
    assert_int_equal(sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS, &res), SPHNB_ERR_INVALID_RADIUS);
    assert_non_null(strstr(sphnb_last_error(ctx), "radius 0"));
    assert_int_equal(sphnb_search(ctx, &pos, 0.0, SPHNB_PAIR_FLAGS, &res),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, h, SPHNB_FLOAT64, 0, -1.0,
                                                 SPHNB_DEFINITION_GATHER),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, h, SPHNB_FLOAT64, 0, 1.0,
                                                 (sphnb_definition)9),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, h, (sphnb_scalar)7, 0, 1.0,
                                                 SPHNB_DEFINITION_GATHER),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, h, SPHNB_FLOAT64, 12, 1.0,
                                                 SPHNB_DEFINITION_GATHER),
                     SPHNB_ERR_INVALID_ARGUMENT);
    /* the earlier, valid setting is kept: a search works */
    assert_int_equal(sphnb_search(ctx, &pos, 0.0, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->counts[0], 1);
    /* empty input */
    sphnb_positions none = {xyz, 0, SPHNB_FLOAT64, 0};
    assert_int_equal(sphnb_search(ctx, &none, 0.0, SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_PAIR_FLAGS,
                                  &res),
                     SPHNB_OK);
    assert_int_equal(res->pair_count, 0);
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, NULL, SPHNB_FLOAT64, 0, 1.0, 0), SPHNB_OK);
}

/* The GLSL backend finds the candidates (on llvmpipe without a GPU); the
 * answer is the same. Skipped where no GLSL context can be made. */
static void test_glsl_backend(void **state)
{
    (void)state;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    sphnb_context *gl = NULL;
    if (!sphnb_backend_compiled(SPHNB_BACKEND_GLSL) || sphnb_create(&cfg, &gl) != SPHNB_OK) {
        print_message("GLSL backend not available here (%s): skipped\n", sphnb_create_error());
        skip();
    }
    h_data d;
    h_data_init(&d, 1500);
    rng g = {43};
    for (size_t i = 0; i < d.n; i++) {
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_uniform(&g);
        d.h[i] = 0.02 * pow(8.0, rng_uniform(&g));
    }
    h_data_floats(&d);
    check_all(gl, &d, 1.0, "glsl");
    const sphnb_result *res;
    sphnb_positions pos = {d.xyz, d.n, SPHNB_FLOAT64, 0};
    assert_int_equal(sphnb_set_smoothing_lengths(gl, d.h, SPHNB_FLOAT64, 0, 1.0,
                                                 SPHNB_DEFINITION_GATHER),
                     SPHNB_OK);
    assert_int_equal(sphnb_search(gl, &pos, 0.0, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->backend, SPHNB_BACKEND_GLSL);
    sphnb_destroy(gl);
    h_data_free(&d);
    /* The neighbour map tests each pair against its larger R with the band
     * (re-decided in double), and rows longer than the row width are
     * searched again on the CPU with the same exact test, or the rows would
     * not be symmetric: ties at R (h from the 6th neighbour's distance) with
     * rows of 4, so that most rows are completed on the CPU. */
    cfg.glsl_row_width = 4;
    assert_int_equal(sphnb_create(&cfg, &gl), SPHNB_OK);
    h_data_init(&d, 700);
    for (size_t i = 0; i < d.n; i++)
        for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_gauss(&g) * (i % 5 ? 1.0 : 0.05);
    for (size_t i = 0; i < d.n; i++) {
        double best[6] = {INFINITY, INFINITY, INFINITY, INFINITY, INFINITY, INFINITY};
        for (size_t j = 0; j < d.n; j++) {
            if (j == i) continue;
            double dx = d.xyz[3 * i] - d.xyz[3 * j], dy = d.xyz[3 * i + 1] - d.xyz[3 * j + 1],
                   dz = d.xyz[3 * i + 2] - d.xyz[3 * j + 2], r = sqrt(dx * dx + dy * dy + dz * dz);
            for (int k = 0; k < 6; k++)
                if (r < best[k]) {
                    for (int m = 5; m > k; m--) best[m] = best[m - 1];
                    best[k] = r;
                    break;
                }
        }
        d.h[i] = best[5];
    }
    h_data_floats(&d);
    check_all(gl, &d, 1.0, "glsl, rows of 4, h from the 6th neighbour");
    sphnb_destroy(gl);
    h_data_free(&d);
}

/* Counts alone over R spread a factor 2 or more take the nested levels
 * (cpu_nested.c): every definition, inclusive and strict, both types,
 * against the brute force, with 3 threads (their rows and shares of cells);
 * a clustered cloud with h over 100x, the same in a plane (z = 0), h over
 * 10^6 (more levels than the key holds: the finest takes the rest), and a
 * uniform cube with h bunched about a value within 2.6x (the levels' edges
 * scaled to them, choose_scale). */
static void test_nested_levels(void **state)
{
    (void)state;
    sphnb_context *ctx = make_context(3, NULL);
    const double spans[4] = {100.0, 100.0, 1e6, 2.6};
    for (int k = 0; k < 4; k++) {
        h_data d;
        h_data_init(&d, 4200); /* above 4096: the search takes its threads */
        rng g = {91 + (uint64_t)k};
        for (size_t i = 0; i < d.n; i++) {
            const double s = i % 4 ? 1.0 : 0.1; /* a dense core in a wide cloud */
            for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = s * rng_gauss(&g);
            if (k == 1) d.xyz[3 * i + 2] = 0.0;
            d.h[i] = (k == 2 ? 1e-4 : 0.02) * s * pow(spans[k], rng_uniform(&g));
            if (k == 3) { /* a uniform cube, h bunched about 0.03 within 2.6x */
                for (int a = 0; a < 3; a++) d.xyz[3 * i + a] = rng_uniform(&g);
                const double h = 0.03 * (1.0 + 0.15 * rng_gauss(&g));
                d.h[i] = i == 0 ? 0.02 * spans[k] : h < 0.02 ? 0.02 : h > 0.052 ? 0.052 : h;
            }
        }
        double largest = 0.0;
        for (size_t i = 0; i < d.n; i++) largest = d.h[i] > largest ? d.h[i] : largest;
        h_data_floats(&d);
        for (int def = SPHNB_DEFINITION_GATHER; def <= SPHNB_DEFINITION_MEAN; def++)
            for (int strict = 0; strict <= 1; strict++) {
                h_case c = {d.xyz, d.n, d.h, 1.0, 0.0, def, strict, 0, {0, 0, 0},
                            NULL, 0, NULL, NULL};
                h_ref ref;
                h_ref_make(&c, &ref);
                for (int f32 = 0; f32 <= 1; f32++) {
                    char label[120];
                    snprintf(label, sizeof label, "nested levels, case %d, definition %d, strict %d, %s",
                             k, def, strict, f32 ? "float32" : "float64");
                    sphnb_positions pos = {f32 ? (const void *)d.xyz32 : (const void *)d.xyz, d.n,
                                           f32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64, 0};
                    assert_int_equal(sphnb_set_smoothing_lengths(
                                         ctx, f32 ? (const void *)d.h32 : (const void *)d.h,
                                         f32 ? SPHNB_FLOAT32 : SPHNB_FLOAT64, 0, 1.0, def),
                                     SPHNB_OK);
                    sphnb_set_strict(ctx, strict);
                    const sphnb_result *res;
                    assert_int_equal(sphnb_search(ctx, &pos, 0.0, SPHNB_COUNTS, &res), SPHNB_OK);
                    if (!strstr(res->backend_reason, "nested"))
                        print_error("%s: not the nested levels (%s)\n", label, res->backend_reason);
                    assert_non_null(strstr(res->backend_reason, "nested"));
                    assert_int_equal(check_h(res, &ref, &c, SPHNB_COUNTS, label), 0);
                    /* R bunched: the levels' edges scaled to just above them */
                    if (k == 3) assert_true(res->cell_size > 1.01 * (double)(float)largest);
                }
                h_ref_free(&ref);
            }
        h_data_free(&d);
    }
    sphnb_destroy(ctx);
}

/* R * R (or r * r) overflowing: every pair whose d2 overflows too is a
 * neighbour, however far apart (found by the fuzz target: the level search,
 * two sets, missed them; so did any point-set search at such a radius). */
static void test_overflowing_radii(void **state)
{
    sphnb_context *ctx = *state;
    double p[3 * 6] = {0, 0, 0, 1e302, 0, 0, -1e302, 5e301, 0, 3e299, -1e300, 2e299,
                       1, 1, 1, -7e301, 0, 0};
    sphnb_point_set sets[2] = {{{p, 3, SPHNB_FLOAT64, 0}, NULL},
                               {{p + 9, 3, SPHNB_FLOAT64, 0}, NULL}};
    const uint8_t table[4] = {1, 1, 1, 0};
    const sphnb_result *res;
    assert_int_equal(sphnb_search_sets(ctx, sets, 2, table, 1e300, SPHNB_COUNTS, &res), SPHNB_OK);
    assert_int_equal(res->pair_count, 15 - 3); /* all but set 1 with itself */
    double h[6] = {1e299, 2e300, 5e298, 1e300, 3e299, 8e300};
    for (int def = SPHNB_DEFINITION_GATHER; def <= SPHNB_DEFINITION_MEAN; def++) {
        assert_int_equal(sphnb_set_smoothing_lengths(ctx, h, SPHNB_FLOAT64, 0, 1.0, def),
                         SPHNB_OK);
        sphnb_positions pos = {p, 6, SPHNB_FLOAT64, 0};
        assert_int_equal(sphnb_search(ctx, &pos, 0.0, SPHNB_COUNTS, &res), SPHNB_OK);
        for (int i = 0; i < 6; i++) assert_int_equal(res->counts[i], 5);
    }
    assert_int_equal(sphnb_set_smoothing_lengths(ctx, NULL, SPHNB_FLOAT64, 0, 1.0, 0), SPHNB_OK);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_h_varying_100x),
        cmocka_unit_test(test_lattice_ties),
        cmocka_unit_test(test_one_level),
        cmocka_unit_test(test_one_huge_h),
        cmocka_unit_test(test_h_from_kth_neighbour),
        cmocka_unit_test(test_constant_h_is_fixed_radius),
        cmocka_unit_test(test_strict_fixed_radius_and_flags),
        cmocka_unit_test(test_sets_and_masks),
        cmocka_unit_test(test_labelled),
        cmocka_unit_test(test_periodic),
        cmocka_unit_test(test_skin_steps),
        cmocka_unit_test(test_sink_and_threads),
        cmocka_unit_test(test_bad_h),
        cmocka_unit_test(test_overflowing_radii),
        cmocka_unit_test(test_nested_levels),
        cmocka_unit_test(test_glsl_backend),
    };
    return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
