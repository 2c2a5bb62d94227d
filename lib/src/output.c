/*
 * Helpers that put results into their documented, backend-independent form:
 * count statistics, and ascending neighbour segments.
 */
#include "internal.h"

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

/* Merges the sorted runs v[a..b) and v[b..c) into out[a..c). */
static void merge(const uint32_t *v, uint32_t *out, size_t a, size_t b, size_t c)
{
    size_t i = a, j = b, k = a;
    while (i < b && j < c) out[k++] = v[j] < v[i] ? v[j++] : v[i++];
    while (i < b) out[k++] = v[i++];
    while (j < c) out[k++] = v[j++];
}

void sphnb__sort_u32(uint32_t *v, size_t m, uint32_t *scratch)
{
    /* Neighbour segments are short (tens) or made of a few ascending runs
     * (one per stencil cell, since cells keep input order): insertion sort for
     * the former, a bottom-up natural merge sort for the latter. */
    if (m <= 48) {
        insertion_sort(v, m);
        return;
    }
    uint32_t *src = v, *dst = scratch;
    for (;;) {
        size_t a = 0, runs = 0;
        while (a < m) {
            size_t b = a + 1;
            while (b < m && src[b - 1] <= src[b]) b++;
            size_t c = b;
            if (b < m) {
                c = b + 1;
                while (c < m && src[c - 1] <= src[c]) c++;
            }
            merge(src, dst, a, b, c);
            runs++;
            a = c;
        }
        uint32_t *t = src;
        src = dst;
        dst = t;
        if (runs <= 1) break;
    }
    if (src != v) memcpy(v, src, m * sizeof *v);
}
