/*
 * Nested levels: per-particle kernel radii counted per direction in one
 * sort (smoothing.c's counts alone, gather / scatter / symmetric / mean, no
 * roles, no periodic box). Every particle is gridded once; the cells of
 * its own R are queried across the levels, instead of a fixed-radius search
 * per level that grids the finer particles in reach again.
 *
 * Phases:
 *   1. levels - cells of edge c_a = C0 2^-a (C0 1 to 2 times the largest R,
 *               scaled to the frame's R: choose_scale),
 *               level a the particles with R in (c_a / 2, c_a] (the finest
 *               level F also every smaller R), so c_a >= R: within R a
 *               particle's neighbours lie in its own or an adjacent cell of
 *               its level; each key the Morton code of the particle's own
 *               cell at its level, on the finest grid with the bits below
 *               that cell cleared, then the level;
 *   2. sort   - one radix sort by key: a cell of level a is then one run of
 *               slots, the cells of its finer levels nested inside it, its
 *               own level's particles first; the coarser particles whose
 *               cleared code is the same sort just before it (their level is
 *               lower), so the run holds exactly the levels a, a + 1, ...;
 *               positions and each particle's bound gathered in that order
 *               (float with a band, as cpu_sort.c, the band of its level's
 *               edge, or below half the finest edge its own R's);
 *   3. cells  - per level, its cells in key order (first slot, end of its
 *               own level's particles, end) and a hash of their codes;
 *   4. count  - each cell of level a holding particles of level a, its 27
 *               neighbours looked up once; each of its level-a particles i
 *               tests, with the kernels (count per direction), the finer
 *               particles of all 27 (R_j < R_i), and the level-a ones of its
 *               own cell after it and of the neighbours with a higher code
 *               (each same-level pair once); a neighbour whose box is beyond
 *               the pair's largest possible R is skipped. Each thread counts
 *               into its own row of slots, summed at the end.
 *
 * Why it is exact: a pair the definition relates has d <= max(R_i, R_j)
 * (the mean M is at most the larger R). With i the end of the coarser level
 * a (or either, same level), that max is at most c_a / (1 + 2^-21), so the
 * other end lies in i's level-a cell or an adjacent one (cell coordinates
 * from (x - lo) times 1 / c_F, off by far less than that margin),
 * and its level is a or finer, so it is in that cell's run. The pair is
 * tested once: from the coarser end, or for one level from the lower code
 * (the lower slot in one cell); the kernels decide both directions exactly.
 * Why it is fast: a particle's cells follow its own R (1 to 2 times it),
 * every particle is sorted once, and no level searches the finer particles
 * of another level's cells.
 */
#include "cpu_search.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define AXIS_BITS 20           /* cell coordinates on the finest grid */
#define LEVEL_BITS 4
#define NESTED_LEVELS (1 << LEVEL_BITS)
#define ITEMS_PER_GRAB 16      /* cells a thread takes at a time */
#define NO_CODE UINT64_MAX

typedef struct nested_cell {
    uint64_t code;
    uint32_t begin, own_end, end; /* slots: its level's particles, then finer ones */
    double max_R;                 /* largest R of its own level's particles */
} nested_cell;

typedef struct nested_level {
    nested_cell *cell;
    size_t cells;
    uint64_t *hash_code; /* open addressing: code, or NO_CODE */
    uint32_t *hash_cell;
    uint64_t hash_mask;
    double edge;         /* c_a */
    double band;         /* the float band of R = c_a (cpu_sort.c) */
    sphnb_soa soa;       /* the mean's band is the level's */
} nested_level;

typedef struct nested {
    sphnb_context *ctx;
    const sphnb_search_input *in;
    const double *R;
    size_t n;
    int levels; /* F + 1 */
    double C0, finest_edge, Rmin;
    int threads;
    uint64_t *keys;
    uint32_t *perm;
    unsigned char *level_of; /* per slot */
    double *slot_R;          /* per slot */
    void *x, *y, *z;         /* sorted positions: float relative to lo, or double */
    float *xo, *yo, *zo;     /* float32 input, exact */
    double *xd, *yd, *zd;    /* else the doubles */
    double *dir_r2;
    float *dir_r2_in, *dir_r2_out;
    double extent;
    sphnb_soa soa;
    const sphnb_kernels *kernels;
    nested_level level[NESTED_LEVELS];
    uint64_t *work; /* level << 32 | cell, the cells holding their level's particles */
    size_t work_count, next_work;
    uint32_t *rows;  /* [threads][n + 8] */
    uint64_t pairs[1024];
} nested;

static uint64_t spread_bits(uint64_t v)
{
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffULL;
    v = (v | v << 16) & 0x1f0000ff0000ffULL;
    v = (v | v << 8) & 0x100f00f00f00f00fULL;
    v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
    v = (v | v << 2) & 0x1249249249249249ULL;
    return v;
}

static uint64_t compact_bits(uint64_t v)
{
    v &= 0x1249249249249249ULL;
    v = (v | v >> 2) & 0x10c30c30c30c30c3ULL;
    v = (v | v >> 4) & 0x100f00f00f00f00fULL;
    v = (v | v >> 8) & 0x1f0000ff0000ffULL;
    v = (v | v >> 16) & 0x1f00000000ffffULL;
    v = (v | v >> 32) & 0x1fffff;
    return v;
}

static uint64_t morton(uint64_t x, uint64_t y, uint64_t z)
{
    return spread_bits(x) | spread_bits(y) << 1 | spread_bits(z) << 2;
}

static uint64_t hash_of(uint64_t code)
{
    code ^= code >> 33;
    code *= 0xff51afd7ed558ccdULL;
    code ^= code >> 33;
    return code;
}

/* The level of a particle of radius R: the finest a with c_a >= R (1 + 2^-21)
 * (R is a normal double: the exponents' difference is within 1 of it). */
static int level_of_R(const nested *N, double R)
{
    uint64_t bits_C0, bits_R;
    memcpy(&bits_C0, &N->C0, sizeof bits_C0);
    memcpy(&bits_R, &R, sizeof bits_R);
    int a = (int)(bits_C0 >> 52) - (int)(bits_R >> 52);
    if (a > N->levels - 1) a = N->levels - 1;
    if (a < 0) a = 0;
    const double wide = R * (1.0 + 0x1p-21);
    while (a + 1 < N->levels && N->level[a + 1].edge >= wide) a++;
    while (a > 0 && N->level[a].edge < wide) a--;
    return a;
}

/* Particle i's coordinates as doubles (one set: read in place). */
static inline void read_xyz(const sphnb_search_input *in, size_t i, double xyz[3])
{
    if (in->set_count == 1 && in->type == SPHNB_FLOAT32) {
        const float *p = (const float *)(in->data + i * in->stride);
        xyz[0] = p[0], xyz[1] = p[1], xyz[2] = p[2];
    } else if (in->set_count == 1) {
        const double *p = (const double *)(in->data + i * in->stride);
        xyz[0] = p[0], xyz[1] = p[1], xyz[2] = p[2];
    } else {
        for (int axis = 0; axis < 3; axis++) xyz[axis] = sphnb__coord(in, i, axis);
    }
}

/* ---- 1. levels: keys ---- */

static void make_keys(void *arg, int t, int threads)
{
    nested *N = arg;
    const sphnb_search_input *in = N->in;
    const int F = N->levels - 1;
    const uint64_t top = ((uint64_t)1 << AXIS_BITS) - 1;
    /* a product for the quotient: off by an ulp or two, far below the
     * cells' margin */
    const double inv_edge = 1.0 / N->finest_edge;
    size_t b, e;
    sphnb__split(N->n, threads, t, &b, &e);
    for (size_t i = b; i < e; i++) {
        const int a = level_of_R(N, N->R[i]);
        double xyz[3];
        read_xyz(in, i, xyz);
        uint64_t c[3];
        for (int axis = 0; axis < 3; axis++) {
            const double u = (xyz[axis] - in->lo[axis]) * inv_edge;
            c[axis] = u >= (double)top ? top : (uint64_t)u;
        }
        const int below = 3 * (F - a);
        const uint64_t code = morton(c[0], c[1], c[2]) >> below << below;
        N->keys[i] = code << LEVEL_BITS | (uint64_t)a;
        N->perm[i] = (uint32_t)i;
    }
}

/* ---- 2. sort: positions and bounds in key order ---- */

static void gather_sorted(void *arg, int t, int threads)
{
    nested *N = arg;
    const sphnb_search_input *in = N->in;
    const int mean = in->definition == SPHNB_DEFINITION_MEAN;
    const int fp32 = N->soa.precision == SPHNB_SOA_FLOAT;
    size_t b, e;
    sphnb__split(N->n, threads, t, &b, &e);
    for (size_t k = b; k < e; k++) {
        if (k + 16 < e) sphnb__prefetch_point(in, N->perm[k + 16]);
        const size_t i = N->perm[k];
        const double R = N->R[i];
        N->level_of[k] = (unsigned char)(N->keys[k] & (NESTED_LEVELS - 1));
        N->slot_R[k] = R;
        /* each particle's bound (the mean: its R, the pair's M^2 made in
         * the kernels); the band from its own R, the scale of the pairs
         * decided against it */
        const double bound = mean ? R : (in->strict ? nextafter(R * R, -INFINITY) : R * R);
        N->dir_r2[k] = bound;
        if (fp32 && mean) {
            N->dir_r2_in[k] = N->dir_r2_out[k] = (float)bound;
        } else if (fp32) {
            /* the level's band (its R within a factor 2 of the edge), or
             * below the finest level's half edge each one's own */
            const nested_level *V = &N->level[N->level_of[k]];
            const double band =
                R >= 0.5 * V->edge ? V->band : sphnb__cpu_float_band(N->extent, R, R * R, 0);
            N->dir_r2_in[k] = nextafterf((float)(bound - band), -INFINITY);
            N->dir_r2_out[k] = sphnb__float_above(bound + band);
        }
        double xyz[3];
        read_xyz(in, i, xyz);
        const double x = xyz[0], y = xyz[1], z = xyz[2];
        if (!fp32) {
            ((double *)N->x)[k] = x;
            ((double *)N->y)[k] = y;
            ((double *)N->z)[k] = z;
            continue;
        }
        if (N->xo) {
            N->xo[k] = (float)x;
            N->yo[k] = (float)y;
            N->zo[k] = (float)z;
        } else {
            N->xd[k] = x;
            N->yd[k] = y;
            N->zd[k] = z;
        }
        ((float *)N->x)[k] = (float)(x - in->lo[0]);
        ((float *)N->y)[k] = (float)(y - in->lo[1]);
        ((float *)N->z)[k] = (float)(z - in->lo[2]);
    }
}

/* ---- 3. cells of each level ---- */

/* The cells of level a: counted (count_only), or written with their hash
 * (the arrays allocated between: the context's allocator is not for
 * several threads at once). */
static void level_cells(nested *N, int a, int count_only)
{
    nested_level *V = &N->level[a];
    const int shift = LEVEL_BITS + 3 * (N->levels - 1 - a);
    size_t c = 0;
    uint64_t last = NO_CODE;
    for (size_t k = 0; k < N->n; k++) {
        const int level = N->level_of[k];
        if (level < a) continue; /* coarser: in no cell of level a */
        const uint64_t code = N->keys[k] >> shift;
        if (code != last) {
            if (!count_only)
                V->cell[c] = (nested_cell){code, (uint32_t)k, (uint32_t)k, (uint32_t)k, 0.0};
            c++;
            last = code;
        }
        if (count_only) continue;
        nested_cell *cell = &V->cell[c - 1];
        cell->end = (uint32_t)k + 1;
        if (level == a) { /* the level's own particles come first in a cell */
            cell->own_end = (uint32_t)k + 1;
            if (N->slot_R[k] > cell->max_R) cell->max_R = N->slot_R[k];
        }
    }
    if (count_only) {
        V->cells = c;
        return;
    }
    memset(V->hash_code, 0xff, (V->hash_mask + 1) * sizeof *V->hash_code);
    for (size_t q = 0; q < c; q++) {
        uint64_t h = hash_of(V->cell[q].code) & V->hash_mask;
        while (V->hash_code[h] != NO_CODE) h = (h + 1) & V->hash_mask;
        V->hash_code[h] = V->cell[q].code;
        V->hash_cell[h] = (uint32_t)q;
    }
}

typedef struct cells_job {
    nested *N;
    int count_only;
} cells_job;

static void find_cells(void *arg, int t, int threads)
{
    cells_job *job = arg;
    for (int a = t; a < job->N->levels; a += threads) level_cells(job->N, a, job->count_only);
}

static const nested_cell *lookup(const nested_level *V, uint64_t code)
{
    uint64_t h = hash_of(code) & V->hash_mask;
    while (V->hash_code[h] != NO_CODE) {
        if (V->hash_code[h] == code) return &V->cell[V->hash_cell[h]];
        h = (h + 1) & V->hash_mask;
    }
    return NULL;
}

/* ---- 4. count ---- */

/* A neighbour cell's candidates for the queries of a cell: slots [begin,
 * end) (the finer particles; with its own level's, those of a higher
 * code), the largest R among those of its own level in it (0: none), and
 * per axis which of the own cell's faces it lies beyond (0 none, 1 below,
 * 2 above). */
typedef struct neighbours {
    uint32_t begin[26], end[26];
    double own_R[26];
    int face[3][26];
    int count;
} neighbours;

static void count_cell(nested *N, int a, const nested_cell *own, uint32_t *row, uint64_t *pairs)
{
    const nested_level *V = &N->level[a];
    const double edge = V->edge;
    const uint64_t c[3] = {compact_bits(own->code), compact_bits(own->code >> 1),
                           compact_bits(own->code >> 2)};
    neighbours nb;
    nb.count = 0;
    for (int dz = -1; dz <= 1; dz++)
        for (int dy = -1; dy <= 1; dy++)
            for (int dx = -1; dx <= 1; dx++) {
                if ((dx < 0 && c[0] == 0) || (dy < 0 && c[1] == 0) || (dz < 0 && c[2] == 0) ||
                    (dx == 0 && dy == 0 && dz == 0))
                    continue;
                const uint64_t code = morton(c[0] + (uint64_t)(int64_t)dx,
                                             c[1] + (uint64_t)(int64_t)dy,
                                             c[2] + (uint64_t)(int64_t)dz);
                const nested_cell *cell = lookup(V, code);
                if (!cell) continue;
                /* each same-level pair once: from the lower code */
                const int with_own = code > own->code && cell->own_end > cell->begin;
                const uint32_t b = code > own->code ? cell->begin : cell->own_end;
                if (b >= cell->end) continue;
                const int k = nb.count++;
                nb.begin[k] = b;
                nb.end[k] = cell->end;
                nb.own_R[k] = with_own ? cell->max_R : 0.0;
                nb.face[0][k] = dx < 0 ? 1 : 2 * (dx > 0);
                nb.face[1][k] = dy < 0 ? 1 : 2 * (dy > 0);
                nb.face[2][k] = dz < 0 ? 1 : 2 * (dz > 0);
            }
    const sphnb_search_input *in = N->in;
    /* the own cell's box relative to lo; the box test's rounding (cell
     * coordinates below 2^20) is far below the slack */
    double cell_lo[3];
    for (int axis = 0; axis < 3; axis++) cell_lo[axis] = (double)c[axis] * edge;
    const double slack = edge * 0x1p-30;
    for (uint32_t i = own->begin; i < own->own_end; i++) {
        sphnb_query q;
        sphnb__make_query(&V->soa, i, &q);
        /* squared distances to the own cell's faces: a neighbour's box is
         * the sum over the axes it is offset on */
        double face2[3][3];
        const double p[3] = {q.x - in->lo[0], q.y - in->lo[1], q.z - in->lo[2]};
        for (int axis = 0; axis < 3; axis++) {
            const double below = p[axis] - cell_lo[axis], above = cell_lo[axis] + edge - p[axis];
            face2[axis][0] = 0.0;
            face2[axis][1] = below > 0.0 ? below * below : 0.0;
            face2[axis][2] = above > 0.0 ? above * above : 0.0;
        }
        const double Ri = N->slot_R[i];
        /* the own cell: its level's particles after i, and the finer ones */
        sphnb_ranges ranges;
        ranges.begin[0] = i + 1;
        ranges.end[0] = own->end;
        int count = i + 1 < own->end;
        ranges.filter = 0;
        /* a neighbour within reach of the pairs it can hold (finer ones:
         * R_j < R_i; its own level's: up to their largest R), without a
         * branch: its range is written, and kept when in reach */
        for (int r = 0; r < nb.count; r++) {
            const double reach = (Ri > nb.own_R[r] ? Ri : nb.own_R[r]) + slack;
            const double d2 = face2[0][nb.face[0][r]] + face2[1][nb.face[1][r]] +
                              face2[2][nb.face[2][r]];
            ranges.begin[count] = nb.begin[r];
            ranges.end[count] = nb.end[r];
            count += d2 <= reach * reach;
        }
        ranges.count = count;
        uint32_t low_query = 0;
        row[i] += N->kernels->count(&V->soa, &q, &ranges, 0, row, NULL, &low_query, NULL);
        *pairs += low_query;
    }
}

static void count_share(void *arg, int t, int threads)
{
    (void)threads;
    nested *N = arg;
    uint32_t *row = N->rows + (size_t)t * (N->n + 8);
    uint64_t pairs = 0;
    for (;;) {
        const size_t from = __atomic_fetch_add(&N->next_work, ITEMS_PER_GRAB, __ATOMIC_RELAXED);
        if (from >= N->work_count) break;
        const size_t to =
            from + ITEMS_PER_GRAB < N->work_count ? from + ITEMS_PER_GRAB : N->work_count;
        for (size_t w = from; w < to; w++) {
            const int a = (int)(N->work[w] >> 32);
            count_cell(N, a, &N->level[a].cell[(uint32_t)N->work[w]], row, &pairs);
        }
    }
    N->pairs[t] = pairs;
}

typedef struct sum_job {
    nested *N;
    uint32_t *counts;
} sum_job;

static void sum_rows(void *arg, int t, int threads)
{
    sum_job *job = arg;
    const nested *N = job->N;
    size_t b, e;
    sphnb__split(N->n, threads, t, &b, &e);
    for (size_t k = b; k < e; k++) {
        uint32_t c = 0;
        for (int r = 0; r < N->threads; r++) c += N->rows[(size_t)r * (N->n + 8) + k];
        job->counts[N->perm[k]] = c;
    }
}

/* ---- the search ---- */

#define SCALE_STEPS 64
#define SCALE_SAMPLES 65536

/* C0 / Rmax in [1, 2): the levels' edges are C0 2^-a, and a particle's
 * cells cost about (c / R)^3 in candidates, c / R = 2^frac(log2(C0 / R))
 * in [1, 2). The scale with the least sum over a sample of the R (every
 * n / SCALE_SAMPLES-th, so the same for every run): a frame whose R cluster
 * (a uniform cloud's h within 2.6x) gets edges just above its R, not up to
 * twice them (the uniform 1M cloud: 0.31 of the sum, counting 0.195 ->
 * 0.179 s). */
static double choose_scale(const double *R, size_t n, double Rmax)
{
    double histogram[SCALE_STEPS] = {0};
    const size_t step = n > SCALE_SAMPLES ? n / SCALE_SAMPLES : 1;
    for (size_t i = 0; i < n; i += step) {
        const double f = log2(Rmax / R[i]);
        int bin = (int)((f - floor(f)) * SCALE_STEPS);
        histogram[bin < 0 ? 0 : bin >= SCALE_STEPS ? SCALE_STEPS - 1 : bin] += 1.0;
    }
    int best = 0;
    double best_cost = INFINITY, unscaled = 0.0;
    for (int k = 0; k < SCALE_STEPS; k++) {
        double cost = 0.0;
        for (int b = 0; b < SCALE_STEPS; b++) {
            const int f = (k + b) % SCALE_STEPS; /* frac(s + f_i), in steps */
            cost += histogram[b] * exp2(3.0 * (f + 0.5) / SCALE_STEPS);
        }
        if (k == 0) unscaled = cost;
        if (cost < best_cost) {
            best_cost = cost;
            best = k;
        }
    }
    /* only where it pays clearly: the sum leaves out the finer particles
     * each cell also holds, which a broad spread of R (the 1M blobs: 0.93
     * of the sum at the best scale, 1.05x slower counting) makes matter */
    return best_cost < 0.7 * unscaled ? exp2((double)best / SCALE_STEPS) : 1.0;
}

int sphnb__cpu_nested_applies(const sphnb_search_input *in, double Rmax, double Rmin)
{
    if (in->periodic || in->filtered || in->n < 2 || !(Rmax >= 2.0 * Rmin)) return 0;
    /* squares that neither overflow nor underflow: else d2 <= R^2 can hold
     * with d > R (both infinite, or both 0), beyond the cells */
    const double extent = sphnb__cpu_extent(in);
    if (!(Rmin >= 0x1p-480 && Rmax <= 0x1p480 && extent <= 0x1p480)) return 0;
    /* the largest R's cells must number at most 2^20 an axis */
    return extent / Rmax < (double)(((uint64_t)1 << AXIS_BITS) - 2);
}

static void free_nested(nested *N)
{
    sphnb_context *ctx = N->ctx;
    sphnb__free(ctx, N->keys);
    sphnb__free(ctx, N->perm);
    sphnb__free(ctx, N->level_of);
    sphnb__free(ctx, N->slot_R);
    sphnb__free(ctx, N->x);
    sphnb__free(ctx, N->y);
    sphnb__free(ctx, N->z);
    sphnb__free(ctx, N->xo);
    sphnb__free(ctx, N->yo);
    sphnb__free(ctx, N->zo);
    sphnb__free(ctx, N->xd);
    sphnb__free(ctx, N->yd);
    sphnb__free(ctx, N->zd);
    sphnb__free(ctx, N->dir_r2);
    sphnb__free(ctx, N->dir_r2_in);
    sphnb__free(ctx, N->dir_r2_out);
    sphnb__free(ctx, N->work);
    sphnb__free(ctx, N->rows);
    for (int a = 0; a < NESTED_LEVELS; a++) {
        sphnb__free(ctx, N->level[a].cell);
        sphnb__free(ctx, N->level[a].hash_code);
        sphnb__free(ctx, N->level[a].hash_cell);
    }
}

static sphnb_status run_nested(nested *N, uint32_t *counts, uint64_t *pairs, double *phase)
{
    sphnb_context *ctx = N->ctx;
    const sphnb_search_input *in = N->in;
    const size_t n = N->n;
    double t0 = sphnb__now();
    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_GRID, 0.0));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->keys, n, "nested keys"));
    FORWARD_IF_ERROR(
        sphnb__cpu_alloc_padded(ctx, (void **)&N->perm, n, sizeof *N->perm, "sort order"));
    int used = n < 65536 ? 1 : N->threads;
    sphnb__parallel(&used, make_keys, N);
    const int F = N->levels - 1;
    /* key bits: the finest grid's coordinates, three axes, and the level */
    int axis_bits = 1;
    while (axis_bits < AXIS_BITS &&
           (N->extent / N->finest_edge) >= (double)((uint64_t)1 << axis_bits))
        axis_bits++;
    const int key_bits = 3 * axis_bits + LEVEL_BITS;
    double t1 = sphnb__now();
    phase[SPHNB_PHASE_GRID] += t1 - t0;

    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_SORT, 0.0));
    {
        uint64_t *k2;
        uint32_t *v2;
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k2, n, "sort scratch"));
        sphnb_status st = SPHNB_ALLOC(ctx, v2, n + 8, "sort scratch");
        if (st != SPHNB_OK) {
            sphnb__free(ctx, k2);
            return st;
        }
        sphnb__radix_sort(&N->keys, &N->perm, &k2, &v2, n, key_bits, N->threads);
        sphnb__free(ctx, k2);
        sphnb__free(ctx, v2);
    }
    memset(N->perm + n, 0, 8 * sizeof *N->perm); /* the sort's buffer: padding unset */
    /* float positions while the band stays within 1% of the smallest R^2
     * (cpu_sort.c's rule; every larger R is then within it too) */
    N->soa.precision = SPHNB_SOA_DOUBLE;
    {
        const double r2 = N->Rmin * N->Rmin;
        const char *precision = getenv("SPHNB_CPU_PRECISION");
        if (!(precision && strcmp(precision, "double") == 0) &&
            sphnb__cpu_float_band(N->extent, N->Rmin, r2, 0) <= 0.01 * r2 && r2 >= 0x1p-100 &&
            N->C0 * N->C0 <= 0x1p100 && N->extent <= 0x1p60)
            N->soa.precision = SPHNB_SOA_FLOAT;
    }
    const int fp32 = N->soa.precision == SPHNB_SOA_FLOAT;
    const size_t scalar = fp32 ? sizeof(float) : sizeof(double);
    FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, &N->x, n, scalar, "sorted positions"));
    FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, &N->y, n, scalar, "sorted positions"));
    FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, &N->z, n, scalar, "sorted positions"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->level_of, n, "levels"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->slot_R, n, "kernel radii"));
    FORWARD_IF_ERROR(
        sphnb__cpu_alloc_padded(ctx, (void **)&N->dir_r2, n, sizeof(double), "kernel bounds"));
    if (fp32) {
        int all_float32 = 1;
        for (int set = 0; set < in->set_count; set++)
            all_float32 &= in->sets[set].type == SPHNB_FLOAT32;
        if (all_float32) {
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->xo, n, "sorted positions (exact)"));
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->yo, n, "sorted positions (exact)"));
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->zo, n, "sorted positions (exact)"));
        } else {
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->xd, n, "sorted positions (double)"));
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->yd, n, "sorted positions (double)"));
            FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->zd, n, "sorted positions (double)"));
        }
        FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, (void **)&N->dir_r2_in, n, sizeof(float),
                                                 "kernel bounds"));
        FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, (void **)&N->dir_r2_out, n, sizeof(float),
                                                 "kernel bounds"));
    }
    used = n < 65536 ? 1 : N->threads;
    sphnb__parallel(&used, gather_sorted, N);
    sphnb_soa *soa = &N->soa;
    soa->x = N->x;
    soa->y = N->y;
    soa->z = N->z;
    soa->perm = N->perm;
    soa->xo = N->xo;
    soa->yo = N->yo;
    soa->zo = N->zo;
    soa->xd = fp32 ? N->xd : N->x;
    soa->yd = fp32 ? N->yd : N->y;
    soa->zd = fp32 ? N->zd : N->z;
    soa->r2 = N->C0 * N->C0;
    soa->dir_r2 = N->dir_r2;
    soa->dir_r2_in = N->dir_r2_in;
    soa->dir_r2_out = N->dir_r2_out;
    soa->dir_definition = in->definition;
    soa->dir_strict = in->strict;
    double t2 = sphnb__now();
    phase[SPHNB_PHASE_SORT] += t2 - t1;

    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_COUNT, 0.0));
    for (int a = 0; a <= F; a++) {
        nested_level *V = &N->level[a];
        V->soa = *soa;
        /* the mean's M is at most c_a: the float d2's band at that scale
         * twice, and fl(M)^2's error with room (as cpu_backend.c) */
        V->soa.mean_band = (float)(2.0 * V->band + V->edge * V->edge * 0x1p-18);
    }
    cells_job cells = {N, 1};
    used = N->levels < N->threads ? N->levels : N->threads;
    sphnb__parallel(&used, find_cells, &cells);
    for (int a = 0; a <= F; a++) {
        nested_level *V = &N->level[a];
        uint64_t capacity = 1;
        while (capacity < 2 * (uint64_t)V->cells + 2) capacity <<= 1;
        V->hash_mask = capacity - 1;
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, V->cell, V->cells + 1, "nested cells"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, V->hash_code, capacity, "nested cell hash"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, V->hash_cell, capacity, "nested cell hash"));
    }
    cells.count_only = 0;
    used = N->levels < N->threads ? N->levels : N->threads;
    sphnb__parallel(&used, find_cells, &cells);
    size_t work = 0;
    for (int a = 0; a <= F; a++)
        for (size_t c = 0; c < N->level[a].cells; c++)
            work += N->level[a].cell[c].own_end > N->level[a].cell[c].begin;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->work, work + 1, "nested work"));
    N->work_count = 0;
    for (int a = 0; a <= F; a++)
        for (size_t c = 0; c < N->level[a].cells; c++)
            if (N->level[a].cell[c].own_end > N->level[a].cell[c].begin)
                N->work[N->work_count++] = (uint64_t)a << 32 | c;
    const size_t row_entries = (size_t)N->threads * (n + 8);
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N->rows, row_entries, "thread counts"));
    memset(N->rows, 0, row_entries * sizeof *N->rows);
    N->next_work = 0;
    used = N->threads;
    sphnb__parallel(&used, count_share, N);
    *pairs = 0;
    for (int t = 0; t < used; t++) *pairs += N->pairs[t];
    sum_job sum = {N, counts};
    used = n < 65536 ? 1 : N->threads;
    sphnb__parallel(&used, sum_rows, &sum);
    phase[SPHNB_PHASE_COUNT] += sphnb__now() - t2;
    return sphnb__progress(ctx, SPHNB_PHASE_COUNT, 1.0);
}

sphnb_status sphnb__cpu_nested_counts(sphnb_context *ctx, const sphnb_search_input *in,
                                      const double *R, double Rmax, double Rmin,
                                      uint32_t *counts, uint64_t *pairs, double *phase,
                                      double *cell_size)
{
    nested *N;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, N, 1, "nested search"));
    memset(N, 0, sizeof *N);
    N->ctx = ctx;
    N->in = in;
    N->R = R;
    N->n = in->n;
    N->threads = ctx->threads < 1 ? 1 : ctx->threads > 1024 ? 1024 : ctx->threads;
    if (N->n < 4096) N->threads = 1;
    /* at most 256 MB of thread rows */
    while (N->threads > 1 && (double)N->threads * (double)(N->n + 8) * 4.0 > 256e6) N->threads--;
    N->kernels = sphnb__cpu_kernels();
    N->extent = sphnb__cpu_extent(in);
    N->C0 = Rmax * choose_scale(R, N->n, Rmax) * (1.0 + 0x1p-20);
    N->Rmin = Rmin;
    int F = 0;
    while (F + 1 < NESTED_LEVELS && ldexp(N->C0, -(F + 1)) >= Rmin &&
           N->extent / ldexp(N->C0, -(F + 1)) < (double)(((uint64_t)1 << AXIS_BITS) - 2))
        F++;
    N->levels = F + 1;
    *cell_size = N->C0;
    N->finest_edge = ldexp(N->C0, -F);
    for (int a = 0; a <= F; a++) {
        N->level[a].edge = ldexp(N->C0, -a);
        N->level[a].band = sphnb__cpu_float_band(N->extent, N->level[a].edge,
                                                 N->level[a].edge * N->level[a].edge, 0);
    }
    sphnb_status st = run_nested(N, counts, pairs, phase);
    free_nested(N);
    sphnb__free(ctx, N);
    return st;
}
