/*
 * CPU backend, phase 3: the count.
 *
 * Phases:
 *   windows  - each thread owns a window of sorted slots, [priv_begin,
 *              priv_end): its first particle to the end of the furthest row
 *              ahead of its last cell. It counts into its own window, so no
 *              two threads write one counter;
 *   budget   - when pairs or lists follow, the hit-mask bits each thread will
 *              record (measure_bits), kept if they fit a modest budget;
 *   count    - the walk with the count kernel (count_chunk): every pair
 *              tested once; the hit masks recorded;
 *   reduce   - the windows summed into counts (and pair-owner counts), in
 *              original and sorted order (reduce_counts).
 * And the one pass (count_and_stream): a pair sink taking the pairs in the
 * default (grid) order, without lists, gets them from the count kernel as it
 * finds them, part by part; no masks, no second walk. Without a sink the
 * same parts are counted first (a walk with the count kernel, no masks),
 * then each is written into its own buffer and copied to its place in the
 * array.
 */
#include "cpu_walk.h"
#include "writer.h"

#include <stdlib.h>
#include <string.h>

/* Thread t's count: the walk with the count kernel into its window. */
typedef struct count_visit {
    const sphnb_kernels *K;
    size_t base;
    uint32_t *cnt, *low; /* the thread's window (low: sorted pairs only) */
    sphnb_bitwriter *bits;
    uint64_t pairs;
} count_visit;

static WALK_INLINE void count_query(void *visitor, const cpu_search *s, const sphnb_query *q,
                                    const sphnb_ranges *ranges)
{
    count_visit *v = visitor;
    const size_t a = q->slot;
    uint32_t low_a = 0;
    uint32_t found = v->K->count(&s->soa, q, ranges, v->base, v->cnt, v->low, &low_a, v->bits);
    v->cnt[a - v->base] += found;
    if (v->low)
        v->low[a - v->base] += low_a; /* the pairs are counted by owner instead */
    else
        /* filtered: the active pairs tested; per direction: those either end counts */
        v->pairs += s->qmask || s->soa.dir_r2 ? low_a : found;
}

DEFINE_WALK(walk_count, walk_no_cell, count_query)

static void count_chunk(void *arg, int t, int threads)
{
    (void)threads;
    cpu_search *s = arg;
    sphnb_bitwriter writer = {s->use_bits ? s->bits + s->bits_offset[t] : NULL, 0, 0};
    count_visit v = {s->kernels, s->priv_begin[t], s->priv_count + s->priv_offset[t],
                     s->want_low ? s->priv_low + s->priv_offset[t] : NULL,
                     s->use_bits ? &writer : NULL, 0};
    walk_count(s, s->chunk_cell[t], s->chunk_cell[t + 1], &v, 1);
    s->thread_pairs[t] = v.pairs;
    if (v.bits) sphnb__flush_bits(v.bits);
}

/* Bits of hit masks the count phase of thread t will record (in words). */
static WALK_INLINE void measure_query(void *visitor, const cpu_search *s, const sphnb_query *q,
                                      const sphnb_ranges *ranges)
{
    (void)s, (void)q;
    uint64_t *nbits = visitor;
    for (int r = 0; r < ranges->count; r++)
        *nbits += sphnb__mask_bits(ranges->end[r] - ranges->begin[r]);
}

DEFINE_WALK(walk_measure, walk_no_cell, measure_query)

static void measure_bits(void *arg, int t, int threads)
{
    (void)threads;
    cpu_search *s = arg;
    uint64_t nbits = 0;
    walk_measure(s, s->chunk_cell[t], s->chunk_cell[t + 1], &nbits, 0);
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

sphnb_status sphnb__cpu_count_neighbours(cpu_search *s)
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
        s->priv_begin[t] = s->cell_start[c0];
        s->priv_end[t] = walk_reach_end(s, c0, c1);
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
        /* SPHNB_CPU_HIT_MASKS=off: test twice, as past the budget (tests
         * check that path, the find kernels, on small sets) */
        const char *masks = getenv("SPHNB_CPU_HIT_MASKS");
        if (masks && strcmp(masks, "off") == 0) s->use_bits = 0;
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

/* A part's pair buffer is sized by the candidates it tests: a part takes
 * cells while they add up to at most PART_CANDIDATES; a cell alone with more
 * than FUSED_MAX_PAIRS (a dense cluster: a cell of m particles tests
 * m^2 / 2) sends the search to the two-pass path, whose hit masks take a
 * bit a candidate. */
#define PART_CANDIDATES ((uint64_t)1 << 20)
#define FUSED_MAX_PAIRS ((uint64_t)1 << 22)

typedef struct fused_round {
    cpu_search *s;
    uint64_t *part_offsets; /* the array: where each part's pairs go */
    uint64_t pair_capacity;
    uint32_t *windows;  /* per thread: window_capacity counters */
    size_t window_capacity;
} fused_round;

/* Candidates the queries of cell c test, from its rows alone: every query
 * takes the rest of its cell, the +x cell and the rows ahead (an upper bound
 * when groups are skipped). */
static WALK_INLINE void cell_candidates(void *visitor, const cpu_search *s, const half_rows *h,
                                        size_t c)
{
    uint64_t m = s->cell_start[c + 1] - s->cell_start[c], ahead = 0;
    for (int r = 0; r < s->g.half_row_count; r++) ahead += h->end[r] - h->begin[r];
    for (int w = 0; w < h->wrap_count; w++)
        ahead += s->cell_start[h->wrap_cell_end[w]] - s->cell_start[h->wrap_cell_begin[w]];
    *(uint64_t *)visitor += m * (ahead + (h->own_end - s->cell_start[c + 1])) + m * (m - 1) / 2;
}

DEFINE_WALK(walk_candidates, cell_candidates, walk_no_query)

/* With point sets or masks, the candidates of each query's own ranges: a
 * walk without distance tests, much tighter than the whole rows where most
 * pairs are off (a few particles of one set among many of another). */
static WALK_INLINE void query_candidates(void *visitor, const cpu_search *s,
                                         const sphnb_query *q, const sphnb_ranges *ranges)
{
    (void)s, (void)q;
    uint64_t m = 0;
    for (int r = 0; r < ranges->count; r++) m += ranges->end[r] - ranges->begin[r];
    *(uint64_t *)visitor += m;
}

DEFINE_WALK(walk_filtered_candidates, walk_no_cell, query_candidates)

/* A part's candidate bound, in cells and queries: at_cell records the
 * cell's bound from its rows (or, with point sets or masks, starts it at 0
 * for the queries' own ranges to fill). */
typedef struct cell_bounds {
    uint64_t *per_cell;
    size_t cell;
} cell_bounds;

static WALK_INLINE void bound_of_cell(void *visitor, const cpu_search *s, const half_rows *h,
                                      size_t c)
{
    cell_bounds *v = visitor;
    uint64_t bound = 0;
    if (!s->qmask) cell_candidates(&bound, s, h, c);
    v->per_cell[c] = bound;
    v->cell = c;
}

static WALK_INLINE void bound_of_query(void *visitor, const cpu_search *s, const sphnb_query *q,
                                       const sphnb_ranges *ranges)
{
    cell_bounds *v = visitor;
    query_candidates(v->per_cell + v->cell, s, q, ranges);
}

DEFINE_WALK(walk_cell_bounds, bound_of_cell, walk_no_query)
DEFINE_WALK(walk_filtered_cell_bounds, bound_of_cell, bound_of_query)

typedef struct bounds_job {
    cpu_search *s;
    uint64_t *bound;
} bounds_job;

/* Thread t's cells' bounds (each cell's its own: any split gives the same). */
static void cell_bounds_part(void *arg, int t, int threads)
{
    (void)threads;
    bounds_job *job = arg;
    cpu_search *s = job->s;
    cell_bounds v = {job->bound, 0};
    if (s->qmask)
        walk_filtered_cell_bounds(s, s->chunk_cell[t], s->chunk_cell[t + 1], &v, 0);
    else
        walk_cell_bounds(s, s->chunk_cell[t], s->chunk_cell[t + 1], &v, 0);
}

/* Parts: runs of cells of at most PART_SLOTS particles and PART_CANDIDATES
 * candidates (dense clusters: a cell of m particles tests m^2 / 2), the
 * same for every thread count. Returns SPHNB_OK with no parts made when one
 * cell alone tests more than FUSED_MAX_PAIRS candidates. */
static sphnb_status make_fused_parts(cpu_search *s, size_t *window_capacity,
                                     uint64_t *pair_capacity)
{
    uint64_t *bound;
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, bound, s->cells, "candidate bounds"));
    bounds_job job = {s, bound};
    int threads = s->threads; /* the shares of chunk_cell */
    sphnb__parallel(&threads, cell_bounds_part, &job);
    /* Room a part needs: its window, and a pair for every candidate it tests
     * (a bound; the pages a buffer does not fill are never touched). */
    *window_capacity = 0;
    *pair_capacity = 0;
    size_t parts = 0;
    for (int fill = 0; fill < 2; fill++) { /* count the parts, then make them */
        uint64_t candidates = 0;
        size_t start = 0;
        parts = 0;
        for (size_t c = 0; c < s->cells; c++) {
            if (bound[c] > FUSED_MAX_PAIRS) {
                sphnb__free(s->ctx, bound);
                *pair_capacity = bound[c];
                return SPHNB_OK;
            }
            if (c == 0 || s->cell_start[c] - s->cell_start[start] >= PART_SLOTS ||
                candidates + bound[c] > PART_CANDIDATES) {
                if (fill) s->part_cell[parts] = c;
                parts++;
                start = c;
                candidates = 0;
            }
            candidates += bound[c];
            *pair_capacity = candidates > *pair_capacity ? candidates : *pair_capacity;
        }
        if (!fill) {
            sphnb_status st = SPHNB_ALLOC(s->ctx, s->part_cell, parts + 1, "grid-order parts");
            if (st == SPHNB_OK)
                st = SPHNB_ALLOC(s->ctx, s->fused_window_end, parts + 1, "grid-order parts");
            if (st != SPHNB_OK) {
                sphnb__free(s->ctx, bound);
                return st;
            }
        }
    }
    sphnb__free(s->ctx, bound);
    s->part_cell[parts] = s->cells;
    s->part_count = parts;
    for (size_t k = 0; k < parts; k++) {
        size_t c0 = s->part_cell[k], c1 = s->part_cell[k + 1];
        s->fused_window_end[k] = walk_reach_end(s, c0, c1);
        size_t window = s->fused_window_end[k] - s->cell_start[c0] + 8;
        *window_capacity = window > *window_capacity ? window : *window_capacity;
    }
    return SPHNB_OK;
}

/* Part k of a round: the walk with the count kernel that also writes the
 * pairs, into the thread's window and buffer. */
typedef struct fused_visit {
    const sphnb_kernels *K;
    size_t base;
    uint32_t *cnt, *at;
} fused_visit;

static WALK_INLINE void fused_query(void *visitor, const cpu_search *s, const sphnb_query *q,
                                    const sphnb_ranges *ranges)
{
    fused_visit *v = visitor;
    uint32_t active = 0;
    v->cnt[q->slot - v->base] +=
        v->K->count_emit(&s->soa, q, ranges, v->base, v->cnt, &active, &v->at);
}

DEFINE_WALK(walk_fused, walk_no_cell, fused_query)

static uint64_t fused_part(void *arg, size_t k, int t, uint32_t *buffer)
{
    fused_round *round = arg;
    cpu_search *s = round->s;
    size_t c0 = s->part_cell[k], c1 = s->part_cell[k + 1], base = s->cell_start[c0];
    uint32_t *cnt = round->windows + round->window_capacity * (size_t)t;
    memset(cnt, 0, (s->fused_window_end[k] - base + 8) * sizeof *cnt);
    fused_visit v = {s->kernels, base, cnt, buffer};
    walk_fused(s, c0, c1, &v, 1);
    return (uint64_t)(v.at - buffer) / 2;
}

/* On the calling thread, in part order: the part's window into the counts. */
static void fused_part_done(void *arg, size_t part, int t, uint64_t pairs)
{
    fused_round *round = arg;
    cpu_search *s = round->s;
    size_t base = s->cell_start[s->part_cell[part]];
    const uint32_t *w = round->windows + round->window_capacity * (size_t)t;
    for (size_t i = 0; i < s->fused_window_end[part] - base; i++)
        s->count_sorted_all[base + i] += w[i];
    s->pair_total += pairs;
}

/* The grid-order array's first pass: part k counted, its window as the one
 * pass leaves it, its pairs returned (nothing written). */
static uint64_t count_part(void *arg, size_t k, int t, uint32_t *buffer)
{
    (void)buffer;
    fused_round *round = arg;
    cpu_search *s = round->s;
    size_t c0 = s->part_cell[k], c1 = s->part_cell[k + 1], base = s->cell_start[c0];
    uint32_t *cnt = round->windows + round->window_capacity * (size_t)t;
    memset(cnt, 0, (s->fused_window_end[k] - base + 8) * sizeof *cnt);
    count_visit v = {s->kernels, base, cnt, NULL, NULL, 0};
    walk_count(s, c0, c1, &v, 1);
    return v.pairs;
}

static void count_part_done(void *arg, size_t part, int t, uint64_t pairs)
{
    fused_round *round = arg;
    fused_part_done(arg, part, t, pairs);
    round->part_offsets[part + 1] = pairs; /* summed into offsets after */
}

static void fused_counts(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->n, threads, t, &b, &e);
    for (size_t k = b; k < e; k++) s->counts[s->perm[k]] = s->count_sorted_all[k];
}


/* Pairs into the array in grid order: the parts counted (rounds of one part
 * a thread, windows added in part order), the array opened for their total
 * (the one limit check), then each part written again into a buffer and
 * copied to its place. */
static sphnb_status count_and_place(cpu_search *s, fused_round *round)
{
    sphnb_context *ctx = s->ctx;
    const size_t parts = s->part_count;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, round->part_offsets, parts + 1, "part offsets"));
    round->part_offsets[0] = 0;
    sphnb_status st = sphnb__writer_stream_parts(ctx, NULL, s->threads, parts, 1, count_part,
                                                 count_part_done, round, NULL);
    for (size_t k = 0; st == SPHNB_OK && k < parts; k++)
        round->part_offsets[k + 1] += round->part_offsets[k];
    if (st == SPHNB_OK)
        st = sphnb__writer_open(ctx, s->out, s->in->what, s->n, round->part_offsets[parts], NULL,
                                1, NULL);
    /* +slack: the kernel stores whole groups of 8 */
    if (st == SPHNB_OK)
        st = sphnb__writer_stream_parts(ctx, s->out, s->threads, parts,
                                        round->pair_capacity + SPHNB_EMIT_SLACK, fused_part, NULL,
                                        round, round->part_offsets);
    sphnb__free(ctx, round->part_offsets);
    round->part_offsets = NULL;
    return st;
}

/* Returns SPHNB_OK with *done = 0, having changed nothing the other path
 * uses, when a part would need more than FUSED_MAX_PAIRS of buffer. */
sphnb_status sphnb__cpu_count_and_stream(cpu_search *s, int *done)
{
    sphnb_context *ctx = s->ctx;
    fused_round round;
    memset(&round, 0, sizeof round);
    round.s = s;
    *done = 0;
    FORWARD_IF_ERROR(make_fused_parts(s, &round.window_capacity, &round.pair_capacity));
    if (!s->part_count) {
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
    s->pair_total = 0;
    sphnb_status st;
    if (s->out->sink) /* +slack: the kernel stores whole groups of 8 */
        st = sphnb__writer_stream_parts(ctx, s->out, s->threads, s->part_count,
                                        round.pair_capacity + SPHNB_EMIT_SLACK, fused_part,
                                        fused_part_done, &round, NULL);
    else
        st = count_and_place(s, &round);
    sphnb__free(ctx, round.windows);
    FORWARD_IF_ERROR(st);
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->counts, s->n, "counts"));
    int used = s->n < 65536 ? 1 : s->threads;
    sphnb__parallel(&used, fused_counts, s);
    return SPHNB_OK;
}
