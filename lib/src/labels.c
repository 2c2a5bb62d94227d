/*
 * sphnb_search_labelled(): point sets given as one set id per particle, in
 * the caller's particle order, and the results in that order.
 *
 *   1. scan     set ids in range (the first bad one is named), positions
 *               finite (named by the caller's index), set sizes, and whether
 *               each set is one run of consecutive particles
 *   2. group    runs: the sets are slices of the caller's arrays, searched in
 *               place, in the order the runs come (the activation table
 *               permuted to match), so the numbering is the caller's;
 *               otherwise positions and mask are gathered set after set and
 *               order[g] remembers the caller's index of grouped particle g
 *   3. search   sphnb_search_sets() on the sets
 *   4. map back (grouped only) counts and lists to the caller's places,
 *               pairs renamed to (i, j), i < j, and, with SPHNB_SORTED,
 *               bucketed by i and sorted by j, lists sorted; pairs for a
 *               pair sink are collected as an array and handed over after
 */
#include "internal.h"
#include "writer.h"

#include <assert.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

typedef struct grouping {
    int runs;                          /* every set is one run: searched in place */
    int set_count;
    size_t size[SPHNB_MAX_SETS];       /* particles in each set */
    size_t first[SPHNB_MAX_SETS];      /* where a set's run starts (runs) */
    int slot[SPHNB_MAX_SETS];          /* set -> its place among the searched sets */
    uint32_t *order;                   /* grouped g -> caller's index (not runs) */
    void *xyz;                         /* grouped positions, packed (not runs) */
    uint8_t *mask;                     /* grouped mask (not runs, mask given) */
    double *h;                         /* grouped smoothing lengths (not runs, h set) */
} grouping;

static sphnb_status scan(sphnb_context *ctx, const sphnb_positions *pos, const uint8_t *set_of,
                         int set_count, grouping *gr)
{
    const size_t n = pos->count;
    const size_t scalar = pos->type == SPHNB_FLOAT32 ? sizeof(float) : sizeof(double);
    const size_t stride = pos->stride ? pos->stride : 3 * scalar;
    int last = -1;
    int seen[SPHNB_MAX_SETS] = {0};
    gr->runs = 1;
    for (size_t i = 0; i < n; i++) {
        const int s = set_of ? set_of[i] : 0;
        RETURN_ERROR_IF(s >= set_count, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                        "sphnb_search_labelled: set_of[%zu] is %d, but set_count is %d "
                        "(set ids are 0 .. %d)",
                        i, s, set_count, set_count - 1);
        if (s != last) {
            if (seen[s]) gr->runs = 0; /* the set comes back after another */
            seen[s] = 1;
            gr->first[s] = i;
            last = s;
        }
        gr->size[s]++;
        const char *p = (const char *)pos->data + i * stride;
        for (int a = 0; a < 3; a++) {
            double v = pos->type == SPHNB_FLOAT32 ? (double)((const float *)p)[a]
                                                  : ((const double *)p)[a];
            RETURN_ERROR_IF(!isfinite(v), ctx, SPHNB_ERR_NONFINITE_POSITION,
                            "positions[%zu].%c is %s", i, "xyz"[a],
                            isnan(v) ? "NaN" : (v > 0 ? "+Inf" : "-Inf"));
        }
    }
    /* Searched sets: runs in the order they come, the empty sets after them. */
    int k = 0;
    if (gr->runs) {
        for (size_t i = 0; i < n; i += gr->size[set_of ? set_of[i] : 0]) {
            const int s = set_of ? set_of[i] : 0;
            gr->slot[s] = k++;
        }
    } else {
        for (int s = 0; s < set_count; s++)
            if (gr->size[s]) gr->slot[s] = k++;
    }
    for (int s = 0; s < set_count; s++)
        if (!gr->size[s]) gr->slot[s] = k++;
    gr->set_count = set_count;
    return SPHNB_OK;
}

/* Gathers positions and mask set after set (stable within a set). */
static sphnb_status group(sphnb_context *ctx, const sphnb_positions *pos, const uint8_t *set_of,
                          const uint8_t *mask, grouping *gr, size_t *start)
{
    const size_t n = pos->count;
    const size_t scalar = pos->type == SPHNB_FLOAT32 ? sizeof(float) : sizeof(double);
    const size_t stride = pos->stride ? pos->stride : 3 * scalar;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, gr->order, n, "the grouping of the sets"));
    FORWARD_IF_ERROR(sphnb__alloc_or_fail(ctx, &gr->xyz, n, 3 * scalar,
                                          "the positions grouped by set"));
    if (mask) FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, gr->mask, n, "the mask grouped by set"));
    if (ctx->h_data)
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, gr->h, n, "the smoothing lengths grouped by set"));
    size_t at[SPHNB_MAX_SETS];
    for (int s = 0; s < gr->set_count; s++) at[s] = start[gr->slot[s]];
    for (size_t i = 0; i < n; i++) {
        const size_t g = at[set_of[i]]++;
        gr->order[g] = (uint32_t)i;
        memcpy((char *)gr->xyz + g * 3 * scalar, (const char *)pos->data + i * stride, 3 * scalar);
        if (mask) gr->mask[g] = mask[i];
        if (gr->h) {
            gr->h[g] = sphnb__h_value(ctx->h_data, ctx->h_type, ctx->h_stride, i);
        }
    }
    return SPHNB_OK;
}

/* counts[g] -> counts[order[g]] */
static sphnb_status map_counts(sphnb_context *ctx, size_t n, const uint32_t *order)
{
    uint32_t *mapped;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, mapped, n, "counts in the caller's order"));
    for (size_t g = 0; g < n; g++) mapped[order[g]] = ctx->counts[g];
    sphnb__free(ctx, ctx->counts);
    ctx->counts = mapped;
    return SPHNB_OK;
}

/* Pairs renamed through `order`: to (i, j), i < j, with their pair flags
 * (NULL: none) turned with them, or, `ordered` (gather / scatter pairs),
 * both ends renamed in place; `sorted`: then by i, then j. */
static sphnb_status map_pairs(sphnb_context *ctx, uint32_t *pairs, uint8_t *flags,
                              uint8_t *images, uint64_t count, size_t n, const uint32_t *order,
                              int ordered, int sorted)
{
    for (uint64_t k = 0; k < count; k++) {
        const uint32_t a = order[pairs[2 * k]], b = order[pairs[2 * k + 1]];
        const int turn = !ordered && a > b;
        pairs[2 * k] = turn ? b : a;
        pairs[2 * k + 1] = turn ? a : b;
        if (flags && turn) /* j in i's kernel <-> i in j's */
            flags[k] = (uint8_t)((flags[k] & SPHNB_PAIR_J_IN_I) << 1 |
                                 (flags[k] & SPHNB_PAIR_I_IN_J) >> 1);
        if (images && turn) /* k -> -k on every axis: k + 1 -> 2 - (k + 1) */
            images[k] = (uint8_t)(0x2Au - images[k]);
    }
    if (!sorted || count == 0) return SPHNB_OK;
    /* Bucket (j, flags) by i (counting sort), sort each bucket, write back. */
    uint64_t *end = NULL, *js = NULL;
    sphnb_status st = SPHNB_ALLOC(ctx, end, n + 1, "the pairs' buckets");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, js, count, "the pairs being sorted");
    if (st == SPHNB_OK) {
        memset(end, 0, (n + 1) * sizeof *end);
        for (uint64_t k = 0; k < count; k++) end[pairs[2 * k] + 1]++;
        for (size_t i = 0; i < n; i++) end[i + 1] += end[i];
        /* end[i] is where bucket i starts; after the scatter, where it ends */
        for (uint64_t k = 0; k < count; k++)
            js[end[pairs[2 * k]]++] = (uint64_t)pairs[2 * k + 1] << 16 |
                                      (uint64_t)(images ? images[k] : 0u) << 8 |
                                      (flags ? flags[k] : 0u);
        uint64_t b = 0;
        for (size_t i = 0; i < n; i++) {
            const uint64_t e = end[i];
            sphnb__sort_u64(js + b, (size_t)(e - b));
            for (uint64_t k = b; k < e; k++) {
                pairs[2 * k] = (uint32_t)i;
                pairs[2 * k + 1] = (uint32_t)(js[k] >> 16);
                if (flags) flags[k] = (uint8_t)(js[k] & 0xFFu);
                if (images) images[k] = (uint8_t)(js[k] >> 8 & 0xFFu);
            }
            b = e;
        }
    }
    sphnb__free(ctx, js);
    sphnb__free(ctx, end);
    return st;
}

/* List of grouped g -> list of order[g], entries renamed; `sorted`: ascending. */
static sphnb_status map_lists(sphnb_context *ctx, size_t n, const uint32_t *order, int sorted)
{
    const uint64_t *offsets = ctx->list_offsets;
    const uint32_t *indices = ctx->list_indices;
    uint32_t *rank = NULL, *mapped = NULL, *scratch = NULL;
    uint64_t *mapped_offsets = NULL;
    sphnb_status st = SPHNB_ALLOC(ctx, rank, n, "the grouping's inverse");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, mapped_offsets, n + 1, "list offsets");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, mapped, offsets[n], "list indices");
    uint64_t widest = 0;
    if (st == SPHNB_OK) {
        for (size_t g = 0; g < n; g++) rank[order[g]] = (uint32_t)g;
        mapped_offsets[0] = 0;
        for (size_t i = 0; i < n; i++) {
            const uint64_t len = offsets[rank[i] + 1] - offsets[rank[i]];
            widest = len > widest ? len : widest;
            mapped_offsets[i + 1] = mapped_offsets[i] + len;
        }
        if (sorted) st = SPHNB_ALLOC(ctx, scratch, widest, "a list being sorted");
    }
    for (size_t i = 0; st == SPHNB_OK && i < n; i++) {
        const uint32_t *from = indices + offsets[rank[i]];
        uint32_t *to = mapped + mapped_offsets[i];
        const size_t len = (size_t)(mapped_offsets[i + 1] - mapped_offsets[i]);
        for (size_t k = 0; k < len; k++) to[k] = order[from[k]];
        if (sorted) sphnb__sort_u32(to, len, scratch);
    }
    sphnb__free(ctx, scratch);
    sphnb__free(ctx, rank);
    if (st != SPHNB_OK) {
        sphnb__free(ctx, mapped);
        sphnb__free(ctx, mapped_offsets);
        return st;
    }
    sphnb__free(ctx, ctx->list_offsets);
    sphnb__free(ctx, ctx->list_indices);
    ctx->list_offsets = mapped_offsets;
    ctx->list_indices = mapped;
    return SPHNB_OK;
}

static sphnb_status map_back(sphnb_context *ctx, const grouping *gr, unsigned what,
                             sphnb_pair_sink_fn sink, sphnb_result *res)
{
    const size_t n = res->n;
    const int sorted = (what & SPHNB_SORTED) != 0;
    if (what & SPHNB_COUNTS) FORWARD_IF_ERROR(map_counts(ctx, n, gr->order));
    if (what & SPHNB_LISTS) FORWARD_IF_ERROR(map_lists(ctx, n, gr->order, sorted));
    if (what & SPHNB_PAIRS) {
        const int ordered = !(what & (SPHNB_PAIR_FLAGS | SPHNB_PAIR_IMAGES)) &&
                            (res->definition == SPHNB_DEFINITION_GATHER ||
                             res->definition == SPHNB_DEFINITION_SCATTER);
        FORWARD_IF_ERROR(map_pairs(ctx, ctx->pairs, ctx->pair_flags, ctx->pair_images,
                                   res->pair_count, n, gr->order, ordered, sorted));
        if (sink) { /* the renamed pairs to the caller's sink, as the front end would */
            sphnb_writer out = {sink, ctx->pair_sink_user, 0};
            FORWARD_IF_ERROR(sphnb__writer_finish(ctx, &out, what, res->pair_count));
        }
    }
    sphnb__show_outputs(ctx, res, what);
    return SPHNB_OK;
}

sphnb_status sphnb_search_labelled(sphnb_context *ctx, const sphnb_positions *pos,
                                   const uint8_t *set_of, int set_count, const uint8_t *active,
                                   const uint8_t *mask, double radius, unsigned what,
                                   const sphnb_result **result)
{
    assert(ctx && "sphnb_search_labelled: ctx is NULL");
    const double start = sphnb__now();
    ctx->error[0] = '\0';
    if (result) *result = NULL;
    sphnb__release_result(ctx);
    RETURN_ERROR_IF(!pos, ctx, SPHNB_ERR_INVALID_ARGUMENT, "sphnb_search_labelled: pos is NULL");
    FORWARD_IF_ERROR(sphnb__check_request(ctx, radius, what, result));
    RETURN_ERROR_IF(set_count < 1 || set_count > SPHNB_MAX_SETS, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search_labelled: set_count is %d, must be 1 .. %d", set_count,
                    SPHNB_MAX_SETS);
    sphnb_set_input checked;
    FORWARD_IF_ERROR(sphnb__check_positions(ctx, pos, "positions", &checked));
    const size_t scalar = pos->type == SPHNB_FLOAT32 ? sizeof(float) : sizeof(double);

    grouping gr;
    memset(&gr, 0, sizeof gr);
    FORWARD_IF_ERROR(scan(ctx, pos, set_of, set_count, &gr));
    const size_t stride = checked.stride;
    sphnb_point_set sets[SPHNB_MAX_SETS];
    size_t begin[SPHNB_MAX_SETS + 1]; /* searched set k starts at grouped particle begin[k] */
    uint8_t table[SPHNB_MAX_SETS * SPHNB_MAX_SETS];
    begin[0] = 0;
    for (int k = 0; k < set_count; k++)
        for (int s = 0; s < set_count; s++)
            if (gr.slot[s] == k) begin[k + 1] = begin[k] + gr.size[s];
    for (int q = 0; q < set_count; q++)
        for (int c = 0; c < set_count; c++)
            table[gr.slot[q] * set_count + gr.slot[c]] = active ? active[q * set_count + c] : 1;

    /* Smoothing lengths checked here, so that a bad one is named by the
     * caller's index, not the grouped one. */
    for (size_t i = 0; ctx->h_data && i < pos->count; i++) {
        const double h = sphnb__h_value(ctx->h_data, ctx->h_type, ctx->h_stride, i);
        RETURN_ERROR_IF(!(h > 0.0) || !isfinite(h) || !isfinite(ctx->support * h), ctx,
                        SPHNB_ERR_INVALID_RADIUS,
                        "h[%zu] is %.17g; a smoothing length must be finite and > 0, and "
                        "times the support %.17g a finite radius",
                        i, h, ctx->support);
    }
    sphnb_status st = SPHNB_OK;
    if (!gr.runs) st = group(ctx, pos, set_of, mask, &gr, begin);
    for (int s = 0; st == SPHNB_OK && s < set_count; s++) {
        sphnb_point_set *set = &sets[gr.slot[s]];
        const size_t at = gr.runs ? gr.first[s] : begin[gr.slot[s]];
        if (!gr.size[s]) {
            set->positions = (sphnb_positions){pos->data, 0, pos->type, 0};
            set->mask = NULL;
        } else if (gr.runs) {
            set->positions =
                (sphnb_positions){(const char *)pos->data + at * stride, gr.size[s], pos->type,
                                  stride};
            set->mask = mask ? mask + at : NULL;
        } else {
            set->positions = (sphnb_positions){(const char *)gr.xyz + at * 3 * scalar, gr.size[s],
                                               pos->type, 0};
            set->mask = mask ? gr.mask + at : NULL;
        }
    }
    /* The grouped numbering is not the caller's: pairs for a sink are
     * collected here, renamed, and handed over afterwards. */
    const sphnb_pair_sink_fn sink = ctx->pair_sink;
    void *const sink_user = ctx->pair_sink_user;
    const sphnb_result *res = NULL;
    /* ... and the smoothing lengths are read in the grouped order */
    const char *const h_data = ctx->h_data;
    const sphnb_scalar h_type = ctx->h_type;
    const size_t h_stride = ctx->h_stride;
    if (st == SPHNB_OK) {
        if (!gr.runs) ctx->pair_sink = NULL;
        if (gr.h) {
            ctx->h_data = (const char *)gr.h;
            ctx->h_type = SPHNB_FLOAT64;
            ctx->h_stride = sizeof(double);
        }
        st = sphnb_search_sets(ctx, sets, set_count, table, radius, what, &res);
        ctx->pair_sink = sink;
        ctx->pair_sink_user = sink_user;
        ctx->h_data = h_data;
        ctx->h_type = h_type;
        ctx->h_stride = h_stride;
    }
    if (st == SPHNB_OK && !gr.runs) st = map_back(ctx, &gr, what, sink, &ctx->result);
    sphnb__free(ctx, gr.order);
    sphnb__free(ctx, gr.xyz);
    sphnb__free(ctx, gr.mask);
    sphnb__free(ctx, gr.h);
    if (st != SPHNB_OK) return sphnb__release_failed(ctx, st);
    ctx->result.set_offsets = NULL; /* particles keep the caller's order */
    ctx->result.seconds = sphnb__now() - start;
    *result = &ctx->result;
    return SPHNB_OK;
}
