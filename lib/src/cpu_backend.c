/*
 * CPU backend: exact fixed-radius neighbour search on a uniform grid.
 *
 * Phases:
 *   1. grid  - cell edge h >= r, inflated just enough that rounding in the
 *              cell computation can never put two particles within r more
 *              than one cell apart, with its origin a multiple of h so that
 *              cells stay put from one simulation step to the next; axes
 *              along which all particles share one cell layer are dropped (2D
 *              sheets get a 9-cell stencil, lines a 3-cell one); one 64-bit
 *              key per particle packs its integer cell coordinates. When the
 *              domain is too large for 63 key bits the coordinates are
 *              rank-compressed per axis (gaps kept), so memory follows N,
 *              never the domain volume / r^3.
 *   2. sort  - stable radix sort of (key, index), or, when the context still
 *              holds the previous search's order and most particles kept their
 *              cell, a sort of the movers merged into it; positions gathered
 *              into cell order (structure of arrays: floats relative to the box
 *              corner plus the caller's exact coordinates, kept as floats for
 *              float32 input and as doubles otherwise, or doubles only when the
 *              domain is too wide for a float test); unique cells found.
 *              With point sets or masks, each cell's particles are split
 *              into groups, each a run of particles of one set (a cell holds
 *              them set after set), and what each group's particles do
 *              (query, candidate, which sets) is summarised: in effect one
 *              grid a set, on shared cells.
 *   3. count - half stencil: for each cell, the particles after the current
 *              one in the same cell, the +x cell, and the rows of three cells
 *              ahead of it. Three cells along x are contiguous in sorted
 *              order, so each row is one range, found by a moving pointer.
 *              Every pair is tested once, in float with candidates in the
 *              rounding band re-decided in double (see choose_precision), so
 *              the decision is exactly the neighbour definition's; each thread
 *              counts into its own window of counters. With point sets or
 *              masks, a query's rows are cut into the pieces that can form
 *              an active pair with it, group by group: a group none of whose
 *              pairs with the query is active in either direction is never
 *              visited (a boundary query skips the boundary groups of a
 *              mixed cell when boundary-boundary is off), adjacent groups
 *              kept stay one range, and a piece whose pairs are all active
 *              both ways skips the per-candidate role tests; a query active
 *              both ways with every particle (fluid, there) takes the rows
 *              whole.
 *              The hit masks are recorded (1 bit a candidate) when pairs or
 *              lists follow.
 *   4. emit  - only when pairs or lists are asked for, into outputs sized
 *              from the counts (the size is checked before allocating): the
 *              recorded hits are replayed (or, past the mask budget, tested
 *              again) and staged in sorted order into slots reserved per
 *              thread; each particle's segment is then moved to its place in
 *              the output and sorted ascending. With SPHNB_ANY_ORDER the pairs
 *              skip the staging: each thread writes them as it replays, after
 *              the pairs of the threads before it (grid order). With a pair
 *              sink there is no pair array: sorted, a round gives each thread
 *              one part (a range of particles whose segments it places) to
 *              write into its own buffer, and the calling thread hands the
 *              buffers to the sink in order; in any order, without lists,
 *              there is no second pass at all: the count kernel writes each
 *              pair as it finds it (count_and_stream), part by part. (Other
 *              cases build the array, which the front end hands over.)
 *
 * Results are identical for every thread count: work is split by position in
 * the sorted order, counts are integer sums, every segment is sorted, and
 * grid-order pairs follow the cells, whichever thread replays them.
 */
#include "internal.h"
#include "cpu_kernels.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_ROWS 9
#define KEY_BITS_MAX 63

/* ---- grid ---- */

typedef struct grid {
    int dims;          /* number of axes in the key */
    int axis[3];       /* key field f holds cell coordinate of axis[f] (f=0 fastest) */
    int shift[3];      /* bit position of field f */
    int key_bits;
    double h;          /* cell edge */
    int64_t half_rows[MAX_ROWS]; /* rows strictly ahead (count phase) */
    int half_row_count;
} grid;

static int bits_for(uint64_t max_value)
{
    int b = 0;
    while (b < 64 && (max_value >> b) != 0) b++;
    return b;
}

/* Cell size. The computed cell coordinate u = (x - lo) * (1/h) carries a
 * relative error of a few units in the last place of u; h exceeds r by
 * enough that two particles within r always land at most one cell apart
 * (see README "Precision"). For ordinary scenes h = r * (1 + ~1e-9). */
static void choose_cell_size(const sphnb_search_input *in, double *h, int *use_long_double)
{
    double r = in->radius, extent = 0.0;
    for (int a = 0; a < 3; a++) extent = fmax(extent, in->hi[a] - in->lo[a]);
    /* Below r = 2^-511, r*r is subnormal or zero and the definition admits
     * every pair whose squares round down to it: each |dx| up to
     * sqrt(r*r + 2^-1075) (subnormal sums are exact; a square is off by at
     * most half the smallest subnormal). The grid must reach that far. */
    double r2 = r * r;
    if (r2 < DBL_MIN) r = fmax(r, sqrt(r2 + 0x1p-1074) * (1.0 + 0x1p-20));
    /* +2: the grid origin is snapped down to a multiple of h (see build_grid) */
    double cells = extent / r + 2.0; /* may be +Inf for absurd ratios: handled below */
    *use_long_double = !(cells <= 0x1p36);
    double delta = *use_long_double ? 0x1p-30 + 8.0 * fmin(cells, DBL_MAX) * (double)LDBL_EPSILON
                                    : 0x1p-30 + cells * 0x1p-48;
    /* Rounded up to a power of two, so that h (and the grid origin, a multiple
     * of h) stays the same from one step of a simulation to the next. */
    if (!(delta <= 0x1p1000)) delta = 0x1p1000; /* extent / r beyond double range */
    delta = ldexp(1.0, (int)ceil(log2(delta)));
    *h = r * (1.0 + delta);
    /* Cell coordinates must fit int64 whatever extent / r is: u <= 2^58. */
    *h = fmax(*h, extent * 0x1p-58);
    if (!isfinite(*h)) *h = DBL_MAX;
}

static inline int64_t cell_coord_d(double x, double lo, double inv_h)
{
    return (int64_t)((x - lo) * inv_h) + 1; /* >= 1: a margin cell below */
}

static inline int64_t cell_coord_ld(double x, double lo, long double inv_h)
{
    return (int64_t)(((long double)x - (long double)lo) * inv_h) + 1;
}

static void make_rows(grid *g)
{
    g->half_row_count = 0;
    int64_t s1 = g->dims > 1 ? (int64_t)1 << g->shift[1] : 0;
    int64_t s2 = g->dims > 2 ? (int64_t)1 << g->shift[2] : 0;
    int r1 = g->dims > 1 ? 1 : 0, r2 = g->dims > 2 ? 1 : 0;
    for (int d2 = -r2; d2 <= r2; d2++)
        for (int d1 = -r1; d1 <= r1; d1++) {
            int64_t off = d1 * s1 + d2 * s2;
            if (d2 > 0 || (d2 == 0 && d1 > 0)) g->half_rows[g->half_row_count++] = off;
        }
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
    int sorted_output;  /* pairs by i then j (else in grid order, SPHNB_ANY_ORDER) */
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

/* First cell whose key is >= key, starting at `from` (moving pointer). */
static inline size_t advance_to(const uint64_t *cell_key, size_t cells, size_t from, uint64_t key)
{
    while (from < cells && cell_key[from] < key) from++;
    return from;
}

static inline size_t lower_bound(const uint64_t *cell_key, size_t cells, uint64_t key)
{
    return sphnb__lower_bound_u64(cell_key, cells, key);
}

/* Row pointers of one thread: for each stencil row, the first cell at or
 * after the row's low key and the first cell after its high key. */
typedef struct row_cursor {
    size_t first[MAX_ROWS], last[MAX_ROWS];
} row_cursor;

static inline void row_keys(const grid *g, uint64_t key, int64_t off, uint64_t *lo, uint64_t *hi)
{
    uint64_t centre = key + (uint64_t)off;
    if (g->dims == 0) {
        *lo = *hi = centre;
    } else {
        *lo = centre - 1;
        *hi = centre + 1;
    }
}

static void init_cursor(const cpu_search *s, const int64_t *rows, int row_count, size_t cell,
                        row_cursor *cur)
{
    if (cell >= s->cells) cell = s->cells - 1;
    for (int r = 0; r < row_count; r++) {
        uint64_t lo, hi;
        row_keys(&s->g, s->cell_key[cell], rows[r], &lo, &hi);
        cur->first[r] = lower_bound(s->cell_key, s->cells, lo);
        cur->last[r] = lower_bound(s->cell_key, s->cells, hi + 1);
    }
}

/* Moves the cursor to `cell` and returns the sorted-slot range of each row. */
static inline void row_ranges(const cpu_search *s, const int64_t *rows, int row_count,
                              size_t cell, row_cursor *cur, size_t *begin, size_t *end)
{
    for (int r = 0; r < row_count; r++) {
        uint64_t lo, hi;
        row_keys(&s->g, s->cell_key[cell], rows[r], &lo, &hi);
        cur->first[r] = advance_to(s->cell_key, s->cells, cur->first[r], lo);
        cur->last[r] = advance_to(s->cell_key, s->cells, cur->last[r], hi + 1);
        begin[r] = s->cell_start[cur->first[r]];
        end[r] = s->cell_start[cur->last[r]];
    }
}

/* ---- phase 1 + 2: grid and sort ---- */

typedef struct key_job {
    cpu_search *s;
    double lo[3];
    double inv_h;
    long double inv_h_ld;
    int use_long_double;
    int64_t *coord[3]; /* compression path: per-axis coordinates, or NULL */
} key_job;

static void compute_keys(void *arg, int t, int threads)
{
    key_job *job = arg;
    cpu_search *s = job->s;
    const grid *g = &s->g;
    size_t b, e;
    sphnb__split(s->n, threads, t, &b, &e);
    for (size_t i = b; i < e; i++) {
        uint64_t key = 0;
        for (int f = 0; f < g->dims; f++) {
            int a = g->axis[f];
            int64_t c;
            if (job->coord[a])
                c = job->coord[a][i];
            else if (job->use_long_double)
                c = cell_coord_ld(sphnb__coord(s->in, i, a), job->lo[a], job->inv_h_ld);
            else
                c = cell_coord_d(sphnb__coord(s->in, i, a), job->lo[a], job->inv_h);
            key |= (uint64_t)c << g->shift[f];
        }
        s->keys[i] = key;
        s->perm[i] = (uint32_t)i;
    }
}

static void compute_axis_coords(void *arg, int t, int threads)
{
    key_job *job = arg;
    cpu_search *s = job->s;
    size_t b, e;
    sphnb__split(s->n, threads, t, &b, &e);
    for (int a = 0; a < 3; a++) {
        if (!job->coord[a]) continue;
        for (size_t i = b; i < e; i++)
            job->coord[a][i] = job->use_long_double
                                   ? cell_coord_ld(sphnb__coord(s->in, i, a), job->lo[a],
                                                   job->inv_h_ld)
                                   : cell_coord_d(sphnb__coord(s->in, i, a), job->lo[a],
                                                  job->inv_h);
    }
}

/* Replaces the coordinates of one axis by ranks 1, 2, ... in which cells
 * that were adjacent stay adjacent and any gap becomes a gap of one empty
 * cell: neighbour relations are kept, the range shrinks to <= 2N. */
static sphnb_status compress_axis(cpu_search *s, int64_t *coord, uint64_t max_coord,
                                  int64_t *max_rank)
{
    sphnb_context *ctx = s->ctx;
    uint64_t *k = NULL, *k2 = NULL;
    uint32_t *v = NULL, *v2 = NULL;
    sphnb_status st = SPHNB_ALLOC(ctx, k, s->n, "axis compression keys");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, k2, s->n, "axis compression keys");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, v, s->n, "axis compression indices");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, v2, s->n, "axis compression indices");
    if (st == SPHNB_OK) {
        for (size_t i = 0; i < s->n; i++) {
            k[i] = (uint64_t)coord[i];
            v[i] = (uint32_t)i;
        }
        sphnb__radix_sort(&k, &v, &k2, &v2, s->n, bits_for(max_coord), s->threads);
        int64_t rank = 0;
        uint64_t prev = 0;
        for (size_t i = 0; i < s->n; i++) {
            if (i == 0)
                rank = 1;
            else if (k[i] != prev)
                rank += (k[i] - prev == 1) ? 1 : 2;
            prev = k[i];
            coord[v[i]] = rank;
        }
        *max_rank = rank;
    }
    sphnb__free(ctx, k);
    sphnb__free(ctx, k2);
    sphnb__free(ctx, v);
    sphnb__free(ctx, v2);
    return st;
}

static sphnb_status build_grid(cpu_search *s, key_job *job, int64_t **coord_storage)
{
    const sphnb_search_input *in = s->in;
    grid *g = &s->g;
    int use_ld;
    choose_cell_size(in, &g->h, &use_ld);
    job->s = s;
    job->use_long_double = use_ld;
    job->inv_h = 1.0 / g->h;
    job->inv_h_ld = 1.0L / (long double)g->h;
    /* Largest cell coordinate per axis: the map is monotone, so it is that of hi. */
    uint64_t max_c[3];
    for (int a = 0; a < 3; a++) {
        /* The box corner (not a multiple of h from 0: that keeps the cells of
         * lattice-like data clear of the lattice planes; cells cut through
         * them cost twice the emit time measured on a jittered block). */
        double origin = in->lo[a];
        job->lo[a] = origin;
        job->coord[a] = NULL;
        max_c[a] = (uint64_t)(use_ld ? cell_coord_ld(in->hi[a], origin, job->inv_h_ld)
                                     : cell_coord_d(in->hi[a], origin, job->inv_h));
    }
    /* Axes along which everything lies in one cell layer carry no key bits.
     * The others keep their natural order (x fastest): an order chosen from
     * the extents could flip between steps. */
    const int order[3] = {0, 1, 2};
    g->dims = 0;
    for (int i = 0; i < 3; i++)
        if (max_c[order[i]] > 1) g->axis[g->dims++] = order[i];
    int total = 0;
    for (int f = 0; f < g->dims; f++) total += bits_for(max_c[g->axis[f]] + 1);

    if (total > KEY_BITS_MAX) {
        /* Sparse over a huge domain: compress each axis to ranks. */
        int64_t max_rank[3] = {0, 0, 0};
        for (int f = 0; f < g->dims; f++) {
            int a = g->axis[f];
            FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, coord_storage[a], s->n, "cell coordinates"));
            job->coord[a] = coord_storage[a];
        }
        int used = s->threads;
        sphnb__parallel(&used, compute_axis_coords, job);
        for (int f = 0; f < g->dims; f++) {
            int a = g->axis[f];
            FORWARD_IF_ERROR(compress_axis(s, job->coord[a], max_c[a] + 1, &max_rank[a]));
        }
        /* Still too wide (millions of distinct layers on every axis): merge
         * neighbouring layers pairwise, which keeps adjacency. */
        for (;;) {
            total = 0;
            for (int f = 0; f < g->dims; f++) total += bits_for((uint64_t)max_rank[g->axis[f]] + 1);
            if (total <= KEY_BITS_MAX) break;
            int widest = g->axis[0];
            for (int f = 1; f < g->dims; f++)
                if (max_rank[g->axis[f]] > max_rank[widest]) widest = g->axis[f];
            for (size_t i = 0; i < s->n; i++)
                job->coord[widest][i] = ((job->coord[widest][i] - 1) >> 1) + 1;
            max_rank[widest] = ((max_rank[widest] - 1) >> 1) + 1;
        }
        for (int f = 0; f < g->dims; f++) max_c[g->axis[f]] = (uint64_t)max_rank[g->axis[f]];
    }
    int shift = 0;
    for (int f = 0; f < g->dims; f++) {
        g->shift[f] = shift;
        shift += bits_for(max_c[g->axis[f]] + 1);
    }
    g->key_bits = shift;
    make_rows(g);
    return SPHNB_OK;
}

static void gather_positions(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->n, threads, t, &b, &e);
    if (s->qmask) {
        const sphnb_search_input *in = s->in;
        for (size_t k = b; k < e; k++) {
            size_t i = s->perm[k];
            int set = in->set_count > 1 ? sphnb__set_of(in, i) : 0;
            const uint8_t *mask = in->sets[set].mask;
            unsigned role = mask ? mask[i - in->set_offset[set]] : 3u;
            s->qmask[k] = (role & SPHNB_MASK_QUERY) ? in->active_row[set] : 0u;
            s->cbit[k] = (role & SPHNB_MASK_CANDIDATE) ? 1u << set : 0u;
        }
    }
    if (s->soa.precision == SPHNB_SOA_DOUBLE) {
        double *x = s->x, *y = s->y, *z = s->z;
        for (size_t k = b; k < e; k++) {
            size_t i = s->perm[k];
            x[k] = sphnb__coord(s->in, i, 0);
            y[k] = sphnb__coord(s->in, i, 1);
            z[k] = sphnb__coord(s->in, i, 2);
        }
    } else {
        float *x = s->x, *y = s->y, *z = s->z;
        const double *lo = s->in->lo;
        for (size_t k = b; k < e; k++) {
            size_t i = s->perm[k];
            double dx = sphnb__coord(s->in, i, 0), dy = sphnb__coord(s->in, i, 1),
                   dz = sphnb__coord(s->in, i, 2);
            if (s->xo) { /* float32 input: exactly the caller's floats */
                s->xo[k] = (float)dx;
                s->yo[k] = (float)dy;
                s->zo[k] = (float)dz;
            } else {
                s->xd[k] = dx;
                s->yd[k] = dy;
                s->zd[k] = dz;
            }
            x[k] = (float)(dx - lo[0]);
            y[k] = (float)(dy - lo[1]);
            z[k] = (float)(dz - lo[2]);
        }
    }
}

/* Original indices [lo, hi) of the set holding original index i: a slot's
 * set is tested against the last one's with two comparisons. */
static inline void set_bounds(const sphnb_search_input *in, size_t i, size_t *lo, size_t *hi)
{
    int set = in->set_count > 1 ? sphnb__set_of(in, i) : 0;
    *lo = in->set_offset[set];
    *hi = in->set_offset[set + 1];
}

/* Groups of each cell (point sets / masks), first counted: cell_group[c + 1]
 * = the number of runs of one set in cell c (made offsets afterwards). */
static void count_groups(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->cells, threads, t, &b, &e);
    for (size_t c = b; c < e; c++) {
        uint32_t runs = 1;
        if (s->in->set_count > 1) {
            size_t lo, hi;
            set_bounds(s->in, s->perm[s->cell_start[c]], &lo, &hi);
            for (size_t k = s->cell_start[c] + 1; k < s->cell_start[c + 1]; k++) {
                size_t i = s->perm[k];
                if (i >= lo && i < hi) continue;
                runs++;
                set_bounds(s->in, i, &lo, &hi);
            }
        }
        s->cell_group[c + 1] = runs;
    }
}

/* ... then summarised: where each starts and what its particles do. */
static inline void summarise_group(const cpu_search *s, size_t b, size_t e, group_roles *roles)
{
    group_roles r = {0u, ~0u, 0u, ~0u};
    for (size_t k = b; k < e; k++) {
        r.queries |= s->qmask[k];
        r.queries_and &= s->qmask[k];
        r.candidates |= s->cbit[k];
        r.candidates_and &= s->cbit[k];
    }
    *roles = r;
}

static void summarise_groups(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->cells, threads, t, &b, &e);
    for (size_t c = b; c < e; c++) {
        size_t g = s->cell_group[c], k = s->cell_start[c], end = s->cell_start[c + 1];
        if (s->cell_group[c + 1] - g == 1) { /* one set: the whole cell */
            s->group_start[g] = (uint32_t)k;
            summarise_group(s, k, end, &s->group_role[g]);
            continue;
        }
        while (k < end) {
            size_t lo, hi, from = k;
            set_bounds(s->in, s->perm[k], &lo, &hi);
            while (k < end && s->perm[k] >= lo && s->perm[k] < hi) k++;
            s->group_start[g] = (uint32_t)from;
            summarise_group(s, from, k, &s->group_role[g++]);
        }
    }
}

/* Float positions with a rounding band, or doubles.
 *
 * Stored floats are fl32(x - lo), off from the true offsets by at most
 * ex = M * 2^-24 (M: largest extent; doubled below for margin). For a pair
 * that matters (|dx| <= r' ~ r), the float difference is off by at most
 * e = 2 ex + r' 2^-24, each square by (2 r' + e) e + (r' + e)^2 2^-24, and the
 * two sums add at most 3 r'^2 2^-23 more. The band B is twice the total.
 * Float distance <= r2 - B then implies the double one is <= r2, > r2 + B
 * that it is > r2; in between, the kernel decides in double. Floats are
 * used while B stays under 1% of r2 (extent up to ~2000 r) and r2 is well
 * inside float range; otherwise the kernels test doubles directly. */
static void choose_precision(cpu_search *s)
{
    const sphnb_search_input *in = s->in;
    double r = in->radius, M = 0.0;
    for (int a = 0; a < 3; a++) M = fmax(M, in->hi[a] - in->lo[a]);
    double ex = 2.0 * M * 0x1p-24;
    double rp = r * 1.01 + 2.0 * ex;
    double e = 2.0 * ex + rp * 0x1p-24;
    double per_axis = (2.0 * rp + e) * e + (rp + e) * (rp + e) * 0x1p-24;
    double band = 2.0 * (3.0 * per_axis + 3.0 * rp * rp * 0x1p-23 + s->r2 * 0x1p-40);
    s->soa.r2 = s->r2;
    s->soa.precision = SPHNB_SOA_DOUBLE;
    /* SPHNB_CPU_PRECISION=double: test in double throughout (tests compare). */
    const char *precision = getenv("SPHNB_CPU_PRECISION");
    if (precision && strcmp(precision, "double") == 0) return;
    if (!(band <= 0.01 * s->r2) || !(s->r2 >= 0x1p-100 && s->r2 <= 0x1p100) || !(M <= 0x1p60))
        return;
    s->soa.precision = SPHNB_SOA_FLOAT;
    s->soa.r2_in = nextafterf((float)(s->r2 - band), 0.0f);
    s->soa.r2_out = nextafterf((float)(s->r2 + band), INFINITY);
#if SPHNB_INEXACT_SWITCHES
    /* Benchmarks only (BENCHMARKS.md, "time against error"): a plain float
     * test without the band, to measure what exactness costs. Not exact:
     * only in builds configured with -DSPHNB_INEXACT_SWITCHES=ON. */
    const char *band_env = getenv("SPHNB_CPU_BAND");
    if (band_env && strcmp(band_env, "off") == 0) s->soa.r2_in = s->soa.r2_out = (float)s->r2;
#endif
}

static sphnb_status find_cells(cpu_search *s)
{
    size_t cells = 0;
    for (size_t k = 0; k < s->n; k++) cells += (k == 0 || s->keys[k] != s->keys[k - 1]);
    s->cells = cells;
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->cell_key, cells, "cell keys"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->cell_start, cells + 1, "cell starts"));
    size_t c = 0;
    for (size_t k = 0; k < s->n; k++)
        if (k == 0 || s->keys[k] != s->keys[k - 1]) {
            s->cell_key[c] = s->keys[k];
            s->cell_start[c] = (uint32_t)k;
            c++;
        }
    s->cell_start[cells] = (uint32_t)s->n;
    /* Split the cells between threads by particle count. */
    for (int t = 0; t <= s->threads; t++) {
        size_t target = (size_t)((unsigned long long)s->n * (unsigned)t / (unsigned)s->threads);
        size_t lo = 0, hi = cells;
        while (lo < hi) { /* first cell starting at or after target */
            size_t mid = lo + (hi - lo) / 2;
            if (s->cell_start[mid] < target)
                lo = mid + 1;
            else
                hi = mid;
        }
        s->chunk_cell[t] = t == s->threads ? cells : lo;
    }
    return SPHNB_OK;
}

/* ---- phase 3: count (half stencil) ---- */

/* Each thread owns a window of sorted slots, [priv_begin, priv_end): its
 * first particle to the end of the furthest row ahead of its last cell. It
 * counts into its own window, so no two threads write one counter; the
 * windows are summed afterwards. */

typedef struct half_rows {
    row_cursor own, ahead;
    size_t own_end, begin[MAX_ROWS], end[MAX_ROWS];
    /* With point sets / masks, the rows as queries of one role see them,
     * worked out from the group summaries for the first query of the cell
     * with these roles and kept for the next ones (a cell's particles are
     * grouped by set): the pieces of the own row (from the start of the
     * query's cell) and of the rows ahead that can form an active pair with
     * such a query, ascending, with in `filter` those that still hold a
     * pair inactive in some direction. */
    size_t cell; /* the query cell */
    int roles_known;
    uint32_t roles_targets, roles_mine;
    sphnb_ranges role;
} half_rows;

static void half_rows_init(const cpu_search *s, size_t cell, half_rows *h)
{
    static const int64_t own_row[1] = {0};
    init_cursor(s, own_row, 1, cell, &h->own);
    init_cursor(s, s->g.half_rows, s->g.half_row_count, cell, &h->ahead);
}

static void half_rows_at(const cpu_search *s, size_t cell, half_rows *h)
{
    static const int64_t own_row[1] = {0};
    size_t own_begin;
    row_ranges(s, own_row, 1, cell, &h->own, &own_begin, &h->own_end);
    row_ranges(s, s->g.half_rows, s->g.half_row_count, cell, &h->ahead, h->begin, h->end);
    h->cell = cell;
    h->roles_known = 0;
}

/* Fills h's role view for queries with target sets `targets` and candidate
 * bit `mine` (one bit or 0). Each row's cells are walked group by group: a
 * group goes when no pair of it with such a query is active in either
 * direction (neither does the query look into one of its candidates' sets,
 * nor one of its queries into the query's set); runs of the others become
 * pieces, so a row that keeps all its groups stays one range.
 * A piece is marked in `filter` unless all its pairs with the query are
 * active both ways. A row has at most a share of SPHNB_MAX_RANGES: past it
 * (many sets), its last piece is extended over the gap to the next group
 * kept and marked, which only adds candidates that the role tests reject. */
static void role_view(const cpu_search *s, half_rows *h, uint32_t targets, uint32_t mine)
{
    const size_t cell = h->cell;
    const int rows = s->g.half_row_count + 1;
    const int share = SPHNB_MAX_RANGES / rows;
    const uint32_t *start = s->group_start;
    const group_roles *role = s->group_role;
    sphnb_ranges *v = &h->role;
    h->roles_known = 1;
    h->roles_targets = targets;
    h->roles_mine = mine;
    int count = 0;
    uint32_t filter = 0;
    for (int r = 0; r < rows; r++) {
        size_t first = r ? h->ahead.first[r - 1] : cell, last = r ? h->ahead.last[r - 1] : h->own.last[0];
        const size_t g_end = s->cell_group[last];
        const int row_first = count;
        int open = 0; /* the last piece reaches the group before g */
        for (size_t g = s->cell_group[first]; g < g_end; g++) {
            const group_roles gr = role[g];
            if (!(targets & gr.candidates) && !(gr.queries & mine)) {
                if (open) v->end[count - 1] = start[g];
                open = 0;
                continue;
            }
            uint32_t marked = !((targets & gr.candidates_and) && (mine & gr.queries_and));
            if (!open) {
                open = 1;
                if (count - row_first < share)
                    v->begin[count++] = start[g];
                else /* row full: its last piece reaches over the gap */
                    marked = 1;
            }
            filter |= marked << (count - 1);
        }
        if (open) v->end[count - 1] = s->cell_start[last];
    }
    v->count = count;
    v->filter = filter;
}

/* The candidate ranges of the query in slot a (in cell h->cell): the rest of
 * its own row and the rows ahead. With point sets or masks, the pieces of
 * the rows that can form an active pair with a (role_view): a group of
 * boundary particles for a boundary query when boundary-boundary is off
 * goes, whether a whole row or part of a cell; a piece whose pairs with a
 * are all active in both directions is not marked in ranges->filter: the
 * kernels test it without per-candidate role tests. Count, measure and emit
 * all call this, so they agree on what was tested. */
static inline void whole_rows(const cpu_search *s, const half_rows *h, size_t a,
                              sphnb_ranges *ranges)
{
    int count = 0;
    for (int r = -1; r < s->g.half_row_count; r++) {
        size_t b = r < 0 ? a + 1 : h->begin[r], e = r < 0 ? h->own_end : h->end[r];
        if (b >= e) continue;
        ranges->begin[count] = b;
        ranges->end[count++] = e;
    }
    ranges->count = count;
}

static inline void query_ranges(const cpu_search *s, half_rows *h, size_t a,
                                sphnb_ranges *ranges)
{
    ranges->count = 0;
    ranges->filter = 0;
    if (!s->qmask) {
        whole_rows(s, h, a, ranges);
        return;
    }
    uint32_t targets = s->qmask[a], mine = s->cbit[a];
    if ((mine & s->every_queries_and) && s->every_candidates && !(s->every_candidate & ~targets)) {
        whole_rows(s, h, a, ranges); /* every pair active both ways */
        return;
    }
    if (!targets && !mine) return; /* neither query nor candidate */
    if (!h->roles_known || h->roles_targets != targets || h->roles_mine != mine)
        role_view(s, h, targets, mine);
    const sphnb_ranges *v = &h->role;
    int p = 0;
    while (p < v->count && v->end[p] <= a + 1) p++; /* before a, in its own cell */
    if (p == v->count) return;
    ranges->begin[0] = v->begin[p] > a + 1 ? v->begin[p] : a + 1;
    ranges->end[0] = v->end[p];
    for (int k = p + 1; k < v->count; k++) {
        ranges->begin[k - p] = v->begin[k];
        ranges->end[k - p] = v->end[k];
    }
    ranges->count = v->count - p;
    ranges->filter = v->filter >> p;
}

static void count_chunk(void *arg, int t, int threads)
{
    (void)threads;
    cpu_search *s = arg;
    size_t c0 = s->chunk_cell[t], c1 = s->chunk_cell[t + 1];
    s->thread_pairs[t] = 0;
    if (c0 >= c1) return;
    const sphnb_kernels *K = s->kernels;
    const size_t base = s->priv_begin[t];
    uint32_t *cnt = s->priv_count + s->priv_offset[t];
    uint32_t *low = s->want_low ? s->priv_low + s->priv_offset[t] : NULL;
    sphnb_bitwriter writer = {s->use_bits ? s->bits + s->bits_offset[t] : NULL, 0, 0};
    sphnb_bitwriter *bits = s->use_bits ? &writer : NULL;
    uint64_t pairs = 0;
    half_rows h;
    half_rows_init(s, c0, &h);
    for (size_t c = c0; c < c1; c++) {
        half_rows_at(s, c, &h);
        for (size_t a = s->cell_start[c]; a < s->cell_start[c + 1]; a++) {
            sphnb_query q;
            sphnb__make_query(&s->soa, a, &q);
            uint32_t low_a = 0;
            sphnb_ranges ranges;
            query_ranges(s, &h, a, &ranges);
            uint32_t found = K->count(&s->soa, &q, &ranges, base, cnt, low, &low_a, bits);
            cnt[a - base] += found;
            if (low)
                low[a - base] += low_a; /* the pairs are counted by owner instead */
            else
                pairs += s->qmask ? low_a : found; /* filtered: the active pairs tested */
        }
    }
    s->thread_pairs[t] = pairs;
    if (bits) sphnb__flush_bits(bits);
}

/* Bits of hit masks the count phase of thread t will record (in words). */
static void measure_bits(void *arg, int t, int threads)
{
    (void)threads;
    cpu_search *s = arg;
    size_t c0 = s->chunk_cell[t], c1 = s->chunk_cell[t + 1];
    uint64_t nbits = 0;
    if (c0 < c1) {
        half_rows h;
        half_rows_init(s, c0, &h);
        for (size_t c = c0; c < c1; c++) {
            half_rows_at(s, c, &h);
            for (size_t a = s->cell_start[c]; a < s->cell_start[c + 1]; a++) {
                sphnb_ranges ranges;
                query_ranges(s, &h, a, &ranges);
                for (int r = 0; r < ranges.count; r++)
                    nbits += sphnb__mask_bits(ranges.end[r] - ranges.begin[r]);
            }
        }
    }
    s->bits_offset[t + 1] = (size_t)((nbits + 63) / 64); /* words; made offsets later */
}

/* Sums the windows into counts / low, in original order, and (when output
 * follows) in sorted order, with the inverse of the sort permutation. */
static void reduce_counts(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->n, threads, t, &b, &e);
    for (size_t k = b; k < e; k++) {
        uint32_t c = 0, l = 0;
        for (int w = 0; w < s->threads; w++) {
            if (k < s->priv_begin[w] || k >= s->priv_end[w]) continue;
            size_t at = s->priv_offset[w] + (k - s->priv_begin[w]);
            c += s->priv_count[at];
            if (s->want_low) l += s->priv_low[at];
        }
        uint32_t i = s->perm[k];
        s->counts[i] = c;
        if (s->low) s->low[i] = l;
        if (s->slot_count) s->slot_count[k] = c;
        if (s->slot_low) s->slot_low[k] = l;
        if (s->rank) s->rank[i] = (uint32_t)k;
    }
}

/* Bits [pos, pos + count) of the stream, count in 1..64. */
static inline uint64_t take_bits(const uint64_t *stream, uint64_t pos, uint64_t count)
{
    size_t w = (size_t)(pos >> 6);
    unsigned shift = (unsigned)(pos & 63);
    uint64_t v = stream[w] >> shift;
    if (shift && shift + count > 64) v |= stream[w + 1] << (64 - shift);
    return count == 64 ? v : v & ((UINT64_C(1) << count) - 1);
}

/* Slots of one part of a streamed search (a round hands T parts out). */
#define PART_SLOTS 16384
/* ... and at most this many pairs a part of the sorted output (dense
 * clusters), so a sink's buffers stay small whatever the data. */
#define PART_PAIRS ((uint64_t)1 << 20)
static sphnb_status count_neighbours(cpu_search *s)
{
    sphnb_context *ctx = s->ctx;
    size_t total = 0;
    for (int t = 0; t < s->threads; t++) {
        size_t c0 = s->chunk_cell[t], c1 = s->chunk_cell[t + 1];
        s->priv_offset[t] = total;
        if (c0 >= c1) {
            s->priv_begin[t] = s->priv_end[t] = 0;
            continue;
        }
        uint64_t last_key = s->cell_key[c1 - 1], reach = last_key + (s->g.dims ? 1 : 0);
        for (int r = 0; r < s->g.half_row_count; r++) {
            uint64_t lo, hi;
            row_keys(&s->g, last_key, s->g.half_rows[r], &lo, &hi);
            if (hi > reach) reach = hi;
        }
        s->priv_begin[t] = s->cell_start[c0];
        s->priv_end[t] = s->cell_start[lower_bound(s->cell_key, s->cells, reach + 1)];
        /* +8: the SIMD kernels may rewrite up to 7 counters past a range */
        total += s->priv_end[t] - s->priv_begin[t] + 8;
    }
    s->priv_total = total;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->priv_count, total, "per-thread counts"));
    memset(s->priv_count, 0, total * sizeof *s->priv_count);
    if (s->want_low) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->priv_low, total, "per-thread pair counts"));
        memset(s->priv_low, 0, total * sizeof *s->priv_low);
    }
    int used = s->threads;
    if (s->use_bits) {
        /* Record hit masks for the emit phase when they fit a modest budget
         * (~15 MB for 1M particles of a fluid block); dense clusters, where
         * the candidates grow as N^2, test twice instead. */
        sphnb__parallel(&used, measure_bits, s);
        s->bits_offset[0] = 0;
        for (int t = 0; t < s->threads; t++) s->bits_offset[t + 1] += s->bits_offset[t];
        size_t words = s->bits_offset[s->threads];
        s->use_bits = words <= (size_t)8 << 20 || words <= 4 * s->n;
        if (s->use_bits) FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->bits, words + 1, "hit masks"));
    }
    sphnb__parallel(&used, count_chunk, s);
    s->pair_total = 0; /* with pair owners counted: their sum, below */
    for (int t = 0; t < s->threads; t++) s->pair_total += s->thread_pairs[t];
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->counts, s->n, "counts"));
    if (s->want_low) { /* sorted pairs: owner counts per particle */
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->low, s->n, "pair counts"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->slot_low, s->n, "sorted pair counts"));
    }
    if (s->in->what & SPHNB_LISTS)
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->slot_count, s->n, "sorted counts"));
    if ((s->in->what & SPHNB_LISTS) || s->want_low)
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->rank, s->n, "inverse sort order"));
    used = s->n < 65536 ? 1 : s->threads;
    sphnb__parallel(&used, reduce_counts, s);
    if (s->low)
        for (size_t i = 0; i < s->n; i++) s->pair_total += s->low[i];
    return SPHNB_OK;
}

#define HIT_BLOCK 1024

/* ---- phase 4: emit ----
 *
 * Hits are first written in sorted order: slot k's list (and its pairs, the
 * neighbours with a higher original index) is a segment of a staging array,
 * so the writes of the replay land near each other. Each thread writes only
 * the sub-range of a segment reserved for it from its window's counts: no
 * two threads touch one entry. A last pass walks the particles in original
 * order, moves each segment to its place in the output and sorts it, which
 * makes the result independent of the thread count. */

static void make_cursors(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->n, threads, t, &b, &e);
    for (size_t k = b; k < e; k++) {
        uint64_t list_at = s->emit_lists ? s->stage_list_offsets[k] : 0;
        uint64_t pair_at = s->pair_cursor ? s->stage_pair_offsets[k] : 0;
        for (int w = 0; w < s->threads; w++) {
            if (k < s->priv_begin[w] || k >= s->priv_end[w]) continue;
            size_t at = s->priv_offset[w] + (k - s->priv_begin[w]);
            if (s->emit_lists) {
                s->list_cursor[at] = list_at;
                list_at += s->priv_count[at];
            }
            if (s->pair_cursor) {
                s->pair_cursor[at] = pair_at;
                pair_at += s->priv_low[at];
            }
        }
    }
}

/* Cursors of one query while its hits are staged: its own list / pair
 * cursors live in registers (they are bumped on most hits), the
 * candidates' in the window. */
typedef struct stage_cursor {
    uint64_t *lc, *pc;   /* window cursors, or NULL when not emitted */
    size_t base;
    uint64_t own_l, own_p; /* the query's, while it is the query */
    uint32_t *grid_out;  /* pairs in grid order: the next pair's place, else NULL */
} stage_cursor;

static inline void stage_hit(const cpu_search *s, stage_cursor *c, size_t a, uint32_t pa,
                             size_t j)
{
    uint32_t pj = s->perm[j];
    int a_to_j = 1, j_to_a = 1;
    if (s->qmask) { /* point sets / masks: which directions are active */
        a_to_j = (s->qmask[a] & s->cbit[j]) != 0;
        j_to_a = (s->qmask[j] & s->cbit[a]) != 0;
        if (!a_to_j && !j_to_a) return;
    }
    if (c->lc) {
        if (a_to_j) s->stage_lists[c->own_l++] = pj;
        if (j_to_a) s->stage_lists[c->lc[j - c->base]++] = pa;
    }
    if (c->grid_out) { /* in the order found: no staging, no sorting */
        c->grid_out[0] = pa < pj ? pa : pj;
        c->grid_out[1] = pa < pj ? pj : pa;
        c->grid_out += 2;
    }
    if (c->pc) {
        if (pa < pj) /* the pair belongs to its lower original index */
            s->stage_pairs[c->own_p++] = pj;
        else
            s->stage_pairs[c->pc[j - c->base]++] = pa;
    }
}

/* Thread t's emission: replays the hit masks it recorded when counting, or,
 * when they did not fit the budget, tests the distances again. */
static void emit_cells(const cpu_search *s, size_t c0, size_t c1, const uint64_t *stream,
                       stage_cursor *cur)
{
    uint64_t pos = 0; /* bit position in the stream */
    const sphnb_kernels *K = s->kernels;
    const size_t base = cur->base;
    uint32_t hits[HIT_BLOCK + 8];
    half_rows h;
    half_rows_init(s, c0, &h);
    for (size_t c = c0; c < c1; c++) {
        half_rows_at(s, c, &h);
        for (size_t a = s->cell_start[c]; a < s->cell_start[c + 1]; a++) {
            sphnb_query q;
            if (!stream) sphnb__make_query(&s->soa, a, &q);
            const uint32_t pa = s->perm[a];
            if (cur->lc) cur->own_l = cur->lc[a - base];
            if (cur->pc) cur->own_p = cur->pc[a - base];
            sphnb_ranges ranges;
            query_ranges(s, &h, a, &ranges);
            for (int r = 0; r < ranges.count; r++) {
                size_t b = ranges.begin[r], e = ranges.end[r];
                if (stream) { /* a range's masks are contiguous bits: a word at a time */
                    const uint64_t span = sphnb__mask_bits(e - b);
                    for (uint64_t off = 0; off < span; off += 64) {
                        uint64_t word = take_bits(stream, pos + off, span - off < 64 ? span - off : 64);
                        while (word) {
                            size_t j = b + (size_t)(off + (uint64_t)__builtin_ctzll(word));
                            word &= word - 1;
                            stage_hit(s, cur, a, pa, j);
                        }
                    }
                    pos += span;
                    continue;
                }
                for (; b < e; b += HIT_BLOCK) {
                    size_t len = e - b < HIT_BLOCK ? e - b : HIT_BLOCK;
                    size_t found = K->find(&s->soa, &q, b, len, hits);
                    for (size_t k = 0; k < found; k++) stage_hit(s, cur, a, pa, b + hits[k]);
                }
            }
            if (cur->lc) cur->lc[a - base] = cur->own_l;
            if (cur->pc) cur->pc[a - base] = cur->own_p;
        }
    }
}

static void emit_chunk(void *arg, int t, int threads)
{
    (void)threads;
    cpu_search *s = arg;
    size_t c0 = s->chunk_cell[t], c1 = s->chunk_cell[t + 1];
    if (c0 >= c1) return;
    stage_cursor cur = {s->emit_lists ? s->list_cursor + s->priv_offset[t] : NULL,
                        s->pair_cursor ? s->pair_cursor + s->priv_offset[t] : NULL,
                        s->priv_begin[t], 0, 0, NULL};
    if (s->emit_pairs && !s->sorted_output) {
        uint64_t first = 0; /* this thread's pairs follow those of the threads before */
        for (int w = 0; w < t; w++) first += s->thread_pairs[w];
        cur.grid_out = s->pairs + 2 * first;
    }
    emit_cells(s, c0, c1, s->use_bits ? s->bits + s->bits_offset[t] : NULL, &cur);
}

/* Moves the staged segments of particles [b, e) to their place in the
 * output, sorted; their pairs go to `pairs_out`, which holds pair
 * pairs_first on. */
static void place_range(const cpu_search *s, int t, size_t b, size_t e, uint32_t *pairs_out,
                        uint64_t pairs_first)
{
    uint32_t *scratch = s->emit_buffers + (size_t)t * 2 * s->emit_buffer_size;
    for (size_t i = b; i < e; i++) {
        size_t k = s->rank[i];
        if (s->emit_lists) {
            uint32_t *dst = s->list_indices + s->list_offsets[i];
            size_t m = (size_t)(s->list_offsets[i + 1] - s->list_offsets[i]);
            memcpy(dst, s->stage_lists + s->stage_list_offsets[k], m * sizeof *dst);
            if (s->sorted_output) sphnb__sort_u32(dst, m, scratch);
        }
        if (s->pair_cursor) {
            uint32_t *dst = pairs_out + 2 * (s->pair_offsets[i] - pairs_first);
            size_t m = (size_t)(s->pair_offsets[i + 1] - s->pair_offsets[i]);
            memcpy(scratch, s->stage_pairs + s->stage_pair_offsets[k], m * sizeof *scratch);
            sphnb__sort_u32(scratch, m, scratch + s->emit_buffer_size);
            for (size_t q = 0; q < m; q++) {
                dst[2 * q] = (uint32_t)i;
                dst[2 * q + 1] = scratch[q];
            }
        }
    }
}

static void place_segments(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->n, threads, t, &b, &e);
    place_range(s, t, b, e, s->pairs, 0);
}

/* Sorted pairs to a pair sink: a round gives each thread one part (a range
 * of original indices, see make_index_parts) whose staged segments it
 * places into its own buffer; the calling thread then hands the buffers to
 * the sink in order. (Grid order streams in one pass: count_and_stream.) */
typedef struct sink_round {
    cpu_search *s;
    size_t first;             /* this round's first part */
    uint32_t *buffers;        /* 2 * capacity indices a thread */
    uint64_t capacity;        /* pairs of the largest part */
    uint64_t filled[1025];
} sink_round;

static void fill_part(void *arg, int t, int threads)
{
    (void)threads;
    sink_round *round = arg;
    cpu_search *s = round->s;
    size_t k = round->first + (size_t)t;
    uint32_t *out = round->buffers + 2 * round->capacity * (size_t)t;
    round->filled[t] = 0;
    if (k >= s->part_count) return;
    size_t b = s->index_part[k], e = s->index_part[k + 1];
    place_range(s, t, b, e, out, s->pair_offsets[b]);
    round->filled[t] = s->pair_offsets[e] - s->pair_offsets[b];
}

static sphnb_status stream_pairs(cpu_search *s)
{
    sink_round round;
    memset(&round, 0, sizeof round);
    round.s = s;
    for (size_t k = 0; k < s->part_count; k++) {
        uint64_t m = s->pair_offsets[s->index_part[k + 1]] - s->pair_offsets[s->index_part[k]];
        round.capacity = m > round.capacity ? m : round.capacity;
    }
    sphnb_status st = SPHNB_ALLOC(s->ctx, round.buffers,
                                  2 * (size_t)round.capacity * (size_t)s->threads + 1,
                                  "pair sink buffers");
    for (size_t k = 0; st == SPHNB_OK && k < s->part_count; k += (size_t)s->threads) {
        round.first = k;
        int used = s->threads;
        sphnb__parallel(&used, fill_part, &round);
        for (int t = 0; t < used && st == SPHNB_OK; t++)
            st = sphnb__sink_pairs(s->ctx, round.buffers + 2 * round.capacity * (size_t)t,
                                   round.filled[t]);
    }
    sphnb__free(s->ctx, round.buffers);
    if (st == SPHNB_OK) sphnb__sink_pairs(s->ctx, NULL, 0); /* streamed, even if empty */
    return st;
}

/* Sorted-order parts for a pair sink: runs of particles (original order) of
 * at most PART_SLOTS particles and, unless one particle alone has more,
 * PART_PAIRS pairs. */
static sphnb_status make_index_parts(cpu_search *s)
{
    size_t most = s->n / PART_SLOTS + (size_t)(s->pair_offsets[s->n] / PART_PAIRS) + 2;
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->index_part, most + 1, "sorted-order parts"));
    size_t parts = 0, start = 0;
    s->index_part[0] = 0;
    for (size_t i = 1; i < s->n; i++)
        if (i - start >= PART_SLOTS || s->pair_offsets[i] - s->pair_offsets[start] >= PART_PAIRS)
            s->index_part[++parts] = start = i;
    s->index_part[++parts] = s->n;
    s->part_count = parts;
    return SPHNB_OK;
}

/* Exclusive prefix sums of `n` counts into offsets[0..n]. */
static sphnb_status emit_neighbours(cpu_search *s, uint32_t max_count)
{
    sphnb_context *ctx = s->ctx;
    const int stage_pairs = s->emit_pairs && s->sorted_output;
    uint64_t pairs = s->pair_total, entries = 0;
    /* A pair sink takes sorted pairs part by part, without a pair array.
     * Grid order reaches here only when the one pass could not be used
     * (lists asked for, or a dense cluster): then the front end hands the
     * array over. */
    s->stream = ctx->pair_sink && stage_pairs;
    if (stage_pairs) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->pair_offsets, s->n + 1, "pair offsets"));
        pairs = sphnb__prefix_sum(s->low, s->n, s->pair_offsets);
    }
    if (s->stream && s->sorted_output) FORWARD_IF_ERROR(make_index_parts(s));
    if (s->emit_lists) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, ctx->list_offsets, s->n + 1, "list offsets"));
        entries = sphnb__prefix_sum(s->counts, s->n, ctx->list_offsets);
    }
    /* Output plus staging, checked before either is allocated: 8 bytes a
     * pair (12 when staged for sorting), 8 bytes a list entry. */
    char what[160];
    const char *staged = stage_pairs || s->emit_lists ? " (with their staging copy)" : "";
    if (s->emit_pairs && s->emit_lists)
        snprintf(what, sizeof what, "%llu pairs and %llu list entries%s",
                 (unsigned long long)pairs, (unsigned long long)entries, staged);
    else if (s->emit_pairs)
        snprintf(what, sizeof what, "the pair list of %llu pairs%s", (unsigned long long)pairs,
                 staged);
    else
        snprintf(what, sizeof what, "the neighbour lists of %llu entries%s",
                 (unsigned long long)entries, staged);
    uint64_t pair_words = (s->stream ? 0 : 2) + (stage_pairs ? 1 : 0);
    FORWARD_IF_ERROR(sphnb__check_output_size(ctx, pair_words * pairs + 2 * entries,
                                              sizeof(uint32_t), what));
    if (s->emit_pairs && !s->stream)
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, ctx->pairs, 2 * pairs, "pairs"));
    if (stage_pairs) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->stage_pairs, pairs, "staged pairs"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->stage_pair_offsets, s->n + 1, "staged pair offsets"));
        sphnb__prefix_sum(s->slot_low, s->n, s->stage_pair_offsets);
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->pair_cursor, s->priv_total, "pair cursors"));
    }
    if (s->emit_lists) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, ctx->list_indices, entries, "list indices"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->stage_lists, entries, "staged lists"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->stage_list_offsets, s->n + 1, "staged list offsets"));
        sphnb__prefix_sum(s->slot_count, s->n, s->stage_list_offsets);
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->list_cursor, s->priv_total, "list cursors"));
    }
    s->pairs = ctx->pairs;
    s->list_offsets = ctx->list_offsets;
    s->list_indices = ctx->list_indices;
    const int staging = stage_pairs || s->emit_lists;
    if (staging) {
        /* segments of lists are counts long, of pairs the pairs a particle
         * owns: with point sets or masks that can be more than it finds (a
         * pair active only the other way still belongs to its lower index) */
        size_t longest = max_count;
        if (stage_pairs && s->qmask)
            for (size_t i = 0; i < s->n; i++) longest = s->low[i] > longest ? s->low[i] : longest;
        s->emit_buffer_size = longest + 1;
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->emit_buffers,
                                     (size_t)s->threads * 2 * s->emit_buffer_size, "sort scratch"));
        int used = s->n < 65536 ? 1 : s->threads;
        sphnb__parallel(&used, make_cursors, s);
    }
    int used = s->threads;
    sphnb__parallel(&used, emit_chunk, s);
    if (staging && !s->stream) {
        used = s->n < 65536 ? 1 : s->threads;
        sphnb__parallel(&used, place_segments, s);
    }
    if (s->stream) FORWARD_IF_ERROR(stream_pairs(s));
    return SPHNB_OK;
}

/* ---- count and emit in one pass: a pair sink, any order ----
 *
 * When the pairs go to a sink in grid order and no lists are asked for, the
 * hits need not be recorded and replayed: the count kernel writes each pair
 * as it finds it. Parts are runs of cells of about PART_SLOTS particles,
 * the same for every thread count; a round gives each thread one part, which
 * it counts into its own window of counters (the part's slots up to the
 * furthest row ahead) while writing its pairs to its own buffer. The calling
 * thread then adds the windows into the counts and hands the buffers to the
 * sink, in part order. No hit masks, no pair array. */

typedef struct fused_round {
    cpu_search *s;
    size_t first;       /* this round's first part */
    uint32_t *buffers;  /* per thread: 2 * pair_capacity */
    uint64_t pair_capacity;
    uint32_t *windows;  /* per thread: window_capacity counters */
    size_t window_capacity;
    uint64_t filled[1025];
} fused_round;

/* The last slot (exclusive) any query in cells [.., last] can pair with. */
static size_t reach_end(const cpu_search *s, size_t last)
{
    uint64_t key = s->cell_key[last], reach = key + (s->g.dims ? 1 : 0);
    for (int r = 0; r < s->g.half_row_count; r++) {
        uint64_t lo, hi;
        row_keys(&s->g, key, s->g.half_rows[r], &lo, &hi);
        if (hi > reach) reach = hi;
    }
    return s->cell_start[lower_bound(s->cell_key, s->cells, reach + 1)];
}

static sphnb_status make_fused_parts(cpu_search *s, size_t *window_capacity,
                                     uint64_t *pair_capacity)
{
    size_t most = s->n / PART_SLOTS + 2, parts = 0;
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->part_cell, most + 1, "grid-order parts"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->fused_window_end, most, "grid-order parts"));
    for (size_t c = 0; c < s->cells; c++)
        if (c == 0 || s->cell_start[c] - s->cell_start[s->part_cell[parts - 1]] >= PART_SLOTS)
            s->part_cell[parts++] = c;
    s->part_cell[parts] = s->cells;
    s->part_count = parts;
    /* Room a part needs: its window, and a pair for every candidate it tests
     * (a bound; the pages a buffer does not fill are never touched). */
    *window_capacity = 0;
    *pair_capacity = 0;
    half_rows h;
    half_rows_init(s, 0, &h);
    for (size_t k = 0; k < parts; k++) {
        size_t c0 = s->part_cell[k], c1 = s->part_cell[k + 1];
        s->fused_window_end[k] = reach_end(s, c1 - 1);
        size_t window = s->fused_window_end[k] - s->cell_start[c0] + 8;
        *window_capacity = window > *window_capacity ? window : *window_capacity;
        uint64_t candidates = 0;
        for (size_t c = c0; c < c1; c++) {
            half_rows_at(s, c, &h);
            uint64_t m = s->cell_start[c + 1] - s->cell_start[c], ahead = 0;
            for (int r = 0; r < s->g.half_row_count; r++) ahead += h.end[r] - h.begin[r];
            /* own row: the rest of the cell and the +x cell */
            candidates += m * (ahead + (h.own_end - s->cell_start[c + 1])) + m * (m - 1) / 2;
        }
        *pair_capacity = candidates > *pair_capacity ? candidates : *pair_capacity;
    }
    return SPHNB_OK;
}

static void fused_part(void *arg, int t, int threads)
{
    (void)threads;
    fused_round *round = arg;
    cpu_search *s = round->s;
    size_t k = round->first + (size_t)t;
    round->filled[t] = 0;
    if (k >= s->part_count) return;
    const sphnb_kernels *K = s->kernels;
    size_t c0 = s->part_cell[k], c1 = s->part_cell[k + 1], base = s->cell_start[c0];
    uint32_t *cnt = round->windows + round->window_capacity * (size_t)t;
    memset(cnt, 0, (s->fused_window_end[k] - base + 8) * sizeof *cnt);
    uint32_t *out = round->buffers + 2 * round->pair_capacity * (size_t)t, *at = out;
    half_rows h;
    half_rows_init(s, c0, &h);
    for (size_t c = c0; c < c1; c++) {
        half_rows_at(s, c, &h);
        for (size_t a = s->cell_start[c]; a < s->cell_start[c + 1]; a++) {
            sphnb_query q;
            sphnb__make_query(&s->soa, a, &q);
            uint32_t active = 0;
            sphnb_ranges ranges;
            query_ranges(s, &h, a, &ranges);
            cnt[a - base] += K->count_emit(&s->soa, &q, &ranges, base, cnt, &active, &at);
        }
    }
    round->filled[t] = (uint64_t)(at - out) / 2;
}

static void fused_counts(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->n, threads, t, &b, &e);
    for (size_t k = b; k < e; k++) s->counts[s->perm[k]] = s->count_sorted_all[k];
}

/* A part's pair buffer is sized by the candidates it tests; past this many
 * (dense clusters: a cell of m particles tests m^2 / 2) the two-pass path,
 * whose hit masks take a bit a candidate, is used instead. */
#define FUSED_MAX_PAIRS ((uint64_t)1 << 22)

/* Returns SPHNB_OK with *done = 0, having changed nothing the other path
 * uses, when a part would need more than FUSED_MAX_PAIRS of buffer. */
static sphnb_status count_and_stream(cpu_search *s, int *done)
{
    sphnb_context *ctx = s->ctx;
    fused_round round;
    memset(&round, 0, sizeof round);
    round.s = s;
    *done = 0;
    FORWARD_IF_ERROR(make_fused_parts(s, &round.window_capacity, &round.pair_capacity));
    if (round.pair_capacity > FUSED_MAX_PAIRS) {
        sphnb__free(ctx, s->part_cell);
        sphnb__free(ctx, s->fused_window_end);
        s->part_cell = NULL;
        s->fused_window_end = NULL;
        s->part_count = 0;
        return SPHNB_OK;
    }
    *done = 1;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->count_sorted_all, s->n + 8, "sorted counts"));
    memset(s->count_sorted_all, 0, (s->n + 8) * sizeof *s->count_sorted_all);
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, round.windows, round.window_capacity * (size_t)s->threads,
                                 "per-part counts"));
    round.pair_capacity += SPHNB_EMIT_SLACK; /* the kernel stores whole groups of 8 */
    sphnb_status st = SPHNB_ALLOC(ctx, round.buffers,
                                  2 * (size_t)round.pair_capacity * (size_t)s->threads,
                                  "pair sink buffers");
    s->pair_total = 0;
    for (size_t k = 0; st == SPHNB_OK && k < s->part_count; k += (size_t)s->threads) {
        round.first = k;
        int used = s->threads;
        sphnb__parallel(&used, fused_part, &round);
        for (int t = 0; t < used && st == SPHNB_OK && k + (size_t)t < s->part_count; t++) {
            size_t part = k + (size_t)t, base = s->cell_start[s->part_cell[part]];
            const uint32_t *w = round.windows + round.window_capacity * (size_t)t;
            for (size_t i = 0; i < s->fused_window_end[part] - base; i++)
                s->count_sorted_all[base + i] += w[i];
            s->pair_total += round.filled[t];
            st = sphnb__sink_pairs(ctx, round.buffers + 2 * round.pair_capacity * (size_t)t,
                                   round.filled[t]);
        }
    }
    sphnb__free(ctx, round.windows);
    sphnb__free(ctx, round.buffers);
    FORWARD_IF_ERROR(st);
    sphnb__sink_pairs(ctx, NULL, 0); /* streamed, even if empty */
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->counts, s->n, "counts"));
    int used = s->n < 65536 ? 1 : s->threads;
    sphnb__parallel(&used, fused_counts, s);
    return SPHNB_OK;
}

/* ---- the whole search ---- */

static void free_search(cpu_search *s, int64_t **coords)
{
    sphnb_context *ctx = s->ctx;
    sphnb__free(ctx, s->keys);
    sphnb__free(ctx, s->perm);
    sphnb__free(ctx, s->x);
    sphnb__free(ctx, s->y);
    sphnb__free(ctx, s->z);
    sphnb__free(ctx, s->xd);
    sphnb__free(ctx, s->yd);
    sphnb__free(ctx, s->zd);
    sphnb__free(ctx, s->xo);
    sphnb__free(ctx, s->yo);
    sphnb__free(ctx, s->zo);
    sphnb__free(ctx, s->cell_key);
    sphnb__free(ctx, s->cell_start);
    sphnb__free(ctx, s->priv_count);
    sphnb__free(ctx, s->priv_low);
    sphnb__free(ctx, s->counts);
    sphnb__free(ctx, s->low);
    sphnb__free(ctx, s->pair_offsets);
    sphnb__free(ctx, s->slot_count);
    sphnb__free(ctx, s->slot_low);
    sphnb__free(ctx, s->rank);
    sphnb__free(ctx, s->stage_lists);
    sphnb__free(ctx, s->stage_pairs);
    sphnb__free(ctx, s->stage_list_offsets);
    sphnb__free(ctx, s->stage_pair_offsets);
    sphnb__free(ctx, s->emit_buffers);
    sphnb__free(ctx, s->list_cursor);
    sphnb__free(ctx, s->bits);
    sphnb__free(ctx, s->qmask);
    sphnb__free(ctx, s->cbit);
    sphnb__free(ctx, s->cell_group);
    sphnb__free(ctx, s->group_start);
    sphnb__free(ctx, s->group_role);
    sphnb__free(ctx, s->pair_cursor);
    sphnb__free(ctx, s->part_cell);
    sphnb__free(ctx, s->fused_window_end);
    sphnb__free(ctx, s->count_sorted_all);
    sphnb__free(ctx, s->index_part);
    for (int a = 0; a < 3; a++) sphnb__free(ctx, coords[a]);
}

static sphnb_status run_search(cpu_search *s, sphnb_result *res, int64_t **coords)
{
    sphnb_context *ctx = s->ctx;
    const sphnb_search_input *in = s->in;
    double t0 = sphnb__now();

    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_GRID, 0.0));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->keys, s->n, "cell keys"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->perm, s->n + 8, "sort order"));
    key_job job;
    FORWARD_IF_ERROR(build_grid(s, &job, coords));
    for (int a = 0; a < 3; a++) s->origin[a] = job.lo[a];
    int used = s->n < 65536 ? 1 : s->threads;
    sphnb__parallel(&used, compute_keys, &job);
    for (int a = 0; a < 3; a++) {
        sphnb__free(ctx, coords[a]);
        coords[a] = NULL;
    }
    double t1 = sphnb__now();
    res->phase_seconds[SPHNB_PHASE_GRID] = t1 - t0;

    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_SORT, 0.0));
    {
        uint64_t *k2;
        uint32_t *v2;
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k2, s->n, "sort scratch"));
        sphnb_status st = SPHNB_ALLOC(ctx, v2, s->n + 8, "sort scratch");
        if (st != SPHNB_OK) {
            sphnb__free(ctx, k2);
            return st;
        }
        sphnb__radix_sort(&s->keys, &s->perm, &k2, &v2, s->n, s->g.key_bits, s->threads);
        sphnb__free(ctx, k2);
        sphnb__free(ctx, v2);
    }
    choose_precision(s);
    size_t scalar = s->soa.precision == SPHNB_SOA_FLOAT ? sizeof(float) : sizeof(double);
    void **xyz[3] = {&s->x, &s->y, &s->z};
    for (int a = 0; a < 3; a++) { /* padded by 8 for the SIMD kernels */
        FORWARD_IF_ERROR(sphnb__alloc_or_fail(ctx, xyz[a], s->n + 8, scalar, "sorted positions"));
        memset((char *)*xyz[a] + s->n * scalar, 0, 8 * scalar);
    }
    memset(s->perm + s->n, 0, 8 * sizeof *s->perm);
    s->soa.x = s->x;
    s->soa.y = s->y;
    s->soa.z = s->z;
    s->soa.perm = s->perm;
    if (s->soa.precision == SPHNB_SOA_FLOAT) {
        /* Lattices put many pairs exactly at r, all re-decided: from these,
         * in sorted order, rather than from the caller's scattered arrays. */
        int all_float32 = 1;
        for (int set = 0; set < in->set_count; set++)
            all_float32 &= in->sets[set].type == SPHNB_FLOAT32;
        if (all_float32) { /* exact as floats: 12 bytes a particle, not 24 */
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->xo, s->n, "sorted positions (exact)"));
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->yo, s->n, "sorted positions (exact)"));
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->zo, s->n, "sorted positions (exact)"));
            s->soa.xo = s->xo;
            s->soa.yo = s->yo;
            s->soa.zo = s->zo;
        } else {
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->xd, s->n, "sorted positions (double)"));
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->yd, s->n, "sorted positions (double)"));
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->zd, s->n, "sorted positions (double)"));
            s->soa.xd = s->xd;
            s->soa.yd = s->yd;
            s->soa.zd = s->zd;
        }
    } else {
        s->soa.xd = s->x;
        s->soa.yd = s->y;
        s->soa.zd = s->z;
    }
    if (s->in->filtered) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->qmask, s->n + 8, "query roles"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->cbit, s->n + 8, "candidate roles"));
        memset(s->qmask + s->n, 0, 8 * sizeof *s->qmask);
        memset(s->cbit + s->n, 0, 8 * sizeof *s->cbit);
        s->soa.qmask = s->qmask;
        s->soa.cbit = s->cbit;
    }
    used = s->n < 65536 ? 1 : s->threads;
    sphnb__parallel(&used, gather_positions, s);
    FORWARD_IF_ERROR(find_cells(s));
    if (s->qmask) { /* what each group of a cell holds, so groups can be skipped */
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->cell_group, s->cells + 1, "cell groups"));
        used = s->n < 65536 ? 1 : s->threads;
        sphnb__parallel(&used, count_groups, s);
        s->cell_group[0] = 0;
        for (size_t c = 0; c < s->cells; c++) s->cell_group[c + 1] += s->cell_group[c];
        s->groups = s->cell_group[s->cells];
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->group_start, s->groups + 1, "group roles"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->group_role, s->groups, "group roles"));
        s->group_start[s->groups] = (uint32_t)s->n;
        used = s->n < 65536 ? 1 : s->threads;
        sphnb__parallel(&used, summarise_groups, s);
        s->every_queries_and = ~0u;
        s->every_candidate = 0;
        s->every_candidates = 1;
        for (size_t g = 0; g < s->groups; g++) {
            s->every_queries_and &= s->group_role[g].queries_and;
            s->every_candidate |= s->group_role[g].candidates;
            s->every_candidates &= s->group_role[g].candidates_and != 0;
        }
    }
    sphnb__free(ctx, s->keys); /* the cells are found */
    s->keys = NULL;
    double t2 = sphnb__now();
    res->phase_seconds[SPHNB_PHASE_SORT] = t2 - t1;

    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_COUNT, 0.0));
    /* Pair owners are counted only for the sorted pair list. Otherwise each
     * thread adds up the pairs it finds (with sets or masks the pairs are not
     * half the counts' sum: a pair may be active one way only; the kernels
     * then add up the active pairs they test). */
    s->sorted_output = !(in->what & SPHNB_ANY_ORDER);
    s->want_low = (in->what & SPHNB_PAIRS) && s->sorted_output;
    s->use_bits = (in->what & (SPHNB_PAIRS | SPHNB_LISTS)) != 0;
    /* A sink taking the pairs in any order, and no lists: one pass. */
    int one_pass = 0;
    if (ctx->pair_sink && (in->what & SPHNB_PAIRS) && !s->sorted_output &&
        !(in->what & SPHNB_LISTS))
        FORWARD_IF_ERROR(count_and_stream(s, &one_pass));
    if (!one_pass) FORWARD_IF_ERROR(count_neighbours(s));
    double t3 = sphnb__now();
    res->phase_seconds[SPHNB_PHASE_COUNT] = t3 - t2;

    uint32_t max_count = 0;
    for (size_t i = 0; i < s->n; i++) max_count = s->counts[i] > max_count ? s->counts[i] : max_count;
    s->emit_pairs = (in->what & SPHNB_PAIRS) != 0 && !one_pass;
    s->emit_lists = (in->what & SPHNB_LISTS) != 0;
    if (s->emit_pairs || s->emit_lists) {
        FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_EMIT, 0.0));
        FORWARD_IF_ERROR(emit_neighbours(s, max_count));
        res->phase_seconds[SPHNB_PHASE_EMIT] = sphnb__now() - t3;
    }
    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_EMIT, 1.0));

    res->n = s->n;
    res->dimensions = s->g.dims;
    res->cell_size = s->g.h;
    res->threads = s->threads;
    uint32_t *counts = s->counts;
    s->counts = NULL; /* ownership moves to the result */
    FORWARD_IF_ERROR(sphnb__finish_counts(ctx, res, counts, in->what));
    if (in->filtered) res->pair_count = s->pair_total;
    return SPHNB_OK;
}

static sphnb_status cpu_search_run(sphnb_context *ctx, const sphnb_search_input *in,
                                   sphnb_result *res)
{
    cpu_search s;
    memset(&s, 0, sizeof s);
    s.ctx = ctx;
    s.in = in;
    s.n = in->n;
    s.r2 = in->radius * in->radius;
    s.threads = ctx->threads > 1024 ? 1024 : ctx->threads;
    s.kernels = sphnb__cpu_kernels();
    if (s.n < 4096) s.threads = 1; /* thread start-up would dominate */
    int64_t *coords[3] = {NULL, NULL, NULL};
    sphnb_status st = run_search(&s, res, coords);
    free_search(&s, coords);
    return st;
}

const sphnb_backend_ops sphnb__cpu_backend = {
    SPHNB_BACKEND_CPU, "cpu", NULL, NULL, cpu_search_run,
};
