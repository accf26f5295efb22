/* tracew.c - the wide traversals' entry points: each runs the function of the
 * active ISA path (isa.h), compiled from tracew_body.h by tracew_<isa>.c. */
#include "trace.h"
#include "tracew.h"

#include "isa.h"

float dp_tracew_transmittance(const dp_bvh *bvh, const dp_ray *ray, dp_trace_stats *st)
{
    switch (dp_isa_active()) {
#if defined(__x86_64__)
    case DP_ISA_AVX512: /* only chosen where dp_tracew_avx512_built */
        return dp_tracew_transmittance_avx512(bvh, ray, st);
    case DP_ISA_AVX2: /* only chosen where dp_tracew_avx2_built */
        return dp_tracew_transmittance_avx2(bvh, ray, st);
#endif
#if defined(__SSE2__)
    case DP_ISA_SSE2:
        return dp_tracew_transmittance_sse2(bvh, ray, st);
#endif
    default:
        return dp_tracew_transmittance_scalar(bvh, ray, st);
    }
}

void dp_tracew_transmittance2(const dp_bvh *bvh, const dp_ray *ray0, const dp_ray *ray1, float T[2],
                              dp_trace_stats *st)
{
    switch (dp_isa_active()) {
#if defined(__x86_64__)
    case DP_ISA_AVX512: /* only chosen where dp_tracew_avx512_built */
        dp_tracew_transmittance2_avx512(bvh, ray0, ray1, T, st);
        return;
    case DP_ISA_AVX2: /* only chosen where dp_tracew_avx2_built */
        dp_tracew_transmittance2_avx2(bvh, ray0, ray1, T, st);
        return;
#endif
#if defined(__SSE2__)
    case DP_ISA_SSE2:
        dp_tracew_transmittance2_sse2(bvh, ray0, ray1, T, st);
        return;
#endif
    default:
        dp_tracew_transmittance2_scalar(bvh, ray0, ray1, T, st);
    }
}

int dp_tracew_nearest(const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit, dp_trace_stats *st)
{
    switch (dp_isa_active()) {
#if defined(__x86_64__)
    case DP_ISA_AVX512: /* only chosen where dp_tracew_avx512_built */
        return dp_tracew_nearest_avx512(bvh, ray, hit, st);
    case DP_ISA_AVX2: /* only chosen where dp_tracew_avx2_built */
        return dp_tracew_nearest_avx2(bvh, ray, hit, st);
#endif
#if defined(__SSE2__)
    case DP_ISA_SSE2:
        return dp_tracew_nearest_sse2(bvh, ray, hit, st);
#endif
    default:
        return dp_tracew_nearest_scalar(bvh, ray, hit, st);
    }
}

float dp_tracew_transmittance_part(const dp_bvh *bvh, uint32_t word, uint32_t mask, const dp_ray *ray,
                                   const dp_ray_dir *dir)
{
    switch (dp_isa_active()) {
#if defined(__x86_64__)
    case DP_ISA_AVX512: /* only chosen where dp_tracew_avx512_built */
        return dp_tracew_transmittance_part_avx512(bvh, word, mask, ray, dir);
    case DP_ISA_AVX2: /* only chosen where dp_tracew_avx2_built */
        return dp_tracew_transmittance_part_avx2(bvh, word, mask, ray, dir);
#endif
#if defined(__SSE2__)
    case DP_ISA_SSE2:
        return dp_tracew_transmittance_part_sse2(bvh, word, mask, ray, dir);
#endif
    default:
        return dp_tracew_transmittance_part_scalar(bvh, word, mask, ray, dir);
    }
}
