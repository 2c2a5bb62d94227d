/*
 * Known, reported and unfixed library bugs, one minimal reproducer each.
 * Registered with ctest but DISABLED unless -DSPHNB_TESTS_KNOWN_BUGS=ON, so
 * the suite stays green while they are open; ctest lists them as Disabled.
 */
#include "test_common.h"

#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

/* BUG: when r*r overflows to +Inf (r > ~1.34e154) the neighbour definition
 * makes every pair a neighbour (any d2, +Inf included, is <= +Inf), but the
 * CPU grid only looks at adjacent cells of edge ~r, so pairs farther apart
 * than ~2r are lost. Reproducer: (0,0,0), (1e300,0,0), (-1e300,0,0), r = 1e200:
 * brute force 3 pairs, library 0. */
static void test_radius_squared_overflow(void **state)
{
    (void)state;
    sphnb_context *ctx = make_context(1, NULL);
    const double xyz[] = {0, 0, 0, 1e300, 0, 0, -1e300, 0, 0};
    sphnb_positions pos = {xyz, 3, SPHNB_FLOAT64, 0};
    assert_true(isinf(1e200 * 1e200));
    search_all_flags(ctx, &pos, 1e200, "r = 1e200, points 1e300 apart");
    /* Same with distances that overflow themselves: d2 = +Inf <= r*r = +Inf. */
    const double far[] = {-DBL_MAX, 0, 0, DBL_MAX, 0, 0, 0, 0, 0};
    sphnb_positions pf = {far, 3, SPHNB_FLOAT64, 0};
    search_all_flags(ctx, &pf, DBL_MAX, "r = DBL_MAX, points at +-DBL_MAX");
    sphnb_destroy(ctx);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_radius_squared_overflow),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
