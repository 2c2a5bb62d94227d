/*
 * CPU backend, phase 2b: the groups (point sets / masks only).
 *
 * Phases:
 *   count     - each cell's runs of particles of one set (a cell holds them
 *               set after set: the sort is stable and sets are numbered in
 *               index order), counted and made offsets (cell_group);
 *   summarise - where each group starts and what its particles do: the OR and
 *               AND of their target sets and candidate bits (group_role),
 *               and the same over all particles, so a query active both ways
 *               with everyone takes its rows whole;
 *   view      - at walk time, the pieces of a query's rows that can form an
 *               active pair with it (sphnb__cpu_role_view, called by the
 *               walk's query_ranges).
 * In effect one grid a set, on shared cells.
 */
#include "cpu_walk.h"

/* Original indices [lo, hi) of the set holding original index i: a slot's
 * set is tested against the last one's with two comparisons. */
static inline void set_bounds(const sphnb_search_input *in, size_t i, size_t *lo, size_t *hi)
{
    int set = in->set_count > 1 ? sphnb__set_of(in, i) : 0;
    *lo = in->set_offset[set];
    *hi = in->set_offset[set + 1];
}

/* Groups of each cell (point sets / masks), first counted: cell_group[c + 1]
 * = the number of runs of one set in cell c (made offsets afterwards). */
static void count_groups(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->cells, threads, t, &b, &e);
    for (size_t c = b; c < e; c++) {
        uint32_t runs = 1;
        if (s->in->set_count > 1) {
            size_t lo, hi;
            set_bounds(s->in, s->perm[s->cell_start[c]], &lo, &hi);
            for (size_t k = s->cell_start[c] + 1; k < s->cell_start[c + 1]; k++) {
                size_t i = s->perm[k];
                if (i >= lo && i < hi) continue;
                runs++;
                set_bounds(s->in, i, &lo, &hi);
            }
        }
        s->cell_group[c + 1] = runs;
    }
}

/* ... then summarised: where each starts and what its particles do. */
static inline void summarise_group(const cpu_search *s, size_t b, size_t e, group_roles *roles)
{
    group_roles r = {0u, ~0u, 0u, ~0u};
    for (size_t k = b; k < e; k++) {
        r.queries |= s->qmask[k];
        r.queries_and &= s->qmask[k];
        r.candidates |= s->cbit[k];
        r.candidates_and &= s->cbit[k];
    }
    *roles = r;
}

static void summarise_groups(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->cells, threads, t, &b, &e);
    for (size_t c = b; c < e; c++) {
        size_t g = s->cell_group[c], k = s->cell_start[c], end = s->cell_start[c + 1];
        if (s->cell_group[c + 1] - g == 1) { /* one set: the whole cell */
            s->group_start[g] = (uint32_t)k;
            summarise_group(s, k, end, &s->group_role[g]);
            continue;
        }
        while (k < end) {
            size_t lo, hi, from = k;
            set_bounds(s->in, s->perm[k], &lo, &hi);
            while (k < end && s->perm[k] >= lo && s->perm[k] < hi) k++;
            s->group_start[g] = (uint32_t)from;
            summarise_group(s, from, k, &s->group_role[g++]);
        }
    }
}

sphnb_status sphnb__cpu_build_groups(cpu_search *s)
{
    sphnb_context *ctx = s->ctx;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->cell_group, s->cells + 1, "cell groups"));
    int used = s->n < 65536 ? 1 : s->threads;
    sphnb__parallel(&used, count_groups, s);
    s->cell_group[0] = 0;
    for (size_t c = 0; c < s->cells; c++) s->cell_group[c + 1] += s->cell_group[c];
    s->groups = s->cell_group[s->cells];
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->group_start, s->groups + 1, "group roles"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, s->group_role, s->groups, "group roles"));
    s->group_start[s->groups] = (uint32_t)s->n;
    used = s->n < 65536 ? 1 : s->threads;
    sphnb__parallel(&used, summarise_groups, s);
    s->every_queries_and = ~0u;
    s->every_candidate = 0;
    s->every_candidates = 1;
    for (size_t g = 0; g < s->groups; g++) {
        s->every_queries_and &= s->group_role[g].queries_and;
        s->every_candidate |= s->group_role[g].candidates;
        s->every_candidates &= s->group_role[g].candidates_and != 0;
    }
    return SPHNB_OK;
}

/* Fills h's role view for queries with target sets `targets` and candidate
 * bit `mine` (one bit or 0). Each row's cells are walked group by group: a
 * group goes when no pair of it with such a query is active in either
 * direction (neither does the query look into one of its candidates' sets,
 * nor one of its queries into the query's set); runs of the others become
 * pieces, so a row that keeps all its groups stays one range.
 * A piece is marked in `filter` unless all its pairs with the query are
 * active both ways. A row has at most a share of SPHNB_MAX_RANGES: past it
 * (many sets), its last piece is extended over the gap to the next group
 * kept and marked, which only adds candidates that the role tests reject. */
void sphnb__cpu_role_view(const cpu_search *s, half_rows *h, uint32_t targets, uint32_t mine)
{
    const size_t cell = h->cell;
    const int rows = s->g.half_row_count + 1;
    const int share = SPHNB_MAX_RANGES / rows;
    const uint32_t *start = s->group_start;
    const group_roles *role = s->group_role;
    sphnb_ranges *v = &h->role;
    h->roles_known = 1;
    h->roles_targets = targets;
    h->roles_mine = mine;
    int count = 0;
    uint32_t filter = 0;
    for (int r = 0; r < rows; r++) {
        size_t first = r ? h->ahead.first[r - 1] : cell, last = r ? h->ahead.last[r - 1] : h->own.last[0];
        const size_t g_end = s->cell_group[last];
        const int row_first = count;
        int open = 0; /* the last piece reaches the group before g */
        for (size_t g = s->cell_group[first]; g < g_end; g++) {
            const group_roles gr = role[g];
            if (!(targets & gr.candidates) && !(gr.queries & mine)) {
                if (open) v->end[count - 1] = start[g];
                open = 0;
                continue;
            }
            uint32_t marked = !((targets & gr.candidates_and) && (mine & gr.queries_and));
            if (!open) {
                open = 1;
                if (count - row_first < share)
                    v->begin[count++] = start[g];
                else /* row full: its last piece reaches over the gap */
                    marked = 1;
            }
            filter |= marked << (count - 1);
        }
        if (open) v->end[count - 1] = s->cell_start[last];
    }
    v->count = count;
    v->filter = filter;
}
