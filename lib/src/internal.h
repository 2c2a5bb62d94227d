/*
 * Private declarations shared by the library's translation units: the
 * context, the backend table, error macros and allocation helpers.
 * Nothing here is installed.
 */
#ifndef SPHNB_INTERNAL_H
#define SPHNB_INTERNAL_H

#include "sphnb/sphnb.h"

#include <stddef.h>
#include <stdint.h>

/* ---- Errors, in the manner of zstd's RETURN_ERROR_IF / FORWARD_IF_ERROR ---- */

/* Records a formatted message on the context and returns `code`. */
sphnb_status sphnb__fail(sphnb_context *ctx, sphnb_status code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

#define RETURN_ERROR_IF(cond, ctx, code, ...)                                    \
    do {                                                                         \
        if (cond) return sphnb__fail((ctx), (code), __VA_ARGS__);                \
    } while (0)

#define FORWARD_IF_ERROR(expr)                                                   \
    do {                                                                         \
        sphnb_status forward_status_ = (expr);                                   \
        if (forward_status_ != SPHNB_OK) return forward_status_;                 \
    } while (0)

/* Fills `out` from the caller's config (any version of the struct, see
 * config.c; NULL: the defaults); SPHNB_ERR_INVALID_ARGUMENT for a bad size,
 * with the message in sphnb_create_error(). */
sphnb_status sphnb__config_resolve(const sphnb_config *cfg, sphnb_config *out);

/* ---- The search as the backends see it (validated by the front end) ---- */

typedef struct sphnb_set_input {
    const char *data;     /* first x coordinate */
    size_t n;
    sphnb_scalar type;
    size_t stride;        /* bytes, >= 3 * scalar size */
    const uint8_t *mask;  /* SPHNB_MASK_* per particle, or NULL */
} sphnb_set_input;

typedef struct sphnb_search_input {
    const char *data;     /* set 0's first x coordinate (the only set for sphnb_search) */
    size_t n;             /* all sets: 1 .. SPHNB_MAX_POINTS */
    sphnb_scalar type;
    size_t stride;
    double radius;        /* finite, > 0 */
    /* The decision's bound: a pair is in when d2 <= r2. r*r, or with
     * sphnb_set_strict() the largest double below it (d2 < r*r exactly). */
    double r2;
    unsigned what;        /* SPHNB_COUNTS | SPHNB_PAIRS | SPHNB_LISTS, non-zero */
    double lo[3], hi[3];  /* bounding box of the positions (as doubles) */
    /* Point sets: particle i belongs to set s when set_offset[s] <= i <
     * set_offset[s + 1]. active_row[q] has bit c set when query set q looks
     * for neighbours in candidate set c. `filtered` is 1 when a combination
     * is inactive or a mask is given: only then do the backends filter. */
    int set_count;
    sphnb_set_input sets[SPHNB_MAX_SETS];
    size_t set_offset[SPHNB_MAX_SETS + 1];
    uint32_t active_row[SPHNB_MAX_SETS];
    int filtered;
    /* Periodic box (sphnb_set_periodic_box): the periodic axes (bit a for
     * axis a), and on those the box and its length L = hi - lo; every
     * position lies in [box_lo, box_hi] and 2r <= L there (validated). */
    unsigned periodic;
    double box_lo[3], box_hi[3], box_len[3];
    /* 1 when the backend does not search periodic boxes itself (its ops'
     * `periodic` is 0): smoothing.c then gives it the images of the
     * particles near the faces and decides their pairs. */
    int periodic_images;
    /* Smoothing lengths (sphnb_set_smoothing_lengths), or h_data NULL: h of
     * particle i (this numbering) at h_data + i * h_stride, R_i = support *
     * h_i, searched by smoothing.c; `strict` also for the fixed radius (r2). */
    const char *h_data;
    sphnb_scalar h_type;
    size_t h_stride;
    double support;
    int definition;
    int strict;
    /* smoothing.c's level searches: per particle (this numbering) its
     * kernel radius R_k <= radius, or NULL. A backend may then leave out the
     * pairs with d > max(R_i, R_j) (the CPU's kernels do; others need not):
     * the layer re-decides every pair it gets, and those it can relate lie
     * within the larger R. The grid and the cover stay those of `radius`. */
    const double *candidate_R;
    /* smoothing.c's level searches for counts alone, or NULL: per particle
     * the exact bound of its kernel (R^2; strict: the double below), and
     * the definition (SPHNB_DEFINITION_GATHER, SCATTER or SYMMETRIC). The
     * counts are then per direction: i counts j when d2 <= i's bound
     * (gather), j's (scatter) or either (symmetric), with the roles as
     * ever. Only the CPU backend counts so (sphnb__backend_search sends
     * such searches there); no pairs or lists are asked for with it. */
    const double *directed_r2;
    int directed_definition;
    /* With directed_r2 and pairs (smoothing.c's kernel pairs, fewer than
     * 2^31 particles): each pair either kernel holds written as which
     * kernel holds which, (i, j) when j is in i's kernel only, (j, i) when
     * i is in j's only, (min, max | SPHNB_MEMBER_BOTH) when each is in the
     * other's; else every pair as (min, max). */
    int directed_member;
} sphnb_search_input;

/* The second index of a kernel pair in both kernels (directed_member). */
#define SPHNB_MEMBER_BOTH 0x80000000u

/* The set that particle i belongs to. */
static inline int sphnb__set_of(const sphnb_search_input *in, size_t i)
{
    int lo = 0, hi = in->set_count - 1;
    while (lo < hi) {
        int mid = (lo + hi + 1) / 2;
        if (in->set_offset[mid] <= i)
            lo = mid;
        else
            hi = mid - 1;
    }
    return lo;
}

/* Reads coordinate `axis` of point `i` as a double (exact for both types). */
static inline double sphnb__coord(const sphnb_search_input *in, size_t i, int axis)
{
    const char *p;
    sphnb_scalar type;
    if (in->set_count > 1) {
        const sphnb_set_input *set = &in->sets[sphnb__set_of(in, i)];
        p = set->data + (i - in->set_offset[set - in->sets]) * set->stride;
        type = set->type;
    } else {
        p = in->data + i * in->stride;
        type = in->type;
    }
    if (type == SPHNB_FLOAT32) return (double)((const float *)p)[axis];
    return ((const double *)p)[axis];
}

/* Asks for particle i's position ahead of its use (a gather in another
 * order than the caller's, where each read would otherwise miss). */
static inline void sphnb__prefetch_point(const sphnb_search_input *in, size_t i)
{
    if (in->set_count > 1) {
        const sphnb_set_input *set = &in->sets[sphnb__set_of(in, i)];
        __builtin_prefetch(set->data + (i - in->set_offset[set - in->sets]) * set->stride);
    } else {
        __builtin_prefetch(in->data + i * in->stride);
    }
}

/* One axis of the periodic pair test: t = (x_i - x_j) + k L, with the shift
 * of the query's row, or on a free axis the nearest of the three images
 * (the squares and their sum are monotone in |t|, so the nearest image
 * decides whether any image is within r). */
static inline double sphnb__image_delta(double d, double shift, int free_axis, double len)
{
    if (!free_axis) return d + shift;
    double up = d + len, down = d - len, best = d;
    if ((up < 0 ? -up : up) < (best < 0 ? -best : best)) best = up;
    if ((down < 0 ? -down : down) < (best < 0 ? -best : best)) best = down;
    return best;
}

/* Smoothing length k of an array of `type` values `stride` bytes apart, as a
 * double (exact for both types). */
static inline double sphnb__h_value(const char *data, sphnb_scalar type, size_t stride, size_t k)
{
    const char *p = data + k * stride;
    return type == SPHNB_FLOAT32 ? (double)*(const float *)p : *(const double *)p;
}

/* The mask flags of particle i (both roles when no mask was given). */
static inline unsigned sphnb__mask_of(const sphnb_search_input *in, size_t i)
{
    int s = in->set_count > 1 ? sphnb__set_of(in, i) : 0;
    const uint8_t *mask = in->sets[s].mask;
    return mask ? mask[i - in->set_offset[s]] & 3u : 3u;
}

/* ---- Backend table, selected at create time like GLFW's platforms ---- */

/* Where a search's pairs go (writer.h). */
typedef struct sphnb_writer sphnb_writer;

typedef struct sphnb_backend_ops {
    sphnb_backend id;
    const char *name;
    /* Creates backend state on ctx->backend_state[id]; may fail with
     * SPHNB_ERR_BACKEND_UNAVAILABLE and a message. NULL = nothing to do
     * (state, if any, is made at the first search). */
    sphnb_status (*init)(sphnb_context *ctx);
    /* Frees backend state (sphnb_destroy). NULL = nothing to do. */
    void (*shutdown)(sphnb_context *ctx);
    /* Forgets what one search left for the next (sphnb_reset), keeping the
     * backend usable. NULL = nothing kept. */
    void (*reset)(sphnb_context *ctx);
    /* AUTO: 1 if this backend should run the search, with *reason set
     * either way; NULL = never chosen by itself (the CPU backend, which AUTO
     * falls back to). */
    int (*auto_choice)(sphnb_context *ctx, const sphnb_search_input *in, const char **reason);
    /* 1 if search() takes in->periodic itself; 0: the front end searches
     * periodic boxes on it through smoothing.c, with images of the particles
     * near the faces as more candidates (exact, decided on the CPU). */
    int periodic;
    /* Runs one search and fills the result through the writer (writer.h):
     * pairs to `out`'s sink when it has one, else into the result. It may not
     * keep pointers into `in`. */
    sphnb_status (*search)(sphnb_context *ctx, const sphnb_search_input *in, sphnb_result *res,
                           sphnb_writer *out);
} sphnb_backend_ops;

extern const sphnb_backend_ops sphnb__cpu_backend;
#if SPHNB_HAS_GLSL
extern const sphnb_backend_ops sphnb__glsl_backend;
#endif

/* ---- The context ---- */

/* Candidate rows kept between searches (sphnb_config::skin), skin.c's own. */
typedef struct sphnb_skin sphnb_skin;
/* The same for searches with smoothing lengths, smoothing.c's own. */
typedef struct sphnb_h_skin sphnb_h_skin;

#define SPHNB_ERROR_CAPACITY 512
#define SPHNB_CACHE_BLOCKS 32

struct block_header;

struct sphnb_context {
    sphnb_config config;
    int threads;                       /* resolved worker count, >= 1 */
    uint64_t output_limit;             /* resolved, bytes */
    const sphnb_backend_ops *backend;  /* what was asked for (AUTO: NULL) */
    void *backend_state[SPHNB_BACKEND_GLSL + 1]; /* by backend id, each owned by that backend */
    sphnb_result result;               /* last result; arrays below own it */
    uint32_t *counts;
    uint32_t *pairs;
    uint64_t *list_offsets;
    uint32_t *list_indices;
    size_t set_offsets[SPHNB_MAX_SETS + 1];
    double phase_seconds[SPHNB_PHASE_COUNT_OF];          /* result.phase_seconds */
    double glsl_pass_seconds[SPHNB_GLSL_PASS_COUNT_OF];  /* glsl_stats.pass_seconds */
    sphnb_glsl_stats glsl_stats;                         /* result.glsl */
    sphnb_skin *skin;                  /* NULL until a search with cfg.skin keeps rows */
    sphnb_h_skin *h_skin;              /* the same with smoothing lengths */
    char error[SPHNB_ERROR_CAPACITY];
    struct block_header *cache[SPHNB_CACHE_BLOCKS]; /* freed blocks kept for reuse */
    int cached;
    unsigned periodic_axes;            /* sphnb_set_periodic_box() */
    int strict;                        /* sphnb_set_strict() */
    const char *h_data;                /* sphnb_set_smoothing_lengths(), or NULL */
    sphnb_scalar h_type;
    size_t h_stride;
    double support;
    int definition;
    uint8_t *pair_flags;               /* result.pair_flags */
    uint8_t *pair_images;              /* result.pair_images */
    double periodic_bounds[6];
    sphnb_pair_sink_fn pair_sink;      /* sphnb_set_pair_sink(), or NULL */
    void *pair_sink_user;
};

/* ---- Allocation through the configured allocator ---- */

/* Returns NULL on failure or when `count * size` overflows size_t. Blocks
 * freed with sphnb__free() are cached in the context and reused. */
void *sphnb__alloc(sphnb_context *ctx, size_t count, size_t size);
void sphnb__free(sphnb_context *ctx, void *block);
/* The allocator's block that holds a block of sphnb__alloc() (for handing it
 * over: freeing that with the allocator frees the block). */
void *sphnb__block_of(void *data);
/* Returns every cached block to the allocator. */
void sphnb__drop_cache(sphnb_context *ctx);

/* Allocates or fails with SPHNB_ERR_OUT_OF_MEMORY naming `what`. */
sphnb_status sphnb__alloc_or_fail(sphnb_context *ctx, void **out, size_t count,
                                  size_t size, const char *what);
#define SPHNB_ALLOC(ctx, ptr, count, what)                                      \
    sphnb__alloc_or_fail((ctx), (void **)&(ptr), (count), sizeof(*(ptr)), (what))

/* Frees the arrays of the last result. */
void sphnb__release_result(sphnb_context *ctx);
/* The same for a failed search, keeping its message; returns `st`. */
sphnb_status sphnb__release_failed(sphnb_context *ctx, sphnb_status st);

/* Checks that `items` of `item_size` bytes fit the output limit (writer.c;
 * a search's output goes through sphnb__writer_check instead). */
sphnb_status sphnb__check_output_size(sphnb_context *ctx, uint64_t items, size_t item_size,
                                      const char *what);

/* Checks one position array (`name` is "positions" or "sets[1].positions"
 * in the messages) and fills `out` but its mask (context.c). */
sphnb_status sphnb__check_positions(sphnb_context *ctx, const sphnb_positions *pos,
                                    const char *name, sphnb_set_input *out);
/* Checks a search's result pointer, `what` and radius (context.c). */
sphnb_status sphnb__check_request(sphnb_context *ctx, double radius, unsigned what,
                                  const sphnb_result **result);

/* Runs the backend on a validated input (or, when the bounding box is
 * within r, fills every pair without one); sets *ops and *reason. */
sphnb_status sphnb__backend_search(sphnb_context *ctx, sphnb_search_input *in, sphnb_result *res,
                                   sphnb_writer *out, const sphnb_backend_ops **ops,
                                   const char **reason);

/* sphnb_config::skin (skin.c): validates `in`, then answers it from the kept
 * rows or keeps new ones; *handled 0 (with SPHNB_OK) when the search should
 * run without a skin (radius out of range, wider rows too large). */
sphnb_status sphnb__skin_search(sphnb_context *ctx, sphnb_search_input *in, sphnb_result *res,
                                sphnb_writer *out, const sphnb_backend_ops **ops,
                                const char **reason, int *handled);
/* Frees the kept rows. */
void sphnb__skin_release(sphnb_context *ctx);
/* smoothing.c's kept pairs (ctx->h_skin), freed; sphnb__skin_release calls it. */
void sphnb__h_skin_release(sphnb_context *ctx);

/* Smoothing lengths, SPHNB_PAIR_FLAGS or SPHNB_PAIR_IMAGES (smoothing.c): validates `in`, then
 * finds the candidates of each level of R through the backends and decides
 * them exactly; fills the result through `out`. *handled 0 (with SPHNB_OK):
 * every R is the same and the output does not tell directions apart, so
 * `in` became a plain fixed-radius search for the caller to run. */
sphnb_status sphnb__smoothing_search(sphnb_context *ctx, sphnb_search_input *in,
                                     sphnb_result *res, sphnb_writer *out,
                                     const sphnb_backend_ops **ops, const char **reason,
                                     int *handled);

/* Calls the progress callback; returns SPHNB_ERR_ABORTED if it asks to stop. */
sphnb_status sphnb__progress(sphnb_context *ctx, sphnb_phase phase, double fraction);

/* Monotonic wall clock in seconds. */
double sphnb__now(void);

/* Validates positions and radius, fills in->lo / in->hi (validate.c). */
sphnb_status sphnb__validate(sphnb_context *ctx, sphnb_search_input *in);

/* ---- Threads (parallel.c) ---- */

/* Runs fn(arg, t, threads) for t = 0 .. threads-1, t = 0 on the calling
 * thread, and waits for all (*threads is clamped to 1 .. 1024 first). A
 * share whose thread cannot be started runs on the calling thread. Work must
 * be split by `t` and the count, never by timing, so results stay
 * deterministic. */
void sphnb__parallel(int *threads, void (*fn)(void *arg, int t, int threads), void *arg);

/* Splits [0, n) into `parts` near-equal ranges; range `k` is [*b, *e). */
static inline void sphnb__split(size_t n, int parts, int k, size_t *b, size_t *e)
{
    *b = (size_t)((unsigned long long)n * (unsigned)k / (unsigned)parts);
    *e = (size_t)((unsigned long long)n * (unsigned)(k + 1) / (unsigned)parts);
}

/* First index k in the ascending keys[0..n) with keys[k] >= key (n if none). */
static inline size_t sphnb__lower_bound_u64(const uint64_t *keys, size_t n, uint64_t key)
{
    size_t lo = 0, hi = n;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (keys[mid] < key)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* ---- Nested levels (cpu_nested.c) ---- */

/* cpu_nested.c: counts per direction for per-particle kernel radii R
 * (in's numbering; in->definition, in->strict), every level in one sort:
 * counts by index, *pairs the pairs either end counts, the phases' seconds
 * added to phase[], *cell_size the edge of the coarsest level's cells. _applies: whether the frame suits it (no periodic box,
 * no roles, R over at least a factor 2, the largest R's cells at most 2^20
 * an axis). */
int sphnb__cpu_nested_applies(const sphnb_search_input *in, double Rmax, double Rmin);
sphnb_status sphnb__cpu_nested_counts(sphnb_context *ctx, const sphnb_search_input *in,
                                      const double *R, double Rmax, double Rmin,
                                      uint32_t *counts, uint64_t *pairs, double *phase,
                                      double *cell_size);

/* ---- Radix sort (radix_sort.c) ---- */

/* Stable LSD radix sort of `n` (key, value) pairs by the low `key_bits` bits
 * of key, using scratch arrays of the same size. The sorted data ends in
 * keys / values (swapped with the scratch pointers when needed). */
void sphnb__radix_sort(uint64_t **keys, uint32_t **values, uint64_t **scratch_keys,
                       uint32_t **scratch_values, size_t n, int key_bits, int threads);

/* ---- Canonical output (output.c) ---- */

/* Given per-particle neighbour counts, fills res->counts / max / mean /
 * pair_count from `counts` (which the result then owns if asked for). */
sphnb_status sphnb__finish_counts(sphnb_context *ctx, sphnb_result *res, uint32_t *counts,
                                  unsigned what);

/* 1 when the bounding box alone proves every pair is within r (r*r
 * overflowing included): the answer is known without a search. */
int sphnb__all_pairs_within(const sphnb_search_input *in);
/* Fills the result of such a search: every particle neighbours every other. */
sphnb_status sphnb__all_pairs_result(sphnb_context *ctx, const sphnb_search_input *in,
                                     sphnb_result *res, sphnb_writer *out);

/* offsets[i] = counts[0] + ... + counts[i - 1] for i = 0 .. n (n + 1
 * offsets); returns the total. */
uint64_t sphnb__prefix_sum(const uint32_t *counts, size_t n, uint64_t *offsets);
/* The same in place: v[0..n) counts become offsets v[0..n] (v holds n + 1). */
uint64_t sphnb__prefix_sum_in_place(uint64_t *v, size_t n);

/* Sorts v[0..m) ascending; `scratch` holds m values. Fast on short arrays
 * and on arrays made of a few ascending runs. */
void sphnb__sort_u32(uint32_t *v, size_t m, uint32_t *scratch);
/* Sorts v[0..m) ascending by a sorting network where AVX2 runs and m <=
 * SPHNB_SORT_SMALL_MAX (sort_small.c); returns 0, v untouched, otherwise. */
#define SPHNB_SORT_SMALL_MAX 64
int sphnb__sort_small_u32(uint32_t *v, size_t m);
/* Sorts v[0..m) ascending (smoothing.c; short rows by insertion). */
void sphnb__sort_u64(uint64_t *v, size_t m);

/* The result's array pointers for the outputs `what` asked for, from the
 * context's arrays (NULL for the others). */
static inline void sphnb__show_outputs(sphnb_context *ctx, sphnb_result *res, unsigned what)
{
    res->counts = (what & SPHNB_COUNTS) ? ctx->counts : NULL;
    res->pairs = (what & SPHNB_PAIRS) ? ctx->pairs : NULL;
    res->list_offsets = (what & SPHNB_LISTS) ? ctx->list_offsets : NULL;
    res->list_indices = (what & SPHNB_LISTS) ? ctx->list_indices : NULL;
    res->pair_flags = (what & SPHNB_PAIR_FLAGS) ? ctx->pair_flags : NULL;
    res->pair_images = (what & SPHNB_PAIR_IMAGES) ? ctx->pair_images : NULL;
}

#endif /* SPHNB_INTERNAL_H */
