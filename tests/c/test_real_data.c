#include "test_common.h"
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>
static void test_stub(void **s) { (void)s; skip(); }
int main(void) { const struct CMUnitTest t[] = {cmocka_unit_test(test_stub)}; return cmocka_run_group_tests(t, NULL, NULL); }
