/* tracew_body.h - the ordinary traversals (nearest hit, transmittance) over
 * the wide BVH, compiled once per ISA path by tracew_<isa>.c, which define
 * TRACEW_FN(name) to name the functions of that path. A camera ray visits
 * children nearest first, which shrinks tmax soonest; an occlusion ray in slot
 * order (subtreew_transmittance, push_any), since a transmittance product is
 * the same in any order up to rounding and one fixed order keeps images
 * reproducible. */
#include "trace.h"
#include "tracew.h"
#include "tracew_loops.h"

float TRACEW_FN(transmittance)(const dp_bvh *bvh, const dp_ray *ray, dp_trace_stats *st)
{
    const bvhw *w = &bvh->wide;
    ray_pre r;
    ray_prepare(ray, &r);
    const float tmax = ray->tmax;
    float T = 1.0f, tn;
    uint64_t visits = 0, tests = 0;
    if (box_hit(&r, w->root_box, w->root_box + 3, tmax, &tn))
        subtreew_transmittance(w, w->root, &r, ray->skip, tmax, &T, &visits, &tests);
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
    }
    return T;
}

void TRACEW_FN(transmittance2)(const dp_bvh *bvh, const dp_ray *ray0, const dp_ray *ray1, float T[2],
                               dp_trace_stats *st)
{
    const bvhw *w = &bvh->wide;
    if (bvhw_is_leaf(w->root)) { /* a one-leaf tree: nothing to overlap */
        T[0] = TRACEW_FN(transmittance)(bvh, ray0, st);
        T[1] = TRACEW_FN(transmittance)(bvh, ray1, st);
        return;
    }
    ray_pre r0, r1;
    ray_prepare(ray0, &r0);
    ray_prepare(ray1, &r1);
    float tn;
    /* a ray that misses the whole tree keeps T = 1; a walk starts only where T > 0 */
    const int in0 = box_hit(&r0, w->root_box, w->root_box + 3, ray0->tmax, &tn);
    const int in1 = box_hit(&r1, w->root_box, w->root_box + 3, ray1->tmax, &tn);
    T[0] = (float)in0;
    T[1] = (float)in1;
    uint64_t visits = 0, tests = 0;
    if (bvhw_leaf_lag(w))
        subtreew_walks(w, w->root, &r0, &r1, ray0->skip, ray1->skip, ray0->tmax, ray1->tmax, T, &visits, &tests);
    else
        subtreew_packet2(w, w->root, &r0, &r1, ray0->skip, ray1->skip, ray0->tmax, ray1->tmax, T, &visits, &tests);
    if (!in0)
        T[0] = 1.0f;
    if (!in1)
        T[1] = 1.0f;
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
    }
}

/* The transmittance through one BVH2 node's part of the wide tree (bvhw.h's
 * bvhw_part: the prefilter's measurement rays): a child word whole, the
 * hit slots in mask of a wide node (in slot order), or the lanes in mask of
 * one block. Only the part's triangles are crossed. */
float TRACEW_FN(transmittance_part)(const dp_bvh *bvh, uint32_t word, uint32_t mask, const dp_ray *ray,
                                    const dp_ray_dir *dir)
{
    const bvhw *w = &bvh->wide;
    ray_pre r;
    if (dir)
        ray_prepare_dir(ray, dir, &r);
    else
        ray_prepare(ray, &r);
    const float tmax = ray->tmax;
    float T = 1.0f;
    uint64_t visits = 0, tests = 0;
    if (mask == BVHW_PART_WHOLE) {
        subtreew_transmittance(w, word, &r, ray->skip, tmax, &T, &visits, &tests);
    } else if (bvhw_is_leaf(word)) {
        /* the lanes to skip are the block's other triangles (leafw_transmittance
         * counts its tests as the used lanes less those) */
        const tri4_block *b = &w->blocks[bvhw_leaf_first(word)];
        unsigned used = 0;
        for (int l = 0; l < 4; l++)
            used |= (unsigned)(b->id[l] != DP_NO_TRI) << l;
        leafw_transmittance(w, word, &r, ray->skip, tmax, &T, &tests, (int)(~mask & used));
    } else {
        const bvhw_node *n = &w->nodes[word];
        float tn[W];
        int m = nodew_clamped(n, &r, tmax, tn) & (int)mask;
        while (m) {
            int i = __builtin_ctz((unsigned)m);
            m &= m - 1;
            if (subtreew_transmittance(w, n->child[i], &r, ray->skip, tmax, &T, &visits, &tests))
                break;
        }
    }
    return T;
}

int TRACEW_FN(nearest)(const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit, dp_trace_stats *st)
{
    const bvhw *w = &bvh->wide;
    ray_pre r;
    ray_prepare(ray, &r);
    float tmax = ray->tmax, tn;
    int found = 0;
    uint64_t visits = 0, tests = 0;
    uint32_t stack[BVHW_STACK];
    float stack_t[BVHW_STACK];
    int sp = 0;
    if (box_hit(&r, w->root_box, w->root_box + 3, tmax, &tn)) {
        stack[sp] = w->root;
        stack_t[sp++] = tn;
    }
    while (sp > 0) {
        --sp;
        if (stack_t[sp] > tmax) /* entered beyond the nearest hit so far */
            continue;
        uint32_t c = stack[sp];
        visits++;
        if (bvhw_is_leaf(c)) {
            const tri4_block *b = &w->blocks[bvhw_leaf_first(c)];
            for (uint32_t k = bvhw_leaf_count(c); k > 0; k--, b++) {
                tri4_hits h;
                int ntri;
                int m = tri4(b, &r, tmax, &h, &ntri);
                tests += (uint64_t)ntri;
                int best = -1;
                while (m) { /* the nearest lane, the first on a tie */
                    int l = __builtin_ctz((unsigned)m);
                    m &= m - 1;
                    if (b->id[l] != ray->skip && (best < 0 || h.t[l] < h.t[best]) &&
                        (!w->alpha || dp_alpha_camera_hit(w->alpha, b->id[l], h.b0[l], h.b1[l], h.b2[l])))
                        best = l;
                }
                if (best >= 0) {
                    tmax = h.t[best];
                    hit->t = h.t[best];
                    hit->b0 = h.b0[best];
                    hit->b1 = h.b1[best];
                    hit->b2 = h.b2[best];
                    hit->tri = b->id[best];
                    hit->lane = bvhw_lane_ref((uint32_t)(b - w->blocks), best);
                    found = 1;
                }
            }
            continue;
        }
        const bvhw_node *n = &w->nodes[c];
        float t4[W];
        int m = nodew_clamped(n, &r, tmax, t4);
        if (m)
            sp = push_sorted(w, stack, stack_t, sp, n, m, t4);
    }
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
    }
    return found;
}

