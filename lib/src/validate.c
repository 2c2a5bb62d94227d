/*
 * Input validation: every coordinate finite and, on the periodic axes of a
 * box, within [min, max]; and the bounding box, in one threaded pass. The
 * first bad coordinate (lowest index, then axis) is reported whatever the
 * thread count.
 */
#include "internal.h"

#include <math.h>
#include <stdio.h>

typedef struct validate_job {
    const sphnb_search_input *in;
    double lo[64][3], hi[64][3];
    size_t bad_index[64];
    int bad_axis[64];
} validate_job;

static void validate_range(void *arg, int t, int threads)
{
    validate_job *job = arg;
    const sphnb_search_input *in = job->in;
    size_t b, e;
    sphnb__split(in->n, threads, t, &b, &e);
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    job->bad_index[t] = SIZE_MAX;
    /* Open axes accept every finite value: their box is (-Inf, +Inf). */
    double box_lo[3], box_hi[3];
    for (int a = 0; a < 3; a++) {
        int periodic = in->periodic >> a & 1u;
        box_lo[a] = periodic ? in->box_lo[a] : -INFINITY;
        box_hi[a] = periodic ? in->box_hi[a] : INFINITY;
    }
    for (size_t i = b; i < e; i++) {
        for (int a = 0; a < 3; a++) {
            double v = sphnb__coord(in, i, a);
            if (!isfinite(v) || !(v >= box_lo[a] && v <= box_hi[a])) {
                job->bad_index[t] = i;
                job->bad_axis[t] = a;
                return;
            }
            lo[a] = v < lo[a] ? v : lo[a];
            hi[a] = v > hi[a] ? v : hi[a];
        }
    }
    for (int a = 0; a < 3; a++) {
        job->lo[t][a] = lo[a];
        job->hi[t][a] = hi[a];
    }
}

sphnb_status sphnb__validate(sphnb_context *ctx, sphnb_search_input *in)
{
    validate_job job;
    job.in = in;
    int threads = ctx->threads < 64 ? ctx->threads : 64;
    if (in->n < 65536) threads = 1; /* not worth starting threads */
    sphnb__parallel(&threads, validate_range, &job);
    for (int a = 0; a < 3; a++) {
        in->lo[a] = INFINITY;
        in->hi[a] = -INFINITY;
    }
    for (int t = 0; t < threads; t++) {
        if (job.bad_index[t] != SIZE_MAX) {
            size_t i = job.bad_index[t];
            double v = sphnb__coord(in, i, job.bad_axis[t]);
            int a = job.bad_axis[t];
            char axis = "xyz"[a];
            if (isfinite(v)) { /* outside the periodic box */
                char where[64] = "";
                if (in->set_count > 1) {
                    int set = sphnb__set_of(in, i);
                    snprintf(where, sizeof where, "sets[%d].", set);
                    i -= in->set_offset[set];
                }
                return sphnb__fail(ctx, SPHNB_ERR_INVALID_ARGUMENT,
                                   "%spositions[%zu].%c = %.17g is outside the periodic box "
                                   "[%.17g, %.17g]; wrap it into the box first",
                                   where, i, axis, v, in->box_lo[a], in->box_hi[a]);
            }
            const char *what = isnan(v) ? "NaN" : (v > 0 ? "+Inf" : "-Inf");
            if (in->set_count > 1) {
                int set = sphnb__set_of(in, i);
                return sphnb__fail(ctx, SPHNB_ERR_NONFINITE_POSITION,
                                   "sets[%d].positions[%zu].%c is %s", set,
                                   i - in->set_offset[set], axis, what);
            }
            return sphnb__fail(ctx, SPHNB_ERR_NONFINITE_POSITION, "positions[%zu].%c is %s", i,
                               axis, what);
        }
        for (int a = 0; a < 3; a++) {
            if (job.lo[t][a] < in->lo[a]) in->lo[a] = job.lo[t][a];
            if (job.hi[t][a] > in->hi[a]) in->hi[a] = job.hi[t][a];
        }
    }
    return SPHNB_OK;
}
