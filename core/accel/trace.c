/* trace.c - the ordinary BVH traversals (nearest hit, transmittance) and the
 * hit-point helpers. The kernels are in trace_inline.h. */
#include "trace.h"

#include "trace_inline.h"

#include <assert.h>
#include <math.h>

int dp_trace_nearest(const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit, dp_trace_stats *st)
{
    if (bvh->ntris == 0)
        return 0;
    assert(bvh->wide.nblocks); /* bvh_build and the scene-file reader always build it */
    return dp_tracew_nearest(bvh, ray, hit, st);
}

int dp_trace2_nearest(const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit, dp_trace_stats *st)
{
    if (bvh->ntris == 0)
        return 0;
    ray_pre r;
    ray_prepare(ray, &r);
    float tmax = ray->tmax;
    int found = 0;
    uint64_t visits = 0, tests = 0;
    uint32_t stack[BVH_MAX_DEPTH * 2];
    int sp = 0;
    float tn;
    const bvh_node *nodes = bvh->nodes;
    if (box_hit(&r, nodes[0].bmin, nodes[0].bmax, tmax, &tn))
        stack[sp++] = 0;
    while (sp > 0) {
        const bvh_node *nd = &nodes[stack[--sp]];
        visits++;
        if (bvh_is_leaf(nd)) {
            for (uint32_t i = nd->first; i < nd->first + nd->count; i++) {
                dp_hit h;
                tests++;
                if (i != ray->skip && tri_hit(&r, &bvh->tris[i], tmax, &h) &&
                    (!bvh->wide.alpha || dp_alpha_camera_hit(bvh->wide.alpha, i, h.b0, h.b1, h.b2))) {
                    tmax = h.t;
                    h.tri = i;
                    h.lane = DP_NO_TRI;
                    *hit = h;
                    found = 1;
                }
            }
            continue;
        }
        const bvh_node *l = &nodes[nd->first], *rr = &nodes[nd->first + 1];
        float tl, tr;
        int hl = box_hit(&r, l->bmin, l->bmax, tmax, &tl);
        int hr = box_hit(&r, rr->bmin, rr->bmax, tmax, &tr);
        assert(sp + 2 <= (int)(sizeof stack / sizeof stack[0])); /* depth <= BVH_MAX_DEPTH bounds the stack */
        if (hl && hr) {
            /* Push the far child first so the near one is popped next. */
            if (tl <= tr) {
                stack[sp++] = nd->first + 1;
                stack[sp++] = nd->first;
            } else {
                stack[sp++] = nd->first;
                stack[sp++] = nd->first + 1;
            }
        } else if (hl) {
            stack[sp++] = nd->first;
        } else if (hr) {
            stack[sp++] = nd->first + 1;
        }
    }
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
    }
    return found;
}

float dp_trace_transmittance(const dp_bvh *bvh, const dp_ray *ray, dp_trace_stats *st)
{
    if (bvh->ntris == 0)
        return 1.0f;
    assert(bvh->wide.nblocks); /* bvh_build and the scene-file reader always build it */
    return dp_tracew_transmittance(bvh, ray, st);
}

void dp_trace_transmittance2(const dp_bvh *bvh, const dp_ray *ray0, const dp_ray *ray1, float T[2],
                             dp_trace_stats *st)
{
    if (bvh->ntris == 0) {
        T[0] = T[1] = 1.0f;
        return;
    }
    assert(bvh->wide.nblocks);
    dp_tracew_transmittance2(bvh, ray0, ray1, T, st);
}

void dp_ray_dir_prepare(dp_vec3 d, dp_ray_dir *out) { ray_dir_prepare(d, out); }

float dp_trace_transmittance_from(const dp_bvh *bvh, uint32_t root, const dp_ray *ray, dp_trace_stats *st)
{
    if (bvh->ntris == 0)
        return 1.0f;
    ray_pre r;
    ray_prepare(ray, &r);
    const float tmax = ray->tmax;
    float T = 1.0f;
    uint64_t visits = 0, tests = 0;
    uint32_t stack[BVH_MAX_DEPTH * 2];
    int sp = 0;
    float tn;
    const bvh_node *nodes = bvh->nodes;
    if (box_hit(&r, nodes[root].bmin, nodes[root].bmax, tmax, &tn))
        stack[sp++] = root;
    while (sp > 0) {
        const bvh_node *nd = &nodes[stack[--sp]];
        visits++;
        if (bvh_is_leaf(nd)) {
            if (leaf_transmittance(bvh, nd, &r, ray->skip, tmax, &T, &tests))
                break;
            continue;
        }
        const bvh_node *l = &nodes[nd->first], *rr = &nodes[nd->first + 1];
        float tl, tr;
        int hl = box_hit(&r, l->bmin, l->bmax, tmax, &tl);
        int hr = box_hit(&r, rr->bmin, rr->bmax, tmax, &tr);
        assert(sp + 2 <= (int)(sizeof stack / sizeof stack[0])); /* depth <= BVH_MAX_DEPTH bounds the stack */
        if (hl && hr) {
            if (tl <= tr) {
                stack[sp++] = nd->first + 1;
                stack[sp++] = nd->first;
            } else {
                stack[sp++] = nd->first;
                stack[sp++] = nd->first + 1;
            }
        } else if (hl) {
            stack[sp++] = nd->first;
        } else if (hr) {
            stack[sp++] = nd->first + 1;
        }
    }
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
    }
    return T;
}

int dp_ray_box(const dp_ray *ray, const float bmin[3], const float bmax[3], float *t0, float *t1)
{
    ray_pre r;
    ray_prepare(ray, &r);
    const float lo[4] = {bmin[0], bmin[1], bmin[2], 0.0f}, hi[4] = {bmax[0], bmax[1], bmax[2], 0.0f};
    return box_interval(&r, lo, hi, t0, t1); /* reads four floats from each */
}

void dp_hit_point(const dp_tri *tri, const dp_hit *hit, dp_vec3 *p, dp_vec3 *err)
{
    dp_vec3 s1 = v3_mul(v3_sub(tri->v[1], tri->v[0]), hit->b1);
    dp_vec3 s2 = v3_mul(v3_sub(tri->v[2], tri->v[0]), hit->b2);
    dp_vec3 s = v3_add(s1, s2);
    *p = v3_add(tri->v[0], s);
    /* The rounding error of the final sum, exactly (Knuth's TwoSum): for a flat
     * floor at 1e6 it is 0, where a gamma(1)|p| bound would be a whole ulp. The
     * edge terms add at most gamma(4) of their size. */
    const float *a = &tri->v[0].x, *b = &s.x, *sum = &p->x;
    float e[3];
    for (int i = 0; i < 3; i++) {
        float bb = sum[i] - a[i];
        e[i] = fabsf((a[i] - (sum[i] - bb)) + (b[i] - bb));
    }
    *err = v3_add(v3(e[0], e[1], e[2]), v3_mul(v3_add(v3_abs(s1), v3_abs(s2)), DP_GAMMA(4)));
}

dp_vec3 dp_tri_normal(const dp_tri *tri)
{
    return v3_norm(v3_cross(v3_sub(tri->v[1], tri->v[0]), v3_sub(tri->v[2], tri->v[0])));
}

dp_vec3 dp_offset_origin(dp_vec3 p, dp_vec3 perr, dp_vec3 n, dp_vec3 w)
{
    float d = v3_dot(v3_abs(n), perr);
    dp_vec3 off = v3_mul(n, d);
    if (v3_dot(w, n) < 0.0f)
        off = v3_mul(off, -1.0f);
    dp_vec3 po = v3_add(p, off);
    float *pc = &po.x;
    const float *oc = &off.x;
    for (int i = 0; i < 3; i++) {
        if (oc[i] > 0.0f)
            pc[i] = nextafterf(pc[i], INFINITY);
        else if (oc[i] < 0.0f)
            pc[i] = nextafterf(pc[i], -INFINITY);
    }
    return po;
}
