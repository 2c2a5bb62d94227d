/*
 * GLSL backend: Zhao, Li and Zhan's (2010) GPU neighbour search as a chain of
 * fragment passes (glsl_passes.c, shaders/), made exact.
 *
 * Phases:
 *   1. grid (host, double) - the CPU backend's cell edge h >= r (or
 *              h >= r / 2 and a 5-cell stencil where cells of r would hold
 *              12 particles or more) and key layout (degenerate axes dropped,
 *              fastest field = smallest extent). Each particle's position
 *              becomes its integer cell coordinates plus its position inside
 *              the cell in units of h, both relative to the bounding box
 *              corner: the float positions the GPU sees are accurate to
 *              ~2^-24 h wherever the data sits.
 *   2. GPU     - grid map, bitonic sort of (key, index), cell ranges (a
 *              dense table of cell starts, or per-cell row ranges for sparse
 *              domains), reorder into cell order, neighbour map: per particle
 *              up to K = glsl_row_width candidate indices (28 per draw) and
 *              the exact number of candidates.
 *   3. complete (host) - candidates whose float squared distance lies
 *              within a band around r^2 far wider than the float error are
 *              re-decided in double with the caller's coordinates, exactly as
 *              the neighbour definition says; every other float decision is
 *              already the exact one. Particles with more than K candidates
 *              get wider rows (more draws, on a GPU) and past that are
 *              searched again on the CPU over the GPU's sorted cells; in
 *              capped mode they keep their first K candidates instead.
 *   4. emit    - counts, then per particle its neighbours sorted ascending
 *              (lists), and the pairs (i, j), i < j, in order of i.
 * The result is therefore the CPU backend's, bit for bit.
 */
#include "glsl_internal.h"
#include "writer.h"

#include <float.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* AUTO runs GLSL from this many particles on, on a hardware GPU only. */
#define GLSL_AUTO_MIN_PARTICLES 131072u
/* Widest texture used for slot-indexed data unless N needs more. */
#define GLSL_WIDTH_LOG2 12

/* ---- lifecycle ---- */

static sphnb_status glsl_init(sphnb_context *ctx)
{
    char message[SPHNB_ERROR_CAPACITY];
    sphnb_gl_worker *w = NULL;
    sphnb_status st = sphnb__gl_worker_start(ctx->config.glsl_device, &w, message,
                                             sizeof message);
    RETURN_ERROR_IF(st != SPHNB_OK, ctx, st, "%s", message);
    ctx->backend_state[SPHNB_BACKEND_GLSL] = w;
    return SPHNB_OK;
}

static void glsl_shutdown(sphnb_context *ctx)
{
    sphnb__gl_worker_stop(ctx->backend_state[SPHNB_BACKEND_GLSL]);
    ctx->backend_state[SPHNB_BACKEND_GLSL] = NULL;
}

static pthread_mutex_t auto_lock = PTHREAD_MUTEX_INITIALIZER;
static int auto_start_failed;

static int glsl_auto_choice(sphnb_context *ctx, const sphnb_search_input *in,
                            const char **reason)
{
    if (in->periodic) { /* the CPU's walk wraps; here the box would cost images */
        *reason = "auto: periodic box, searched by the CPU backend";
        return 0;
    }
    int probe = sphnb__gl_probe(); /* once per process, no context created */
    if (probe == 0) {
        *reason = "auto: GLSL unavailable (no EGL device could be found), using CPU";
        return 0;
    }
    if (probe == 1) {
        *reason = "auto: only a software EGL device (llvmpipe), CPU is faster";
        return 0;
    }
    if (in->n < GLSL_AUTO_MIN_PARTICLES) {
        *reason = "auto: fewer than 131072 particles, CPU is faster";
        return 0;
    }
    if (!ctx->backend_state[SPHNB_BACKEND_GLSL]) {
        /* A GPU that is listed but cannot be used (a container without
         * access to it) fails once per process, not once per search. */
        pthread_mutex_lock(&auto_lock);
        int failed = auto_start_failed;
        pthread_mutex_unlock(&auto_lock);
        if (failed || glsl_init(ctx) != SPHNB_OK) {
            ctx->error[0] = '\0';
            pthread_mutex_lock(&auto_lock);
            auto_start_failed = 1;
            pthread_mutex_unlock(&auto_lock);
            *reason = "auto: GLSL could not start on the GPU, using CPU";
            return 0;
        }
    }
    if (sphnb__gl_worker_is_software(ctx->backend_state[SPHNB_BACKEND_GLSL])) {
        *reason = "auto: the GL context is a software renderer, CPU is faster";
        return 0;
    }
    *reason = "auto: hardware GPU and at least 131072 particles";
    return 1;
}

/* ---- grid ---- */

typedef struct glsl_grid {
    int dims;
    int axis[3];    /* key field f -> axis */
    int channel[3]; /* texture channel c -> axis (key fields first) */
    int shift[3];
    int key_bits;
    double lo[3];
    double h, inv_h;
    double max_cells;
    int reach;      /* cells per radius: 1, or 2 (h = r / 2) */
    double max_hi[3];
    int row_count;
    uint64_t row_low[SPHNB_GLSL_MAX_ROWS], row_high[SPHNB_GLSL_MAX_ROWS];
    int row_cell[SPHNB_GLSL_MAX_ROWS][2];
} glsl_grid;

static int bits_for(uint64_t v)
{
    int b = 0;
    while (b < 64 && (v >> b) != 0) b++;
    return b;
}

/* Cell coordinate, >= reach: margin cells below keep row keys positive. */
static inline int64_t cell_coord(double x, double lo, double inv_h, int reach)
{
    return (int64_t)((x - lo) * inv_h) + reach;
}

/* Grid of cells of edge h = r / reach (inflated as below): two particles
 * within r are at most `reach` cells apart along every axis, so the stencil
 * is (2 reach + 1)^dims cells. 0 when the domain is too wide for 63-bit keys
 * of 32-bit coordinates. */
static int setup_grid(const sphnb_search_input *in, int reach, glsl_grid *g)
{
    double r = in->radius / reach, extent = 0.0;
    for (int a = 0; a < 3; a++) extent = fmax(extent, in->hi[a] - in->lo[a]);
    double cells = extent / r;
    if (!(cells <= 0x1p30)) return 0;
    /* As the CPU backend: h exceeds r / reach by more than the rounding of
     * the cell computation, so the floor of u = (x - lo) / h of two
     * particles within r differ by at most reach. */
    g->h = r * (1.0 + (0x1p-30 + cells * 0x1p-48));
    g->inv_h = 1.0 / g->h;
    g->max_cells = cells + 2.0 * reach;
    g->reach = reach;
    uint64_t max_c[3];
    for (int a = 0; a < 3; a++) {
        g->lo[a] = in->lo[a];
        g->max_hi[a] = in->hi[a];
        max_c[a] = (uint64_t)cell_coord(in->hi[a], in->lo[a], g->inv_h, reach);
    }
    int order[3] = {0, 1, 2};
    for (int i = 0; i < 3; i++)
        for (int j = i + 1; j < 3; j++)
            if (max_c[order[j]] < max_c[order[i]]) {
                int t = order[i];
                order[i] = order[j];
                order[j] = t;
            }
    g->dims = 0;
    for (int i = 0; i < 3; i++)
        if (max_c[order[i]] > (uint64_t)reach) g->axis[g->dims++] = order[i];
    int c = 0, bits = 0;
    for (int f = 0; f < g->dims; f++) {
        g->channel[c++] = g->axis[f];
        g->shift[f] = bits;
        bits += bits_for(max_c[g->axis[f]] + (uint64_t)reach); /* and a margin above */
    }
    if (bits > 63) return 0;
    g->key_bits = bits;
    for (int a = 0; a < 3; a++) {
        int used = 0;
        for (int f = 0; f < g->dims; f++) used |= g->axis[f] == a;
        if (!used) g->channel[c++] = a;
    }
    for (int f = g->dims; f < 3; f++) g->shift[f] = 0;
    /* Stencil rows: cells (d1, d2) along fields 1 and 2; each row spans
     * field 0 from -reach to +reach, one contiguous key range. */
    int e0 = g->dims > 0 ? reach : 0, e1 = g->dims > 1 ? reach : 0,
        e2 = g->dims > 2 ? reach : 0;
    uint64_t s1 = e1 ? (uint64_t)1 << g->shift[1] : 0, s2 = e2 ? (uint64_t)1 << g->shift[2] : 0;
    g->row_count = 0;
    for (int d2 = -e2; d2 <= e2; d2++)
        for (int d1 = -e1; d1 <= e1; d1++) {
            uint64_t off = (uint64_t)(int64_t)d1 * s1 + (uint64_t)(int64_t)d2 * s2;
            g->row_low[g->row_count] = off - (uint64_t)e0;
            g->row_high[g->row_count] = off + (uint64_t)e0 + 1u;
            g->row_cell[g->row_count][0] = d1;
            g->row_cell[g->row_count][1] = d2;
            g->row_count++;
        }
    return 1;
}

/* ---- the search ---- */

typedef struct glsl_search {
    sphnb_context *ctx;
    const sphnb_search_input *in;
    sphnb_writer *out; /* where the pairs go */
    sphnb_gl_worker *worker;
    glsl_grid g;
    sphnb_gl_job job;
    size_t texels;    /* used_rows * width */
    double r2;
    uint32_t k;       /* row width */
    int capped;       /* keep the first k candidates of longer rows */
    uint64_t truncated, cut;
    uint32_t *cells;  /* upload */
    float *offsets;   /* upload */
    uint32_t *readback[8];
    /* completion, by sorted slot */
    uint32_t *total;    /* candidates */
    uint32_t *order;    /* slot -> original index */
    uint64_t *kept_at;  /* [n + 1] */
    uint32_t *kept_n;
    uint32_t *kept;
    uint32_t *slot_of;  /* original index -> slot */
    uint32_t *long_rows; /* slots with more than K candidates */
    size_t long_count;
    uint64_t *long_at;   /* [long_count + 1] */
    uint32_t *long_list;
    uint64_t *sorted_keys;
    uint32_t *counts;   /* row lengths (both directions), by original index */
    /* point sets / masks (all NULL when the search is not filtered), by
     * original index: the candidate sets a particle queries, its own set bit
     * as a candidate; the particles that take part in an active relation
     * (compact slot -> original index) and how many; directed counts */
    uint32_t *qrow, *cbit;
    uint32_t *ids;
    size_t active;
    uint32_t *roles;    /* upload */
    uint32_t *directed;
    uint64_t redecided;
    int threads;
    uint64_t *pair_at;      /* [n + 1] first pair of each particle */
    uint32_t *emit_buffers; /* 2 * emit_buffer_size per thread */
    size_t emit_buffer_size;
} glsl_search;

typedef struct job_call {
    sphnb_gl_worker *worker;
    sphnb_gl_job *job;
} job_call;

static void run_on_gl_thread(void *arg)
{
    job_call *c = arg;
    sphnb__gl_run_job(sphnb__gl_worker_state(c->worker), c->job);
}

static sphnb_status gl_job(glsl_search *s, int op, uint32_t chunk)
{
    s->job.op = op;
    s->job.chunk = chunk;
    job_call call = {s->worker, &s->job};
    char why[SPHNB_ERROR_CAPACITY];
    RETURN_ERROR_IF(!sphnb__gl_worker_run(s->worker, run_on_gl_thread, &call, why, sizeof why),
                    s->ctx, SPHNB_ERR_BACKEND_UNAVAILABLE, "%s", why);
    RETURN_ERROR_IF(s->job.failed, s->ctx, SPHNB_ERR_BACKEND_FAILURE, "%s", s->job.message);
    return SPHNB_OK;
}

/* The original index of the particle uploaded as `c` (the GPU sees only
 * the particles that take part in an active relation). */
static inline uint32_t original(const glsl_search *s, uint32_t c)
{
    return s->ids ? s->ids[c] : c;
}

/* Whether i and j are searched at all: the pair is active in at least one
 * direction (always, unfiltered). */
static inline int pair_active(const glsl_search *s, uint32_t i, uint32_t j)
{
    return !s->qrow || ((s->qrow[i] & s->cbit[j]) | (s->qrow[j] & s->cbit[i])) != 0;
}

/* The pair test: d2 <= r2, or with per-particle R (in->candidate_R) d2 <=
 * the larger of R_i^2 and R_j^2, exactly, so that rows stay symmetric
 * whether the GPU or the CPU (long rows) decided them. */
static inline int exact_neighbour(const sphnb_search_input *in, size_t i, size_t j, double r2)
{
    double dx = sphnb__coord(in, i, 0) - sphnb__coord(in, j, 0);
    double dy = sphnb__coord(in, i, 1) - sphnb__coord(in, j, 1);
    double dz = sphnb__coord(in, i, 2) - sphnb__coord(in, j, 2);
    if (in->candidate_R) {
        const double Ri = in->candidate_R[i], Rj = in->candidate_R[j];
        r2 = Ri > Rj ? Ri * Ri : Rj * Rj;
    }
    return dx * dx + dy * dy + dz * dz <= r2;
}

static void fill_uploads_part(void *arg, int t_, int threads)
{
    glsl_search *s = arg;
    const glsl_grid *g = &s->g;
    const sphnb_search_input *in = s->in;
    size_t b, e;
    sphnb__split(s->active, threads, t_, &b, &e);
    for (size_t slot = b; slot < e; slot++) {
        size_t t = sphnb__glsl_texel(slot, s->job.width_log2);
        uint32_t i = original(s, (uint32_t)slot);
        if (s->roles) {
            s->roles[2 * t] = s->qrow[i];
            s->roles[2 * t + 1] = s->cbit[i];
        }
        uint32_t *c = s->cells + 4 * t;
        float *o = s->offsets + 4 * t;
        for (int ch = 0; ch < 3; ch++) {
            int a = g->channel[ch];
            double u = (sphnb__coord(in, i, a) - g->lo[a]) * g->inv_h;
            int64_t cell = (int64_t)u;
            double f = u - (double)cell; /* exact: position inside the cell, [0, 1) */
            int64_t coord = cell + g->reach;
            if (ch < g->dims) c[ch] = (uint32_t)coord;
            /* field 0: the cell coordinate modulo 4 reach rides along, so the
             * neighbour map recovers the cell offset from the position */
            if (ch == 0 && g->dims > 0) f += (double)(coord & (4 * g->reach - 1));
            o[ch] = (float)f;
        }
        for (int ch = g->dims; ch < 3; ch++) c[ch] = 0;
        c[3] = 0;
        o[3] = 0.0f;
        if (in->candidate_R) { /* (R / h)^2: far inside float range (R <= r) */
            const double u = in->candidate_R[i] * g->inv_h;
            o[3] = (float)(u * u);
        }
    }
}

/* Cell coordinates and in-cell positions (and roles) of every particle that
 * the GPU sees, in double, into the upload arrays (uploaded particle c at
 * its texel), particles split by thread. */
static void fill_uploads(glsl_search *s)
{
    int threads = s->threads;
    sphnb__parallel(&threads, fill_uploads_part, s);
}

/* Entries [from, to) of the rows in the last read-back draw (chunk c). */
/* Row entries kept for `slot`: its candidates, the first k if capped, none
 * if its row is completed on the CPU instead. */
static inline uint32_t row_cap(const glsl_search *s, size_t slot)
{
    uint32_t total = s->total[slot];
    return total <= s->k ? total : (s->capped ? s->k : 0);
}

typedef struct chunk_job {
    glsl_search *s;
    uint32_t chunk;
    uint64_t redecided[1024];
} chunk_job;

/* Entries of the rows in the last read-back draw, slots split by thread:
 * band entries are re-decided in double, the others kept as they are. */
static void take_chunk_part(void *arg, int t, int threads)
{
    chunk_job *job = arg;
    glsl_search *s = job->s;
    const uint32_t *meta = s->readback[7];
    uint32_t first = job->chunk * SPHNB_GLSL_CHUNK;
    uint64_t redecided = 0;
    size_t b, e;
    sphnb__split(s->in->n, threads, t, &b, &e);
    for (size_t slot = b; slot < e; slot++) {
        uint32_t cap = row_cap(s, slot);
        if (cap <= first) continue;
        uint32_t last = cap - first < SPHNB_GLSL_CHUNK ? cap - first : SPHNB_GLSL_CHUNK;
        size_t tx = sphnb__glsl_texel(slot, s->job.width_log2);
        uint32_t mask = meta[4 * tx + 2], i = s->order[slot];
        uint32_t *out = s->kept + s->kept_at[slot];
        uint32_t w = s->kept_n[slot];
        for (uint32_t q = 0; q < last; q++) {
            uint32_t j = original(s, s->readback[q >> 2][4 * tx + (q & 3)]);
            if ((mask >> q) & 1u) {
                redecided++;
                if (!exact_neighbour(s->in, i, j, s->r2)) continue;
            }
            out[w++] = j;
        }
        s->kept_n[slot] = w;
    }
    job->redecided[t] = redecided;
}

static void take_chunk(glsl_search *s, uint32_t chunk)
{
    chunk_job job;
    job.s = s;
    job.chunk = chunk;
    int threads = s->threads;
    sphnb__parallel(&threads, take_chunk_part, &job);
    for (int t = 0; t < threads; t++) s->redecided += job.redecided[t];
}

static inline size_t lower_bound64(const uint64_t *keys, size_t n, uint64_t key)
{
    return sphnb__lower_bound_u64(keys, n, key);
}

/* Neighbours of the particle in `slot` (pairs active in either direction),
 * found on the CPU over the GPU's sorted cells and decided in double; written
 * to out (if not NULL), counted. */
static uint64_t search_long_row(const glsl_search *s, size_t slot, uint32_t *out)
{
    uint64_t key = s->sorted_keys[slot], found = 0;
    uint32_t i = s->order[slot];
    for (int r = 0; r < s->g.row_count; r++) {
        size_t b = lower_bound64(s->sorted_keys, s->active, key + s->g.row_low[r]);
        size_t e = lower_bound64(s->sorted_keys, s->active, key + s->g.row_high[r]);
        for (size_t j = b; j < e; j++) {
            if (j == slot || !pair_active(s, i, s->order[j]) ||
                !exact_neighbour(s->in, i, s->order[j], s->r2))
                continue;
            if (out) out[found] = s->order[j];
            found++;
        }
    }
    return found;
}

/* Long rows split by thread: first their lengths, then their entries. */
static void count_long_rows(void *arg, int t, int threads)
{
    glsl_search *s = arg;
    size_t b, e;
    sphnb__split(s->long_count, threads, t, &b, &e);
    for (size_t q = b; q < e; q++) s->long_at[q] = search_long_row(s, s->long_rows[q], NULL);
}

static void fill_long_rows(void *arg, int t, int threads)
{
    glsl_search *s = arg;
    size_t b, e;
    sphnb__split(s->long_count, threads, t, &b, &e);
    for (size_t q = b; q < e; q++)
        search_long_row(s, s->long_rows[q], s->long_list + s->long_at[q]);
}

static sphnb_status complete_long_rows(glsl_search *s)
{
    sphnb_context *ctx = s->ctx;
    s->job.sorted = s->readback[0]; /* free again after the last draw */
    FORWARD_IF_ERROR(gl_job(s, 2, 0));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->sorted_keys, s->active, "sorted keys"));
    for (size_t k = 0; k < s->active; k++) {
        const uint32_t *e = s->readback[0] + 4 * sphnb__glsl_texel(k, s->job.width_log2);
        s->sorted_keys[k] = (uint64_t)e[0] << 32 | e[1];
        RETURN_ERROR_IF(e[2] >= s->active || original(s, e[2]) != s->order[k], ctx,
                        SPHNB_ERR_BACKEND_FAILURE,
                        "GLSL: sorted entries disagree between read-backs (internal error)");
    }
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->long_at, s->long_count + 1, "long row offsets"));
    int threads = s->threads;
    sphnb__parallel(&threads, count_long_rows, s);
    uint64_t total = 0;
    for (size_t q = 0; q <= s->long_count; q++) {
        uint64_t m = q < s->long_count ? s->long_at[q] : 0;
        s->long_at[q] = total;
        total += m;
    }
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->long_list, total, "long rows"));
    threads = s->threads;
    sphnb__parallel(&threads, fill_long_rows, s);
    return SPHNB_OK;
}

/* The neighbours of original particle i (unsorted) and how many. */
static const uint32_t *neighbours_of(const glsl_search *s, uint32_t i, size_t *m)
{
    uint32_t slot = s->slot_of[i];
    if (s->total[slot] <= s->k || s->capped) {
        *m = s->kept_n[slot];
        return s->kept + s->kept_at[slot];
    }
    /* long rows are listed by slot: find this one */
    size_t lo = 0, hi = s->long_count;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (s->long_rows[mid] < slot)
            lo = mid + 1;
        else
            hi = mid;
    }
    *m = (size_t)(s->long_at[lo + 1] - s->long_at[lo]);
    return s->long_list + s->long_at[lo];
}

/* Whether i looks for neighbours in j's set and j is a candidate (always,
 * unfiltered): j then belongs in i's list and count. */
static inline int looks_at(const glsl_search *s, uint32_t i, uint32_t j)
{
    return !s->qrow || (s->qrow[i] & s->cbit[j]) != 0;
}

/* Emit, particles split by thread: each writes its own list segment and
 * pair segment (offsets from the counts), so the output is the same for
 * every thread count. A row holds i's neighbours j with the pair active in
 * either direction: the pairs are its entries above i, the list and count of
 * i the entries that i looks at. */
static void low_counts_part(void *arg, int t, int threads)
{
    glsl_search *s = arg;
    size_t b, e;
    sphnb__split(s->in->n, threads, t, &b, &e);
    for (size_t i = b; i < e; i++) {
        size_t m;
        const uint32_t *list = neighbours_of(s, (uint32_t)i, &m);
        uint64_t low = 0;
        for (size_t q = 0; q < m; q++) low += list[q] > i;
        s->pair_at[i] = low;
        if (s->directed) {
            uint32_t seen = 0;
            if (s->qrow[i])
                for (size_t q = 0; q < m; q++) seen += looks_at(s, (uint32_t)i, list[q]);
            s->directed[i] = seen;
        }
    }
}

/* Each particle's first pair (s->pair_at) and, filtered, its count of the
 * neighbours it looks at (s->directed); the number of pairs. */
static sphnb_status pair_offsets(glsl_search *s, uint64_t *pair_total)
{
    size_t n = s->in->n;
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->pair_at, n + 1, "pair offsets"));
    if (s->qrow) FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->directed, n, "counts"));
    int threads = s->threads;
    sphnb__parallel(&threads, low_counts_part, s);
    *pair_total = sphnb__prefix_sum_in_place(s->pair_at, n);
    return SPHNB_OK;
}

static void emit_part(void *arg, int t, int threads)
{
    glsl_search *s = arg;
    sphnb_context *ctx = s->ctx;
    unsigned what = s->in->what;
    uint32_t *buf = s->emit_buffers + (size_t)t * 2 * s->emit_buffer_size;
    uint32_t *scratch = buf + s->emit_buffer_size;
    size_t b, e;
    sphnb__split(s->in->n, threads, t, &b, &e);
    for (size_t i = b; i < e; i++) {
        size_t m;
        const uint32_t *list = neighbours_of(s, (uint32_t)i, &m);
        sphnb__put_segment(buf, list, m, 1, scratch);
        if ((what & SPHNB_LISTS) && !s->qrow) {
            memcpy(ctx->list_indices + ctx->list_offsets[i], buf, m * sizeof *buf);
        } else if (what & SPHNB_LISTS) {
            uint32_t *out = ctx->list_indices + ctx->list_offsets[i];
            for (size_t q = 0; q < m; q++)
                if (looks_at(s, (uint32_t)i, buf[q])) *out++ = buf[q];
        }
        if (what & SPHNB_PAIRS) {
            size_t q = 0;
            while (q < m && buf[q] < i) q++;
            sphnb__put_pair_row(ctx->pairs + 2 * s->pair_at[i], (uint32_t)i, buf + q, m - q);
        }
    }
}

/* Pairs and lists, after pair_offsets(). */
static sphnb_status emit(glsl_search *s, uint64_t pair_total)
{
    sphnb_context *ctx = s->ctx;
    size_t n = s->in->n;
    unsigned what = s->in->what;
    const uint32_t *listed = s->directed ? s->directed : s->counts;
    uint64_t entries = 0; /* row entries (both directions) */
    uint32_t widest = 0;
    for (size_t i = 0; i < n; i++) {
        entries += s->counts[i];
        if (s->counts[i] > widest) widest = s->counts[i];
    }
    RETURN_ERROR_IF(!s->capped && (entries % 2 != 0 || pair_total != entries / 2), ctx,
                    SPHNB_ERR_BACKEND_FAILURE,
                    "GLSL: neighbour relation is not symmetric (internal error)");
    /* pairs and lists checked together, as on every backend; the pairs
     * are an array (the writer hands them to a sink after the search) */
    FORWARD_IF_ERROR(sphnb__writer_open(ctx, s->out, what, n, pair_total, listed, 1, NULL));
    s->emit_buffer_size = (size_t)widest + 1;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->emit_buffers,
                                 (size_t)s->threads * 2 * s->emit_buffer_size,
                                 "neighbour buffers"));
    int threads = s->threads;
    sphnb__parallel(&threads, emit_part, s);
    return SPHNB_OK;
}

/* Roles of every particle of a filtered search: the candidate sets it
 * queries, its own set bit as a candidate, and whether it takes part in an
 * active relation at all (it queries a set that offers candidates, or is a
 * candidate of a set that some particle queries). Only those go to the GPU,
 * in ascending index order; the others never enter a pass. */
static sphnb_status prepare_roles(glsl_search *s)
{
    const sphnb_search_input *in = s->in;
    size_t n = in->n;
    s->active = n;
    if (!in->filtered) return SPHNB_OK;
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->qrow, n, "query roles"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->cbit, n, "candidate roles"));
    uint32_t queried = 0, offered = 0;
    for (int set = 0; set < in->set_count; set++) {
        const uint8_t *mask = in->sets[set].mask;
        size_t first = in->set_offset[set];
        for (size_t i = first; i < in->set_offset[set + 1]; i++) {
            unsigned role = mask ? mask[i - first] & 3u : 3u;
            s->qrow[i] = (role & SPHNB_MASK_QUERY) ? in->active_row[set] : 0u;
            s->cbit[i] = (role & SPHNB_MASK_CANDIDATE) ? 1u << set : 0u;
            queried |= s->qrow[i];
            offered |= s->cbit[i];
        }
    }
    size_t active = 0;
    for (size_t i = 0; i < n; i++)
        active += ((s->qrow[i] & offered) | (s->cbit[i] & queried)) != 0;
    s->active = active;
    if (active == n) return SPHNB_OK; /* uploaded particle c is particle c */
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->ids, active ? active : 1, "active particles"));
    for (size_t i = 0, c = 0; i < n; i++)
        if ((s->qrow[i] & offered) | (s->cbit[i] & queried)) s->ids[c++] = (uint32_t)i;
    return SPHNB_OK;
}

/* No particle takes part in an active relation: no neighbours, no pairs. */
static sphnb_status empty_result(glsl_search *s, sphnb_result *res)
{
    sphnb_context *ctx = s->ctx;
    size_t n = s->in->n;
    unsigned what = s->in->what;
    uint32_t *counts = NULL;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, counts, n, "counts"));
    memset(counts, 0, n * sizeof *counts);
    sphnb_status st = sphnb__writer_open(ctx, s->out, what, n, 0, counts, 1, NULL);
    if (st != SPHNB_OK) {
        sphnb__free(ctx, counts);
        return st;
    }
    res->n = n;
    res->dimensions = 0;
    res->threads = 1;
    return sphnb__finish_counts(ctx, res, counts, what);
}

/* Cells of the grid's bounding box per particle (along its axes). */
static double cells_per_particle(const glsl_grid *g, size_t n)
{
    double cells = 1.0;
    for (int f = 0; f < g->dims; f++) {
        int a = g->axis[f];
        cells *= fmax(1.0, (g->max_hi[a] - g->lo[a]) * g->inv_h);
    }
    return cells / (double)n;
}

/* Whether exact mode widens rows on this device: yes on a GPU; not on a
 * software renderer, where the "GPU" is the CPU and completing long rows on
 * the CPU directly was cheaper (measured on llvmpipe). SPHNB_GLSL_WIDEN=1 or
 * 0 forces it (the tests use it). */
static int widen_rows(const glsl_search *s)
{
    const char *env = getenv("SPHNB_GLSL_WIDEN");
    if (env && *env) return strcmp(env, "0") != 0;
    return !sphnb__gl_worker_is_software(s->worker);
}

/* Exact mode on a GPU: when many rows are longer than K, more draws (a
 * wider row, each later draw resuming where the previous one stopped) beat
 * the CPU: widen in steps of one draw until at most max(64, n / 256)
 * particles are left for the CPU, up to 16 draws. */
static uint32_t wider_rows(const glsl_search *s)
{
    size_t n = s->in->n, allowed = n / 256 > 64 ? n / 256 : 64;
    uint32_t k = s->k;
    for (;;) {
        size_t longer = 0;
        for (size_t slot = 0; slot < n; slot++) longer += s->total[slot] > k;
        if (longer <= allowed || k >= 16 * SPHNB_GLSL_CHUNK) return k;
        k = (k / SPHNB_GLSL_CHUNK + 1) * SPHNB_GLSL_CHUNK;
    }
}

/* Whether the cell-start table over the whole key space stays small. */
static int dense_table(const glsl_grid *g, int size_log2)
{
    return g->key_bits <= 26 && g->key_bits <= size_log2 + 3;
}

/* Power-of-two sort size (>= 16, one 4 x 4 tile) and texture width for n
 * slots; 0 when they do not fit in max_texture x max_texture. */
static int texture_geometry(size_t n, int max_texture, int *size_log2, int *width_log2)
{
    int max_log2 = 0;
    while ((1 << (max_log2 + 1)) <= max_texture && max_log2 < 14) max_log2++;
    int sl = 4;
    while (((size_t)1 << sl) < n) sl++;
    int wl = sl - 2 < GLSL_WIDTH_LOG2 ? sl - 2 : GLSL_WIDTH_LOG2;
    if (sl - wl > max_log2) wl = max_log2;
    *size_log2 = sl;
    *width_log2 = wl;
    return wl >= 2 && wl <= max_log2 && sl - wl <= max_log2;
}

static sphnb_status run(glsl_search *s, sphnb_result *res)
{
    sphnb_context *ctx = s->ctx;
    const sphnb_search_input *in = s->in;
    size_t n = in->n, active = s->active; /* the GPU sees `active` particles */
    double t0 = sphnb__now();
    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_GRID, 0.0));

    int size_log2, width_log2;
    texture_geometry(active, sphnb__gl_worker_max_texture(s->worker), &size_log2, &width_log2);
    sphnb_gl_job *job = &s->job;
    job->n = (uint32_t)active;
    job->size = (uint32_t)1 << size_log2;
    job->width_log2 = width_log2;
    job->height = job->size >> width_log2;
    size_t width = (size_t)1 << width_log2;
    job->used_rows = (uint32_t)(((((active - 1) >> 4) >> (width_log2 - 2)) + 1) * 4);
    s->texels = (size_t)job->used_rows * width;
    for (int f = 0; f < 3; f++) job->field_shift[f] = (uint32_t)s->g.shift[f];
    /* Cell ranges from a dense table of cell starts when the key space is
     * small (a domain full of particles), else per occupied cell. */
    job->dense = dense_table(&s->g, size_log2);
    if (job->dense) {
        job->table_size = (uint32_t)1 << s->g.key_bits;
        job->table_width_log2 = s->g.key_bits < GLSL_WIDTH_LOG2 ? s->g.key_bits : GLSL_WIDTH_LOG2;
        job->table_height = job->table_size >> job->table_width_log2;
    }
    job->row_count = s->g.row_count;
    for (int r = 0; r < s->g.row_count; r++) {
        job->row_low[r][0] = (uint32_t)(s->g.row_low[r] >> 32);
        job->row_low[r][1] = (uint32_t)s->g.row_low[r];
        job->row_high[r][0] = (uint32_t)(s->g.row_high[r] >> 32);
        job->row_high[r][1] = (uint32_t)s->g.row_high[r];
        job->row_cell[r][0] = s->g.row_cell[r][0];
        job->row_cell[r][1] = s->g.row_cell[r][1];
    }
    /* Rounding band, in cell units squared: much wider than the float error
     * of the GPU's distance (a few 2^-23 per axis) plus the double error of
     * the in-cell positions (max_cells * 2^-51 per axis). */
    double R = (in->radius * s->g.inv_h) * (in->radius * s->g.inv_h);
    double tol = 0x1p-14 * R + s->g.max_cells * 0x1p-44;
    job->wrap = 4.0f * (float)s->g.reach;
    job->band_low = (float)(R - tol);
    job->band_high = (float)(R + tol);
    /* per-particle R <= r: the same absolute error bound, so the same tol
     * around each pair's (max R / h)^2 (its float rounding, 2^-24 of it,
     * far below tol >= 2^-14 r^2 / h^2) */
    job->per_particle = in->candidate_R != NULL;
    job->band_tol = (float)tol;

    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->cells, 4 * s->texels, "cell coordinates"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->offsets, 4 * s->texels, "in-cell positions"));
    for (int a = 0; a < 8; a++)
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->readback[a], 4 * s->texels, "neighbour map"));
    for (int a = 0; a < 7; a++) job->indices[a] = s->readback[a];
    job->meta = s->readback[7];
    job->cell_coords = s->cells;
    job->offsets = s->offsets;
    job->filtered = s->qrow != NULL;
    if (job->filtered) FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->roles, 2 * s->texels, "roles"));
    job->roles = s->roles;
    fill_uploads(s);
    double t1 = sphnb__now();
    res->phase_seconds[SPHNB_PHASE_GRID] = t1 - t0;

    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_SORT, 0.0));
    FORWARD_IF_ERROR(gl_job(s, 0, 0));
    sphnb__free(ctx, s->cells);
    sphnb__free(ctx, s->offsets);
    sphnb__free(ctx, s->roles);
    s->cells = NULL;
    s->offsets = NULL;
    s->roles = NULL;
    double t2 = sphnb__now();
    const double *js = job->seconds;
    res->phase_seconds[SPHNB_PHASE_GRID] += js[SPHNB_GLSL_UPLOAD] + js[SPHNB_GLSL_GRID_MAP];
    res->phase_seconds[SPHNB_PHASE_SORT] = js[SPHNB_GLSL_SORT] + js[SPHNB_GLSL_CELL_RANGES] +
                                           js[SPHNB_GLSL_REORDER];
    double first_map = js[SPHNB_GLSL_NEIGHBOUR_MAP] + js[SPHNB_GLSL_READBACK];

    /* counts, then the rows, draw by draw */
    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_COUNT, 0.0));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->total, n, "candidate counts"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->order, n, "sorted order"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->kept_at, n + 1, "row offsets"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->kept_n, n, "row lengths"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->slot_of, n, "slot of particle"));
    uint64_t at = 0;
    uint32_t widest = 0;
    const uint32_t *meta = s->readback[7];
    for (size_t slot = 0; slot < active; slot++) {
        size_t t = sphnb__glsl_texel(slot, width_log2);
        uint32_t c = meta[4 * t], total = meta[4 * t + 1];
        RETURN_ERROR_IF(c >= active, ctx, SPHNB_ERR_BACKEND_FAILURE,
                        "GLSL: the neighbour map names particle %u of %zu (internal error)", c,
                        active);
        uint32_t i = original(s, c);
        s->order[slot] = i;
        s->slot_of[i] = (uint32_t)slot;
        s->total[slot] = total;
    }
    /* the particles in no active relation follow, with empty rows */
    for (size_t i = 0, c = 0, slot = active; slot < n; i++) {
        if (c < active && s->ids[c] == i) {
            c++;
            continue;
        }
        s->order[slot] = (uint32_t)i;
        s->slot_of[i] = (uint32_t)slot;
        s->total[slot++] = 0;
    }
    if (!s->capped && widen_rows(s)) s->k = wider_rows(s);
    for (size_t slot = 0; slot < n; slot++) {
        uint32_t total = s->total[slot];
        s->kept_at[slot] = at;
        s->kept_n[slot] = 0;
        if (total <= s->k) {
            at += total;
            if (total > widest) widest = total;
        } else if (s->capped) {
            at += s->k;
            widest = s->k;
            s->truncated++;
            s->cut += total - s->k;
        } else {
            s->long_count++;
        }
    }
    s->kept_at[n] = at;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->kept, at, "neighbour rows"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->long_rows, s->long_count, "long rows"));
    s->long_count = 0;
    for (size_t slot = 0; slot < n; slot++)
        if (s->total[slot] > s->k && !s->capped) s->long_rows[s->long_count++] = (uint32_t)slot;
    double tc = sphnb__now();
    take_chunk(s, 0);
    uint32_t draws = (widest + SPHNB_GLSL_CHUNK - 1) / SPHNB_GLSL_CHUNK;
    double gpu = 0.0;
    for (uint32_t c = 1; c < draws; c++) {
        double g0 = sphnb__now();
        FORWARD_IF_ERROR(gl_job(s, 1, c));
        gpu += sphnb__now() - g0;
        take_chunk(s, c);
    }
    if (s->long_count) FORWARD_IF_ERROR(complete_long_rows(s));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->counts, n, "counts"));
    for (size_t q = 0, slot = 0; slot < n; slot++) {
        uint32_t i = s->order[slot];
        if (s->total[slot] <= s->k || s->capped) {
            s->counts[i] = s->kept_n[slot];
        } else {
            s->counts[i] = (uint32_t)(s->long_at[q + 1] - s->long_at[q]);
            q++;
        }
    }
    double t3 = sphnb__now();
    ctx->glsl_pass_seconds[SPHNB_GLSL_COMPLETE] = t3 - tc - gpu;
    uint64_t pair_total = 0;
    res->phase_seconds[SPHNB_PHASE_COUNT] = first_map + (t3 - t2);
    for (int p = 0; p < SPHNB_GLSL_COMPLETE; p++) ctx->glsl_pass_seconds[p] = js[p];
    ctx->glsl_stats.redecided = s->redecided;
    ctx->glsl_stats.cpu_particles = s->long_count;
    ctx->glsl_stats.truncated_particles = s->truncated;
    ctx->glsl_stats.truncated_candidates = s->cut;

    /* filtered, counts and pairs count one direction, pairs either: both
     * come from the rows' owners, as in capped mode */
    int emitting = (in->what & (SPHNB_PAIRS | SPHNB_LISTS)) != 0;
    if (emitting) FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_EMIT, 0.0));
    if (emitting || s->capped || s->qrow) FORWARD_IF_ERROR(pair_offsets(s, &pair_total));
    if (emitting) {
        FORWARD_IF_ERROR(emit(s, pair_total));
        res->phase_seconds[SPHNB_PHASE_EMIT] = sphnb__now() - t3;
    } else {
        res->phase_seconds[SPHNB_PHASE_COUNT] += sphnb__now() - t3;
    }
    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_EMIT, 1.0));
    res->n = n;
    res->dimensions = s->g.dims;
    res->cell_size = s->g.h;
    res->threads = s->threads;
    uint32_t **owned = s->directed ? &s->directed : &s->counts;
    uint32_t *counts = *owned;
    *owned = NULL;
    FORWARD_IF_ERROR(sphnb__finish_counts(ctx, res, counts, in->what));
    if (s->capped || s->qrow) res->pair_count = pair_total;
    return SPHNB_OK;
}

/* Frees what a search allocated (NULL pointers included). */
static void free_search(glsl_search *s)
{
    sphnb_context *ctx = s->ctx;
    sphnb__free(ctx, s->cells);
    sphnb__free(ctx, s->offsets);
    for (int a = 0; a < 8; a++) sphnb__free(ctx, s->readback[a]);
    sphnb__free(ctx, s->total);
    sphnb__free(ctx, s->order);
    sphnb__free(ctx, s->kept_at);
    sphnb__free(ctx, s->kept_n);
    sphnb__free(ctx, s->kept);
    sphnb__free(ctx, s->slot_of);
    sphnb__free(ctx, s->long_rows);
    sphnb__free(ctx, s->long_at);
    sphnb__free(ctx, s->long_list);
    sphnb__free(ctx, s->sorted_keys);
    sphnb__free(ctx, s->counts);
    sphnb__free(ctx, s->pair_at);
    sphnb__free(ctx, s->emit_buffers);
    sphnb__free(ctx, s->qrow);
    sphnb__free(ctx, s->cbit);
    sphnb__free(ctx, s->ids);
    sphnb__free(ctx, s->roles);
    sphnb__free(ctx, s->directed);
}

static sphnb_status glsl_search_run(sphnb_context *ctx, const sphnb_search_input *in,
                                    sphnb_result *res, sphnb_writer *out)
{
    /* periodic boxes come as images of the particles near the faces, from
     * smoothing.c (the ops' periodic is 0) */
    RETURN_ERROR_IF(in->periodic, ctx, SPHNB_ERR_BACKEND_FAILURE,
                    "GLSL: a periodic box reached the backend instead of its images");
    if (!ctx->backend_state[SPHNB_BACKEND_GLSL]) FORWARD_IF_ERROR(glsl_init(ctx));
    glsl_search s;
    memset(&s, 0, sizeof s);
    s.ctx = ctx;
    s.in = in;
    s.out = out;
    s.worker = ctx->backend_state[SPHNB_BACKEND_GLSL];
    s.r2 = in->r2;
    s.k = (uint32_t)ctx->config.glsl_row_width;
    s.capped = ctx->config.glsl_capped != 0;
    s.threads = ctx->threads > 1024 ? 1024 : ctx->threads;
    if (in->n < 16384) s.threads = 1; /* thread start-up would dominate */
    sphnb_status st = prepare_roles(&s);
    if (st == SPHNB_OK && s.active == 0) st = empty_result(&s, res);
    if (st != SPHNB_OK || s.active == 0) {
        free_search(&s);
        return st;
    }
    int size_log2, width_log2;
    int fits = texture_geometry(s.active, sphnb__gl_worker_max_texture(s.worker), &size_log2,
                                &width_log2);
    /* Cells of r, or of r / 2 (a 5^3 stencil, 58% of the 3^3 stencil's
     * volume) where cells of r hold 12 particles or more on average and the
     * dense cell-start table stays small: below that the 25 rows' overhead
     * outweighs the candidates saved (measured on llvmpipe). */
    /* r*r below DBL_MIN (subnormal or zero) admits pairs farther apart than
     * r (see the CPU backend's choose_cell_size), which a float test scaled
     * to r cannot see: the CPU does those searches. */
    int tiny_radius = !(in->radius * in->radius >= DBL_MIN);
    int grid = fits && !tiny_radius && setup_grid(in, 1, &s.g);
    if (grid && cells_per_particle(&s.g, s.active) <= 1.0 / 12.0) {
        glsl_grid half;
        if (setup_grid(in, 2, &half) && dense_table(&half, size_log2)) s.g = half;
    }
    if (!grid) {
        /* Too wide a domain for 63-bit keys of 32-bit cell coordinates (the
         * CPU backend compresses such axes), more particles than the largest
         * textures hold, or a radius whose square underflows: the CPU does
         * the whole search. */
        free_search(&s);
        st = sphnb__cpu_backend.search(ctx, in, res, out);
        ctx->glsl_stats.cpu_particles = in->n;
        return st;
    }
    st = run(&s, res);
    free_search(&s);
    return st;
}

const sphnb_backend_ops sphnb__glsl_backend = {
    .id = SPHNB_BACKEND_GLSL,
    .name = "glsl",
    .init = glsl_init,
    .shutdown = glsl_shutdown,
    .auto_choice = glsl_auto_choice,
    .search = glsl_search_run,
};
