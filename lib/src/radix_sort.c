/*
 * Stable LSD radix sort of (64-bit key, 32-bit value) pairs, threaded.
 *
 * Phases of each pass: histogram of the digit per thread's slice -> exclusive
 * prefix over (digit, thread) -> scatter, each thread writing its slice's
 * items to its own reserved slots, so the result is the same for any thread
 * count. Only the key bits in use are sorted (grids of 1M particles have
 * ~20-bit keys: two passes), and a pass whose digit is constant is skipped.
 */
#include "internal.h"

#include <string.h>

#define MAX_DIGIT_BITS 11
#define MAX_BUCKETS (1u << MAX_DIGIT_BITS)
#define MAX_SORT_THREADS 16 /* the histogram lives on the stack: 256 KiB */

typedef struct radix_job {
    const uint64_t *keys_in;
    const uint32_t *values_in;
    uint64_t *keys_out;
    uint32_t *values_out;
    size_t n;
    int shift, buckets;
    size_t (*hist)[MAX_BUCKETS]; /* [thread][bucket]: count, then start slot */
} radix_job;

static void histogram(void *arg, int t, int threads)
{
    radix_job *job = arg;
    size_t b, e;
    sphnb__split(job->n, threads, t, &b, &e);
    size_t *h = job->hist[t];
    memset(h, 0, sizeof(size_t) * (size_t)job->buckets);
    const uint64_t mask = (uint64_t)job->buckets - 1;
    for (size_t i = b; i < e; i++) h[(job->keys_in[i] >> job->shift) & mask]++;
}

static void scatter(void *arg, int t, int threads)
{
    radix_job *job = arg;
    size_t b, e;
    sphnb__split(job->n, threads, t, &b, &e);
    size_t *slot = job->hist[t];
    const uint64_t mask = (uint64_t)job->buckets - 1;
    for (size_t i = b; i < e; i++) {
        uint64_t k = job->keys_in[i];
        size_t s = slot[(k >> job->shift) & mask]++;
        job->keys_out[s] = k;
        job->values_out[s] = job->values_in[i];
    }
}

void sphnb__radix_sort(uint64_t **keys, uint32_t **values, uint64_t **scratch_keys,
                       uint32_t **scratch_values, size_t n, int key_bits, int threads)
{
    if (n < 2 || key_bits <= 0) return;
    if (threads > MAX_SORT_THREADS) threads = MAX_SORT_THREADS;
    if (n < 100000) threads = 1;
    size_t hist[MAX_SORT_THREADS][MAX_BUCKETS];
    int passes = (key_bits + MAX_DIGIT_BITS - 1) / MAX_DIGIT_BITS;
    int digit_bits = (key_bits + passes - 1) / passes;
    radix_job job;
    job.n = n;
    job.buckets = 1 << digit_bits;
    job.hist = hist;
    for (int pass = 0; pass < passes; pass++) {
        job.keys_in = *keys;
        job.values_in = *values;
        job.keys_out = *scratch_keys;
        job.values_out = *scratch_values;
        job.shift = pass * digit_bits;
        int used = threads;
        sphnb__parallel(&used, histogram, &job);
        /* Exclusive prefix in (bucket, thread) order keeps the sort stable. */
        size_t total = 0;
        int nonempty = 0;
        for (int d = 0; d < job.buckets; d++) {
            size_t in_bucket = 0;
            for (int t = 0; t < used; t++) {
                size_t c = hist[t][d];
                hist[t][d] = total;
                total += c;
                in_bucket += c;
            }
            nonempty += in_bucket != 0;
        }
        if (nonempty <= 1) continue; /* every key has this digit: nothing moves */
        sphnb__parallel(&used, scatter, &job);
        uint64_t *k = *keys;
        *keys = *scratch_keys;
        *scratch_keys = k;
        uint32_t *v = *values;
        *values = *scratch_values;
        *scratch_values = v;
    }
}
