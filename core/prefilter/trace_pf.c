/* trace_pf.c - cone traversal over prefiltered nodes (Lacewell et al. 2008, Sec. 4).
 *
 * At a node entered at distance t, with r = diag / (lambda * w(t)) and
 * w(t) = width0 + spread * t: r <= 1 - band stops; r >= 1 descends; in between
 * the ray stops with probability (1 - r) / band, drawn from a hash of the ray's
 * key and the node index, so images do not pop as lambda, distance or the ray
 * count change, and stay deterministic. A stop composites the node by the
 * length of the ray's chord through it (pf_stop_transmittance). */
#include <assert.h>
#include <math.h>
#include <string.h>

#include "prefilter.h"
#include "core/util/sampling.h"
#include "core/accel/trace_inline.h"

void pf_default_traverse(pf_traverse_params *t)
{
    t->lambda = 1.0f;
    t->band = 0.5f;
    t->min_height = 0;
    t->transmittance = PF_TRANSMIT_CHORD;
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

typedef struct pf_entry {
    uint32_t node;
    float t0, t1;
} pf_entry;

float dp_trace_transmittance_pf(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp,
                                const dp_ray *ray, uint64_t key, dp_trace_stats *st)
{
    if (bvh->ntris == 0)
        return 1.0f;
    ray_pre r;
    ray_prepare(ray, &r);
    pf_lookup lk;
    pf_lookup_init(&lk, ray->d);
    const float tmax = ray->tmax;
    const float inv_lambda = tp->lambda > 0.0f ? 1.0f / tp->lambda : 0.0f;
    const float band = tp->band, stop_below = 1.0f - tp->band;
    float T = 1.0f;
    uint64_t visits = 0, tests = 0, stops = 0;
    pf_entry stack[BVH_MAX_DEPTH * 2];
    int sp = 0;
    const bvh_node *nodes = bvh->nodes;
    float t0, t1;
    if (box_interval(&r, nodes[0].bmin, nodes[0].bmax, &t0, &t1) && t1 >= 0.0f && t0 <= tmax)
        stack[sp++] = (pf_entry){0, t0, t1};
    while (sp > 0) {
        pf_entry e = stack[--sp];
        const bvh_node *nd = &nodes[e.node];
        visits++;
        /* Cheapest tests first: the node is crossed whole, and its box (already in
         * cache: it was just tested) is small enough against the cone; only then
         * are the prefilter arrays touched. */
        float w = ray->cone.width0 + ray->cone.spread * e.t0;
        float reach = w * inv_lambda; /* diag / reach = r */
        float dx = nd->bmax[0] - nd->bmin[0], dy = nd->bmax[1] - nd->bmin[1], dz = nd->bmax[2] - nd->bmin[2];
        float d2 = dx * dx + dy * dy + dz * dz;
        if (e.t0 > 0.0f && e.t1 < tmax && d2 < reach * reach && !(pf->flags[e.node] & PF_FLAG_OPAQUE) &&
            (tp->min_height == 0 || pf->height[e.node] >= tp->min_height)) {
            float rr = sqrtf(d2) / reach;
            int stop = rr <= stop_below;
            if (!stop) {
                uint64_t h = dp_mix64(key ^ ((uint64_t)e.node * 0x9e3779b97f4a7c15ull));
                stop = (float)(h >> 40) * 0x1.0p-24f * band < 1.0f - rr;
            }
            if (stop) {
                stops++;
                const float ext[3] = {dx, dy, dz};
                T *= pf_stop_transmittance(tp->transmittance, pf_node_alpha(pf, e.node, &lk), ext, ray->d, e.t0,
                                           e.t1);
                if (T < DP_T_CUTOFF) {
                    T = 0.0f;
                    break;
                }
                continue;
            }
        }
        if (bvh_is_leaf(nd)) {
            if (leaf_transmittance(bvh, nd, &r, ray->skip, tmax, &T, &tests))
                break;
            continue;
        }
        /* Both children, the nearer popped first (the right one on a tie). */
        const uint32_t li = nd->first, ri = li + 1;
        float l0, l1, r0, r1;
        int hl = box_interval(&r, nodes[li].bmin, nodes[li].bmax, &l0, &l1) && l1 >= 0.0f && l0 <= tmax;
        int hr = box_interval(&r, nodes[ri].bmin, nodes[ri].bmax, &r0, &r1) && r1 >= 0.0f && r0 <= tmax;
        assert(sp + 2 <= (int)(sizeof stack / sizeof stack[0])); /* depth <= BVH_MAX_DEPTH bounds the stack */
        if (hl && hr && l0 < r0) {
            stack[sp++] = (pf_entry){ri, r0, r1};
            stack[sp++] = (pf_entry){li, l0, l1};
        } else {
            if (hl)
                stack[sp++] = (pf_entry){li, l0, l1};
            if (hr)
                stack[sp++] = (pf_entry){ri, r0, r1};
        }
    }
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
        st->terminated_at_nodes += stops;
    }
    return T;
}
