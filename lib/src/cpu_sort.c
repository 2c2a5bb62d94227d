/*
 * CPU backend, phase 2: the sort.
 *
 * Phases:
 *   sort      - the radix sort of (key, index) runs in cpu_backend.c;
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
double sphnb__cpu_float_band(double M, double r, double r2, int wraps)
{
    /* A row across a periodic face is tested with the query moved by its
     * image shift in float, fl32(fl32(x - lo) + fl32(k L)), up to 2M from lo:
     * off by at most 4 M 2^-24, which the doubled ex covers. */
    double ex = (wraps ? 4.0 : 2.0) * M * 0x1p-24;
    double rp = r * 1.01 + 2.0 * ex;
    double e = 2.0 * ex + rp * 0x1p-24;
    double per_axis = (2.0 * rp + e) * e + (rp + e) * (rp + e) * 0x1p-24;
    return 2.0 * (3.0 * per_axis + 3.0 * rp * rp * 0x1p-23 + r2 * 0x1p-40);
}

double sphnb__cpu_extent(const sphnb_search_input *in)
{
    double M = 0.0;
    for (int a = 0; a < 3; a++) {
        M = fmax(M, in->hi[a] - in->lo[a]);
        if (in->periodic >> a & 1u) M = fmax(M, in->box_len[a]);
    }
    return M;
}

void sphnb__cpu_choose_precision(cpu_search *s)
{
    const sphnb_search_input *in = s->in;
    const double M = sphnb__cpu_extent(in);
    double band = sphnb__cpu_float_band(M, in->radius, s->r2, s->g.wraps);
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
    s->band = band;
    s->soa.r2_in = nextafterf((float)(s->r2 - band), 0.0f);
    s->soa.r2_out = nextafterf((float)(s->r2 + band), INFINITY);
#if SPHNB_INEXACT_SWITCHES
    /* Benchmarks only (BENCHMARKS.md, "time against error"): a plain float
     * test without the band, to measure what exactness costs. Not exact:
     * only in builds configured with -DSPHNB_INEXACT_SWITCHES=ON. */
    const char *band_env = getenv("SPHNB_CPU_BAND");
    if (band_env && strcmp(band_env, "off") == 0) s->soa.r2_in = s->soa.r2_out = (float)s->r2;
#endif
}

/* Slots ahead whose particle is asked for: in sorted order the caller's
 * positions are read scattered (sphnb__prefetch_point). */
#define GATHER_AHEAD 16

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
    if (s->slot_r2) { /* a pair test per particle (smoothing.c) */
        const double *R = s->in->candidate_R;
        const int fp32 = s->soa.precision == SPHNB_SOA_FLOAT;
        for (size_t k = b; k < e; k++) {
            const double r = R[s->perm[k]], r2 = r * r;
            s->slot_r2[k] = r2;
            if (fp32) s->slot_r2_out[k] = sphnb__float_above(r2 + s->band);
        }
    }
    if (s->dir_r2) { /* per-direction counts (smoothing.c) */
        const double *B = s->in->directed_r2;
        const int fp32 = s->soa.precision == SPHNB_SOA_FLOAT;
        const int mean = s->soa.dir_definition == SPHNB_DEFINITION_MEAN;
        for (size_t k = b; k < e; k++) {
            if (k + GATHER_AHEAD < e) __builtin_prefetch(B + s->perm[k + GATHER_AHEAD]);
            const double r2 = B[s->perm[k]]; /* the mean: each R, and its float */
            s->dir_r2[k] = r2;
            if (fp32 && mean) {
                s->dir_r2_in[k] = s->dir_r2_out[k] = (float)r2;
            } else if (fp32) { /* below: within it in float is within it exactly */
                s->dir_r2_in[k] = nextafterf((float)(r2 - s->band), -INFINITY);
                s->dir_r2_out[k] = sphnb__float_above(r2 + s->band);
            }
        }
    }
    if (s->soa.precision == SPHNB_SOA_DOUBLE) {
        double *x = s->x, *y = s->y, *z = s->z;
        for (size_t k = b; k < e; k++) {
            if (k + GATHER_AHEAD < e) sphnb__prefetch_point(s->in, s->perm[k + GATHER_AHEAD]);
            size_t i = s->perm[k];
            x[k] = sphnb__coord(s->in, i, 0);
            y[k] = sphnb__coord(s->in, i, 1);
            z[k] = sphnb__coord(s->in, i, 2);
        }
    } else {
        float *x = s->x, *y = s->y, *z = s->z;
        const double *lo = s->in->lo;
        for (size_t k = b; k < e; k++) {
            if (k + GATHER_AHEAD < e) sphnb__prefetch_point(s->in, s->perm[k + GATHER_AHEAD]);
            size_t i = s->perm[k];
            double dx = sphnb__coord(s->in, i, 0), dy = sphnb__coord(s->in, i, 1),
                   dz = sphnb__coord(s->in, i, 2);
            if (s->xo) { /* float32 input: exactly the caller's floats */
                s->xo[k] = (float)dx;
                s->yo[k] = (float)dy;
                s->zo[k] = (float)dz;
            } else if (s->xd) {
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
