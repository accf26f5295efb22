/* trace_pf.c - cone traversal over prefiltered nodes (Lacewell et al. 2008, Sec. 4).
 *
 * At a node entered at distance t, with r = lambda * diag / w(t) and
 * w(t) = width0 + spread * t: r <= 1 - band stops; r >= 1 descends; in between
 * the ray stops with probability (1 - r) / band. The draw is one per ray, from
 * a hash of its key: the ray stops where r <= 1 - band u for its own u in
 * [0, 1) (pf_blend_scale), so each node in the band stops with that probability
 * and images do not pop as lambda, distance or the ray count change, stay
 * deterministic, and no stop test is spent on a node the ray then descends
 * (a draw per node cost 10-16% more CPU for the same RMSE: README). A stop
 * composites the node by the length of the ray's chord through it
 * (pf_stop_transmittance). */
#include <assert.h>
#include <math.h>
#include <string.h>

#include "prefilter.h"
#include "core/util/sampling.h"
#include "core/accel/isa.h"
#include "trace_pf_isa.h"

void pf_default_traverse(pf_traverse_params *t)
{
    t->lambda = 1.0f;
    t->band = 0.5f;
    t->min_height = 0;
    t->transmittance = PF_TRANSMIT_GRADIENT;
    t->near = PF_NEAR_EFFECT;
    t->stop_levels = PF_STOP_ALL;
}

float pf_near_for_effect(const pf_traverse_params *t, int shadow)
{
    return t->near >= 0.0f ? t->near : shadow ? PF_NEAR_SHADOW : 0.0f;
}

int pf_transmittance_from_name(const char *name)
{
    if (!strcmp(name, "chord"))
        return PF_TRANSMIT_CHORD;
    if (!strcmp(name, "flat"))
        return PF_TRANSMIT_FLAT;
    if (!strcmp(name, "gradient"))
        return PF_TRANSMIT_GRADIENT;
    return -1;
}

const char *pf_transmittance_name(int t)
{
    return t == PF_TRANSMIT_FLAT ? "flat" : t == PF_TRANSMIT_GRADIENT ? "gradient" : "chord";
}

int pf_stop_levels_from_name(const char *name)
{
    if (!strcmp(name, "all"))
        return PF_STOP_ALL;
    if (!strcmp(name, "wide"))
        return PF_STOP_WIDE;
    return -1;
}

const char *pf_stop_levels_name(int l) { return l == PF_STOP_WIDE ? "wide" : "all"; }

int pf_roulette_survives(uint64_t key, unsigned n, float T)
{
    return dp_unit_float(dp_mix64(key ^ (0x243f6a8885a308d3ull * (uint64_t)n))) * PF_ROULETTE_T < T;
}

float pf_blend_scale(uint64_t key, float band)
{
    return 1.0f - dp_unit_float(dp_mix64(key ^ 0x510e527fade682d1ull)) * band;
}

/* The path's function, compiled from trace_pf_body.h by trace_pf_<isa>.c. */
float dp_trace_transmittance_pf(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp,
                                const dp_ray *ray, uint64_t key, dp_trace_stats *st)
{
    if (bvh->ntris == 0)
        return 1.0f;
    assert(bvh->wide.nblocks); /* bvh_build and the scene-file reader always build it */
    /* The widest the cone gets within the ray: its reach at tmax with the
     * blend's largest scale (1; band <= 0.99 keeps it in (0, 1]). Where even
     * that is below the root's stop bound (every node opaque, or the cone
     * narrower than every translucent node wherever the ray goes), no node
     * can stop and the ray is an ordinary one: the ordinary traversal,
     * without the cone's set-up (the prefiltered loop would come to the same:
     * the same bits, visits and tests). Only for a cone that does not shrink
     * (width0, spread >= 0; a NaN fails that), and a spread of 0 adds nothing
     * even where tmax is infinite (0 x inf would be NaN); an infinite or NaN
     * reach never passes the test. */
    const dp_cone *cn = &ray->cone;
    if (tp->lambda > 0.0f && cn->width0 >= 0.0f && cn->spread >= 0.0f) {
        const float wmax = (cn->width0 + (cn->spread > 0.0f ? cn->spread * ray->tmax : 0.0f)) / tp->lambda;
        if (pf->root_stop_d2 >= wmax * wmax)
            return dp_trace_transmittance(bvh, ray, st);
    }
    switch (dp_isa_active()) {
#if defined(__x86_64__)
    case DP_ISA_AVX512:
        return pf_transmittance_avx512(bvh, pf, tp, ray, key, st);
    case DP_ISA_AVX2:
        return pf_transmittance_avx2(bvh, pf, tp, ray, key, st);
#endif
#if defined(__SSE2__)
    case DP_ISA_SSE2:
        return pf_transmittance_sse2(bvh, pf, tp, ray, key, st);
#endif
    default:
        return pf_transmittance_scalar(bvh, pf, tp, ray, key, st);
    }
}
