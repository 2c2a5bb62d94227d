/*
 * CPU backend, phase 2: the sort.
 *
 * Phases:
 *   sort      - the radix sort of (key, index) runs in cpu_backend.c; when the
 *               context kept the previous search's order (reuse_order) and
 *               most particles kept their cell, only the movers are sorted and
 *               merged in (sphnb__cpu_resort_previous_order);
 *   precision - floats with a rounding band, or doubles
 *               (sphnb__cpu_choose_precision);
 *   gather    - positions (and, filtered, roles) into cell order, structure
 *               of arrays (sphnb__cpu_gather_positions);
 *   cells     - the unique cells, their starts, and the threads' shares of
 *               them (sphnb__cpu_find_cells).
 */
#include "cpu_search.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ---- reuse between steps ----
 *
 * A solver searches every step on particles that moved a little: most keep
 * their cell. The context keeps the last search's sorted order and sorted
 * keys; when the grid is the same (origin, key layout), the particles whose
 * key did not change are, in that order, still sorted. Only the others (a
 * few percent of a fluid per step) are sorted, then merged in. Too many
 * movers, or another grid, and the full radix sort runs instead. Within a
 * cell the order then differs from a fresh sort, which changes no output:
 * every output segment is sorted. */

/* At most n / 10 movers: beyond ~10% a fresh sort was faster (bench/bench_reuse.c). */
#define REUSE_MOVERS_MAX 10

/* Whether the previous keys can be compared with this search's: the same key
 * layout, and an origin moved by whole cells at most (the box grew, shrank or
 * moved past a multiple of h), which adds the same `delta` to every key of a
 * particle that kept its cell (modulo 2^64: a cell coordinate of such a
 * particle stays >= 1, so the sum is its new key when the origin rose). */
static int same_grid(const sphnb_context *ctx, const grid *g, const double *origin,
                     uint64_t *delta)
{
    const sphnb_reuse *r = sphnb__cpu_reuse(ctx);
    if (r->dims != g->dims || r->key_bits != g->key_bits || r->h != g->h) return 0;
    *delta = 0;
    for (int f = 0; f < g->dims; f++) {
        if (r->axis[f] != g->axis[f] || r->shift[f] != g->shift[f]) return 0;
        double cells = (r->origin[g->axis[f]] - origin[g->axis[f]]) / g->h;
        double whole = nearbyint(cells);
        if (fabs(cells - whole) > 1e-6 || whole < -1024 || whole > 1024) return 0;
        *delta += (uint64_t)((int64_t)whole * ((int64_t)1 << g->shift[f]));
    }
    return 1;
}

/* Sorts keys / perm (in identity order on entry) starting from the previous
 * search's order. Returns 0, with keys / perm unchanged, when that does not
 * pay. */
int sphnb__cpu_resort_previous_order(cpu_search *s, const double *origin, uint64_t *k2,
                                     uint32_t *v2, sphnb_result *res)
{
    sphnb_context *ctx = s->ctx;
    size_t n = s->n;
    const sphnb_reuse *r = sphnb__cpu_reuse(ctx);
    uint64_t delta;
    if (!ctx->config.reuse_order) return 0;
    if (!r || !r->order || r->n != n || n < 2) return 0;
    /* the movers are sorted by (key, index) packed into one 64-bit word */
    const int index_bits = bits_for((uint64_t)(n - 1));
    if (s->g.key_bits + index_bits > 64 || !same_grid(ctx, &s->g, origin, &delta)) return 0;
    const uint32_t *prev = r->order;
    const uint64_t *old = r->keys;
    /* One pass, writing only k2 / v2 (so that giving up leaves keys / perm
     * as they were): keepers, still sorted, from the front; movers, packed,
     * from the back (never meeting the keepers: kept + movers <= n). */
    size_t kept = 0, movers = 0, max_movers = n / REUSE_MOVERS_MAX;
    for (size_t k = 0; k < n; k++) {
        uint32_t i = prev[k];
        uint64_t key = s->keys[i];
        if (key == old[k] + delta) {
            k2[kept] = key;
            v2[kept++] = i;
        } else {
            if (++movers > max_movers) return 0;
            k2[n - movers] = key << index_bits | i;
        }
    }
    /* Sort the movers by (key, index) in the tail of keys / perm, with the
     * head of perm as value scratch: the result is then exactly a fresh
     * sort's, ties included (a fresh sort keeps a cell's particles in index
     * order), so later phases see the same order, and the same speed, as
     * without reuse. */
    uint64_t *mk = s->keys, *move_keys = mk + (n - movers), *scratch_keys = mk;
    uint32_t *mv = s->perm, *move_vals = mv + (n - movers), *scratch_vals = mv;
    memcpy(move_keys, k2 + (n - movers), movers * sizeof *move_keys);
    sphnb__radix_sort(&move_keys, &move_vals, &scratch_keys, &scratch_vals, movers,
                      s->g.key_bits + index_bits, s->threads);
    /* The sorted movers sit either in the tail or in the head of keys: to
     * the tail of k2 / v2, then merge from the front into keys / perm. */
    const uint64_t index_mask = ((uint64_t)1 << index_bits) - 1;
    uint64_t *tail_keys = k2 + (n - movers);
    uint32_t *tail_vals = v2 + (n - movers);
    for (size_t t = 0; t < movers; t++) {
        tail_keys[t] = move_keys[t] >> index_bits;
        tail_vals[t] = (uint32_t)(move_keys[t] & index_mask);
    }
    size_t i = 0, j = 0, out = 0;
    while (i < kept && j < movers) {
        if (k2[i] < tail_keys[j] || (k2[i] == tail_keys[j] && v2[i] < tail_vals[j])) {
            mk[out] = k2[i];
            mv[out++] = v2[i++];
        } else {
            mk[out] = tail_keys[j];
            mv[out++] = tail_vals[j++];
        }
    }
    memcpy(mk + out, k2 + i, (kept - i) * sizeof *mk);
    memcpy(mv + out, v2 + i, (kept - i) * sizeof *mv);
    out += kept - i;
    memcpy(mk + out, tail_keys + j, (movers - j) * sizeof *mk);
    memcpy(mv + out, tail_vals + j, (movers - j) * sizeof *mv);
    res->sort_reused = 1;
    res->sort_movers = movers;
    return 1;
}

/* Float positions with a rounding band, or doubles.
 *
 * Stored floats are fl32(x - lo), off from the true offsets by at most
 * ex = M * 2^-24 (M: largest extent; doubled below for margin). For a pair
 * that matters (|dx| <= r' ~ r), the float difference is off by at most
 * e = 2 ex + r' 2^-24, each square by (2 r' + e) e + (r' + e)^2 2^-24, and the
 * two sums add at most 3 r'^2 2^-23 more. The band B is twice the total.
 * Float distance <= r2 - B then implies the double one is <= r2, > r2 + B
 * that it is > r2; in between, the kernel decides in double. Floats are
 * used while B stays under 1% of r2 (extent up to ~2000 r) and r2 is well
 * inside float range; otherwise the kernels test doubles directly. */
void sphnb__cpu_choose_precision(cpu_search *s)
{
    const sphnb_search_input *in = s->in;
    double r = in->radius, M = 0.0;
    for (int a = 0; a < 3; a++) {
        M = fmax(M, in->hi[a] - in->lo[a]);
        if (in->periodic >> a & 1u) M = fmax(M, in->box_len[a]);
    }
    /* A row across a periodic face is tested with the query moved by its
     * image shift in float, fl32(fl32(x - lo) + fl32(k L)), up to 2M from lo:
     * off by at most 4 M 2^-24, which the doubled ex covers. */
    double ex = (s->g.wraps ? 4.0 : 2.0) * M * 0x1p-24;
    double rp = r * 1.01 + 2.0 * ex;
    double e = 2.0 * ex + rp * 0x1p-24;
    double per_axis = (2.0 * rp + e) * e + (rp + e) * (rp + e) * 0x1p-24;
    double band = 2.0 * (3.0 * per_axis + 3.0 * rp * rp * 0x1p-23 + s->r2 * 0x1p-40);
    s->soa.r2 = s->r2;
    s->soa.precision = SPHNB_SOA_DOUBLE;
    /* SPHNB_CPU_PRECISION=double: test in double throughout (tests compare). */
    const char *precision = getenv("SPHNB_CPU_PRECISION");
    if (precision && strcmp(precision, "double") == 0) return;
    /* Free periodic axes take the nearest image per pair: in double only. */
    if (s->soa.free_axes) return;
    if (!(band <= 0.01 * s->r2) || !(s->r2 >= 0x1p-100 && s->r2 <= 0x1p100) || !(M <= 0x1p60))
        return;
    s->soa.precision = SPHNB_SOA_FLOAT;
    s->soa.r2_in = nextafterf((float)(s->r2 - band), 0.0f);
    s->soa.r2_out = nextafterf((float)(s->r2 + band), INFINITY);
    /* Benchmarks only (BENCHMARKS.md, "time against error"): a plain float
     * test without the band, to measure what exactness costs. Not exact. */
    const char *band_env = getenv("SPHNB_CPU_BAND");
    if (band_env && strcmp(band_env, "off") == 0) s->soa.r2_in = s->soa.r2_out = (float)s->r2;
}

void sphnb__cpu_gather_positions(void *arg, int t, int threads)
{
    cpu_search *s = arg;
    size_t b, e;
    sphnb__split(s->n, threads, t, &b, &e);
    if (s->qmask) {
        const sphnb_search_input *in = s->in;
        for (size_t k = b; k < e; k++) {
            size_t i = s->perm[k];
            int set = in->set_count > 1 ? sphnb__set_of(in, i) : 0;
            const uint8_t *mask = in->sets[set].mask;
            unsigned role = mask ? mask[i - in->set_offset[set]] : 3u;
            s->qmask[k] = (role & SPHNB_MASK_QUERY) ? in->active_row[set] : 0u;
            s->cbit[k] = (role & SPHNB_MASK_CANDIDATE) ? 1u << set : 0u;
        }
    }
    if (s->soa.precision == SPHNB_SOA_DOUBLE) {
        double *x = s->x, *y = s->y, *z = s->z;
        for (size_t k = b; k < e; k++) {
            size_t i = s->perm[k];
            x[k] = sphnb__coord(s->in, i, 0);
            y[k] = sphnb__coord(s->in, i, 1);
            z[k] = sphnb__coord(s->in, i, 2);
        }
    } else {
        float *x = s->x, *y = s->y, *z = s->z;
        const double *lo = s->in->lo;
        for (size_t k = b; k < e; k++) {
            size_t i = s->perm[k];
            double dx = sphnb__coord(s->in, i, 0), dy = sphnb__coord(s->in, i, 1),
                   dz = sphnb__coord(s->in, i, 2);
            if (s->xo) { /* float32 input: exactly the caller's floats */
                s->xo[k] = (float)dx;
                s->yo[k] = (float)dy;
                s->zo[k] = (float)dz;
            } else {
                s->xd[k] = dx;
                s->yd[k] = dy;
                s->zd[k] = dz;
            }
            x[k] = (float)(dx - lo[0]);
            y[k] = (float)(dy - lo[1]);
            z[k] = (float)(dz - lo[2]);
        }
    }
}

sphnb_status sphnb__cpu_find_cells(cpu_search *s)
{
    size_t cells = 0;
    for (size_t k = 0; k < s->n; k++) cells += (k == 0 || s->keys[k] != s->keys[k - 1]);
    s->cells = cells;
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->cell_key, cells, "cell keys"));
    FORWARD_IF_ERROR(SPHNB_ALLOC(s->ctx, s->cell_start, cells + 1, "cell starts"));
    size_t c = 0;
    for (size_t k = 0; k < s->n; k++)
        if (k == 0 || s->keys[k] != s->keys[k - 1]) {
            s->cell_key[c] = s->keys[k];
            s->cell_start[c] = (uint32_t)k;
            c++;
        }
    s->cell_start[cells] = (uint32_t)s->n;
    /* Split the cells between threads by particle count. */
    for (int t = 0; t <= s->threads; t++) {
        size_t target = (size_t)((unsigned long long)s->n * (unsigned)t / (unsigned)s->threads);
        size_t lo = 0, hi = cells;
        while (lo < hi) { /* first cell starting at or after target */
            size_t mid = lo + (hi - lo) / 2;
            if (s->cell_start[mid] < target)
                lo = mid + 1;
            else
                hi = mid;
        }
        s->chunk_cell[t] = t == s->threads ? cells : lo;
    }
    return SPHNB_OK;
}
