/*
 * Short lists of 32-bit indices sorted by a bitonic network in AVX2
 * registers: a particle's neighbour list (tens of entries) is sorted for
 * every sorted list and every row of sorted pairs, and an insertion sort
 * there mispredicts about once an entry (17 % of the CPU time of gather's
 * lists on 1M particles, BENCHMARKS.md). The network does the same
 * compares whatever the data: 15 steps of min / max for 32 entries.
 *
 * Phases of sphnb__sort_small_u32:
 *   pad     - the m entries copied to 8, 16, 32 or 64 slots, the rest
 *             UINT32_MAX (they sort to the end and are not copied back);
 *   network - for each block size s = 2, 4, ..., N and distance d = s / 2,
 *             ..., 1: entry i meets entry i ^ d, the smaller going first
 *             where i & s is 0 (ascending) and last otherwise. Distances of
 *             8 and more pair whole registers; 1, 2 and 4 pair lanes of one
 *             register through a lane permute;
 *   store   - the first m slots back.
 * Where the CPU backend's kernels are not AVX2 (no AVX2, or
 * SPHNB_CPU_KERNEL=scalar) it returns 0 and the caller sorts as before.
 */
#include "cpu_kernels.h"
#include "internal.h"

#include <pthread.h>
#include <string.h>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>

#define AVX2 __attribute__((target("avx2")))
#define ALWAYS_INLINE inline __attribute__((always_inline))

/* One step at distance d < 8 within register v (entries base .. base + 7):
 * lanes whose bit d is set take the larger of the pair, reversed where the
 * entry's block of size s is descending. */
AVX2 static ALWAYS_INLINE __m256i lane_step(__m256i v, int d, int s, int base)
{
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256i partner = _mm256_permutevar8x32_epi32(v, _mm256_xor_si256(lane, _mm256_set1_epi32(d)));
    const __m256i lo = _mm256_min_epu32(v, partner), hi = _mm256_max_epu32(v, partner);
    const __m256i index = _mm256_add_epi32(lane, _mm256_set1_epi32(base));
    const __m256i zero = _mm256_setzero_si256();
    const __m256i upper = _mm256_cmpeq_epi32(_mm256_and_si256(lane, _mm256_set1_epi32(d)), zero);
    const __m256i ascending = _mm256_cmpeq_epi32(_mm256_and_si256(index, _mm256_set1_epi32(s)), zero);
    /* take lo where (bit d clear) == ascending */
    const __m256i take_lo = _mm256_cmpeq_epi32(upper, ascending);
    return _mm256_blendv_epi8(hi, lo, take_lo);
}

/* The network over R registers (8 R entries), R a compile-time constant at
 * each call so that v stays in registers. */
AVX2 static ALWAYS_INLINE void network(__m256i *v, const int R)
{
    for (int s = 2; s <= 8 * R; s *= 2)
        for (int d = s / 2; d >= 1; d /= 2) {
            if (d >= 8) {
                const int dr = d / 8;
                for (int r = 0; r < R; r++) {
                    if (r & dr) continue;
                    const __m256i lo = _mm256_min_epu32(v[r], v[r | dr]),
                                  hi = _mm256_max_epu32(v[r], v[r | dr]);
                    const int ascending = ((8 * r) & s) == 0;
                    v[r] = ascending ? lo : hi;
                    v[r | dr] = ascending ? hi : lo;
                }
            } else {
                for (int r = 0; r < R; r++) v[r] = lane_step(v[r], d, s, 8 * r);
            }
        }
}

AVX2 static ALWAYS_INLINE void sort_registers(uint32_t *slots, const int R)
{
    __m256i v[8];
    for (int r = 0; r < R; r++) v[r] = _mm256_loadu_si256((const __m256i *)(slots + 8 * r));
    network(v, R);
    for (int r = 0; r < R; r++) _mm256_storeu_si256((__m256i *)(slots + 8 * r), v[r]);
}

AVX2 static void sort_avx2(uint32_t *v, size_t m)
{
    uint32_t slots[64];
    const size_t N = m <= 8 ? 8 : m <= 16 ? 16 : m <= 32 ? 32 : 64;
    memcpy(slots, v, m * sizeof *v);
    for (size_t k = m; k < N; k++) slots[k] = UINT32_MAX;
    switch (N) {
    case 8: sort_registers(slots, 1); break;
    case 16: sort_registers(slots, 2); break;
    case 32: sort_registers(slots, 4); break;
    default: sort_registers(slots, 8); break;
    }
    memcpy(v, slots, m * sizeof *v);
}

/* AVX2 where the CPU backend's kernels are (its choice, SPHNB_CPU_KERNEL
 * included), made once: a search sorts many short lists. */
static int use_avx2;
static pthread_once_t use_avx2_once = PTHREAD_ONCE_INIT;

static void decide_avx2(void) { use_avx2 = strcmp(sphnb__cpu_kernels()->name, "avx2") == 0; }

int sphnb__sort_small_u32(uint32_t *v, size_t m)
{
    if (m > SPHNB_SORT_SMALL_MAX) return 0;
    pthread_once(&use_avx2_once, decide_avx2);
    if (!use_avx2) return 0;
    if (m > 1) sort_avx2(v, m);
    return 1;
}
#else
int sphnb__sort_small_u32(uint32_t *v, size_t m)
{
    (void)v;
    (void)m;
    return 0;
}
#endif
