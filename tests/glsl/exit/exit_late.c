/*
 * A small shared library that the exit-path test program dlopen()s after
 * libEGL is loaded (with exit_module), and that depends on neither: glibc
 * finalises libraries in load order, dependents first, so at exit this
 * destructor runs after libEGL's own, as ParaView's session teardown does.
 * It destroys the context it was handed then.
 */
#include <stdio.h>
#include <unistd.h>

#include "exit_late.h"

static exit_late_fn late_fn;
static void *late_arg;

void exit_late_adopt(exit_late_fn fn, void *arg)
{
    late_fn = fn;
    late_arg = arg;
}

__attribute__((destructor)) static void exit_late_run(void)
{
    if (!late_fn) return;
    late_fn(late_arg);
    /* stdio may be flushed and closed by now: write(2) directly. */
    static const char done[] = "late destructor: done\n";
    if (write(STDOUT_FILENO, done, sizeof done - 1) < 0) _exit(3);
}
