/* clock.h - monotonic wall-clock seconds for statistics. */
#ifndef DP_CLOCK_H
#define DP_CLOCK_H

/* Seconds since an arbitrary fixed point, from CLOCK_MONOTONIC. */
double dp_now_seconds(void);

#endif
