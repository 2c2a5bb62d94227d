/*
 * CPU backend: exact fixed-radius neighbour search on a uniform grid. This
 * file runs the phases in order; each lives in its own file (cpu_search.h
 * lists them), the cell walk that phases 3 and 4 share in cpu_walk.h.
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
 *              rounding band re-decided in double (see
 *              sphnb__cpu_choose_precision), so the decision is exactly the
 *              neighbour definition's; each thread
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
 *              from the counts (the writer checks the size before allocating): the
 *              recorded hits are replayed (or, past the mask budget, tested
 *              again) and staged in sorted order into slots reserved per
 *              thread; each particle's segment is then moved to its place in
 *              the output and sorted ascending (SPHNB_SORTED). By default the pairs
 *              skip the staging: each thread writes them as it replays, after
 *              the pairs of the threads before it (grid order). With a pair
 *              sink there is no pair array: sorted, a round gives each thread
 *              one part (a range of particles whose segments it places) to
 *              write into its own buffer, and the calling thread hands the
 *              buffers to the sink in order; in any order, without lists,
 *              there is no second pass at all: the count kernel writes each
 *              pair as it finds it (sphnb__cpu_count_and_stream), part by
 *              part. (Other cases build the array, which the writer hands
 *              over.) Count and emit run the one walk of cpu_walk.h; sizes,
 *              arrays, the limit and the sink are the writer's (writer.h).
 *
 * Results are identical for every thread count: work is split by position in
 * the sorted order, counts are integer sums, every segment is sorted, and
 * grid-order pairs follow the cells, whichever thread replays them.
 */
#include "cpu_search.h"
#include "writer.h"

#include <string.h>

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
    sphnb__free(ctx, s->slot_r2);
    sphnb__free(ctx, s->slot_r2_out);
    sphnb__free(ctx, s->dir_r2);
    sphnb__free(ctx, s->dir_r2_in);
    sphnb__free(ctx, s->dir_r2_out);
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

sphnb_status sphnb__cpu_alloc_padded(sphnb_context *ctx, void **p, size_t n, size_t size,
                                     const char *what)
{
    FORWARD_IF_ERROR(sphnb__alloc_or_fail(ctx, p, n + 8, size, what));
    memset((char *)*p + n * size, 0, 8 * size);
    return SPHNB_OK;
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
    FORWARD_IF_ERROR(sphnb__cpu_build_grid(s, &job, coords));
    for (int a = 0; a < 3; a++) s->origin[a] = job.lo[a];
    int used = s->n < 65536 ? 1 : s->threads;
    sphnb__parallel(&used, sphnb__cpu_compute_keys, &job);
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
    sphnb__cpu_choose_precision(s);
    /* Periodic shifts on doubles and free axes: the portable kernels only
     * (the SIMD ones shift the float query and re-decide exactly). */
    if ((s->g.wraps || s->soa.free_axes) && s->soa.precision == SPHNB_SOA_DOUBLE)
        s->kernels = sphnb__cpu_scalar_kernels();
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
        if (in->candidate_R) {
            /* a per-particle test in float never re-decides (cpu_kernels.h):
             * no exact coordinates to keep */
        } else if (all_float32) { /* exact as floats: 12 bytes a particle, not 24 */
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
    /* per-slot arrays beside the positions, padded by 8 as they are */
    const int fp32 = s->soa.precision == SPHNB_SOA_FLOAT;
    if (s->in->filtered) {
        FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, (void **)&s->qmask, s->n, sizeof *s->qmask, "query roles"));
        FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, (void **)&s->cbit, s->n, sizeof *s->cbit, "candidate roles"));
        s->soa.qmask = s->qmask;
        s->soa.cbit = s->cbit;
    }
    if (in->candidate_R) {
        FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, (void **)&s->slot_r2, s->n, sizeof(double), "kernel radii"));
        if (fp32)
            FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, (void **)&s->slot_r2_out, s->n, sizeof(float), "kernel radii"));
        s->soa.slot_r2 = s->slot_r2;
        s->soa.slot_r2_out = s->slot_r2_out;
    }
    if (in->directed_r2) { /* per-direction counts */
        FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, (void **)&s->dir_r2, s->n, sizeof(double), "kernel bounds"));
        if (fp32) {
            FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, (void **)&s->dir_r2_in, s->n, sizeof(float), "kernel bounds"));
            FORWARD_IF_ERROR(sphnb__cpu_alloc_padded(ctx, (void **)&s->dir_r2_out, s->n, sizeof(float), "kernel bounds"));
        }
        s->soa.dir_r2 = s->dir_r2;
        s->soa.dir_r2_in = s->dir_r2_in;
        s->soa.dir_r2_out = s->dir_r2_out;
        s->soa.dir_definition = in->directed_definition;
        s->soa.dir_strict = in->strict;
        s->soa.dir_member = in->directed_member && in->directed_definition != SPHNB_DEFINITION_MEAN;
        /* the float d2's band (its error near r2, r2 the level's largest
         * R^2, so above every M^2) twice, and fl(M)^2's error with room:
         * within it of fl(M)^2 the pair is decided in double */
        s->soa.mean_band = (float)(2.0 * s->band + s->r2 * 0x1p-18);
    }
    used = s->n < 65536 ? 1 : s->threads;
    sphnb__parallel(&used, sphnb__cpu_gather_positions, s);
    FORWARD_IF_ERROR(sphnb__cpu_find_cells(s));
    if (s->qmask) /* what each group of a cell holds, so groups can be skipped */
        FORWARD_IF_ERROR(sphnb__cpu_build_groups(s));
    sphnb__free(ctx, s->keys); /* the cells are found */
    s->keys = NULL;
    double t2 = sphnb__now();
    res->phase_seconds[SPHNB_PHASE_SORT] = t2 - t1;

    FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_COUNT, 0.0));
    /* Pair owners are counted only for the sorted pair list. Otherwise each
     * thread adds up the pairs it finds (with sets or masks the pairs are not
     * half the counts' sum: a pair may be active one way only; the kernels
     * then add up the active pairs they test). */
    s->sorted_output = (in->what & SPHNB_SORTED) != 0;
    s->want_low = (in->what & SPHNB_PAIRS) && s->sorted_output;
    s->use_bits = (in->what & (SPHNB_PAIRS | SPHNB_LISTS)) != 0;
    /* Pairs in grid order, no lists: one pass to a sink, or parts counted
     * and then written to their places in the array (no hit masks). */
    int one_pass = 0;
    if ((in->what & SPHNB_PAIRS) && !s->sorted_output && !(in->what & SPHNB_LISTS))
        FORWARD_IF_ERROR(sphnb__cpu_count_and_stream(s, &one_pass));
    if (!one_pass) FORWARD_IF_ERROR(sphnb__cpu_count_neighbours(s));
    double t3 = sphnb__now();
    res->phase_seconds[SPHNB_PHASE_COUNT] = t3 - t2;

    uint32_t max_count = 0;
    for (size_t i = 0; i < s->n; i++) max_count = s->counts[i] > max_count ? s->counts[i] : max_count;
    s->emit_pairs = (in->what & SPHNB_PAIRS) != 0 && !one_pass;
    s->emit_lists = (in->what & SPHNB_LISTS) != 0;
    if (s->emit_pairs || s->emit_lists) {
        FORWARD_IF_ERROR(sphnb__progress(ctx, SPHNB_PHASE_EMIT, 0.0));
        FORWARD_IF_ERROR(sphnb__cpu_emit_neighbours(s, max_count));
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
                                   sphnb_result *res, sphnb_writer *out)
{
    cpu_search s;
    memset(&s, 0, sizeof s);
    s.ctx = ctx;
    s.out = out;
    s.in = in;
    s.n = in->n;
    s.r2 = in->r2;
    s.threads = ctx->threads > 1024 ? 1024 : ctx->threads;
    s.kernels = sphnb__cpu_kernels();
    if (s.n < 4096) s.threads = 1; /* thread start-up would dominate */
    int64_t *coords[3] = {NULL, NULL, NULL};
    sphnb_status st = run_search(&s, res, coords);
    free_search(&s, coords);
    return st;
}

/* Always compiled; AUTO's fallback (no auto_choice of its own). */
const sphnb_backend_ops sphnb__cpu_backend = {
    .id = SPHNB_BACKEND_CPU,
    .name = "cpu",
    .periodic = 1, /* the cell walk wraps round the faces (cpu_walk.h) */
    .search = cpu_search_run,
};
