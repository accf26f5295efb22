/* parallel.c - dp_parallel_for: the spawn-and-join pool behind BVH builds,
 * prefiltering and renders. A pool lives for one call: the jobs it runs are long
 * (milliseconds to minutes), so a thread start is noise and nothing idles between. */
#define _GNU_SOURCE /* SCHED_BATCH, gettid */
#include "parallel.h"

#include <assert.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <sys/resource.h>
#include <unistd.h>

typedef struct pool {
    dp_parallel_fn fn;
    void *ctx;
    uint32_t n, grain;
    atomic_uint_fast64_t next; /* 64 bits: n + grain * threads cannot wrap it */
} pool;

typedef struct pool_worker {
    pool *p;
    int worker;
} pool_worker;

/* Takes chunks until the range is spent or fn asks to stop. Returns NULL. */
static void *worker_main(void *arg)
{
    pool_worker *w = arg;
    pool *p = w->p;
    uint_fast64_t i;
    while ((i = atomic_fetch_add(&p->next, p->grain)) < p->n) {
        uint32_t end = p->n - i > p->grain ? (uint32_t)i + p->grain : p->n;
        if (p->fn(p->ctx, w->worker, (uint32_t)i, end))
            break;
    }
    return NULL;
}

int dp_parallel_for(int threads, uint32_t n, uint32_t grain, dp_parallel_fn fn, void *ctx)
{
    if (grain < 1)
        grain = 1;
    if (threads < 1)
        threads = 1;
    if (threads > DP_MAX_THREADS)
        threads = DP_MAX_THREADS;
    uint32_t chunks = n / grain + (n % grain != 0);
    if ((uint32_t)threads > chunks)
        threads = chunks > 0 ? (int)chunks : 1;
    pool p = {.fn = fn, .ctx = ctx, .n = n, .grain = grain};
    atomic_init(&p.next, 0);
    pool_worker w[DP_MAX_THREADS];
    pthread_t tid[DP_MAX_THREADS];
    int started = 1; /* the caller is worker 0 */
    for (int i = 1; i < threads; i++) {
        assert(started < DP_MAX_THREADS);
        w[started] = (pool_worker){&p, started};
        if (pthread_create(&tid[started], NULL, worker_main, &w[started]) == 0)
            started++;
    }
    w[0] = (pool_worker){&p, 0};
    worker_main(&w[0]);
    for (int i = 1; i < started; i++)
        pthread_join(tid[i], NULL);
    return started;
}

void dp_thread_background(int nice)
{
    struct sched_param sp = {0};
    pthread_setschedparam(pthread_self(), SCHED_BATCH, &sp);
    setpriority(PRIO_PROCESS, (id_t)gettid(), nice);
}
