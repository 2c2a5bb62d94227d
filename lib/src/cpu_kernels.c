/*
 * Distance-test kernels: a portable scalar version and an AVX2 version for
 * x86-64 picked at run time, so the library needs no -march flag. The AVX2
 * code does the same IEEE operations in the same order as the scalar code
 * (sub, mul, add, add, compare; never fused), four candidates at a time.
 */
#include "cpu_kernels.h"

#include <stdlib.h>
#include <string.h>

static inline int is_neighbour(const sphnb_query *q, double x, double y, double z)
{
    double dx = q->x - x, dy = q->y - y, dz = q->z - z;
    return (dx * dx + dy * dy + dz * dz) <= q->r2;
}

static uint32_t count_scalar(const sphnb_query *q, const double *x, const double *y,
                             const double *z, size_t len, uint32_t *cnt)
{
    uint32_t found = 0;
    for (size_t k = 0; k < len; k++) {
        uint32_t hit = (uint32_t)is_neighbour(q, x[k], y[k], z[k]);
        cnt[k] += hit;
        found += hit;
    }
    return found;
}

static uint32_t count_low_scalar(const sphnb_query *q, const double *x, const double *y,
                                 const double *z, const uint32_t *perm, size_t len,
                                 uint32_t *cnt, uint32_t *low, uint32_t *low_query)
{
    uint32_t found = 0, mine = 0;
    for (size_t k = 0; k < len; k++) {
        uint32_t hit = (uint32_t)is_neighbour(q, x[k], y[k], z[k]);
        uint32_t query_lower = perm[k] > q->index;
        cnt[k] += hit;
        low[k] += hit & (query_lower ^ 1u);
        found += hit;
        mine += hit & query_lower;
    }
    *low_query += mine;
    return found;
}

static uint32_t count_bits_scalar(const sphnb_query *q, const double *x, const double *y,
                                  const double *z, size_t len, uint32_t *cnt,
                                  sphnb_bitwriter *bits)
{
    uint32_t found = 0;
    for (size_t k = 0; k < len; k += 4) {
        unsigned nibble = 0;
        for (size_t m = 0; m < 4 && k + m < len; m++) {
            uint32_t hit = (uint32_t)is_neighbour(q, x[k + m], y[k + m], z[k + m]);
            cnt[k + m] += hit;
            found += hit;
            nibble |= hit << m;
        }
        sphnb__put_nibble(bits, nibble);
    }
    return found;
}

static uint32_t count_low_bits_scalar(const sphnb_query *q, const double *x, const double *y,
                                      const double *z, const uint32_t *perm, size_t len,
                                      uint32_t *cnt, uint32_t *low, uint32_t *low_query,
                                      sphnb_bitwriter *bits)
{
    uint32_t found = 0, mine = 0;
    for (size_t k = 0; k < len; k += 4) {
        unsigned nibble = 0;
        for (size_t m = k; m < k + 4 && m < len; m++) {
            uint32_t hit = (uint32_t)is_neighbour(q, x[m], y[m], z[m]);
            uint32_t query_lower = perm[m] > q->index;
            cnt[m] += hit;
            low[m] += hit & (query_lower ^ 1u);
            found += hit;
            mine += hit & query_lower;
            nibble |= hit << (m - k);
        }
        sphnb__put_nibble(bits, nibble);
    }
    *low_query += mine;
    return found;
}

static size_t find_scalar(const sphnb_query *q, const double *x, const double *y,
                          const double *z, size_t len, uint32_t *hits)
{
    size_t found = 0;
    for (size_t k = 0; k < len; k++) {
        hits[found] = (uint32_t)k; /* branch-free: overwritten unless kept */
        found += (size_t)is_neighbour(q, x[k], y[k], z[k]);
    }
    return found;
}

static const sphnb_kernels scalar_kernels = {"scalar", count_scalar, count_low_scalar,
                                             count_bits_scalar, count_low_bits_scalar,
                                             find_scalar};

const sphnb_kernels *sphnb__cpu_kernels_scalar(void) { return &scalar_kernels; }

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>

#define AVX2 __attribute__((target("avx2")))

/* lane masks (-1 / 0) of four int32 lanes for each 4-bit mask */
static const int32_t lane_mask[16][4] = {
    {0, 0, 0, 0},   {-1, 0, 0, 0},   {0, -1, 0, 0},   {-1, -1, 0, 0},
    {0, 0, -1, 0},  {-1, 0, -1, 0},  {0, -1, -1, 0},  {-1, -1, -1, 0},
    {0, 0, 0, -1},  {-1, 0, 0, -1},  {0, -1, 0, -1},  {-1, -1, 0, -1},
    {0, 0, -1, -1}, {-1, 0, -1, -1}, {0, -1, -1, -1}, {-1, -1, -1, -1},
};

AVX2 static inline int hits4(__m256d qx, __m256d qy, __m256d qz, __m256d r2, const double *x,
                             const double *y, const double *z)
{
    __m256d dx = _mm256_sub_pd(qx, _mm256_loadu_pd(x));
    __m256d dy = _mm256_sub_pd(qy, _mm256_loadu_pd(y));
    __m256d dz = _mm256_sub_pd(qz, _mm256_loadu_pd(z));
    __m256d d2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                               _mm256_mul_pd(dz, dz));
    return _mm256_movemask_pd(_mm256_cmp_pd(d2, r2, _CMP_LE_OQ));
}

AVX2 static uint32_t count_avx2(const sphnb_query *q, const double *x, const double *y,
                                const double *z, size_t len, uint32_t *cnt)
{
    const __m256d qx = _mm256_set1_pd(q->x), qy = _mm256_set1_pd(q->y),
                  qz = _mm256_set1_pd(q->z), r2 = _mm256_set1_pd(q->r2);
    uint32_t found = 0;
    size_t k = 0;
    for (; k + 4 <= len; k += 4) {
        int bits = hits4(qx, qy, qz, r2, x + k, y + k, z + k);
        if (!bits) continue;
        __m128i c = _mm_loadu_si128((const __m128i *)(cnt + k));
        c = _mm_sub_epi32(c, _mm_loadu_si128((const __m128i *)lane_mask[bits]));
        _mm_storeu_si128((__m128i *)(cnt + k), c);
        found += (uint32_t)__builtin_popcount((unsigned)bits);
    }
    return found + count_scalar(q, x + k, y + k, z + k, len - k, cnt + k);
}

AVX2 static uint32_t count_low_avx2(const sphnb_query *q, const double *x, const double *y,
                                    const double *z, const uint32_t *perm, size_t len,
                                    uint32_t *cnt, uint32_t *low, uint32_t *low_query)
{
    const __m256d qx = _mm256_set1_pd(q->x), qy = _mm256_set1_pd(q->y),
                  qz = _mm256_set1_pd(q->z), r2 = _mm256_set1_pd(q->r2);
    /* unsigned perm[k] > index, through the signed compare with flipped sign bits */
    const __m128i sign = _mm_set1_epi32(INT32_MIN);
    const __m128i query = _mm_xor_si128(_mm_set1_epi32((int32_t)q->index), sign);
    uint32_t found = 0, mine = 0;
    size_t k = 0;
    for (; k + 4 <= len; k += 4) {
        int bits = hits4(qx, qy, qz, r2, x + k, y + k, z + k);
        if (!bits) continue;
        __m128i hit = _mm_loadu_si128((const __m128i *)lane_mask[bits]);
        __m128i p = _mm_xor_si128(_mm_loadu_si128((const __m128i *)(perm + k)), sign);
        __m128i query_lower = _mm_cmpgt_epi32(p, query);
        __m128i c = _mm_loadu_si128((const __m128i *)(cnt + k));
        _mm_storeu_si128((__m128i *)(cnt + k), _mm_sub_epi32(c, hit));
        __m128i l = _mm_loadu_si128((const __m128i *)(low + k));
        _mm_storeu_si128((__m128i *)(low + k), _mm_sub_epi32(l, _mm_andnot_si128(query_lower, hit)));
        found += (uint32_t)__builtin_popcount((unsigned)bits);
        mine += (uint32_t)__builtin_popcount(
            (unsigned)_mm_movemask_ps(_mm_castsi128_ps(_mm_and_si128(hit, query_lower))));
    }
    *low_query += mine;
    return found + count_low_scalar(q, x + k, y + k, z + k, perm + k, len - k, cnt + k, low + k,
                                    low_query);
}

AVX2 static uint32_t count_bits_avx2(const sphnb_query *q, const double *x, const double *y,
                                     const double *z, size_t len, uint32_t *cnt,
                                     sphnb_bitwriter *bits)
{
    const __m256d qx = _mm256_set1_pd(q->x), qy = _mm256_set1_pd(q->y),
                  qz = _mm256_set1_pd(q->z), r2 = _mm256_set1_pd(q->r2);
    uint32_t found = 0;
    size_t k = 0;
    for (; k + 4 <= len; k += 4) {
        int mask = hits4(qx, qy, qz, r2, x + k, y + k, z + k);
        sphnb__put_nibble(bits, (unsigned)mask);
        if (!mask) continue;
        __m128i c = _mm_loadu_si128((const __m128i *)(cnt + k));
        c = _mm_sub_epi32(c, _mm_loadu_si128((const __m128i *)lane_mask[mask]));
        _mm_storeu_si128((__m128i *)(cnt + k), c);
        found += (uint32_t)__builtin_popcount((unsigned)mask);
    }
    if (k < len) found += count_bits_scalar(q, x + k, y + k, z + k, len - k, cnt + k, bits);
    return found;
}

AVX2 static uint32_t count_low_bits_avx2(const sphnb_query *q, const double *x,
                                         const double *y, const double *z, const uint32_t *perm,
                                         size_t len, uint32_t *cnt, uint32_t *low,
                                         uint32_t *low_query, sphnb_bitwriter *bits)
{
    const __m256d qx = _mm256_set1_pd(q->x), qy = _mm256_set1_pd(q->y),
                  qz = _mm256_set1_pd(q->z), r2 = _mm256_set1_pd(q->r2);
    const __m128i sign = _mm_set1_epi32(INT32_MIN);
    const __m128i query = _mm_xor_si128(_mm_set1_epi32((int32_t)q->index), sign);
    uint32_t found = 0, mine = 0;
    size_t k = 0;
    for (; k + 4 <= len; k += 4) {
        int mask = hits4(qx, qy, qz, r2, x + k, y + k, z + k);
        sphnb__put_nibble(bits, (unsigned)mask);
        if (!mask) continue;
        __m128i hit = _mm_loadu_si128((const __m128i *)lane_mask[mask]);
        __m128i p = _mm_xor_si128(_mm_loadu_si128((const __m128i *)(perm + k)), sign);
        __m128i query_lower = _mm_cmpgt_epi32(p, query);
        __m128i c = _mm_loadu_si128((const __m128i *)(cnt + k));
        _mm_storeu_si128((__m128i *)(cnt + k), _mm_sub_epi32(c, hit));
        __m128i l = _mm_loadu_si128((const __m128i *)(low + k));
        _mm_storeu_si128((__m128i *)(low + k), _mm_sub_epi32(l, _mm_andnot_si128(query_lower, hit)));
        found += (uint32_t)__builtin_popcount((unsigned)mask);
        mine += (uint32_t)__builtin_popcount(
            (unsigned)_mm_movemask_ps(_mm_castsi128_ps(_mm_and_si128(hit, query_lower))));
    }
    *low_query += mine;
    if (k < len)
        found += count_low_bits_scalar(q, x + k, y + k, z + k, perm + k, len - k, cnt + k,
                                       low + k, low_query, bits);
    return found;
}

AVX2 static size_t find_avx2(const sphnb_query *q, const double *x, const double *y,
                             const double *z, size_t len, uint32_t *hits)
{
    const __m256d qx = _mm256_set1_pd(q->x), qy = _mm256_set1_pd(q->y),
                  qz = _mm256_set1_pd(q->z), r2 = _mm256_set1_pd(q->r2);
    size_t found = 0, k = 0;
    for (; k + 4 <= len; k += 4) {
        unsigned bits = (unsigned)hits4(qx, qy, qz, r2, x + k, y + k, z + k);
        while (bits) {
            hits[found++] = (uint32_t)(k + (size_t)__builtin_ctz(bits));
            bits &= bits - 1;
        }
    }
    size_t tail = find_scalar(q, x + k, y + k, z + k, len - k, hits + found);
    for (size_t t = 0; t < tail; t++) hits[found + t] += (uint32_t)k;
    return found + tail;
}

static const sphnb_kernels avx2_kernels = {"avx2", count_avx2, count_low_avx2, count_bits_avx2,
                                           count_low_bits_avx2, find_avx2};

const sphnb_kernels *sphnb__cpu_kernels(void)
{
    /* SPHNB_CPU_KERNEL=scalar forces the portable kernels (tests compare them). */
    const char *force = getenv("SPHNB_CPU_KERNEL");
    if (force && strcmp(force, "scalar") == 0) return &scalar_kernels;
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") ? &avx2_kernels : &scalar_kernels;
}
#else
const sphnb_kernels *sphnb__cpu_kernels(void) { return &scalar_kernels; }
#endif
