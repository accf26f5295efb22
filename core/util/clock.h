/* clock.h - monotonic wall-clock and per-thread CPU seconds for statistics. */
#ifndef DP_CLOCK_H
#define DP_CLOCK_H

/* Seconds since an arbitrary fixed point, from CLOCK_MONOTONIC. */
double dp_now_seconds(void);

/* CPU seconds the calling thread has used (CLOCK_THREAD_CPUTIME_ID): what a
 * tile costs, unaffected by other processes sharing the machine. */
double dp_thread_cpu_seconds(void);

#endif
