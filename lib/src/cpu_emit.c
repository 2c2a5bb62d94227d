/*
 * CPU backend, phase 4: the emit (pairs or lists asked for).
 *
 * Phases:
 *   size    - offsets from the counts, the output (and its staging) checked
 *             against the limit, then allocated;
 *   cursors - per window slot, where each thread writes into a staged
 *             segment (make_cursors);
 *   replay  - the walk again, replaying the hit masks the count recorded (or
 *             testing again past their budget), each hit staged in sorted
 *             order, or written straight in grid order (the default);
 *   place   - each particle's staged segment moved to its place in the
 *             output and sorted (place_range); for a pair sink, part by part
 *             into per-thread buffers handed out in order (stream_pairs).
 */
#include "cpu_walk.h"
#include "writer.h"

#include <string.h>

/* At most this many pairs a part of the sorted output (dense clusters), so
 * a sink's buffers stay small whatever the data. */
#define PART_PAIRS ((uint64_t)1 << 20)

/* Bits [pos, pos + count) of the stream, count in 1..64. */
static inline uint64_t take_bits(const uint64_t *stream, uint64_t pos, uint64_t count)
{
    size_t w = (size_t)(pos >> 6);
    unsigned shift = (unsigned)(pos & 63);
    uint64_t v = stream[w] >> shift;
    if (shift && shift + count > 64) v |= stream[w + 1] << (64 - shift);
    return count == 64 ? v : v & ((UINT64_C(1) << count) - 1);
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

static inline void stage_hit(const cpu_search *s, stage_cursor *c, const sphnb_query *q,
                             size_t a, uint32_t pa, size_t j)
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
        if (s->soa.dir_member) { /* as count_emit writes it: which kernel holds which */
            sphnb__member_pair(&s->soa, q, j, c->grid_out);
        } else {
            c->grid_out[0] = pa < pj ? pa : pj;
            c->grid_out[1] = pa < pj ? pj : pa;
        }
        c->grid_out += 2;
    }
    if (c->pc) {
        if (pa < pj) /* the pair belongs to its lower original index */
            s->stage_pairs[c->own_p++] = pj;
        else
            s->stage_pairs[c->pc[j - c->base]++] = pa;
    }
}

/* Thread t's emission: the walk again, replaying the hit masks it recorded
 * when counting, or, when they did not fit the budget, testing the distances
 * again. */
typedef struct emit_visit {
    stage_cursor cur;
    const uint64_t *stream; /* the thread's hit masks, or NULL */
    uint64_t pos;           /* bit position in the stream */
    uint32_t hits[HIT_BLOCK + 8];
} emit_visit;

static WALK_INLINE void emit_query(void *visitor, const cpu_search *s, const sphnb_query *q,
                                   const sphnb_ranges *ranges)
{
    emit_visit *v = visitor;
    stage_cursor *cur = &v->cur;
    const uint64_t *stream = v->stream;
    const size_t base = cur->base, a = q->slot;
    const uint32_t pa = s->perm[a];
    if (cur->lc) cur->own_l = cur->lc[a - base];
    if (cur->pc) cur->own_p = cur->pc[a - base];
    for (int r = 0; r < ranges->count; r++) {
        size_t b = ranges->begin[r], e = ranges->end[r];
        if (stream) { /* a range's masks are contiguous bits: a word at a time */
            const uint64_t span = sphnb__mask_bits(e - b);
            for (uint64_t off = 0; off < span; off += 64) {
                uint64_t word = take_bits(stream, v->pos + off, span - off < 64 ? span - off : 64);
                while (word) {
                    size_t j = b + (size_t)(off + (uint64_t)__builtin_ctzll(word));
                    word &= word - 1;
                    stage_hit(s, cur, q, a, pa, j);
                }
            }
            v->pos += span;
            continue;
        }
        for (; b < e; b += HIT_BLOCK) {
            size_t len = e - b < HIT_BLOCK ? e - b : HIT_BLOCK;
            size_t found = s->kernels->find(&s->soa, q, b, len, v->hits);
            for (size_t k = 0; k < found; k++) stage_hit(s, cur, q, a, pa, b + v->hits[k]);
        }
    }
    if (cur->lc) cur->lc[a - base] = cur->own_l;
    if (cur->pc) cur->pc[a - base] = cur->own_p;
}

DEFINE_WALK(walk_emit, walk_no_cell, emit_query)

static void emit_chunk(void *arg, int t, int threads)
{
    (void)threads;
    cpu_search *s = arg;
    emit_visit v;
    v.cur = (stage_cursor){s->emit_lists ? s->list_cursor + s->priv_offset[t] : NULL,
                           s->pair_cursor ? s->pair_cursor + s->priv_offset[t] : NULL,
                           s->priv_begin[t], 0, 0, NULL};
    v.stream = s->use_bits ? s->bits + s->bits_offset[t] : NULL;
    v.pos = 0;
    if (s->emit_pairs && !s->sorted_output) {
        uint64_t first = 0; /* this thread's pairs follow those of the threads before */
        for (int w = 0; w < t; w++) first += s->thread_pairs[w];
        v.cur.grid_out = s->pairs + 2 * first;
    }
    /* the query's coordinates: to test again, or for which kernel holds which */
    walk_emit(s, s->chunk_cell[t], s->chunk_cell[t + 1], &v, !v.stream || s->soa.dir_member);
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
            size_t m = (size_t)(s->list_offsets[i + 1] - s->list_offsets[i]);
            sphnb__put_segment(s->list_indices + s->list_offsets[i],
                               s->stage_lists + s->stage_list_offsets[k], m, s->sorted_output,
                               scratch);
        }
        if (s->pair_cursor) {
            size_t m = (size_t)(s->pair_offsets[i + 1] - s->pair_offsets[i]);
            sphnb__put_segment(scratch, s->stage_pairs + s->stage_pair_offsets[k], m, 1,
                               scratch + s->emit_buffer_size);
            sphnb__put_pair_row(pairs_out + 2 * (s->pair_offsets[i] - pairs_first), (uint32_t)i,
                                scratch, m);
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

/* Sorted pairs to a pair sink: the writer's rounds give each thread one part
 * (a range of original indices, see make_index_parts) whose staged segments
 * it places into its own buffer. (Grid order streams in one pass:
 * sphnb__cpu_count_and_stream.) */
static uint64_t fill_part(void *arg, size_t k, int t, uint32_t *buffer)
{
    cpu_search *s = arg;
    size_t b = s->index_part[k], e = s->index_part[k + 1];
    place_range(s, t, b, e, buffer, s->pair_offsets[b]);
    return s->pair_offsets[e] - s->pair_offsets[b];
}

static sphnb_status stream_pairs(cpu_search *s)
{
    uint64_t capacity = 0; /* pairs of the largest part */
    for (size_t k = 0; k < s->part_count; k++) {
        uint64_t m = s->pair_offsets[s->index_part[k + 1]] - s->pair_offsets[s->index_part[k]];
        capacity = m > capacity ? m : capacity;
    }
    return sphnb__writer_stream_parts(s->ctx, s->out, s->threads, s->part_count, capacity,
                                      fill_part, NULL, s, NULL);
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

sphnb_status sphnb__cpu_emit_neighbours(cpu_search *s, uint32_t max_count)
{
    sphnb_context *ctx = s->ctx;
    const int stage_pairs = s->emit_pairs && s->sorted_output;
    uint64_t pairs = s->pair_total, entries = 0;
    /* A pair sink takes sorted pairs part by part, without a pair array.
     * Grid order reaches here only when the one pass could not be used
     * (lists asked for, or a dense cluster): then the writer hands the
     * array over. */
    s->stream = sphnb__writer_sinks(s->out, s->in->what) && stage_pairs;
    if (stage_pairs) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->pair_offsets, s->n + 1, "pair offsets"));
        pairs = sphnb__prefix_sum(s->low, s->n, s->pair_offsets);
    }
    if (s->stream) FORWARD_IF_ERROR(make_index_parts(s));
    /* the output checked (with its staging, by the writer's rule) before it
     * or the staging is allocated */
    FORWARD_IF_ERROR(sphnb__writer_open(ctx, s->out, s->in->what, s->n, pairs, s->counts,
                                        s->emit_pairs && !s->stream, &entries));
    if (stage_pairs) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->stage_pairs, pairs, "staged pairs"));
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->stage_pair_offsets, s->n + 1, "staged pair offsets"));
        sphnb__prefix_sum(s->slot_low, s->n, s->stage_pair_offsets);
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->pair_cursor, s->priv_total, "pair cursors"));
    }
    if (s->emit_lists) {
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
