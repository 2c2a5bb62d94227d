/*
 * The writer: every producer of pairs and lists (the CPU walk, the GLSL
 * rows, the skin's re-test, the box-within-r shortcut) puts its output into
 * the result through these, so the modes behave the same whoever produces.
 *
 * Phases of one search's output:
 *   open   - list offsets from the counts (the one prefix sum), then the one
 *            output-limit check, pairs and lists together, by the rule of
 *            sphnb_config::output_limit_bytes (the same on every backend),
 *            then the result's arrays (no pair array when a sink takes the
 *            pairs);
 *   write  - the producer fills its per-thread parts of those arrays (its
 *            own business: staged and sorted, replayed, re-tested), or hands
 *            its pairs to the sink part by part (sphnb__writer_stream_parts:
 *            rounds of one part a thread, handed out in part order);
 *   finish - pairs a producer left in the array while a sink is set go to
 *            the sink in blocks, and the array goes (sphnb__writer_finish).
 */
#ifndef SPHNB_WRITER_H
#define SPHNB_WRITER_H

#include "internal.h"

#include <string.h>

/* Where one search's pairs go. The front end makes one per search from the
 * caller's sphnb_set_pair_sink(); the skin makes its own to collect the
 * candidates of the wider search it runs through a backend. */
struct sphnb_writer {
    sphnb_pair_sink_fn sink; /* NULL: the pairs are the result's array */
    void *sink_user;
    int streamed;            /* the producer handed its pairs to the sink */
};

/* Whether the producer should hand pairs to the sink itself (no array). */
static inline int sphnb__writer_sinks(const sphnb_writer *w, unsigned what)
{
    return w->sink && (what & SPHNB_PAIRS);
}

/* The one output-limit check: `pairs` pairs and `entries` list entries of a
 * search asked for `what` (SPHNB_PAIRS / SPHNB_LISTS / SPHNB_SORTED), by
 * the rule of sphnb_config::output_limit_bytes; a message naming both. */
sphnb_status sphnb__writer_check(sphnb_context *ctx, const sphnb_writer *w, unsigned what,
                                 uint64_t pairs, uint64_t entries);

/* Opens the output of a search over n particles: with SPHNB_LISTS, the list
 * offsets from list_counts (ctx->list_offsets), then the check, then
 * ctx->list_indices and, with SPHNB_PAIRS and `pair_array`, ctx->pairs for
 * `pairs` pairs. Returns the number of list entries in *entries (may be
 * NULL). */
sphnb_status sphnb__writer_open(sphnb_context *ctx, const sphnb_writer *w, unsigned what,
                                size_t n, uint64_t pairs, const uint32_t *list_counts,
                                int pair_array, uint64_t *entries);

/* Hands `count` pairs to the sink (which must be set) and marks the pairs
 * as streamed; SPHNB_ERR_ABORTED if the sink asks to stop. */
sphnb_status sphnb__writer_sink(sphnb_context *ctx, sphnb_writer *w, const uint32_t *pairs,
                                uint64_t count);

/* Pairs in `parts` parts, in part order: round after round each of up to
 * `threads` threads fills one part, fill(arg, part, t, buffer) writing at
 * most `capacity` pairs into its own buffer and returning how many; then the
 * calling thread runs done(arg, part, t, pairs) when given (e.g. to add the
 * part's counts) and
 *   - with a sink, hands the buffers to it (no array);
 *   - without one, each thread has already copied its part to its place in
 *     ctx->pairs (opened for the total), part k at part_offsets[k]; a part
 *     that found another number of pairs is an error;
 *   - with w NULL, nothing is written: the rounds only count (fill returns
 *     the part's pairs, done gets them).
 * Parts do not depend on the thread count, so neither do the blocks the sink
 * sees, nor the array. */
typedef uint64_t (*sphnb_fill_part_fn)(void *arg, size_t part, int t, uint32_t *buffer);
typedef void (*sphnb_part_done_fn)(void *arg, size_t part, int t, uint64_t pairs);
sphnb_status sphnb__writer_stream_parts(sphnb_context *ctx, sphnb_writer *w, int threads,
                                        size_t parts, uint64_t capacity, sphnb_fill_part_fn fill,
                                        sphnb_part_done_fn done, void *arg,
                                        const uint64_t *part_offsets);

/* A neighbour segment in the output's order: m entries from src to dst,
 * sorted ascending for sorted output (scratch holds m). */
static inline void sphnb__put_segment(uint32_t *dst, const uint32_t *src, size_t m, int sorted,
                                      uint32_t *scratch)
{
    memcpy(dst, src, m * sizeof *dst);
    if (sorted) sphnb__sort_u32(dst, m, scratch);
}

/* Row i's pairs (i, js[q]), q < m, at dst (js ascending: the canonical
 * order); returns past them. */
static inline uint32_t *sphnb__put_pair_row(uint32_t *dst, uint32_t i, const uint32_t *js,
                                            size_t m)
{
    for (size_t q = 0; q < m; q++) {
        *dst++ = i;
        *dst++ = js[q];
    }
    return dst;
}

/* After a search: with SPHNB_PAIRS and a sink, pairs not streamed go from
 * ctx->pairs to the sink in blocks, and the array is freed. */
sphnb_status sphnb__writer_finish(sphnb_context *ctx, sphnb_writer *w, unsigned what,
                                  uint64_t pair_count);

#endif /* SPHNB_WRITER_H */
