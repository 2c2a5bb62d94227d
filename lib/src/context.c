/*
 * The public front end: configuration, context lifecycle, error strings and
 * sphnb_search(), which validates the input, picks the backend and times the
 * search. The search itself lives in the backends (cpu_backend.c, glsl/).
 */
#include "internal.h"
#include "writer.h"

#include <assert.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static _Thread_local char create_error[SPHNB_ERROR_CAPACITY];

sphnb_status sphnb__fail(sphnb_context *ctx, sphnb_status code, const char *fmt, ...)
{
    char *buffer = ctx ? ctx->error : create_error;
    va_list args;
    va_start(args, fmt);
    vsnprintf(buffer, SPHNB_ERROR_CAPACITY, fmt, args);
    va_end(args);
    return code;
}

double sphnb__now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- allocation ----
 *
 * Every block carries a small header with its capacity. A freed block goes
 * to a per-context cache instead of back to the allocator, and a later
 * request of about its size takes it again: a solver searching every step,
 * or a benchmark repeating a search, then pays neither the allocator nor the
 * kernel's zeroing of fresh pages (15% of a 1M-particle pair search).
 * Many sizes change a little from one step to the next (the pair list, the
 * cells): a large block is allocated with an eighth more capacity than
 * asked for, so that the next step's slightly larger request still finds it
 * instead of faulting in a fresh block (the slack is never touched, so it
 * costs address space, not memory). sphnb_reset() and sphnb_destroy() empty
 * the cache.
 */

#define SLACK_FROM ((size_t)64 << 10) /* blocks from 64 KiB get slack */

typedef struct block_header {
    size_t capacity;
    size_t pad[7]; /* keeps the payload 64-byte aligned relative to the block */
} block_header;

static void *raw_alloc(sphnb_context *ctx, size_t bytes)
{
    const sphnb_allocator *a = &ctx->config.allocator;
    return a->allocate ? a->allocate(bytes, a->user) : malloc(bytes);
}

static void raw_free(sphnb_context *ctx, void *block)
{
    const sphnb_allocator *a = &ctx->config.allocator;
    if (a->deallocate)
        a->deallocate(block, a->user);
    else
        free(block);
}

void *sphnb__alloc(sphnb_context *ctx, size_t count, size_t size)
{
    if (size != 0 && count > SIZE_MAX / size) return NULL;
    size_t bytes = count * size;
    if (bytes == 0) bytes = 1; /* a valid, freeable pointer for empty arrays */
    /* Best fit among cached blocks no more than twice the size needed. */
    int best = -1;
    for (int k = 0; k < ctx->cached; k++) {
        size_t cap = ctx->cache[k]->capacity;
        if (cap >= bytes && cap / 2 <= bytes &&
            (best < 0 || cap < ctx->cache[best]->capacity))
            best = k;
    }
    if (best >= 0) {
        block_header *h = ctx->cache[best];
        ctx->cache[best] = ctx->cache[--ctx->cached];
        return h + 1;
    }
    if (bytes > SIZE_MAX - sizeof(block_header)) return NULL;
    size_t capacity = bytes;
    if (bytes >= SLACK_FROM && bytes / 8 <= SIZE_MAX - sizeof(block_header) - bytes - 4096)
        capacity = (bytes + bytes / 8 + 4095) & ~(size_t)4095;
    block_header *h = raw_alloc(ctx, sizeof(block_header) + capacity);
    if (!h && capacity > bytes) { /* no room for the slack: exactly what was asked */
        capacity = bytes;
        h = raw_alloc(ctx, sizeof(block_header) + capacity);
    }
    if (!h) {
        sphnb__drop_cache(ctx); /* give the cached memory back and try once more */
        h = raw_alloc(ctx, sizeof(block_header) + capacity);
        if (!h) return NULL;
    }
    h->capacity = capacity;
    return h + 1;
}

void sphnb__free(sphnb_context *ctx, void *block)
{
    if (!block) return;
    block_header *h = (block_header *)block - 1;
    if (ctx->cached == SPHNB_CACHE_BLOCKS) { /* full: let the smallest go */
        int smallest = 0;
        for (int k = 1; k < ctx->cached; k++)
            if (ctx->cache[k]->capacity < ctx->cache[smallest]->capacity) smallest = k;
        if (ctx->cache[smallest]->capacity >= h->capacity) {
            raw_free(ctx, h);
            return;
        }
        raw_free(ctx, ctx->cache[smallest]);
        ctx->cache[smallest] = ctx->cache[--ctx->cached];
    }
    ctx->cache[ctx->cached++] = h;
}

void *sphnb__block_of(void *data) { return data ? (block_header *)data - 1 : NULL; }

void sphnb__drop_cache(sphnb_context *ctx)
{
    for (int k = 0; k < ctx->cached; k++) raw_free(ctx, ctx->cache[k]);
    ctx->cached = 0;
}

sphnb_status sphnb__alloc_or_fail(sphnb_context *ctx, void **out, size_t count, size_t size,
                                  const char *what)
{
    *out = sphnb__alloc(ctx, count, size);
    RETURN_ERROR_IF(!*out, ctx, SPHNB_ERR_OUT_OF_MEMORY,
                    "out of memory allocating %s (%zu x %zu bytes)", what, count, size);
    return SPHNB_OK;
}

sphnb_status sphnb__progress(sphnb_context *ctx, sphnb_phase phase, double fraction)
{
    if (!ctx->config.progress) return SPHNB_OK;
    RETURN_ERROR_IF(ctx->config.progress(phase, fraction, ctx->config.progress_user), ctx,
                    SPHNB_ERR_ABORTED, "search aborted by the progress callback");
    return SPHNB_OK;
}

sphnb_status sphnb_set_pair_sink(sphnb_context *ctx, sphnb_pair_sink_fn sink, void *user)
{
    assert(ctx && "sphnb_set_pair_sink: ctx is NULL");
    ctx->pair_sink = sink;
    ctx->pair_sink_user = sink ? user : NULL;
    return SPHNB_OK;
}

sphnb_status sphnb_set_smoothing_lengths(sphnb_context *ctx, const void *h, sphnb_scalar type,
                                         size_t stride, double support,
                                         sphnb_definition definition)
{
    assert(ctx && "sphnb_set_smoothing_lengths: ctx is NULL");
    ctx->error[0] = '\0';
    if (!h || definition == SPHNB_DEFINITION_FIXED) {
        ctx->h_data = NULL;
        ctx->definition = SPHNB_DEFINITION_FIXED;
        return SPHNB_OK;
    }
    RETURN_ERROR_IF(type != SPHNB_FLOAT32 && type != SPHNB_FLOAT64, ctx,
                    SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_set_smoothing_lengths: type is %d, must be SPHNB_FLOAT32 or "
                    "SPHNB_FLOAT64",
                    (int)type);
    const size_t scalar = type == SPHNB_FLOAT32 ? sizeof(float) : sizeof(double);
    RETURN_ERROR_IF(stride % scalar != 0 || (uintptr_t)h % scalar != 0, ctx,
                    SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_set_smoothing_lengths: stride %zu or the array's address is not a "
                    "multiple of the scalar size %zu",
                    stride, scalar);
    RETURN_ERROR_IF((int)definition < SPHNB_DEFINITION_GATHER ||
                        (int)definition > SPHNB_DEFINITION_MEAN,
                    ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_set_smoothing_lengths: definition is %d; use "
                    "SPHNB_DEFINITION_GATHER, _SCATTER, _SYMMETRIC or _MEAN",
                    (int)definition);
    RETURN_ERROR_IF(!(support > 0.0) || !isfinite(support), ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_set_smoothing_lengths: support is %g; it must be finite and > 0",
                    support);
    ctx->h_data = h;
    ctx->h_type = type;
    ctx->h_stride = stride ? stride : scalar;
    ctx->support = support;
    ctx->definition = definition;
    return SPHNB_OK;
}

void sphnb_set_strict(sphnb_context *ctx, int strict)
{
    assert(ctx && "sphnb_set_strict: ctx is NULL");
    ctx->strict = strict != 0;
}

sphnb_status sphnb_set_periodic_box(sphnb_context *ctx, const double bounds[6], unsigned axes)
{
    assert(ctx && "sphnb_set_periodic_box: ctx is NULL");
    ctx->error[0] = '\0';
    const unsigned every = SPHNB_PERIODIC_X | SPHNB_PERIODIC_Y | SPHNB_PERIODIC_Z;
    RETURN_ERROR_IF(axes & ~every, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_set_periodic_box: axes is 0x%x; use SPHNB_PERIODIC_X, _Y and/or _Z",
                    axes);
    RETURN_ERROR_IF(axes && !bounds, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_set_periodic_box: bounds is NULL with periodic axes");
    for (int a = 0; a < 3; a++) {
        if (!(axes >> a & 1u)) continue;
        double lo = bounds[2 * a], hi = bounds[2 * a + 1];
        char axis = "xyz"[a];
        RETURN_ERROR_IF(!isfinite(lo) || !isfinite(hi), ctx, SPHNB_ERR_INVALID_ARGUMENT,
                        "periodic box: %cmin %g / %cmax %g must be finite", axis, lo, axis, hi);
        RETURN_ERROR_IF(!(hi - lo > 0.0), ctx, SPHNB_ERR_INVALID_ARGUMENT,
                        "periodic box: %cmax %.17g must be greater than %cmin %.17g", axis, hi,
                        axis, lo);
        RETURN_ERROR_IF(!isfinite(hi - lo), ctx, SPHNB_ERR_INVALID_ARGUMENT,
                        "periodic box: the %c length %cmax - %cmin overflows a double", axis,
                        axis, axis);
    }
    ctx->periodic_axes = axes;
    for (int k = 0; k < 6; k++) ctx->periodic_bounds[k] = axes ? bounds[k] : 0.0;
    return SPHNB_OK;
}

/* ---- configuration and lifecycle ---- */

static uint64_t physical_memory(void)
{
    long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
    if (pages <= 0 || page <= 0) return UINT64_MAX;
    return (uint64_t)pages * (uint64_t)page;
}

static int online_processors(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : (n > 1024 ? 1024 : (int)n);
}

/* The compiled backends, in AUTO's order of preference: the first whose
 * auto_choice takes the search runs it; the CPU backend, last, takes the
 * rest. */
static const sphnb_backend_ops *const backends[] = {
#if SPHNB_HAS_GLSL
    &sphnb__glsl_backend,
#endif
    &sphnb__cpu_backend,
};
#define BACKEND_COUNT (sizeof backends / sizeof backends[0])

static const sphnb_backend_ops *backend_ops(sphnb_backend id)
{
    for (size_t b = 0; b < BACKEND_COUNT; b++)
        if (backends[b]->id == id) return backends[b];
    return NULL;
}

sphnb_status sphnb_create(const sphnb_config *cfg, sphnb_context **out)
{
    create_error[0] = '\0';
    RETURN_ERROR_IF(!out, NULL, SPHNB_ERR_INVALID_ARGUMENT, "sphnb_create: out is NULL");
    *out = NULL;
    sphnb_config resolved; /* the caller's version of the struct, defaults for the rest */
    FORWARD_IF_ERROR(sphnb__config_resolve(cfg, &resolved));
    cfg = &resolved;
    RETURN_ERROR_IF(cfg->backend != SPHNB_BACKEND_AUTO && cfg->backend != SPHNB_BACKEND_CPU &&
                        cfg->backend != SPHNB_BACKEND_GLSL,
                    NULL, SPHNB_ERR_INVALID_ARGUMENT, "sphnb_create: unknown backend %d",
                    (int)cfg->backend);
    RETURN_ERROR_IF(cfg->backend == SPHNB_BACKEND_GLSL && !sphnb_backend_compiled(cfg->backend),
                    NULL, SPHNB_ERR_BACKEND_UNAVAILABLE,
                    "GLSL: this sphnb was built without the GLSL backend (SPHNB_WITH_GLSL=OFF)");
    RETURN_ERROR_IF(cfg->threads < 0, NULL, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_create: threads is %d, must be >= 0 (0 = all processors)",
                    cfg->threads);
    RETURN_ERROR_IF(!cfg->allocator.allocate != !cfg->allocator.deallocate, NULL,
                    SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_create: the allocator needs both allocate and deallocate, or neither");
    RETURN_ERROR_IF(!(cfg->skin >= 0.0 && cfg->skin <= 1.0), NULL, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_create: skin is %g, must be 0 (off) .. 1 (a fraction of the radius)",
                    cfg->skin);
    RETURN_ERROR_IF(cfg->glsl_row_width < 1, NULL, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_create: glsl_row_width is %d, must be >= 1", cfg->glsl_row_width);

    const sphnb_allocator *a = &cfg->allocator;
    sphnb_context *ctx = a->allocate ? a->allocate(sizeof *ctx, a->user) : malloc(sizeof *ctx);
    RETURN_ERROR_IF(!ctx, NULL, SPHNB_ERR_OUT_OF_MEMORY, "sphnb_create: out of memory");
    memset(ctx, 0, sizeof *ctx);
    ctx->config = *cfg;
    ctx->threads = cfg->threads ? cfg->threads : online_processors();
    ctx->output_limit = cfg->output_limit_bytes ? cfg->output_limit_bytes : physical_memory();
    ctx->backend = backend_ops(cfg->backend);
    if (ctx->backend && ctx->backend->init) {
        sphnb_status st = ctx->backend->init(ctx);
        if (st != SPHNB_OK) {
            sphnb__fail(NULL, st, "%s", ctx->error);
            if (a->deallocate)
                a->deallocate(ctx, a->user);
            else
                free(ctx);
            return st;
        }
    }
    *out = ctx;
    return SPHNB_OK;
}

void sphnb__release_result(sphnb_context *ctx)
{
    sphnb__free(ctx, ctx->counts);
    sphnb__free(ctx, ctx->pairs);
    sphnb__free(ctx, ctx->list_offsets);
    sphnb__free(ctx, ctx->list_indices);
    sphnb__free(ctx, ctx->pair_flags);
    sphnb__free(ctx, ctx->pair_images);
    ctx->pair_flags = NULL;
    ctx->pair_images = NULL;
    ctx->counts = NULL;
    ctx->pairs = NULL;
    ctx->list_offsets = NULL;
    ctx->list_indices = NULL;
    memset(&ctx->result, 0, sizeof ctx->result);
}

sphnb_status sphnb__release_failed(sphnb_context *ctx, sphnb_status st)
{
    char saved[SPHNB_ERROR_CAPACITY];
    memcpy(saved, ctx->error, sizeof saved);
    sphnb__release_result(ctx);
    memcpy(ctx->error, saved, sizeof saved);
    return st;
}

void sphnb_reset(sphnb_context *ctx)
{
    assert(ctx);
    sphnb__release_result(ctx);
    for (size_t b = 0; b < BACKEND_COUNT; b++)
        if (backends[b]->reset) backends[b]->reset(ctx);
    sphnb__skin_release(ctx);
    sphnb__drop_cache(ctx);
    ctx->error[0] = '\0';
}

void sphnb_destroy(sphnb_context *ctx)
{
    if (!ctx) return;
    sphnb__release_result(ctx);
    sphnb__skin_release(ctx);
    /* every backend that holds state: the one asked for, or those AUTO ran */
    for (size_t b = 0; b < BACKEND_COUNT; b++)
        if (backends[b]->shutdown && ctx->backend_state[backends[b]->id])
            backends[b]->shutdown(ctx);
    sphnb__drop_cache(ctx);
    sphnb_allocator a = ctx->config.allocator;
    if (a.deallocate)
        a.deallocate(ctx, a.user);
    else
        free(ctx);
}

/* ---- search ---- */

static const sphnb_backend_ops *choose_backend(sphnb_context *ctx, const sphnb_search_input *in,
                                               const char **reason)
{
    if (ctx->backend) {
        *reason = "requested";
        return ctx->backend;
    }
    *reason = "auto: built without the GLSL backend"; /* unless one below says otherwise */
    for (size_t b = 0; b < BACKEND_COUNT; b++)
        if (!backends[b]->auto_choice || backends[b]->auto_choice(ctx, in, reason))
            return backends[b];
    return &sphnb__cpu_backend;
}

/* Checks one position array; `name` is "positions" or "sets[1].positions". */
sphnb_status sphnb__check_positions(sphnb_context *ctx, const sphnb_positions *pos,
                                    const char *name, sphnb_set_input *out)
{
    RETURN_ERROR_IF(pos->type != SPHNB_FLOAT32 && pos->type != SPHNB_FLOAT64, ctx,
                    SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search: %s type is %d, must be SPHNB_FLOAT32 or SPHNB_FLOAT64", name,
                    (int)pos->type);
    size_t scalar = pos->type == SPHNB_FLOAT32 ? sizeof(float) : sizeof(double);
    size_t stride = pos->stride ? pos->stride : 3 * scalar;
    RETURN_ERROR_IF(stride < 3 * scalar, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search: %s stride %zu is smaller than one point (%zu bytes)", name,
                    stride, 3 * scalar);
    RETURN_ERROR_IF(stride % scalar != 0, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search: %s stride %zu is not a multiple of the scalar size %zu", name,
                    stride, scalar);
    RETURN_ERROR_IF(pos->count > 0 && !pos->data, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search: %s data is NULL for %zu points", name, pos->count);
    RETURN_ERROR_IF(pos->count > 0 && (uintptr_t)pos->data % scalar != 0, ctx,
                    SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search: %s are not aligned to their scalar type", name);
    RETURN_ERROR_IF(pos->count > SPHNB_MAX_POINTS, ctx, SPHNB_ERR_TOO_MANY_POINTS,
                    "%zu particles is more than the %zu a search can index (32-bit indices)",
                    pos->count, (size_t)SPHNB_MAX_POINTS);
    out->data = (const char *)pos->data;
    out->n = pos->count;
    out->type = pos->type;
    out->stride = stride;
    return SPHNB_OK;
}

sphnb_status sphnb__backend_search(sphnb_context *ctx, sphnb_search_input *in, sphnb_result *res,
                                   sphnb_writer *out, const sphnb_backend_ops **ops,
                                   const char **reason)
{
    if (in->directed_r2) { /* per-direction counts: the CPU backend's alone */
        *ops = &sphnb__cpu_backend;
        *reason = "smoothing lengths: counts per direction";
        return (*ops)->search(ctx, in, res, out);
    }
    if (!in->filtered && sphnb__all_pairs_within(in)) {
        /* The box is within r: every pair is a neighbour, no backend needed. */
        *ops = ctx->backend ? ctx->backend : &sphnb__cpu_backend;
        *reason = "every pair is within r (bounding box)";
        return sphnb__all_pairs_result(ctx, in, res, out);
    }
    /* Every backend honours point sets, activation tables and masks. */
    *ops = choose_backend(ctx, in, reason);
    return (*ops)->search(ctx, in, res, out);
}

static sphnb_status run_search(sphnb_context *ctx, sphnb_search_input *in,
                               const sphnb_result **result)
{
    unsigned what = in->what;
    sphnb_result *res = &ctx->result;
    in->periodic = ctx->periodic_axes;
    for (int a = 0; a < 3; a++) {
        in->box_lo[a] = ctx->periodic_bounds[2 * a];
        in->box_hi[a] = ctx->periodic_bounds[2 * a + 1];
        in->box_len[a] = in->box_hi[a] - in->box_lo[a];
    }
    in->strict = ctx->strict;
    in->r2 = in->radius * in->radius;
    if (in->strict) in->r2 = nextafter(in->r2, -INFINITY); /* d2 < r*r, exactly */
    in->h_data = ctx->h_data;
    in->h_type = ctx->h_type;
    in->h_stride = ctx->h_stride;
    in->support = ctx->support;
    in->definition = ctx->h_data ? ctx->definition : SPHNB_DEFINITION_FIXED;
    /* A backend that does not wrap its walk round the faces (GLSL) gets the
     * images of the particles near them, through smoothing.c. AUTO picks the
     * CPU backend for periodic boxes (glsl_auto_choice). */
    in->periodic_images = in->periodic && ctx->backend && !ctx->backend->periodic;
    for (int a = 0; a < 3; a++)
        RETURN_ERROR_IF((in->periodic >> a & 1u) && !(2.0 * in->radius <= in->box_len[a]), ctx,
                        SPHNB_ERR_INVALID_RADIUS,
                        "radius %.17g is more than half the periodic box length %.17g along %c: "
                        "a pair would need several images (2r <= L is required)",
                        in->radius, in->box_len[a], "xyz"[a]);
    double start = sphnb__now();
    const char *reason = "requested";
    const sphnb_backend_ops *ops = NULL;
    sphnb_status st = SPHNB_OK;
    sphnb_writer out = {ctx->pair_sink, ctx->pair_sink_user, 0};
    memset(ctx->phase_seconds, 0, sizeof ctx->phase_seconds);
    memset(ctx->glsl_pass_seconds, 0, sizeof ctx->glsl_pass_seconds);
    res->phase_seconds = ctx->phase_seconds;
    res->phase_count = SPHNB_PHASE_COUNT_OF;
    memset(&ctx->glsl_stats, 0, sizeof ctx->glsl_stats);
    ctx->glsl_stats.pass_seconds = ctx->glsl_pass_seconds;
    ctx->glsl_stats.pass_count = SPHNB_GLSL_PASS_COUNT_OF;
    res->glsl = &ctx->glsl_stats;
    if (in->n == 0) {
        ops = ctx->backend ? ctx->backend : &sphnb__cpu_backend;
        reason = "empty input";
        res->threads = 1; /* the calling thread, which did all there was to do */
        st = sphnb__finish_counts(ctx, res, NULL, what);
        if (st == SPHNB_OK) st = sphnb__writer_open(ctx, &out, what, 0, 0, NULL, 1, NULL);
        if (st == SPHNB_OK && (what & SPHNB_PAIR_FLAGS))
            st = SPHNB_ALLOC(ctx, ctx->pair_flags, 0, "pair flags");
        if (st == SPHNB_OK && (what & SPHNB_PAIR_IMAGES))
            st = SPHNB_ALLOC(ctx, ctx->pair_images, 0, "pair images");
    } else {
        int handled = 0;
        if (in->h_data || (what & (SPHNB_PAIR_FLAGS | SPHNB_PAIR_IMAGES)) ||
            in->periodic_images) {
            /* levels of R and the exact re-decision, without the skin */
            st = sphnb__smoothing_search(ctx, in, res, &out, &ops, &reason, &handled);
        }
        /* The skin measures displacements by the nearest image, so a
         * particle that crossed a face of a periodic box moved a little. */
        if (!handled && ctx->config.skin > 0.0 && !ctx->config.glsl_capped)
            st = sphnb__skin_search(ctx, in, res, &out, &ops, &reason, &handled);
        if (st == SPHNB_OK && !handled) {
            st = sphnb__progress(ctx, SPHNB_PHASE_VALIDATE, 0.0);
            if (st == SPHNB_OK) st = sphnb__validate(ctx, in);
            res->phase_seconds[SPHNB_PHASE_VALIDATE] = sphnb__now() - start;
            if (st == SPHNB_OK) st = sphnb__progress(ctx, SPHNB_PHASE_VALIDATE, 1.0);
            if (st == SPHNB_OK) st = sphnb__backend_search(ctx, in, res, &out, &ops, &reason);
        }
    }
    if (st == SPHNB_OK) st = sphnb__writer_finish(ctx, &out, what, res->pair_count);
    if (st != SPHNB_OK) return sphnb__release_failed(ctx, st);
    /* One h for all, searched as a fixed radius: a directed definition
     * counts each unordered pair in both directions. */
    if (ctx->h_data && !in->h_data && (in->definition == SPHNB_DEFINITION_GATHER ||
                                       in->definition == SPHNB_DEFINITION_SCATTER))
        res->pair_count *= 2;
    res->n = in->n;
    sphnb__show_outputs(ctx, res, what);
    res->definition = in->definition;
    res->strict = in->strict;
    res->backend = ops->id;
    res->backend_reason = reason;
    res->set_count = in->set_count;
    memcpy(ctx->set_offsets, in->set_offset, sizeof(size_t) * (size_t)(in->set_count + 1));
    res->set_offsets = ctx->set_offsets;
    res->seconds = sphnb__now() - start;
    *result = res;
    return SPHNB_OK;
}

sphnb_status sphnb__check_request(sphnb_context *ctx, double radius, unsigned what,
                                 const sphnb_result **result)
{
    RETURN_ERROR_IF(!result, ctx, SPHNB_ERR_INVALID_ARGUMENT, "sphnb_search: result is NULL");
    const unsigned outputs = SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS;
    RETURN_ERROR_IF(!(what & outputs) ||
                        (what & ~(outputs | SPHNB_SORTED | SPHNB_ANY_ORDER | SPHNB_PAIR_FLAGS |
                                  SPHNB_PAIR_IMAGES)),
                    ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search: 'what' is 0x%x; use SPHNB_COUNTS, SPHNB_PAIRS and/or "
                    "SPHNB_LISTS (optionally with SPHNB_SORTED, SPHNB_PAIR_FLAGS, "
                    "SPHNB_PAIR_IMAGES)",
                    what);
    RETURN_ERROR_IF((what & SPHNB_SORTED) && (what & SPHNB_ANY_ORDER), ctx,
                    SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search: SPHNB_SORTED and SPHNB_ANY_ORDER contradict each other (the "
                    "backend's own order is the default; SPHNB_ANY_ORDER is kept for old code)");
    RETURN_ERROR_IF((what & (SPHNB_PAIR_FLAGS | SPHNB_PAIR_IMAGES)) && !(what & SPHNB_PAIRS),
                    ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search: SPHNB_PAIR_FLAGS and SPHNB_PAIR_IMAGES describe the pairs: "
                    "ask for SPHNB_PAIRS too");
    if (ctx->h_data) {
        RETURN_ERROR_IF(radius != 0.0, ctx, SPHNB_ERR_INVALID_RADIUS,
                        "radius is %g, but the context has smoothing lengths: the radii are "
                        "support * h; pass radius 0 (or turn them off with "
                        "sphnb_set_smoothing_lengths(ctx, NULL, ...))",
                        radius);
        return SPHNB_OK;
    }
    RETURN_ERROR_IF(!(radius > 0.0) || radius > 1.7976931348623157e308, ctx,
                    SPHNB_ERR_INVALID_RADIUS,
                    "radius is %g; it must be a finite number greater than 0", radius);
    return SPHNB_OK;
}

sphnb_status sphnb_search(sphnb_context *ctx, const sphnb_positions *pos, double radius,
                          unsigned what, const sphnb_result **result)
{
    assert(ctx && "sphnb_search: ctx is NULL");
    ctx->error[0] = '\0';
    if (result) *result = NULL;
    sphnb__release_result(ctx);
    RETURN_ERROR_IF(!pos, ctx, SPHNB_ERR_INVALID_ARGUMENT, "sphnb_search: pos is NULL");
    FORWARD_IF_ERROR(sphnb__check_request(ctx, radius, what, result));
    sphnb_search_input in;
    memset(&in, 0, sizeof in);
    FORWARD_IF_ERROR(sphnb__check_positions(ctx, pos, "positions", &in.sets[0]));
    in.data = in.sets[0].data;
    in.n = in.sets[0].n;
    in.type = in.sets[0].type;
    in.stride = in.sets[0].stride;
    in.radius = radius;
    in.what = what;
    in.set_count = 1;
    in.set_offset[1] = in.n;
    in.active_row[0] = 1u;
    return run_search(ctx, &in, result);
}

sphnb_status sphnb_search_sets(sphnb_context *ctx, const sphnb_point_set *sets, int set_count,
                               const uint8_t *active, double radius, unsigned what,
                               const sphnb_result **result)
{
    assert(ctx && "sphnb_search_sets: ctx is NULL");
    ctx->error[0] = '\0';
    if (result) *result = NULL;
    sphnb__release_result(ctx);
    RETURN_ERROR_IF(!sets, ctx, SPHNB_ERR_INVALID_ARGUMENT, "sphnb_search_sets: sets is NULL");
    RETURN_ERROR_IF(set_count < 1 || set_count > SPHNB_MAX_SETS, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_search_sets: set_count is %d, must be 1 .. %d", set_count,
                    SPHNB_MAX_SETS);
    FORWARD_IF_ERROR(sphnb__check_request(ctx, radius, what, result));
    sphnb_search_input in;
    memset(&in, 0, sizeof in);
    size_t total = 0;
    for (int s = 0; s < set_count; s++) {
        char name[32];
        snprintf(name, sizeof name, "sets[%d].positions", s);
        FORWARD_IF_ERROR(sphnb__check_positions(ctx, &sets[s].positions, name, &in.sets[s]));
        in.sets[s].mask = sets[s].mask;
        in.set_offset[s] = total;
        total += in.sets[s].n;
        RETURN_ERROR_IF(total > SPHNB_MAX_POINTS, ctx, SPHNB_ERR_TOO_MANY_POINTS,
                        "the sets hold more than the %zu particles a search can index "
                        "(32-bit indices)",
                        (size_t)SPHNB_MAX_POINTS);
        if (sets[s].mask) in.filtered = 1;
        for (int c = 0; c < set_count; c++) {
            int on = !active || active[s * set_count + c] != 0;
            if (on) in.active_row[s] |= 1u << c;
            if (!on) in.filtered = 1;
        }
    }
    in.set_offset[set_count] = total;
    in.set_count = set_count;
    in.data = in.sets[0].data;
    in.n = total;
    in.type = in.sets[0].type;
    in.stride = in.sets[0].stride;
    in.radius = radius;
    in.what = what;
    return run_search(ctx, &in, result);
}

/* ---- names ---- */

const char *sphnb_last_error(const sphnb_context *ctx)
{
    assert(ctx);
    return ctx->error;
}

const char *sphnb_create_error(void) { return create_error; }

const char *sphnb_status_string(sphnb_status status)
{
    switch (status) {
    case SPHNB_OK: return "SPHNB_OK";
    case SPHNB_ERR_INVALID_ARGUMENT: return "SPHNB_ERR_INVALID_ARGUMENT";
    case SPHNB_ERR_NONFINITE_POSITION: return "SPHNB_ERR_NONFINITE_POSITION";
    case SPHNB_ERR_INVALID_RADIUS: return "SPHNB_ERR_INVALID_RADIUS";
    case SPHNB_ERR_TOO_MANY_POINTS: return "SPHNB_ERR_TOO_MANY_POINTS";
    case SPHNB_ERR_OUTPUT_TOO_LARGE: return "SPHNB_ERR_OUTPUT_TOO_LARGE";
    case SPHNB_ERR_OUT_OF_MEMORY: return "SPHNB_ERR_OUT_OF_MEMORY";
    case SPHNB_ERR_BACKEND_UNAVAILABLE: return "SPHNB_ERR_BACKEND_UNAVAILABLE";
    case SPHNB_ERR_BACKEND_FAILURE: return "SPHNB_ERR_BACKEND_FAILURE";
    case SPHNB_ERR_ABORTED: return "SPHNB_ERR_ABORTED";
    }
    return "unknown status";
}

const char *sphnb_backend_name(sphnb_backend backend)
{
    switch (backend) {
    case SPHNB_BACKEND_AUTO: return "auto";
    case SPHNB_BACKEND_CPU: return "cpu";
    case SPHNB_BACKEND_GLSL: return "glsl";
    }
    return "unknown";
}

int sphnb_backend_compiled(sphnb_backend backend)
{
    if (backend == SPHNB_BACKEND_AUTO || backend == SPHNB_BACKEND_CPU) return 1;
    return backend == SPHNB_BACKEND_GLSL && SPHNB_HAS_GLSL;
}

const char *sphnb_version(void) { return SPHNB_VERSION_STRING; }
