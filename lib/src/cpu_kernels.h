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
