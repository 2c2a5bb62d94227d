/*
 * Distance-test kernels: a portable scalar version and an AVX2 version for
 * x86-64 picked at run time, so the library needs no -march flag. Both do the
 * same IEEE operations in the same order (sub, mul, add, add, compare; never
 * fused) and re-decide the same band candidates in double, so they agree bit
 * for bit.
 */
#include "cpu_kernels.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

void sphnb__make_query(const sphnb_soa *soa, size_t slot, sphnb_query *q)
{
    q->slot = slot;
    q->index = soa->perm[slot];
    q->qmask = soa->qmask ? soa->qmask[slot] : 0u;
    q->cbit = soa->cbit ? soa->cbit[slot] : 0u;
    if (soa->xo || soa->xd)
        sphnb__exact_xyz(soa, slot, &q->x, &q->y, &q->z);
    else /* float precision with soa->slot_r2_out: never re-decided */
        q->x = q->y = q->z = 0.0;
    q->sx = q->sy = q->sz = 0.0;
    /* the query's own bounds with per-particle R (smoothing.c), else r's */
    q->r2 = soa->r2;
    q->r2_out = soa->r2_out;
    q->dr2 = 0.0;
    q->dr2_in = q->dr2_out = 0.0f;
    if (soa->slot_r2) {
        q->r2 = soa->slot_r2[slot];
        if (soa->slot_r2_out) q->r2_out = soa->slot_r2_out[slot];
    }
    if (soa->dir_r2) {
        q->dr2 = soa->dir_r2[slot];
        if (soa->dir_r2_in) {
            q->dr2_in = soa->dir_r2_in[slot];
            q->dr2_out = soa->dir_r2_out[slot];
        }
    }
    if (soa->precision == SPHNB_SOA_FLOAT) {
        q->fx = ((const float *)soa->x)[slot];
        q->fy = ((const float *)soa->y)[slot];
        q->fz = ((const float *)soa->z)[slot];
    } else {
        q->fx = q->fy = q->fz = 0.0f;
    }
}

/* The larger of the two ends' R^2 (soa->slot_r2), else r2. */
static inline double pair_r2(const sphnb_soa *soa, const sphnb_query *q, size_t k)
{
    if (!soa->slot_r2) return soa->r2;
    return q->r2 > soa->slot_r2[k] ? q->r2 : soa->slot_r2[k];
}

/* The squared distance of the neighbour definition, on the caller's
 * coordinates (as doubles, in sorted order), for the candidate in slot k. */
static inline double exact_d2(const sphnb_soa *soa, const sphnb_query *q, size_t k)
{
    double xk, yk, zk;
    sphnb__exact_xyz(soa, k, &xk, &yk, &zk);
    const unsigned f = soa->free_axes;
    double dx = sphnb__image_delta(q->x - xk, q->sx, f & 1u, soa->box_len[0]);
    double dy = sphnb__image_delta(q->y - yk, q->sy, f >> 1 & 1u, soa->box_len[1]);
    double dz = sphnb__image_delta(q->z - zk, q->sz, f >> 2 & 1u, soa->box_len[2]);
    return dx * dx + dy * dy + dz * dz;
}

static inline int exact_neighbour(const sphnb_soa *soa, const sphnb_query *q, size_t k)
{
    return exact_d2(soa, q, k) <= pair_r2(soa, q, k);
}

/* The mean's exact test of a pair at squared distance e (exact): as the
 * layer's, M = 0.5 (R_q + R_k), e <= M * M (strict: <). */
static inline uint32_t mean_hit(const sphnb_soa *soa, const sphnb_query *q, size_t k, double e)
{
    const double m = 0.5 * (q->dr2 + soa->dir_r2[k]), b = m * m;
    return soa->dir_strict ? e < b : e <= b;
}

/* Per direction (soa->dir_r2): *in_q when d2 <= the query's bound, *in_k
 * when d2 <= the candidate's, exactly (the band re-decided in double). */
static inline void directed_hits(const sphnb_soa *soa, const sphnb_query *q, size_t k,
                                 uint32_t *in_q, uint32_t *in_k)
{
    if (soa->dir_definition == SPHNB_DEFINITION_MEAN) { /* one bound, both ends' */
        *in_q = *in_k = mean_hit(soa, q, k, exact_d2(soa, q, k));
        return;
    }
    if (soa->precision == SPHNB_SOA_DOUBLE) {
        const double d2 = exact_d2(soa, q, k);
        *in_q = d2 <= q->dr2;
        *in_k = d2 <= soa->dir_r2[k];
        return;
    }
    const float *x = soa->x, *y = soa->y, *z = soa->z;
    float dx = q->fx - x[k], dy = q->fy - y[k], dz = q->fz - z[k];
    float d2 = dx * dx + dy * dy + dz * dz;
    const int band_q = d2 > q->dr2_in && d2 <= q->dr2_out;
    const int band_k = d2 > soa->dir_r2_in[k] && d2 <= soa->dir_r2_out[k];
    const double e = band_q || band_k ? exact_d2(soa, q, k) : 0.0;
    *in_q = band_q ? e <= q->dr2 : d2 <= q->dr2_in;
    *in_k = band_k ? e <= soa->dir_r2[k] : d2 <= soa->dir_r2_in[k];
}

/* What each end counts of a pair with in_q / in_k (directed_hits) under the
 * definition: *finds the query the candidate, *found_by the other way. */
static inline void directed_roles(int definition, uint32_t in_q, uint32_t in_k, uint32_t *finds,
                                  uint32_t *found_by)
{
    if (definition == SPHNB_DEFINITION_SCATTER) {
        *finds = in_k;
        *found_by = in_q;
    } else if (definition == SPHNB_DEFINITION_SYMMETRIC || definition == SPHNB_DEFINITION_MEAN) {
        *finds = *found_by = in_q | in_k; /* the mean: in_q = in_k */
    } else { /* gather */
        *finds = in_q;
        *found_by = in_k;
    }
}

/* The pair of the query (original index a) and b as count_emit() writes
 * it: (min, max), or with soa->dir_member which kernel holds which. */
static inline void put_pair(const sphnb_soa *soa, uint32_t a, uint32_t b, uint32_t in_q,
                            uint32_t in_k, uint32_t *out)
{
    if (soa->dir_member && !(in_q && in_k)) {
        out[0] = in_q ? a : b;
        out[1] = in_q ? b : a;
        return;
    }
    out[0] = a < b ? a : b;
    out[1] = (a < b ? b : a) | (soa->dir_member ? SPHNB_MEMBER_BOTH : 0u);
}

int sphnb__member_pair(const sphnb_soa *soa, const sphnb_query *q, size_t k, uint32_t pair[2])
{
    uint32_t in_q, in_k;
    directed_hits(soa, q, k, &in_q, &in_k);
    if (!(in_q | in_k)) return 0;
    put_pair(soa, q->index, soa->perm[k], in_q, in_k, pair);
    return 1;
}

static inline int neighbour_scalar(const sphnb_soa *soa, const sphnb_query *q, size_t k)
{
    if (soa->dir_r2) { /* per direction: a pair when either end holds the other */
        uint32_t in_q, in_k;
        directed_hits(soa, q, k, &in_q, &in_k);
        return (int)(in_q | in_k);
    }
    if (soa->precision == SPHNB_SOA_DOUBLE) /* with a periodic box's shifts and free axes */
        return exact_neighbour(soa, q, k);
    const float *x = soa->x, *y = soa->y, *z = soa->z;
    float dx = q->fx - x[k], dy = q->fy - y[k], dz = q->fz - z[k];
    float d2 = dx * dx + dy * dy + dz * dz;
    if (soa->slot_r2_out) /* a superset, re-decided by the caller: no band */
        return d2 <= (q->r2_out > soa->slot_r2_out[k] ? q->r2_out : soa->slot_r2_out[k]);
    if (d2 <= soa->r2_in) return 1;
    if (d2 > soa->r2_out) return 0;
    return exact_neighbour(soa, q, k);
}

static uint32_t count_scalar_impl(const sphnb_soa *soa, const sphnb_query *q,
                                  const sphnb_ranges *ranges, size_t base, uint32_t *cnt,
                                  uint32_t *low, uint32_t *low_query, sphnb_bitwriter *bits,
                                  uint32_t **pairs)
{
    uint32_t found = 0, mine = 0;
    uint32_t *out = pairs ? *pairs : NULL;
    for (int r = 0; r < ranges->count; r++) {
        size_t b = ranges->begin[r], e = ranges->end[r];
        const int test_roles = soa->qmask && (ranges->filter >> r & 1u);
        for (size_t k = b; k < e; k += 4) {
            unsigned mask = 0;
            for (size_t m = k; m < k + 4 && m < e; m++) {
                uint32_t finds, found_by; /* query -> m, m -> query */
                uint32_t in_q = 0, in_k = 0;
                if (soa->dir_r2) {
                    directed_hits(soa, q, m, &in_q, &in_k);
                    directed_roles(soa->dir_definition, in_q, in_k, &finds, &found_by);
                } else {
                    finds = found_by = (uint32_t)neighbour_scalar(soa, q, m);
                }
                if (test_roles) {
                    const uint32_t q_on = (q->qmask & soa->cbit[m]) != 0,
                                   k_on = (soa->qmask[m] & q->cbit) != 0;
                    finds &= q_on;
                    found_by &= k_on;
                    in_q &= q_on; /* only the active directions' kernels */
                    in_k &= k_on;
                }
                uint32_t pair = finds | found_by;
                cnt[m - base] += found_by;
                found += finds;
                mask |= pair << (m - k);
                if (low) {
                    uint32_t query_lower = soa->perm[m] > q->index;
                    low[m - base] += pair & (query_lower ^ 1u);
                    mine += pair & query_lower;
                } else if (soa->qmask || soa->dir_r2) {
                    mine += pair; /* counts only: the active pairs (per direction: either way) */
                }
                if (out && pair) {
                    put_pair(soa, q->index, soa->perm[m], in_q, in_k, out);
                    out += 2;
                }
            }
            if (bits) sphnb__put_bits(bits, mask, 4);
        }
    }
    if (low || soa->qmask || soa->dir_r2) *low_query += mine;
    if (pairs) *pairs = out;
    return found;
}

static uint32_t count_scalar(const sphnb_soa *soa, const sphnb_query *q,
                             const sphnb_ranges *ranges, size_t base, uint32_t *cnt,
                             uint32_t *low, uint32_t *low_query, sphnb_bitwriter *bits)
{
    return count_scalar_impl(soa, q, ranges, base, cnt, low, low_query, bits, NULL);
}

static uint32_t count_emit_scalar(const sphnb_soa *soa, const sphnb_query *q,
                                  const sphnb_ranges *ranges, size_t base, uint32_t *cnt,
                                  uint32_t *low_query, uint32_t **pairs)
{
    return count_scalar_impl(soa, q, ranges, base, cnt, NULL, low_query, NULL, pairs);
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

static const sphnb_kernels scalar_kernels = {"scalar", count_scalar, count_emit_scalar,
                                             find_scalar};

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>

#define AVX2 __attribute__((target("avx2,popcnt")))

/* Squared distances of four (double) or eight (float) candidates from the
 * query, in the neighbour definition's order: sub, mul, add, add, never fused. */
AVX2 static inline __m256d d2_pd(__m256d qx, __m256d qy, __m256d qz, const double *x,
                                 const double *y, const double *z)
{
    __m256d dx = _mm256_sub_pd(qx, _mm256_loadu_pd(x));
    __m256d dy = _mm256_sub_pd(qy, _mm256_loadu_pd(y));
    __m256d dz = _mm256_sub_pd(qz, _mm256_loadu_pd(z));
    return _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                         _mm256_mul_pd(dz, dz));
}

AVX2 static inline __m256 d2_ps(__m256 qx, __m256 qy, __m256 qz, const float *x, const float *y,
                                const float *z)
{
    __m256 dx = _mm256_sub_ps(qx, _mm256_loadu_ps(x));
    __m256 dy = _mm256_sub_ps(qy, _mm256_loadu_ps(y));
    __m256 dz = _mm256_sub_ps(qz, _mm256_loadu_ps(z));
    return _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                         _mm256_mul_ps(dz, dz));
}

/* Hit mask of 8 candidates from k (lanes beyond len cleared). */
AVX2 static inline unsigned hits8(const sphnb_soa *soa, const sphnb_query *q, size_t b, size_t k,
                                  size_t len)
{
    unsigned valid = len - k >= 8 ? 0xFFu : (1u << (len - k)) - 1u;
    size_t at = b + k;
    if (soa->dir_r2 && soa->dir_definition == SPHNB_DEFINITION_MEAN) { /* M^2, a pair's own */
        unsigned in = 0, maybe = 0;
        if (soa->precision == SPHNB_SOA_DOUBLE) {
            for (size_t m = at; m < at + 8 && m < b + len; m++)
                in |= mean_hit(soa, q, m, exact_d2(soa, q, m)) << (m - at);
            return in;
        }
        __m256 d2 = d2_ps(_mm256_set1_ps(q->fx), _mm256_set1_ps(q->fy), _mm256_set1_ps(q->fz),
                          (const float *)soa->x + at, (const float *)soa->y + at,
                          (const float *)soa->z + at);
        __m256 m = _mm256_mul_ps(_mm256_set1_ps(0.5f), _mm256_add_ps(_mm256_set1_ps(q->dr2_in),
                                                                     _mm256_loadu_ps(soa->dir_r2_in + at)));
        __m256 bm = _mm256_mul_ps(m, m), band = _mm256_set1_ps(soa->mean_band);
        in = (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(d2, _mm256_sub_ps(bm, band), _CMP_LE_OQ)) & valid;
        maybe = (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(d2, _mm256_add_ps(bm, band), _CMP_LE_OQ)) &
                valid & ~in;
        while (maybe) { /* within the band of fl(M)^2: decide in double */
            unsigned l = (unsigned)__builtin_ctz(maybe);
            maybe &= maybe - 1;
            if (mean_hit(soa, q, at + l, exact_d2(soa, q, at + l))) in |= 1u << l;
        }
        return in;
    }
    if (soa->dir_r2) { /* per direction: a pair when either end holds the other */
        unsigned in = 0, maybe = 0;
        if (soa->precision == SPHNB_SOA_DOUBLE) {
            const __m256d qx = _mm256_set1_pd(q->x), qy = _mm256_set1_pd(q->y),
                          qz = _mm256_set1_pd(q->z), bq = _mm256_set1_pd(q->dr2);
            for (int half = 0; half < 2; half++) {
                size_t h = at + 4 * (size_t)half;
                __m256d d2 = d2_pd(qx, qy, qz, (const double *)soa->x + h, (const double *)soa->y + h,
                                   (const double *)soa->z + h);
                __m256d hit = _mm256_or_pd(_mm256_cmp_pd(d2, bq, _CMP_LE_OQ),
                                           _mm256_cmp_pd(d2, _mm256_loadu_pd(soa->dir_r2 + h), _CMP_LE_OQ));
                in |= (unsigned)_mm256_movemask_pd(hit) << (4 * half);
            }
            return in & valid;
        }
        __m256 d2 = d2_ps(_mm256_set1_ps(q->fx), _mm256_set1_ps(q->fy), _mm256_set1_ps(q->fz),
                          (const float *)soa->x + at, (const float *)soa->y + at,
                          (const float *)soa->z + at);
        in = (unsigned)_mm256_movemask_ps(_mm256_or_ps(
                 _mm256_cmp_ps(d2, _mm256_set1_ps(q->dr2_in), _CMP_LE_OQ),
                 _mm256_cmp_ps(d2, _mm256_loadu_ps(soa->dir_r2_in + at), _CMP_LE_OQ))) & valid;
        maybe = (unsigned)_mm256_movemask_ps(_mm256_or_ps(
                    _mm256_cmp_ps(d2, _mm256_set1_ps(q->dr2_out), _CMP_LE_OQ),
                    _mm256_cmp_ps(d2, _mm256_loadu_ps(soa->dir_r2_out + at), _CMP_LE_OQ))) & valid & ~in;
        while (maybe) { /* inside a rounding band: decide in double */
            unsigned m = (unsigned)__builtin_ctz(maybe);
            maybe &= maybe - 1;
            uint32_t in_q, in_k;
            directed_hits(soa, q, at + m, &in_q, &in_k);
            if (in_q | in_k) in |= 1u << m;
        }
        return in;
    }
    if (soa->precision == SPHNB_SOA_DOUBLE) {
        const double *x = soa->x, *y = soa->y, *z = soa->z;
        const __m256d qx = _mm256_set1_pd(q->x), qy = _mm256_set1_pd(q->y),
                      qz = _mm256_set1_pd(q->z), r2 = _mm256_set1_pd(q->r2);
        unsigned mask = 0;
        for (int half = 0; half < 2; half++) {
            size_t h = at + 4 * (size_t)half;
            __m256d d2 = d2_pd(qx, qy, qz, x + h, y + h, z + h);
            __m256d t = soa->slot_r2 ? _mm256_max_pd(r2, _mm256_loadu_pd(soa->slot_r2 + h)) : r2;
            mask |= (unsigned)_mm256_movemask_pd(_mm256_cmp_pd(d2, t, _CMP_LE_OQ)) << (4 * half);
        }
        return mask & valid;
    }
    const float *x = soa->x, *y = soa->y, *z = soa->z;
    __m256 d2 = d2_ps(_mm256_set1_ps(q->fx), _mm256_set1_ps(q->fy), _mm256_set1_ps(q->fz), x + at,
                      y + at, z + at);
    if (soa->slot_r2_out) { /* a superset, re-decided by the caller: no band */
        __m256 t = _mm256_max_ps(_mm256_set1_ps(q->r2_out), _mm256_loadu_ps(soa->slot_r2_out + at));
        return (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(d2, t, _CMP_LE_OQ)) & valid;
    }
    unsigned in =
        (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(d2, _mm256_set1_ps(soa->r2_in), _CMP_LE_OQ)) &
        valid;
    unsigned maybe =
        (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(d2, _mm256_set1_ps(soa->r2_out), _CMP_LE_OQ)) &
        valid & ~in;
    while (maybe) { /* rare: inside the rounding band, decide in double */
        unsigned m = (unsigned)__builtin_ctz(maybe);
        maybe &= maybe - 1;
        if (exact_neighbour(soa, q, at + m)) in |= 1u << m;
    }
    return in;
}

/* The exact squared distance of a band candidate (the SIMD kernels: no
 * free axes), a row across a periodic face with its image shift (else 0). */
static inline double shifted_d2(const sphnb_soa *soa, const sphnb_query *q, size_t k)
{
    double xk, yk, zk;
    sphnb__exact_xyz(soa, k, &xk, &yk, &zk);
    const double ux = (q->x - xk) + q->sx, uy = (q->y - yk) + q->sy, uz = (q->z - zk) + q->sz;
    return ux * ux + uy * uy + uz * uz;
}

/* Two 4 x 64-bit masks to one 8 x 32-bit mask, lanes in order. */
AVX2 static inline __m256i pack_masks(const __m256d *half)
{
    __m256 packed = _mm256_shuffle_ps(_mm256_castpd_ps(half[0]), _mm256_castpd_ps(half[1]),
                                      _MM_SHUFFLE(2, 0, 2, 0));
    return _mm256_castpd_si256(_mm256_permute4x64_pd(_mm256_castps_pd(packed), _MM_SHUFFLE(3, 1, 2, 0)));
}

/* Lanes of `in` (a pair within one bound, the mean's or symmetric's) with
 * those of `band` (within the float rounding band of it) decided in double:
 * the mean against M^2, symmetric against either end's bound. */
AVX2 static inline __m256i decide_band(const sphnb_soa *soa, const sphnb_query *q, size_t at,
                                       __m256i in, __m256i band, const int mean)
{
    unsigned maybe = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(band));
    if (!maybe) return in;
    unsigned mask = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(in));
    while (maybe) {
        const unsigned l = (unsigned)__builtin_ctz(maybe);
        maybe &= maybe - 1;
        const double e = shifted_d2(soa, q, at + l);
        if (mean ? mean_hit(soa, q, at + l, e) : (e <= q->dr2 || e <= soa->dir_r2[at + l]))
            mask |= 1u << l;
    }
    const __m256i lane_bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    return _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32((int32_t)mask), lane_bit), lane_bit);
}

/* Sum of the eight int32 lanes. */
AVX2 static inline uint32_t lane_sum(__m256i v)
{
    __m128i s = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
    s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0x4E));
    s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0xB1));
    return (uint32_t)_mm_cvtsi128_si32(s);
}

/* Lane indices of the set bits of every 8-bit mask, packed to the front:
 * the left-pack of a hit mask by _mm256_permutevar8x32_epi32. */
static uint32_t left_pack[256][8];
static pthread_once_t left_pack_once = PTHREAD_ONCE_INIT;

static void make_left_pack(void)
{
    for (unsigned m = 0; m < 256; m++) {
        unsigned k = 0;
        for (unsigned bit = 0; bit < 8; bit++)
            if ((m >> bit) & 1u) left_pack[m][k++] = bit;
    }
}

/* The count kernel, specialised at compile time on the precision, on
 * whether pair owners are counted, hit masks recorded and roles filtered:
 * everything the inner loop needs sits in registers (a generic version
 * re-read the context after every store, at ~14 instructions a candidate). */
#define ALWAYS_INLINE inline __attribute__((always_inline))

AVX2 static ALWAYS_INLINE uint32_t count_impl(const sphnb_soa *soa, const sphnb_query *q,
                                              const sphnb_ranges *ranges, size_t base,
                                              uint32_t *cnt, uint32_t *low, uint32_t *low_query,
                                              sphnb_bitwriter *bits, uint32_t **pairs,
                                              const int fp32, const int with_low,
                                              const int with_bits, const int filtered,
                                              const int with_emit, const int per_slot,
                                              const int directed, const int member)
{
    uint32_t *out = with_emit ? *pairs : NULL;
    const __m256i query_plain = _mm256_set1_epi32((int32_t)q->index);
    const float *fx = soa->x, *fy = soa->y, *fz = soa->z;
    const double *dx = soa->xd, *dy = soa->yd, *dz = soa->zd; /* double precision */
    const uint32_t *perm = soa->perm, *qmask = soa->qmask, *cbit = soa->cbit;
    const double r2 = soa->r2, qx = q->x, qy = q->y, qz = q->z;
    const __m256 qfx = _mm256_set1_ps(q->fx), qfy = _mm256_set1_ps(q->fy),
                 qfz = _mm256_set1_ps(q->fz), r2_in = _mm256_set1_ps(soa->r2_in),
                 r2_out = _mm256_set1_ps(soa->r2_out);
    const __m256d qdx = _mm256_set1_pd(qx), qdy = _mm256_set1_pd(qy), qdz = _mm256_set1_pd(qz),
                  r2d = _mm256_set1_pd(r2), q_r2 = _mm256_set1_pd(q->r2);
    const __m256 q_r2_out = _mm256_set1_ps(q->r2_out);
    const double *slot_r2 = soa->slot_r2;
    const float *slot_r2_out = soa->slot_r2_out;
    const double *dir_r2 = soa->dir_r2;
    const float *dir_r2_in = soa->dir_r2_in, *dir_r2_out = soa->dir_r2_out;
    const __m256 q_dr2_in = _mm256_set1_ps(q->dr2_in), q_dr2_out = _mm256_set1_ps(q->dr2_out);
    const __m256d q_dr2 = _mm256_set1_pd(q->dr2);
    /* the mean (q_dr2 / q_dr2_in then hold the query's R and its float):
     * the band, the halves */
    const __m256 mean_band = _mm256_set1_ps(soa->mean_band), half_ps = _mm256_set1_ps(0.5f);
    const __m256d half_pd = _mm256_set1_pd(0.5);
    const int strict = soa->dir_strict;
    const __m256i lane_bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    const __m256i lane_index = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256i sign = _mm256_set1_epi32(INT32_MIN);
    const __m256i query = _mm256_xor_si256(_mm256_set1_epi32((int32_t)q->index), sign);
    const __m256i query_targets = _mm256_set1_epi32((int32_t)q->qmask);
    const __m256i query_bit = _mm256_set1_epi32((int32_t)q->cbit);
    const __m256i zero = _mm256_setzero_si256();
    const __m256i member_both = _mm256_set1_epi32((int32_t)SPHNB_MEMBER_BOTH);
    /* The query's own totals stay in vector registers (lanes of -1 per hit). */
    __m256i found = zero, mine = zero;
    sphnb_bitwriter w = {0, 0, 0};
    if (with_bits) w = *bits;
    for (int r = 0; r < ranges->count; r++) {
        const size_t b = ranges->begin[r], len = ranges->end[r] - b;
        uint32_t *c_at = cnt + (b - base), *l_at = with_low ? low + (b - base) : NULL;
        /* constant along the range, so the branch below predicts well */
        const int test_roles = filtered && (ranges->filter >> r & 1u);
        for (size_t k = 0; k < len; k += 8) {
            const size_t at = b + k;
            /* lanes past the range: only in a range's last block */
            const __m256i valid =
                len - k >= 8 ? _mm256_set1_epi32(-1)
                             : _mm256_cmpgt_epi32(_mm256_set1_epi32((int32_t)(len - k)), lane_index);
            __m256i hit, finds, found_by; /* query -> candidate, candidate -> query */
            __m256i in_q = zero, in_k = zero; /* which kernel holds which (member) */
            if (directed == SPHNB_DEFINITION_MEAN) { /* each pair's own bound: M^2 */
                __m256i in;
                if (fp32) {
                    __m256 d2 = d2_ps(qfx, qfy, qfz, fx + at, fy + at, fz + at);
                    __m256 m = _mm256_mul_ps(half_ps, _mm256_add_ps(q_dr2_in, _mm256_loadu_ps(dir_r2_in + at)));
                    __m256 bm = _mm256_mul_ps(m, m);
                    in = _mm256_and_si256(_mm256_castps_si256(_mm256_cmp_ps(
                                              d2, _mm256_sub_ps(bm, mean_band), _CMP_LE_OQ)), valid);
                    const __m256i band = _mm256_andnot_si256(in, _mm256_and_si256(_mm256_castps_si256(
                                             _mm256_cmp_ps(d2, _mm256_add_ps(bm, mean_band), _CMP_LE_OQ)), valid));
                    in = decide_band(soa, q, at, in, band, 1); /* within the band of fl(M)^2 */
                } else {
                    __m256d h2[2];
                    for (int h = 0; h < 2; h++) {
                        size_t o = at + 4 * (size_t)h;
                        __m256d d2 = d2_pd(qdx, qdy, qdz, dx + o, dy + o, dz + o);
                        __m256d m = _mm256_mul_pd(half_pd, _mm256_add_pd(q_dr2, _mm256_loadu_pd(dir_r2 + o)));
                        __m256d bm = _mm256_mul_pd(m, m);
                        h2[h] = strict ? _mm256_cmp_pd(d2, bm, _CMP_LT_OQ) : _mm256_cmp_pd(d2, bm, _CMP_LE_OQ);
                    }
                    in = _mm256_and_si256(pack_masks(h2), valid);
                }
                finds = found_by = hit = in;
            } else if (directed == SPHNB_DEFINITION_SYMMETRIC && !member) { /* the larger bound */
                __m256i in;
                if (fp32) {
                    __m256 d2 = d2_ps(qfx, qfy, qfz, fx + at, fy + at, fz + at);
                    in = _mm256_and_si256(_mm256_castps_si256(_mm256_cmp_ps(
                                              d2, _mm256_max_ps(q_dr2_in, _mm256_loadu_ps(dir_r2_in + at)),
                                              _CMP_LE_OQ)), valid);
                    const __m256i band = _mm256_andnot_si256(in, _mm256_and_si256(_mm256_castps_si256(
                                             _mm256_cmp_ps(d2, _mm256_max_ps(q_dr2_out, _mm256_loadu_ps(dir_r2_out + at)),
                                                           _CMP_LE_OQ)), valid));
                    in = decide_band(soa, q, at, in, band, 0);
                } else {
                    __m256d h2[2];
                    for (int h = 0; h < 2; h++) {
                        size_t o = at + 4 * (size_t)h;
                        __m256d d2 = d2_pd(qdx, qdy, qdz, dx + o, dy + o, dz + o);
                        h2[h] = _mm256_cmp_pd(d2, _mm256_max_pd(q_dr2, _mm256_loadu_pd(dir_r2 + o)), _CMP_LE_OQ);
                    }
                    in = _mm256_and_si256(pack_masks(h2), valid);
                }
                finds = found_by = hit = in;
            } else if (directed) { /* each end's own bound (soa->dir_r2); `directed` the definition */
                if (fp32) {
                    __m256 d2 = d2_ps(qfx, qfy, qfz, fx + at, fy + at, fz + at);
                    in_q = _mm256_and_si256(_mm256_castps_si256(_mm256_cmp_ps(d2, q_dr2_in, _CMP_LE_OQ)), valid);
                    in_k = _mm256_and_si256(_mm256_castps_si256(_mm256_cmp_ps(
                                                d2, _mm256_loadu_ps(dir_r2_in + at), _CMP_LE_OQ)), valid);
                    const __m256i band_q = _mm256_andnot_si256(in_q, _mm256_and_si256(_mm256_castps_si256(
                                               _mm256_cmp_ps(d2, q_dr2_out, _CMP_LE_OQ)), valid));
                    const __m256i band_k = _mm256_andnot_si256(in_k, _mm256_and_si256(_mm256_castps_si256(
                                               _mm256_cmp_ps(d2, _mm256_loadu_ps(dir_r2_out + at), _CMP_LE_OQ)), valid));
                    unsigned maybe = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_or_si256(band_q, band_k)));
                    if (maybe) { /* inside a rounding band: decide in double */
                        const unsigned bq = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(band_q)),
                                       bk = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(band_k));
                        unsigned mq = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(in_q)),
                                 mk = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(in_k));
                        while (maybe) {
                            unsigned m = (unsigned)__builtin_ctz(maybe);
                            maybe &= maybe - 1;
                            const double e = shifted_d2(soa, q, at + m);
                            if ((bq >> m & 1u) && e <= q->dr2) mq |= 1u << m;
                            if ((bk >> m & 1u) && e <= dir_r2[at + m]) mk |= 1u << m;
                        }
                        in_q = _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32((int32_t)mq), lane_bit), lane_bit);
                        in_k = _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32((int32_t)mk), lane_bit), lane_bit);
                    }
                } else {
                    __m256d hq[2], hk[2];
                    for (int h = 0; h < 2; h++) {
                        size_t o = at + 4 * (size_t)h;
                        __m256d d2 = d2_pd(qdx, qdy, qdz, dx + o, dy + o, dz + o);
                        hq[h] = _mm256_cmp_pd(d2, q_dr2, _CMP_LE_OQ);
                        hk[h] = _mm256_cmp_pd(d2, _mm256_loadu_pd(dir_r2 + o), _CMP_LE_OQ);
                    }
                    in_q = _mm256_and_si256(pack_masks(hq), valid);
                    in_k = _mm256_and_si256(pack_masks(hk), valid);
                }
                if (directed == SPHNB_DEFINITION_GATHER) {
                    finds = in_q;
                    found_by = in_k;
                } else if (directed == SPHNB_DEFINITION_SCATTER) {
                    finds = in_k;
                    found_by = in_q;
                } else {
                    finds = found_by = _mm256_or_si256(in_q, in_k);
                }
                hit = _mm256_or_si256(finds, found_by);
            } else if (fp32 && per_slot) { /* a superset, re-decided by the caller: no band */
                __m256 d2 = d2_ps(qfx, qfy, qfz, fx + at, fy + at, fz + at);
                __m256 t = _mm256_max_ps(q_r2_out, _mm256_loadu_ps(slot_r2_out + at));
                hit = _mm256_and_si256(_mm256_castps_si256(_mm256_cmp_ps(d2, t, _CMP_LE_OQ)), valid);
            } else if (fp32) {
                __m256 d2 = d2_ps(qfx, qfy, qfz, fx + at, fy + at, fz + at);
                hit = _mm256_and_si256(_mm256_castps_si256(_mm256_cmp_ps(d2, r2_in, _CMP_LE_OQ)), valid);
                __m256i band = _mm256_andnot_si256(
                    hit, _mm256_and_si256(_mm256_castps_si256(_mm256_cmp_ps(d2, r2_out, _CMP_LE_OQ)), valid));
                unsigned maybe = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(band));
                if (maybe) { /* inside the rounding band: decide in double */
                    unsigned mask = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(hit));
                    while (maybe) {
                        unsigned m = (unsigned)__builtin_ctz(maybe);
                        maybe &= maybe - 1;
                        if (shifted_d2(soa, q, at + m) <= r2) mask |= 1u << m;
                    }
                    hit = _mm256_cmpeq_epi32(
                        _mm256_and_si256(_mm256_set1_epi32((int32_t)mask), lane_bit), lane_bit);
                }
            } else {
                __m256d half[2];
                for (int h = 0; h < 2; h++) {
                    size_t o = at + 4 * (size_t)h;
                    const __m256d t = per_slot ? _mm256_max_pd(q_r2, _mm256_loadu_pd(slot_r2 + o)) : r2d;
                    half[h] = _mm256_cmp_pd(d2_pd(qdx, qdy, qdz, dx + o, dy + o, dz + o), t, _CMP_LE_OQ);
                }
                hit = _mm256_and_si256(pack_masks(half), valid);
            }
            /* no early exit on an empty mask: that branch is unpredictable */
            if (!directed) finds = found_by = hit;
            if (test_roles) {
                __m256i cb = _mm256_loadu_si256((const __m256i *)(cbit + at));
                __m256i qm = _mm256_loadu_si256((const __m256i *)(qmask + at));
                const __m256i q_off = _mm256_cmpeq_epi32(_mm256_and_si256(cb, query_targets), zero),
                              k_off = _mm256_cmpeq_epi32(_mm256_and_si256(qm, query_bit), zero);
                finds = _mm256_andnot_si256(q_off, finds);
                found_by = _mm256_andnot_si256(k_off, found_by);
                if (member) { /* only the active directions' kernels */
                    in_q = _mm256_andnot_si256(q_off, in_q);
                    in_k = _mm256_andnot_si256(k_off, in_k);
                }
                hit = _mm256_or_si256(finds, found_by); /* the pair is active */
            }
            if (with_bits)
                sphnb__put_bits(&w, (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(hit)),
                                len - k > 4 ? 8 : 4);
            __m256i c = _mm256_loadu_si256((const __m256i *)(c_at + k));
            _mm256_storeu_si256((__m256i *)(c_at + k), _mm256_sub_epi32(c, found_by));
            found = _mm256_add_epi32(found, finds);
            if (with_low) {
                __m256i p = _mm256_xor_si256(_mm256_loadu_si256((const __m256i *)(perm + at)), sign);
                __m256i query_lower = _mm256_cmpgt_epi32(p, query);
                __m256i l = _mm256_loadu_si256((const __m256i *)(l_at + k));
                _mm256_storeu_si256((__m256i *)(l_at + k),
                                    _mm256_sub_epi32(l, _mm256_andnot_si256(query_lower, hit)));
                mine = _mm256_add_epi32(mine, _mm256_and_si256(hit, query_lower));
            } else if (filtered || directed) {
                /* counts only: the active pairs (per direction: those either end counts) */
                mine = _mm256_add_epi32(mine, hit);
            }
            if (with_emit) {
                /* The pairs found, in candidate order, without a branch per
                 * hit (hits come at no regular place, so such a branch
                 * mispredicts): the hits' indices packed to the front,
                 * paired as (min, max) with the query's, all eight pairs
                 * stored, the cursor moved by the number of hits. */
                unsigned m = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(hit));
                const __m256i pack = _mm256_loadu_si256((const __m256i *)left_pack[m]);
                __m256i pj = _mm256_loadu_si256((const __m256i *)(perm + at));
                __m256i lo = _mm256_min_epu32(pj, query_plain), hi = _mm256_max_epu32(pj, query_plain);
                if (member) { /* (holder, held), or (min, max | BOTH) */
                    const __m256i both = _mm256_and_si256(in_q, in_k);
                    lo = _mm256_blendv_epi8(_mm256_blendv_epi8(pj, query_plain, in_q), lo, both);
                    hi = _mm256_blendv_epi8(_mm256_blendv_epi8(query_plain, pj, in_q),
                                            _mm256_or_si256(hi, member_both), both);
                }
                lo = _mm256_permutevar8x32_epi32(lo, pack);
                hi = _mm256_permutevar8x32_epi32(hi, pack);
                __m256i p0 = _mm256_unpacklo_epi32(lo, hi), p1 = _mm256_unpackhi_epi32(lo, hi);
                _mm256_storeu_si256((__m256i *)out, _mm256_permute2x128_si256(p0, p1, 0x20));
                _mm256_storeu_si256((__m256i *)(out + 8), _mm256_permute2x128_si256(p0, p1, 0x31));
                out += 2 * (unsigned)__builtin_popcount(m);
            }
        }
    }
    if (with_emit) *pairs = out;
    if (with_bits) *bits = w;
    if (with_low || filtered || directed) *low_query += (uint32_t)-lane_sum(mine);
    return (uint32_t)-lane_sum(found);
}

#define COUNT_VARIANT(F, L, B, M, P)                                                           \
    AVX2 static uint32_t count_avx2_##F##L##B##M##P(                                          \
        const sphnb_soa *soa, const sphnb_query *q, const sphnb_ranges *ranges, size_t base,   \
        uint32_t *cnt, uint32_t *low, uint32_t *low_query, sphnb_bitwriter *bits)              \
    {                                                                                          \
        return count_impl(soa, q, ranges, base, cnt, low, low_query, bits, NULL, F, L, B, M,   \
                          0, P, 0, 0);                                                         \
    }
#define COUNT_EMIT_VARIANT(F, M, P)                                                            \
    AVX2 static uint32_t count_emit_avx2_##F##M##P(                                           \
        const sphnb_soa *soa, const sphnb_query *q, const sphnb_ranges *ranges, size_t base,   \
        uint32_t *cnt, uint32_t *low_query, uint32_t **pairs)                                  \
    {                                                                                          \
        return count_impl(soa, q, ranges, base, cnt, NULL, low_query, NULL, pairs, F, 0, 0, M, \
                          1, P, 0, 0);                                                         \
    }
/* Counts per direction (soa->dir_r2) under definition D: no owners, masks
 * or pairs. */
#define COUNT_DIRECTED_VARIANT(F, B, M, D)                                                     \
    AVX2 static uint32_t count_directed_avx2_##F##B##M##D(                                    \
        const sphnb_soa *soa, const sphnb_query *q, const sphnb_ranges *ranges, size_t base,   \
        uint32_t *cnt, uint32_t *low, uint32_t *low_query, sphnb_bitwriter *bits)              \
    {                                                                                          \
        (void)low;                                                                             \
        return count_impl(soa, q, ranges, base, cnt, NULL, low_query, bits, NULL, F, 0, B, M,  \
                          0, 0, D, 0);                                                         \
    }
/* ... and writing the pairs either end counts (smoothing.c's exact pairs):
 * as (min, max), or (KIND member) which kernel holds which (soa->dir_member;
 * not the mean). */
#define COUNT_EMIT_PER_DIRECTION(KIND, F, M, D, MEMBER)                                       \
    AVX2 static uint32_t count_emit_##KIND##_avx2_##F##M##D(                                  \
        const sphnb_soa *soa, const sphnb_query *q, const sphnb_ranges *ranges, size_t base,   \
        uint32_t *cnt, uint32_t *low_query, uint32_t **pairs)                                  \
    {                                                                                          \
        return count_impl(soa, q, ranges, base, cnt, NULL, low_query, NULL, pairs, F, 0, 0, M, \
                          1, 0, D, MEMBER);                                                    \
    }
#define COUNT_EMIT_DIRECTED_VARIANT(F, M, D) COUNT_EMIT_PER_DIRECTION(directed, F, M, D, 0)
#define COUNT_EMIT_MEMBER_VARIANT(F, M, D) COUNT_EMIT_PER_DIRECTION(member, F, M, D, 1)
#define COUNT_DIRECTED_VARIANTS(D)                                                              \
    COUNT_DIRECTED_VARIANT(0, 0, 0, D) COUNT_DIRECTED_VARIANT(0, 0, 1, D)                       \
    COUNT_DIRECTED_VARIANT(0, 1, 0, D) COUNT_DIRECTED_VARIANT(0, 1, 1, D)                       \
    COUNT_DIRECTED_VARIANT(1, 0, 0, D) COUNT_DIRECTED_VARIANT(1, 0, 1, D)                       \
    COUNT_DIRECTED_VARIANT(1, 1, 0, D) COUNT_DIRECTED_VARIANT(1, 1, 1, D)                       \
    COUNT_EMIT_DIRECTED_VARIANT(0, 0, D) COUNT_EMIT_DIRECTED_VARIANT(0, 1, D)                   \
    COUNT_EMIT_DIRECTED_VARIANT(1, 0, D) COUNT_EMIT_DIRECTED_VARIANT(1, 1, D)
#define COUNT_EMIT_MEMBER_VARIANTS(D)                                                           \
    COUNT_EMIT_MEMBER_VARIANT(0, 0, D) COUNT_EMIT_MEMBER_VARIANT(0, 1, D)                       \
    COUNT_EMIT_MEMBER_VARIANT(1, 0, D) COUNT_EMIT_MEMBER_VARIANT(1, 1, D)
COUNT_DIRECTED_VARIANTS(1) COUNT_DIRECTED_VARIANTS(2) COUNT_DIRECTED_VARIANTS(3)
COUNT_DIRECTED_VARIANTS(4)
COUNT_EMIT_MEMBER_VARIANTS(1) COUNT_EMIT_MEMBER_VARIANTS(2) COUNT_EMIT_MEMBER_VARIANTS(3)
/* P: the per-slot pair test (soa->slot_r2) */
#define COUNT_VARIANTS(P)                                                                       \
    COUNT_VARIANT(0, 0, 0, 0, P) COUNT_VARIANT(0, 0, 0, 1, P) COUNT_VARIANT(0, 0, 1, 0, P)       \
    COUNT_VARIANT(0, 0, 1, 1, P) COUNT_VARIANT(0, 1, 0, 0, P) COUNT_VARIANT(0, 1, 0, 1, P)       \
    COUNT_VARIANT(0, 1, 1, 0, P) COUNT_VARIANT(0, 1, 1, 1, P) COUNT_VARIANT(1, 0, 0, 0, P)       \
    COUNT_VARIANT(1, 0, 0, 1, P) COUNT_VARIANT(1, 0, 1, 0, P) COUNT_VARIANT(1, 0, 1, 1, P)       \
    COUNT_VARIANT(1, 1, 0, 0, P) COUNT_VARIANT(1, 1, 0, 1, P) COUNT_VARIANT(1, 1, 1, 0, P)       \
    COUNT_VARIANT(1, 1, 1, 1, P)                                                                \
    COUNT_EMIT_VARIANT(0, 0, P) COUNT_EMIT_VARIANT(0, 1, P) COUNT_EMIT_VARIANT(1, 0, P)         \
    COUNT_EMIT_VARIANT(1, 1, P)
COUNT_VARIANTS(0)
COUNT_VARIANTS(1)

typedef uint32_t (*count_fn)(const sphnb_soa *, const sphnb_query *, const sphnb_ranges *, size_t,
                             uint32_t *, uint32_t *, uint32_t *, sphnb_bitwriter *);
static const count_fn count_variants[32] = {
    count_avx2_00000, count_avx2_00010, count_avx2_00100, count_avx2_00110,
    count_avx2_01000, count_avx2_01010, count_avx2_01100, count_avx2_01110,
    count_avx2_10000, count_avx2_10010, count_avx2_10100, count_avx2_10110,
    count_avx2_11000, count_avx2_11010, count_avx2_11100, count_avx2_11110,
    count_avx2_00001, count_avx2_00011, count_avx2_00101, count_avx2_00111,
    count_avx2_01001, count_avx2_01011, count_avx2_01101, count_avx2_01111,
    count_avx2_10001, count_avx2_10011, count_avx2_10101, count_avx2_10111,
    count_avx2_11001, count_avx2_11011, count_avx2_11101, count_avx2_11111,
};

static uint32_t count_avx2(const sphnb_soa *soa, const sphnb_query *q, const sphnb_ranges *ranges,
                           size_t base, uint32_t *cnt, uint32_t *low, uint32_t *low_query,
                           sphnb_bitwriter *bits)
{
    if (soa->dir_r2) { /* no owners; hit masks for the emit's replay */
        static const count_fn directed[32] = {
            count_directed_avx2_0001, count_directed_avx2_0011, count_directed_avx2_0101,
            count_directed_avx2_0111, count_directed_avx2_1001, count_directed_avx2_1011,
            count_directed_avx2_1101, count_directed_avx2_1111, count_directed_avx2_0002,
            count_directed_avx2_0012, count_directed_avx2_0102, count_directed_avx2_0112,
            count_directed_avx2_1002, count_directed_avx2_1012, count_directed_avx2_1102,
            count_directed_avx2_1112, count_directed_avx2_0003, count_directed_avx2_0013,
            count_directed_avx2_0103, count_directed_avx2_0113, count_directed_avx2_1003,
            count_directed_avx2_1013, count_directed_avx2_1103, count_directed_avx2_1113,
            count_directed_avx2_0004, count_directed_avx2_0014, count_directed_avx2_0104,
            count_directed_avx2_0114, count_directed_avx2_1004, count_directed_avx2_1014,
            count_directed_avx2_1104, count_directed_avx2_1114};
        /* SPHNB_DEFINITION_GATHER, SCATTER, SYMMETRIC, MEAN: 1, 2, 3, 4 */
        unsigned d = 8u * (unsigned)(soa->dir_definition - SPHNB_DEFINITION_GATHER) |
                           (soa->precision == SPHNB_SOA_FLOAT) << 2 | (bits != NULL) << 1;
        /* the kernels add the pairs either end counts to *low_query */
        if (soa->qmask && ranges->filter) d |= 1u;
        return directed[d](soa, q, ranges, base, cnt, NULL, low_query, bits);
    }
    unsigned v = (soa->slot_r2 != NULL) << 4 | (soa->precision == SPHNB_SOA_FLOAT) << 3 |
                 (low != NULL) << 2 | (bits != NULL) << 1;
    if (!soa->qmask) return count_variants[v](soa, q, ranges, base, cnt, low, low_query, bits);
    /* Filtered, but every range all active: the unfiltered variant, whose
     * neighbours are then also the active pairs. */
    if (ranges->filter) return count_variants[v | 1u](soa, q, ranges, base, cnt, low, low_query, bits);
    uint32_t found = count_variants[v](soa, q, ranges, base, cnt, low, low_query, bits);
    if (!low) *low_query += found;
    return found;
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

typedef uint32_t (*count_emit_fn)(const sphnb_soa *, const sphnb_query *, const sphnb_ranges *,
                                  size_t, uint32_t *, uint32_t *, uint32_t **);
static const count_emit_fn count_emit_variants[8] = {
    count_emit_avx2_000, count_emit_avx2_010, count_emit_avx2_100, count_emit_avx2_110,
    count_emit_avx2_001, count_emit_avx2_011, count_emit_avx2_101, count_emit_avx2_111};

/* As count_avx2: filtered ranges only where roles differ. */
static uint32_t count_emit_avx2(const sphnb_soa *soa, const sphnb_query *q,
                                const sphnb_ranges *ranges, size_t base, uint32_t *cnt,
                                uint32_t *low_query, uint32_t **pairs)
{
    const count_emit_fn *table = count_emit_variants;
    unsigned v = (soa->slot_r2 != NULL) << 2 | (soa->precision == SPHNB_SOA_FLOAT) << 1;
    if (soa->dir_r2) { /* per direction, as count_avx2 */
        static const count_emit_fn directed[16] = {
            count_emit_directed_avx2_001, count_emit_directed_avx2_011,
            count_emit_directed_avx2_101, count_emit_directed_avx2_111,
            count_emit_directed_avx2_002, count_emit_directed_avx2_012,
            count_emit_directed_avx2_102, count_emit_directed_avx2_112,
            count_emit_directed_avx2_003, count_emit_directed_avx2_013,
            count_emit_directed_avx2_103, count_emit_directed_avx2_113,
            count_emit_directed_avx2_004, count_emit_directed_avx2_014,
            count_emit_directed_avx2_104, count_emit_directed_avx2_114};
        /* which kernel holds which: gather, scatter, symmetric (not the mean) */
        static const count_emit_fn member[16] = {
            count_emit_member_avx2_001, count_emit_member_avx2_011,
            count_emit_member_avx2_101, count_emit_member_avx2_111,
            count_emit_member_avx2_002, count_emit_member_avx2_012,
            count_emit_member_avx2_102, count_emit_member_avx2_112,
            count_emit_member_avx2_003, count_emit_member_avx2_013,
            count_emit_member_avx2_103, count_emit_member_avx2_113,
            NULL, NULL, NULL, NULL};
        table = soa->dir_member ? member : directed;
        v = 4u * (unsigned)(soa->dir_definition - SPHNB_DEFINITION_GATHER) |
            (soa->precision == SPHNB_SOA_FLOAT) << 1;
    }
    if (!soa->qmask) return table[v](soa, q, ranges, base, cnt, low_query, pairs);
    if (ranges->filter) return table[v | 1u](soa, q, ranges, base, cnt, low_query, pairs);
    uint32_t found = table[v](soa, q, ranges, base, cnt, low_query, pairs);
    if (!soa->dir_r2) *low_query += found; /* per direction: the kernel added them */
    return found;
}

static const sphnb_kernels avx2_kernels = {"avx2", count_avx2, count_emit_avx2, find_avx2};

const sphnb_kernels *sphnb__cpu_kernels(void)
{
    const char *force = getenv("SPHNB_CPU_KERNEL");
    if (force && strcmp(force, "scalar") == 0) return &scalar_kernels;
    __builtin_cpu_init();
    if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("popcnt")) return &scalar_kernels;
    pthread_once(&left_pack_once, make_left_pack);
    return &avx2_kernels;
}
#else
const sphnb_kernels *sphnb__cpu_kernels(void) { return &scalar_kernels; }
#endif

const sphnb_kernels *sphnb__cpu_scalar_kernels(void) { return &scalar_kernels; }
