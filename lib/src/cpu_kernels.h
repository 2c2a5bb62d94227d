/*
 * Distance-test kernels of the CPU backend: one query particle against a
 * contiguous range of candidates in sorted order. Each kernel evaluates the
 * neighbour definition exactly as the public header states it,
 *     ((dx*dx + dy*dy) + dz*dz) <= r2   in double, no fused multiply-add,
 * so every variant (scalar, AVX2) decides every pair identically.
 */
#ifndef SPHNB_CPU_KERNELS_H
#define SPHNB_CPU_KERNELS_H

#include <stddef.h>
#include <stdint.h>

typedef struct sphnb_query {
    double x, y, z, r2;
    uint32_t index; /* original index of the query particle */
} sphnb_query;

/* A stream of 4-bit hit masks, one per block of four candidates: the count
 * phase records which candidates were neighbours, so the emit phase replays
 * them instead of testing every distance again. */
typedef struct sphnb_bitwriter {
    uint64_t *word;
    uint64_t acc;
    unsigned fill;
} sphnb_bitwriter;

static inline void sphnb__put_nibble(sphnb_bitwriter *w, unsigned nibble)
{
    w->acc |= (uint64_t)nibble << w->fill;
    w->fill += 4;
    if (w->fill == 64) {
        *w->word++ = w->acc;
        w->acc = 0;
        w->fill = 0;
    }
}

static inline void sphnb__flush_bits(sphnb_bitwriter *w)
{
    if (w->fill) *w->word++ = w->acc;
    w->acc = 0;
    w->fill = 0;
}

typedef struct sphnb_bitreader {
    const uint64_t *word;
    uint64_t current;
    unsigned left;
} sphnb_bitreader;

static inline unsigned sphnb__get_nibble(sphnb_bitreader *r)
{
    if (!r->left) {
        r->current = *r->word++;
        r->left = 64;
    }
    unsigned v = (unsigned)(r->current & 15u);
    r->current >>= 4;
    r->left -= 4;
    return v;
}

/* Nibbles that a range of len candidates takes in the stream. */
static inline size_t sphnb__nibbles(size_t len) { return (len + 3) / 4; }

typedef struct sphnb_kernels {
    const char *name;
    /* For each neighbour k in [0, len): cnt[k] += 1. Returns their number. */
    uint32_t (*count)(const sphnb_query *q, const double *x, const double *y, const double *z,
                      size_t len, uint32_t *cnt);
    /* As count; in addition, for each neighbour k whose original index
     * perm[k] is below q->index, low[k] += 1, and *low_query is increased by
     * the number of the others (the pair belongs to the lower index). */
    uint32_t (*count_low)(const sphnb_query *q, const double *x, const double *y,
                          const double *z, const uint32_t *perm, size_t len, uint32_t *cnt,
                          uint32_t *low, uint32_t *low_query);
    /* As count, and appends the hit masks of the range to the stream. */
    uint32_t (*count_bits)(const sphnb_query *q, const double *x, const double *y,
                           const double *z, size_t len, uint32_t *cnt, sphnb_bitwriter *bits);
    /* As count_low, and appends the hit masks of the range to the stream. */
    uint32_t (*count_low_bits)(const sphnb_query *q, const double *x, const double *y,
                               const double *z, const uint32_t *perm, size_t len, uint32_t *cnt,
                               uint32_t *low, uint32_t *low_query, sphnb_bitwriter *bits);
    /* Writes the positions k of the neighbours in [0, len) to hits, ascending,
     * and returns their number (hits holds len entries). */
    size_t (*find)(const sphnb_query *q, const double *x, const double *y, const double *z,
                   size_t len, uint32_t *hits);
} sphnb_kernels;

/* The fastest variant this processor runs (chosen once). */
const sphnb_kernels *sphnb__cpu_kernels(void);
/* The portable variant, for tests comparing variants. */
const sphnb_kernels *sphnb__cpu_kernels_scalar(void);

#endif
