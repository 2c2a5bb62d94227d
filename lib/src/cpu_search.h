/*
 * The CPU backend's search state, shared by its phase files:
 *   cpu_grid.c    1. grid   - cell size, cell keys, axis compression
 *   cpu_sort.c    2. sort   - radix sort,
 *                             positions gathered in cell order, precision,
 *                             unique cells
 *   cpu_groups.c  2b. groups - point sets / masks: each cell's runs of one
 *                             set and what they do
 *   cpu_walk.h    the one cell walk (stencil, rows, per-query ranges) that
 *                 every mode below runs
 *   cpu_count.c   3. count  - the walk with the count kernel; one-pass
 *                             count-and-stream for a sink in any order
 *   cpu_emit.c    4. emit   - the walk replaying the hits into staged,
 *                             placed (sorted) or grid-order output
 *   cpu_backend.c the phases in order, and the backend table
 * Nothing here is installed.
 */
#ifndef SPHNB_CPU_SEARCH_H
#define SPHNB_CPU_SEARCH_H

#include "internal.h"
#include "cpu_kernels.h"

#include <string.h>

#define MAX_ROWS 9

/* Slots of one part of a streamed search (a round hands T parts out). */
#define PART_SLOTS 16384

/* ---- grid ---- */

typedef struct grid {
    int dims;          /* number of axes in the key */
    int axis[3];       /* key field f holds cell coordinate of axis[f] (f=0 fastest) */
    int shift[3];      /* bit position of field f */
    int key_bits;
    double h;          /* cell edge */
    int64_t half_rows[MAX_ROWS]; /* rows strictly ahead (count phase) */
    int half_row_count;
    /* Periodic box: per key field, the cells of a periodic field (the box
     * cut into n >= 3 whole cells, coordinates 1 .. n, margins 0 and n + 1
     * empty), 0 for an open one; `wraps` when any field is periodic. The
     * image shift of a field is k * box_len[axis[f]]. */
    int64_t wrap_cells[3];
    int wraps;
} grid;

/* Most cells along a periodic axis: 20 key bits with the margins, so three
 * periodic axes fit a key (wider boxes get wider cells, still exact). */
#define PERIODIC_CELLS_MAX (((int64_t)1 << 20) - 2)

static inline int bits_for(uint64_t max_value)
{
    int b = 0;
    while (b < 64 && (max_value >> b) != 0) b++;
    return b;
}

/* ---- the search state ---- */

/* What the particles of a group (point sets / masks) do: ORs and ANDs of
 * their target sets (qmask) and of their candidate bits (cbit). A query with
 * target sets T and candidate bit m (0 or one bit) can pair with the group
 * when T & candidates or queries & m; all its pairs with the group are
 * active both ways when T & candidates_and and m & queries_and (every
 * particle is a candidate in a set of T and looks into the query's set). */
typedef struct group_roles {
    uint32_t queries, queries_and, candidates, candidates_and;
} group_roles;

typedef struct cpu_search {
    sphnb_context *ctx;
    sphnb_writer *out;  /* where the pairs go */
    const sphnb_search_input *in;
    grid g;
    size_t n;
    double r2;
    int threads;
    /* sorted order */
    uint64_t *keys;     /* per particle, then per sorted slot */
    double origin[3];   /* grid origin */
    uint32_t *perm;     /* sorted slot -> original index */
    void *x, *y, *z;    /* positions in sorted order: see soa.precision */
    double *xd, *yd, *zd; /* float precision: the exact doubles too, for re-decisions */
    float *xo, *yo, *zo;  /* ... or the caller's floats, when every set is float32 */
    double band;          /* float precision: the rounding band of r2 (cpu_sort.c) */
    double *slot_r2;      /* in->candidate_R: per sorted slot R^2 ... */
    float *slot_r2_out;   /* ... and, float precision, above R^2 + band */
    double *dir_r2;       /* in->directed_r2: per sorted slot its bound ... */
    float *dir_r2_in, *dir_r2_out; /* ... and, float precision, the band around it */
    /* point sets / masks (NULL when the search is not filtered), per sorted
     * slot: the sets a query looks into (0: not a query), and its own set
     * bit as a candidate (0: not a candidate). A cell's particles come in
     * groups, one a run of particles of one set (set after set within a
     * cell, as numbered): cell c holds groups cell_group[c] ..
     * cell_group[c + 1], group g the slots group_start[g] ..
     * group_start[g + 1], with what they do in group_role[g]. Over all
     * particles: the AND of qmask, the OR of cbit and whether every one is
     * a candidate: a query whose pairs with every particle are active both
     * ways (a fluid particle when only boundary-boundary is off) sees its
     * rows whole. */
    uint32_t *qmask, *cbit;
    size_t groups;
    uint32_t *cell_group, *group_start;
    group_roles *group_role;
    uint32_t every_queries_and, every_candidate;
    int every_candidates;
    sphnb_soa soa;
    size_t cells;
    uint64_t *cell_key;   /* [cells] */
    uint32_t *cell_start; /* [cells + 1] */
    /* per-thread work: cells [chunk_cell[t], chunk_cell[t+1]) */
    size_t chunk_cell[1025];
    /* count phase */
    int want_low;
    int sorted_output;  /* pairs by i then j (SPHNB_SORTED; else in grid order) */
    uint64_t thread_pairs[1025], pair_total; /* pairs found by each thread, all */
    uint32_t *priv_count, *priv_low; /* per-thread windows, concatenated */
    size_t priv_begin[1025], priv_end[1025], priv_offset[1025], priv_total;
    uint32_t *count_sorted, *low_sorted;
    uint32_t *counts, *low; /* original order */
    /* emit phase */
    int emit_lists, emit_pairs;
    uint64_t *pair_offsets; /* [n+1], original order */
    uint64_t *list_offsets;
    uint32_t *list_indices, *pairs;
    uint64_t *list_cursor, *pair_cursor; /* per window slot: next staging slot */
    uint32_t *slot_count, *slot_low;     /* counts in sorted order */
    uint32_t *rank;                      /* original index -> sorted slot */
    uint32_t *stage_lists, *stage_pairs; /* hits in sorted order */
    uint64_t *stage_list_offsets, *stage_pair_offsets;
    uint32_t *emit_buffers;              /* sort scratch, 2 * emit_buffer_size per thread */
    size_t emit_buffer_size;
    const sphnb_kernels *kernels;
    /* hit-mask streams recorded by the count phase (one per thread) */
    int use_bits;
    uint64_t *bits;
    size_t bits_offset[1025]; /* in words */
    /* a pair sink: pairs handed out in parts, a round of one part a thread */
    int stream;              /* sorted pairs streamed from the staging */
    size_t part_count;
    /* sorted order: parts are particles index_part[k] .. index_part[k + 1] */
    size_t *index_part;
    /* one pass (a sink, any order, no lists): parts are the cells
     * part_cell[k] .. part_cell[k + 1], each counted into a window that ends
     * at fused_window_end[k]; counts gathered in sorted order first */
    size_t *part_cell, *fused_window_end;
    uint32_t *count_sorted_all;
} cpu_search;

typedef struct key_job {
    cpu_search *s;
    double lo[3];
    double inv_h;
    long double inv_h_ld;
    int use_long_double;
    int64_t *coord[3]; /* compression path: per-axis coordinates, or NULL */
    int64_t periodic_cells[3]; /* per axis: cells of a periodic key axis, else 0 */
    double inv_w[3];           /* ... and their inverse width, cells / L */
} key_job;

/* ---- phases, in the order cpu_backend.c runs them ---- */

/* n entries of `size` bytes and 8 more, the 8 zeroed, for the SIMD kernels
 * (cpu_backend.c). */
sphnb_status sphnb__cpu_alloc_padded(sphnb_context *ctx, void **p, size_t n, size_t size,
                                     const char *what);

/* cpu_grid.c: chooses the cell size and key layout (and compresses axes of
 * huge domains), fills `job`; then compute_keys (a parallel job on `job`)
 * writes keys and the identity order. */
sphnb_status sphnb__cpu_build_grid(cpu_search *s, key_job *job, int64_t **coord_storage);
void sphnb__cpu_compute_keys(void *job, int t, int threads);

/* cpu_sort.c */
void sphnb__cpu_choose_precision(cpu_search *s);
/* The float test's rounding band of r2 for pairs within about r, positions
 * of extent M (wraps: moved by image shifts), and that extent of a search. */
double sphnb__cpu_float_band(double M, double r, double r2, int wraps);
double sphnb__cpu_extent(const sphnb_search_input *in);
/* A float above v (0 < v < FLT_MAX): the next one after fl32(v), by its
 * bits, without a libm call per particle. */
static inline float sphnb__float_above(double v)
{
    float f = (float)v;
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    u++;
    memcpy(&f, &u, sizeof f);
    return f;
}
void sphnb__cpu_gather_positions(void *s, int t, int threads);
sphnb_status sphnb__cpu_find_cells(cpu_search *s);

/* cpu_groups.c: cell_group / group_start / group_role and the summaries
 * over all particles (filtered searches only). */
sphnb_status sphnb__cpu_build_groups(cpu_search *s);

/* cpu_count.c */
sphnb_status sphnb__cpu_count_neighbours(cpu_search *s);
sphnb_status sphnb__cpu_count_and_stream(cpu_search *s, int *done);

/* cpu_emit.c */
sphnb_status sphnb__cpu_emit_neighbours(cpu_search *s, uint32_t max_count);

#endif
