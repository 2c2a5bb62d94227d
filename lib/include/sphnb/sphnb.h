/*
 * sphnb -- fixed-radius neighbour search for particle-based fluids (SPH).
 *
 * The one public header of the library. Everything here carries the
 * sphnb_ / SPHNB_ prefix; handles are opaque.
 *
 * Neighbour definition (the same for every backend):
 *
 *   particles i and j (i != j) are neighbours when
 *
 *       dx*dx + dy*dy + dz*dz <= r*r
 *
 *   with dx = (double)x[i] - (double)x[j] (likewise dy, dz) and every
 *   operation evaluated in IEEE-754 double precision, left to right, without
 *   fused multiply-add. That is exactly the decision of a double-precision
 *   brute force on the coordinates the caller gave: no pair at the radius is
 *   lost to float rounding, whatever the magnitude of the coordinates.
 *   A particle is never its own neighbour; coincident particles (distance 0)
 *   are neighbours of each other. In a periodic box the nearest image
 *   counts (see sphnb_set_periodic_box()).
 *
 * Output order (deterministic, identical for every thread count):
 *   - pairs are unordered pairs written once as (i, j) with i < j, and the
 *     neighbour list of particle i is at i's place;
 *   - by default they come in the backend's own order (the CPU backend's
 *     grid order: cell by cell), the same for a given backend, input and
 *     context whatever the thread count. Sorting costs more than the search
 *     itself (1M clustered particles, 23M pairs, 2 threads: 0.20 s in grid
 *     order, 0.69 s sorted; BENCHMARKS.md), and SPH sums and VTK lines do
 *     not need it;
 *   - with SPHNB_SORTED, the canonical order, the same on every backend:
 *     pairs sorted by i, then by j, and each list in ascending index order
 *     (for diffs, files compared byte for byte, binary search in a list).
 *
 * The header in four parts: 1. the core (config, create, search, result,
 * destroy), 2. point sets and masks, 3. stepping (pair sink, skin),
 * 4. diagnostics and names. Every function documents its errors, how long
 * the pointers it returns stay valid, and its thread safety.
 *
 * Typical use:
 *
 *   sphnb_config cfg;
 *   sphnb_config_init(&cfg);
 *   sphnb_context *ctx;
 *   if (sphnb_create(&cfg, &ctx) != SPHNB_OK) ...;
 *   sphnb_positions pos = { xyz, n, SPHNB_FLOAT64, 0 };
 *   const sphnb_result *res;
 *   if (sphnb_search(ctx, &pos, 0.1, SPHNB_COUNTS | SPHNB_PAIRS, &res) != SPHNB_OK)
 *       fprintf(stderr, "%s\n", sphnb_last_error(ctx));
 *   ... res->counts[i], res->pairs[2*k], res->pairs[2*k+1] ...
 *   sphnb_destroy(ctx);
 *
 * Threads the library owns, and process exit:
 *   - the CPU backend starts its worker threads inside each call and joins
 *     them before the call returns: none outlives a search;
 *   - a GLSL context owns one GL thread (its EGL context is current there,
 *     never on the caller's thread); sphnb_destroy() joins it, from any
 *     thread, whichever thread created the context;
 *   - exit() stops every GL thread still running, from a hook the library
 *     registers with atexit() when the first one starts, so before exit()
 *     finalises libEGL / libGL (and any other library). A context may
 *     therefore be destroyed at any point of process exit (an atexit
 *     handler, a C++ static, a shared library's destructor that runs after
 *     libEGL's own, as ParaView's do), or never: after the hook,
 *     sphnb_destroy() frees host memory only and makes no EGL or GL call,
 *     and a search on such a context fails with SPHNB_ERR_BACKEND_UNAVAILABLE
 *     ("the process is exiting"). Calling exit() while another thread is
 *     inside a search waits for that search's current GPU pass to finish;
 *   - in a child of fork(), GLSL contexts of the parent are unusable (their
 *     GL thread stayed in the parent): searches fail with
 *     SPHNB_ERR_BACKEND_UNAVAILABLE and sphnb_destroy() frees host memory.
 *     CPU contexts work in the child. _exit() and quick_exit() run no hook:
 *     the system reclaims everything.
 */
#ifndef SPHNB_SPHNB_H
#define SPHNB_SPHNB_H

#include <stddef.h>
#include <stdint.h>

#include "sphnb/sphnb_export.h"
#include "sphnb/sphnb_version.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ======================================================================== */
/* 1. Core: configure, create, search, read the result, destroy             */
/* sphnb_config_init -> sphnb_create -> sphnb_search -> sphnb_result        */
/* -> sphnb_destroy; errors through sphnb_status and sphnb_last_error.      */
/* ======================================================================== */

/** An opaque search context: backend, threads, scratch memory and the last
 *  result. Create with sphnb_create(), free with sphnb_destroy(). */
typedef struct sphnb_context sphnb_context;

/** Status codes. The values are fixed and will not change between versions. */
typedef enum sphnb_status {
    SPHNB_OK = 0,
    /** A parameter is invalid (NULL where a pointer is required, unknown
     *  flag or enum value, stride smaller than one point). */
    SPHNB_ERR_INVALID_ARGUMENT = 1,
    /** A position is NaN or infinite; the message names the first one. */
    SPHNB_ERR_NONFINITE_POSITION = 2,
    /** The radius is zero, negative, NaN or infinite. */
    SPHNB_ERR_INVALID_RADIUS = 3,
    /** More particles than the 32-bit particle index can address. */
    SPHNB_ERR_TOO_MANY_POINTS = 4,
    /** The requested output would exceed the memory limit (or size_t); the
     *  message gives the size it would have needed. Nothing was allocated
     *  for it. Counts alone can still be asked for. */
    SPHNB_ERR_OUTPUT_TOO_LARGE = 5,
    /** An allocation failed. The context stays usable. */
    SPHNB_ERR_OUT_OF_MEMORY = 6,
    /** The requested backend cannot run here (not compiled in, no EGL
     *  display, no usable OpenGL context); the message says which. */
    SPHNB_ERR_BACKEND_UNAVAILABLE = 7,
    /** The backend failed while running (e.g. a GL error); message says how. */
    SPHNB_ERR_BACKEND_FAILURE = 8,
    /** The progress callback asked to stop. */
    SPHNB_ERR_ABORTED = 9
} sphnb_status;

/** Backends. AUTO picks the fastest available one for each search. */
typedef enum sphnb_backend {
    SPHNB_BACKEND_AUTO = 0,
    /** Uniform grid, radix sort by cell, half-stencil search, threaded.
     *  Always compiled. */
    SPHNB_BACKEND_CPU = 1,
    /** Fragment-shader passes through headless EGL (Zhao et al. 2010).
     *  Only when the library was built with SPHNB_WITH_GLSL. */
    SPHNB_BACKEND_GLSL = 2
} sphnb_backend;

/** Scalar type of the caller's position array. */
typedef enum sphnb_scalar {
    SPHNB_FLOAT32 = 1,
    SPHNB_FLOAT64 = 2
} sphnb_scalar;

/** What a search produces (bit flags, combine with |). Only what is asked
 *  for is computed: SPHNB_COUNTS alone never builds a pair list. */
enum {
    /** result->counts: number of neighbours of every particle. */
    SPHNB_COUNTS = 1u << 0,
    /** result->pairs: every unordered pair once, (i, j) with i < j. */
    SPHNB_PAIRS = 1u << 1,
    /** result->list_offsets / list_indices: CSR neighbour lists. */
    SPHNB_LISTS = 1u << 2,
    /** No effect, kept so that code written when sorted output was the
     *  default still compiles: the backend's own order, which is now the
     *  default (see "Output order" above). Not together with SPHNB_SORTED. */
    SPHNB_ANY_ORDER = 1u << 3,
    /** With SPHNB_PAIRS: result->pair_flags, one byte per pair saying which
     *  kernels hold it (SPHNB_PAIR_*), and the pairs are every unordered
     *  pair (i, j), i < j, that the neighbour definition relates in at least
     *  one direction, also for the directed definitions (gather, scatter):
     *  gather counts, scatter counts and the symmetric pairs from one search.
     *  See sphnb_set_smoothing_lengths(). */
    SPHNB_PAIR_FLAGS = 1u << 4,
    /** With SPHNB_PAIRS: result->pair_images, one byte per pair (i, j),
     *  i < j, giving the periodic image through which j is i's neighbour:
     *  k per axis (SPHNB_PAIR_IMAGE_K) with t = (x_i - x_j) + k L the
     *  nearest image (k = 0 when two are equally near, a box exactly 2r
     *  long; always 0 on open axes). The pairs are unordered as with
     *  SPHNB_PAIR_FLAGS. See sphnb_set_periodic_box(). */
    SPHNB_PAIR_IMAGES = 1u << 5,
    /** Modifier: pairs sorted by i then j, and the entries of each list in
     *  ascending index order, the same on every backend (the default is the
     *  backend's own order; see "Output order" above). The CPU backend then
     *  stages the pairs (4 bytes a pair more) and sorts every particle's
     *  segment: 1.5-3x the time of the default for pairs. */
    SPHNB_SORTED = 1u << 6
};

/** k (-1, 0 or 1) along `axis` (0 x, 1 y, 2 z) of a result->pair_images
 *  byte: bits 2 axis .. 2 axis + 1 hold k + 1. */
#define SPHNB_PAIR_IMAGE_K(image, axis) ((int)(((unsigned)(image) >> (2 * (axis))) & 3u) - 1)

/** Bits of result->pair_flags[k] for pair k = (i, j), i < j. With a fixed
 *  radius (no smoothing lengths) "kernel" means the sphere of radius r. With
 *  point sets or masks a bit is set only where that direction is active. */
enum {
    /** j lies in i's kernel: d2 <= R_i * R_i (j is a gather neighbour of i). */
    SPHNB_PAIR_J_IN_I = 1u << 0,
    /** i lies in j's kernel: d2 <= R_j * R_j (i is a gather neighbour of j). */
    SPHNB_PAIR_I_IN_J = 1u << 1
};

/** Phases of a search, reported to the progress callback and timed in
 *  sphnb_result::phase_seconds. With smoothing lengths (levels of R) each
 *  phase is summed over the levels' searches: validate also orders the
 *  particles by level, grid also picks and gathers each level's particles,
 *  count also decides the pairs a skin kept, and emit also writes the
 *  layer's output. */
typedef enum sphnb_phase {
    SPHNB_PHASE_VALIDATE = 0, /**< check positions, find bounds */
    SPHNB_PHASE_GRID = 1,     /**< cell key per particle */
    SPHNB_PHASE_SORT = 2,     /**< sort particles into cell order */
    SPHNB_PHASE_COUNT = 3,    /**< count neighbours */
    SPHNB_PHASE_EMIT = 4,     /**< write pairs / lists */
    SPHNB_PHASE_COUNT_OF = 5  /**< number of phases, not a phase */
} sphnb_phase;

/** Memory allocator, like GLFW's GLFWallocator and zstd's ZSTD_customMem.
 *  Both functions are called only from the thread that called the sphnb_
 *  function, never from worker threads. `free` must accept NULL. */
typedef struct sphnb_allocator {
    void *(*allocate)(size_t size, void *user);
    void (*deallocate)(void *block, void *user);
    void *user;
} sphnb_allocator;

/** Progress callback: called at phase boundaries (fraction 0 and 1) and from
 *  the calling thread only. Return non-zero to abort the search, which then
 *  returns SPHNB_ERR_ABORTED. */
typedef int (*sphnb_progress_fn)(sphnb_phase phase, double fraction, void *user);

/** Context configuration. Always fill it with sphnb_config_init() first, then
 *  change the fields you need.
 *
 *  Binary compatibility: `size` (set by sphnb_config_init() to the size of
 *  the struct the caller was compiled with) tells the library which fields
 *  the caller has. New fields are only ever appended, so a program compiled
 *  against an older sphnb.h keeps working with a newer library: the fields
 *  its struct lacks take their defaults. sphnb_create() refuses a size that
 *  no version of this struct has (a config that sphnb_config_init() did not
 *  fill, or one from a newer sphnb.h than the library) with
 *  SPHNB_ERR_INVALID_ARGUMENT and a message giving both sizes. */
typedef struct sphnb_config {
    /** Size in bytes of the caller's struct; set by sphnb_config_init(),
     *  never by hand. */
    size_t size;
    /** Backend to use. Default SPHNB_BACKEND_AUTO. */
    sphnb_backend backend;
    /** Worker threads, 0 = one per online processor (the default). The result
     *  does not depend on it. */
    int threads;
    /** Upper bound in bytes for the pair and list outputs of one search,
     *  checked together, with the staging copy they are built from: 12 bytes
     *  a pair with SPHNB_SORTED, 8 without; with a pair sink 4 (sorted) or 0
     *  (the default order; 8 when lists are asked for too); 8 bytes a list entry. The
     *  same rule on every backend, so they refuse the same searches. 0 = the
     *  machine's physical memory (the default). A search whose output would
     *  exceed it fails with SPHNB_ERR_OUTPUT_TOO_LARGE before allocating it.
     *  Counts alone are never refused. */
    uint64_t output_limit_bytes;
    /** Allocator; all members NULL (the default) means malloc / free. */
    sphnb_allocator allocator;
    /** Optional progress callback and its user pointer. Default NULL. */
    sphnb_progress_fn progress;
    void *progress_user;
    /** GLSL backend: EGL device index to use, -1 = prefer a hardware device
     *  (default). The environment variable SPHNB_EGL_DEVICE overrides it;
     *  SPHNB_EGL_DEVICE=software forces Mesa's llvmpipe. */
    int glsl_device;
    /** GLSL backend: width K of a particle's row in the neighbour map. More
     *  neighbours than K are completed exactly (default 64). */
    int glsl_row_width;
    /** GLSL backend: 0 (default) completes rows longer than glsl_row_width
     *  exactly on the CPU. 1 keeps Zhao's fixed-width map instead: such a
     *  particle keeps its first glsl_row_width candidates (in cell order),
     *  so counts and lists are truncated, pairs are (i, j), i < j, with j in
     *  i's row, pair_count counts those, and sphnb_result::glsl says how many
     *  particles were truncated and by how much. Other backends ignore it. */
    int glsl_capped;
    /** Candidates kept between searches (a Verlet skin), as a fraction of
     *  the radius, 0 .. 1; 0 (the default) searches afresh every time. With
     *  s > 0 a search also keeps every pair within R = r (1 + s) and where
     *  the particles were. A later search on the same particles (count,
     *  sets, activation table and masks unchanged) with a radius r' whose
     *  particles each moved at most (R - r') / 2 since then only re-tests
     *  those candidates, each pair once: no grid, no sort, ~(1 + s)^3
     *  candidates a neighbour instead of a stencil's ~6, sorted output
     *  without sorting. Otherwise it keeps new ones, which costs 1.5-4
     *  times a plain search (a search at R and the rows). The answer is
     *  exact either way: bit for bit the search without a skin with
     *  SPHNB_SORTED (without it, in the order the candidates were found). Memory:
     *  4 bytes a candidate pair and 56 bytes a particle, kept until
     *  sphnb_reset() or sphnb_destroy(). Pays off for pairs and lists when
     *  particles take several searches to move (R - r) / 2, as in weakly
     *  compressible SPH (a CFL step on the speed of sound moves a particle
     *  ~1-2% of r); for counts alone it does not (bench/SETS_AND_REUSE.md).
     *  The candidates are re-tested in the caller's particle order (nearby
     *  indices for nearby particles are faster; a shuffled order measured
     *  about as much gain, its fresh searches being slower too). Re-tested
     *  pairs go to a pair sink in parts, without the array (unless lists
     *  are asked for too). Ignored with glsl_capped (whose rows are not
     *  complete). See sphnb_result::skin_reused. */
    double skin;
} sphnb_config;

/** The smallest sphnb_config a caller may pass: `size` up to and including
 *  `allocator`. */
#define SPHNB_CONFIG_MIN_SIZE (offsetof(sphnb_config, progress))

/** Fills the first `size` bytes of `cfg` with the defaults documented on each
 *  field and sets cfg->size = size. Called through sphnb_config_init(),
 *  which passes the size of the caller's struct.
 *  @errors SPHNB_ERR_INVALID_ARGUMENT (nothing written) when `size` is not
 *          the size of a version of sphnb_config (see sphnb_create()); the
 *          message is in sphnb_create_error().
 *  @pointer_lifetime Nothing is kept.
 *  @thread_safety Any thread. */
SPHNB_API sphnb_status sphnb_config_init_size(sphnb_config *cfg, size_t size);

/** Fills `cfg` with the defaults documented on each field, `size` included.
 *  Inline, so that the size is the one of the struct this program was
 *  compiled with.
 *  @errors None.
 *  @pointer_lifetime Nothing is kept.
 *  @thread_safety Any thread. */
static inline void sphnb_config_init(sphnb_config *cfg)
{
    sphnb_config_init_size(cfg, sizeof *cfg);
}

/** Caller's positions: `count` points, x y z contiguous within a point, one
 *  point every `stride` bytes (0 means 3 * sizeof(scalar), i.e. packed).
 *  A VTK float or double point array, or an array of particle structs, is
 *  used in place without copying. */
typedef struct sphnb_positions {
    const void *data;
    size_t count;
    sphnb_scalar type;
    size_t stride;
} sphnb_positions;

/** The most particles one search accepts (indices are 32-bit; the largest
 *  value is reserved). */
#define SPHNB_MAX_POINTS ((size_t)UINT32_MAX - 1u)

typedef struct sphnb_glsl_stats sphnb_glsl_stats;

/** The result of a search. Owned by the context: valid until the next
 *  sphnb_search() or sphnb_reset() on that context, or sphnb_destroy().
 *  Fields are only ever appended, and arrays whose length may grow between
 *  versions (the phases) are pointers with a count, so a caller built
 *  against an older sphnb.h reads the fields it knows. */
typedef struct sphnb_result {
    /** Number of particles searched. */
    size_t n;
    /** Number of unordered pairs (always filled, also for counts alone). */
    uint64_t pair_count;
    /** Largest and mean neighbour count (always filled). */
    uint32_t max_count;
    double mean_count;
    /** [n] neighbour counts if SPHNB_COUNTS was asked for, else NULL. */
    const uint32_t *counts;
    /** [2 * pair_count] pairs i0 j0 i1 j1 ... if SPHNB_PAIRS, else NULL. */
    const uint32_t *pairs;
    /** [n + 1] offsets into list_indices if SPHNB_LISTS, else NULL; the
     *  neighbours of i are list_indices[list_offsets[i] .. list_offsets[i+1]). */
    const uint64_t *list_offsets;
    /** [list_offsets[n]] neighbour indices if SPHNB_LISTS, else NULL. */
    const uint32_t *list_indices;
    /** Backend that ran (never AUTO) and why it was chosen (static string). */
    sphnb_backend backend;
    const char *backend_reason;
    /** Worker threads used. */
    int threads;
    /** Wall time of the whole search, in seconds. */
    double seconds;
    /** [phase_count] wall time of each phase (sphnb_phase), in seconds. An
     *  array of the context's, not of the struct, so that a later version
     *  with more phases keeps this struct's layout: a caller built against
     *  this header reads the phases it knows. Valid as long as the result;
     *  read only (not const only so that the backends fill it in place). */
    double *phase_seconds;
    int phase_count;
    /** Number of non-degenerate axes found (3, 2 for a sheet, 1 for a line,
     *  0 when all particles coincide). */
    int dimensions;
    /** Edge length of the grid cells used (>= radius; radius / 2 where the
     *  GLSL backend uses a 5-cell stencil; with smoothing lengths, the cells
     *  of one level of R: for counts alone over nested levels the coarsest,
     *  >= the largest R). */
    double cell_size;
    /** Statistics of the GLSL backend (zeros when another backend ran):
     *  see sphnb_glsl_stats. Never NULL in a result; valid as the result. */
    const sphnb_glsl_stats *glsl;
    /** Point sets searched (1 for sphnb_search()) and where each starts in
     *  the particle numbering of this result: particle k of set s is index
     *  set_offsets[s] + k in counts, pairs and lists; set_offsets[set_count]
     *  is n. The set of a neighbour j is the s with
     *  set_offsets[s] <= j < set_offsets[s + 1]. NULL after
     *  sphnb_search_labelled(), whose particles keep the caller's order. */
    int set_count;
    const size_t *set_offsets;
    /** With sphnb_config::skin: 1 when this search re-tested the candidates
     *  kept by an earlier one (0: it searched at the wider radius and kept
     *  new ones), the candidate pairs kept, and the largest distance a
     *  particle moved since they were found (0 when just found). */
    int skin_reused;
    uint64_t skin_candidates;
    double skin_displacement;
    /** [pair_count] with SPHNB_PAIRS | SPHNB_PAIR_FLAGS: which kernels hold
     *  pair k (SPHNB_PAIR_J_IN_I | SPHNB_PAIR_I_IN_J), else NULL. */
    const uint8_t *pair_flags;
    /** [pair_count] with SPHNB_PAIRS | SPHNB_PAIR_IMAGES: the periodic image
     *  of pair k (SPHNB_PAIR_IMAGE_K), else NULL. */
    const uint8_t *pair_images;
    /** The neighbour definition searched (SPHNB_DEFINITION_FIXED without
     *  smoothing lengths) and whether it was strict (sphnb_set_strict()). */
    int definition;
    int strict;
} sphnb_result;

/** Creates a context from `cfg` (copied; `cfg` may be freed afterwards).
 *  @param cfg  configuration, NULL for the defaults.
 *  @param out  receives the new context, or NULL on failure.
 *  @errors SPHNB_ERR_INVALID_ARGUMENT (out NULL, cfg->size not the size of
 *          a version of sphnb_config -- at least SPHNB_CONFIG_MIN_SIZE, at
 *          most sizeof(sphnb_config) of the library, ending after a field on
 *          a multiple of the struct's alignment --, unknown backend, half an
 *          allocator, threads < 0), SPHNB_ERR_OUT_OF_MEMORY,
 *          SPHNB_ERR_BACKEND_UNAVAILABLE (GLSL asked for and not usable; the
 *          reason is in sphnb_create_error()).
 *  @pointer_lifetime `cfg` is copied; the allocator and progress callback
 *          it names (and their user pointers) are used until sphnb_destroy().
 *  @thread_safety Any thread. */
SPHNB_API sphnb_status sphnb_create(const sphnb_config *cfg, sphnb_context **out);

/** Frees a context and everything it owns, its last result included.
 *  NULL is accepted and does nothing. Safe during process exit, in any
 *  order of library finalisation (see "Threads the library owns" above).
 *  @errors None.
 *  @pointer_lifetime Every pointer the context gave out (results, messages)
 *          is invalid afterwards; arrays taken with sphnb_take_output() are
 *          the caller's and stay valid.
 *  @thread_safety Not concurrently with other calls on the same context;
 *  from any thread, not only the one that created the context. */
SPHNB_API void sphnb_destroy(sphnb_context *ctx);

/** Frees the last result and the memory the context keeps between searches
 *  (a context reuses its buffers, so a solver searching every step pays for
 *  allocation once); the context stays usable.
 *  @errors None.
 *  @pointer_lifetime The last result and its arrays are invalid afterwards.
 *  @thread_safety Not concurrently with other calls on the same context. */
SPHNB_API void sphnb_reset(sphnb_context *ctx);

/** Periodic axes for sphnb_set_periodic_box() (combine with |). */
enum {
    SPHNB_PERIODIC_X = 1u << 0,
    SPHNB_PERIODIC_Y = 1u << 1,
    SPHNB_PERIODIC_Z = 1u << 2
};

/** Makes the following searches on `ctx` periodic along `axes` (any of
 *  SPHNB_PERIODIC_X | _Y | _Z; 0 turns periodicity off, the default) in the
 *  box `bounds` = {xmin, xmax, ymin, ymax, zmin, zmax} (VTK's bounds order).
 *
 *  Neighbour definition with a box: on a periodic axis L = max - min (in
 *  double). Particles i != j are neighbours when, for some k in {-1, 0, 1}
 *  on each periodic axis (k = 0 on the others), with
 *  t = ((double)x[i] - (double)x[j]) + k * L per axis,
 *  t_x*t_x + t_y*t_y + t_z*t_z <= r*r, in IEEE double, left to right, without
 *  fused multiply-add. A pair counts once (one entry in pairs, lists and
 *  counts), whatever number of images fall within r. On axes that are not
 *  periodic the bounds are ignored (they may be anything, NaN included).
 *
 *  Points must lie in [min, max] on every periodic axis, both ends allowed
 *  (x == max is the same place as x == min): nothing is wrapped, because a
 *  wrap would change the caller's coordinates and with them the exact
 *  distances. A point outside fails the search with
 *  SPHNB_ERR_INVALID_ARGUMENT naming it ("positions[17].x = 1.5 is outside
 *  the periodic box [0, 1]"); wrap such points yourself first, e.g.
 *  x -= L * floor((x - min) / L), then clamp to [min, max].
 *  A search also requires 2r <= L on every periodic axis: a larger radius
 *  would need several images of one pair, and fails with
 *  SPHNB_ERR_INVALID_RADIUS.
 *
 *  The image of each pair: ask for SPHNB_PAIRS | SPHNB_PAIR_IMAGES
 *  (result->pair_images, SPHNB_PAIR_IMAGE_K), e.g. to draw a pair across a
 *  face to the image of j, or to take the minimum-image vector in a force
 *  loop.
 *
 *  Backends: both exact. The CPU backend's cell walk wraps round the faces
 *  (AUTO picks it for periodic boxes). The GLSL backend, asked for by name,
 *  searches the particles together with the images x + k L of those within
 *  r of a face (as candidates only), and its pairs are decided again on the
 *  CPU from the particles' own coordinates by the nearest image: the CPU
 *  backend's answer, bit for bit with SPHNB_SORTED, at the cost of the
 *  images (~6 r / L of the particles for a cube) and of deciding every
 *  candidate on the CPU; no skin there. With sphnb_config::skin > 0 the kept
 *  candidates serve periodic searches in the same box too: displacements
 *  are measured by the nearest image, so a particle that crossed a face
 *  (and was wrapped back) moved a little; the wider radius must also fit
 *  (2 r (1 + skin) <= L) and the box be within ~10^4 r of the origin and in
 *  length (so that its image shifts round far below r), else the search
 *  runs without the skin (with
 *  smoothing lengths: 2 (1 + skin) max R <= L). The box applies to sphnb_search(),
 *  sphnb_search_sets() and sphnb_search_labelled(), every output and a pair
 *  sink alike.
 *
 *  @param bounds  six doubles, read during the call (copied); may be NULL
 *                 when axes is 0.
 *  @param axes    bit mask of periodic axes.
 *  @errors SPHNB_ERR_INVALID_ARGUMENT for unknown axis bits, NULL bounds with
 *          axes != 0, a NaN or infinite bound on a periodic axis, or
 *          max <= min on a periodic axis (the message says which); the
 *          previous box is then kept.
 *  @pointer_lifetime `bounds` is not kept.
 *  @thread_safety Not concurrently with other calls on the same context. */
SPHNB_API sphnb_status sphnb_set_periodic_box(sphnb_context *ctx, const double bounds[6],
                                              unsigned axes);

/** Neighbour definitions with per-particle smoothing lengths
 *  (sphnb_set_smoothing_lengths()). With R_i = K * h_i in double and d2 the
 *  squared distance of the definition above (periodic: of the nearest
 *  image), j is a neighbour of i when: */
typedef enum sphnb_definition {
    /** d2 <= r * r with the search's radius r (no smoothing lengths). */
    SPHNB_DEFINITION_FIXED = 0,
    /** d2 <= R_i * R_i: the particles inside i's kernel (SPH density,
     *  SPLASH's neighbour number, Gadget-4's density loop). Directed. */
    SPHNB_DEFINITION_GATHER = 1,
    /** d2 <= R_j * R_j: the particles whose kernel holds i. Directed. */
    SPHNB_DEFINITION_SCATTER = 2,
    /** d2 <= R_i * R_i or d2 <= R_j * R_j: either kernel (SWIFT, Gadget-2,
     *  Phantom, pysph force loops). Symmetric. */
    SPHNB_DEFINITION_SYMMETRIC = 3,
    /** d2 <= M * M with M = 0.5 * (R_i + R_j) (Monaghan's h_ij). Symmetric. */
    SPHNB_DEFINITION_MEAN = 4
} sphnb_definition;

/** Gives the following searches on `ctx` one smoothing length per particle,
 *  h[k] at `h + k * stride` bytes, and a neighbour definition over the
 *  kernel radii R_k = support * h[k] (computed in double; a float32 h is
 *  widened exactly). Each comparison is `<=`, or `<` after
 *  sphnb_set_strict(ctx, 1); self is never a neighbour, coincident
 *  particles are. NULL `h` (or SPHNB_DEFINITION_FIXED) turns them off, the
 *  default; the search's radius argument is then r.
 *
 *  With smoothing lengths, a search's `radius` argument must be 0 (the radii
 *  are the R_k). Every search then reads h for its particles: sphnb_search()
 *  and sphnb_search_labelled() in the caller's order, sphnb_search_sets() in
 *  the result's numbering (set after set). Output:
 *    - counts: per particle, under the definition (gather: the particles in
 *      its kernel; scatter: the kernels it lies in);
 *    - symmetric, mean: pairs are unordered (i, j), i < j, in the order they
 *      were found (deterministic, the same for every thread count) or with
 *      SPHNB_SORTED by i then j; lists hold both ends;
 *    - gather, scatter: list i holds the neighbours of i; pairs are the
 *      ordered (i, j) with j a neighbour of i (i > j happens), by i then j,
 *      and result->pair_count is their number (the sum of the counts); with
 *      SPHNB_PAIR_FLAGS, the unordered pairs with their flags instead (in
 *      the order found, or sorted with SPHNB_SORTED);
 *    - lists are always in ascending index order.
 *  The search costs what the neighbours cost, not what the largest h costs:
 *  particles are searched by levels of R (each level on a grid of its own
 *  width, against itself and the levels of smaller R, the pair test with
 *  each particle's R in the CPU kernels), and the candidates are decided
 *  exactly in double. Point sets, masks (applied per
 *  direction, as with a fixed radius), periodic boxes (2 max R_k <= L
 *  required), a pair sink and both backends apply. With sphnb_config::skin
 *  = s > 0: a search keeps every pair within (1 + s) max(R_i, R_j) (with
 *  point sets or masks, those active in some direction), the positions, the
 *  R and the roles, and later searches with the same roles whose R plus
 *  twice the largest displacement stay within each particle's (1 + s) R
 *  then only decide those pairs again, whatever the definition
 *  (result->skin_reused; h may change between steps: the condition takes
 *  each particle's R now). Exact either way (with SPHNB_SORTED bit for bit).
 *  Counts alone under gather, scatter or symmetric without sets or masks
 *  (on the CPU) are searched afresh, which is faster than deciding kept
 *  pairs, and leave the kept pairs for the next search.
 *  Memory: 8 bytes a kept pair and 32 a particle (40 with sets or masks).
 *
 *  @param h           the smoothing lengths; kept and read at every search,
 *                     so it must stay valid and unchanged until the next
 *                     call of this function or sphnb_destroy().
 *  @param type        SPHNB_FLOAT32 or SPHNB_FLOAT64.
 *  @param stride      bytes from one value to the next (0: packed).
 *  @param support     K, finite and > 0 (Gadget's hsml: 1; Phantom's cubic
 *                     spline: 2; SWIFT's h: its kernel gamma).
 *  @param definition  SPHNB_DEFINITION_GATHER .. SPHNB_DEFINITION_MEAN.
 *  @errors SPHNB_ERR_INVALID_ARGUMENT for an unknown type or definition, a
 *          stride that is not a multiple of the scalar size, h not aligned
 *          to it, or a support that is not finite and > 0 (the previous
 *          setting is then kept). A search fails with
 *          SPHNB_ERR_INVALID_RADIUS naming the particle whose h is <= 0,
 *          NaN or infinite, or whose R overflows, and for a radius other
 *          than 0.
 *  @pointer_lifetime `h` is kept (see above).
 *  @thread_safety Not concurrently with other calls on the same context. */
SPHNB_API sphnb_status sphnb_set_smoothing_lengths(sphnb_context *ctx, const void *h,
                                                   sphnb_scalar type, size_t stride,
                                                   double support, sphnb_definition definition);

/** Strict inequality for the following searches on `ctx`: neighbours are
 *  those with d2 < r * r (or < R * R, < M * M with smoothing lengths)
 *  instead of <=, as SWIFT, Gadget-2, Phantom and pysph test. 0 (the
 *  default) turns it off. Exact: d2 < b in double is d2 <= the largest
 *  double below b.
 *  @errors None.
 *  @thread_safety Not concurrently with other calls on the same context. */
SPHNB_API void sphnb_set_strict(sphnb_context *ctx, int strict);

/** Finds the neighbours of every particle within `radius`.
 *  @param ctx     the context.
 *  @param pos     the positions; read during the call only, never kept.
 *  @param radius  the search radius r, finite and > 0.
 *  @param what    SPHNB_COUNTS, SPHNB_PAIRS and/or SPHNB_LISTS (at least one).
 *  @param result  receives a pointer to the result (owned by the context).
 *  @errors SPHNB_ERR_INVALID_ARGUMENT (also for a stride that is not a
 *          multiple of the scalar size, or data not aligned to it),
 *          SPHNB_ERR_NONFINITE_POSITION,
 *          SPHNB_ERR_INVALID_RADIUS, SPHNB_ERR_TOO_MANY_POINTS (count above
 *          SPHNB_MAX_POINTS), SPHNB_ERR_OUTPUT_TOO_LARGE,
 *          SPHNB_ERR_OUT_OF_MEMORY, SPHNB_ERR_BACKEND_UNAVAILABLE,
 *          SPHNB_ERR_BACKEND_FAILURE, SPHNB_ERR_ABORTED. On error *result is
 *          NULL, the previous result is gone and sphnb_last_error() says what
 *          was wrong. count == 0 is valid and gives an empty result.
 *  @pointer_lifetime *result and every array in it stay valid until the next
 *          sphnb_search(), sphnb_reset() or sphnb_destroy() on `ctx`.
 *  @thread_safety A context is used by one thread at a time; different
 *          contexts may search concurrently. */
SPHNB_API sphnb_status sphnb_search(sphnb_context *ctx, const sphnb_positions *pos,
                                    double radius, unsigned what,
                                    const sphnb_result **result);

/** The arrays of a result that sphnb_take_output() hands over. */
typedef enum sphnb_output {
    SPHNB_OUTPUT_COUNTS = 0,       /**< result->counts, uint32_t [n] */
    SPHNB_OUTPUT_PAIRS = 1,        /**< result->pairs, uint32_t [2 * pair_count] */
    SPHNB_OUTPUT_LIST_OFFSETS = 2, /**< result->list_offsets, uint64_t [n + 1] */
    SPHNB_OUTPUT_LIST_INDICES = 3, /**< result->list_indices, uint32_t [list_offsets[n]] */
    SPHNB_OUTPUT_PAIR_FLAGS = 4,   /**< result->pair_flags, uint8_t [pair_count] */
    SPHNB_OUTPUT_PAIR_IMAGES = 5   /**< result->pair_images, uint8_t [pair_count] */
} sphnb_output;

/** Takes one array of the last result away from the context, so that it
 *  outlives the next search and sphnb_destroy() without a copy (VTK arrays
 *  adopting the pairs as line connectivity, a solver keeping the lists).
 *  The array lies inside one block of the context's allocator, which the
 *  caller now owns and frees exactly once with that allocator's deallocate
 *  (free() when the config left the allocator NULL), from any thread, at any
 *  time, before or after sphnb_destroy(). The context never touches it again.
 *
 *  @param ctx    the context whose last search succeeded.
 *  @param which  the array.
 *  @param data   receives the array (the pointer the result held).
 *  @param block  receives the allocator block to free (`data` lies inside it,
 *                not necessarily at its start).
 *  @errors SPHNB_ERR_INVALID_ARGUMENT (nothing handed over, *data and *block
 *          NULL) when the last result does not hold that array: not asked
 *          for, given to a pair sink, already taken, or the last search
 *          failed; or for an unknown `which` or NULL data / block.
 *  @pointer_lifetime The result's pointer to the array becomes NULL; the
 *          other arrays of the result stay as they were.
 *  @thread_safety Not concurrently with other calls on the same context. */
SPHNB_API sphnb_status sphnb_take_output(sphnb_context *ctx, sphnb_output which, void **data,
                                         void **block);

/** Message for the last failed call on `ctx` ("positions[1042].y is NaN"),
 *  or "" when the last call succeeded.
 *  @errors None.
 *  @pointer_lifetime Valid until the next call on `ctx`.
 *  @thread_safety As for the context. */
SPHNB_API const char *sphnb_last_error(const sphnb_context *ctx);

/** Message for the last failed sphnb_create() on this thread, "" if none.
 *  Also the message of a failed sphnb_config_init_size().
 *  @errors None.
 *  @pointer_lifetime Valid until the next sphnb_create() on this thread.
 *  @thread_safety Any thread (thread-local storage). */
SPHNB_API const char *sphnb_create_error(void);

/** Name of a status code ("SPHNB_ERR_INVALID_RADIUS"); "unknown status" for
 *  values outside the enum.
 *  @errors None. @pointer_lifetime Static. @thread_safety Any thread. */
SPHNB_API const char *sphnb_status_string(sphnb_status status);

/* ======================================================================== */
/* 2. Point sets and masks                                                  */
/* Several sets (fluid, boundary, ...), an activation table saying which    */
/* set looks for neighbours in which, and per-particle roles.               */
/* ======================================================================== */

/** Roles of a particle in sphnb_point_set::mask (combine with |). A particle
 *  without SPHNB_MASK_QUERY gets no neighbours (count 0, empty list); one
 *  without SPHNB_MASK_CANDIDATE is nobody's neighbour. 0 takes it out. */
enum {
    SPHNB_MASK_QUERY = 1u << 0,
    SPHNB_MASK_CANDIDATE = 1u << 1
};

/** The most point sets one search takes. */
#define SPHNB_MAX_SETS 32

/** One point set of sphnb_search_sets(): its own position array (used in
 *  place, never copied into one buffer) and an optional per-particle mask of
 *  SPHNB_MASK_* flags (NULL: every particle is query and candidate). */
typedef struct sphnb_point_set {
    sphnb_positions positions;
    const uint8_t *mask;
} sphnb_point_set;

/** Finds neighbours across several point sets, in the manner of
 *  CompactNSearch's activation table: `active[q * set_count + c]` non-zero
 *  means particles of set q (as queries) look for neighbours in set c (as
 *  candidates). A fluid set 0 with a boundary set 1 that needs fluid-fluid and
 *  fluid-boundary neighbours but not boundary-boundary ones passes
 *  {1, 1, 1, 0}. `active` NULL means every combination. Masks take single
 *  particles out as queries and/or candidates.
 *
 *  Particles are numbered set after set (see sphnb_result::set_offsets).
 *  counts[i] is the number of neighbours j of i with i -> j active (set
 *  combination and masks); list i holds those j ascending; pairs holds every
 *  unordered pair (i, j), i < j, active in at least one direction. The
 *  distance test is the one of sphnb_search(); with one set, no mask and
 *  every combination active the answer is sphnb_search()'s. Pairs searched
 *  in neither direction are never tested.
 *
 *  @param sets       set_count point sets (1 .. SPHNB_MAX_SETS); read during
 *                    the call only.
 *  @param active     set_count * set_count flags, or NULL for all.
 *  @errors those of sphnb_search(), and SPHNB_ERR_INVALID_ARGUMENT for a
 *          bad set count or NULL sets (mask bits other than the two flags
 *          are ignored); the message
 *          names the set ("sets[1].positions[7].z is NaN"). Both backends
 *          take tables and masks and give the same result, bit for bit;
 *          the GLSL backend leaves the particles in no active relation out
 *          of its passes.
 *  @pointer_lifetime As sphnb_search().
 *  @thread_safety As sphnb_search(). */
SPHNB_API sphnb_status sphnb_search_sets(sphnb_context *ctx, const sphnb_point_set *sets,
                                         int set_count, const uint8_t *active, double radius,
                                         unsigned what, const sphnb_result **result);

/** sphnb_search_sets() for particles labelled by set, as SPH files and
 *  VTK arrays have them: one array of positions, `set_of[i]` the set of
 *  particle i (0 .. set_count - 1), and results in the caller's particle
 *  order. The library groups the particles by set and maps the results back
 *  itself, so no front end regroups or remaps: counts[i], list i and the
 *  pairs (i, j), i < j, in an order that is deterministic for a given input
 *  (with SPHNB_SORTED: sorted by i then j), all name the caller's indices.
 *  The answer is sphnb_search_sets()'s on the sets gathered in order, renamed
 *  to the caller's indices.
 *
 *  When each set is one run of consecutive particles (set ids sorted, as in
 *  files written set after set), the positions and mask are searched in
 *  place and nothing is copied or renamed; otherwise the positions and the
 *  mask are gathered (one copy, 3 scalars and a byte a particle) and the
 *  results renamed (and with SPHNB_SORTED re-sorted; about 8 bytes a pair
 *  and 16 a particle while it runs). A pair sink then receives the pairs after the search, in
 *  blocks, from an array built for it.
 *
 *  @param pos        the positions of all particles; read during the call.
 *  @param set_of     [pos->count] set ids, or NULL: every particle in set 0.
 *  @param set_count  1 .. SPHNB_MAX_SETS; sets without particles are allowed.
 *  @param active     set_count * set_count flags as in sphnb_search_sets()
 *                    (active[q * set_count + c]: set q looks in set c), or
 *                    NULL for all.
 *  @param mask       [pos->count] SPHNB_MASK_* flags in the caller's order,
 *                    or NULL (every particle is query and candidate).
 *  @errors those of sphnb_search(), and SPHNB_ERR_INVALID_ARGUMENT for a
 *          set_count out of range or a set id not below set_count (the
 *          message names the first such particle: "set_of[1042] is 7, but
 *          set_count is 3"). A non-finite position is named by the caller's
 *          index ("positions[1042].y is NaN").
 *  @pointer_lifetime As sphnb_search(); result->set_offsets is NULL (the
 *          particles keep the caller's order), result->set_count is set_count.
 *  @thread_safety As sphnb_search(). */
SPHNB_API sphnb_status sphnb_search_labelled(sphnb_context *ctx, const sphnb_positions *pos,
                                             const uint8_t *set_of, int set_count,
                                             const uint8_t *active, const uint8_t *mask,
                                             double radius, unsigned what,
                                             const sphnb_result **result);

/** What the text of an activation table said (sphnb_parse_table()). */
typedef enum sphnb_table_kind {
    /** Empty text, or "auto": the front end's default rule (the table is
     *  filled with every combination, which the front end may narrow). */
    SPHNB_TABLE_DEFAULT = 0,
    /** "all": every combination. */
    SPHNB_TABLE_ALL = 1,
    /** A list of query:candidate items. */
    SPHNB_TABLE_LIST = 2
} sphnb_table_kind;

/** Reads an activation table from text, the one grammar that front ends
 *  share (sphnb-search --active, the ParaView filter's ActivePairs):
 *
 *    ""  or "auto"    the front end's default (SPHNB_TABLE_DEFAULT)
 *    "all"            every combination (SPHNB_TABLE_ALL)
 *    "0:0, 0:1; 1:0"  these query:candidate combinations, and no others;
 *                     items separated by commas, semicolons or blanks,
 *                     blanks allowed around ':'; an id is an integer
 *                     (sign allowed) or * for every set
 *
 *  Keywords in any case; "(auto)" is "auto".
 *
 *  @param text      the table, NULL as "".
 *  @param set_ids   [set_count] the id by which text names set s (a Type or
 *                   Mk value), or NULL: set s is named s.
 *  @param set_count 1 .. SPHNB_MAX_SETS.
 *  @param active    receives set_count * set_count flags for
 *                   sphnb_search_sets() / sphnb_search_labelled(); left
 *                   alone on error.
 *  @param kind      receives what the text was, or NULL.
 *  @param unmatched receives how many items name an id that no set has
 *                   (they switch nothing on; not an error), or NULL.
 *  @param message   receives, on error, what is wrong ("expected Auto, All,
 *                   or query:candidate pairs ..., not '0-1' (at character
 *                   1)"); on success with unmatched items, which ("4:5 names
 *                   no set 4"); else "". NULL or capacity 0: no message.
 *  @errors SPHNB_ERR_INVALID_ARGUMENT for text outside the grammar, active
 *          NULL or set_count out of range.
 *  @pointer_lifetime Nothing is kept.
 *  @thread_safety Any thread. */
SPHNB_API sphnb_status sphnb_parse_table(const char *text, const int64_t *set_ids, int set_count,
                                         uint8_t *active, sphnb_table_kind *kind, int *unmatched,
                                         char *message, size_t capacity);

/* ======================================================================== */
/* 3. Stepping: a pair sink, and the skin between searches                  */
/* The skin is a config field (sphnb_config::skin).                         */
/* ======================================================================== */

/** Pair sink (see sphnb_set_pair_sink()): receives `count` pairs, 2 * count
 *  indices (i, j), valid during the call only. Called from the thread that
 *  called the search, never from worker threads. Return non-zero to stop the
 *  search, which then returns SPHNB_ERR_ABORTED. */
typedef int (*sphnb_pair_sink_fn)(const uint32_t *pairs, size_t count, void *user);

/** Hands the pairs of the following searches on `ctx` to `sink` in blocks,
 *  instead of one array: result->pairs is then NULL and pair_count still
 *  says how many there were. The blocks come in the order result->pairs
 *  would have (the backend's, or sorted with SPHNB_SORTED), so a sink that
 *  writes them out in turn writes what the array would hold. The CPU backend
 *  then never holds all pairs at once (1M particles, 14M pairs: 110 MB less
 *  memory; in the default order and without lists the search is a single
 *  pass, except where one grid cell alone tests more than 4M candidate
 *  pairs; sorted, in blocks of at most a few million pairs); other backends build the array and the
 *  front end hands it over. So a tool writing pairs to a file, or a solver
 *  folding them into its own structure, skips building the array. NULL
 *  `sink` goes back to arrays (the default). A search whose sink stops it
 *  has delivered only a part of its pairs.
 *  @errors SPHNB_OK always.
 *  @pointer_lifetime `user` is passed to `sink` as it is; both are kept
 *          until changed or the context is destroyed.
 *  @thread_safety Not concurrently with other calls on the same context. */
SPHNB_API sphnb_status sphnb_set_pair_sink(sphnb_context *ctx, sphnb_pair_sink_fn sink,
                                           void *user);

/* ======================================================================== */
/* 4. Diagnostics and names                                                 */
/* Phase times are in sphnb_result::phase_seconds; what the GLSL backend    */
/* did, its stage times included, in sphnb_result::glsl.                    */
/* ======================================================================== */

/** Timed stages of a GLSL search, indexing sphnb_glsl_stats::pass_seconds. */
typedef enum sphnb_glsl_pass {
    SPHNB_GLSL_UPLOAD = 0,        /**< cell coordinates and in-cell positions to textures */
    SPHNB_GLSL_GRID_MAP = 1,      /**< cell key per particle */
    SPHNB_GLSL_SORT = 2,          /**< bitonic sort of (key, index) */
    SPHNB_GLSL_CELL_RANGES = 3,   /**< sorted-slot ranges of each cell's stencil rows */
    SPHNB_GLSL_REORDER = 4,       /**< positions gathered into cell order */
    SPHNB_GLSL_NEIGHBOUR_MAP = 5, /**< neighbour rows and exact counts (all draws) */
    SPHNB_GLSL_READBACK = 6,      /**< neighbour map read back to the CPU */
    SPHNB_GLSL_COMPLETE = 7,      /**< CPU: band re-decided, long rows completed */
    SPHNB_GLSL_PASS_COUNT_OF = 8  /**< number of stages, not a stage */
} sphnb_glsl_pass;

/** What the GLSL backend did in a search (sphnb_result::glsl; zeros when
 *  another backend ran). Owned by the context, valid as the result. Fields
 *  are only ever appended. */
struct sphnb_glsl_stats {
    /** Candidate pairs, each (i, j) seen from i, whose float squared
     *  distance fell within the rounding band around r*r and that were
     *  re-decided in double on the CPU. */
    uint64_t redecided;
    /** Particles whose neighbours the CPU found exactly: those with more
     *  candidates than the row holds (glsl_row_width; on a hardware GPU the
     *  row is first widened by up to 16 draws of 28), or all n when the
     *  domain is too wide for the GPU's 63-bit cell keys or N for its
     *  largest textures. */
    uint64_t cpu_particles;
    /** With sphnb_config::glsl_capped only: particles whose row was cut to
     *  glsl_row_width, and the candidates cut off them in all (neighbours,
     *  plus the few that lay within the rounding band and were not
     *  decided). */
    uint64_t truncated_particles;
    uint64_t truncated_candidates;
    /** [pass_count] seconds of each stage (sphnb_glsl_pass), GPU stages
     *  measured up to glFinish. */
    const double *pass_seconds;
    int pass_count;
};

/** Name of a backend: "auto", "cpu" or "glsl"; "unknown" otherwise.
 *  @errors None. @pointer_lifetime Static. @thread_safety Any thread. */
SPHNB_API const char *sphnb_backend_name(sphnb_backend backend);

/** Whether a backend was compiled into this library (1) or not (0). CPU
 *  and AUTO always are. It does not probe for a GPU.
 *  @errors None. @pointer_lifetime Nothing is kept. @thread_safety Any thread. */
SPHNB_API int sphnb_backend_compiled(sphnb_backend backend);

/** Version string, e.g. "0.1.0".
 *  @errors None. @pointer_lifetime Static. @thread_safety Any thread. */
SPHNB_API const char *sphnb_version(void);

#ifdef __cplusplus
}
#endif

#endif /* SPHNB_SPHNB_H */
