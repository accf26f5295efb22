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
    t->transmittance = PF_TRANSMIT_CHORD;
    t->near = PF_NEAR_EFFECT;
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
    return -1;
}

const char *pf_transmittance_name(int t) { return t == PF_TRANSMIT_FLAT ? "flat" : "chord"; }

int pf_roulette_survives(uint64_t key, unsigned n, float T)
{
    return dp_unit_float(dp_mix64(key ^ (0x243f6a8885a308d3ull * (uint64_t)n))) * PF_ROULETTE_T < T;
}

float pf_blend_scale(uint64_t key, float band)
{
    return 1.0f - dp_unit_float(dp_mix64(key ^ 0x510e527fade682d1ull)) * band;
}

/* The chord ratio l / lbar = (t1 - t0) |d| A_B(d / |d|) / V = (t1 - t0) sum_i |d_i| / e_i
 * (independent of |d|). A chord can be several mean chords long (a thin slab
 * seen edge on), never unboundedly: the ratio is capped at 16, where
 * (1 - alpha)^16 is already dark, which also bounds what rounding can do to a
 * nearly flat box. */
float pf_chord_ratio(const float e[3], dp_vec3 d, float t0, float t1)
{
    if (!(e[0] > 0.0f && e[1] > 0.0f && e[2] > 0.0f))
        return NAN;
    float x = (t1 - t0) * (fabsf(d.x) / e[0] + fabsf(d.y) / e[1] + fabsf(d.z) / e[2]);
    if (!(x >= 0.0f))
        return NAN;
    return x < 16.0f ? x : 16.0f;
}

float pf_stop_transmittance(int mode, float alpha, const float e[3], dp_vec3 d, float t0, float t1)
{
    if (!(alpha < 1.0f))
        return 0.0f;
    if (!(alpha > 0.0f))
        return 1.0f;
    float x = mode == PF_TRANSMIT_FLAT ? NAN : pf_chord_ratio(e, d, t0, t1);
    if (!(x >= 0.0f)) /* flat mode, or undefined */
        return 1.0f - alpha;
    float T = exp2f(x * log2f(1.0f - alpha));
    return T < 1.0f ? T : 1.0f;
}

/* The path's function, compiled from trace_pf_body.h by trace_pf_<isa>.c. */
float dp_trace_transmittance_pf(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp,
                                const dp_ray *ray, uint64_t key, dp_trace_stats *st)
{
    if (bvh->ntris == 0)
        return 1.0f;
    assert(bvh->wide.nblocks); /* bvh_build and the scene-file reader always build it */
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
