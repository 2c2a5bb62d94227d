/*
 * CPU backend, phase 1: the grid.
 *
 * Phases:
 *   cell size - h >= r, inflated just enough that rounding in the cell
 *               computation never puts two particles within r more than one
 *               cell apart (choose_cell_size);
 *   layout    - the origin (the box corner, or the previous search's moved by
 *               whole cells), axes of one cell layer dropped, bits per key
 *               field; domains too wide for 63 key bits get their axes
 *               rank-compressed (compress_axis), so memory follows N;
 *   keys      - one 64-bit key a particle packing its cell coordinates
 *               (sphnb__cpu_compute_keys), with the identity order to sort.
 */
#include "cpu_walk.h"

#include <float.h>
#include <math.h>

#define KEY_BITS_MAX 63

/* Cell size. The computed cell coordinate u = (x - lo) * (1/h) carries a
 * relative error of a few units in the last place of u; h exceeds r by
 * enough that two particles within r always land at most one cell apart
 * (see README "Precision"). For ordinary scenes h = r * (1 + ~1e-9). */
static void choose_cell_size(const sphnb_search_input *in, double *h, int *use_long_double)
{
    double r = in->radius, extent = 0.0;
    for (int a = 0; a < 3; a++) {
        extent = fmax(extent, in->hi[a] - in->lo[a]);
        if (in->periodic >> a & 1u) extent = fmax(extent, in->box_len[a]);
    }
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
    /* r*r overflowing admits every pair whose d2 overflows too, whatever the
     * distance: cells of the largest width (in long double, so that x - lo
     * cannot overflow) put every particle within three cells a side, all in
     * the stencil. (Unfiltered searches never get here: the box shortcut
     * answers them; point sets and masks do.) */
    if (isinf(r2)) {
        *h = DBL_MAX;
        *use_long_double = 1;
    }
}

static inline int64_t cell_coord_d(double x, double lo, double inv_h)
{
    return (int64_t)((x - lo) * inv_h) + 1; /* >= 1: a margin cell below */
}

static inline int64_t cell_coord_ld(double x, double lo, long double inv_h)
{
    return (int64_t)(((long double)x - (long double)lo) * inv_h) + 1;
}

/* Cell coordinate on a periodic axis: the box [lo, lo + L] cut into n whole
 * cells of width L / n >= h, so two particles within r, through an image or
 * not, land in cells at most one apart modulo n; x == lo + L (the same place
 * as lo) goes to the last cell, next to the first one across the face. */
static inline int64_t cell_coord_periodic(double x, double lo, double inv_w, int64_t n)
{
    int64_t c = (int64_t)((x - lo) * inv_w);
    c = c < 0 ? 0 : c;
    return (c > n - 1 ? n - 1 : c) + 1; /* 1 .. n: margin cells 0 and n + 1 stay empty */
}

void sphnb__cpu_compute_keys(void *arg, int t, int threads)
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
            if (job->periodic_cells[a])
                c = cell_coord_periodic(sphnb__coord(s->in, i, a), job->lo[a], job->inv_w[a],
                                        job->periodic_cells[a]);
            else if (job->coord[a])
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

sphnb_status sphnb__cpu_build_grid(cpu_search *s, key_job *job, int64_t **coord_storage)
{
    const sphnb_search_input *in = s->in;
    grid *g = &s->g;
    int use_ld;
    choose_cell_size(in, &g->h, &use_ld);
    job->s = s;
    job->use_long_double = use_ld;
    job->inv_h = 1.0 / g->h;
    job->inv_h_ld = 1.0L / (long double)g->h;
    for (int a = 0; a < 3; a++) s->soa.box_len[a] = (in->periodic >> a & 1u) ? in->box_len[a] : 0.0;
    /* Largest cell coordinate per axis: the map is monotone, so it is that of hi. */
    uint64_t max_c[3];
    for (int a = 0; a < 3; a++) {
        job->coord[a] = NULL;
        job->periodic_cells[a] = 0;
        job->inv_w[a] = 0.0;
        if (in->periodic >> a & 1u) {
            /* A periodic axis: the grid spans exactly the box in whole cells.
             * Fewer than 3 cells would make the -1 and +1 neighbours of a cell
             * one cell (a pair met twice): such an axis gets no key field,
             * all its particles share one layer, and the kernels take the
             * nearest of the three images along it (a "free" axis). */
            double cells = floor(in->box_len[a] / g->h);
            if (cells > (double)PERIODIC_CELLS_MAX) cells = (double)PERIODIC_CELLS_MAX;
            job->lo[a] = in->box_lo[a];
            if (cells >= 3.0) {
                job->periodic_cells[a] = (int64_t)cells;
                job->inv_w[a] = cells / in->box_len[a];
                max_c[a] = (uint64_t)cells;
            } else {
                s->soa.free_axes |= 1u << a;
                max_c[a] = 1;
            }
            continue;
        }
        /* The box corner (not a multiple of h from 0: that keeps the cells of
         * lattice-like data clear of the lattice planes; cells cut through
         * them cost twice the emit time measured on a jittered block). */
        double origin = in->lo[a];
        job->lo[a] = origin;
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
        /* Periodic axes keep their cells (at most 20 bits each: ranks would
         * lose the wrap-around); the open ones are compressed. */
        for (int f = 0; f < g->dims; f++) {
            int a = g->axis[f];
            max_rank[a] = (int64_t)max_c[a];
            if (job->periodic_cells[a]) continue;
            FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, coord_storage[a], s->n, "cell coordinates"));
            job->coord[a] = coord_storage[a];
        }
        int used = s->threads;
        sphnb__parallel(&used, compute_axis_coords, job);
        for (int f = 0; f < g->dims; f++) {
            int a = g->axis[f];
            if (job->periodic_cells[a]) continue;
            FORWARD_IF_ERROR(compress_axis(s, job->coord[a], max_c[a] + 1, &max_rank[a]));
        }
        /* Still too wide (millions of distinct layers on every axis): merge
         * neighbouring layers pairwise, which keeps adjacency. */
        for (;;) {
            total = 0;
            for (int f = 0; f < g->dims; f++) total += bits_for((uint64_t)max_rank[g->axis[f]] + 1);
            if (total <= KEY_BITS_MAX) break;
            int widest = -1;
            for (int f = 0; f < g->dims; f++)
                if (!job->periodic_cells[g->axis[f]] &&
                    (widest < 0 || max_rank[g->axis[f]] > max_rank[widest]))
                    widest = g->axis[f];
            if (widest < 0) break; /* periodic fields alone fit (PERIODIC_CELLS_MAX) */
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
    g->wraps = 0;
    for (int f = 0; f < 3; f++) {
        g->wrap_cells[f] = f < g->dims ? job->periodic_cells[g->axis[f]] : 0;
        g->wraps |= g->wrap_cells[f] != 0;
    }
    make_stencil(g);
    return SPHNB_OK;
}
