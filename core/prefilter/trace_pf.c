/* trace_pf.c - cone traversal over prefiltered nodes (Lacewell et al. 2008, Sec. 4).
 *
 * At a node entered at distance t, with r = diag / (lambda * w(t)) and
 * w(t) = width0 + spread * t: r <= 1 - band stops; r >= 1 descends; in between
 * the ray stops with probability (1 - r) / band, drawn from a hash of the ray's
 * key and the node index, so images do not pop as lambda, distance or the ray
 * count change, and stay deterministic. A stop composites the node by the
 * length of the ray's chord through it (pf_stop_transmittance). */
#include <math.h>
#include <string.h>

#include "prefilter.h"
#include "core/util/sampling.h"
#include "core/accel/trace4_kernels.h"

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
    uint32_t child; /* wide child word */
    uint32_t ref;   /* the BVH2 node it stands for: opacities, flags, heights */
    float t0, t1;
    float d2;       /* squared box diagonal */
} pf_entry;

/* Squared diagonal of child i's box. */
static inline float child_d2(const bvh4_node *n, int i)
{
    float dx = n->hi[0][i] - n->lo[0][i], dy = n->hi[1][i] - n->lo[1][i], dz = n->hi[2][i] - n->lo[2][i];
    return dx * dx + dy * dy + dz * dz;
}

/* The cone traversal over the wide tree (one body for every ISA path). A stop
 * candidate is a child of a wide node, i.e. a BVH2 node that survived the
 * collapse; the BVH2 levels folded into a wide node are descended through. */
static inline __attribute__((always_inline)) float transmittance_pf4(int isa, const dp_bvh *bvh,
                                                                     const dp_prefilter *pf,
                                                                     const pf_traverse_params *tp, const dp_ray *ray,
                                                                     uint64_t key, dp_trace_stats *st)
{
    const bvh4 *w = &bvh->wide;
    ray_pre r;
    ray_prepare(ray, &r);
    pf_lookup lk;
    pf_lookup_init(&lk, ray->d);
    const float tmax = ray->tmax;
    const float inv_lambda = tp->lambda > 0.0f ? 1.0f / tp->lambda : 0.0f;
    const float band = tp->band, stop_below = 1.0f - tp->band;
    float T = 1.0f;
    uint64_t visits = 0, tests = 0, stops = 0;
    pf_entry stack[BVH4_STACK];
    int sp = 0;
    const bvh_node *nodes = bvh->nodes;
    float t0, t1;
    if (box_interval(&r, nodes[0].bmin, nodes[0].bmax, &t0, &t1) && t1 >= 0.0f && t0 <= tmax) {
        float dx = nodes[0].bmax[0] - nodes[0].bmin[0], dy = nodes[0].bmax[1] - nodes[0].bmin[1],
              dz = nodes[0].bmax[2] - nodes[0].bmin[2];
        stack[sp++] = (pf_entry){w->root, w->root_ref, t0, t1, dx * dx + dy * dy + dz * dz};
    }
    while (sp > 0) {
        pf_entry e = stack[--sp];
        visits++;
        /* Cheapest tests first: crossed whole and small enough against the cone
         * (all in the entry), then translucent; only then are the prefilter's
         * opacities and the BVH2 box touched. */
        float w0 = ray->cone.width0 + ray->cone.spread * e.t0;
        float reach = w0 * inv_lambda; /* diag / reach = r */
        float d2 = e.d2;
        if (e.t0 > 0.0f && e.t1 < tmax && d2 < reach * reach && !(pf->flags[e.ref] & PF_FLAG_OPAQUE) &&
            (tp->min_height == 0 || pf->height[e.ref] >= tp->min_height)) {
            {
                float rr = sqrtf(d2) / reach;
                int stop = rr <= stop_below;
                if (!stop) {
                    uint64_t h = dp_mix64(key ^ ((uint64_t)e.ref * 0x9e3779b97f4a7c15ull));
                    stop = (float)(h >> 40) * 0x1.0p-24f * band < 1.0f - rr;
                }
                if (stop) {
                    stops++;
                    const bvh_node *nd = &nodes[e.ref];
                    const float ext[3] = {nd->bmax[0] - nd->bmin[0], nd->bmax[1] - nd->bmin[1],
                                          nd->bmax[2] - nd->bmin[2]};
                    T *= pf_stop_transmittance(tp->transmittance, pf_node_alpha(pf, e.ref, &lk), ext, ray->d,
                                               e.t0, e.t1);
                    if (T < DP_T_CUTOFF) {
                        T = 0.0f;
                        break;
                    }
                    continue;
                }
            }
        }
        if (bvh4_is_leaf(e.child)) {
            if (leaf4_transmittance(isa, w, e.child, &r, ray->skip, tmax, &T, &tests))
                break;
            continue;
        }
        const bvh4_node *n = &w->nodes[e.child];
        float c0[4], c1[4];
        int m = node4_raw(isa, n, &r, tmax, c0, c1);
        /* Push by descending entry distance, so the nearest is popped first. */
        int base = sp;
        while (m) {
            int i = __builtin_ctz((unsigned)m);
            m &= m - 1;
            int j = sp++;
            while (j > base && stack[j - 1].t0 < c0[i]) {
                stack[j] = stack[j - 1];
                j--;
            }
            stack[j] = (pf_entry){n->child[i], n->ref[i], c0[i], c1[i], child_d2(n, i)};
        }
        for (int i = base; i < sp; i++)
            bvh4_prefetch(w, stack[i].child);
    }
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
        st->terminated_at_nodes += stops;
    }
    return T;
}

static float transmittance_pf4_scalar(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp,
                                      const dp_ray *ray, uint64_t key, dp_trace_stats *st)
{
    return transmittance_pf4(DP_ISA_SCALAR, bvh, pf, tp, ray, key, st);
}
#if DP_HAVE_SSE2
static float transmittance_pf4_sse2(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp,
                                    const dp_ray *ray, uint64_t key, dp_trace_stats *st)
{
    return transmittance_pf4(DP_ISA_SSE2, bvh, pf, tp, ray, key, st);
}
#endif

float dp_trace_transmittance_pf(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp,
                                const dp_ray *ray, uint64_t key, dp_trace_stats *st)
{
    if (bvh->ntris == 0 || !bvh->wide.nblocks)
        return 1.0f;
#if DP_HAVE_SSE2
    if (dp_isa_active() == DP_ISA_SSE2)
        return transmittance_pf4_sse2(bvh, pf, tp, ray, key, st);
#endif
    return transmittance_pf4_scalar(bvh, pf, tp, ray, key, st);
}
