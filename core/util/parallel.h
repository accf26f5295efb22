/* parallel.h - the core's one thread pool: spawn, share an index range, join.
 * Work is handed out in increasing order from one shared counter, so what is
 * computed never depends on the thread count; only who computes it does. */
#ifndef DP_PARALLEL_H
#define DP_PARALLEL_H

#include <stdint.h>

/* The most threads one pool (one render, build or prefilter) runs on. */
#define DP_MAX_THREADS 256

/* Works on the indices [begin, end) as worker `worker` (0 is the calling thread,
 * every worker index is below dp_parallel_for's result). Returns 0 to go on, or
 * nonzero to take no further work on this worker (a cancelled job). */
typedef int (*dp_parallel_fn)(void *ctx, int worker, uint32_t begin, uint32_t end);

/* Calls fn over [0, n) in chunks of `grain` indices (the last may be shorter) on
 * min(threads, ceil(n / grain)) threads, the caller included; threads below 1 run
 * as 1, above DP_MAX_THREADS as DP_MAX_THREADS, and a thread that cannot be started
 * leaves its share to the others. Started threads inherit the caller's scheduling
 * policy and nice value, so a pool run from a background thread (dp_thread_background)
 * stays behind the threads that answer requests. Returns when every chunk is done
 * or every worker stopped; the result is the number of workers that ran (>= 1). */
int dp_parallel_for(int threads, uint32_t n, uint32_t grain, dp_parallel_fn fn, void *ctx);

/* Puts the calling thread in the background: SCHED_BATCH and nice value `nice`
 * (Linux keeps both per thread, and threads it starts inherit them). Best effort:
 * a refusal leaves the thread as it was. */
void dp_thread_background(int nice);

#endif
