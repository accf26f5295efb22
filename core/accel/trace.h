/* trace.h - ray queries against a BVH: nearest hit for camera rays, and
 * transmittance (product of 1 - alpha over every crossing) for occlusion rays. */
#ifndef DP_TRACE_H
#define DP_TRACE_H

#include <stdint.h>

#include "bvh.h"
#include "core/util/vec.h"

/* Transmittance below which an occlusion ray stops and reports 0. */
#define DP_T_CUTOFF 1e-4f

#ifndef DP_NO_TRI
#define DP_NO_TRI 0xffffffffu
#endif

/* A ray cone: width at the origin and growth of the width per unit distance
 * (DESIGN.md, "Cones"). Ordinary traversal ignores it; prefiltering uses it. */
typedef struct dp_cone {
    float width0;
    float spread; /* d(width)/dt */
} dp_cone;

typedef struct dp_ray {
    dp_vec3 o, d; /* d need not be normalised; t is in units of |d| */
    float tmax;   /* hits with 0 < t < tmax count */
    uint32_t skip; /* triangle the ray leaves (never hit), or DP_NO_TRI */
    dp_cone cone;
} dp_ray;

typedef struct dp_hit {
    float t;
    float b0, b1, b2; /* barycentrics of v[0], v[1], v[2] */
    uint32_t tri;     /* the triangle's index in leaf order (bvh->tris, the blocks' id) */
    uint32_t lane;    /* where its vertices are: bvhw_lane_ref(block, lane) (wide traversals;
                       * DP_NO_TRI from the BVH2's) */
} dp_hit;

typedef struct dp_trace_stats {
    uint64_t node_visits;
    uint64_t tri_tests;
    uint64_t terminated_at_nodes;
    uint64_t cone_visits; /* of node_visits, those the prefiltered traversal judged itself (the
                           * rest an ordinary traversal's, below nodes where no stop can happen) */
    uint64_t stop_candidates; /* BVH2 nodes folded into wide nodes or packed into blocks whose interval
                               * a prefiltered ray formed to judge a stop there */
} dp_trace_stats;

/* Nearest hit with every triangle opaque. Returns 1 and fills *hit, or 0 on a miss. */
int dp_trace_nearest(const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit, dp_trace_stats *st);

/* Transmittance along the ray: the product of (1 - alpha) over every triangle it
 * crosses with 0 < t < tmax, each crossing counted once (shared edges and vertices
 * included). Stops and returns 0 once below DP_T_CUTOFF; returns 0 at the first hit
 * when the tree is all opaque. */
float dp_trace_transmittance(const dp_bvh *bvh, const dp_ray *ray, dp_trace_stats *st);

/* Two rays' transmittances at once (T[0] for ray0, T[1] for ray1), each the
 * bits, visits and tests dp_trace_transmittance gives it: one stack for both
 * where the tree stays in the cache (each node fetched once), their walks
 * taking turns where it composites late (one waits on memory while the other
 * works): tracew_loops.h, subtreew_packet2 and subtreew_walks. */
void dp_trace_transmittance2(const dp_bvh *bvh, const dp_ray *ray0, const dp_ray *ray1, float T[2],
                             dp_trace_stats *st);

/* The same queries on the wide tree (bvh->wide, tracew.c) on the active ISA
 * path, which dp_trace_nearest and dp_trace_transmittance call (a non-empty
 * tree always has its wide tree), and the nearest hit on the BVH2, which
 * tests hold the wide traversal to. */
int dp_tracew_nearest(const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit, dp_trace_stats *st);
float dp_tracew_transmittance(const dp_bvh *bvh, const dp_ray *ray, dp_trace_stats *st);
void dp_tracew_transmittance2(const dp_bvh *bvh, const dp_ray *ray0, const dp_ray *ray1, float T[2],
                              dp_trace_stats *st);
int dp_trace2_nearest(const dp_bvh *bvh, const dp_ray *ray, dp_hit *hit, dp_trace_stats *st);

/* Same, for the BVH2 subtree under node `root` only, on the BVH2. */
float dp_trace_transmittance_from(const dp_bvh *bvh, uint32_t root, const dp_ray *ray, dp_trace_stats *st);

/* What a ray's set-up takes from its direction alone (the reciprocals, the
 * signs, the watertight test's shear), for many rays along one direction. */
typedef struct dp_ray_dir {
    float inv[3];
    int neg[3];
    int kx, ky, kz;
    float sx, sy, sz;
} dp_ray_dir;
void dp_ray_dir_prepare(dp_vec3 d, dp_ray_dir *out);

/* Same, on the wide tree, for the part of it that one BVH2 node is (bvhw.h's
 * bvhw_part, from bvhw_parts: prefiltering measures nodes this way), on the
 * active ISA path: the same bits on every path. dir: ray->d's
 * dp_ray_dir_prepare, or NULL (then it is computed). */
float dp_tracew_transmittance_part(const dp_bvh *bvh, uint32_t word, uint32_t mask, const dp_ray *ray,
                                   const dp_ray_dir *dir);

/* The ray's parameter interval [*t0, *t1] inside the box, unclamped (t0 < 0 when
 * the origin is inside, or behind). Returns 0 if the line misses the box. */
int dp_ray_box(const dp_ray *ray, const float bmin[3], const float bmax[3], float *t0, float *t1);

/* The hit point p = v0 + b1 (v1 - v0) + b2 (v2 - v0) and a conservative bound on
 * its floating-point error per component. The affine form keeps p on the plane
 * for any barycentrics, and the final sum's rounding error is taken exactly
 * (TwoSum), so the bound is tight: 0 for a flat floor at 1e6, where pbrt-v4's
 * gamma(7) (|b0 v0| + |b1 v1| + |b2 v2|) would be seven ulps. */
void dp_hit_point(const dp_tri *tri, const dp_hit *hit, dp_vec3 *p, dp_vec3 *err);

/* Unit geometric normal of a triangle (v1 - v0) x (v2 - v0), normalised. */
dp_vec3 dp_tri_normal(const dp_tri *tri);

/* Moves p off its surface along the geometric normal n, to the side of w, by p's
 * error bound, then one ulp further away (pbrt-v4's OffsetRayOrigin), so a ray
 * leaving in w cannot re-hit the surface it starts on at any scene scale. */
dp_vec3 dp_offset_origin(dp_vec3 p, dp_vec3 perr, dp_vec3 n, dp_vec3 w);

#endif
