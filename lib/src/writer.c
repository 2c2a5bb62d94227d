/*
 * The writer (writer.h): the output-limit check, the result's arrays and
 * the pair sink, for every producer.
 */
#include "writer.h"

#include <stdio.h>
#include <string.h>

static void format_bytes(char *buf, size_t cap, double bytes)
{
    const char *units[] = {"bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"};
    int u = 0;
    while (bytes >= 1024.0 && u < 6) {
        bytes /= 1024.0;
        u++;
    }
    snprintf(buf, cap, u ? "%.1f %s" : "%.0f %s", bytes, units[u]);
}

sphnb_status sphnb__check_output_size(sphnb_context *ctx, uint64_t items, size_t item_size,
                                      const char *what)
{
    double need = (double)items * (double)item_size;
    if (items <= SIZE_MAX / item_size && need <= (double)ctx->output_limit) return SPHNB_OK;
    char need_text[32], limit_text[32];
    format_bytes(need_text, sizeof need_text, need);
    format_bytes(limit_text, sizeof limit_text, (double)ctx->output_limit);
    return sphnb__fail(ctx, SPHNB_ERR_OUTPUT_TOO_LARGE,
                       "%s would need %s but the output limit is %s; ask for counts only, "
                       "or raise sphnb_config.output_limit_bytes",
                       what, need_text, limit_text);
}

/* 32-bit words a pair counts for under the limit: 2 in the array (none
 * when a sink takes the pairs and no lists keep the walk from handing them
 * over as found), 1 more for the staging copy of sorted output. A rule of
 * what was asked for, not of the backend, so every backend refuses the
 * same searches. */
static uint64_t words_a_pair(const sphnb_writer *w, unsigned what)
{
    if (!(what & SPHNB_PAIRS)) return 0;
    const int sorted = (what & SPHNB_SORTED) != 0;
    const int array = !w->sink || (!sorted && (what & SPHNB_LISTS));
    return (array ? 2u : 0u) + (sorted ? 1u : 0u);
}

sphnb_status sphnb__writer_check(sphnb_context *ctx, const sphnb_writer *w, unsigned what,
                                 uint64_t pairs, uint64_t entries)
{
    const int want_pairs = (what & SPHNB_PAIRS) != 0, want_lists = (what & SPHNB_LISTS) != 0;
    if (!want_lists) entries = 0;
    /* a list entry: 4 bytes in the output and 4 in its staging copy */
    const uint64_t words = words_a_pair(w, what) * pairs + 2 * entries;
    const char *staged = want_lists || (what & SPHNB_SORTED) ? " (with their staging copy)" : "";
    char what_text[160];
    if (want_pairs && want_lists)
        snprintf(what_text, sizeof what_text, "%llu pairs and %llu list entries%s",
                 (unsigned long long)pairs, (unsigned long long)entries, staged);
    else if (want_pairs)
        snprintf(what_text, sizeof what_text, "the pair list of %llu pairs%s",
                 (unsigned long long)pairs, staged);
    else
        snprintf(what_text, sizeof what_text, "the neighbour lists of %llu entries%s",
                 (unsigned long long)entries, staged);
    return sphnb__check_output_size(ctx, words, sizeof(uint32_t), what_text);
}

sphnb_status sphnb__writer_open(sphnb_context *ctx, const sphnb_writer *w, unsigned what,
                                size_t n, uint64_t pairs, const uint32_t *list_counts,
                                int pair_array, uint64_t *entries)
{
    uint64_t listed = 0;
    if (what & SPHNB_LISTS) {
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, ctx->list_offsets, n + 1, "list offsets"));
        listed = sphnb__prefix_sum(list_counts, n, ctx->list_offsets);
    }
    if (entries) *entries = listed;
    FORWARD_IF_ERROR(sphnb__writer_check(ctx, w, what, pairs, listed));
    if (what & SPHNB_LISTS)
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, ctx->list_indices, listed, "list indices"));
    if ((what & SPHNB_PAIRS) && pair_array)
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, ctx->pairs, 2 * pairs, "pairs"));
    return SPHNB_OK;
}

sphnb_status sphnb__writer_sink(sphnb_context *ctx, sphnb_writer *w, const uint32_t *pairs,
                                uint64_t count)
{
    w->streamed = 1;
    if (count == 0) return SPHNB_OK;
    RETURN_ERROR_IF(w->sink(pairs, (size_t)count, w->sink_user), ctx, SPHNB_ERR_ABORTED,
                    "search stopped by the pair sink");
    return SPHNB_OK;
}

typedef struct part_round {
    sphnb_fill_part_fn fill;
    void *arg;
    size_t first, parts;
    uint32_t *buffers; /* 2 * capacity indices a thread */
    uint64_t capacity;
    uint64_t filled[1024];
    const uint64_t *offsets; /* the array's parts, or NULL */
    uint32_t *array;
    uint8_t mismatch[1024];
} part_round;

static void fill_one_part(void *arg, int t, int threads)
{
    (void)threads;
    part_round *round = arg;
    size_t part = round->first + (size_t)t;
    uint32_t *buffer = round->buffers + 2 * round->capacity * (size_t)t;
    round->filled[t] = part < round->parts ? round->fill(round->arg, part, t, buffer) : 0;
    if (round->array && part < round->parts) { /* to its place, in parallel */
        const uint64_t at = round->offsets[part], m = round->offsets[part + 1] - at;
        round->mismatch[t] |= round->filled[t] != m;
        if (round->filled[t] == m) memcpy(round->array + 2 * at, buffer, 2 * m * sizeof *buffer);
    }
}

sphnb_status sphnb__writer_stream_parts(sphnb_context *ctx, sphnb_writer *w, int threads,
                                        size_t parts, uint64_t capacity, sphnb_fill_part_fn fill,
                                        sphnb_part_done_fn done, void *arg,
                                        const uint64_t *part_offsets)
{
    if (threads > 1024) threads = 1024;
    if ((size_t)threads > parts) threads = parts ? (int)parts : 1;
    part_round *round;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, round, 1, "pair round"));
    memset(round, 0, sizeof *round);
    round->fill = fill;
    round->arg = arg;
    round->parts = parts;
    round->capacity = capacity;
    const int to_sink = w && w->sink;
    if (w && !w->sink) { /* the array, opened for the parts' total */
        round->offsets = part_offsets;
        round->array = ctx->pairs;
    }
    sphnb_status st = SPHNB_ALLOC(ctx, round->buffers, 2 * (size_t)capacity * (size_t)threads + 2,
                                  "pair part buffers");
    for (size_t k = 0; st == SPHNB_OK && k < parts; k += (size_t)threads) {
        round->first = k;
        int used = threads;
        sphnb__parallel(&used, fill_one_part, round);
        for (int t = 0; t < used && st == SPHNB_OK && k + (size_t)t < parts; t++) {
            if (done) done(arg, k + (size_t)t, t, round->filled[t]);
            if (to_sink)
                st = sphnb__writer_sink(ctx, w, round->buffers + 2 * capacity * (size_t)t,
                                        round->filled[t]);
            else if (round->mismatch[t])
                st = sphnb__fail(ctx, SPHNB_ERR_BACKEND_FAILURE,
                                 "internal: part %zu found another number of pairs than it "
                                 "counted", k + (size_t)t);
        }
    }
    sphnb__free(ctx, round->buffers);
    sphnb__free(ctx, round);
    if (st == SPHNB_OK && to_sink) w->streamed = 1; /* even if empty */
    return st;
}

/* Pairs a producer left in an array go to the sink in blocks of this many. */
#define SINK_BLOCK_PAIRS ((uint64_t)1 << 16)

sphnb_status sphnb__writer_finish(sphnb_context *ctx, sphnb_writer *w, unsigned what,
                                  uint64_t pair_count)
{
    if (!(what & SPHNB_PAIRS) || !w->sink) return SPHNB_OK;
    sphnb_status st = SPHNB_OK;
    const uint64_t total = w->streamed ? 0 : pair_count;
    for (uint64_t k = 0; k < total && st == SPHNB_OK; k += SINK_BLOCK_PAIRS)
        st = sphnb__writer_sink(ctx, w, ctx->pairs + 2 * k,
                                total - k < SINK_BLOCK_PAIRS ? total - k : SINK_BLOCK_PAIRS);
    sphnb__free(ctx, ctx->pairs);
    ctx->pairs = NULL;
    return st;
}
