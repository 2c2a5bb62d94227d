/*
 * Candidate rows kept between searches (a Verlet "skin", sphnb_config::skin),
 * for solvers that search every step on particles that moved a little.
 *
 * Phases:
 *   1. check  - positions validated, then copied as doubles (exact for both
 *               scalar types) with the largest displacement D of a particle
 *               since the rows were kept. The rows still hold every neighbour
 *               when the particles, the sets, the activation table and the
 *               masks are the same and 2 D + r <= R, the radius the rows were
 *               searched with (with a margin for rounding, see rows_cover).
 *   2. keep   - otherwise: one backend search at R = r (1 + skin) for the
 *               pairs, with the table and the masks made symmetric so that
 *               every pair that may be active in some direction is found,
 *               handed to a sink of our own (the CPU backend's one-pass
 *               search when the order is free); pair (i, j), i < j, becomes
 *               entry j of row i, and the positions are kept as they are now.
 *   3. retest - each row's candidates tested with the neighbour definition
 *               (double, left to right, no FMA), one hit bit a candidate:
 *               each pair once. Row i's hits count for i, and for j in a
 *               window of the thread's; the windows are summed into counts.
 *   4. write  - pairs and lists from the hit bits, each thread at offsets
 *               from the counts (with lists, the windows become cursors);
 *               pairs for a pair sink go out in parts, without the array.
 *
 * Why it is exact: a pair within r now was within r + 2 D when the rows were
 * found, so it is in the rows when r + 2 D <= R. Rows kept for a sorted output
 * come from sorted pairs and are ascending, so the retested pairs come sorted
 * (i, then j) and every list ascending, the canonical order; rows kept for
 * counts or the default order are in the backend's order (cheaper to find), and
 * a later search that wants sorted output keeps sorted ones. Why it is
 * cheaper: a row holds about (1 + skin)^3 times the neighbours, against the
 * ~6 candidates a neighbour that a grid stencil tests, no grid or sort is
 * built, and sorted output needs no sort. What it costs: keeping new rows is
 * a search at R plus the rows (measured in bench/bench_skin.c).
 */
#include "writer.h"

#include <math.h>
#include <string.h>

/* The margin for rounding in rows_cover: the computed distances and
 * displacement are within a few units of 2^-53 of the true ones, far inside
 * it. */
#define COVER_MARGIN 1e-9

/* Outside these the relative error bounds of rows_cover do not hold (r*r
 * subnormal, R*R overflowing): such searches are not kept. */
#define SKIN_R2_MIN 0x1p-900
#define SKIN_R2_MAX 0x1p1000

/* The skin's own state, kept between searches (ctx->skin): every
 * pair (i, j), i < j, within `radius` (R) at the positions kept_xyz that may
 * be active, as row i holding j; with the sets, table and roles they were
 * searched for. */
struct sphnb_skin {
    int kept;                  /* the rows below are usable */
    size_t n;
    uint64_t *row_offsets;     /* [n + 1] */
    uint32_t *rows;            /* [row_offsets[n]] */
    double *kept_xyz;          /* [3n] positions the rows were searched at */
    double *xyz;               /* [3n] this search's positions, when they differ */
    double radius;             /* R */
    int rows_sorted;           /* each row ascending (else the backend's order) */
    /* a retest: thread t takes the rows half_begin[t] .. half_begin[t + 1]
     * and counts into a window of particles up to window_end[t] */
    int half_threads;
    size_t half_begin[1025], window_end[1024];
    int filtered, set_count;
    size_t set_offset[SPHNB_MAX_SETS + 1];
    uint32_t active_row[SPHNB_MAX_SETS];
    /* filtered searches only, per particle: mask flags, target sets as a
     * query, own set bit as a candidate */
    uint8_t *roles;
    uint32_t *query_sets, *candidate_bit;
    const sphnb_backend_ops *backend; /* that searched the rows */
    int dimensions;
    /* the periodic box the rows were found in (axes 0: open) */
    unsigned periodic;
    double box_lo[3], box_len[3];
    double cell_size;
};

/* Frees the kept rows; the state stays, empty. */
static void clear_rows(sphnb_context *ctx, sphnb_skin *k)
{
    sphnb__free(ctx, k->row_offsets);
    sphnb__free(ctx, k->rows);
    sphnb__free(ctx, k->kept_xyz);
    sphnb__free(ctx, k->xyz);
    sphnb__free(ctx, k->roles);
    sphnb__free(ctx, k->query_sets);
    sphnb__free(ctx, k->candidate_bit);
    memset(k, 0, sizeof *k);
}

void sphnb__skin_release(sphnb_context *ctx)
{
    sphnb__h_skin_release(ctx);
    if (!ctx->skin) return;
    clear_rows(ctx, ctx->skin);
    sphnb__free(ctx, ctx->skin);
    ctx->skin = NULL;
}

/* ---- phase 1: check ---- */

typedef struct pack_job {
    const sphnb_search_input *in;
    unsigned periodic; /* a particle that crossed a face moved its nearest image's way */
    double *xyz;
    const double *kept; /* NULL: nothing to compare with */
    double d2max[1024];
    int nonfinite[1024];
} pack_job;

static void pack_positions(void *arg, int t, int threads)
{
    pack_job *job = arg;
    const sphnb_search_input *in = job->in;
    size_t b, e;
    sphnb__split(in->n, threads, t, &b, &e);
    double d2max = 0.0;
    int nonfinite = 0;
    for (int s = 0; s < in->set_count; s++) {
        const sphnb_set_input *set = &in->sets[s];
        size_t lo = in->set_offset[s] > b ? in->set_offset[s] : b;
        size_t hi = in->set_offset[s + 1] < e ? in->set_offset[s + 1] : e;
        for (size_t i = lo; i < hi; i++) {
            const char *p = set->data + (i - in->set_offset[s]) * set->stride;
            double x, y, z;
            if (set->type == SPHNB_FLOAT32) {
                const float *f = (const float *)p;
                x = f[0], y = f[1], z = f[2];
            } else {
                const double *d = (const double *)p;
                x = d[0], y = d[1], z = d[2];
            }
            nonfinite |= !(isfinite(x) && isfinite(y) && isfinite(z));
            job->xyz[3 * i] = x;
            job->xyz[3 * i + 1] = y;
            job->xyz[3 * i + 2] = z;
            if (job->kept) {
                double dx = x - job->kept[3 * i], dy = y - job->kept[3 * i + 1],
                       dz = z - job->kept[3 * i + 2];
                if (job->periodic) {
                    dx = sphnb__image_delta(dx, 0.0, job->periodic & 1u, in->box_len[0]);
                    dy = sphnb__image_delta(dy, 0.0, job->periodic >> 1 & 1u, in->box_len[1]);
                    dz = sphnb__image_delta(dz, 0.0, job->periodic >> 2 & 1u, in->box_len[2]);
                }
                double d2 = dx * dx + dy * dy + dz * dz;
                d2max = d2 > d2max ? d2 : d2max;
            }
        }
    }
    job->d2max[t] = d2max;
    job->nonfinite[t] = nonfinite;
}

/* The caller's mask of particle i in set s, reduced to the two role flags. */
static inline uint8_t role_of(const sphnb_search_input *in, int s, size_t i)
{
    const uint8_t *mask = in->sets[s].mask;
    return mask ? (uint8_t)(mask[i - in->set_offset[s]] & 3u) : 3u;
}

/* Whether the kept rows were found for these sets, table and masks. */
static int same_filters(const sphnb_skin *k, const sphnb_search_input *in)
{
    if (k->n != in->n || k->set_count != in->set_count || k->filtered != in->filtered) return 0;
    if (k->periodic != in->periodic) return 0;
    for (int a = 0; a < 3; a++)
        if ((in->periodic >> a & 1u) &&
            (k->box_lo[a] != in->box_lo[a] || k->box_len[a] != in->box_len[a]))
            return 0;
    for (int s = 0; s < in->set_count; s++)
        if (k->set_offset[s + 1] != in->set_offset[s + 1] || k->active_row[s] != in->active_row[s])
            return 0;
    if (!k->roles) return 1;
    for (int s = 0; s < in->set_count; s++)
        for (size_t i = in->set_offset[s]; i < in->set_offset[s + 1]; i++)
            if (k->roles[i] != role_of(in, s, i)) return 0;
    return 1;
}

/* Rows searched within R hold every pair within r after each particle moved
 * at most D: |p - q| <= r now gives |p0 - q0| <= r + 2 D. The computed
 * distances and D carry relative errors of a few 2^-53 (r*r normal, R*R
 * finite), which the margin covers. */
static int rows_cover(double R, double r, double D)
{
    return 2.0 * D * (1.0 + COVER_MARGIN) + r * (1.0 + COVER_MARGIN) <= R * (1.0 - COVER_MARGIN);
}

/* ---- phase 2: keep ---- */

/* Per particle, the sets it looks into as a query (0: not a query) and its
 * set bit as a candidate (0: not a candidate): the rules of the retest. */
static void make_roles(sphnb_skin *k, const sphnb_search_input *in)
{
    for (int s = 0; s < in->set_count; s++)
        for (size_t i = in->set_offset[s]; i < in->set_offset[s + 1]; i++) {
            uint8_t role = role_of(in, s, i);
            k->roles[i] = role;
            k->query_sets[i] = (role & SPHNB_MASK_QUERY) ? in->active_row[s] : 0u;
            k->candidate_bit[i] = (role & SPHNB_MASK_CANDIDATE) ? 1u << s : 0u;
        }
}

/* Whether this search's output needs rows in ascending order. */
static int needs_sorted_rows(unsigned what)
{
    return (what & (SPHNB_PAIRS | SPHNB_LISTS)) && (what & SPHNB_SORTED);
}

/* Rows from the pairs (i, j), i < j: row i holds the j, in the pairs' order
 * (ascending when the pairs are sorted). Each thread counts and then places
 * a range of the pairs, after the entries of the threads before it. */
typedef struct rows_job {
    sphnb_skin *k;
    const uint32_t *pairs;
    uint64_t count;
    uint32_t *place; /* thread t: [n] its entries per row, then where they go */
} rows_job;

#define ROWS_THREADS_MAX 16

static void count_rows(void *arg, int t, int threads)
{
    rows_job *job = arg;
    uint32_t *place = job->place + (size_t)t * job->k->n;
    memset(place, 0, job->k->n * sizeof *place);
    uint64_t b = job->count * (uint64_t)t / (uint64_t)threads,
             e = job->count * (uint64_t)(t + 1) / (uint64_t)threads;
    for (uint64_t p = b; p < e; p++) place[job->pairs[2 * p]]++;
}

static void place_rows(void *arg, int t, int threads)
{
    rows_job *job = arg;
    uint32_t *place = job->place + (size_t)t * job->k->n;
    const uint64_t *off = job->k->row_offsets;
    uint64_t b = job->count * (uint64_t)t / (uint64_t)threads,
             e = job->count * (uint64_t)(t + 1) / (uint64_t)threads;
    for (uint64_t p = b; p < e; p++) {
        uint32_t i = job->pairs[2 * p];
        job->k->rows[off[i] + place[i]++] = job->pairs[2 * p + 1];
    }
}

static sphnb_status rows_from_pairs(sphnb_context *ctx, sphnb_skin *k, const uint32_t *pairs,
                                    uint64_t count)
{
    const size_t n = k->n;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k->row_offsets, n + 1, "candidate offsets"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k->rows, count + 1, "candidates"));
    int threads = ctx->threads < ROWS_THREADS_MAX ? ctx->threads : ROWS_THREADS_MAX;
    if (count < ((uint64_t)1 << 18)) threads = 1;
    rows_job job = {k, pairs, count, NULL};
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, job.place, (size_t)threads * n, "row placement"));
    sphnb__parallel(&threads, count_rows, &job);
    /* offsets, and each thread's first place within a row */
    uint64_t at = 0;
    for (size_t i = 0; i < n; i++) {
        k->row_offsets[i] = at;
        uint32_t before = 0;
        for (int t = 0; t < threads; t++) {
            uint32_t *c = job.place + (size_t)t * n + i, mine = *c;
            *c = before;
            before += mine;
        }
        at += before;
    }
    k->row_offsets[n] = at;
    sphnb__parallel(&threads, place_rows, &job);
    sphnb__free(ctx, job.place);
    return SPHNB_OK;
}

static void find_window_ends(void *arg, int t, int threads)
{
    (void)threads;
    sphnb_skin *k = arg;
    size_t end = k->half_begin[t + 1];
    for (uint64_t c = k->row_offsets[k->half_begin[t]]; c < k->row_offsets[k->half_begin[t + 1]]; c++)
        end = k->rows[c] + (size_t)1 > end ? k->rows[c] + (size_t)1 : end;
    k->window_end[t] = end;
}

/* Splits the rows between threads by their candidates, and finds how far
 * each thread's window reaches. */
static void split_rows(sphnb_context *ctx, sphnb_skin *k)
{
    const size_t n = k->n;
    const uint64_t entries = k->row_offsets[n];
    int T = ctx->threads > 1024 ? 1024 : ctx->threads;
    if (entries < (1u << 16)) T = 1;
    for (int t = 0; t <= T; t++) /* the first row starting at or after its share */
        k->half_begin[t] = t == T ? n
                                  : sphnb__lower_bound_u64(k->row_offsets, n,
                                                           (uint64_t)((double)entries * t / T));
    sphnb__parallel(&T, find_window_ends, k);
    k->half_threads = T;
}

/* The wider search's pairs, gathered from the backend's pair sink (the CPU
 * backend's one-pass search in its own order needs no second pass over the
 * candidates); the buffer grows by halves. */
typedef struct pair_buffer {
    sphnb_context *ctx;
    uint32_t *pairs;
    uint64_t count, capacity;
    sphnb_status status;
} pair_buffer;

static int collect_pairs(const uint32_t *pairs, size_t count, void *user)
{
    pair_buffer *b = user;
    if (b->count + count > b->capacity) {
        uint64_t want = b->capacity + b->capacity / 2 + count + 4096;
        if (sphnb__check_output_size(b->ctx, 2 * want, sizeof(uint32_t),
                                     "the candidate pairs (skin)") != SPHNB_OK) {
            b->status = SPHNB_ERR_OUTPUT_TOO_LARGE;
            return 1;
        }
        uint32_t *grown = sphnb__alloc(b->ctx, 2 * (size_t)want, sizeof *grown);
        if (!grown) {
            b->status = SPHNB_ERR_OUT_OF_MEMORY;
            return 1;
        }
        if (b->count) memcpy(grown, b->pairs, 2 * b->count * sizeof *grown);
        sphnb__free(b->ctx, b->pairs);
        b->pairs = grown;
        b->capacity = want;
    }
    memcpy(b->pairs + 2 * b->count, pairs, 2 * count * sizeof *pairs);
    b->count += count;
    return 0;
}

static sphnb_status keep_rows(sphnb_context *ctx, const sphnb_search_input *in, double R,
                              sphnb_result *res, const sphnb_backend_ops **ops,
                              const char **reason)
{
    sphnb_skin *k = ctx->skin;
    const uint64_t previous = k->kept ? k->row_offsets[k->n] : 0; /* candidates last time */
    double *xyz = k->xyz;
    k->xyz = NULL;
    sphnb__free(ctx, k->kept_xyz);
    k->kept_xyz = NULL;
    clear_rows(ctx, k);
    k->kept_xyz = xyz; /* this search's positions are the rows' */

    sphnb_search_input wide = *in;
    wide.radius = R;
    wide.r2 = R * R; /* candidates: inclusive, a superset of a strict search */
    /* Pairs in the backend's own order are cheaper to find; sorted rows
     * serve every later search. */
    k->rows_sorted = needs_sorted_rows(in->what);
    wide.what = SPHNB_PAIRS | (k->rows_sorted ? SPHNB_SORTED : 0u);
    uint8_t *symmetric = NULL;
    if (in->filtered) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k->roles, in->n, "kept roles"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k->query_sets, in->n, "kept query sets"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k->candidate_bit, in->n, "kept candidate sets"));
        make_roles(k, in);
        /* Every pair that may be active in some direction: q -> c searched
         * when q -> c or c -> q is, and a particle with either role takes
         * both. The retest applies the caller's rules. */
        for (int q = 0; q < in->set_count; q++)
            for (int c = 0; c < in->set_count; c++)
                if (in->active_row[c] >> q & 1u) wide.active_row[q] |= 1u << c;
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, symmetric, in->n, "symmetric masks"));
        for (size_t i = 0; i < in->n; i++) symmetric[i] = k->roles[i] ? 3u : 0u;
        for (int s = 0; s < in->set_count; s++)
            if (in->sets[s].mask) wide.sets[s].mask = symmetric + in->set_offset[s];
    }
    /* The candidates go to the skin's own sink, not the caller's. */
    pair_buffer buffer = {ctx, NULL, 0, 0, SPHNB_OK};
    if (previous) { /* about as many as last time */
        buffer.capacity = previous + previous / 8;
        buffer.pairs = sphnb__alloc(ctx, 2 * (size_t)buffer.capacity, sizeof *buffer.pairs);
        if (!buffer.pairs) buffer.capacity = 0;
    }
    sphnb_writer candidates = {collect_pairs, &buffer, 0};
    sphnb_status st = sphnb__backend_search(ctx, &wide, res, &candidates, ops, reason);
    const int streamed = candidates.streamed;
    sphnb__free(ctx, symmetric);
    if (st == SPHNB_ERR_ABORTED && buffer.status != SPHNB_OK)
        st = sphnb__fail(ctx, buffer.status, "the candidate pairs (skin) do not fit in memory");
    k->n = in->n;
    if (st == SPHNB_OK) /* backends that do not stream leave an array */
        st = streamed ? rows_from_pairs(ctx, k, buffer.pairs, buffer.count)
                      : rows_from_pairs(ctx, k, ctx->pairs, res->pair_count);
    sphnb__free(ctx, buffer.pairs);
    sphnb__free(ctx, ctx->pairs);
    ctx->pairs = NULL;
    FORWARD_IF_ERROR(st);
    k->kept = 1;
    k->radius = R;
    k->filtered = in->filtered;
    k->set_count = in->set_count;
    memcpy(k->set_offset, in->set_offset, sizeof(size_t) * (size_t)(in->set_count + 1));
    memcpy(k->active_row, in->active_row, sizeof(uint32_t) * (size_t)in->set_count);
    k->backend = *ops;
    k->dimensions = res->dimensions;
    k->periodic = in->periodic;
    memcpy(k->box_lo, in->box_lo, sizeof k->box_lo);
    memcpy(k->box_len, in->box_len, sizeof k->box_len);
    k->cell_size = res->cell_size;
    split_rows(ctx, k);
    return SPHNB_OK;
}

/* ---- phase 3 + 4: retest and write ----
 *
 * A pair is tested once, in the row of its lower index i. Its other end j
 * gets its share from a window: each thread counts into its own, over its
 * rows and the candidates above them, and the windows are summed after.
 * With lists, the windows then turn into write cursors: list j holds first
 * the i below j (from the rows of earlier threads first, each thread's in
 * row order: ascending when the rows are), then row j's own hits. */

typedef struct retest_job {
    const sphnb_skin *k;
    const double *xyz;
    double r2;
    int want_lists;
    uint64_t *bits;
    uint32_t *counts;  /* [n] */
    uint32_t *upper;   /* [n] per row, its hits i -> j (j above i) */
    uint32_t *owned;   /* [n] per row, its pairs (a pair sink only) */
    uint32_t *windows; /* thread t: particles half_begin[t] .. window_end[t] */
    size_t window_at[1025];
    uint64_t thread_pairs[1024], thread_pair_start[1024];
    uint64_t *list_offsets;
    uint32_t *list_indices, *pairs;
} retest_job;

/* Whether i -> j is active (only called for filtered searches). */
static inline int looks_at(const sphnb_skin *k, uint32_t i, uint32_t j)
{
    return (k->query_sets[i] & k->candidate_bit[j]) != 0;
}

/* Hit bits of one thread, appended in candidate order. Each word is stored
 * once, when the thread moves past it; the first and last word of a thread
 * may hold bits of its neighbours too and are or-ed atomically. */
typedef struct hit_writer {
    uint64_t *bits;
    uint64_t word, acc, first, last;
} hit_writer;

static inline void flush_hits(hit_writer *h)
{
    if (h->word == h->first || h->word == h->last)
        __atomic_fetch_or(&h->bits[h->word], h->acc, __ATOMIC_RELAXED);
    else
        h->bits[h->word] = h->acc;
    h->acc = 0;
}

static inline void put_hit(hit_writer *h, uint64_t c, uint64_t hit)
{
    if (c >> 6 != h->word) {
        flush_hits(h);
        h->word = c >> 6;
    }
    h->acc |= hit << (c & 63);
}

/* The neighbour decision of the definition (sphnb.h): d2 in double, left
 * to right; the library is built without FMA contraction. */
static inline uint32_t within(const double *xyz, uint32_t j, double xi, double yi, double zi,
                              double r2)
{
    const double dx = xi - xyz[3 * (size_t)j], dy = yi - xyz[3 * (size_t)j + 1],
                 dz = zi - xyz[3 * (size_t)j + 2];
    return dx * dx + dy * dy + dz * dz <= r2;
}

/* The same in a periodic box: the nearest image on the periodic axes. */
static inline uint32_t within_periodic(const double *xyz, uint32_t j, double xi, double yi,
                                       double zi, double r2, unsigned axes, const double *len)
{
    const double dx = sphnb__image_delta(xi - xyz[3 * (size_t)j], 0.0, axes & 1u, len[0]);
    const double dy = sphnb__image_delta(yi - xyz[3 * (size_t)j + 1], 0.0, axes >> 1 & 1u, len[1]);
    const double dz = sphnb__image_delta(zi - xyz[3 * (size_t)j + 2], 0.0, axes >> 2 & 1u, len[2]);
    return dx * dx + dy * dy + dz * dz <= r2;
}

/* One row of a plain search (the constant arguments specialise the inlined
 * copies): returns its hits, adds each to its candidate's window slot. The
 * hit writer is copied to a local, which stays in registers (stores through
 * h->bits could alias *h). */
static inline __attribute__((always_inline)) uint32_t
row_plain(const double *restrict xyz, const uint32_t *restrict rows, uint64_t c0, uint64_t c1,
          uint32_t i, double r2, hit_writer *h, uint32_t *restrict win, unsigned axes,
          const double *len)
{
    const double xi = xyz[3 * (size_t)i], yi = xyz[3 * (size_t)i + 1], zi = xyz[3 * (size_t)i + 2];
    uint32_t found = 0;
    hit_writer w;
    if (h) w = *h;
    for (uint64_t c = c0; c < c1; c++) {
        const uint32_t j = rows[c],
                       hit = axes ? within_periodic(xyz, j, xi, yi, zi, r2, axes, len)
                                  : within(xyz, j, xi, yi, zi, r2);
        found += hit;
        win[j] += hit;
        if (h) put_hit(&w, c, hit);
    }
    if (h) *h = w;
    return found;
}

static uint64_t rows_plain(const retest_job *job, size_t b, size_t e, hit_writer *h,
                           uint32_t *win)
{
    const sphnb_skin *k = job->k;
    uint64_t pairs = 0;
    for (size_t i = b; i < e; i++) {
        const uint64_t c0 = k->row_offsets[i], c1 = k->row_offsets[i + 1];
        /* the constant arguments give each case its own inlined loop */
        const unsigned axes = k->periodic;
        uint32_t found =
            axes ? (h ? row_plain(job->xyz, k->rows, c0, c1, (uint32_t)i, job->r2, h, win, axes,
                                  k->box_len)
                      : row_plain(job->xyz, k->rows, c0, c1, (uint32_t)i, job->r2, NULL, win,
                                  axes, k->box_len))
                 : (h ? row_plain(job->xyz, k->rows, c0, c1, (uint32_t)i, job->r2, h, win, 0u,
                                  NULL)
                      : row_plain(job->xyz, k->rows, c0, c1, (uint32_t)i, job->r2, NULL, win, 0u,
                                  NULL));
        job->upper[i] = found;
        if (job->owned) job->owned[i] = found;
        pairs += found;
    }
    return pairs;
}

/* Filtered searches: the caller's rules on top of the distance. */
static uint64_t rows_filtered(const retest_job *job, size_t b, size_t e, hit_writer *h,
                              uint32_t *win)
{
    const sphnb_skin *k = job->k;
    const double *xyz = job->xyz;
    uint64_t pairs = 0;
    hit_writer w; /* in registers, as in row_plain */
    if (h) w = *h;
    for (size_t i = b; i < e; i++) {
        const double xi = xyz[3 * i], yi = xyz[3 * i + 1], zi = xyz[3 * i + 2];
        uint32_t found = 0, owned = 0;
        for (uint64_t c = k->row_offsets[i]; c < k->row_offsets[i + 1]; c++) {
            const uint32_t j = k->rows[c],
                           hit = k->periodic ? within_periodic(xyz, j, xi, yi, zi, job->r2,
                                                               k->periodic, k->box_len)
                                             : within(xyz, j, xi, yi, zi, job->r2);
            const uint32_t forward = (uint32_t)looks_at(k, (uint32_t)i, j),
                           backward = (uint32_t)looks_at(k, j, (uint32_t)i);
            found += hit & forward;
            win[j] += hit & backward;
            owned += hit & (forward | backward);
            if (h) put_hit(&w, c, hit);
        }
        job->upper[i] = found;
        if (job->owned) job->owned[i] = owned;
        pairs += owned;
    }
    if (h) *h = w;
    return pairs;
}

static void retest_rows(void *arg, int t, int threads)
{
    (void)threads;
    retest_job *job = arg;
    const sphnb_skin *k = job->k;
    const uint64_t *off = k->row_offsets;
    size_t b = k->half_begin[t], e = k->half_begin[t + 1];
    hit_writer writer = {job->bits, off[b] >> 6, 0, off[b] >> 6, off[e] >> 6};
    hit_writer *h = job->bits && off[e] > off[b] ? &writer : NULL;
    uint32_t *win = job->windows + job->window_at[t] - b; /* indexed by particle */
    job->thread_pairs[t] = k->query_sets ? rows_filtered(job, b, e, h, win)
                                         : rows_plain(job, b, e, h, win);
    if (h) flush_hits(h);
}

/* counts[j]: row j's own hits and the windows' shares; with lists, each
 * window slot becomes where that thread writes into list j. */
static void sum_windows(void *arg, int t, int threads)
{
    retest_job *job = arg;
    const sphnb_skin *k = job->k;
    size_t b, e;
    sphnb__split(k->n, threads, t, &b, &e);
    uint32_t *counts = job->counts;
    memset(counts + b, 0, (e - b) * sizeof *counts);
    for (int w = 0; w < k->half_threads; w++) {
        size_t lo = k->half_begin[w] > b ? k->half_begin[w] : b;
        size_t hi = k->window_end[w] < e ? k->window_end[w] : e;
        uint32_t *win = job->windows + job->window_at[w] - k->half_begin[w];
        for (size_t j = lo; j < hi; j++) {
            uint32_t share = win[j];
            if (job->want_lists) win[j] = counts[j];
            counts[j] += share;
        }
    }
    for (size_t j = b; j < e; j++) counts[j] += job->upper[j];
}

/* Writes the lists' entries and the pairs of rows b .. e from the hit bits;
 * `cursor` is the rows' thread's window (lists only). Returns past the last
 * pair written. */
static uint32_t *write_range(const retest_job *job, size_t b, size_t e, uint32_t *cursor,
                             uint32_t *pair_at)
{
    const sphnb_skin *k = job->k;
    const uint64_t *off = k->row_offsets;
    const uint32_t *rows = k->rows;
    const uint64_t *bits = job->bits;
    uint32_t *lists = job->list_indices;
    for (size_t i = b; i < e; i++) {
        uint32_t *upper_at = lists ? lists + job->list_offsets[i + 1] - job->upper[i] : NULL;
        /* the row's hits, a word at a time, lowest candidate first */
        for (uint64_t c = off[i]; c < off[i + 1];) {
            const unsigned shift = (unsigned)(c & 63);
            const uint64_t left = off[i + 1] - c;
            const unsigned take = left < 64 - shift ? (unsigned)left : 64 - shift;
            uint64_t m = bits[c >> 6] >> shift;
            if (take < 64) m &= (UINT64_C(1) << take) - 1;
            while (m) {
                const uint32_t j = rows[c + (uint64_t)__builtin_ctzll(m)];
                m &= m - 1;
                const int forward = !k->query_sets || looks_at(k, (uint32_t)i, j);
                const int backward = !k->query_sets || looks_at(k, j, (uint32_t)i);
                if (lists && forward) *upper_at++ = j;
                if (lists && backward) lists[job->list_offsets[j] + cursor[j]++] = (uint32_t)i;
                if (pair_at && (forward || backward)) {
                    pair_at[0] = (uint32_t)i;
                    pair_at[1] = j;
                    pair_at += 2;
                }
            }
            c += take;
        }
    }
    return pair_at;
}

static void write_rows(void *arg, int t, int threads)
{
    (void)threads;
    retest_job *job = arg;
    const sphnb_skin *k = job->k;
    const size_t b = k->half_begin[t];
    write_range(job, b, k->half_begin[t + 1], job->windows + job->window_at[t] - b,
                job->pairs ? job->pairs + 2 * job->thread_pair_start[t] : NULL);
}

/* ---- pairs to a pair sink, without the array ----
 *
 * Rows cut into parts of at most STREAM_PART_PAIRS pairs (a row is never
 * cut); a round gives each thread one part to write into its own buffer,
 * then the calling thread hands the buffers to the sink in order. */

#define STREAM_PART_PAIRS ((uint64_t)1 << 18)

typedef struct stream_job {
    retest_job *job;
    const size_t *part; /* rows part[p] .. part[p + 1] */
} stream_job;

static uint64_t write_part(void *arg, size_t p, int t, uint32_t *buffer)
{
    (void)t;
    stream_job *sj = arg;
    uint32_t *end = write_range(sj->job, sj->part[p], sj->part[p + 1], NULL, buffer);
    return (uint64_t)(end - buffer) / 2;
}

static sphnb_status stream_pairs(sphnb_context *ctx, sphnb_writer *out, retest_job *job,
                                 int threads)
{
    const sphnb_skin *k = job->k;
    const size_t n = k->n;
    size_t parts = 0, *part = NULL;
    uint64_t acc = 0, largest = 0;
    for (size_t i = 0; i < n; i++) { /* count the parts */
        if (acc && acc + job->owned[i] > STREAM_PART_PAIRS) parts++, acc = 0;
        acc += job->owned[i];
    }
    parts++;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, part, parts + 1, "pair parts"));
    size_t p = 0;
    acc = 0;
    part[0] = 0;
    for (size_t i = 0; i < n; i++) {
        if (acc && acc + job->owned[i] > STREAM_PART_PAIRS) {
            part[++p] = i;
            largest = acc > largest ? acc : largest;
            acc = 0;
        }
        acc += job->owned[i];
    }
    largest = acc > largest ? acc : largest;
    part[parts] = n;
    stream_job sj = {job, part};
    sphnb_status st = sphnb__writer_stream_parts(ctx, out, threads, parts, largest + 1, write_part,
                                                 NULL, &sj, NULL);
    sphnb__free(ctx, part);
    return st;
}

static sphnb_status retest(sphnb_context *ctx, const sphnb_search_input *in, sphnb_result *res,
                           sphnb_writer *out)
{
    sphnb_skin *k = ctx->skin;
    const size_t n = in->n;
    const unsigned what = in->what;
    retest_job *job;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, job, 1, "retest job"));
    memset(job, 0, sizeof *job);
    uint32_t *counts = NULL;
    job->k = k;
    job->xyz = k->xyz ? k->xyz : k->kept_xyz;
    job->r2 = in->r2;
    job->want_lists = (what & SPHNB_LISTS) != 0;
    const int want_pairs = (what & SPHNB_PAIRS) != 0;
    /* pairs to a sink without lists: streamed in parts, no pair array */
    const int stream = sphnb__writer_sinks(out, what) && !job->want_lists;
    const uint64_t entries = k->row_offsets[n];
    int threads = k->half_threads;
    size_t window_total = 0;
    for (int t = 0; t < threads; t++) {
        job->window_at[t] = window_total;
        window_total += k->window_end[t] - k->half_begin[t];
    }

    double t0 = sphnb__now();
    sphnb_status st = sphnb__progress(ctx, SPHNB_PHASE_COUNT, 0.0);
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, counts, n, "counts");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, job->upper, n, "row counts");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, job->windows, window_total + 1, "count windows");
    if (st == SPHNB_OK && stream) st = SPHNB_ALLOC(ctx, job->owned, n, "pairs a row owns");
    if (st == SPHNB_OK && (job->want_lists || want_pairs)) {
        st = SPHNB_ALLOC(ctx, job->bits, entries / 64 + 1, "hit bits");
        if (st == SPHNB_OK) memset(job->bits, 0, (entries / 64 + 1) * sizeof *job->bits);
    }
    if (st == SPHNB_OK) {
        memset(job->windows, 0, window_total * sizeof *job->windows);
        job->counts = counts;
        sphnb__parallel(&threads, retest_rows, job);
        int sum_threads = n < 65536 ? 1 : threads;
        sphnb__parallel(&sum_threads, sum_windows, job);
        st = sphnb__progress(ctx, SPHNB_PHASE_COUNT, 1.0);
    }
    double t1 = sphnb__now();
    res->phase_seconds[SPHNB_PHASE_COUNT] += t1 - t0;
    uint64_t pair_total = 0;
    for (int t = 0; t < threads; t++) {
        job->thread_pair_start[t] = pair_total;
        pair_total += job->thread_pairs[t];
    }
    if (st == SPHNB_OK && stream) {
        st = sphnb__progress(ctx, SPHNB_PHASE_EMIT, 0.0);
        if (st == SPHNB_OK) st = stream_pairs(ctx, out, job, threads);
        if (st == SPHNB_OK) st = sphnb__progress(ctx, SPHNB_PHASE_EMIT, 1.0);
        res->phase_seconds[SPHNB_PHASE_EMIT] += sphnb__now() - t1;
    } else if (st == SPHNB_OK && (job->want_lists || want_pairs)) {
        st = sphnb__progress(ctx, SPHNB_PHASE_EMIT, 0.0);
        if (st == SPHNB_OK)
            st = sphnb__writer_open(ctx, out, what, n, pair_total, counts, 1, NULL);
        if (st == SPHNB_OK) {
            job->pairs = want_pairs ? ctx->pairs : NULL;
            job->list_offsets = ctx->list_offsets;
            job->list_indices = job->want_lists ? ctx->list_indices : NULL;
            sphnb__parallel(&threads, write_rows, job);
            st = sphnb__progress(ctx, SPHNB_PHASE_EMIT, 1.0);
        }
        res->phase_seconds[SPHNB_PHASE_EMIT] += sphnb__now() - t1;
    }
    sphnb__free(ctx, job->bits);
    sphnb__free(ctx, job->windows);
    sphnb__free(ctx, job->upper);
    sphnb__free(ctx, job->owned);
    sphnb__free(ctx, job);
    if (st != SPHNB_OK) {
        sphnb__free(ctx, counts);
        return st;
    }
    res->n = n;
    res->threads = threads;
    res->dimensions = k->dimensions;
    res->cell_size = k->cell_size;
    FORWARD_IF_ERROR(sphnb__finish_counts(ctx, res, counts, what));
    res->pair_count = pair_total;
    res->skin_candidates = entries;
    return SPHNB_OK;
}

sphnb_status sphnb__skin_search(sphnb_context *ctx, sphnb_search_input *in, sphnb_result *res,
                                sphnb_writer *out, const sphnb_backend_ops **ops,
                                const char **reason, int *handled)
{
    const double r = in->radius, R = r * (1.0 + ctx->config.skin);
    *handled = 0;
    if (!(r * r >= SKIN_R2_MIN) || !(R * R <= SKIN_R2_MAX)) return SPHNB_OK;
    /* A periodic box must hold the wider radius too (2R <= L), and its
     * image shifts must round far inside the cover's margin: t = (x_i - x_j)
     * + k L is off by a few ulps of the box's coordinates, which a box far
     * larger than r (or far from the origin) makes larger than r itself
     * (found by the fuzz target: a box 10^182 long). Such searches run
     * without the skin. */
    for (int a = 0; a < 3; a++) {
        if (!(in->periodic >> a & 1u)) continue;
        const double scale = fabs(in->box_lo[a]) + fabs(in->box_hi[a]) + in->box_len[a];
        if (!(2.0 * R <= in->box_len[a]) || !(scale * 0x1p-45 <= COVER_MARGIN * r))
            return SPHNB_OK;
    }
    if (!ctx->skin) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, ctx->skin, 1, "skin state"));
        memset(ctx->skin, 0, sizeof *ctx->skin);
    }
    sphnb_skin *k = ctx->skin;

    double start = sphnb__now();
    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_VALIDATE, 0.0));
    int usable = k->kept && same_filters(k, in) && !(in->radius > k->radius) &&
                 (k->rows_sorted || !needs_sorted_rows(in->what));
    if (!k->xyz) FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k->xyz, 3 * in->n, "positions"));
    pack_job *job;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, job, 1, "position job"));
    job->in = in;
    job->xyz = k->xyz;
    job->kept = usable ? k->kept_xyz : NULL;
    job->periodic = in->periodic;
    int threads = in->n < 65536 ? 1 : ctx->threads;
    sphnb__parallel(&threads, pack_positions, job);
    double d2max = 0.0;
    int nonfinite = 0;
    for (int t = 0; t < threads; t++) {
        d2max = job->d2max[t] > d2max ? job->d2max[t] : d2max;
        nonfinite |= job->nonfinite[t];
    }
    sphnb__free(ctx, job);
    const double D = sqrt(d2max);
    const int reuse = usable && !nonfinite && rows_cover(k->radius, r, D);
    /* The full validation (which names a bad coordinate, and finds the
     * bounding box the wider search needs) only when not re-testing. */
    if (!reuse) FORWARD_IF_ERROR(sphnb__validate(ctx, in));
    res->phase_seconds[SPHNB_PHASE_VALIDATE] = sphnb__now() - start;
    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_VALIDATE, 1.0));
    *handled = 1;

    if (reuse) {
        res->skin_reused = 1;
        res->skin_displacement = D;
        *ops = k->backend;
        *reason = "skin: kept candidates retested";
        return retest(ctx, in, res, out);
    }
    sphnb_status st = keep_rows(ctx, in, R, res, ops, reason);
    if (st != SPHNB_OK) {
        sphnb__skin_release(ctx);
        if (st != SPHNB_ERR_OUTPUT_TOO_LARGE) return st;
        /* The wider rows do not fit: search at r as if no skin were set. */
        *handled = 0;
        ctx->error[0] = '\0';
        return SPHNB_OK;
    }
    res->skin_reused = 0;
    res->skin_displacement = 0.0;
    return retest(ctx, in, res, out);
}
