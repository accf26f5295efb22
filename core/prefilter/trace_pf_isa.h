/* trace_pf_isa.h - the per-ISA prefiltered traversals (internal to
 * core/prefilter; the entry point is dp_trace_transmittance_pf). */
#ifndef DP_TRACE_PF_ISA_H
#define DP_TRACE_PF_ISA_H

#include "prefilter.h"

#define TRACE_PF_DECLARE(suffix)                                                                                    \
    float pf_transmittance_##suffix(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp,      \
                                    const dp_ray *ray, uint64_t key, dp_trace_stats *st);

TRACE_PF_DECLARE(scalar)
TRACE_PF_DECLARE(sse2)
TRACE_PF_DECLARE(avx2)
TRACE_PF_DECLARE(avx512)

#endif
