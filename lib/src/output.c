/*
 * Helpers that put results into their documented, backend-independent form:
 * count statistics, and ascending neighbour segments.
 */
#include "writer.h"

#include <math.h>
#include <string.h>

sphnb_status sphnb__finish_counts(sphnb_context *ctx, sphnb_result *res, uint32_t *counts,
                                  unsigned what)
{
    size_t n = counts ? res->n : 0;
    uint64_t sum = 0;
    uint32_t max = 0;
    for (size_t i = 0; i < n; i++) {
        sum += counts[i];
        max = counts[i] > max ? counts[i] : max;
    }
    res->pair_count = sum / 2;
    res->max_count = max;
    res->mean_count = n ? (double)sum / (double)n : 0.0;
    if (!(what & SPHNB_COUNTS)) {
        sphnb__free(ctx, counts);
        return SPHNB_OK;
    }
    if (!counts) return SPHNB_ALLOC(ctx, ctx->counts, 0, "counts");
    ctx->counts = counts;
    return SPHNB_OK;
}

uint64_t sphnb__prefix_sum(const uint32_t *counts, size_t n, uint64_t *offsets)
{
    uint64_t total = 0;
    for (size_t i = 0; i < n; i++) {
        offsets[i] = total;
        total += counts[i];
    }
    offsets[n] = total;
    return total;
}

uint64_t sphnb__prefix_sum_in_place(uint64_t *v, size_t n)
{
    uint64_t total = 0;
    for (size_t i = 0; i < n; i++) {
        uint64_t count = v[i];
        v[i] = total;
        total += count;
    }
    v[n] = total;
    return total;
}

static void insertion_sort(uint32_t *v, size_t m)
{
    for (size_t i = 1; i < m; i++) {
        uint32_t x = v[i];
        size_t j = i;
        while (j > 0 && v[j - 1] > x) {
            v[j] = v[j - 1];
            j--;
        }
        v[j] = x;
    }
}

/* LSD radix sort, 8 bits a pass, over only the bits in which the values
 * differ (a particle's neighbours have close indices far more often than
 * not, so one or two passes are typical). Branch-free, unlike a merge. */
static void radix_sort_u32(uint32_t *v, size_t m, uint32_t *scratch)
{
    uint32_t lo = v[0], hi = v[0];
    for (size_t i = 1; i < m; i++) {
        lo = v[i] < lo ? v[i] : lo;
        hi = v[i] > hi ? v[i] : hi;
    }
    uint32_t differ = lo ^ hi;
    uint32_t *src = v, *dst = scratch;
    for (unsigned shift = 0; shift < 32 && (differ >> shift) != 0; shift += 8) {
        size_t count[256] = {0};
        for (size_t i = 0; i < m; i++) count[(src[i] >> shift) & 255u]++;
        size_t at = 0;
        for (int d = 0; d < 256; d++) {
            size_t c = count[d];
            count[d] = at;
            at += c;
        }
        for (size_t i = 0; i < m; i++) dst[count[(src[i] >> shift) & 255u]++] = src[i];
        uint32_t *t = src;
        src = dst;
        dst = t;
    }
    if (src != v) memcpy(v, src, m * sizeof *v);
}

void sphnb__sort_u32(uint32_t *v, size_t m, uint32_t *scratch)
{
    /* Neighbour segments are short (tens) in fluid, long in dense clusters. */
    if (m > 4 && m <= SPHNB_SORT_SMALL_MAX && sphnb__sort_small_u32(v, m)) return;
    if (m <= 48)
        insertion_sort(v, m);
    else
        radix_sort_u32(v, m, scratch);
}

int sphnb__all_pairs_within(const sphnb_search_input *in)
{
    double r2 = in->r2;
    if (isinf(r2)) return 1; /* r*r overflows: every d2, +Inf included, is <= r*r */
    double d2 = 0.0;
    for (int a = 0; a < 3; a++) {
        double e = in->hi[a] - in->lo[a];
        d2 += e * e;
    }
    /* Every pair's computed d2 is at most the box diagonal's times
     * (1 + a few ulps); the margin covers that. */
    return d2 * (1.0 + 1e-9) <= r2;
}

sphnb_status sphnb__all_pairs_result(sphnb_context *ctx, const sphnb_search_input *in,
                                     sphnb_result *res, sphnb_writer *out)
{
    size_t n = in->n;
    uint64_t pairs = (uint64_t)n * (uint64_t)(n - 1) / 2;
    uint32_t *counts;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, counts, n, "counts"));
    for (size_t i = 0; i < n; i++) counts[i] = (uint32_t)(n - 1);
    /* the pairs as an array, which the writer hands to a sink if one is set */
    sphnb_status st = sphnb__writer_open(ctx, out, in->what, n, pairs, counts, 1, NULL);
    if (st != SPHNB_OK) {
        sphnb__free(ctx, counts);
        return st;
    }
    if (in->what & SPHNB_PAIRS) {
        uint32_t *p = ctx->pairs;
        for (size_t i = 0; i < n; i++)
            for (size_t j = i + 1; j < n; j++) {
                *p++ = (uint32_t)i;
                *p++ = (uint32_t)j;
            }
    }
    if (in->what & SPHNB_LISTS) {
        uint32_t *l = ctx->list_indices;
        for (size_t i = 0; i < n; i++)
            for (size_t j = 0; j < n; j++)
                if (j != i) *l++ = (uint32_t)j;
    }
    res->n = n;
    res->threads = 1;
    res->cell_size = in->radius;
    res->dimensions = 0;
    for (int a = 0; a < 3; a++) res->dimensions += in->hi[a] > in->lo[a];
    return sphnb__finish_counts(ctx, res, counts, in->what);
}
