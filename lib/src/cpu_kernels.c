/*
 * Distance-test kernels: a portable scalar version and an AVX2 version for
 * x86-64 picked at run time, so the library needs no -march flag. Both do the
 * same IEEE operations in the same order (sub, mul, add, add, compare; never
 * fused) and re-decide the same band candidates in double, so they agree bit
 * for bit.
 */
#include "cpu_kernels.h"

#include <stdlib.h>
#include <string.h>

void sphnb__make_query(const sphnb_soa *soa, size_t slot, sphnb_query *q)
{
    q->slot = slot;
    q->index = soa->perm[slot];
    q->qmask = soa->qmask ? soa->qmask[slot] : 0u;
    q->cbit = soa->cbit ? soa->cbit[slot] : 0u;
    if (soa->precision == SPHNB_SOA_FLOAT) {
        q->fx = ((const float *)soa->x)[slot];
        q->fy = ((const float *)soa->y)[slot];
        q->fz = ((const float *)soa->z)[slot];
        q->x = q->y = q->z = 0.0; /* read from the input when a re-decision needs them */
    } else {
        q->x = ((const double *)soa->x)[slot];
        q->y = ((const double *)soa->y)[slot];
        q->z = ((const double *)soa->z)[slot];
        q->fx = q->fy = q->fz = 0.0f;
    }
}

/* The neighbour definition itself, on the caller's coordinates. */
static inline int exact_neighbour(const sphnb_soa *soa, const sphnb_query *q, uint32_t j)
{
    const sphnb_search_input *in = soa->in;
    double dx = sphnb__coord(in, q->index, 0) - sphnb__coord(in, j, 0);
    double dy = sphnb__coord(in, q->index, 1) - sphnb__coord(in, j, 1);
    double dz = sphnb__coord(in, q->index, 2) - sphnb__coord(in, j, 2);
    return (dx * dx + dy * dy + dz * dz) <= soa->r2;
}

static inline int neighbour_scalar(const sphnb_soa *soa, const sphnb_query *q, size_t k)
{
    if (soa->precision == SPHNB_SOA_DOUBLE) {
        const double *x = soa->x, *y = soa->y, *z = soa->z;
        double dx = q->x - x[k], dy = q->y - y[k], dz = q->z - z[k];
        return (dx * dx + dy * dy + dz * dz) <= soa->r2;
    }
    const float *x = soa->x, *y = soa->y, *z = soa->z;
    float dx = q->fx - x[k], dy = q->fy - y[k], dz = q->fz - z[k];
    float d2 = dx * dx + dy * dy + dz * dz;
    if (d2 <= soa->r2_in) return 1;
    if (d2 > soa->r2_out) return 0;
    return exact_neighbour(soa, q, soa->perm[k]);
}

static uint32_t count_scalar(const sphnb_soa *soa, const sphnb_query *q,
                             const sphnb_ranges *ranges, size_t base, uint32_t *cnt,
                             uint32_t *low, uint32_t *low_query, sphnb_bitwriter *bits)
{
    uint32_t found = 0, mine = 0;
    for (int r = 0; r < ranges->count; r++) {
        size_t b = ranges->begin[r], e = ranges->end[r];
        for (size_t k = b; k < e; k += 4) {
            unsigned mask = 0;
            for (size_t m = k; m < k + 4 && m < e; m++) {
                uint32_t hit = (uint32_t)neighbour_scalar(soa, q, m);
                uint32_t finds = hit, found_by = hit, pair = hit; /* query -> m, m -> query */
                if (soa->qmask) {
                    finds = hit & ((q->qmask & soa->cbit[m]) != 0);
                    found_by = hit & ((soa->qmask[m] & q->cbit) != 0);
                    pair = finds | found_by;
                }
                cnt[m - base] += found_by;
                found += finds;
                mask |= pair << (m - k);
                if (low) {
                    uint32_t query_lower = soa->perm[m] > q->index;
                    low[m - base] += pair & (query_lower ^ 1u);
                    mine += pair & query_lower;
                }
            }
            if (bits) sphnb__put_bits(bits, mask, 4);
        }
    }
    if (low) *low_query += mine;
    return found;
}

static size_t find_scalar(const sphnb_soa *soa, const sphnb_query *q, size_t b, size_t len,
                          uint32_t *hits)
{
    size_t found = 0;
    for (size_t k = 0; k < len; k++) {
        hits[found] = (uint32_t)k; /* branch-free: overwritten unless kept */
        found += (size_t)neighbour_scalar(soa, q, b + k);
    }
    return found;
}

static const sphnb_kernels scalar_kernels = {"scalar", count_scalar, find_scalar};

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>

#define AVX2 __attribute__((target("avx2")))

/* Hit mask of 8 candidates from k (lanes beyond len cleared). */
AVX2 static inline unsigned hits8(const sphnb_soa *soa, const sphnb_query *q, size_t b, size_t k,
                                  size_t len)
{
    unsigned valid = len - k >= 8 ? 0xFFu : (1u << (len - k)) - 1u;
    size_t at = b + k;
    if (soa->precision == SPHNB_SOA_DOUBLE) {
        const double *x = soa->x, *y = soa->y, *z = soa->z;
        const __m256d qx = _mm256_set1_pd(q->x), qy = _mm256_set1_pd(q->y),
                      qz = _mm256_set1_pd(q->z), r2 = _mm256_set1_pd(soa->r2);
        unsigned mask = 0;
        for (int half = 0; half < 2; half++) {
            size_t h = at + 4 * (size_t)half;
            __m256d dx = _mm256_sub_pd(qx, _mm256_loadu_pd(x + h));
            __m256d dy = _mm256_sub_pd(qy, _mm256_loadu_pd(y + h));
            __m256d dz = _mm256_sub_pd(qz, _mm256_loadu_pd(z + h));
            __m256d d2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
            mask |= (unsigned)_mm256_movemask_pd(_mm256_cmp_pd(d2, r2, _CMP_LE_OQ)) << (4 * half);
        }
        return mask & valid;
    }
    const float *x = soa->x, *y = soa->y, *z = soa->z;
    __m256 dx = _mm256_sub_ps(_mm256_set1_ps(q->fx), _mm256_loadu_ps(x + at));
    __m256 dy = _mm256_sub_ps(_mm256_set1_ps(q->fy), _mm256_loadu_ps(y + at));
    __m256 dz = _mm256_sub_ps(_mm256_set1_ps(q->fz), _mm256_loadu_ps(z + at));
    __m256 d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                              _mm256_mul_ps(dz, dz));
    unsigned in =
        (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(d2, _mm256_set1_ps(soa->r2_in), _CMP_LE_OQ)) &
        valid;
    unsigned maybe =
        (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(d2, _mm256_set1_ps(soa->r2_out), _CMP_LE_OQ)) &
        valid & ~in;
    while (maybe) { /* rare: inside the rounding band, decide in double */
        unsigned m = (unsigned)__builtin_ctz(maybe);
        maybe &= maybe - 1;
        if (exact_neighbour(soa, q, soa->perm[at + m])) in |= 1u << m;
    }
    return in;
}

/* Sum of the eight int32 lanes. */
AVX2 static inline uint32_t lane_sum(__m256i v)
{
    __m128i s = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
    s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0x4E));
    s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0xB1));
    return (uint32_t)_mm_cvtsi128_si32(s);
}

AVX2 static uint32_t count_avx2(const sphnb_soa *soa, const sphnb_query *q,
                                const sphnb_ranges *ranges, size_t base, uint32_t *cnt,
                                uint32_t *low, uint32_t *low_query, sphnb_bitwriter *bits)
{
    const __m256i lane_bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    const __m256i sign = _mm256_set1_epi32(INT32_MIN);
    const __m256i query = _mm256_xor_si256(_mm256_set1_epi32((int32_t)q->index), sign);
    /* The query's own totals stay in vector registers (lanes of -1 per hit):
     * scalar popcount sums here spilled to the stack and serialised. */
    __m256i found = _mm256_setzero_si256(), mine = _mm256_setzero_si256();
    const __m256i query_targets = _mm256_set1_epi32((int32_t)q->qmask);
    const __m256i query_bit = _mm256_set1_epi32((int32_t)q->cbit);
    for (int r = 0; r < ranges->count; r++) {
        size_t b = ranges->begin[r], len = ranges->end[r] - b;
        uint32_t *c_at = cnt + (b - base), *l_at = low ? low + (b - base) : NULL;
        for (size_t k = 0; k < len; k += 8) {
            unsigned mask = hits8(soa, q, b, k, len);
            /* no early exit on an empty mask: that branch is unpredictable */
            __m256i hit = _mm256_cmpeq_epi32(
                _mm256_and_si256(_mm256_set1_epi32((int32_t)mask), lane_bit), lane_bit);
            __m256i finds = hit, found_by = hit; /* query -> candidate, candidate -> query */
            if (soa->qmask) {
                const __m256i zero = _mm256_setzero_si256();
                __m256i cb = _mm256_loadu_si256((const __m256i *)(soa->cbit + b + k));
                __m256i qm = _mm256_loadu_si256((const __m256i *)(soa->qmask + b + k));
                __m256i no_ab = _mm256_cmpeq_epi32(_mm256_and_si256(cb, query_targets), zero);
                __m256i no_ba = _mm256_cmpeq_epi32(_mm256_and_si256(qm, query_bit), zero);
                finds = _mm256_andnot_si256(no_ab, hit);
                found_by = _mm256_andnot_si256(no_ba, hit);
                hit = _mm256_or_si256(finds, found_by); /* the pair is active */
                mask = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(hit));
            }
            if (bits) sphnb__put_bits(bits, mask, len - k > 4 ? 8 : 4);
            __m256i c = _mm256_loadu_si256((const __m256i *)(c_at + k));
            _mm256_storeu_si256((__m256i *)(c_at + k), _mm256_sub_epi32(c, found_by));
            found = _mm256_add_epi32(found, finds);
            if (l_at) {
                __m256i p = _mm256_xor_si256(
                    _mm256_loadu_si256((const __m256i *)(soa->perm + b + k)), sign);
                __m256i query_lower = _mm256_cmpgt_epi32(p, query);
                __m256i l = _mm256_loadu_si256((const __m256i *)(l_at + k));
                _mm256_storeu_si256((__m256i *)(l_at + k),
                                    _mm256_sub_epi32(l, _mm256_andnot_si256(query_lower, hit)));
                mine = _mm256_add_epi32(mine, _mm256_and_si256(hit, query_lower));
            }
        }
    }
    if (low) *low_query += (uint32_t)-lane_sum(mine);
    return (uint32_t)-lane_sum(found);
}

AVX2 static size_t find_avx2(const sphnb_soa *soa, const sphnb_query *q, size_t b, size_t len,
                             uint32_t *hits)
{
    size_t found = 0;
    for (size_t k = 0; k < len; k += 8) {
        unsigned mask = hits8(soa, q, b, k, len);
        while (mask) {
            hits[found++] = (uint32_t)(k + (size_t)__builtin_ctz(mask));
            mask &= mask - 1;
        }
    }
    return found;
}

static const sphnb_kernels avx2_kernels = {"avx2", count_avx2, find_avx2};

const sphnb_kernels *sphnb__cpu_kernels(void)
{
    const char *force = getenv("SPHNB_CPU_KERNEL");
    if (force && strcmp(force, "scalar") == 0) return &scalar_kernels;
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") ? &avx2_kernels : &scalar_kernels;
}
#else
const sphnb_kernels *sphnb__cpu_kernels(void) { return &scalar_kernels; }
#endif
