/* bvh_build.h - what the two halves of the BVH2 builder share, inside
 * core/accel only: the build's boxes and points (four floats, SSE where there
 * is SSE), the build context, and the binned-SAH split of a range
 * (bvh_sah.c), which the scheduling of bvh.c (the top levels split level by
 * level, the subtrees on the threads, the reorder) calls. */
#ifndef DP_BVH_BUILD_H
#define DP_BVH_BUILD_H

#include <float.h>
#include <stdatomic.h>
#include <stdint.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "bvh.h"

/* Boxes and points of the build as four floats (the fourth unused), so that on
 * x86-64 a merge is one minps and one maxps. _mm_min_ps(a, b) is (a < b ? a : b)
 * and _mm_max_ps(a, b) is (a > b ? a : b) lane by lane, exactly v3_min and
 * v3_max (vec.h), so both versions build the same tree bit for bit. */
typedef struct aabb {
    _Alignas(16) float lo[4];
    _Alignas(16) float hi[4];
} aabb;
typedef struct pt4 {
    _Alignas(16) float v[4];
} pt4;

static inline aabb aabb_empty(void)
{
    aabb b = {{FLT_MAX, FLT_MAX, FLT_MAX, FLT_MAX}, {-FLT_MAX, -FLT_MAX, -FLT_MAX, -FLT_MAX}};
    return b;
}
#if defined(__SSE2__)
static inline void aabb_grow(aabb *b, const pt4 *p)
{
    __m128 v = _mm_load_ps(p->v);
    _mm_store_ps(b->lo, _mm_min_ps(_mm_load_ps(b->lo), v));
    _mm_store_ps(b->hi, _mm_max_ps(_mm_load_ps(b->hi), v));
}
static inline void aabb_merge(aabb *b, const aabb *o)
{
    _mm_store_ps(b->lo, _mm_min_ps(_mm_load_ps(b->lo), _mm_load_ps(o->lo)));
    _mm_store_ps(b->hi, _mm_max_ps(_mm_load_ps(b->hi), _mm_load_ps(o->hi)));
}
static inline pt4 aabb_center(const aabb *b)
{
    pt4 c;
    _mm_store_ps(c.v, _mm_mul_ps(_mm_add_ps(_mm_load_ps(b->lo), _mm_load_ps(b->hi)), _mm_set1_ps(0.5f)));
    return c;
}
/* (p - lo) * scale lane by lane */
static inline pt4 pt4_offset_scale(const pt4 *p, const pt4 *lo, const pt4 *scale)
{
    pt4 r;
    _mm_store_ps(r.v, _mm_mul_ps(_mm_sub_ps(_mm_load_ps(p->v), _mm_load_ps(lo->v)), _mm_load_ps(scale->v)));
    return r;
}
#else
static inline void aabb_grow(aabb *b, const pt4 *p)
{
    for (int k = 0; k < 4; k++) {
        b->lo[k] = b->lo[k] < p->v[k] ? b->lo[k] : p->v[k];
        b->hi[k] = b->hi[k] > p->v[k] ? b->hi[k] : p->v[k];
    }
}
static inline void aabb_merge(aabb *b, const aabb *o)
{
    for (int k = 0; k < 4; k++) {
        b->lo[k] = b->lo[k] < o->lo[k] ? b->lo[k] : o->lo[k];
        b->hi[k] = b->hi[k] > o->hi[k] ? b->hi[k] : o->hi[k];
    }
}
static inline pt4 aabb_center(const aabb *b)
{
    pt4 c;
    for (int k = 0; k < 4; k++)
        c.v[k] = (b->lo[k] + b->hi[k]) * 0.5f;
    return c;
}
static inline pt4 pt4_offset_scale(const pt4 *p, const pt4 *lo, const pt4 *scale)
{
    pt4 r;
    for (int k = 0; k < 4; k++)
        r.v[k] = (p->v[k] - lo->v[k]) * scale->v[k];
    return r;
}
#endif
static inline float aabb_half_area(const aabb *b)
{
    float ex = b->hi[0] - b->lo[0], ey = b->hi[1] - b->lo[1], ez = b->hi[2] - b->lo[2];
    if (ex < 0.0f)
        return 0.0f;
    return ex * ey + ey * ez + ez * ex;
}

typedef struct build_ctx {
    aabb *box;         /* triangle boxes, permuted with index[] so a range's boxes are contiguous */
    uint32_t *index;   /* permutation being partitioned */
    const dp_tri *tris; /* the input */
    dp_tri *out;       /* the triangles in leaf order (bvh->tris) */
    int threads;
    atomic_int oom;    /* set by any thread that runs out of memory */
} build_ctx;

/* The two halves of a split: their triangle boxes and centroid bounds. */
typedef struct split_out {
    aabb box[2], cb[2];
} split_out;

/* Bounds of index[begin, end): the merge of its triangle boxes, and of its centroids. */
void bvh_range_bounds(const build_ctx *c, uint32_t begin, uint32_t end, aabb *box, aabb *cb);

/* Chooses the SAH split of index[begin, end) (triangle box *box, centroid
 * bounds *cb; binning on up to `threads` threads) and partitions it, filling
 * *out with the halves' bounds. Returns the split point, or 0 for a leaf. */
uint32_t bvh_split_range(build_ctx *c, uint32_t begin, uint32_t end, const aabb *box, const aabb *cb, int threads,
                         split_out *out);

#endif
