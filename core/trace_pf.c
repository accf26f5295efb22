/* trace_pf.c - cone traversal over prefiltered nodes (Lacewell et al. 2008, Sec. 4).
 *
 * At a node entered at distance t, with r = diag / (lambda * w(t)) and
 * w(t) = width0 + spread * t: r <= 1 - band stops; r >= 1 descends; in between
 * the ray stops with probability (1 - r) / band, drawn from a hash of the ray's
 * key and the node index, so images do not pop as lambda, distance or the ray
 * count change, and stay deterministic. */
#include <math.h>

#include "prefilter.h"
#include "sampling.h"
#include "trace_inline.h"

void pf_default_traverse(pf_traverse_params *t)
{
    t->lambda = 1.0f;
    t->band = 0.5f;
    t->min_height = 0;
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
                T *= 1.0f - pf_node_alpha(pf, e.node, &lk);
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
        pf_entry ch[2];
        int nch = 0;
        for (uint32_t c = nd->first; c < nd->first + 2; c++)
            if (box_interval(&r, nodes[c].bmin, nodes[c].bmax, &t0, &t1) && t1 >= 0.0f && t0 <= tmax)
                ch[nch++] = (pf_entry){c, t0, t1};
        if (nch == 2 && ch[0].t0 < ch[1].t0) {
            stack[sp++] = ch[1];
            stack[sp++] = ch[0];
        } else {
            for (int i = 0; i < nch; i++)
                stack[sp++] = ch[i];
        }
    }
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
        st->terminated_at_nodes += stops;
    }
    return T;
}
