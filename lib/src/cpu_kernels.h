/*
 * Distance-test kernels of the CPU backend: one query particle against a
 * contiguous range [b, b + len) of candidates in sorted order.
 *
 * Two precisions, one answer. The neighbour decision is always that of the
 * public header, ((dx*dx + dy*dy) + dz*dz) <= r2 in double without fused
 * multiply-add:
 *   - SPHNB_SOA_DOUBLE: positions kept as doubles, tested exactly so;
 *   - SPHNB_SOA_FLOAT:  positions kept as floats relative to the lower corner
 *     of the bounding box, tested in float; a candidate whose float distance
 *     lies within the rounding band [r2_in, r2_out] of r2 is re-decided in
 *     double from the caller's coordinates. The band bounds the float error
 *     (see sphnb__cpu_choose_precision in cpu_sort.c), so outside it float and double
 *     agree; in a jittered fluid block about 1 candidate in 10^5 is re-decided.
 * Every variant (scalar, AVX2) gives bit-identical results.
 *
 * These are the walk's pair test (cpu_walk.h), and the one place a
 * per-particle radius enters (smoothing.c's level searches), the query's in
 * sphnb_query, the candidate's in an array beside the positions: with
 * soa->slot_r2 the test is d2 <= max(R_q^2, R_k^2), a superset of the
 * pairs; with soa->dir_r2 count() counts each direction against its own
 * end's bound (the mean: both against the pair's M^2), exactly, and
 * count_emit() writes those pairs.
 */
#ifndef SPHNB_CPU_KERNELS_H
#define SPHNB_CPU_KERNELS_H

#include "internal.h"

#include <stddef.h>
#include <stdint.h>

/* A stream of hit masks, 4 bits per 4 candidates, ranges back to back: the
 * count phase records which candidates were neighbours, so the emit phase
 * replays them instead of testing every distance again. */
typedef struct sphnb_bitwriter {
    uint64_t *word;
    uint64_t acc;
    unsigned fill; /* multiple of 4 */
} sphnb_bitwriter;

/* Appends `count` (4 or 8) bits. */
static inline void sphnb__put_bits(sphnb_bitwriter *w, unsigned bits, unsigned count)
{
    w->acc |= (uint64_t)bits << w->fill;
    w->fill += count;
    if (w->fill >= 64) {
        *w->word++ = w->acc;
        w->fill -= 64;
        w->acc = w->fill ? (uint64_t)bits >> (count - w->fill) : 0;
    }
}

static inline void sphnb__flush_bits(sphnb_bitwriter *w)
{
    if (w->fill) *w->word++ = w->acc;
    w->acc = 0;
    w->fill = 0;
}

/* Bits a range of len candidates takes in the stream. */
static inline uint64_t sphnb__mask_bits(size_t len) { return 4 * (((uint64_t)len + 3) / 4); }

typedef enum sphnb_precision { SPHNB_SOA_DOUBLE, SPHNB_SOA_FLOAT } sphnb_precision;

/* Positions in sorted order (structure of arrays), padded with 8 entries. */
typedef struct sphnb_soa {
    sphnb_precision precision;
    const void *x, *y, *z;   /* double[] or float[] */
    const uint32_t *perm;    /* sorted slot -> original index */
    /* float32 input: the caller's coordinates as given, sorted (half the
     * memory of doubles, and as exact); else NULL and xd .. zd below */
    const float *xo, *yo, *zo;
    const double *xd, *yd, *zd; /* the caller's coordinates as doubles, sorted (the
                                  * same arrays as x, y, z for SPHNB_SOA_DOUBLE);
                                  * neither with slot_r2_out, which never
                                  * re-decides */
    double r2;
    float r2_in, r2_out;     /* float band: <= r2_in in, > r2_out out */
    /* point sets / masks, or NULL: per slot, the candidate sets a query
     * looks into and the slot's own set bit as a candidate. Slot a finds b
     * when qmask[a] & cbit[b]. */
    const uint32_t *qmask, *cbit;
    /* Periodic box: axes with fewer than 3 cells ("free": no key field), on
     * which a pair takes the nearest of its three images, and each periodic
     * axis's length L. Free axes come with double precision and the scalar
     * kernels only. */
    unsigned free_axes;
    double box_len[3];
    /* in->candidate_R given (smoothing.c's level searches), or NULL: per
     * slot R_k^2 and, with float positions, a float above R_k^2 + the band.
     * The test is then d2 <= max(the query's, the candidate's): in double
     * exactly, in float against the bounds without re-deciding the band,
     * a superset of the pairs within the larger R that the layer re-decides. */
    const double *slot_r2;
    const float *slot_r2_out;
    /* in->directed_r2 given (smoothing.c's counts), or NULL: per slot the
     * exact bound of its kernel and, with float positions, the floats below
     * and above it by the band; count() then counts per direction (the
     * query a candidate when d2 <= the query's bound under gather, the
     * candidate's under scatter, either under symmetric; the candidate the
     * query likewise), exact, the band re-decided in double; count_emit()
     * writes the pairs either end counts, and find() the candidates within
     * either end's bound (smoothing.c's exact pairs), and the hit masks
     * are those pairs. */
    const double *dir_r2;
    const float *dir_r2_in, *dir_r2_out;
    int dir_definition;
    /* SPHNB_DEFINITION_MEAN: dir_r2 holds each slot's R and dir_r2_in its
     * float; a pair is within M = 0.5 (R_q + R_k) when d2 <= M * M (strict:
     * <), in float outside mean_band of fl(M)^2, in double inside it. */
    float mean_band;
    int dir_strict;
    /* count_emit() writes which kernel holds which (in->directed_member;
     * not the mean) */
    int dir_member;
} sphnb_soa;

/* The caller's coordinates of slot k, as doubles (exact for both types). */
static inline void sphnb__exact_xyz(const sphnb_soa *soa, size_t k, double *x, double *y,
                                    double *z)
{
    if (soa->xo) {
        *x = (double)soa->xo[k];
        *y = (double)soa->yo[k];
        *z = (double)soa->zo[k];
    } else {
        *x = soa->xd[k];
        *y = soa->yd[k];
        *z = soa->zd[k];
    }
}

typedef struct sphnb_query {
    size_t slot;      /* sorted slot of the query particle */
    uint32_t qmask, cbit; /* its roles (point sets / masks only) */
    uint32_t index;   /* its original index */
    double x, y, z;   /* its coordinates as doubles */
    float fx, fy, fz; /* its float coordinates (SPHNB_SOA_FLOAT) */
    /* Periodic box: the image shift k * L per axis of the candidates tested
     * with this query (0 but for a stencil row across a face), so that a
     * pair's exact test is ((x_q - x_j) + sx)^2 + ...; the float
     * coordinates above then carry the shift too. */
    double sx, sy, sz;
    /* its own R^2 and float bound (soa->slot_r2), else soa's r2 / r2_out */
    double r2;
    float r2_out;
    /* its own kernel's bound and band (soa->dir_r2) */
    double dr2;
    float dr2_in, dr2_out;
} sphnb_query;

/* Ranges one query may have: one a stencil row without point sets; with
 * them, the pieces of its rows that can pair with the query (a cell's
 * particles of one set at the least), several a row. At most 32: one bit
 * each in `filter`. */
#define SPHNB_MAX_RANGES 32

/* The candidate ranges of one query: slots [begin[r], end[r]) for r < count,
 * ascending. With point sets / masks, bit r of `filter` is set when range r
 * needs the per-candidate role tests; a range whose pairs with the query are
 * all active in both directions (every candidate is in a set the query looks
 * into and looks into the query's set) is tested as in an unfiltered search. */
typedef struct sphnb_ranges {
    size_t begin[SPHNB_MAX_RANGES], end[SPHNB_MAX_RANGES];
    int count;
    uint32_t filter;
} sphnb_ranges;

typedef struct sphnb_kernels {
    const char *name;
    /* Tests the query against every range. For each neighbour in slot k:
     * cnt[k - base] += 1 and, when `low` is given and the neighbour's
     * original index is below the query's, low[k - base] += 1 (the others
     * add to *low_query: a pair belongs to its lower index). With `bits`,
     * appends the hit masks, range after range. Returns the number of
     * neighbours. With soa->qmask, only active directions count: cnt[k]
     * when k finds the query, the return value when the query finds k, low
     * and the masks when either does, and only in the ranges marked in
     * ranges->filter (the others are all active). With soa->qmask and no
     * `low`, *low_query += the number of active pairs tested (the pair count
     * of a counts-only search, without per-candidate owner counts); with
     * soa->dir_r2, the pairs either end counts (those count_emit writes). cnt and
     * low may be rewritten up to 7 entries past a range with unchanged
     * values: callers pad them. */
    uint32_t (*count)(const sphnb_soa *soa, const sphnb_query *q, const sphnb_ranges *ranges,
                      size_t base, uint32_t *cnt, uint32_t *low, uint32_t *low_query,
                      sphnb_bitwriter *bits);
    /* count() without owner counts or masks that also writes every pair it
     * finds (active in either direction), as (min, max) of the two original
     * indices (soa->dir_member: which kernel holds which, see
     * in->directed_member), candidates in order, at *pairs, and moves *pairs past them:
     * the search and its output in one pass (grid order). It may write up
     * to SPHNB_EMIT_SLACK pairs past the last one, and reads perm in whole
     * groups of 8 past a range (callers pad both). */
    uint32_t (*count_emit)(const sphnb_soa *soa, const sphnb_query *q,
                           const sphnb_ranges *ranges, size_t base, uint32_t *cnt,
                           uint32_t *low_query, uint32_t **pairs);
    /* Writes the offsets k - b of the neighbours in [b, b+len) to hits,
     * ascending (hits holds len + 8 entries); returns their number. */
    size_t (*find)(const sphnb_soa *soa, const sphnb_query *q, size_t b, size_t len,
                   uint32_t *hits);
} sphnb_kernels;

/* Pairs count_emit may write past its last one. */
#define SPHNB_EMIT_SLACK 8

/* The fastest variant this processor runs. SPHNB_CPU_KERNEL=scalar in the
 * environment forces the portable one (tests compare them). */
const sphnb_kernels *sphnb__cpu_kernels(void);
/* The portable variant, whatever the processor (periodic searches in double
 * precision or with free axes: only it applies image shifts to doubles). */
const sphnb_kernels *sphnb__cpu_scalar_kernels(void);

/* Which kernel holds which of the query and slot k (soa->dir_r2), exactly:
 * the pair as count_emit() writes it with soa->dir_member, or 0 when
 * neither holds the other (pair[0], pair[1] then unset). */
int sphnb__member_pair(const sphnb_soa *soa, const sphnb_query *q, size_t k, uint32_t pair[2]);

/* Fills q for the particle in sorted slot `slot`. */
void sphnb__make_query(const sphnb_soa *soa, size_t slot, sphnb_query *q);

#endif
