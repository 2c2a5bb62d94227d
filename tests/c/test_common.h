/*
 * Shared helpers of the C tests: the double-precision brute force that every
 * search result is compared with, point-set generators, a result checker and
 * a counting allocator that can fail on demand.
 *
 * The brute force (test_reference.c) is compiled with -ffp-contract=off and
 * decides exactly as the neighbour definition in sphnb.h says:
 *   dx = (double)xi - (double)xj (likewise dy, dz),
 *   d2 = dx*dx + dy*dy + dz*dz (left to right), neighbour iff d2 <= r*r, i != j.
 */
#ifndef SPHNB_TEST_COMMON_H
#define SPHNB_TEST_COMMON_H

#include "sphnb/sphnb.h"

#include <pthread.h>
#include <stddef.h>
#include <stdint.h>

/* ---- reference (brute force) ---- */

typedef struct ref_result {
    size_t n;
    uint64_t pair_count; /* unordered pairs */
    uint32_t max_count;
    double mean_count;
    uint32_t *counts;  /* [n] */
    uint64_t *offsets; /* [n + 1] CSR */
    uint32_t *indices; /* [offsets[n]] ascending per particle */
} ref_result;

/* Brute force over `pos` (same layout rules as sphnb_search: stride 0 means
 * packed). Uses the plain O(N^2) double loop for n <= 8192 (or when
 * force_quadratic), otherwise the same test after sorting by x, stopping a
 * row once fl(dx*dx) > r*r -- exact, because adding non-negative doubles
 * never decreases a rounded sum. Returns 0 on success. */
int ref_search(const sphnb_positions *pos, double r, ref_result *out);
int ref_search_quadratic(const sphnb_positions *pos, double r, ref_result *out);
int ref_search_sweep(const sphnb_positions *pos, double r, ref_result *out);
void ref_free(ref_result *ref);

/* The neighbour decision for one pair, as the reference makes it. */
int ref_is_neighbour(double xi, double yi, double zi, double xj, double yj, double zj,
                     double r);

/* The periodic brute force (sphnb_set_periodic_box's definition, every
 * image tried: O(27 N^2)), and its decision for one pair. */
int ref_search_periodic(const sphnb_positions *pos, double r, const double bounds[6],
                        unsigned axes, ref_result *out);
int ref_is_periodic_neighbour(const double *pi, const double *pj, double r,
                              const double bounds[6], unsigned axes);

/* Compares a search result with the reference for the flags `what`.
 * Prints up to a few mismatches (with `label`) and returns the number of
 * problems found; 0 means identical. */
size_t check_result(const sphnb_result *res, const ref_result *ref, unsigned what,
                    const char *label);

/* Two results (e.g. from different thread counts) hold identical outputs for
 * `what`. Returns the number of differences. */
size_t compare_results(const sphnb_result *a, const sphnb_result *b, unsigned what,
                       const char *label);

/* `any` (asked for with SPHNB_ANY_ORDER) holds what `sorted` holds once its
 * pairs and lists are sorted, and its pairs have i < j. Returns the number
 * of differences. */
size_t compare_any_order(const sphnb_result *sorted, const sphnb_result *any, unsigned what,
                         const char *label);

/* Enright's test velocity field (a shearing vortex, as in CompactNSearch's
 * demo): one explicit Euler step of length dt for n packed points. */
void enright_step(double *p, size_t n, double dt);

/* All seven non-empty combinations of COUNTS, PAIRS, LISTS. */
extern const unsigned all_flag_sets[7];

/* Runs `pos` through ctx for every flag combination, compares each with the
 * reference (computed once here) and fails the current test on a mismatch.
 * Returns the reference pair count (handy for sanity checks). */
uint64_t search_all_flags(sphnb_context *ctx, const sphnb_positions *pos, double r,
                          const char *label);

/* As search_all_flags with the reference given. */
void search_all_flags_ref(sphnb_context *ctx, const sphnb_positions *pos, double r,
                          const ref_result *ref, const char *label);

/* ---- point sets ---- */

typedef struct point_set {
    size_t n, capacity;
    double *xyz;  /* [3n] */
    float *xyz32; /* [3n], filled by point_set_positions(FLOAT32) */
} point_set;

void ps_init(point_set *ps);
void ps_free(point_set *ps);
void ps_add(point_set *ps, double x, double y, double z);
/* Packed positions of the set as doubles or floats (the float copy is
 * rounded from the doubles, and kept in the set). */
sphnb_positions ps_positions(point_set *ps, sphnb_scalar type);

/* Deterministic random numbers (splitmix64). */
typedef struct rng {
    uint64_t s;
} rng;
uint64_t rng_next(rng *g);
double rng_uniform(rng *g);                 /* [0, 1) */
double rng_range(rng *g, double a, double b); /* [a, b) */
double rng_gauss(rng *g);                   /* standard normal */

/* ---- counting allocator ---- */

typedef struct counting_allocator {
    long live;          /* blocks handed out and not yet freed */
    long calls;         /* allocate() calls so far */
    long fail_at;       /* allocate() call number (1-based) that fails; 0 = never */
    int fail_after;     /* non-zero: every call from fail_at on fails too */
    long failures;      /* how many calls failed */
    long bad_frees;     /* deallocate() of a block it did not hand out */
    long wrong_thread;  /* calls from a thread other than the owner */
    size_t live_bytes, peak_bytes;
    pthread_t owner;
} counting_allocator;

void counting_allocator_init(counting_allocator *ca, long fail_at);
sphnb_allocator counting_allocator_get(counting_allocator *ca);

/* Creates a context (threads, allocator may be NULL); fails the test if it
 * cannot. */
sphnb_context *make_context(int threads, counting_allocator *ca);

/* ---- pair sinks ---- */

/* A pair sink that asks to stop at its second block; user: an int counting
 * its calls. */
int sink_stop_at_second(const uint32_t *pairs, size_t count, void *user);

/* The `count` pairs a sink collected are `array`'s pairs, and `sunk` (the
 * search that gave them to the sink) has array's pair count and, when both
 * hold counts, its counts (n of them); fails the test otherwise. */
void expect_sunk_pairs(const uint32_t *pairs, size_t count, const sphnb_result *array,
                       const sphnb_result *sunk, size_t n);

#endif
