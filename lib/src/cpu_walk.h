/*
 * The one cell walk of the CPU backend. Every mode (counts, the hit-mask
 * budget, the emit replay, the one-pass sink, its buffer estimate) visits
 * cells and queries through DEFINE_WALK below, so they agree on what is
 * tested.
 *
 * Phases of a walk over cells c0 .. c1:
 *   stencil - the half stencil (make_stencil): the particles after the
 *             query in its own cell and the +x cell (the "own row"), and the
 *             rows of three cells ahead of it; three cells along x are
 *             contiguous in sorted order, so each row is one range, found by
 *             a moving cursor (row_ranges);
 *   groups  - with point sets or masks, a query's rows cut into the pieces
 *             that can form an active pair with it (query_ranges, from the
 *             group summaries of cpu_groups.c);
 *   visit   - the visitor's per-cell and per-query steps; the query's pair
 *             test is the kernel's (cpu_kernels.c: float with the exactness
 *             band, double re-decision).
 *
 *   faces   - periodic boxes: the cells a face cell pairs with across the
 *             box faces (wrap_rows), each with its image shift; every query
 *             of the cell visits them after its own rows, as a query moved
 *             by that shift, with point sets or masks only their groups
 *             that can form an active pair with it (wrap_pieces, as the
 *             rows' role view). Interior cells have none and run unchanged.
 *
 * Periodic pairs once: on a periodic field of n >= 3 cells a cell's -1 and
 * +1 neighbours (modulo n) are distinct cells, so each unordered pair of
 * neighbouring cells is one stencil offset. Pairs of cells that are not
 * neighbours without the wrap are visited from the cell with the lower key
 * (whatever the offset's direction): the candidates then lie ahead in sorted
 * order, inside the counting windows, like the half stencil's. Within r,
 * only one image of such a pair can be (the others are >= (n - 2) cells of
 * width >= h > r away), so the row's shift is the pair's k.
 *
 * Per-particle smoothing lengths (smoothing.c) walk one level's grid at a
 * time, its largest R the cell size; the pair test with each particle's R
 * (d2 <= max(R_i^2, R_j^2)) is the kernels' (soa->slot_r2), so neither the
 * walk nor the visitors or the writer change for it. Counts alone over
 * several levels go instead through cpu_nested.c: one sort into nested
 * levels of cells, each particle's own level's cells queried across the
 * finer levels, with these kernels; pairs and lists still come from the
 * level searches here.
 */
#ifndef SPHNB_CPU_WALK_H
#define SPHNB_CPU_WALK_H

#include "cpu_search.h"

#include <string.h>

/* First cell whose key is >= key, starting at `from` (moving pointer). */
static inline size_t advance_to(const uint64_t *cell_key, size_t cells, size_t from, uint64_t key)
{
    while (from < cells && cell_key[from] < key) from++;
    return from;
}

static inline size_t lower_bound(const uint64_t *cell_key, size_t cells, uint64_t key)
{
    return sphnb__lower_bound_u64(cell_key, cells, key);
}

/* Row pointers of one thread: for each stencil row, the first cell at or
 * after the row's low key and the first cell after its high key. */
typedef struct row_cursor {
    size_t first[MAX_ROWS], last[MAX_ROWS];
} row_cursor;

static inline void row_keys(const grid *g, uint64_t key, int64_t off, uint64_t *lo, uint64_t *hi)
{
    uint64_t centre = key + (uint64_t)off;
    if (g->dims == 0) {
        *lo = *hi = centre;
    } else {
        *lo = centre - 1;
        *hi = centre + 1;
    }
}

static inline void init_cursor(const cpu_search *s, const int64_t *rows, int row_count, size_t cell,
                        row_cursor *cur)
{
    if (cell >= s->cells) cell = s->cells - 1;
    for (int r = 0; r < row_count; r++) {
        uint64_t lo, hi;
        row_keys(&s->g, s->cell_key[cell], rows[r], &lo, &hi);
        cur->first[r] = lower_bound(s->cell_key, s->cells, lo);
        cur->last[r] = lower_bound(s->cell_key, s->cells, hi + 1);
    }
}

/* Moves the cursor to `cell` and returns the sorted-slot range of each row. */
static inline void row_ranges(const cpu_search *s, const int64_t *rows, int row_count,
                              size_t cell, row_cursor *cur, size_t *begin, size_t *end)
{
    for (int r = 0; r < row_count; r++) {
        uint64_t lo, hi;
        row_keys(&s->g, s->cell_key[cell], rows[r], &lo, &hi);
        cur->first[r] = advance_to(s->cell_key, s->cells, cur->first[r], lo);
        cur->last[r] = advance_to(s->cell_key, s->cells, cur->last[r], hi + 1);
        begin[r] = s->cell_start[cur->first[r]];
        end[r] = s->cell_start[cur->last[r]];
    }
}

/* The rows of the half stencil strictly ahead of a cell, as key offsets
 * (the own row, offset 0, is handled apart). */
static inline void make_stencil(grid *g)
{
    g->half_row_count = 0;
    int64_t s1 = g->dims > 1 ? (int64_t)1 << g->shift[1] : 0;
    int64_t s2 = g->dims > 2 ? (int64_t)1 << g->shift[2] : 0;
    int r1 = g->dims > 1 ? 1 : 0, r2 = g->dims > 2 ? 1 : 0;
    for (int d2 = -r2; d2 <= r2; d2++)
        for (int d1 = -r1; d1 <= r1; d1++) {
            int64_t off = d1 * s1 + d2 * s2;
            if (d2 > 0 || (d2 == 0 && d1 > 0)) g->half_rows[g->half_row_count++] = off;
        }
}

/* Most ranges across faces a cell has: 9 rows, each its run of unwrapped
 * cells and its cell wrapped along field 0. */
#define MAX_WRAPS 18

/* The ranges across periodic faces that the queries of `cell` test, and the
 * image shift k * L per axis of each (see "Periodic pairs once" above):
 * none unless the cell lies on a face of a periodic field. */
static inline int wrap_keys(const cpu_search *s, size_t cell, uint64_t *key_lo,
                            uint64_t *key_hi, double (*shift)[3])
{
    const grid *g = &s->g;
    const uint64_t key = s->cell_key[cell];
    int64_t c[3] = {0, 0, 0};
    int on_face = 0;
    for (int f = 0; f < g->dims; f++) {
        int bits = (f + 1 < g->dims ? g->shift[f + 1] : g->key_bits) - g->shift[f];
        c[f] = (int64_t)((key >> g->shift[f]) & (((uint64_t)1 << bits) - 1));
        on_face |= g->wrap_cells[f] && (c[f] == 1 || c[f] == g->wrap_cells[f]);
    }
    if (!on_face) return 0;
    int count = 0;
    const int r1 = g->dims > 1, r2 = g->dims > 2;
    for (int d2 = -r2; d2 <= r2; d2++)
        for (int d1 = -r1; d1 <= r1; d1++) {
            int64_t t[3] = {c[0], c[1] + d1, c[2] + d2};
            int k[3] = {0, 0, 0};
            for (int f = 1; f < g->dims; f++) { /* the row's field 1 and 2 across a face */
                if (!g->wrap_cells[f]) continue;
                if (t[f] == 0) {
                    t[f] = g->wrap_cells[f];
                    k[f] = 1; /* the candidate is near max, the query near min: + L */
                } else if (t[f] == g->wrap_cells[f] + 1) {
                    t[f] = 1;
                    k[f] = -1;
                }
            }
            uint64_t row = 0;
            for (int f = 1; f < g->dims; f++) row |= (uint64_t)t[f] << g->shift[f];
            for (int part = 0; part < 2; part++) {
                uint64_t lo, hi;
                if (part == 0) { /* the row's cells c0 - 1 .. c0 + 1, wrapped in field 1 / 2 */
                    if (!k[1] && !k[2]) continue;
                    lo = row | (uint64_t)(c[0] - 1);
                    hi = row | (uint64_t)(c[0] + 1);
                    k[0] = 0;
                    if ((row | (uint64_t)c[0]) < key) continue; /* visited from there */
                } else { /* the row's cell across the field 0 face */
                    if (!g->wrap_cells[0] || g->dims == 0) continue;
                    int64_t t0;
                    if (c[0] == 1) {
                        t0 = g->wrap_cells[0];
                        k[0] = 1;
                    } else if (c[0] == g->wrap_cells[0]) {
                        t0 = 1;
                        k[0] = -1;
                    } else {
                        continue;
                    }
                    lo = hi = row | (uint64_t)t0;
                    if (lo < key) continue;
                }
                key_lo[count] = lo;
                key_hi[count] = hi;
                shift[count][0] = shift[count][1] = shift[count][2] = 0.0;
                for (int f = 0; f < g->dims; f++) {
                    int a = g->axis[f];
                    if (k[f]) shift[count][a] = k[f] > 0 ? s->in->box_len[a] : -s->in->box_len[a];
                }
                count++;
            }
        }
    return count;
}

/* wrap_keys as ranges of cells (first and past the last; their slots
 * cell_start[first] .. cell_start[last]), the empty ones left out. */
static inline int wrap_rows(const cpu_search *s, size_t cell, size_t *cell_begin,
                            size_t *cell_end, double (*shift)[3])
{
    uint64_t lo[MAX_WRAPS], hi[MAX_WRAPS];
    double key_shift[MAX_WRAPS][3];
    int keys = wrap_keys(s, cell, lo, hi, key_shift), count = 0;
    for (int w = 0; w < keys; w++) {
        /* a range is at most three cells: its end a few steps after its start */
        size_t first = lower_bound(s->cell_key, s->cells, lo[w]);
        size_t last = advance_to(s->cell_key, s->cells, first, hi[w] + 1);
        if (s->cell_start[first] >= s->cell_start[last]) continue;
        cell_begin[count] = first;
        cell_end[count] = last;
        memcpy(shift[count++], key_shift[w], sizeof key_shift[w]);
    }
    return count;
}

typedef struct half_rows {
    row_cursor own, ahead;
    size_t own_end, begin[MAX_ROWS], end[MAX_ROWS];
    /* With point sets / masks, the rows as queries of one role see them,
     * worked out from the group summaries for the first query of the cell
     * with these roles and kept for the next ones (a cell's particles are
     * grouped by set): the pieces of the own row (from the start of the
     * query's cell) and of the rows ahead that can form an active pair with
     * such a query, ascending, with in `filter` those that still hold a
     * pair inactive in some direction. */
    size_t cell; /* the query cell */
    int roles_known;
    uint32_t roles_targets, roles_mine;
    sphnb_ranges role;
    /* periodic box: the cell's ranges across faces and their shifts, those
     * of one shift together: group g is wraps wrap_group[g] ..
     * wrap_group[g + 1] (a query tests a group in one kernel call) */
    int wrap_count, wrap_groups;
    size_t wrap_cell_begin[MAX_WRAPS], wrap_cell_end[MAX_WRAPS];
    double wrap_shift[MAX_WRAPS][3];
    int wrap_group[MAX_WRAPS + 1];
} half_rows;

/* Orders the wraps of h by shift, keeping their order within a shift, and
 * marks the groups. */
static inline void group_wraps(half_rows *h)
{
    h->wrap_groups = 0;
    for (int w = 0; w < h->wrap_count; w++) {
        int same = h->wrap_groups > 0 && !memcmp(h->wrap_shift[w], h->wrap_shift[w - 1],
                                                 sizeof h->wrap_shift[w]);
        if (!same) {
            /* pull later wraps of the same shift up behind w */
            int at = w + 1;
            for (int v = w + 1; v < h->wrap_count; v++) {
                if (memcmp(h->wrap_shift[v], h->wrap_shift[w], sizeof h->wrap_shift[w])) continue;
                size_t cb = h->wrap_cell_begin[v], ce = h->wrap_cell_end[v];
                for (int u = v; u > at; u--) {
                    h->wrap_cell_begin[u] = h->wrap_cell_begin[u - 1];
                    h->wrap_cell_end[u] = h->wrap_cell_end[u - 1];
                    memcpy(h->wrap_shift[u], h->wrap_shift[u - 1], sizeof h->wrap_shift[u]);
                }
                h->wrap_cell_begin[at] = cb;
                h->wrap_cell_end[at] = ce;
                memcpy(h->wrap_shift[at], h->wrap_shift[w], sizeof h->wrap_shift[at]);
                at++;
            }
            h->wrap_group[h->wrap_groups++] = w;
        }
    }
    h->wrap_group[h->wrap_groups] = h->wrap_count;
}

static inline void half_rows_init(const cpu_search *s, size_t cell, half_rows *h)
{
    static const int64_t own_row[1] = {0};
    init_cursor(s, own_row, 1, cell, &h->own);
    init_cursor(s, s->g.half_rows, s->g.half_row_count, cell, &h->ahead);
}

static inline void half_rows_at(const cpu_search *s, size_t cell, half_rows *h)
{
    static const int64_t own_row[1] = {0};
    size_t own_begin;
    row_ranges(s, own_row, 1, cell, &h->own, &own_begin, &h->own_end);
    row_ranges(s, s->g.half_rows, s->g.half_row_count, cell, &h->ahead, h->begin, h->end);
    h->cell = cell;
    h->roles_known = 0;
    /* grouped by shift only where queries test them (the walk, below) */
    h->wrap_count =
        s->g.wraps ? wrap_rows(s, cell, h->wrap_cell_begin, h->wrap_cell_end, h->wrap_shift) : 0;
    h->wrap_groups = 0;
}

/* cpu_groups.c: fills h's view of the rows for queries with target sets
 * `targets` and candidate bit `mine` (see there). */
void sphnb__cpu_role_view(const cpu_search *s, half_rows *h, uint32_t targets, uint32_t mine);

/* The candidate ranges of the query in slot a (in cell h->cell): the rest of
 * its own row and the rows ahead. With point sets or masks, the pieces of
 * the rows that can form an active pair with a (role_view): a group of
 * boundary particles for a boundary query when boundary-boundary is off
 * goes, whether a whole row or part of a cell; a piece whose pairs with a
 * are all active in both directions is not marked in ranges->filter: the
 * kernels test it without per-candidate role tests. Count, measure and emit
 * all call this, so they agree on what was tested. */
static inline void whole_rows(const cpu_search *s, const half_rows *h, size_t a,
                              sphnb_ranges *ranges)
{
    int count = 0;
    for (int r = -1; r < s->g.half_row_count; r++) {
        size_t b = r < 0 ? a + 1 : h->begin[r], e = r < 0 ? h->own_end : h->end[r];
        if (b >= e) continue;
        ranges->begin[count] = b;
        ranges->end[count++] = e;
    }
    ranges->count = count;
}

static inline void query_ranges(const cpu_search *s, half_rows *h, size_t a,
                                sphnb_ranges *ranges)
{
    ranges->count = 0;
    ranges->filter = 0;
    if (!s->qmask) {
        whole_rows(s, h, a, ranges);
        return;
    }
    uint32_t targets = s->qmask[a], mine = s->cbit[a];
    if ((mine & s->every_queries_and) && s->every_candidates && !(s->every_candidate & ~targets)) {
        whole_rows(s, h, a, ranges); /* every pair active both ways */
        return;
    }
    if (!targets && !mine) return; /* neither query nor candidate */
    if (!h->roles_known || h->roles_targets != targets || h->roles_mine != mine)
        sphnb__cpu_role_view(s, h, targets, mine);
    const sphnb_ranges *v = &h->role;
    int p = 0;
    while (p < v->count && v->end[p] <= a + 1) p++; /* before a, in its own cell */
    if (p == v->count) return;
    ranges->begin[0] = v->begin[p] > a + 1 ? v->begin[p] : a + 1;
    ranges->end[0] = v->end[p];
    for (int k = p + 1; k < v->count; k++) {
        ranges->begin[k - p] = v->begin[k];
        ranges->end[k - p] = v->end[k];
    }
    ranges->count = v->count - p;
    ranges->filter = v->filter >> p;
}

/* The slot after the last one any query in cells [.., last] can pair with:
 * the end of the furthest row ahead of `last` (a thread's or a part's count
 * window ends there). */
static inline size_t stencil_reach_end(const cpu_search *s, size_t last)
{
    uint64_t key = s->cell_key[last], reach = key + (s->g.dims ? 1 : 0);
    for (int r = 0; r < s->g.half_row_count; r++) {
        uint64_t lo, hi;
        row_keys(&s->g, key, s->g.half_rows[r], &lo, &hi);
        if (hi > reach) reach = hi;
    }
    return s->cell_start[lower_bound(s->cell_key, s->cells, reach + 1)];
}

/* The slot after the last one the queries of cells c0 .. c1 - 1 can pair
 * with: stencil_reach_end of the last, or further with a periodic box (a
 * cell on the low face pairs with the high face, at the end of the order). */
static inline size_t walk_reach_end(const cpu_search *s, size_t c0, size_t c1)
{
    size_t reach = stencil_reach_end(s, c1 - 1);
    if (!s->g.wraps) return reach;
    uint64_t lo[MAX_WRAPS], hi[MAX_WRAPS], furthest = 0;
    double shift[MAX_WRAPS][3];
    int any = 0;
    for (size_t c = c0; c < c1; c++) { /* the furthest key, then one look-up */
        int count = wrap_keys(s, c, lo, hi, shift);
        for (int w = 0; w < count; w++) furthest = hi[w] > furthest ? hi[w] : furthest;
        any |= count > 0;
    }
    if (!any) return reach;
    size_t end = s->cell_start[lower_bound(s->cell_key, s->cells, furthest + 1)];
    return end > reach ? end : reach;
}

/* With point sets or masks, the pieces of the wraps w .. w + count - 1 that
 * can form an active pair with a query of these roles, as the rows' role
 * view has them (the groups with neither direction active go: a fluid
 * query near a face skips the boundary across it), all marked for the role
 * tests. Returns 0, changing nothing, when they would be more than
 * SPHNB_MAX_RANGES pieces. */
static inline int wrap_pieces(const cpu_search *s, const half_rows *h, int w, int count,
                              uint32_t targets, uint32_t mine, sphnb_ranges *ranges)
{
    const uint32_t *start = s->group_start;
    const group_roles *role = s->group_role;
    size_t begin[SPHNB_MAX_RANGES], end[SPHNB_MAX_RANGES];
    int pieces = 0;
    for (int k = 0; k < count; k++)
        for (size_t g = s->cell_group[h->wrap_cell_begin[w + k]];
             g < s->cell_group[h->wrap_cell_end[w + k]]; g++) {
            if (!(targets & role[g].candidates) && !(role[g].queries & mine)) continue;
            if (pieces && end[pieces - 1] == start[g]) {
                end[pieces - 1] = start[g + 1];
                continue;
            }
            if (pieces == SPHNB_MAX_RANGES) return 0;
            begin[pieces] = start[g];
            end[pieces++] = start[g + 1];
        }
    for (int k = 0; k < pieces; k++) {
        ranges->begin[k] = begin[k];
        ranges->end[k] = end[k];
    }
    ranges->count = pieces;
    ranges->filter = pieces == 32 ? ~0u : (1u << pieces) - 1u;
    return 1;
}

/* The ranges across faces of shift group g as the query in slot a sees
 * them (0: nothing to test), and the query moved by the group's image
 * shift. With point sets or masks they are tested with per-candidate role
 * tests, unless every pair of the query is active both ways. */
static inline int wrap_query(const cpu_search *s, const half_rows *h, int g, size_t a,
                             const sphnb_query *q, int with_query, sphnb_ranges *ranges,
                             sphnb_query *shifted)
{
    const int w = h->wrap_group[g], count = h->wrap_group[g + 1] - w;
    ranges->count = count;
    for (int k = 0; k < count; k++) {
        ranges->begin[k] = s->cell_start[h->wrap_cell_begin[w + k]];
        ranges->end[k] = s->cell_start[h->wrap_cell_end[w + k]];
    }
    ranges->filter = 0;
    if (s->qmask) {
        uint32_t targets = s->qmask[a], mine = s->cbit[a];
        if (!targets && !mine) return 0;
        if (!((mine & s->every_queries_and) && s->every_candidates &&
              !(s->every_candidate & ~targets)) &&
            !wrap_pieces(s, h, w, count, targets, mine, ranges)) /* too many: whole */
            ranges->filter = (1u << count) - 1u;
        if (!ranges->count) return 0;
    }
    *shifted = *q;
    shifted->sx = h->wrap_shift[w][0];
    shifted->sy = h->wrap_shift[w][1];
    shifted->sz = h->wrap_shift[w][2];
    if (with_query && s->soa.precision == SPHNB_SOA_FLOAT) {
        /* fl32(fl32(x - lo) + fl32(k L)): the band covers it (choose_precision) */
        shifted->fx = q->fx + (float)shifted->sx;
        shifted->fy = q->fy + (float)shifted->sy;
        shifted->fz = q->fz + (float)shifted->sz;
    }
    return 1;
}

/* ---- the walk ----
 *
 * DEFINE_WALK(name, at_cell, at_query) defines
 *     static void name(const cpu_search *s, size_t c0, size_t c1, void *visitor,
 *                      int with_query)
 * (always inlined), which visits cells c0 .. c1 in sorted order:
 * at_cell(visitor, s, h, c) once a cell with its rows (h), then
 * at_query(visitor, s, q, ranges) for each query of the cell: q its slot
 * (q->slot) and, when with_query, everything the pair test needs of it
 * (sphnb__make_query), with its candidate ranges. walk_no_cell /
 * walk_no_query leave a step out (the estimate of a part's buffer needs only
 * the rows; without a query step the ranges are not made). Each mode gets
 * its own copy of the loop with its steps called directly and inlined, as
 * fast as the hand-written loops this replaced. */
#define WALK_INLINE inline __attribute__((always_inline))

static WALK_INLINE void walk_no_cell(void *visitor, const cpu_search *s, const half_rows *h,
                                     size_t c)
{
    (void)visitor, (void)s, (void)h, (void)c;
}

static WALK_INLINE void walk_no_query(void *visitor, const cpu_search *s, const sphnb_query *q,
                                      const sphnb_ranges *ranges)
{
    (void)visitor, (void)s, (void)q, (void)ranges;
}

#define DEFINE_WALK(name, at_cell, at_query)                                                  \
    static WALK_INLINE void name(const cpu_search *s, size_t c0, size_t c1, void *visitor,    \
                                 int with_query)                                               \
    {                                                                                          \
        if (c0 >= c1) return;                                                                  \
        half_rows h;                                                                           \
        half_rows_init(s, c0, &h);                                                             \
        for (size_t c = c0; c < c1; c++) {                                                     \
            half_rows_at(s, c, &h);                                                            \
            at_cell(visitor, s, &h, c);                                                        \
            if (at_query == walk_no_query) continue;                                           \
            if (h.wrap_count) group_wraps(&h);                                                 \
            for (size_t a = s->cell_start[c]; a < s->cell_start[c + 1]; a++) {                 \
                sphnb_query q;                                                                 \
                if (with_query)                                                                \
                    sphnb__make_query(&s->soa, a, &q);                                         \
                else                                                                           \
                    q.slot = a;                                                                \
                sphnb_ranges ranges;                                                           \
                query_ranges(s, &h, a, &ranges);                                               \
                at_query(visitor, s, &q, &ranges);                                             \
                for (int w = 0; w < h.wrap_groups; w++) { /* across periodic faces */          \
                    sphnb_query shifted;                                                       \
                    if (wrap_query(s, &h, w, a, &q, with_query, &ranges, &shifted))            \
                        at_query(visitor, s, &shifted, &ranges);                               \
                }                                                                              \
            }                                                                                  \
        }                                                                                      \
    }

#endif
