/* test_parallel.c - the core's thread pool: every index once, early stops, caps,
 * and the priority its threads inherit. */
#define _GNU_SOURCE /* SCHED_BATCH, gettid */
#include <sched.h>
#include <stdatomic.h>
#include <string.h>
#include <sys/resource.h>
#include <unistd.h>

#include "core/util/parallel.h"
#include "test.h"

#define N_IDX 1000

typedef struct visits {
    atomic_int count[N_IDX];
    atomic_int calls;
    atomic_int bad_worker; /* a worker index at or above the thread cap */
    int max_workers;
    int stop_after_one;    /* each call asks its worker to stop */
} visits;

static int visit(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    visits *v = ctx;
    if (worker < 0 || worker >= v->max_workers)
        atomic_store(&v->bad_worker, 1);
    atomic_fetch_add(&v->calls, 1);
    for (uint32_t i = begin; i < end; i++)
        atomic_fetch_add(&v->count[i], 1);
    return v->stop_after_one;
}

TEST(parallel_for_visits_every_index_once_for_any_thread_count)
{
    const int threads[] = {0, 1, 2, 3, 8, 1000};
    const uint32_t grains[] = {1, 7, 64, 5000};
    for (int t = 0; t < 6; t++)
        for (int g = 0; g < 4; g++) {
            static visits v;
            memset(&v, 0, sizeof v);
            v.max_workers = threads[t] < 1 ? 1 : threads[t] > DP_MAX_THREADS ? DP_MAX_THREADS : threads[t];
            uint32_t chunks = (N_IDX + grains[g] - 1) / grains[g];
            int used = dp_parallel_for(threads[t], N_IDX, grains[g], visit, &v);
            CHECK(used >= 1 && used <= v.max_workers && (uint32_t)used <= chunks);
            CHECK(!atomic_load(&v.bad_worker));
            CHECK_MSG(atomic_load(&v.calls) == (int)chunks, "%d threads, grain %u: %d calls for %u chunks",
                      threads[t], grains[g], atomic_load(&v.calls), chunks);
            for (int i = 0; i < N_IDX; i++)
                CHECK_MSG(atomic_load(&v.count[i]) == 1, "index %d visited %d times", i, atomic_load(&v.count[i]));
        }
}

TEST(parallel_for_of_nothing_calls_nothing)
{
    static visits v;
    memset(&v, 0, sizeof v);
    v.max_workers = 4;
    CHECK(dp_parallel_for(4, 0, 16, visit, &v) == 1);
    CHECK(atomic_load(&v.calls) == 0);
}

TEST(parallel_for_worker_that_stops_takes_no_more)
{
    /* Every call stops its worker: exactly one chunk per worker that ran, in order from 0. */
    for (int threads = 1; threads <= 4; threads++) {
        static visits v;
        memset(&v, 0, sizeof v);
        v.max_workers = threads;
        v.stop_after_one = 1;
        int used = dp_parallel_for(threads, N_IDX, 10, visit, &v);
        CHECK(atomic_load(&v.calls) == used);
        for (int i = 0; i < N_IDX; i++)
            CHECK(atomic_load(&v.count[i]) == (i < 10 * used));
    }
}

typedef struct prio {
    atomic_int wrong;
    int nice;
} prio;

static int check_prio(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    (void)begin;
    (void)end;
    prio *p = ctx;
    if (sched_getscheduler(0) != SCHED_BATCH || getpriority(PRIO_PROCESS, (id_t)gettid()) != p->nice)
        atomic_store(&p->wrong, 1);
    usleep(2000); /* keep the chunk long enough that the other workers start */
    return 0;
}

TEST(parallel_workers_inherit_background_priority)
{
    /* The server's render workers run in the background; a pool one of them starts
     * must not bring its threads back to the HTTP threads' priority. */
    dp_thread_background(5);
    prio p = {0, 5};
    CHECK(sched_getscheduler(0) == SCHED_BATCH);
    CHECK(getpriority(PRIO_PROCESS, (id_t)gettid()) == 5);
    CHECK(dp_parallel_for(4, 16, 1, check_prio, &p) >= 1);
    CHECK(!atomic_load(&p.wrong));
}
