/* trace4.c - the ordinary traversals (nearest hit, transmittance) over the
 * 4-wide BVH, one function per ISA path, all from one always-inline body so
 * every path visits nodes and composites crossings in the same order. Children
 * are visited nearest first: for camera rays that shrinks tmax soonest, for
 * occlusion rays through an opaque or dense canopy it reaches the blocking
 * layers first (a transmittance product is the same in any order up to
 * rounding, so one fixed order keeps images reproducible). */
#include "trace.h"

#include "trace4_kernels.h"

static inline __attribute__((always_inline)) float transmittance4(int isa, const dp_bvh *bvh, const dp_ray *ray,
                                                                  dp_trace_stats *st)
{
    const bvh4 *w = &bvh->wide;
    ray_pre r;
    ray_prepare(ray, &r);
    const float tmax = ray->tmax;
    float T = 1.0f, tn;
    uint64_t visits = 0, tests = 0;
    uint32_t stack[BVH4_STACK];
    int sp = 0;
    if (box_hit(&r, bvh->nodes[0].bmin, bvh->nodes[0].bmax, tmax, &tn))
        stack[sp++] = w->root;
    while (sp > 0) {
        uint32_t c = stack[--sp];
        visits++;
        if (bvh4_is_leaf(c)) {
            if (leaf4_transmittance(isa, w, c, &r, ray->skip, tmax, &T, &tests))
                break;
            continue;
        }
        const bvh4_node *n = &w->nodes[c];
        float t4[4];
        int m = node4_clamped(isa, n, &r, tmax, t4);
        if (m) {
            int sp0 = sp;
            sp = push_sorted(stack, NULL, sp, n, m, t4);
            for (int i = sp0; i < sp; i++)
                bvh4_prefetch(w, stack[i]);
        }
    }
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
    }
    return T;
}

static inline __attribute__((always_inline)) int nearest4(int isa, const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit,
                                                          dp_trace_stats *st)
{
    const bvh4 *w = &bvh->wide;
    ray_pre r;
    ray_prepare(ray, &r);
    float tmax = ray->tmax, tn;
    int found = 0;
    uint64_t visits = 0, tests = 0;
    uint32_t stack[BVH4_STACK];
    float stack_t[BVH4_STACK];
    int sp = 0;
    if (box_hit(&r, bvh->nodes[0].bmin, bvh->nodes[0].bmax, tmax, &tn)) {
        stack[sp] = w->root;
        stack_t[sp++] = tn;
    }
    while (sp > 0) {
        --sp;
        if (stack_t[sp] > tmax) /* entered beyond the nearest hit so far */
            continue;
        uint32_t c = stack[sp];
        visits++;
        if (bvh4_is_leaf(c)) {
            const bvh4_tris *b = &w->blocks[bvh4_leaf_first(c)];
            for (uint32_t k = bvh4_leaf_count(c); k > 0; k--, b++) {
                tri4_hits h;
                tests += (uint64_t)tri4_count(b);
                int m = tri4(isa, b, &r, tmax, &h);
                int best = -1;
                while (m) { /* the nearest lane, the first on a tie */
                    int l = __builtin_ctz((unsigned)m);
                    m &= m - 1;
                    if (b->id[l] != ray->skip && (best < 0 || h.t[l] < h.t[best]))
                        best = l;
                }
                if (best >= 0) {
                    tmax = h.t[best];
                    hit->t = h.t[best];
                    hit->b0 = h.b0[best];
                    hit->b1 = h.b1[best];
                    hit->b2 = h.b2[best];
                    hit->tri = b->id[best];
                    found = 1;
                }
            }
            continue;
        }
        const bvh4_node *n = &w->nodes[c];
        float t4[4];
        int m = node4_clamped(isa, n, &r, tmax, t4);
        if (m) {
            int sp0 = sp;
            sp = push_sorted(stack, stack_t, sp, n, m, t4);
            for (int i = sp0; i < sp; i++)
                bvh4_prefetch(w, stack[i]);
        }
    }
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
    }
    return found;
}

static float transmittance4_scalar(const dp_bvh *b, const dp_ray *r, dp_trace_stats *st)
{
    return transmittance4(DP_ISA_SCALAR, b, r, st);
}
static int nearest4_scalar(const dp_bvh *b, const dp_ray *r, dp_hit *h, dp_trace_stats *st)
{
    return nearest4(DP_ISA_SCALAR, b, r, h, st);
}
#if DP_HAVE_SSE2
static float transmittance4_sse2(const dp_bvh *b, const dp_ray *r, dp_trace_stats *st)
{
    return transmittance4(DP_ISA_SSE2, b, r, st);
}
static int nearest4_sse2(const dp_bvh *b, const dp_ray *r, dp_hit *h, dp_trace_stats *st)
{
    return nearest4(DP_ISA_SSE2, b, r, h, st);
}
#endif

float dp_trace4_transmittance(const dp_bvh *bvh, const dp_ray *ray, dp_trace_stats *st)
{
#if DP_HAVE_SSE2
    if (dp_isa_active() == DP_ISA_SSE2)
        return transmittance4_sse2(bvh, ray, st);
#endif
    return transmittance4_scalar(bvh, ray, st);
}

int dp_trace4_nearest(const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit, dp_trace_stats *st)
{
#if DP_HAVE_SSE2
    if (dp_isa_active() == DP_ISA_SSE2)
        return nearest4_sse2(bvh, ray, hit, st);
#endif
    return nearest4_scalar(bvh, ray, hit, st);
}
