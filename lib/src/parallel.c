/*
 * A fork-join helper over POSIX threads. Each call starts its workers and
 * joins them; the phases of a search are long enough (>= ~1 ms at the sizes
 * where threads are used) that a persistent pool would not pay for itself.
 * If the system refuses a thread, the calling thread runs that share itself,
 * so every share always runs and results never depend on it.
 */
#include "internal.h"

#include <pthread.h>

typedef struct worker {
    void (*fn)(void *, int, int);
    void *arg;
    int t, threads;
} worker;

static void *worker_main(void *p)
{
    worker *w = p;
    w->fn(w->arg, w->t, w->threads);
    return NULL;
}

#define MAX_THREADS 1024

void sphnb__parallel(int *threads, void (*fn)(void *arg, int t, int threads), void *arg)
{
    int shares = *threads < 1 ? 1 : (*threads > MAX_THREADS ? MAX_THREADS : *threads);
    *threads = shares;
    if (shares == 1) {
        fn(arg, 0, 1);
        return;
    }
    pthread_t ids[MAX_THREADS];
    worker workers[MAX_THREADS];
    int started = 0;
    for (int t = 1; t < shares; t++) {
        workers[t] = (worker){fn, arg, t, shares};
        if (pthread_create(&ids[t], NULL, worker_main, &workers[t]) != 0) break;
        started = t;
    }
    fn(arg, 0, shares);
    for (int t = started + 1; t < shares; t++) fn(arg, t, shares);
    for (int t = 1; t <= started; t++) pthread_join(ids[t], NULL);
}
