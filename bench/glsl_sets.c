/*
 * Filtered against unfiltered GLSL searches (bench/GLSL_SETS.md).
 *
 *   sphnb_glsl_sets REPEATS [DATA_FOLDER]
 *
 * Two scenes of a fluid set 0 and a boundary set 1: a jittered fluid block
 * in the corner of a two-layer tank (generated), and the DualSPHysics frame
 * under DATA_FOLDER/dualsphysics (skipped when absent). Each is searched
 * (counts and pairs) with every combination active, with boundary ->
 * boundary off, and with the fluid alone (the boundary set inactive), on the
 * GLSL backend and on the CPU backend: one warm-up round then REPEATS timed
 * rounds of the three, in turn; prints a Markdown row per table with the
 * minimum wall times in milliseconds (each column its own minimum). Every
 * GLSL result is checked against the CPU's counts and pair count.
 */
#include "sphnb/sphnb.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct points {
    size_t n;
    double *xyz;
} points;

static void push(points *p, double x, double y, double z)
{
    p->xyz[3 * p->n] = x;
    p->xyz[3 * p->n + 1] = y;
    p->xyz[3 * p->n + 2] = z;
    p->n++;
}

/* fluid: side^3 particles at spacing dp from (2 dp, 2 dp, 2 dp), jittered by
 * up to 0.1 dp; tank: floor and walls two layers thick around an inner box of
 * (side * 3 / 2) dp across and (side + 4) dp high. */
static void tank_scene(int side, double dp, points *fluid, points *wall)
{
    unsigned long long rng = 12345;
    int inner = side * 3 / 2, height = side + 4, outer = inner + 4;
    fluid->xyz = malloc(3 * sizeof(double) * (size_t)side * side * side);
    wall->xyz = malloc(3 * sizeof(double) * (size_t)outer * outer * height);
    fluid->n = wall->n = 0;
    if (!fluid->xyz || !wall->xyz) exit(1);
    for (int k = 0; k < side * side * side; k++) {
        double j[3];
        for (int a = 0; a < 3; a++) {
            rng = rng * 6364136223846793005ull + 1442695040888963407ull;
            j[a] = 0.2 * ((double)(rng >> 11) * 0x1p-53 - 0.5);
        }
        push(fluid, dp * (2 + k % side + j[0]), dp * (2 + (k / side) % side + j[1]),
             dp * (2 + k / (side * side) + j[2]));
    }
    for (int z = 0; z < height; z++)
        for (int y = 0; y < outer; y++)
            for (int x = 0; x < outer; x++)
                if (z < 2 || x < 2 || y < 2 || x >= inner + 2 || y >= inner + 2)
                    push(wall, dp * x, dp * y, dp * z);
}

/* POINTS of a legacy binary VTK file (big-endian float32); 0 if unreadable. */
static int read_vtk(const char *path, points *p)
{
    FILE *f = fopen(path, "rb");
    char line[256];
    size_t n = 0;
    p->n = 0;
    p->xyz = NULL;
    if (!f) return 0;
    while (fgets(line, sizeof line, f) && sscanf(line, "POINTS %zu float", &n) != 1) n = 0;
    unsigned char *raw = n ? malloc(12 * n) : NULL;
    p->xyz = n ? malloc(3 * n * sizeof(double)) : NULL;
    int ok = raw && p->xyz && fread(raw, 12, n, f) == n;
    fclose(f);
    for (size_t k = 0; ok && k < 3 * n; k++) {
        unsigned char b[4] = {raw[4 * k + 3], raw[4 * k + 2], raw[4 * k + 1], raw[4 * k]};
        float v;
        memcpy(&v, b, sizeof v); /* little-endian host */
        p->xyz[k] = v;
    }
    free(raw);
    p->n = ok ? n : 0;
    return ok;
}

static const sphnb_result *search(sphnb_context *ctx, const sphnb_point_set *sets,
                                  const uint8_t *active, double r)
{
    const sphnb_result *res = NULL;
    if (sphnb_search_sets(ctx, sets, 2, active, r, SPHNB_COUNTS | SPHNB_PAIRS, &res) !=
        SPHNB_OK) {
        fprintf(stderr, "search failed: %s\n", sphnb_last_error(ctx));
        exit(1);
    }
    return res;
}

static void keep_min(double *best, double v)
{
    if (v < *best) *best = v;
}

/* The three tables in turn, REPEATS rounds after a warm-up round (so a load
 * that comes and goes hits all three alike); minimum times. */
static void scene(const char *name, sphnb_context *glsl, sphnb_context *cpu, points *fluid,
                  points *wall, double r, int repeats)
{
    sphnb_point_set sets[2] = {{{fluid->xyz, fluid->n, SPHNB_FLOAT64, 0}, NULL},
                               {{wall->xyz, wall->n, SPHNB_FLOAT64, 0}, NULL}};
    static const uint8_t bb_off[4] = {1, 1, 1, 0}, fluid_only[4] = {1, 0, 0, 0};
    const uint8_t *tables[3] = {NULL, bb_off, fluid_only};
    const char *names[3] = {"all combinations", "boundary-boundary off", "fluid only"};
    double best[3][4]; /* GLSL total, sort, neighbour map, CPU total */
    uint64_t pairs[3] = {0, 0, 0};
    for (int t = 0; t < 3; t++)
        for (int q = 0; q < 4; q++) best[t][q] = 1e30;
    size_t n = fluid->n + wall->n;
    uint32_t *counts = malloc(n * sizeof *counts);
    if (!counts) exit(1);
    for (int k = 0; k <= repeats; k++)
        for (int t = 0; t < 3; t++) {
            const sphnb_result *c = search(cpu, sets, tables[t], r);
            double cpu_s = c->seconds;
            pairs[t] = c->pair_count;
            memcpy(counts, c->counts, n * sizeof *counts);
            const sphnb_result *g = search(glsl, sets, tables[t], r);
            if (g->pair_count != pairs[t] || memcmp(g->counts, counts, n * sizeof *counts)) {
                fprintf(stderr, "%s, %s: GLSL and CPU differ\n", name, names[t]);
                exit(1);
            }
            if (k == 0) continue; /* warm-up: shader JIT, first allocations */
            keep_min(&best[t][0], g->seconds);
            keep_min(&best[t][1], g->glsl->pass_seconds[SPHNB_GLSL_SORT]);
            keep_min(&best[t][2], g->glsl->pass_seconds[SPHNB_GLSL_NEIGHBOUR_MAP]);
            keep_min(&best[t][3], cpu_s);
        }
    for (int t = 0; t < 3; t++)
        printf("| %s | %zu + %zu | %s | %llu | %.1f | %.1f | %.1f | %.2f |\n", name, fluid->n,
               wall->n, names[t], (unsigned long long)pairs[t], 1e3 * best[t][0],
               1e3 * best[t][1], 1e3 * best[t][2], 1e3 * best[t][3]);
    free(counts);
}

int main(int argc, char **argv)
{
    int repeats = argc > 1 ? atoi(argv[1]) : 5;
    if (repeats < 1 || repeats > 99) repeats = 5;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_GLSL;
    sphnb_context *glsl = NULL, *cpu = NULL;
    if (sphnb_create(&cfg, &glsl) != SPHNB_OK) {
        fprintf(stderr, "GLSL: %s\n", sphnb_create_error());
        return 1;
    }
    cfg.backend = SPHNB_BACKEND_CPU;
    if (sphnb_create(&cfg, &cpu) != SPHNB_OK) return 1;
    printf("| scene | fluid + boundary | active | pairs | GLSL ms | sort ms | neighbour map ms "
           "| CPU ms |\n|---|---|---|---|---|---|---|---|\n");
    points fluid, wall;
    tank_scene(40, 0.01, &fluid, &wall);
    scene("tank", glsl, cpu, &fluid, &wall, 0.02, repeats);
    free(fluid.xyz);
    free(wall.xyz);
    char path[1024];
    const char *data = argc > 2 ? argv[2] : "../shared/data";
    snprintf(path, sizeof path, "%s/dualsphysics/PartFluid_0060.vtk", data);
    int ok = read_vtk(path, &fluid);
    snprintf(path, sizeof path, "%s/dualsphysics/PartBound_0060.vtk", data);
    ok = read_vtk(path, &wall) && ok;
    if (ok)
        scene("DualSPHysics 0060", glsl, cpu, &fluid, &wall, 0.034641, repeats);
    else
        fprintf(stderr, "no DualSPHysics frame under %s: skipped\n", data);
    free(fluid.xyz);
    free(wall.xyz);
    sphnb_destroy(glsl);
    sphnb_destroy(cpu);
    return 0;
}
