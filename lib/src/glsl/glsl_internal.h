/*
 * Private declarations of the GLSL backend (lib/src/glsl/):
 *   glsl_egl.c     the library's GL thread, EGL device choice, context, GLEW,
 *                  and the cheap once-per-process probe that AUTO uses;
 *   glsl_passes.c  the GL side of a search (textures, programs, the passes),
 *                  run on the GL thread;
 *   glsl_backend.c the backend table entry: grid set-up, the exact completion
 *                  of the GPU's neighbour map on the calling thread, output.
 */
#ifndef SPHNB_GLSL_INTERNAL_H
#define SPHNB_GLSL_INTERNAL_H

#include "internal.h"

#include <stddef.h>
#include <stdint.h>

/* Neighbour ranks one neighbour-map draw writes (7 RGBA32UI attachments). */
#define SPHNB_GLSL_CHUNK 28
/* Stencil rows at most (5 x 5 for a 3D grid of cells r / 2), and with the
 * per-cell ranges of cellRanges.frag (3 x 3, cells of r). */
#define SPHNB_GLSL_MAX_ROWS 25
#define SPHNB_GLSL_MAX_SPARSE_ROWS 9

/* ---- the GL thread (glsl_egl.c) ---- */

typedef struct sphnb_gl_worker sphnb_gl_worker;

/* Starts the thread, makes an EGL context current on it and builds the
 * programs. On failure returns SPHNB_ERR_BACKEND_UNAVAILABLE with the reason
 * in `message` and *out NULL. `device` is sphnb_config.glsl_device. Uses
 * malloc (the worker is not part of any search's memory). */
sphnb_status sphnb__gl_worker_start(int device, sphnb_gl_worker **out, char *message,
                                    size_t message_size);
/* Runs fn(arg) on the GL thread and waits for it; returns 1. Returns 0 with
 * the reason in `message`, without running fn, once the worker is retired:
 * the process is exiting (the exit hook stopped the thread) or is a child
 * of fork(). */
int sphnb__gl_worker_run(sphnb_gl_worker *w, void (*fn)(void *arg), void *arg, char *message,
                         size_t message_size);
/* Stops the thread and frees everything it owns. NULL is accepted. After the
 * exit hook (or in a forked child) it frees host memory only and makes no
 * EGL or GL call. Safe from any thread but the GL thread itself. */
void sphnb__gl_worker_stop(sphnb_gl_worker *w);
/* GL-side state of the worker (glsl_passes.c), valid on the GL thread. */
struct sphnb_gl_state *sphnb__gl_worker_state(sphnb_gl_worker *w);
/* Human-readable description of the device and context ("llvmpipe ..."). */
const char *sphnb__gl_worker_description(const sphnb_gl_worker *w);
int sphnb__gl_worker_is_software(const sphnb_gl_worker *w);
int sphnb__gl_worker_max_texture(const sphnb_gl_worker *w);

/* Process-wide EGL probe for AUTO, done once, lazily, without creating a
 * context: 0 no EGL device at all, 1 only software devices, 2 a hardware
 * device exists. */
int sphnb__gl_probe(void);

/* ---- the passes (glsl_passes.c, run on the GL thread) ---- */

typedef struct sphnb_gl_state sphnb_gl_state;

/* Builds the programs and the empty vertex array; NULL and a message on
 * failure. */
sphnb_gl_state *sphnb__gl_state_create(const char *version_line, char *message,
                                       size_t message_size);
void sphnb__gl_state_destroy(sphnb_gl_state *gs);

/* One search as the GL thread sees it. Every buffer is allocated by the
 * calling thread (the configured allocator is never called from the GL
 * thread). */
typedef struct sphnb_gl_job {
    /* geometry */
    uint32_t n;           /* particles */
    uint32_t size;        /* power-of-two sort size >= n */
    int width_log2;       /* textures are 2^width_log2 wide ... */
    uint32_t height;      /* ... and height rows (width * height == size) */
    uint32_t used_rows;   /* rows holding the first n slots */
    /* grid */
    uint32_t field_shift[3];
    int row_count;
    uint32_t row_low[SPHNB_GLSL_MAX_ROWS][2], row_high[SPHNB_GLSL_MAX_ROWS][2]; /* hi, lo */
    int32_t row_cell[SPHNB_GLSL_MAX_ROWS][2];
    float band_low, band_high;
    /* smoothing.c's level searches (in->candidate_R): each particle's
     * (R / h)^2 rides in its offsets' fourth component, and a pair's band
     * is max of its ends' +- band_tol */
    int per_particle;
    float band_tol;
    float wrap; /* 4 x cells per radius: field-0 cell coordinates ride along modulo this */
    /* dense cell-start table over the whole key space (else per-cell ranges) */
    int dense;
    uint32_t table_size;   /* keys in the table */
    int table_width_log2;
    uint32_t table_height;
    /* uploads, [used_rows * width * 4] each (slots >= n may hold anything) */
    const uint32_t *cell_coords;
    const float *offsets;
    /* point sets / masks: `filtered` 1 when roles matter; roles then holds
     * [used_rows * width * 2]: per slot the candidate sets it queries (its
     * activation row, 0 without the query role) and its own set bit (0
     * without the candidate role) */
    int filtered;
    const uint32_t *roles;
    /* read back: [used_rows * width * 4] per attachment */
    uint32_t *indices[7];
    uint32_t *meta;
    uint32_t *sorted; /* for overflow completion */
    /* what to do: 0 = all passes up to neighbour-map draw 0, 1 = draw `chunk`,
     * 2 = read back the sorted entries */
    int op;
    uint32_t chunk;
    /* results */
    int failed;
    char message[SPHNB_ERROR_CAPACITY];
    double seconds[SPHNB_GLSL_PASS_COUNT_OF];
} sphnb_gl_job;

/* Row-major texel index of slot `s` in a 2^width_log2 wide slot texture:
 * 4 x 4 tiles of 16 consecutive slots, tiles row by row (as texelOf() in
 * shaders/slotLayout.glsl). */
static inline size_t sphnb__glsl_texel(size_t s, int width_log2)
{
    size_t tile = s >> 4, shift = (size_t)width_log2 - 2;
    size_t column = ((tile & (((size_t)1 << shift) - 1)) << 2) | (s & 3);
    size_t row = ((tile >> shift) << 2) | ((s >> 2) & 3);
    return (row << width_log2) | column;
}

/* Runs job->op on the GL thread (through sphnb__gl_worker_run). */
void sphnb__gl_run_job(sphnb_gl_state *gs, sphnb_gl_job *job);

#endif /* SPHNB_GLSL_INTERNAL_H */
