/*
 * bench_skin: what candidates kept between steps (sphnb_config::skin) save
 * against a fresh search every step, measured side by side in one run.
 *
 *   bench_skin [--side N] [--steps S] [--threads T] [--shuffle] [--move M --skin S]
 *              [--h-ratio X]
 *
 * A jittered block of N^3 particles (spacing 1/(2N), r = 2 spacing) in the
 * unit cube is advected by Enright's velocity field, with time steps in which
 * the fastest particle moves a given fraction of r. For each such step and
 * skin s, every step is searched by a context without
 * a skin (kept between steps: its memory is reused, as a solver would) and
 * by one with the skin, in an order that alternates; both results are
 * compared bit for bit every step. --shuffle puts the particles in a random
 * order first (the rows are re-tested in the caller's order). --move and
 * --skin measure that one configuration instead of the table's twelve. Prints a
 * markdown table per output (counts, pairs, lists): the mean time per step over
 * all steps (rebuilds included: what a solver pays), the medians of the
 * re-test steps and of the rebuild steps, and how many steps reused.
 * --h-ratio X gives every particle its own smoothing length, log-uniform
 * over a factor X around r (K = 1, NeighborDefinition symmetric), so that
 * the skin of sphnb_set_smoothing_lengths() is measured instead.
 */
#include <sphnb/sphnb.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_timing.h"

static void die(sphnb_context *ctx, const char *what)
{
    fprintf(stderr, "bench_skin: %s: %s\n", what, ctx ? sphnb_last_error(ctx) : "");
    exit(1);
}

static uint64_t rng_state = 42;
static double uniform(void)
{
    rng_state = rng_state * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(rng_state >> 11) * 0x1p-53;
}

static sphnb_context *context(int threads, double skin)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    cfg.threads = threads;
    cfg.skin = skin;
    sphnb_context *ctx;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) die(NULL, sphnb_create_error());
    return ctx;
}

/* The field's largest speed: |u| <= 2, |v|, |w| <= 1. */
#define MAX_SPEED 2.449489742783178

static void enright_step(double *p, size_t n, double dt)
{
    const double pi = 3.14159265358979323846;
    for (size_t i = 0; i < n; i++) {
        double x = p[3 * i], y = p[3 * i + 1], z = p[3 * i + 2];
        p[3 * i] += dt * 2.0 * sin(pi * x) * sin(pi * x) * sin(2 * pi * y) * sin(2 * pi * z);
        p[3 * i + 1] -= dt * sin(2 * pi * x) * sin(pi * y) * sin(pi * y) * sin(2 * pi * z);
        p[3 * i + 2] -= dt * sin(2 * pi * x) * sin(2 * pi * y) * sin(pi * z) * sin(pi * z);
    }
}

/* Same output, bit for bit. */
static int same(const sphnb_result *a, const sphnb_result *b, unsigned what)
{
    if (a->pair_count != b->pair_count) return 0;
    if ((what & SPHNB_COUNTS) && memcmp(a->counts, b->counts, a->n * sizeof *a->counts)) return 0;
    if ((what & SPHNB_PAIRS) && memcmp(a->pairs, b->pairs, 2 * a->pair_count * sizeof *a->pairs))
        return 0;
    if ((what & SPHNB_LISTS) &&
        (memcmp(a->list_offsets, b->list_offsets, (a->n + 1) * sizeof *a->list_offsets) ||
         memcmp(a->list_indices, b->list_indices, a->list_offsets[a->n] * sizeof *a->list_indices)))
        return 0;
    return 1;
}

int main(int argc, char **argv)
{
    int side = 60, steps = 40, threads = 2, shuffle = 0;
    double only_move = 0.0, only_skin = 0.0, h_ratio = 0.0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--shuffle")) shuffle = 1;
        else if (i + 1 < argc && !strcmp(argv[i], "--side")) side = atoi(argv[++i]);
        else if (i + 1 < argc && !strcmp(argv[i], "--steps")) steps = atoi(argv[++i]);
        else if (i + 1 < argc && !strcmp(argv[i], "--threads")) threads = atoi(argv[++i]);
        else if (i + 1 < argc && !strcmp(argv[i], "--move")) only_move = atof(argv[++i]);
        else if (i + 1 < argc && !strcmp(argv[i], "--skin")) only_skin = atof(argv[++i]);
        else if (i + 1 < argc && !strcmp(argv[i], "--h-ratio")) h_ratio = atof(argv[++i]);
        else die(NULL, "usage: bench_skin [--side N] [--steps S] [--threads T] [--shuffle] "
                       "[--move M --skin S] [--h-ratio X]");
    }
    if (side < 4 || steps < 2 || threads < 1 || (only_move > 0) != (only_skin > 0) ||
        h_ratio < 0 || (h_ratio > 0 && h_ratio < 1))
        die(NULL, "bad arguments (--move and --skin go together)");
    const size_t n = (size_t)side * side * side;
    const double spacing = 0.5 / side, r = 2.0 * spacing;
    double *start = malloc(3 * n * sizeof *start), *p = malloc(3 * n * sizeof *p);
    if (!start || !p) die(NULL, "out of memory");
    for (size_t i = 0; i < n; i++) {
        size_t c[3] = {i % side, (i / side) % side, i / ((size_t)side * side)};
        for (int a = 0; a < 3; a++)
            start[3 * i + a] = 0.25 + spacing * ((double)c[a] + 0.5 + 0.2 * (uniform() - 0.5));
    }
    if (shuffle)
        for (size_t i = n - 1; i > 0; i--) {
            size_t j = (size_t)(uniform() * (double)(i + 1));
            for (int a = 0; a < 3; a++) {
                double t = start[3 * i + a];
                start[3 * i + a] = start[3 * j + a];
                start[3 * j + a] = t;
            }
        }
    double *h = NULL; /* per-particle smoothing lengths (--h-ratio) */
    if (h_ratio > 0) {
        h = malloc(n * sizeof *h);
        if (!h) die(NULL, "out of memory");
        for (size_t i = 0; i < n; i++) h[i] = r * pow(h_ratio, uniform() - 0.5);
        printf("Smoothing lengths log-uniform over %gx around r (K = 1, symmetric).\n", h_ratio);
    }
    printf("%zu particles (%s order), r = %g, Enright's vortex, %d steps, %d threads, CPU "
           "backend. Move: how far the fastest particle goes in a step (speed %.2f), as a "
           "fraction of r (weakly compressible SPH, whose CFL condition takes the speed of "
           "sound, moves ~0.01-0.02 r a step; incompressible SPH more). Mean: all steps, "
           "rebuilds included, what a solver pays; re-test / rebuild: medians of those steps. "
           "Results compared with the skinless context's, bit for bit, every step.\n\n",
           n, shuffle ? "shuffled" : "lattice", r, steps, threads, MAX_SPEED);
    double moves[] = {0.005, 0.01, 0.02, 0.05};
    double skins[] = {0.1, 0.2, 0.4};
    size_t move_count = sizeof moves / sizeof moves[0], skin_count = sizeof skins / sizeof skins[0];
    if (only_move > 0) {
        moves[0] = only_move;
        skins[0] = only_skin;
        move_count = skin_count = 1;
    }
    const unsigned whats[] = {SPHNB_COUNTS, SPHNB_PAIRS | SPHNB_SORTED, SPHNB_LISTS | SPHNB_SORTED};
    const char *what_name[] = {"counts", "pairs (sorted)", "lists (sorted)"};
    int all_same = 1;
    double *t_plain = malloc((size_t)steps * sizeof(double)),
           *t_reuse = malloc((size_t)steps * sizeof(double)),
           *t_build = malloc((size_t)steps * sizeof(double));
    for (int w = 0; w < 3; w++) {
        printf("#### %s\n\n| move / r | skin | no skin s / step | skin, mean s / step | skin saves | "
               "re-test s | rebuild s | steps re-tested | candidates / pair |\n"
               "|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n", what_name[w]);
        for (size_t d = 0; d < move_count; d++)
            for (size_t k = 0; k < skin_count; k++) {
                memcpy(p, start, 3 * n * sizeof *p);
                sphnb_context *plain = context(threads, 0.0), *skin = context(threads, skins[k]);
                if (h && (sphnb_set_smoothing_lengths(plain, h, SPHNB_FLOAT64, 0, 1.0,
                                                      SPHNB_DEFINITION_SYMMETRIC) != SPHNB_OK ||
                          sphnb_set_smoothing_lengths(skin, h, SPHNB_FLOAT64, 0, 1.0,
                                                      SPHNB_DEFINITION_SYMMETRIC) != SPHNB_OK))
                    die(plain, "smoothing lengths");
                sphnb_positions pos = {p, n, SPHNB_FLOAT64, 0};
                double sum_plain = 0, sum_skin = 0, cand = 0;
                int reuses = 0, builds = 0;
                for (int s = 0; s < steps; s++) {
                    /* the two contexts take turns going first */
                    const sphnb_result *a, *b;
                    double t1 = 0, t0 = 0;
                    for (int turn = 0; turn < 2; turn++) {
                        int skin_turn = (turn + s) % 2 == 1;
                        double start = now();
                        if (sphnb_search(skin_turn ? skin : plain, &pos, h ? 0.0 : r, whats[w],
                                         skin_turn ? &b : &a) != SPHNB_OK)
                            die(skin_turn ? skin : plain, skin_turn ? "skin" : "plain");
                        *(skin_turn ? &t0 : &t1) = now() - start;
                    }
                    /* t0: the skin's time, t1: the plain one's */
                    all_same &= same(a, b, whats[w]);
                    t_plain[s] = t1;
                    sum_plain += t1;
                    sum_skin += t0;
                    if (b->skin_reused)
                        t_reuse[reuses++] = t0;
                    else
                        t_build[builds++] = t0;
                    cand = b->pair_count ? (double)b->skin_candidates / (double)b->pair_count : 0;
                    enright_step(p, n, moves[d] * r / MAX_SPEED);
                }
                double mean_plain = sum_plain / steps, mean_skin = sum_skin / steps;
                printf("| %g | %g | %.4f | %.4f | %.2fx | %.4f | %.4f | %d of %d | %.2f |\n",
                       moves[d], skins[k], mean_plain, mean_skin, mean_plain / mean_skin,
                       median(t_reuse, reuses), median(t_build, builds), reuses, steps, cand);
                fflush(stdout);
                sphnb_destroy(plain);
                sphnb_destroy(skin);
            }
        printf("\n");
    }
    printf("Results identical every step: %s.\n", all_same ? "yes" : "NO");
    free(t_plain);
    free(t_reuse);
    free(t_build);
    free(start);
    free(p);
    free(h);
    return all_same ? 0 : 1;
}
