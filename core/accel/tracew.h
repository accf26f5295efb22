/* tracew.h - the per-ISA wide traversals (internal to core/accel; the public
 * entry points are trace.h's dp_tracew_* and dp_trace_*). Each path's
 * translation unit defines its functions; only those the build has exist. */
#ifndef DP_TRACEW_H
#define DP_TRACEW_H

#include "trace.h"

#define TRACEW_DECLARE(suffix)                                                                          \
    float dp_tracew_transmittance_##suffix(const dp_bvh *bvh, const dp_ray *ray, dp_trace_stats *st); \
    void dp_tracew_transmittance2_##suffix(const dp_bvh *bvh, const dp_ray *ray0, const dp_ray *ray1, float T[2], \
                                           dp_trace_stats *st); \
    int dp_tracew_nearest_##suffix(const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit, dp_trace_stats *st); \
    float dp_tracew_transmittance_part_##suffix(const dp_bvh *bvh, uint32_t word, uint32_t mask, const dp_ray *ray, \
                                                const dp_ray_dir *dir);

TRACEW_DECLARE(scalar)
TRACEW_DECLARE(sse2)
TRACEW_DECLARE(avx2)
TRACEW_DECLARE(avx512)

/* 1 if tracew_avx2.c was compiled with AVX2 (-mavx2), so its functions exist. */
extern const int dp_tracew_avx2_built;
/* 1 if tracew_avx512.c was compiled with AVX-512 F and VL. */
extern const int dp_tracew_avx512_built;

#endif
