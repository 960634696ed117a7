/* parallel.c - the CPU threads of the library's per-frame CPU work (the hash
 * build of 3.6.3, csrc/hash.c; Eq 14-17's sums, csrc/atoms.c): a fork and
 * join over a few POSIX threads.
 * Each share writes only its own part of the output, so the result does not
 * depend on the number of threads, bit for bit. */
#include "internal.h"

#include <pthread.h>
#include <unistd.h>

int sp__cpu_threads(int requested)
{
    long n = requested > 0 ? requested : sysconf(_SC_NPROCESSORS_ONLN);
    if (n < 1) n = 1;
    return n > SP__MAX_THREADS ? SP__MAX_THREADS : (int)n;
}

typedef struct {
    void (*fn)(void *arg, int t, int T);
    void *arg;
    int t, T;
} sp__share;

static void *sp__share_main(void *p)
{
    sp__share *s = p;
    s->fn(s->arg, s->t, s->T);
    return NULL;
}

void sp__parallel(int T, void (*fn)(void *arg, int t, int T), void *arg)
{
    if (T < 1) T = 1;
    if (T > SP__MAX_THREADS) T = SP__MAX_THREADS;
    pthread_t th[SP__MAX_THREADS];
    sp__share sh[SP__MAX_THREADS];
    int started[SP__MAX_THREADS] = {0};
    for (int t = 1; t < T; ++t) {
        sh[t] = (sp__share){fn, arg, t, T};
        started[t] = pthread_create(&th[t], NULL, sp__share_main, &sh[t]) == 0;
    }
    fn(arg, 0, T);
    for (int t = 1; t < T; ++t) {
        if (started[t]) pthread_join(th[t], NULL);
        else fn(arg, t, T);     /* no thread: the caller does the share itself */
    }
}
