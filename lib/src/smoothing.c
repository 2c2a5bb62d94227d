/*
 * Per-particle smoothing lengths (sphnb_set_smoothing_lengths()) and pair
 * flags (SPHNB_PAIR_FLAGS): a layer around any backend, like the skin. The
 * backends search one radius, with each particle's R as a filter; this
 * layer asks them for the candidates of each level of R and decides every
 * candidate exactly (counts alone the CPU kernels count exactly themselves).
 *
 * Phases:
 *   1. radii  - h checked (the first bad one named), R_i = K * h_i and
 *               R_i * R_i in double (strict: the double below it); level a
 *               holds the R in (Rmax 1.6^-(a+1), Rmax 1.6^-a], the last
 *               level everything below;
 *   2. order  - particles ordered by level (level 0, the largest R, first),
 *               along a Morton curve within a level (so that a level's
 *               candidates, found cell by cell, touch nearby memory),
 *               positions gathered in that order as doubles (exact),
 *               with the boxes of each level and of each run of PRUNE_RUN
 *               slots (3b tests the runs' boxes, found once); every R in
 *               one level: the caller's order, no keys and no sort, and
 *               where the CPU kernels decide the output themselves (one
 *               point set, no skin) no slots either: the search reads the
 *               caller's positions and the radii;
 *   3. find   - for each level a, from the largest R: one fixed-radius
 *               search at the level's largest R over the particles of levels
 *               a, a + 1, ... (the finer ones in reach, 3b) as two sets,
 *               level a and the rest, with the rest against itself off, and
 *               each particle's R (in->candidate_R: the CPU's kernels then
 *               report only the pairs within the larger R of their ends, in
 *               float with the band, a superset of those any definition
 *               relates); its pairs go to our own sink, which
 *               re-decides them in blocks, in parallel (both kernels, the
 *               mean, the caller's roles) and keeps those the definition
 *               relates in some direction, each with 4 bits: j in i's
 *               kernel, i in j's (the pair flags) and whether i counts j and
 *               j counts i under the definition. Counts alone with no roles
 *               of the caller's: the CPU backend counts per direction
 *               itself (in->directed_r2, each particle's exact bound, or
 *               for the mean its R and the pair's bound M^2 made in the
 *               kernels; the band re-decided there) and no pair leaves the
 *               walk; symmetric and mean pairs and lists (exact_pairs)
 *               likewise, its kernels then writing exactly the pairs the
 *               definition relates, which are kept as they come (result
 *               indices, in chunks), not re-decided; gather and scatter
 *               pairs and lists, and pair flags (member_pairs), too, the
 *               kernels writing which kernel holds which of each pair;
 *   4. write  - counts from the bits (or the levels' own counts); exact
 *               pairs in the order found as the result's array (the one
 *               chunk handed over, or the chunks copied into one), or, to
 *               a pair sink, each block as the levels find it (none kept:
 *               the CLI's pairs file); exact
 *               unordered pairs sorted, without lists, written into the
 *               result's array as rows by their lower index, each row's
 *               thread filling and sorting it (write_exact_rows); pair
 *               flags in the order found from the kernels' pairs, each
 *               thread its share (write_member_order); exact
 *               pairs sorted, as lists or ordered, from lists as long as
 *               the kernels' counts, each filled and sorted by the thread
 *               of its particle (write_exact_lists), with flags through
 *               the rows below; unordered
 *               pairs and flags without SPHNB_SORTED in the order they were
 *               kept; otherwise the kept pairs as rows by their lower index,
 *               each row sorted (a pair found twice, through images, once),
 *               and pairs (unordered, or ordered for the directed
 *               definitions), flags and lists from the rows in the canonical
 *               order, through the writer.
 *
 * Counts alone that the CPU kernels count per direction (no roles, no
 * periodic box), with R spread a factor 2 or more, skip phases 2 and 3:
 * cpu_nested.c sorts every particle once into nested levels of cells and
 * queries the cells of each particle's own level across the finer levels,
 * counting into one row by index (1.2-1.3x faster on the 1M blobs than
 * the level searches, which grid the finer particles in reach again).
 *
 * The skin (sphnb_config::skin = s > 0; not through images): a search that
 * keeps runs phase 3 with every R times 1 + s and the symmetric definition,
 * and keeps those pairs (ctx->h_skin, with point sets or masks those active
 * in some direction) with the positions, the widened R and the roles; then,
 * like every later search they cover, it decides the kept pairs under the
 * search's own definition and radii instead of running phase 3 (counts the
 * CPU kernels count per direction excepted: a fresh search is faster). They
 * cover a search when each particle's R now plus twice the largest
 * displacement D (by the nearest image in a box) is below its widened R
 * then, and the roles are the same: a pair the definition relates now has
 * d_now <= max(R_i, R_j) now, so d_then <= d_now + 2 D < (1 + s) max R then,
 * the kept pairs' own bound (the mean is at most the larger R).
 *
 * Periodic boxes on a backend that does not search them (GLSL; its ops'
 * `periodic` is 0, in->periodic_images): also for a fixed radius, each
 * level's search gets, as more candidates of its second set, the images
 * x + k L of the particles within its radius of a face (k = -1, 0, 1 per
 * periodic axis, not all 0), each standing for its particle. A pair across
 * a face is then a pair of a particle and an image, and the re-decision,
 * which reads the particles' own coordinates, takes the nearest image
 * exactly as the CPU backend does (sphnb__image_delta).
 *
 * Why it is exact: a pair (i, j) the definition relates has d <= R_i or
 * d <= R_j (the mean M = 0.5 (R_i + R_j) is at most the larger R, also in
 * floating point), so d <= max R. With i in the coarser level a, that max is
 * at most level a's largest R, the radius of level a's search, which finds
 * every pair within it exactly (the same d2 in double, and fl(R^2) is
 * monotone in R). Each pair is found by the search of its coarser end only:
 * the rest's pairs among themselves are off there.
 * Why it is fast: a level's search tests the pairs within its own largest R,
 * at most 1.6 times (in 3-D 4.1 times the volume) the R of its particles, not
 * the pairs within the largest R of the whole frame, and only the finer
 * particles in reach of the level join it; a frame with one h level costs
 * one search. What it still costs over a fixed radius (3x on 1M blobs,
 * BENCHMARKS.md): cells of the level's largest R, and the finer particles
 * gridded again by every coarser level that reaches them.
 */
#include "writer.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Levels of R (see LEVEL_RATIO). */
#define MAX_LEVELS 32
/* Candidate pairs re-decided together (one parallel pass a block). */
#define BLOCK_PAIRS ((size_t)1 << 20)

/* The image of a pair with k = 0 on every axis (k + 1 in two bits an axis:
 * the byte of result->pair_images). */
#define IMAGE_NONE 0x15u

/* The bits kept with a pair (i, j), i < j. */
#define BIT_I_COUNTS_J 4u
#define BIT_J_COUNTS_I 8u

typedef struct kept_pairs {
    uint32_t *ij;  /* [2 * count] i < j, result numbering */
    uint16_t *bits; /* [count] SPHNB_PAIR_* | BIT_*_COUNTS_*, the image << 8 */
    uint64_t count, capacity;
} kept_pairs;

/* Exact pairs (no bits) in chunks of growing size: nothing is copied while
 * they come, and once at the end (none with one chunk). */
#define MAX_CHUNKS 48
typedef struct pair_chunks {
    uint32_t *ij[MAX_CHUNKS];
    uint64_t count[MAX_CHUNKS], capacity[MAX_CHUNKS];
    int chunks;
    uint64_t total;
} pair_chunks;

typedef struct slot_data {
    double x, y, z;       /* the caller's position, exact */
    double R, R2;         /* kernel radius, its square (strict: the double below) */
    uint32_t index;       /* result index */
    uint32_t qmask, cbit; /* roles (point sets / masks) */
    uint32_t pad;
} slot_data;

typedef struct layer {
    sphnb_context *ctx;
    const sphnb_search_input *in;
    size_t n;
    int definition; /* SPHNB_DEFINITION_*; FIXED for pair flags at radius r */
    int strict;
    /* per level slot (phase 2), what the re-decision reads of a particle in
     * one place: a candidate pair costs two cache lines, not eight */
    slot_data *slot;
    /* one point set whose counts or pairs the CPU kernels decide
     * themselves, no skin: with one level no slots are made (slot k is
     * particle k, its R is slotless_R[k]) */
    int slotless_ok;
    const double *slotless_R;
    int filtered;
    size_t level_start[MAX_LEVELS + 1];
    int caller_order; /* one level: slot k is particle k (order_by_level) */
    double level_cap[MAX_LEVELS]; /* largest R of each level */
    double reach_lo[MAX_LEVELS][3], reach_hi[MAX_LEVELS][3]; /* box of levels a, a + 1, ... */
    double level_box[MAX_LEVELS][6]; /* box of level a alone: lo x, y, z, hi x, y, z */
    double (*run_box)[6]; /* [runs] box of slots PRUNE_RUN r .. PRUNE_RUN (r + 1) - 1 */
    unsigned periodic;
    double box_len[3];
    int images; /* periodic, searched through images (in->periodic_images) */
    int threads;
    /* phase 3: this level's slot of sub-search particle 0, the candidate
     * block, and what was kept */
    size_t base;
    const uint32_t *sub_slot; /* or, when the finer particles were pruned, its map */
    uint32_t *block;
    uint16_t *block_bits;
    size_t block_count;
    uint64_t thread_kept[1024];
    kept_pairs kept;
    pair_chunks exact_kept; /* L->exact */
    /* counts alone: nothing kept, each thread counts into its own row of
     * thread_counts ([count_rows][n], by level slot), summed at the end:
     * one row a thread where the layer re-decides the counts, else the
     * one row the levels' counts are added to */
    int counts_only;
    /* symmetric or mean pairs and lists (exact_pairs): the CPU kernels
     * decide them exactly and count them, the layer keeps them as they
     * come in exact_kept (no re-decision, no bits) */
    int exact;
    /* gather and scatter pairs and lists, and pair flags (member_pairs):
     * exact too, the kernels writing which kernel holds which
     * (in->directed_member), kept with the bits they make (exact_to_kept) */
    int member;
    const uint32_t *sub_index; /* its result index, per sub-search particle */
    /* exact pairs in the order found, no lists, a pair sink: each block of
     * pairs goes to the caller's sink as it comes (mapped in place), and
     * none is kept */
    int stream;
    sphnb_writer *out;
    uint32_t *thread_counts;
    int count_rows;
    int directed;     /* some level was counted per direction by the CPU backend */
    uint64_t related; /* pairs the definition relates, kept or not */
    /* the phases summed over the levels' searches (each backend search
     * times its own): grid with each level's prune and gather, sort,
     * count, emit with the layer's writing of the output */
    double phase_sum[SPHNB_PHASE_COUNT_OF];
    sphnb_status status;
} layer;

/* ---- 1. radii ---- */

static double strict_bound(double b, int strict) { return strict ? nextafter(b, -INFINITY) : b; }

/* The name of particle i in messages: "h[17]" or "sets[1] particle 17". */
static void particle_name(const sphnb_search_input *in, size_t i, char *name, size_t size)
{
    if (in->set_count > 1) {
        int s = sphnb__set_of(in, i);
        snprintf(name, size, "sets[%d] h[%zu]", s, i - in->set_offset[s]);
    } else {
        snprintf(name, size, "h[%zu]", i);
    }
}

/* R_i = K h_i for each thread's share, with its largest R and its first
 * bad h (the whole search then names the first of all). */
typedef struct radii_job {
    const layer *L;
    double *R;
    double largest[1024], smallest[1024];
    size_t first_bad[1024]; /* SIZE_MAX: none */
} radii_job;

static void radii_share(void *arg, int t, int threads)
{
    radii_job *job = arg;
    const sphnb_search_input *in = job->L->in;
    size_t b, e;
    sphnb__split(job->L->n, threads, t, &b, &e);
    double largest = 0.0, smallest = INFINITY;
    job->first_bad[t] = SIZE_MAX;
    for (size_t i = b; i < e; i++) {
        double r = in->radius;
        if (in->h_data) {
            const double h = sphnb__h_value(in->h_data, in->h_type, in->h_stride, i);
            r = in->support * h;
            if (!(h > 0.0) || !isfinite(h) || !isfinite(r)) {
                job->first_bad[t] = i;
                break;
            }
        }
        job->R[i] = r;
        largest = r > largest ? r : largest;
        smallest = r < smallest ? r : smallest;
    }
    job->largest[t] = largest;
    job->smallest[t] = smallest;
}

static sphnb_status make_radii(layer *L, double *R, double *Rmax, double *Rmin)
{
    const sphnb_search_input *in = L->in;
    radii_job *job;
    FORWARD_IF_ERROR(SPHNB_ALLOC(L->ctx, job, 1, "kernel radii"));
    job->L = L;
    job->R = R;
    int threads = L->n < 65536 ? 1 : L->threads;
    sphnb__parallel(&threads, radii_share, job);
    double largest = 0.0, smallest = INFINITY;
    size_t bad = SIZE_MAX;
    for (int t = 0; t < threads; t++) {
        largest = job->largest[t] > largest ? job->largest[t] : largest;
        smallest = job->smallest[t] < smallest ? job->smallest[t] : smallest;
        bad = job->first_bad[t] < bad ? job->first_bad[t] : bad;
    }
    sphnb__free(L->ctx, job);
    if (bad != SIZE_MAX) {
        const double h = sphnb__h_value(in->h_data, in->h_type, in->h_stride, bad);
        char name[64];
        particle_name(in, bad, name, sizeof name);
        if (isfinite(h) && h > 0.0)
            return sphnb__fail(L->ctx, SPHNB_ERR_INVALID_RADIUS,
                               "%s = %.17g times the support %.17g overflows a double", name, h,
                               in->support);
        return sphnb__fail(L->ctx, SPHNB_ERR_INVALID_RADIUS,
                           "%s is %.17g; a smoothing length must be finite and > 0", name, h);
    }
    *Rmax = largest;
    *Rmin = smallest;
    return SPHNB_OK;
}

/* Level a holds the R in (bound[a + 1], bound[a]]: any decreasing bounds
 * keep the search exact (each level's radius is its own largest R); the
 * ratio trades candidates (up to ratio^3 the neighbours) for searches. On
 * 200k clustered particles with h from the 32nd neighbour (230x), callgrind
 * counted 3.57 / 2.99 / 3.11 / 3.73 G instructions for ratios 2 / 1.6 /
 * 1.41 / 1.26. */
#define LEVEL_RATIO 1.6

static void level_bounds(double Rmax, double *bound)
{
    bound[0] = Rmax;
    for (int a = 1; a <= MAX_LEVELS; a++) bound[a] = bound[a - 1] / LEVEL_RATIO;
}

static int level_of(double r, const double *bound)
{
    int a = 0;
    while (a < MAX_LEVELS - 1 && r <= bound[a + 1]) a++;
    return a;
}

/* ---- 2. order ---- */

/* Slots boxed together, for the prune of 3b (run_box): a run's box is
 * found once, in the order, whatever level's search tests it. */
#define PRUNE_RUN 32

static void empty_box(double *box)
{
    for (int c = 0; c < 3; c++) {
        box[c] = INFINITY;
        box[3 + c] = -INFINITY;
    }
}

static void grow_box(double *box, const double *x)
{
    for (int c = 0; c < 3; c++) {
        box[c] = x[c] < box[c] ? x[c] : box[c];
        box[3 + c] = x[c] > box[3 + c] ? x[c] : box[3 + c];
    }
}

static void merge_box(double *box, const double *more)
{
    for (int c = 0; c < 3; c++) {
        box[c] = more[c] < box[c] ? more[c] : box[c];
        box[3 + c] = more[3 + c] > box[3 + c] ? more[3 + c] : box[3 + c];
    }
}

/* The order within a level is for locality only: 1024 steps an axis
 * (whole-frame extent / 1024, about the smallest R of a 1M frame) in 30
 * bits, so that the radix sort of level and key takes 4 passes, not 6. */
#define MORTON_AXIS_BITS 10
#define MORTON_BITS (3 * MORTON_AXIS_BITS)
#define MORTON_MAX ((1u << MORTON_AXIS_BITS) - 1u)

/* v's 10 bits spread to every third bit. */
static inline uint64_t spread3(uint32_t v)
{
    uint64_t x = v & 0x3FFu;
    x = (x | x << 16) & 0x030000FFull;
    x = (x | x << 8) & 0x0300F00Full;
    x = (x | x << 4) & 0x030C30C3ull;
    x = (x | x << 2) & 0x09249249ull;
    return x;
}

/* The axes interleaved, x lowest. */
static inline uint64_t morton(uint32_t x, uint32_t y, uint32_t z)
{
    return spread3(x) | spread3(y) << 1 | spread3(z) << 2;
}

/* The per-particle steps of the order, in parallel: keys (level, Morton)
 * with each thread's level counts and caps, then the slots filled. */
typedef struct order_job {
    layer *L;
    const double *R;
    const double *bound, *scale;
    uint64_t *key;
    uint32_t *order;
    size_t count[1024][MAX_LEVELS];
    double cap[1024][MAX_LEVELS];
    double box[1024][MAX_LEVELS][6]; /* each thread's share of the level boxes */
} order_job;

static void level_keys(void *arg, int t, int threads)
{
    order_job *job = arg;
    const sphnb_search_input *in = job->L->in;
    size_t b, e;
    sphnb__split(job->L->n, threads, t, &b, &e);
    size_t *count = job->count[t];
    double *cap = job->cap[t];
    for (int a = 0; a < MAX_LEVELS; a++) {
        count[a] = 0;
        cap[a] = 0.0;
    }
    for (size_t i = b; i < e; i++) {
        const double r = job->R[i];
        int a = level_of(r, job->bound);
        count[a]++;
        if (r > cap[a]) cap[a] = r;
        uint32_t q[3];
        for (int k = 0; k < 3; k++) {
            double v = (sphnb__coord(in, i, k) - in->lo[k]) * job->scale[k];
            q[k] = v >= 0.0 && v <= (double)MORTON_MAX ? (uint32_t)v : (v > 0.0 ? MORTON_MAX : 0u);
        }
        job->key[i] = (uint64_t)a << MORTON_BITS | morton(q[0], q[1], q[2]);
        job->order[i] = (uint32_t)i;
    }
}

/* Slot k of the order: particle order[k]'s position, R and roles. */
static inline void fill_slot(const order_job *job, size_t k)
{
    const layer *L = job->L;
    const sphnb_search_input *in = L->in;
    const size_t i = job->order[k];
    slot_data *d = &L->slot[k];
    d->x = sphnb__coord(in, i, 0);
    d->y = sphnb__coord(in, i, 1);
    d->z = sphnb__coord(in, i, 2);
    d->R = job->R[i];
    d->R2 = strict_bound(job->R[i] * job->R[i], L->strict);
    d->index = (uint32_t)i;
    d->qmask = d->cbit = d->pad = 0;
    if (in->filtered) {
        int s = sphnb__set_of(in, i);
        unsigned m = sphnb__mask_of(in, i);
        d->qmask = (m & SPHNB_MASK_QUERY) ? in->active_row[s] : 0u;
        d->cbit = (m & SPHNB_MASK_CANDIDATE) ? 1u << s : 0u;
    }
}

/* Slots ahead whose particle is asked for (sphnb__prefetch_point). */
#define PREFETCH_AHEAD 16

/* The slots, in whole runs a thread, with the runs' and the levels' boxes. */
static void fill_slots(void *arg, int t, int threads)
{
    order_job *job = arg;
    layer *L = job->L;
    size_t r_from, r_to;
    sphnb__split((L->n + PRUNE_RUN - 1) / PRUNE_RUN, threads, t, &r_from, &r_to);
    double(*level_box)[6] = job->box[t];
    for (int a = 0; a < MAX_LEVELS; a++) empty_box(level_box[a]);
    int a = 0;
    for (size_t r = r_from; r < r_to; r++) {
        const size_t b = r * PRUNE_RUN, e = b + PRUNE_RUN < L->n ? b + PRUNE_RUN : L->n;
        double *run_box = L->run_box[r];
        empty_box(run_box);
        for (size_t k = b; k < e; k++) {
            if (k + PREFETCH_AHEAD < L->n) { /* the order's reads are scattered */
                const size_t ahead = job->order[k + PREFETCH_AHEAD];
                sphnb__prefetch_point(L->in, ahead);
                __builtin_prefetch(job->R + ahead);
            }
            fill_slot(job, k);
            while (k >= L->level_start[a + 1]) a++;
            grow_box(run_box, &L->slot[k].x);
            grow_box(level_box[a], &L->slot[k].x);
        }
    }
}

static sphnb_status order_by_level(layer *L, const double *R, double Rmax, double Rmin)
{
    sphnb_context *ctx = L->ctx;
    const sphnb_search_input *in = L->in;
    const size_t n = L->n;
    uint64_t *key = NULL, *key_scratch = NULL;
    uint32_t *order = NULL, *order_scratch = NULL;
    order_job *job = NULL;
    double bound[MAX_LEVELS + 1];
    level_bounds(Rmax, bound);
    /* Every R in level 0 (R varies less than LEVEL_RATIO): one search, no
     * finer particles to prune, and the level's search sorts by cell
     * anyway, so the slots keep the caller's order (read in sequence, no
     * keys, no sort: this step cost about the fixed radius's count) */
    const int one_level = Rmin > bound[1];
    for (int a = 0; a < MAX_LEVELS; a++) L->level_cap[a] = 0.0;
    if (one_level && L->slotless_ok) {
        /* nothing reads a slot: the search reads the caller's positions
         * and the radii, and the counts come in the caller's order (on 1M
         * points the slots' fill took about a fifth of such a search) */
        L->slotless_R = R;
        L->caller_order = 1;
        L->level_cap[0] = Rmax;
        L->level_start[0] = 0;
        for (int a = 1; a <= MAX_LEVELS; a++) L->level_start[a] = n;
        for (int c = 0; c < 3; c++) {
            L->level_box[0][c] = L->reach_lo[0][c] = in->lo[c];
            L->level_box[0][3 + c] = L->reach_hi[0][c] = in->hi[c];
        }
        return SPHNB_OK;
    }
    sphnb_status st = SPHNB_ALLOC(ctx, order, n, "level order");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, job, 1, "level order");
    if (st == SPHNB_OK && !one_level) st = SPHNB_ALLOC(ctx, key, n, "level keys");
    if (st == SPHNB_OK && !one_level) st = SPHNB_ALLOC(ctx, key_scratch, n, "level keys");
    if (st == SPHNB_OK && !one_level) st = SPHNB_ALLOC(ctx, order_scratch, n, "level order");
    if (st != SPHNB_OK) {
        sphnb__free(ctx, key);
        sphnb__free(ctx, key_scratch);
        sphnb__free(ctx, order);
        sphnb__free(ctx, order_scratch);
        sphnb__free(ctx, job);
        return st;
    }
    double scale[3];
    for (int a = 0; a < 3; a++) {
        double extent = in->hi[a] - in->lo[a];
        scale[a] = extent > 0.0 && isfinite(extent) ? (double)MORTON_MAX / extent : 0.0;
    }
    job->L = L;
    job->R = R;
    job->bound = bound;
    job->scale = scale;
    job->key = key;
    job->order = order;
    int threads = n < 65536 ? 1 : L->threads;
    size_t count[MAX_LEVELS] = {0};
    L->caller_order = one_level;
    if (one_level) {
        for (size_t i = 0; i < n; i++) order[i] = (uint32_t)i;
        count[0] = n;
        L->level_cap[0] = Rmax;
    } else {
        sphnb__parallel(&threads, level_keys, job);
        for (int a = 0; a < MAX_LEVELS; a++)
            for (int t = 0; t < threads; t++) {
                count[a] += job->count[t][a];
                if (job->cap[t][a] > L->level_cap[a]) L->level_cap[a] = job->cap[t][a];
            }
        int levels_bits = 0;
        while ((1 << levels_bits) < MAX_LEVELS) levels_bits++;
        sphnb__radix_sort(&key, &order, &key_scratch, &order_scratch, n,
                          MORTON_BITS + levels_bits, L->threads);
    }
    L->level_start[0] = 0;
    for (int a = 0; a < MAX_LEVELS; a++) L->level_start[a + 1] = L->level_start[a] + count[a];
    sphnb__free(ctx, key);
    sphnb__free(ctx, key_scratch);
    sphnb__free(ctx, order_scratch);
    st = SPHNB_ALLOC(ctx, L->slot, n + 1, "particles by level");
    if (st == SPHNB_OK)
        st = SPHNB_ALLOC(ctx, L->run_box, (n + PRUNE_RUN - 1) / PRUNE_RUN + 1, "boxes of runs");
    if (st == SPHNB_OK) {
        job->order = order;
        threads = n < 65536 ? 1 : L->threads;
        sphnb__parallel(&threads, fill_slots, job);
    }
    if (st == SPHNB_OK) {
        /* each level's box, and the bounding box of each level's search:
         * levels a .. last, from the last level up */
        double reach[6];
        empty_box(reach);
        for (int a = MAX_LEVELS - 1; a >= 0; a--) {
            empty_box(L->level_box[a]);
            for (int t = 0; t < threads; t++) merge_box(L->level_box[a], job->box[t][a]);
            merge_box(reach, L->level_box[a]);
            memcpy(L->reach_lo[a], reach, sizeof L->reach_lo[a]);
            memcpy(L->reach_hi[a], reach + 3, sizeof L->reach_hi[a]);
        }
    }
    sphnb__free(ctx, order);
    sphnb__free(ctx, job);
    if (st != SPHNB_OK) return st;
    return SPHNB_OK;
}

/* ---- 3. find: the re-decision of one block of candidates ---- */

#define DECIDE_INLINE inline __attribute__((always_inline))

/* The bits of the pair of level slots p and q (index[p] < index[q]), with
 * the definition, the box and the roles as constants of each copy below. */
static DECIDE_INLINE unsigned decide(const layer *L, size_t p, size_t q, const int definition,
                                     const int periodic, const int filtered)
{
    const slot_data *sp = &L->slot[p], *sq = &L->slot[q];
    const double *a = &sp->x, *b = &sq->x;
    double t[3];
    unsigned image = IMAGE_NONE; /* k + 1 per axis, two bits each */
    for (int k = 0; k < 3; k++) {
        t[k] = a[k] - b[k];
        if (periodic && (L->periodic >> k & 1u)) {
            const double d = t[k];
            t[k] = sphnb__image_delta(d, 0.0, 1u, L->box_len[k]);
            image += (t[k] == d ? 0u : t[k] == d + L->box_len[k] ? 1u : 0u - 1u) << (2 * k);
        }
    }
    const double d2 = t[0] * t[0] + t[1] * t[1] + t[2] * t[2];
    const unsigned in_p = d2 <= sp->R2, in_q = d2 <= sq->R2;
    unsigned act_pq = 1u, act_qp = 1u;
    if (filtered) {
        act_pq = (sp->qmask & sq->cbit) != 0;
        act_qp = (sq->qmask & sp->cbit) != 0;
    }
    unsigned p_counts_q, q_counts_p;
    if (definition == SPHNB_DEFINITION_SCATTER) {
        p_counts_q = in_q;
        q_counts_p = in_p;
    } else if (definition == SPHNB_DEFINITION_SYMMETRIC) {
        p_counts_q = q_counts_p = in_p | in_q;
    } else if (definition == SPHNB_DEFINITION_MEAN) {
        const double m = 0.5 * (sp->R + sq->R);
        p_counts_q = q_counts_p = d2 <= strict_bound(m * m, L->strict);
    } else { /* gather; a fixed radius (R the same for all) */
        p_counts_q = in_p;
        q_counts_p = in_q;
    }
    return (in_p & act_pq) * SPHNB_PAIR_J_IN_I + (in_q & act_qp) * SPHNB_PAIR_I_IN_J +
           (p_counts_q & act_pq) * BIT_I_COUNTS_J + (q_counts_p & act_qp) * BIT_J_COUNTS_I +
           (image << 8);
}

/* The level slots of candidate k of the block. */
static DECIDE_INLINE void candidate_slots(const layer *L, size_t k, size_t *p, size_t *q)
{
    const uint32_t a = L->block[2 * k], b = L->block[2 * k + 1];
    if (L->sub_slot) {
        *p = L->sub_slot[a];
        *q = L->sub_slot[b];
    } else {
        *p = L->base + a;
        *q = L->base + b;
    }
}

/* Candidates b .. e of the block re-decided; what is kept is compacted to
 * the front of that share (as result indices, i < j), or only counted into
 * `counts`. Returns the number kept. */
static DECIDE_INLINE uint64_t decide_range(layer *L, size_t b, size_t e, uint32_t *counts,
                                           const int definition, const int periodic,
                                           const int filtered)
{
    uint32_t *out = L->block + 2 * b;
    uint16_t *out_bits = L->block_bits + b;
    const slot_data *slot = L->slot;
    uint64_t kept = 0;
    if (counts) { /* no images here (no pair twice), and no branch on the
                   * order of the ends or on what is kept: the bits of (q, p)
                   * mirror those of (p, q) */
        for (size_t k = b; k < e; k++) {
            size_t p, q;
            candidate_slots(L, k, &p, &q);
            const unsigned bits = decide(L, p, q, definition, periodic, filtered);
            counts[p] += (bits & BIT_I_COUNTS_J) != 0; /* by slot: nearby in memory */
            counts[q] += (bits & BIT_J_COUNTS_I) != 0;
            kept += (bits & (BIT_I_COUNTS_J | BIT_J_COUNTS_I)) != 0;
        }
        return kept;
    }
    for (size_t k = b; k < e; k++) {
        size_t p, q;
        candidate_slots(L, k, &p, &q);
        if (p == q) continue; /* a particle and its own image (L <= 2 r widened) */
        /* the lower index first, and the pair written whether kept or not
         * (out never passes the candidate read): no branch on either */
        const uint32_t ip = slot[p].index, iq = slot[q].index;
        const int swap = ip > iq;
        const size_t lo = swap ? q : p, hi = swap ? p : q;
        const unsigned bits = decide(L, lo, hi, definition, periodic, filtered);
        const unsigned keep = (bits & (BIT_I_COUNTS_J | BIT_J_COUNTS_I)) != 0;
        out[0] = swap ? iq : ip;
        out[1] = swap ? ip : iq;
        *out_bits = (uint16_t)bits;
        out += 2 * keep;
        out_bits += keep;
        kept += keep;
    }
    return kept;
}

#define DECIDE_CASE(def)                                                                     \
    case def:                                                                                \
        if (periodic && filtered) kept = decide_range(L, b, e, counts, def, 1, 1);           \
        else if (periodic) kept = decide_range(L, b, e, counts, def, 1, 0);                  \
        else if (filtered) kept = decide_range(L, b, e, counts, def, 0, 1);                  \
        else kept = decide_range(L, b, e, counts, def, 0, 0);                                \
        break;

/* Exact pairs (L->exact): thread t's share of the block as result
 * indices, i < j, into the last chunk after its pairs so far. */
static void map_block(void *arg, int t, int threads)
{
    layer *L = arg;
    size_t b, e;
    sphnb__split(L->block_count, threads, t, &b, &e);
    const uint32_t *index = L->sub_index, *block = L->block;
    const pair_chunks *c = &L->exact_kept;
    /* streamed: in place (pair k read, then written, by this thread) */
    uint32_t *out = L->stream ? L->block + 2 * b
                              : c->ij[c->chunks - 1] + 2 * (c->count[c->chunks - 1] + b);
    if (L->member) { /* (holder, held) kept as it is; both ways: (min, max | BOTH) */
        for (size_t k = b; k < e; k++) {
            const uint32_t second = block[2 * k + 1], both = second & SPHNB_MEMBER_BOTH;
            uint32_t i = index[block[2 * k]], j = index[second & ~SPHNB_MEMBER_BOTH];
            if (both && i > j) {
                const uint32_t swap = i;
                i = j;
                j = swap;
            }
            out[2 * (k - b)] = i;
            out[2 * (k - b) + 1] = j | both;
        }
        return;
    }
    for (size_t k = b; k < e; k++) {
        const uint32_t i = index[block[2 * k]], j = index[block[2 * k + 1]];
        out[2 * (k - b)] = i < j ? i : j;
        out[2 * (k - b) + 1] = i < j ? j : i;
    }
}

/* Thread t re-decides its share of the block. */
static void decide_block(void *arg, int t, int threads)
{
    layer *L = arg;
    size_t b, e;
    sphnb__split(L->block_count, threads, t, &b, &e);
    uint32_t *counts = L->counts_only ? L->thread_counts + (size_t)t * L->n : NULL;
    const int periodic = L->periodic != 0, filtered = L->filtered;
    uint64_t kept = 0;
    switch (L->definition) {
        DECIDE_CASE(SPHNB_DEFINITION_GATHER)
        DECIDE_CASE(SPHNB_DEFINITION_SCATTER)
        DECIDE_CASE(SPHNB_DEFINITION_SYMMETRIC)
        DECIDE_CASE(SPHNB_DEFINITION_MEAN)
    default: /* SPHNB_DEFINITION_FIXED: pair flags at one radius, as gather */
        kept = decide_range(L, b, e, counts, SPHNB_DEFINITION_GATHER, periodic, filtered);
        break;
    }
    L->thread_kept[t] = kept;
}

static sphnb_status keep_more(layer *L, uint64_t more)
{
    kept_pairs *k = &L->kept;
    if (k->count + more <= k->capacity) return SPHNB_OK;
    uint64_t want = 2 * k->capacity + more + 4096; /* few copies of a large keep */
    FORWARD_IF_ERROR(sphnb__check_output_size(L->ctx, want, 2 * sizeof(uint32_t) + 1,
                                              "the pairs of a search with smoothing lengths"));
    uint32_t *ij = sphnb__alloc(L->ctx, 2 * (size_t)want, sizeof *ij);
    uint16_t *bits = sphnb__alloc(L->ctx, (size_t)want, sizeof *bits);
    if (!ij || !bits) {
        sphnb__free(L->ctx, ij);
        sphnb__free(L->ctx, bits);
        return sphnb__fail(L->ctx, SPHNB_ERR_OUT_OF_MEMORY,
                           "out of memory for %llu pairs (smoothing lengths)",
                           (unsigned long long)want);
    }
    if (k->count) {
        memcpy(ij, k->ij, 2 * k->count * sizeof *ij);
        memcpy(bits, k->bits, k->count * sizeof *bits);
    }
    sphnb__free(L->ctx, k->ij);
    sphnb__free(L->ctx, k->bits);
    k->ij = ij;
    k->bits = bits;
    k->capacity = want;
    return SPHNB_OK;
}

/* Room for `more` exact pairs in the last chunk, or a new chunk, twice
 * the last one's size (the first: 32 pairs a particle, below). */
static sphnb_status chunk_room(layer *L, uint64_t more)
{
    pair_chunks *c = &L->exact_kept;
    const int last = c->chunks - 1;
    if (c->chunks && c->count[last] + more <= c->capacity[last]) return SPHNB_OK;
    FORWARD_IF_ERROR(sphnb__check_output_size(L->ctx, c->total + more, 2 * sizeof(uint32_t),
                                              "the pairs of a search with smoothing lengths"));
    RETURN_ERROR_IF(c->chunks == MAX_CHUNKS, L->ctx, SPHNB_ERR_OUT_OF_MEMORY,
                    "out of memory for %llu pairs (smoothing lengths)",
                    (unsigned long long)(c->total + more));
    /* no more than the output limit lets the rest be (the check above) */
    const uint64_t allowed = (uint64_t)(L->ctx->output_limit / (2 * sizeof(uint32_t))) - c->total;
    /* the first: 32 pairs a particle (SPH frames relate 15 - 35), address
     * space more than memory (pages are touched as pairs come), so that
     * the one chunk is most often the result's array itself */
    uint64_t want = c->chunks ? 2 * c->capacity[last] : 32 * (uint64_t)L->n;
    want = want > allowed ? allowed : want;
    want = want < more ? more : want;
    c->ij[c->chunks] = sphnb__alloc(L->ctx, 2 * (size_t)want, sizeof(uint32_t));
    if (!c->ij[c->chunks] && want > more) { /* no room for the growth: what is needed */
        want = more;
        c->ij[c->chunks] = sphnb__alloc(L->ctx, 2 * (size_t)want, sizeof(uint32_t));
    }
    RETURN_ERROR_IF(!c->ij[c->chunks], L->ctx, SPHNB_ERR_OUT_OF_MEMORY,
                    "out of memory for %llu pairs (smoothing lengths)",
                    (unsigned long long)(c->total + more));
    c->count[c->chunks] = 0;
    c->capacity[c->chunks] = want;
    c->chunks++;
    return SPHNB_OK;
}

static sphnb_status flush_block(layer *L)
{
    if (!L->block_count) return SPHNB_OK;
    if (L->exact) { /* every pair kept: mapped straight into the keep, or streamed */
        if (!L->stream) FORWARD_IF_ERROR(chunk_room(L, L->block_count));
        int threads = L->block_count >= 65536 ? L->threads : 1;
        sphnb__parallel(&threads, map_block, L);
        if (L->stream)
            FORWARD_IF_ERROR(sphnb__writer_sink(L->ctx, L->out, L->block, L->block_count));
        else
            L->exact_kept.count[L->exact_kept.chunks - 1] += L->block_count;
        L->exact_kept.total += L->block_count;
        L->block_count = 0;
        return SPHNB_OK;
    }
    /* counts alone: always every thread, each into its own row */
    int threads = L->block_count >= 65536 || L->counts_only ? L->threads : 1;
    sphnb__parallel(&threads, decide_block, L);
    uint64_t total = 0;
    for (int t = 0; t < threads; t++) total += L->thread_kept[t];
    L->related += total;
    if (L->counts_only) {
        L->block_count = 0;
        return SPHNB_OK;
    }
    FORWARD_IF_ERROR(keep_more(L, total));
    for (int t = 0; t < threads; t++) {
        size_t b, e;
        sphnb__split(L->block_count, threads, t, &b, &e);
        uint64_t m = L->thread_kept[t];
        if (!m) continue; /* nothing kept may mean no array yet */
        memcpy(L->kept.ij + 2 * L->kept.count, L->block + 2 * b, 2 * m * sizeof(uint32_t));
        memcpy(L->kept.bits + L->kept.count, L->block_bits + b, m * sizeof *L->block_bits);
        L->kept.count += m;
    }
    L->block_count = 0;
    return SPHNB_OK;
}

/* The sink of a level's search: candidates collected into blocks. */
static int take_candidates(const uint32_t *pairs, size_t count, void *user)
{
    layer *L = user;
    while (count) {
        size_t room = BLOCK_PAIRS - L->block_count, m = count < room ? count : room;
        memcpy(L->block + 2 * L->block_count, pairs, 2 * m * sizeof *pairs);
        L->block_count += m;
        pairs += 2 * m;
        count -= m;
        if (L->block_count == BLOCK_PAIRS) {
            L->status = flush_block(L);
            if (L->status != SPHNB_OK) return 1;
        }
    }
    return 0;
}

/* ---- 3b. the finer particles a level can reach ----
 *
 * A finer particle more than the level's radius `cap` from every particle
 * of the level has no pair in its search (every pair it could have lies
 * within the larger R, at most cap). The level's particles are binned into
 * cells (of a little more than cap) in a hash table, each cell with the
 * bounding box of its level particles and their largest R, the cell's
 * reach. The finer particles, in runs of PRUNE_RUN slots (Morton order
 * within a level: a run is a small box), look at the cells around their
 * run's cells: a cell whose box lies within its reach of the run's box is a
 * match, and a particle of the run is kept when it lies within reach of a
 * matched box. On 1M blobs (h from the 32nd neighbour) the
 * boxes keep about a fifth of what the cells alone keep: the levels
 * interleave, and a level particle among finer ones holds a small box.
 *
 * Why none in reach is lost: with w = cap (1 + 2^-20) and every coordinate
 * within 2^20 cells of lo, the computed cell coordinates floor((x - lo) / w)
 * of two points within cap of each other differ by at most 1 (their exact
 * quotients by less than 1 - 2^-20, the rounding by far less), so the cell
 * of a level particle within cap of a run's particle lies in the run's cell
 * box widened by one; that particle is in its cell's box, so the box is
 * within cap of the finer particle and of the run's box. The distances to
 * boxes are compared with cap (1 + 2^-30), far beyond their rounding, or,
 * to a cell's box, with the largest R of its particles (1 + 2^-30): a pair
 * has d <= the larger R, the level particle's (on 1M blobs this keeps 8 %
 * less CPU time than cap). */

#define PRUNE_CELL_BITS 20
/* Finer slots tested together; the most cells a run's widened box may have
 * before the run is kept untested, and the most matched cells a run tests
 * its particles against (more: the run is kept). */
#define PRUNE_RUN_CELLS 64
#define PRUNE_MATCHES 8

typedef struct cell_boxes {
    uint64_t *key;   /* [mask + 1] 0: empty, else cell key + 1 */
    uint32_t *which; /* [mask + 1] its box */
    /* [cells] lo x, y, z, hi x, y, z of the level's particles, then the
     * square of their largest R (1 + 2^-30): the cell's reach (one line) */
    double (*box)[8];
    size_t mask, cells;
} cell_boxes;

static inline uint64_t cell_hash(uint64_t key)
{
    key ^= key >> 31;
    key *= 0x7fb5d329728ea185ull;
    key ^= key >> 27;
    return key;
}

/* The box of a cell, made empty when new. */
static inline double *cell_box(cell_boxes *c, uint64_t key)
{
    size_t at = (size_t)cell_hash(key) & c->mask;
    while (c->key[at] && c->key[at] != key + 1) at = (at + 1) & c->mask;
    if (!c->key[at]) {
        c->key[at] = key + 1;
        c->which[at] = (uint32_t)c->cells;
        c->box[c->cells][6] = 0.0;
        empty_box(c->box[c->cells++]);
    }
    return c->box[c->which[at]];
}

/* The box of a cell, or NULL. */
static inline const double *find_box(const cell_boxes *c, uint64_t key)
{
    size_t at = (size_t)cell_hash(key) & c->mask;
    while (c->key[at]) {
        if (c->key[at] == key + 1) return c->box[c->which[at]];
        at = (at + 1) & c->mask;
    }
    return NULL;
}

/* The cell coordinate of x on axis c, from 1 (so that one below stays >= 0).
 * Clamped to the key's field: the level's particles and the finer ones lie
 * in its reach box, whose cells fit (prune_finer checks), but a run's box
 * may be a superset's with slots of a coarser level far outside it (a run
 * that starts before the level); a clamped corner still bounds the run's
 * particles in the box, and a cast of a double beyond int64_t would be
 * undefined. */
static inline int64_t prune_coord(double x, double lo, double inv_w)
{
    double q = (x - lo) * inv_w;
    const double top = (double)((1 << PRUNE_CELL_BITS) - 3);
    q = q > 0.0 ? (q < top ? q : top) : 0.0;
    return (int64_t)q + 1;
}

static inline uint64_t prune_key(const int64_t v[3])
{
    return (uint64_t)v[0] | (uint64_t)v[1] << PRUNE_CELL_BITS | (uint64_t)v[2] << (2 * PRUNE_CELL_BITS);
}

/* Squared distance between the boxes a and b (lo[3], hi[3] each); a point
 * is a box with lo = hi. */
static inline double box_gap2(const double *a_lo, const double *a_hi, const double *b)
{
    double g2 = 0.0;
    for (int k = 0; k < 3; k++) {
        double g = b[k] - a_hi[k];
        const double h = a_lo[k] - b[3 + k];
        g = h > g ? h : g;
        if (g > 0.0) g2 += g * g;
    }
    return g2;
}

/* The runs of finer slots m .. e split by thread: thread t writes the slots
 * it keeps from the start of its share's own place in the list. */
typedef struct prune_job {
    const layer *L;
    const cell_boxes *cells;
    const double *lo;
    double inv_w, reach2;
    const double *level_box; /* level a's own box */
    double reach; /* periodic boxes: within it of a periodic face, kept */
    size_t m, e;
    uint32_t *list;
    size_t kept[1024], offset[1024]; /* each thread's list: list + offset[t], kept[t] long */
} prune_job;

/* Periodic boxes: whether the box lo .. hi (a point: lo = hi) comes within
 * `reach` of a periodic face, where a pair through an image can start. A
 * finer particle within reach of a level particle only through an image is
 * within reach of a face; one that is not near a face has its pairs direct,
 * and the open prune applies. */
static int near_face(const layer *L, const double *lo, const double *hi, double reach)
{
    for (int c = 0; c < 3; c++)
        if ((L->periodic >> c & 1u) &&
            (!(lo[c] - L->in->box_lo[c] > reach) || !(L->in->box_hi[c] - hi[c] > reach)))
            return 1;
    return 0;
}

static void prune_runs(void *arg, int t, int threads)
{
    prune_job *job = arg;
    const layer *L = job->L;
    const double *lo = job->lo, inv_w = job->inv_w, reach2 = job->reach2;
    const double *level = job->level_box;
    /* the runs that hold slots m .. e - 1 (the first may start before m:
     * its box is then a superset's, which keeps no fewer) */
    const size_t r0 = job->m / PRUNE_RUN, r1 = (job->e + PRUNE_RUN - 1) / PRUNE_RUN;
    size_t from, to, n = 0;
    sphnb__split(r1 - r0, threads, t, &from, &to);
    from += r0;
    to += r0;
    const size_t first = from * PRUNE_RUN > job->m ? from * PRUNE_RUN : job->m;
    job->offset[t] = first - job->m;
    uint32_t *list = job->list + job->offset[t];
    for (size_t r = from; r < to; r++) {
        const size_t r_begin = r * PRUNE_RUN > job->m ? r * PRUNE_RUN : job->m,
                     r_end = r * PRUNE_RUN + PRUNE_RUN < job->e ? r * PRUNE_RUN + PRUNE_RUN : job->e;
        const double *run_lo = L->run_box[r], *run_hi = L->run_box[r] + 3;
        const int near = L->periodic && near_face(L, run_lo, run_hi, job->reach);
        /* the whole level out of reach: no cell can match */
        if (!near && !(box_gap2(run_lo, run_hi, level) <= reach2)) continue;
        int64_t v_lo[3], v_hi[3], v[3];
        int64_t volume = 1;
        for (int c = 0; c < 3; c++) { /* the floor is monotone: the corners bound the run */
            v_lo[c] = prune_coord(run_lo[c], lo[c], inv_w) - 1;
            v_hi[c] = prune_coord(run_hi[c], lo[c], inv_w) + 1;
            volume *= v_hi[c] - v_lo[c] + 1;
        }
        const double *match[PRUNE_MATCHES];
        int matches = 0, keep_all = volume > PRUNE_RUN_CELLS;
        for (v[2] = v_lo[2]; !keep_all && v[2] <= v_hi[2]; v[2]++)
            for (v[1] = v_lo[1]; !keep_all && v[1] <= v_hi[1]; v[1]++)
                for (v[0] = v_lo[0]; !keep_all && v[0] <= v_hi[0]; v[0]++) {
                    const double *box = find_box(job->cells, prune_key(v));
                    if (!box || !(box_gap2(run_lo, run_hi, box) <= box[6])) continue;
                    if (matches == PRUNE_MATCHES) keep_all = 1;
                    else match[matches++] = box;
                }
        for (size_t k = r_begin; k < r_end && (keep_all || matches || near); k++) {
            const double *x = &L->slot[k].x;
            int in = keep_all || (near && near_face(L, x, x, job->reach));
            for (int q = 0; q < matches && !in; q++) in = box_gap2(x, x, match[q]) <= match[q][6];
            if (in) list[n++] = (uint32_t)k;
        }
    }
    job->kept[t] = n;
}

/* The finer slots m .. e that level a (slots b .. m) can reach, into *kept
 * (allocated here); 0 in *count when pruning is not possible or not worth
 * it (then the whole suffix is searched). */
static sphnb_status prune_finer(layer *L, int a, uint32_t **kept, size_t *count)
{
    sphnb_context *ctx = L->ctx;
    const size_t b = L->level_start[a], m = L->level_start[a + 1], e = L->n;
    *kept = NULL;
    *count = 0;
    const double cap = L->level_cap[a], w = cap * (1.0 + 0x1p-20);
    const double *lo = L->reach_lo[a], *hi = L->reach_hi[a];
    /* cap^2 overflowing admits every pair whose d2 overflows too, and a
     * subnormal one pairs farther than cap: no geometric reach then */
    const double reach = cap * (1.0 + 0x1p-30), reach2 = reach * reach;
    if (!(cap * cap >= DBL_MIN && reach2 <= DBL_MAX) || e - m < 4 * PRUNE_RUN)
        return SPHNB_OK;
    for (int c = 0; c < 3; c++)
        if (!((hi[c] - lo[c]) / w < (double)((1 << PRUNE_CELL_BITS) - 4))) return SPHNB_OK;
    const double inv_w = 1.0 / w;
    size_t size = 64;
    while (size < 2 * (m - b)) size *= 2;
    cell_boxes cells = {NULL, NULL, NULL, size - 1, 0};
    uint32_t *list = NULL;
    sphnb_status st = SPHNB_ALLOC(ctx, cells.key, size, "cells of a level");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, cells.which, size, "cells of a level");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, cells.box, m - b, "boxes of a level");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, list, e - m, "finer particles in reach");
    size_t n = 0;
    if (st == SPHNB_OK) {
        memset(cells.key, 0, size * sizeof *cells.key);
        for (size_t k = b; k < m; k++) {
            const double *x = &L->slot[k].x;
            int64_t v[3];
            for (int c = 0; c < 3; c++) v[c] = prune_coord(x[c], lo[c], inv_w);
            double *box = cell_box(&cells, prune_key(v));
            const double reach_k = L->slot[k].R * (1.0 + 0x1p-30);
            grow_box(box, x);
            if (reach_k * reach_k > box[6]) box[6] = reach_k * reach_k;
        }
        /* the face test with a margin far beyond the rounding of x - lo */
        prune_job job = {L,    &cells, lo,   inv_w, reach2, L->level_box[a], reach * (1.0 + 0x1p-20),
                         m,    e,      list, {0},   {0}};
        int threads = e - m < 65536 ? 1 : L->threads;
        sphnb__parallel(&threads, prune_runs, &job);
        for (int t = 0; t < threads; t++) { /* each share's list, in order */
            memmove(list + n, list + job.offset[t], job.kept[t] * sizeof *list);
            n += job.kept[t];
        }
    }
    sphnb__free(ctx, cells.key);
    sphnb__free(ctx, cells.which);
    sphnb__free(ctx, cells.box);
    if (st != SPHNB_OK) {
        sphnb__free(ctx, list);
        return st;
    }
    if (n > (e - m) / 8 * 7) { /* nearly all are in reach: the suffix as it is */
        sphnb__free(ctx, list);
        return SPHNB_OK;
    }
    *kept = list;
    *count = n;
    return SPHNB_OK;
}

/* ---- 3c. periodic boxes through images ----
 *
 * For a backend that does not wrap round the faces: the finer particles
 * (levels a + 1, ...; never pruned in a box) and the images of every
 * particle of levels a, a + 1, ... within reach of a face, gathered as the
 * second set, each named by its particle's slot. Reach: the level's radius
 * widened by far more than the rounding of x + k L, so that the backend,
 * which tests the rounded image, finds every pair the exact image holds;
 * the extra candidates are decided like every other. Why every pair across
 * a face is found: with d <= R along the nearest image, each end lies
 * within R of its face, so the coarser end (set 0) meets the finer end's
 * image, or, both in level a, each meets the other's (the write keeps one). */

/* The shifts k of slot s per periodic axis c within `reach` of a face: bit 0
 * of near[c] k = +1 (near the low face), bit 1 k = -1. Returns the number
 * of images (combinations not all 0). */
static int image_shifts(const layer *L, size_t s, double reach, unsigned near[3])
{
    const sphnb_search_input *in = L->in;
    int combos = 1;
    for (int c = 0; c < 3; c++) {
        near[c] = 0;
        if (!(L->periodic >> c & 1u)) continue;
        const double x = (&L->slot[s].x)[c];
        if (x - in->box_lo[c] <= reach) near[c] |= 1u;
        if (in->box_hi[c] - x <= reach) near[c] |= 2u;
        combos *= 1 + (near[c] & 1u) + (near[c] >> 1);
    }
    return combos - 1;
}

static sphnb_status add_images(layer *L, int a, uint32_t **slot_of_out, double **xyz_out,
                               size_t *count_out, double *radius, double *slack, double lo[3],
                               double hi[3])
{
    sphnb_context *ctx = L->ctx;
    const sphnb_search_input *in = L->in;
    const size_t b = L->level_start[a], m = L->level_start[a + 1], e = L->n;
    double extent = 0.0; /* |coordinates| an image can have */
    for (int c = 0; c < 3; c++)
        if (L->periodic >> c & 1u) {
            double far = fmax(fabs(in->box_lo[c]), fabs(in->box_hi[c])) + L->box_len[c];
            extent = far > extent ? far : extent;
        }
    *slack = extent * 0x1p-46;
    const double reach = L->level_cap[a] * (1.0 + 0x1p-40) + *slack;
    size_t images = 0;
    unsigned near[3];
    for (size_t s = b; s < e; s++) images += (size_t)image_shifts(L, s, reach, near);
    const size_t count = (e - m) + images;
    uint32_t *slot_of;
    double *xyz;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, slot_of, (m - b) + count + 1, "level slots and images"));
    sphnb_status st = SPHNB_ALLOC(ctx, xyz, 3 * count + 3, "positions of the images");
    if (st != SPHNB_OK) {
        sphnb__free(ctx, slot_of);
        return st;
    }
    size_t at = 0;
    for (size_t s = b; s < m; s++) slot_of[s - b] = (uint32_t)s;
    for (size_t s = m; s < e; s++, at++) { /* the finer particles as they are */
        slot_of[(m - b) + at] = (uint32_t)s;
        memcpy(xyz + 3 * at, &L->slot[s].x, 3 * sizeof(double));
    }
    for (size_t s = b; s < e; s++) {
        if (!image_shifts(L, s, reach, near)) continue;
        int k[3];
        for (k[2] = -1; k[2] <= 1; k[2]++)
            for (k[1] = -1; k[1] <= 1; k[1]++)
                for (k[0] = -1; k[0] <= 1; k[0]++) {
                    int any = 0, ok = 1;
                    for (int c = 0; c < 3; c++) {
                        if (!k[c]) continue;
                        any = 1;
                        ok &= (k[c] > 0 ? near[c] & 1u : near[c] & 2u) != 0;
                    }
                    if (!any || !ok) continue;
                    slot_of[(m - b) + at] = (uint32_t)s;
                    for (int c = 0; c < 3; c++) {
                        const double v = (&L->slot[s].x)[c] + (double)k[c] * L->box_len[c];
                        xyz[3 * at + c] = v;
                        lo[c] = v < lo[c] ? v : lo[c];
                        hi[c] = v > hi[c] ? v : hi[c];
                    }
                    at++;
                }
    }
    *slot_of_out = slot_of;
    *xyz_out = xyz;
    *count_out = count;
    *radius = reach;
    return SPHNB_OK;
}

/* Whether the CPU kernels can decide the level searches themselves: every
 * pair active (no roles of the caller's), no images, the CPU backend (or
 * AUTO, which then takes it). */
static int kernels_decide(const layer *L)
{
    return !L->filtered && !L->images &&
           (!L->ctx->backend || L->ctx->backend == &sphnb__cpu_backend);
}

/* Symmetric or mean pairs or lists, any order (no flags or images): the
 * CPU kernels emit exactly the pairs the definition relates and count them,
 * as for counts alone, so nothing is re-decided (sorted pairs and lists
 * then come from the rows, 4). */
static int exact_pairs(const layer *L)
{
    const unsigned what = L->in->what;
    return kernels_decide(L) && !L->counts_only && (what & (SPHNB_PAIRS | SPHNB_LISTS)) &&
           !(what & (SPHNB_PAIR_FLAGS | SPHNB_PAIR_IMAGES)) &&
           (L->definition == SPHNB_DEFINITION_SYMMETRIC || L->definition == SPHNB_DEFINITION_MEAN);
}

/* Exact symmetric or mean pairs in the order found (no lists, not
 * sorted): written by write_exact, or streamed to a pair sink. */
static int exact_in_order(const layer *L)
{
    return L->exact && !L->member && !(L->in->what & (SPHNB_SORTED | SPHNB_LISTS));
}

/* Gather or scatter pairs or lists, or symmetric pair flags, without
 * images (fewer than 2^31 particles, SPHNB_MEMBER_BOTH's bit): the kernels
 * write which kernel holds which of each pair, exactly, so nothing is
 * re-decided; the bits of the rows (4) are made from that. */
static int member_pairs(const layer *L)
{
    const unsigned what = L->in->what;
    const int definition = L->definition;
    return kernels_decide(L) && !L->counts_only && (what & (SPHNB_PAIRS | SPHNB_LISTS)) &&
           !(what & SPHNB_PAIR_IMAGES) && L->n < (size_t)SPHNB_MEMBER_BOTH &&
           (definition == SPHNB_DEFINITION_GATHER || definition == SPHNB_DEFINITION_SCATTER ||
            (definition == SPHNB_DEFINITION_SYMMETRIC && (what & SPHNB_PAIR_FLAGS)));
}

/* Counts alone under any definition: the CPU backend counts per direction
 * itself, exactly, and nothing is re-decided here. */
static int counts_per_direction(const layer *L)
{
    return kernels_decide(L) && L->counts_only && L->definition >= SPHNB_DEFINITION_GATHER &&
           L->definition <= SPHNB_DEFINITION_MEAN;
}

/* A level search's particles: what the backend's pair test takes of each
 * (its R, through images widened as the search's reach for the rounding
 * of x + k L; or, counted per direction, its kernel's exact bound R2), and,
 * the finer ones pruned (kept), their slots and positions gathered. Search
 * particle k is level slot b + k for k < level_n; after that
 * kept[k - level_n], or slot_of[k] (images), or b + k (the whole suffix). */
typedef struct gather_job {
    const layer *L;
    size_t b, level_n;
    const uint32_t *kept;
    uint32_t *slot_of;
    double *xyz;
    double *radius;   /* [total] R, or R2 with `bound` (the mean: R) */
    uint32_t *index;  /* [total] the result index, or NULL */
    size_t total;
    double slack;     /* images: each R widened as the reach (add_images), else < 0 */
    int bound;
    int mean;         /* with `bound`, the mean: R (the kernels make M^2 a pair) */
} gather_job;

static void gather_level(void *arg, int t, int threads)
{
    gather_job *job = arg;
    const slot_data *slot = job->L->slot;
    size_t from, to;
    sphnb__split(job->total, threads, t, &from, &to);
    for (size_t k = from; k < to; k++) {
        size_t s = job->b + k;
        if (job->kept) {
            if (k >= job->level_n) {
                s = job->kept[k - job->level_n];
                memcpy(job->xyz + 3 * (k - job->level_n), &slot[s].x, 3 * sizeof(double));
            }
            job->slot_of[k] = (uint32_t)s;
        } else if (job->slot_of) {
            s = job->slot_of[k];
        }
        if (!slot) { /* slotless: decided in the kernels, the caller's order */
            const double R = job->L->slotless_R[s];
            if (job->index) job->index[k] = (uint32_t)s;
            job->radius[k] = job->mean ? R : strict_bound(R * R, job->L->strict);
            continue;
        }
        const double R = slot[s].R;
        if (job->index) job->index[k] = slot[s].index;
        job->radius[k] = job->bound          ? (job->mean ? R : slot[s].R2)
                         : job->slack >= 0.0 ? R * (1.0 + 0x1p-40) + job->slack
                                             : R;
    }
}

/* The candidates of level a: one fixed-radius search, through any backend. */
static sphnb_status find_level(layer *L, int a, sphnb_result *res, const sphnb_backend_ops **ops,
                               const char **reason)
{
    const sphnb_search_input *in = L->in;
    const size_t b = L->level_start[a], m = L->level_start[a + 1], e = L->n;
    uint32_t *kept = NULL, *slot_of = NULL;
    double *kept_xyz = NULL;
    size_t kept_count = 0;
    double lo[3], hi[3], radius = L->level_cap[a], slack = -1.0;
    const double t_prune = sphnb__now();
    memcpy(lo, L->reach_lo[a], sizeof lo);
    memcpy(hi, L->reach_hi[a], sizeof hi);
    if (L->images) /* no pruning in a box: the finer ones and the images */
        FORWARD_IF_ERROR(
            add_images(L, a, &slot_of, &kept_xyz, &kept_count, &radius, &slack, lo, hi));
    else
        FORWARD_IF_ERROR(prune_finer(L, a, &kept, &kept_count));
    if (kept) { /* the level, then the finer particles in reach, gathered */
        sphnb_status st = SPHNB_ALLOC(L->ctx, slot_of, (m - b) + kept_count, "level slots");
        if (st == SPHNB_OK) st = SPHNB_ALLOC(L->ctx, kept_xyz, 3 * kept_count + 3, "positions");
        if (st != SPHNB_OK) {
            sphnb__free(L->ctx, kept);
            sphnb__free(L->ctx, slot_of);
            return st;
        }
    }
    const size_t finer = slot_of ? kept_count : e - m;
    /* each sub-search particle's R: the backend may then skip the pairs
     * beyond the larger R of their ends, which no definition relates; or,
     * counted per direction, its kernel's exact bound */
    const int directed = counts_per_direction(L) || L->exact;
    L->directed |= directed;
    double *cand_R;
    uint32_t *sub_index = NULL;
    sphnb_status st = SPHNB_ALLOC(L->ctx, cand_R, (m - b) + finer + 1, "kernel radii of a level");
    if (st == SPHNB_OK && L->exact)
        st = SPHNB_ALLOC(L->ctx, sub_index, (m - b) + finer + 1, "result indices of a level");
    if (st != SPHNB_OK) {
        sphnb__free(L->ctx, cand_R);
        sphnb__free(L->ctx, kept);
        sphnb__free(L->ctx, slot_of);
        sphnb__free(L->ctx, kept_xyz);
        return st;
    }
    gather_job gather = {L,         b,      m - b,           kept,  slot_of, kept_xyz,
                         cand_R,    sub_index, (m - b) + finer, slack, directed,
                         L->definition == SPHNB_DEFINITION_MEAN};
    int threads = gather.total < 65536 ? 1 : L->threads;
    sphnb__parallel(&threads, gather_level, &gather);
    sphnb__free(L->ctx, kept);
    L->phase_sum[SPHNB_PHASE_GRID] += sphnb__now() - t_prune;
    sphnb_search_input sub;
    memset(&sub, 0, sizeof sub);
    sub.set_count = finer ? 2 : 1;
    for (int s = 0; s < sub.set_count; s++) {
        size_t count = s ? finer : m - b;
        /* positions read in place from the slots, or the gathered ones */
        const int gathered = s == 1 && slot_of;
        sub.sets[s].data = gathered  ? (const char *)kept_xyz
                           : L->slot ? (const char *)&L->slot[s == 0 ? b : m].x
                                     : NULL; /* slotless: the caller's, below */
        sub.sets[s].n = count;
        sub.sets[s].type = SPHNB_FLOAT64;
        sub.sets[s].stride = gathered ? 3 * sizeof(double) : sizeof(slot_data);
        sub.set_offset[s + 1] = sub.set_offset[s] + count;
    }
    if (L->caller_order && sub.set_count == 1 && in->set_count == 1) {
        /* the slots are the caller's particles in the caller's order: the
         * caller's own positions (a float32 frame is then sorted as 12
         * bytes a particle, not as 24 of doubles), the same values */
        sub.sets[0].data = in->sets[0].data;
        sub.sets[0].type = in->sets[0].type;
        sub.sets[0].stride = in->sets[0].stride;
    }
    /* level a with itself and the rest, the rest not with itself */
    sub.active_row[0] = sub.set_count == 2 ? 3u : 1u;
    sub.active_row[1] = 1u;
    sub.filtered = sub.set_count == 2;
    sub.data = sub.sets[0].data;
    sub.n = (m - b) + finer;
    sub.type = sub.sets[0].type;
    sub.stride = sub.sets[0].stride;
    sub.radius = radius;
    sub.r2 = sub.radius * sub.radius;
    /* exact pairs: the kernels' pairs within either R, counted per direction */
    sub.what = L->exact ? SPHNB_PAIRS | SPHNB_COUNTS : directed ? SPHNB_COUNTS : SPHNB_PAIRS;
    sub.candidate_R = directed ? NULL : cand_R;
    sub.directed_r2 = directed ? cand_R : NULL;
    sub.directed_definition = L->definition;
    sub.directed_member = L->member;
    sub.strict = L->strict; /* the mean's bound, decided in the kernels */
    sub.periodic = L->images ? 0u : in->periodic; /* else the images stand for the box */
    memcpy(sub.box_lo, in->box_lo, sizeof sub.box_lo);
    memcpy(sub.box_hi, in->box_hi, sizeof sub.box_hi);
    memcpy(sub.box_len, in->box_len, sizeof sub.box_len);
    memcpy(sub.lo, lo, sizeof sub.lo);
    memcpy(sub.hi, hi, sizeof sub.hi);
    L->base = b;
    L->sub_slot = slot_of;
    L->sub_index = sub_index;
    sphnb_writer candidates = {take_candidates, L, 0};
    for (int p = SPHNB_PHASE_GRID; p < SPHNB_PHASE_COUNT_OF; p++) res->phase_seconds[p] = 0.0;
    st = sphnb__backend_search(L->ctx, &sub, res, &candidates, ops, reason);
    for (int p = SPHNB_PHASE_GRID; p < SPHNB_PHASE_COUNT_OF; p++)
        L->phase_sum[p] += res->phase_seconds[p];
    if (st == SPHNB_ERR_ABORTED && L->status != SPHNB_OK) st = L->status;
    /* backends that do not stream leave their pairs in an array */
    if (st == SPHNB_OK && !candidates.streamed && L->ctx->pairs && take_candidates(
            L->ctx->pairs, (size_t)res->pair_count, L))
        st = L->status;
    if (st == SPHNB_OK) st = flush_block(L);
    if (st == SPHNB_OK && directed) { /* the level's counts, by slot */
        const uint32_t *counts = L->ctx->counts;
        uint64_t sum = 0;
        for (size_t k = 0; k < sub.n; k++) {
            L->thread_counts[slot_of ? slot_of[k] : b + k] += counts[k];
            sum += counts[k];
        }
        L->related += sum / 2; /* symmetric: each pair counted by both ends */
    }
    L->sub_slot = NULL;
    L->sub_index = NULL;
    sphnb__free(L->ctx, sub_index);
    sphnb__free(L->ctx, cand_R);
    sphnb__free(L->ctx, slot_of);
    sphnb__free(L->ctx, kept_xyz);
    sphnb__free(L->ctx, L->ctx->pairs);
    sphnb__free(L->ctx, L->ctx->counts);
    L->ctx->pairs = NULL;
    L->ctx->counts = NULL;
    return st;
}

/* ---- 4. write ---- */

static int compare_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

void sphnb__sort_u64(uint64_t *v, size_t m)
{
    if (m > 32) {
        qsort(v, m, sizeof *v, compare_u64);
        return;
    }
    for (size_t i = 1; i < m; i++) {
        uint64_t x = v[i];
        size_t j = i;
        while (j > 0 && v[j - 1] > x) {
            v[j] = v[j - 1];
            j--;
        }
        v[j] = x;
    }
}

typedef struct rows_job {
    const uint64_t *offsets;
    uint64_t *entries; /* per row: j << 8 | bits, sorted */
    size_t n;
} rows_job;

static void sort_rows(void *arg, int t, int threads)
{
    rows_job *job = arg;
    size_t b, e;
    sphnb__split(job->n, threads, t, &b, &e);
    for (size_t i = b; i < e; i++)
        sphnb__sort_u64(job->entries + job->offsets[i],
                        (size_t)(job->offsets[i + 1] - job->offsets[i]));
}

/* The counts by result index (from level slots) from the threads' rows;
 * returns their sum. */
static uint64_t sum_thread_counts(const layer *L, uint32_t *counts)
{
    const size_t n = L->n;
    uint64_t sum = 0;
    for (size_t k = 0; k < n; k++) {
        uint32_t c = L->thread_counts[k];
        for (int t = 1; t < L->count_rows; t++) c += L->thread_counts[(size_t)t * n + k];
        counts[L->slot ? L->slot[k].index : k] = c;
        sum += c;
    }
    return sum;
}

static sphnb_status write_counts(layer *L, sphnb_result *res, sphnb_writer *out)
{
    sphnb_context *ctx = L->ctx;
    const size_t n = L->n;
    uint32_t *counts;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, counts, n, "counts"));
    const uint64_t directed = sum_thread_counts(L, counts);
    sphnb_status st = sphnb__writer_open(ctx, out, L->in->what, n, 0, counts, 1, NULL);
    if (st != SPHNB_OK) {
        sphnb__free(ctx, counts);
        return st;
    }
    res->n = n;
    FORWARD_IF_ERROR(sphnb__finish_counts(ctx, res, counts, L->in->what));
    res->pair_count = L->definition == SPHNB_DEFINITION_GATHER ||
                              L->definition == SPHNB_DEFINITION_SCATTER
                          ? directed
                          : L->related;
    return SPHNB_OK;
}

/* Whether the pairs asked for are unordered (i < j, each once): symmetric,
 * mean, a fixed radius, or any definition with flags or images; else the
 * ordered (i, j) of gather and scatter. */
static int unordered_pairs(const layer *L)
{
    return (L->in->what & (SPHNB_PAIR_FLAGS | SPHNB_PAIR_IMAGES)) ||
           L->definition == SPHNB_DEFINITION_SYMMETRIC || L->definition == SPHNB_DEFINITION_MEAN ||
           L->definition == SPHNB_DEFINITION_FIXED;
}

/* Each thread's share of the kept pairs: first its own row of counts (as
 * the bits say who counts whom), then the pairs' flags and images. */
typedef struct kept_order_job {
    const kept_pairs *k;
    size_t n;
    uint32_t *thread_counts; /* [threads][n] */
    uint8_t *flags, *images;
    int step;
} kept_order_job;

static void kept_order_share(void *arg, int t, int threads)
{
    const kept_order_job *job = arg;
    const kept_pairs *k = job->k;
    size_t b, e;
    sphnb__split((size_t)k->count, threads, t, &b, &e);
    if (job->step == 0) {
        uint32_t *counts = job->thread_counts + (size_t)t * job->n;
        memset(counts, 0, job->n * sizeof *counts);
        for (size_t p = b; p < e; p++) {
            counts[k->ij[2 * p]] += (k->bits[p] & BIT_I_COUNTS_J) != 0;
            counts[k->ij[2 * p + 1]] += (k->bits[p] & BIT_J_COUNTS_I) != 0;
        }
        return;
    }
    for (size_t p = b; job->flags && p < e; p++) job->flags[p] = (uint8_t)(k->bits[p] & 3u);
    for (size_t p = b; job->images && p < e; p++) job->images[p] = (uint8_t)(k->bits[p] >> 8);
}

/* Unordered pairs in the order they were kept (no SPHNB_SORTED, no lists,
 * no images: each pair kept once), as the fixed radius gives them in grid
 * order: deterministic for every thread count (blocks of the level
 * searches' grid-order parts, each compacted in order), without the rows. */
static sphnb_status write_kept_order(layer *L, sphnb_result *res, sphnb_writer *out)
{
    sphnb_context *ctx = L->ctx;
    const unsigned what = L->in->what;
    const size_t n = L->n;
    kept_pairs *k = &L->kept;
    int threads = k->count < 65536 ? 1 : L->threads;
    uint32_t *counts = NULL, *thread_counts = NULL;
    sphnb_status st = SPHNB_ALLOC(ctx, counts, n, "counts");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, thread_counts, (size_t)threads * n, "counts");
    kept_order_job job = {k, n, thread_counts, NULL, NULL, 0};
    if (st == SPHNB_OK) { /* the counts first: the writer sizes the lists by them */
        sphnb__parallel(&threads, kept_order_share, &job);
        for (size_t i = 0; i < n; i++) {
            uint32_t c = 0;
            for (int t = 0; t < threads; t++) c += thread_counts[(size_t)t * n + i];
            counts[i] = c;
        }
        st = sphnb__writer_open(ctx, out, what, n, k->count, counts, 0, NULL);
    }
    sphnb__free(ctx, thread_counts);
    if (st == SPHNB_OK && (what & SPHNB_PAIRS) && (what & SPHNB_PAIR_FLAGS))
        st = SPHNB_ALLOC(ctx, ctx->pair_flags, (size_t)k->count + 1, "pair flags");
    if (st == SPHNB_OK && (what & SPHNB_PAIRS) && (what & SPHNB_PAIR_IMAGES))
        st = SPHNB_ALLOC(ctx, ctx->pair_images, (size_t)k->count + 1, "pair images");
    if (st != SPHNB_OK) {
        sphnb__free(ctx, counts);
        return st;
    }
    if (what & SPHNB_PAIRS) {
        job.flags = ctx->pair_flags;
        job.images = ctx->pair_images;
        job.step = 1;
        sphnb__parallel(&threads, kept_order_share, &job);
        /* the kept array (i < j, in the order kept) is the result's pairs */
        ctx->pairs = k->ij;
        k->ij = NULL;
    }
    res->n = n;
    st = sphnb__finish_counts(ctx, res, counts, what);
    res->pair_count = k->count;
    return st;
}

/* The chunks copied into one array, in parallel (each thread its share of
 * the pairs, across chunk ends). */
typedef struct chunk_copy {
    const pair_chunks *c;
    uint32_t *to;
} chunk_copy;

static void copy_chunks(void *arg, int t, int threads)
{
    const chunk_copy *job = arg;
    const pair_chunks *c = job->c;
    size_t from, to;
    sphnb__split((size_t)c->total, threads, t, &from, &to);
    uint64_t start = 0; /* of chunk k in the whole */
    for (int k = 0; k < c->chunks && from < to; k++) {
        const uint64_t end = start + c->count[k];
        if (from < end) {
            const uint64_t m = (to < end ? to : end) - from;
            memcpy(job->to + 2 * from, c->ij[k] + 2 * (from - start), 2 * m * sizeof(uint32_t));
            from += m;
        }
        start = end;
    }
}

/* The exact pairs as one array of 2 * total indices: the one chunk handed
 * over (the chunks then hold none), or the chunks copied into a new one. */
static sphnb_status chunks_as_array(layer *L, uint32_t **out)
{
    pair_chunks *c = &L->exact_kept;
    if (c->chunks == 1) {
        *out = c->ij[0];
        c->chunks = 0;
        return SPHNB_OK;
    }
    FORWARD_IF_ERROR(SPHNB_ALLOC(L->ctx, *out, 2 * (size_t)c->total + 2, "pairs"));
    chunk_copy job = {c, *out};
    int threads = c->total >= 65536 ? L->threads : 1;
    sphnb__parallel(&threads, copy_chunks, &job);
    return SPHNB_OK;
}

static void free_chunks(sphnb_context *ctx, pair_chunks *c)
{
    for (int k = 0; k < c->chunks; k++) sphnb__free(ctx, c->ij[k]);
    c->chunks = 0;
    c->total = 0;
}

/* The end of the exact writers: the chunks freed, the counts handed to the
 * result (or freed on failure) and the pair count set. */
static sphnb_status finish_exact(layer *L, sphnb_result *res, uint32_t *counts,
                                 uint64_t pair_total, sphnb_status st)
{
    free_chunks(L->ctx, &L->exact_kept);
    if (st != SPHNB_OK) {
        sphnb__free(L->ctx, counts);
        return st;
    }
    res->n = L->n;
    st = sphnb__finish_counts(L->ctx, res, counts, L->in->what);
    res->pair_count = pair_total;
    return st;
}

/* Exact pairs in the order found (exact_in_order): the counts the kernels
 * counted, and the kept pairs in the order kept, as the result's array (the
 * one chunk handed over, or the chunks copied into one), or already handed
 * to the pair sink block by block (L->stream). */
static sphnb_status write_exact(layer *L, sphnb_result *res, sphnb_writer *out)
{
    sphnb_context *ctx = L->ctx;
    const size_t n = L->n;
    pair_chunks *c = &L->exact_kept;
    uint32_t *counts;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, counts, n, "counts"));
    sum_thread_counts(L, counts);
    sphnb_status st = sphnb__writer_open(ctx, out, L->in->what, n, c->total, counts, 0, NULL);
    if (st == SPHNB_OK && !L->stream) st = chunks_as_array(L, &ctx->pairs);
    return finish_exact(L, res, counts, c->total, st);
}

/* A pair as the member kernels write it, (holder, held) or both ways
 * (min, max | SPHNB_MEMBER_BOTH), as (i < j) and its SPHNB_PAIR_* flags. */
static inline unsigned member_ends(uint32_t holder, uint32_t second, uint32_t *i, uint32_t *j)
{
    const uint32_t held = second & ~SPHNB_MEMBER_BOTH;
    const int lower = holder < held;
    *i = lower ? holder : held;
    *j = lower ? held : holder;
    if (second & SPHNB_MEMBER_BOTH) return SPHNB_PAIR_J_IN_I | SPHNB_PAIR_I_IN_J;
    return lower ? SPHNB_PAIR_J_IN_I : SPHNB_PAIR_I_IN_J; /* held in holder's kernel */
}

/* The kernels' pairs of which kernel holds which (L->member) as kept pairs
 * (i < j) with the bits decide() makes: the flags, and who counts whom
 * under the definition. */
typedef struct member_job {
    kept_pairs *k;
    int definition;
} member_job;

static void member_bits(void *arg, int t, int threads)
{
    const member_job *job = arg;
    kept_pairs *k = job->k;
    size_t b, e;
    sphnb__split((size_t)k->count, threads, t, &b, &e);
    for (size_t p = b; p < e; p++) {
        uint32_t i, j;
        const unsigned flags = member_ends(k->ij[2 * p], k->ij[2 * p + 1], &i, &j);
        unsigned counts; /* as decide(): gather counts the own kernel's, scatter the other's */
        if (job->definition == SPHNB_DEFINITION_SYMMETRIC)
            counts = BIT_I_COUNTS_J | BIT_J_COUNTS_I;
        else if (job->definition == SPHNB_DEFINITION_SCATTER)
            counts = (flags & SPHNB_PAIR_I_IN_J ? BIT_I_COUNTS_J : 0u) |
                     (flags & SPHNB_PAIR_J_IN_I ? BIT_J_COUNTS_I : 0u);
        else
            counts = (flags & SPHNB_PAIR_J_IN_I ? BIT_I_COUNTS_J : 0u) |
                     (flags & SPHNB_PAIR_I_IN_J ? BIT_J_COUNTS_I : 0u);
        k->ij[2 * p] = i;
        k->ij[2 * p + 1] = j;
        k->bits[p] = (uint16_t)(flags | counts | IMAGE_NONE << 8);
    }
}

/* Exact pairs (L->exact) as sorted lists, without rows: each list's length
 * is the count the kernels counted; a thread fills the lists of its own
 * share of the particles (reading every pair, writing only its own), sorts
 * them, then writes its particles' pairs: (i, j) for every j in list i
 * (gather, scatter: the ordered pairs, by i then j) or for every j > i
 * (symmetric, mean: the unordered pairs, sorted). Pair flags, which the
 * lists do not hold, take the rows (exact_to_kept). */
typedef struct lists_job {
    const layer *L;
    const uint64_t *offsets; /* [n + 1] */
    uint32_t *lists;
    uint64_t *cursor;        /* [n] */
    uint32_t *scratch;       /* [threads][longest] for the sort */
    size_t longest;          /* the longest list */
    uint32_t *pairs;         /* the result's, or NULL */
    uint64_t *pair_offsets;  /* unordered: [n + 1] where row i's pairs start */
    int unordered;
    int step;                /* 0: fill and sort (and count row i's pairs), 1: write the pairs */
    int overflow;            /* a list longer or shorter than its count: an inconsistency, reported */
} lists_job;

/* Who of a pair gets whom: (a, b) each in the other's list, or, which
 * kernel holds which (L->member), a gets b when b is in a's kernel under
 * gather, b gets a under scatter, both ways under symmetric or both kernels. */
static inline void pair_ends(const layer *L, const uint32_t *ij, uint32_t *a, uint32_t *b,
                             int *a_gets, int *b_gets)
{
    *a = ij[0];
    *b = ij[1] & ~SPHNB_MEMBER_BOTH;
    if (!L->member || (ij[1] & SPHNB_MEMBER_BOTH) || L->definition == SPHNB_DEFINITION_SYMMETRIC) {
        *a_gets = *b_gets = 1;
        return;
    }
    *a_gets = L->definition == SPHNB_DEFINITION_GATHER;
    *b_gets = !*a_gets;
}

static void fill_lists(void *arg, int t, int threads)
{
    lists_job *job = arg;
    const layer *L = job->L;
    const pair_chunks *c = &L->exact_kept;
    size_t lo, hi;
    sphnb__split(L->n, threads, t, &lo, &hi);
    const uint64_t *offsets = job->offsets;
    if (job->step == 1) {
        for (size_t i = lo; i < hi; i++) {
            const uint32_t *list = job->lists + offsets[i];
            size_t m = (size_t)(offsets[i + 1] - offsets[i]), from = 0;
            while (job->unordered && from < m && list[from] < i) from++;
            uint32_t *dst = job->pairs + 2 * (job->unordered ? job->pair_offsets[i] : offsets[i]);
            sphnb__put_pair_row(dst, (uint32_t)i, list + from, m - from);
        }
        return;
    }
    uint64_t *cursor = job->cursor;
    for (size_t i = lo; i < hi; i++) cursor[i] = offsets[i];
    for (int k = 0; k < c->chunks; k++)
        for (uint64_t p = 0; p < c->count[k]; p++) {
            uint32_t a, b;
            int a_gets, b_gets;
            pair_ends(L, c->ij[k] + 2 * p, &a, &b, &a_gets, &b_gets);
            if (a_gets && a >= lo && a < hi) {
                if (cursor[a] == offsets[a + 1]) __atomic_store_n(&job->overflow, 1, __ATOMIC_RELAXED);
                else job->lists[cursor[a]++] = b;
            }
            if (b_gets && b >= lo && b < hi) {
                if (cursor[b] == offsets[b + 1]) __atomic_store_n(&job->overflow, 1, __ATOMIC_RELAXED);
                else job->lists[cursor[b]++] = a;
            }
        }
    for (size_t i = lo; i < hi; i++) /* and none shorter: no entry left unwritten */
        if (cursor[i] != offsets[i + 1]) __atomic_store_n(&job->overflow, 1, __ATOMIC_RELAXED);
    uint32_t *scratch = job->scratch + (size_t)t * job->longest;
    for (size_t i = lo; i < hi; i++)
        sphnb__sort_u32(job->lists + offsets[i], (size_t)(offsets[i + 1] - offsets[i]), scratch);
    for (size_t i = lo; job->pair_offsets && i < hi; i++) { /* row i: its list's j > i */
        const uint32_t *list = job->lists + offsets[i];
        size_t m = (size_t)(offsets[i + 1] - offsets[i]), from = 0;
        while (from < m && list[from] < i) from++;
        job->pair_offsets[i] = m - from;
    }
}

static sphnb_status write_exact_lists(layer *L, sphnb_result *res, sphnb_writer *out)
{
    sphnb_context *ctx = L->ctx;
    const unsigned what = L->in->what;
    const size_t n = L->n;
    const int unordered = unordered_pairs(L);
    uint32_t *counts = NULL, *lists = NULL, *scratch = NULL;
    uint64_t *offsets = NULL, *cursor = NULL, *pair_offsets = NULL;
    sphnb_status st = SPHNB_ALLOC(ctx, counts, n, "counts");
    if (st != SPHNB_OK) return st;
    const uint64_t entries = sum_thread_counts(L, counts);
    size_t longest = 1;
    for (size_t i = 0; i < n; i++) longest = counts[i] > longest ? counts[i] : longest;
    int threads = n < 65536 ? 1 : L->threads;
    const uint64_t pair_total = unordered ? L->exact_kept.total : entries;
    st = sphnb__writer_open(ctx, out, what, n, pair_total, counts, 1, NULL);
    const int own_lists = !(what & SPHNB_LISTS); /* lists only to write the pairs from */
    if (st == SPHNB_OK && own_lists) st = SPHNB_ALLOC(ctx, offsets, n + 1, "list offsets");
    if (st == SPHNB_OK && own_lists) st = SPHNB_ALLOC(ctx, lists, entries + 1, "neighbour lists");
    if (st == SPHNB_OK && own_lists) sphnb__prefix_sum(counts, n, offsets);
    if (st == SPHNB_OK && !own_lists) {
        offsets = ctx->list_offsets;
        lists = ctx->list_indices;
    }
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, cursor, n + 1, "list cursors");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, scratch, (size_t)threads * longest, "list sort");
    if (st == SPHNB_OK && (what & SPHNB_PAIRS) && unordered)
        st = SPHNB_ALLOC(ctx, pair_offsets, n + 1, "pair rows");
    if (st == SPHNB_OK) {
        lists_job job = {L,       offsets,    lists,        cursor,    scratch, longest,
                         ctx->pairs, pair_offsets, unordered, 0,       0};
        sphnb__parallel(&threads, fill_lists, &job);
        if (job.overflow)
            st = sphnb__fail(ctx, SPHNB_ERR_BACKEND_FAILURE,
                             "internal error: the kernels' pairs and counts of a search with "
                             "smoothing lengths disagree");
        if (st == SPHNB_OK && (what & SPHNB_PAIRS)) {
            if (pair_offsets) sphnb__prefix_sum_in_place(pair_offsets, n);
            job.step = 1;
            sphnb__parallel(&threads, fill_lists, &job);
        }
    }
    sphnb__free(ctx, cursor);
    sphnb__free(ctx, scratch);
    sphnb__free(ctx, pair_offsets);
    if (own_lists) {
        sphnb__free(ctx, offsets);
        sphnb__free(ctx, lists);
    }
    return finish_exact(L, res, counts, pair_total, st);
}

/* Sorted unordered pairs without lists (symmetric and mean): rows by the
 * lower index hold each pair once, half the entries of the lists, which
 * hold each pair twice. Each thread owns a range of rows: step 0 counts its
 * rows' pairs; step 1 writes each pair (i, j) of its rows straight into the
 * result's array at the row's place, then sorts each row by j (its j's
 * gathered into the thread's scratch and written back). */
typedef struct pair_rows_job {
    const layer *L;
    uint64_t *offsets;  /* [n + 1] row i's count, then where row i starts */
    uint64_t *cursor;   /* [n] */
    uint32_t *scratch;  /* [threads][longest] */
    size_t longest;     /* the longest row */
    uint32_t *pairs;    /* the result's */
    int step;
} pair_rows_job;

static void fill_pair_rows(void *arg, int t, int threads)
{
    pair_rows_job *job = arg;
    const layer *L = job->L;
    const pair_chunks *c = &L->exact_kept;
    size_t lo, hi;
    sphnb__split(L->n, threads, t, &lo, &hi);
    uint64_t *offsets = job->offsets, *cursor = job->cursor;
    if (job->step == 0) {
        for (size_t i = lo; i < hi; i++) offsets[i] = 0;
        for (int k = 0; k < c->chunks; k++)
            for (uint64_t p = 0; p < c->count[k]; p++) {
                const uint32_t i = c->ij[k][2 * p]; /* the lower index (map_block) */
                if (i >= lo && i < hi) offsets[i]++;
            }
        return;
    }
    for (size_t i = lo; i < hi; i++) cursor[i] = offsets[i];
    uint32_t *pairs = job->pairs;
    for (int k = 0; k < c->chunks; k++)
        for (uint64_t p = 0; p < c->count[k]; p++) {
            const uint32_t i = c->ij[k][2 * p];
            if (i >= lo && i < hi) {
                const uint64_t at = cursor[i]++;
                pairs[2 * at] = i;
                pairs[2 * at + 1] = c->ij[k][2 * p + 1];
            }
        }
    uint32_t *js = job->scratch + (size_t)t * job->longest;
    uint32_t *sort_scratch = js + job->longest / 2;
    for (size_t i = lo; i < hi; i++) {
        const size_t m = (size_t)(offsets[i + 1] - offsets[i]);
        if (m < 2) continue;
        uint32_t *row = pairs + 2 * offsets[i];
        for (size_t q = 0; q < m; q++) js[q] = row[2 * q + 1];
        sphnb__sort_u32(js, m, sort_scratch);
        for (size_t q = 0; q < m; q++) row[2 * q + 1] = js[q];
    }
}

static sphnb_status write_exact_rows(layer *L, sphnb_result *res, sphnb_writer *out)
{
    sphnb_context *ctx = L->ctx;
    const unsigned what = L->in->what;
    const size_t n = L->n;
    uint32_t *counts = NULL, *scratch = NULL;
    uint64_t *offsets = NULL, *cursor = NULL;
    sphnb_status st = SPHNB_ALLOC(ctx, counts, n, "counts");
    if (st != SPHNB_OK) return st;
    (void)sum_thread_counts(L, counts);
    const uint64_t pair_total = L->exact_kept.total;
    int threads = n < 65536 ? 1 : L->threads;
    st = sphnb__writer_open(ctx, out, what, n, pair_total, counts, 1, NULL);
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, offsets, n + 1, "pair rows");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, cursor, n + 1, "pair rows");
    pair_rows_job job = {L, offsets, cursor, NULL, 0, ctx->pairs, 0};
    if (st == SPHNB_OK) {
        sphnb__parallel(&threads, fill_pair_rows, &job);
        size_t longest = 1;
        for (size_t i = 0; i < n; i++) longest = offsets[i] > longest ? (size_t)offsets[i] : longest;
        if (sphnb__prefix_sum_in_place(offsets, n) != pair_total)
            st = sphnb__fail(ctx, SPHNB_ERR_BACKEND_FAILURE,
                             "internal error: the rows of a search with smoothing lengths do "
                             "not hold its pairs");
        job.longest = 2 * longest; /* a row's j's, then the sort's scratch */
        if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, scratch, (size_t)threads * job.longest, "row sort");
    }
    if (st == SPHNB_OK) {
        job.scratch = scratch;
        job.pairs = ctx->pairs;
        job.step = 1;
        sphnb__parallel(&threads, fill_pair_rows, &job);
    }
    sphnb__free(ctx, cursor);
    sphnb__free(ctx, scratch);
    sphnb__free(ctx, offsets);
    return finish_exact(L, res, counts, pair_total, st);
}

/* Exact pairs for the rows (sorted pairs, lists, flags): the chunks as the
 * kept pairs, with their bits: symmetric and mean, related both ways; which
 * kernel holds which (L->member), by member_bits. */
static sphnb_status exact_to_kept(layer *L)
{
    sphnb_context *ctx = L->ctx;
    const pair_chunks *c = &L->exact_kept;
    kept_pairs *k = &L->kept;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k->bits, (size_t)c->total + 1, "pair bits"));
    k->count = k->capacity = c->total;
    FORWARD_IF_ERROR(chunks_as_array(L, &k->ij));
    if (!L->member) {
        for (uint64_t p = 0; p < k->count; p++) k->bits[p] = BIT_I_COUNTS_J | BIT_J_COUNTS_I;
        return SPHNB_OK;
    }
    member_job job = {k, L->definition};
    int threads = k->count < 65536 ? 1 : L->threads;
    sphnb__parallel(&threads, member_bits, &job);
    return SPHNB_OK;
}

/* Pair flags in the order found, without lists (what the plugin asks for):
 * the kernels' pairs as one array (the one chunk handed over, as
 * write_exact does), each (holder, held) or both ways (min, max | BOTH)
 * made (i < j) in place with its flags, each thread its share; the counts
 * are the kernels'. The rows' way (exact_to_kept, then write_kept_order)
 * copied every pair twice and counted and wrote them on one thread. */
typedef struct member_out {
    uint32_t *pairs;
    uint8_t *flags;
    uint64_t total;
} member_out;

static void member_share(void *arg, int t, int threads)
{
    const member_out *job = arg;
    size_t from, to;
    sphnb__split((size_t)job->total, threads, t, &from, &to);
    uint32_t *ij = job->pairs;
    for (size_t p = from; p < to; p++) {
        const unsigned flags = member_ends(ij[2 * p], ij[2 * p + 1], &ij[2 * p], &ij[2 * p + 1]);
        if (job->flags) job->flags[p] = (uint8_t)flags;
    }
}

static sphnb_status write_member_order(layer *L, sphnb_result *res, sphnb_writer *out)
{
    sphnb_context *ctx = L->ctx;
    const unsigned what = L->in->what;
    const size_t n = L->n;
    uint32_t *counts;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, counts, n, "counts"));
    (void)sum_thread_counts(L, counts);
    const uint64_t pair_total = L->exact_kept.total;
    sphnb_status st = sphnb__writer_open(ctx, out, what, n, pair_total, counts, 0, NULL);
    if (st == SPHNB_OK && (what & SPHNB_PAIRS)) st = chunks_as_array(L, &ctx->pairs);
    if (st == SPHNB_OK && (what & SPHNB_PAIRS) && (what & SPHNB_PAIR_FLAGS))
        st = SPHNB_ALLOC(ctx, ctx->pair_flags, (size_t)pair_total + 1, "pair flags");
    if (st == SPHNB_OK && (what & SPHNB_PAIRS)) {
        member_out job = {ctx->pairs, ctx->pair_flags, pair_total};
        int threads = pair_total >= 65536 ? L->threads : 1;
        sphnb__parallel(&threads, member_share, &job);
    }
    return finish_exact(L, res, counts, pair_total, st);
}

static sphnb_status write_output(layer *L, sphnb_result *res, sphnb_writer *out)
{
    if (L->counts_only) return write_counts(L, res, out);
    if (exact_in_order(L)) return write_exact(L, res, out);
    if (L->exact && !L->member && (L->in->what & SPHNB_PAIRS) &&
        !(L->in->what & (SPHNB_PAIR_FLAGS | SPHNB_LISTS)))
        return write_exact_rows(L, res, out); /* sorted unordered pairs */
    if (L->exact && !(L->in->what & SPHNB_PAIR_FLAGS)) /* sorted, lists, ordered pairs */
        return write_exact_lists(L, res, out);
    if (L->member && (L->in->what & SPHNB_PAIR_FLAGS) &&
        !(L->in->what & (SPHNB_SORTED | SPHNB_LISTS)))
        return write_member_order(L, res, out); /* the plugin's request */
    if (L->exact) FORWARD_IF_ERROR(exact_to_kept(L));
    const int unordered = unordered_pairs(L);
    if (unordered && !(L->in->what & (SPHNB_SORTED | SPHNB_LISTS)) && !L->images)
        return write_kept_order(L, res, out);
    sphnb_context *ctx = L->ctx;
    const unsigned what = L->in->what;
    const size_t n = L->n;
    const kept_pairs *k = &L->kept;
    uint32_t *counts = NULL;
    uint64_t *offsets = NULL, *entries = NULL;
    uint32_t *lists = NULL;
    sphnb_status st = SPHNB_ALLOC(ctx, counts, n, "counts");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, offsets, n + 1, "pair rows");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, entries, k->count, "pair row entries");
    if (st != SPHNB_OK) goto done;
    memset(counts, 0, n * sizeof *counts);
    memset(offsets, 0, (n + 1) * sizeof *offsets);
    uint64_t directed = 0;
    for (uint64_t p = 0; p < k->count; p++) {
        uint32_t i = k->ij[2 * p], j = k->ij[2 * p + 1];
        unsigned bits = k->bits[p];
        counts[i] += (bits & BIT_I_COUNTS_J) != 0;
        counts[j] += (bits & BIT_J_COUNTS_I) != 0;
        offsets[i]++;
    }
    sphnb__prefix_sum_in_place(offsets, n);
    /* rows by lower index, each sorted by j: the canonical order */
    {
        uint64_t *cursor;
        st = SPHNB_ALLOC(ctx, cursor, n, "row cursors");
        if (st != SPHNB_OK) goto done;
        memcpy(cursor, offsets, n * sizeof *cursor);
        for (uint64_t p = 0; p < k->count; p++)
            entries[cursor[k->ij[2 * p]]++] = (uint64_t)k->ij[2 * p + 1] << 16 | k->bits[p];
        sphnb__free(ctx, cursor);
        rows_job job = {offsets, entries, n};
        int threads = n < 65536 ? 1 : L->threads;
        sphnb__parallel(&threads, sort_rows, &job);
    }
    uint64_t kept_count = k->count;
    if (L->images) { /* found through two images (or also directly, L = 2 r): once */
        uint64_t w = 0;
        memset(counts, 0, n * sizeof *counts);
        for (size_t i = 0; i < n; i++) {
            const uint64_t b = offsets[i], e = offsets[i + 1];
            offsets[i] = w;
            for (uint64_t p = b; p < e; p++) {
                if (p > b && entries[p] == entries[p - 1]) continue; /* the same bits too */
                const unsigned bits = (unsigned)(entries[p] & 0xFFu);
                counts[i] += (bits & BIT_I_COUNTS_J) != 0;
                counts[entries[p] >> 16] += (bits & BIT_J_COUNTS_I) != 0;
                entries[w++] = entries[p];
            }
        }
        offsets[n] = w;
        kept_count = w;
    }
    for (size_t i = 0; i < n; i++) directed += counts[i];
    const uint64_t pair_total = unordered ? kept_count : directed;
    st = sphnb__writer_open(ctx, out, what, n, pair_total, counts, 1, NULL);
    if (st != SPHNB_OK) goto done;
    if ((what & SPHNB_PAIRS) && (what & SPHNB_PAIR_FLAGS)) {
        st = SPHNB_ALLOC(ctx, ctx->pair_flags, pair_total, "pair flags");
        if (st != SPHNB_OK) goto done;
    }
    if ((what & SPHNB_PAIRS) && (what & SPHNB_PAIR_IMAGES)) {
        st = SPHNB_ALLOC(ctx, ctx->pair_images, pair_total, "pair images");
        if (st != SPHNB_OK) goto done;
    }
    /* lists (or the ordered pairs, which are the lists flattened): row i's
     * entries go to list i and list j; rows in ascending i put the i' < i of
     * a list before its own row's j > i, each part ascending */
    const int need_lists = (what & SPHNB_LISTS) || ((what & SPHNB_PAIRS) && !unordered);
    if (need_lists) {
        uint64_t *list_offsets = ctx->list_offsets, *cursor;
        lists = ctx->list_indices;
        if (!lists) {
            st = SPHNB_ALLOC(ctx, list_offsets, n + 1, "list offsets");
            if (st == SPHNB_OK) sphnb__prefix_sum(counts, n, list_offsets);
            if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, lists, directed, "ordered pairs");
            if (st != SPHNB_OK) {
                sphnb__free(ctx, list_offsets);
                goto done;
            }
        }
        st = SPHNB_ALLOC(ctx, cursor, n, "list cursors");
        if (st == SPHNB_OK) {
            memcpy(cursor, list_offsets, n * sizeof *cursor);
            for (size_t i = 0; i < n; i++)
                for (uint64_t p = offsets[i]; p < offsets[i + 1]; p++) {
                    uint32_t j = (uint32_t)(entries[p] >> 16);
                    unsigned bits = (unsigned)(entries[p] & 0xFFu);
                    if (bits & BIT_I_COUNTS_J) lists[cursor[i]++] = j;
                    if (bits & BIT_J_COUNTS_I) lists[cursor[j]++] = (uint32_t)i;
                }
            sphnb__free(ctx, cursor);
        }
        if (st == SPHNB_OK && (what & SPHNB_PAIRS) && !unordered) {
            uint32_t *dst = ctx->pairs;
            for (size_t i = 0; i < n; i++)
                dst = sphnb__put_pair_row(dst, (uint32_t)i, lists + list_offsets[i],
                                          (size_t)(list_offsets[i + 1] - list_offsets[i]));
        }
        if (!ctx->list_indices) {
            sphnb__free(ctx, list_offsets);
            sphnb__free(ctx, lists);
        }
        lists = NULL;
        if (st != SPHNB_OK) goto done;
    }
    if ((what & SPHNB_PAIRS) && unordered) {
        uint32_t *dst = ctx->pairs;
        uint8_t *flags = ctx->pair_flags, *images = ctx->pair_images;
        for (size_t i = 0; i < n; i++)
            for (uint64_t p = offsets[i]; p < offsets[i + 1]; p++) {
                *dst++ = (uint32_t)i;
                *dst++ = (uint32_t)(entries[p] >> 16);
                if (flags) *flags++ = (uint8_t)(entries[p] & 3u);
                if (images) *images++ = (uint8_t)(entries[p] >> 8 & 0xFFu);
            }
    }
    res->n = n;
    st = sphnb__finish_counts(ctx, res, counts, what);
    counts = NULL;
    res->pair_count = pair_total;
done:
    sphnb__free(ctx, counts);
    sphnb__free(ctx, offsets);
    sphnb__free(ctx, entries);
    return st;
}

/* ---- 5. the skin ---- */

struct sphnb_h_skin {
    size_t n;
    uint64_t count;      /* kept pairs */
    uint32_t *ij;        /* [2 count] i < j, result numbering */
    double *xyz;         /* [3 n] the positions they were kept at */
    double *R;           /* [n] each particle's R then, times 1 + s */
    /* point sets / masks: [2 n] each particle's query sets and own
     * candidate bit then (kept were the pairs active in some direction);
     * NULL unfiltered */
    uint32_t *roles;
    unsigned periodic;
    double box_len[3];
    int dimensions;
    double cell_size;
    const sphnb_backend_ops *backend; /* that found them */
};

void sphnb__h_skin_release(sphnb_context *ctx)
{
    sphnb_h_skin *k = ctx->h_skin;
    if (!k) return;
    sphnb__free(ctx, k->ij);
    sphnb__free(ctx, k->xyz);
    sphnb__free(ctx, k->R);
    sphnb__free(ctx, k->roles);
    sphnb__free(ctx, k);
    ctx->h_skin = NULL;
}

/* Searches that keep pairs: smoothing lengths with a skin, one set, no
 * masks, no images. As for the fixed radius's skin (skin.c), the relative
 * error bounds of the cover need every R*R normal and the widened ones
 * finite, and in a box the widened radii must fit (2 (1 + s) max R <= L)
 * and the image shifts round far inside the margin (a box far larger than
 * the smallest R, or far from the origin, runs without the skin). */
static int skin_applies(const sphnb_context *ctx, const sphnb_search_input *in,
                        const double *R, double Rmax)
{
    const double s = ctx->config.skin;
    if (!(s > 0.0) || !in->h_data || in->periodic_images || ctx->config.glsl_capped)
        return 0;
    double Rmin = Rmax;
    for (size_t i = 0; i < in->n; i++) Rmin = R[i] < Rmin ? R[i] : Rmin;
    const double wide = (1.0 + s) * Rmax;
    if (!(Rmin * Rmin >= 0x1p-900) || !(wide * wide <= 0x1p1000)) return 0;
    for (int a = 0; a < 3; a++) {
        if (!(in->periodic >> a & 1u)) continue;
        const double scale = fabs(in->box_lo[a]) + fabs(in->box_hi[a]) + in->box_len[a];
        if (!(2.0 * wide <= in->box_len[a]) || !(scale * 0x1p-45 <= 1e-9 * Rmin)) return 0;
    }
    return 1;
}

/* Whether the kept pairs cover this search (see the top), with D: the same
 * particles, box and roles (as the fixed radius's skin asks for the same
 * sets, table and masks), moved little enough. */
static int skin_covers(const layer *L, const sphnb_h_skin *k, const double *R, double *D_out)
{
    const sphnb_search_input *in = L->in;
    if (!k || k->n != in->n || k->periodic != in->periodic || !k->roles != !L->filtered) return 0;
    if (k->roles)
        for (size_t s = 0; s < L->n; s++) {
            const slot_data *d = &L->slot[s];
            if (k->roles[2 * d->index] != d->qmask || k->roles[2 * d->index + 1] != d->cbit)
                return 0;
        }
    for (int a = 0; a < 3; a++)
        if ((in->periodic >> a & 1u) && k->box_len[a] != in->box_len[a]) return 0;
    double d2max = 0.0;
    for (size_t i = 0; i < in->n; i++) {
        double d2 = 0.0;
        for (int a = 0; a < 3; a++) {
            double t = sphnb__coord(in, i, a) - k->xyz[3 * i + a];
            if (in->periodic >> a & 1u) t = sphnb__image_delta(t, 0.0, 1, in->box_len[a]);
            d2 += t * t;
        }
        d2max = d2 > d2max ? d2 : d2max;
    }
    if (!(d2max <= DBL_MAX)) return 0; /* NaN or Inf: the validation names it */
    const double D = sqrt(d2max);
    for (size_t i = 0; i < in->n; i++) /* a margin far above the rounding */
        if (!((R[i] + 2.0 * D) * (1.0 + 1e-9) <= k->R[i] * (1.0 - 1e-9))) return 0;
    *D_out = D;
    return 1;
}

/* The kept pairs, decided under this search's definition and radii. */
static sphnb_status decide_kept(layer *L, const sphnb_h_skin *k)
{
    uint32_t *slot_of;
    FORWARD_IF_ERROR(SPHNB_ALLOC(L->ctx, slot_of, L->n + 1, "slots of the kept pairs"));
    for (size_t s = 0; s < L->n; s++) slot_of[L->slot[s].index] = (uint32_t)s;
    L->base = 0;
    L->sub_slot = NULL;
    L->kept.count = 0;
    sphnb_status st = SPHNB_OK;
    for (uint64_t p = 0; p < k->count && st == SPHNB_OK; p++) {
        L->block[2 * L->block_count] = slot_of[k->ij[2 * p]];
        L->block[2 * L->block_count + 1] = slot_of[k->ij[2 * p + 1]];
        if (++L->block_count == BLOCK_PAIRS) st = flush_block(L);
    }
    if (st == SPHNB_OK) st = flush_block(L);
    sphnb__free(L->ctx, slot_of);
    return st;
}

/* Phase 3 with every R times 1 + s, symmetric, the pairs kept in ctx->h_skin
 * with the positions and the widened R (by result index). */
static sphnb_status keep_pairs(layer *L, const double *R, double s, sphnb_result *res,
                               const sphnb_backend_ops **ops, const char **reason)
{
    sphnb_context *ctx = L->ctx;
    const sphnb_search_input *in = L->in;
    const size_t n = L->n;
    sphnb__h_skin_release(ctx);
    sphnb_h_skin *k;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k, 1, "kept pairs"));
    memset(k, 0, sizeof *k);
    ctx->h_skin = k;
    sphnb_status st = SPHNB_ALLOC(ctx, k->xyz, 3 * n + 3, "kept positions");
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, k->R, n + 1, "kept radii");
    if (st != SPHNB_OK) return st;
    for (size_t i = 0; i < n; i++) {
        for (int a = 0; a < 3; a++) k->xyz[3 * i + a] = sphnb__coord(in, i, a);
        k->R[i] = (1.0 + s) * R[i];
    }
    if (L->filtered) { /* the pairs kept are those these roles make active */
        FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, k->roles, 2 * n + 2, "kept roles"));
        for (size_t q = 0; q < n; q++) {
            const slot_data *d = &L->slot[q];
            k->roles[2 * d->index] = d->qmask;
            k->roles[2 * d->index + 1] = d->cbit;
        }
    }
    /* the keep: widened radii and levels, either kernel, inclusive */
    const int definition = L->definition, strict = L->strict;
    double cap[MAX_LEVELS];
    memcpy(cap, L->level_cap, sizeof cap);
    for (int a = 0; a < MAX_LEVELS; a++) L->level_cap[a] *= 1.0 + s;
    for (size_t q = 0; q < n; q++) {
        slot_data *d = &L->slot[q];
        d->R = k->R[d->index];
        d->R2 = d->R * d->R;
    }
    L->definition = SPHNB_DEFINITION_SYMMETRIC;
    L->strict = 0;
    const int counts_only = L->counts_only; /* the keep needs the pairs */
    L->counts_only = 0;
    int dimensions = 0;
    for (int a = 0; st == SPHNB_OK && a < MAX_LEVELS; a++) {
        if (L->level_start[a] == L->level_start[a + 1]) continue;
        st = find_level(L, a, res, ops, reason);
        if (res->dimensions > dimensions) dimensions = res->dimensions;
    }
    /* back to the search's own */
    memcpy(L->level_cap, cap, sizeof cap);
    L->definition = definition;
    L->strict = strict;
    L->counts_only = counts_only;
    for (size_t q = 0; q < n; q++) {
        slot_data *d = &L->slot[q];
        d->R = R[d->index];
        d->R2 = strict_bound(d->R * d->R, strict);
    }
    if (st != SPHNB_OK) return st;
    k->n = n;
    k->count = L->kept.count;
    k->ij = L->kept.ij; /* the layer's array becomes the skin's */
    L->kept.ij = NULL;
    L->kept.capacity = 0;
    L->kept.count = 0;
    k->periodic = in->periodic;
    memcpy(k->box_len, in->box_len, sizeof k->box_len);
    k->dimensions = dimensions;
    k->cell_size = res->cell_size;
    k->backend = *ops;
    L->related = 0; /* the keep's pairs are not this search's */
    /* the next keep_more makes the layer's own arrays again */
    sphnb__free(ctx, L->kept.bits);
    L->kept.bits = NULL;
    return SPHNB_OK;
}

/* ---- the layer ---- */

/* One R for all: every definition is the fixed radius R (the mean of two
 * equal R is R exactly), unless the output tells the directions apart. */
static int one_radius(const sphnb_search_input *in, const double *R)
{
    if ((in->what & (SPHNB_PAIR_FLAGS | SPHNB_PAIR_IMAGES)) || !in->h_data ||
        in->periodic_images)
        return 0;
    if ((in->what & SPHNB_PAIRS) && (in->definition == SPHNB_DEFINITION_GATHER ||
                                     in->definition == SPHNB_DEFINITION_SCATTER))
        return 0; /* ordered pairs: both directions of each */
    for (size_t i = 1; i < in->n; i++)
        if (R[i] != R[0]) return 0;
    return 1;
}

sphnb_status sphnb__smoothing_search(sphnb_context *ctx, sphnb_search_input *in,
                                     sphnb_result *res, sphnb_writer *out,
                                     const sphnb_backend_ops **ops, const char **reason,
                                     int *handled)
{
    *handled = 1;
    layer *L;
    FORWARD_IF_ERROR(SPHNB_ALLOC(ctx, L, 1, "smoothing-length search"));
    memset(L, 0, sizeof *L);
    L->ctx = ctx;
    L->in = in;
    L->n = in->n;
    L->definition = in->h_data ? in->definition : SPHNB_DEFINITION_FIXED;
    L->strict = in->strict;
    L->periodic = in->periodic;
    L->images = in->periodic && in->periodic_images;
    memcpy(L->box_len, in->box_len, sizeof L->box_len);
    L->threads = ctx->threads > 1024 ? 1024 : ctx->threads;
    double *R = NULL, Rmax = 0.0, Rmin = 0.0;
    const double start = sphnb__now();
    sphnb_status st = sphnb__progress(ctx, SPHNB_PHASE_VALIDATE, 0.0);
    if (st == SPHNB_OK) st = SPHNB_ALLOC(ctx, R, in->n, "kernel radii");
    if (st == SPHNB_OK) st = make_radii(L, R, &Rmax, &Rmin);
    for (int a = 0; st == SPHNB_OK && a < 3; a++)
        if ((in->periodic >> a & 1u) && !(2.0 * Rmax <= in->box_len[a]))
            st = sphnb__fail(ctx, SPHNB_ERR_INVALID_RADIUS,
                             "the largest kernel radius %.17g is more than half the periodic "
                             "box length %.17g along %c: a pair would need several images "
                             "(2 max R <= L is required)",
                             Rmax, in->box_len[a], "xyz"[a]);
    if (st == SPHNB_OK && one_radius(in, R)) {
        /* the plain search at that radius (and the skin, if set), which
         * validates the positions itself */
        in->radius = R[0];
        in->r2 = strict_bound(R[0] * R[0], in->strict);
        in->h_data = NULL;
        *handled = 0;
        sphnb__free(ctx, R);
        sphnb__free(ctx, L);
        return SPHNB_OK;
    }
    if (st == SPHNB_OK) st = sphnb__validate(ctx, in);
    /* through images a pair can be found twice: the rows drop the second */
    L->counts_only = !(in->what & (SPHNB_PAIRS | SPHNB_LISTS)) && !L->images;
    L->filtered = in->filtered;
    L->slotless_ok = in->set_count == 1 &&
                     (counts_per_direction(L) ||
                      (!(ctx->config.skin > 0.0) && (exact_pairs(L) || member_pairs(L))));
    /* counts per direction over R spread a factor 2 or more: every level
     * in one sort (cpu_nested.c), no slots, no level searches */
    const int nested = st == SPHNB_OK && counts_per_direction(L) &&
                       sphnb__cpu_nested_applies(in, Rmax, Rmin);
    if (st == SPHNB_OK && !nested) st = order_by_level(L, R, Rmax, Rmin);
    /* the skin: kept pairs that cover this search, or new ones to keep.
     * Counts the CPU kernels count per direction are faster searched
     * afresh than decided from kept pairs (bench_skin --h-ratio 3: the
     * re-decision took 1.2x a fresh search): those pass the skin by and
     * leave what it kept for the next search */
    const int fresh_counts = counts_per_direction(L);
    int skin = st == SPHNB_OK && !fresh_counts && skin_applies(ctx, in, R, Rmax);
    double D = 0.0;
    const int reuse = skin && skin_covers(L, ctx->h_skin, R, &D);
    if (!skin && !fresh_counts) sphnb__h_skin_release(ctx);
    res->phase_seconds[SPHNB_PHASE_VALIDATE] = sphnb__now() - start;
    L->member = st == SPHNB_OK && !skin && member_pairs(L);
    L->exact = st == SPHNB_OK && !skin && (exact_pairs(L) || L->member);
    L->out = out;
    L->stream = exact_in_order(L) && sphnb__writer_sinks(out, in->what);
    if (st == SPHNB_OK && (L->counts_only || L->exact)) {
        /* the kernels' counts (counts per direction, exact pairs) are added
         * up level by level into one row; re-decided ones a row a thread */
        L->count_rows = fresh_counts || L->exact ? 1 : L->threads;
        const size_t entries = (size_t)L->count_rows * in->n;
        st = SPHNB_ALLOC(ctx, L->thread_counts, entries, "thread counts");
        if (st == SPHNB_OK) memset(L->thread_counts, 0, entries * sizeof *L->thread_counts);
    }
    int dimensions = 0;
    if (st == SPHNB_OK && nested) {
        st = sphnb__cpu_nested_counts(ctx, in, R, Rmax, Rmin, L->thread_counts, &L->related,
                                      L->phase_sum, &res->cell_size);
        L->directed = 1;
        *ops = &sphnb__cpu_backend;
        for (int a = 0; a < 3; a++) dimensions += in->hi[a] > in->lo[a];
    }
    if (st == SPHNB_OK && !nested) st = SPHNB_ALLOC(ctx, L->block, 2 * BLOCK_PAIRS, "candidate block");
    if (st == SPHNB_OK && !nested) st = SPHNB_ALLOC(ctx, L->block_bits, BLOCK_PAIRS, "candidate bits");
    res->skin_reused = 0;
    res->skin_displacement = 0.0;
    res->skin_candidates = 0;
    if (st == SPHNB_OK && skin && !reuse) {
        st = keep_pairs(L, R, ctx->config.skin, res, ops, reason);
        if (st == SPHNB_ERR_OUTPUT_TOO_LARGE) { /* the widened pairs do not fit: no skin */
            sphnb__h_skin_release(ctx);
            ctx->error[0] = '\0';
            L->kept.count = 0;
            skin = 0;
            st = SPHNB_OK;
        }
    }
    if (st == SPHNB_OK && skin) {
        const sphnb_h_skin *k = ctx->h_skin;
        const double t_decide = sphnb__now();
        st = decide_kept(L, k);
        L->phase_sum[SPHNB_PHASE_COUNT] += sphnb__now() - t_decide;
        dimensions = k->dimensions;
        res->cell_size = k->cell_size;
        *ops = k->backend;
        res->skin_reused = reuse;
        res->skin_displacement = D;
        res->skin_candidates = k->count;
    }
    for (int a = 0; st == SPHNB_OK && !skin && !nested && a < MAX_LEVELS; a++) {
        if (L->level_start[a] == L->level_start[a + 1]) continue;
        st = find_level(L, a, res, ops, reason);
        if (res->dimensions > dimensions) dimensions = res->dimensions;
    }
    sphnb__free(ctx, R);
    sphnb__free(ctx, L->block);
    sphnb__free(ctx, L->block_bits);
    if (st == SPHNB_OK) {
        double cell_size = res->cell_size;
        const double t_write = sphnb__now();
        st = write_output(L, res, out);
        L->phase_sum[SPHNB_PHASE_EMIT] += sphnb__now() - t_write;
        for (int p = SPHNB_PHASE_GRID; p < SPHNB_PHASE_COUNT_OF; p++)
            res->phase_seconds[p] = L->phase_sum[p];
        res->dimensions = dimensions;
        res->cell_size = cell_size;
        res->threads = L->threads;
        *reason = skin ? (reuse ? "smoothing lengths, skin: kept pairs decided again"
                                : "smoothing lengths, skin: pairs within (1 + skin) R kept")
                  : in->h_data ? (L->images ? "smoothing lengths in a periodic box: levels of R, "
                                            "images near the faces, candidates re-decided"
                                  : nested ? "smoothing lengths: nested levels of R in one sort, "
                                             "counted per direction in the CPU kernels"
                                  : L->directed ? "smoothing lengths: levels of R, counted per "
                                                  "direction in the CPU kernels"
                                                : "smoothing lengths: levels of R, candidates re-decided")
                  : L->images ? "periodic box: images of the particles near the faces, "
                                "candidates re-decided"
                              : "pair flags: candidates re-decided";
    }
    sphnb__free(ctx, L->thread_counts);
    sphnb__free(ctx, L->kept.ij);
    sphnb__free(ctx, L->kept.bits);
    free_chunks(ctx, &L->exact_kept);
    sphnb__free(ctx, L->slot);
    sphnb__free(ctx, L->run_box);
    sphnb__free(ctx, L);
    return st;
}
