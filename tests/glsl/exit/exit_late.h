/* exit_late.c: runs fn(arg) from a library destructor at process exit. */
#ifndef SPHNB_TEST_EXIT_LATE_H
#define SPHNB_TEST_EXIT_LATE_H

typedef void (*exit_late_fn)(void *arg);
void exit_late_adopt(exit_late_fn fn, void *arg);

#endif
