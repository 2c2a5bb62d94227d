/*
 * Known bug (disabled ctest stress_bug_cell_size_inf; found by libFuzzer in
 * scripts/fuzz.sh): when extent / r exceeds DBL_MAX / 8 (here 2e300 / 1e-300
 * = +Inf), choose_cell_size() in lib/src/cpu_backend.c computes
 * delta = 2^-30 + 8 * fmin(cells, DBL_MAX) * LDBL_EPSILON = +Inf (8 * DBL_MAX
 * overflows) and then (int)ceil(log2(delta)): undefined behaviour
 * ("inf is outside the range of representable values of type 'int'", clang
 * -fsanitize=undefined or gcc -fsanitize=float-cast-overflow). On x86 the
 * answer happens to be right, so this program fails only in a build whose
 * library has that sanitizer (scripts/fuzz.sh's build-fuzz); it also checks
 * the pairs against the brute force.
 */
#include "stress_common.h"

#include <stdio.h>

int main(void)
{
    double xyz[] = {-1e300, 0, 0, 1e300, 0, 0, 0, 0, 0, 0, 0, 1e-301};
    sphnb_positions pos = {xyz, 4, SPHNB_FLOAT64, 0};
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = SPHNB_BACKEND_CPU;
    sphnb_context *ctx = NULL;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) return 1;
    const sphnb_result *res = NULL;
    sphnb_status st = sphnb_search(ctx, &pos, 1e-300, SPHNB_COUNTS | SPHNB_PAIRS, &res);
    ref_result ref;
    ref_search(&pos, 1e-300, &ref);
    int ok = st == SPHNB_OK && res->pair_count == ref.pair_count;
    printf("extent / r = +Inf: %s, %llu pairs, brute force %llu\n", sphnb_status_string(st),
           st == SPHNB_OK ? (unsigned long long)res->pair_count : 0ull,
           (unsigned long long)ref.pair_count);
    ref_free(&ref);
    sphnb_destroy(ctx);
    return ok ? 0 : 1;
}
