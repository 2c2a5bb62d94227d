/*
 * Was a known bug, fixed in c16378b (CPU) and 55c1acf (GLSL); now the ctest
 * stress_tiny_radius. Below r = 2^-511 the
 * neighbour definition's r*r is subnormal or 0, and so is fl(dx*dx) for
 * pairs farther apart than r: d2 <= r*r then holds for pairs that the grid
 * (cells of about r) never compares.
 *
 *   CPU:  (0,0,0) and (823 * 2^-1074, 0, 0) with r = 5 * 2^-1074 and a third
 *         particle at (0.15, 0, 0): dx*dx = 0 <= r*r = 0, a neighbour pair by
 *         the definition, 164 r apart. The CPU backend reports no pair.
 *   GLSL: 2000 particles in a cube of 1e-160, r = 1e-161 (r*r = 20 * 2^-1074):
 *         double d2 rounds down to r*r for pairs up to ~0.6% beyond r; the
 *         GLSL band (in float, relative to r^2) rejects them.
 *
 * Exit 0 when both backends agree with the brute force, 1 otherwise (77: GLSL
 * part skipped and the CPU part passes).
 */
#include "stress_common.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

static int run(sphnb_backend be, const sphnb_positions *pos, double r, const char *label)
{
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = be;
    sphnb_context *ctx = NULL;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) {
        printf("%s [%s]: skipped (%s)\n", label, sphnb_backend_name(be), sphnb_create_error());
        return 77;
    }
    const sphnb_result *res = NULL;
    ref_result ref;
    ref_search(pos, r, &ref);
    sphnb_status st = sphnb_search(ctx, pos, r, SPHNB_COUNTS, &res);
    int bad = st != SPHNB_OK || res->pair_count != ref.pair_count;
    printf("%s [%s]: %s, %llu pairs, brute force %llu%s\n", label, sphnb_backend_name(be),
           sphnb_status_string(st), st == SPHNB_OK ? (unsigned long long)res->pair_count : 0ull,
           (unsigned long long)ref.pair_count, bad ? "  <-- BUG" : "");
    ref_free(&ref);
    sphnb_destroy(ctx);
    return bad;
}

int main(void)
{
    const double t = 0x1p-1074;
    double a[] = {0, 0, 0, 823 * t, 0, 0, 0.15, 0, 0};
    sphnb_positions pa = {a, 3, SPHNB_FLOAT64, 0};
    int cpu = run(SPHNB_BACKEND_CPU, &pa, 5 * t, "r*r = 0, pair 164 r apart");

    point_set ps;
    ps_init(&ps);
    rng g = {81};
    for (int i = 0; i < 2000; i++)
        ps_add(&ps, rng_uniform(&g) * 1e-160, rng_uniform(&g) * 1e-160, rng_uniform(&g) * 1e-160);
    sphnb_positions pb = ps_positions(&ps, SPHNB_FLOAT64);
    int cpu2 = run(SPHNB_BACKEND_CPU, &pb, 1e-161, "r*r subnormal, cube 1e-160");
    int glsl = run(SPHNB_BACKEND_GLSL, &pb, 1e-161, "r*r subnormal, cube 1e-160");
    ps_free(&ps);
    if (cpu == 1 || cpu2 == 1 || glsl == 1) return 1;
    return glsl == 77 ? 77 : 0;
}
