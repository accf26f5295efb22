/* bvhw.h - the wide BVH (BVHW_WIDTH children a node) that ordinary and
 * prefiltered traversals run on.
 *
 * Built by collapsing the binned-SAH BVH2 (bvh.h): each wide node takes the
 * BVH2 node's children and opens the largest of them (by surface area) until it
 * has BVHW_WIDTH, the greedy SAH-aware collapse of Embree's BVH4/BVH8 and of
 * Ylitie, Karras and Laine 2017. Child boxes are stored structure-of-arrays so
 * one slab test covers all children (one AVX2 or two SSE2 operations); each child keeps the index of the BVH2 node it came from, so
 * the prefilter's per-node opacities, flags and heights (indexed by BVH2 node)
 * serve the wide tree unchanged. Leaves are runs of 4-triangle blocks laid out
 * for the SIMD watertight test (Embree's Triangle4). Flat arrays and 32-bit
 * indices: nothing here holds a pointer. */
#ifndef DP_BVHW_H
#define DP_BVHW_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#if defined(__SSE2__) && !defined(TRACEW_SCALAR)
#include <xmmintrin.h>
#include <emmintrin.h>
#define DP_BVHW_SSE 1 /* the box helpers below on four lanes; TRACEW_SCALAR: the portable path */
#endif

#include "core/scene/texture.h"
#include "core/scene/trilist.h"

#ifndef DP_NO_TRI
#define DP_NO_TRI 0xffffffffu /* no triangle (also in trace.h) */
#endif
/* Children per wide node: 8 measured faster than 4 on the bench's bush (README). */
#ifndef BVHW_WIDTH
#define BVHW_WIDTH 8
#endif
_Static_assert(BVHW_WIDTH == 4 || BVHW_WIDTH == 8, "the kernels handle 4 and 8 children");

#define BVHW_EMPTY 0xffffffffu /* an unused child slot */
#define BVHW_LEAF 0x80000000u  /* child word: leaf flag | first block << 3 | block count */
#define BVHW_LEAF_BLOCKS 7u    /* at most this many blocks per leaf (BVH2 leaves hold <= 8 triangles) */

static inline int bvhw_is_leaf(uint32_t c) { return c != BVHW_EMPTY && (c & BVHW_LEAF); }
static inline uint32_t bvhw_leaf_first(uint32_t c) { return (c & ~BVHW_LEAF) >> 3; }
static inline uint32_t bvhw_leaf_count(uint32_t c) { return c & BVHW_LEAF_BLOCKS; }

/* One wide node: 32 x BVHW_WIDTH bytes (two or four cache lines). An empty
 * slot has lo = +inf and hi = -inf on every axis, which every slab test misses. */
typedef struct bvhw_node {
    float lo[3][BVHW_WIDTH], hi[3][BVHW_WIDTH]; /* [axis][child] */
    uint32_t child[BVHW_WIDTH]; /* wide node index, a leaf word, or BVHW_EMPTY */
    uint32_t ref[BVHW_WIDTH];   /* the BVH2 node the child stands for */
} bvhw_node;

/* The BVH2 nodes a wide node folded in (opened during the collapse), in the
 * order they were opened, so an ancestor comes before its descendants: the
 * prefiltered traversal may stop at one of them instead of at the children it
 * covers (mask: bit i for child slot i; its box is theirs, bvhw_slots_box).
 * Read only by prefiltered rays, so kept beside the nodes, not in them. */
#define BVHW_FOLDED (BVHW_WIDTH - 2)
typedef struct bvhw_folded {
    float d2[BVHW_FOLDED];     /* squared box diagonal */
    uint32_t ref[BVHW_FOLDED]; /* the BVH2 node */
    uint8_t mask[BVHW_FOLDED]; /* the child slots under it */
    uint8_t n;
} bvhw_folded;

/* The BVH2 nodes inside a packed block (bvhw.c), ancestors first, each with
 * the lanes it holds: prefiltered rays may stop at them, as on the binary
 * tree, and then test only the other lanes. Beside the blocks, not in them. */
#define BVHW_PACK 4 /* a BVH2 subtree of at most this many triangles is one block */
#define BVHW_SUB 6  /* nodes strictly inside a subtree of <= 4 triangles */
#define BVHW_SUB_SPAN 8 /* ... numbered within this many of the subtree's first child (bvhw.c packs no other) */
typedef struct bvhw_sub {
    uint32_t first;          /* the BVH2 index of the subtree root's first child */
    uint8_t node[BVHW_SUB];  /* node j: its lanes (bits 0-3) | its BVH2 index - first (bits 4-6) */
    uint8_t n;
    uint8_t reserved;
} bvhw_sub;

/* Node j of a packed block's records: its BVH2 index (its box and squared
 * diagonal are its lanes', bvhw_lanes_box) and its lanes. */
static inline uint32_t bvhw_sub_ref(const bvhw_sub *s, int j) { return s->first + (uint32_t)(s->node[j] >> 4); }
static inline unsigned bvhw_sub_mask(const bvhw_sub *s, int j) { return s->node[j] & 15u; }

/* Four triangles, structure of arrays. Unused lanes have id DP_NO_TRI. */
typedef struct tri4_block {
    float v[3][3][4]; /* [vertex][axis][lane] */
    float alpha[4];
    uint32_t id[4];   /* index into the BVH2's leaf-ordered triangles */
} tri4_block;

/* A triangle's place in the wide tree: block << 2 | lane (dp_hit.lane). */
static inline uint32_t bvhw_lane_ref(uint32_t block, int lane) { return block << 2 | (uint32_t)lane; }

/* The triangle at lane_ref of blocks[] (its vertices and opacity, bit for bit
 * those it was built from). */
static inline void bvhw_block_triangle(const tri4_block *blocks, uint32_t lane_ref, dp_tri *t)
{
    const tri4_block *b = &blocks[lane_ref >> 2];
    const unsigned l = lane_ref & 3u;
    for (int k = 0; k < 3; k++) {
        t->v[k].x = b->v[k][0][l];
        t->v[k].y = b->v[k][1][l];
        t->v[k].z = b->v[k][2][l];
    }
    t->alpha = b->alpha[l];
}

#ifdef DP_BVHW_SSE
/* All ones in lane i where bit i of m (4 bits) is set. */
static inline __m128 bvhw_lane_mask(unsigned m)
{
    const __m128i bit = _mm_set_epi32(8, 4, 2, 1);
    return _mm_castsi128_ps(_mm_cmpeq_epi32(_mm_and_si128(_mm_set1_epi32((int)m), bit), bit));
}
/* x where mask, else y, lane by lane. */
static inline __m128 bvhw_select(__m128 mask, __m128 x, __m128 y)
{
    return _mm_or_ps(_mm_and_ps(mask, x), _mm_andnot_ps(mask, y));
}
/* (min x, min y, min z, +inf) and (max ..., -inf) of per-axis lanes x, y, z:
 * a transpose, so the box comes out in one register each (no scalar stores
 * that a four-float load would then wait on). */
static inline void bvhw_reduce_box(__m128 lx, __m128 ly, __m128 lz, __m128 hx, __m128 hy, __m128 hz, __m128 *lo,
                                   __m128 *hi)
{
    __m128 lw = _mm_set1_ps(INFINITY), hw = _mm_set1_ps(-INFINITY);
    _MM_TRANSPOSE4_PS(lx, ly, lz, lw);
    _MM_TRANSPOSE4_PS(hx, hy, hz, hw);
    *lo = _mm_min_ps(_mm_min_ps(lx, ly), _mm_min_ps(lz, lw));
    *hi = _mm_max_ps(_mm_max_ps(hx, hy), _mm_max_ps(hz, hw));
}

/* The lanes of one axis of block b's three vertices (v: b->v[0][a]; the
 * vertices are 12 floats apart) where `in`, their min and their max. */
static inline void bvhw_lane_bounds(const float *v, __m128 in, __m128 *lo, __m128 *hi)
{
    const __m128 v0 = _mm_loadu_ps(v), v1 = _mm_loadu_ps(v + 12), v2 = _mm_loadu_ps(v + 24);
    *lo = bvhw_select(in, _mm_min_ps(_mm_min_ps(v0, v1), v2), _mm_set1_ps(INFINITY));
    *hi = bvhw_select(in, _mm_max_ps(_mm_max_ps(v0, v1), v2), _mm_set1_ps(-INFINITY));
}

/* bvhw_lanes_box (below) into registers: lo, hi = (x, y, z, unused). Written
 * out axis by axis: a loop over arrays of registers kept them on the stack. */
static inline void bvhw_lanes_box4(const tri4_block *b, unsigned mask, __m128 *lo, __m128 *hi)
{
    _Static_assert(sizeof b->v[0] == 12 * sizeof(float), "vertices 12 floats apart");
    const __m128 in = bvhw_lane_mask(mask);
    __m128 lx, ly, lz, hx, hy, hz;
    bvhw_lane_bounds(b->v[0][0], in, &lx, &hx);
    bvhw_lane_bounds(b->v[0][1], in, &ly, &hy);
    bvhw_lane_bounds(b->v[0][2], in, &lz, &hz);
    bvhw_reduce_box(lx, ly, lz, hx, hy, hz, lo, hi);
}

/* The slots of one axis (lo: n->lo[a], hi: n->hi[a]) where in0 (slots 0-3)
 * and in1 (4-7), as four lanes each: their min and their max. */
static inline void bvhw_slot_bounds(const float *lo, const float *hi, __m128 in0, __m128 in1, __m128 *l, __m128 *h)
{
    const __m128 inf = _mm_set1_ps(INFINITY), ninf = _mm_set1_ps(-INFINITY);
    *l = bvhw_select(in0, _mm_loadu_ps(lo), inf);
    *h = bvhw_select(in0, _mm_loadu_ps(hi), ninf);
#if BVHW_WIDTH == 8
    *l = _mm_min_ps(*l, bvhw_select(in1, _mm_loadu_ps(lo + 4), inf));
    *h = _mm_max_ps(*h, bvhw_select(in1, _mm_loadu_ps(hi + 4), ninf));
#else
    (void)in1;
#endif
}

/* bvhw_slots_box (below) into registers: lo, hi = (x, y, z, unused). */
static inline void bvhw_slots_box4(const bvhw_node *n, unsigned mask, __m128 *lo, __m128 *hi)
{
    const __m128 in0 = bvhw_lane_mask(mask & 15u), in1 = bvhw_lane_mask((mask >> 4) & 15u);
    __m128 lx, ly, lz, hx, hy, hz;
    bvhw_slot_bounds(n->lo[0], n->hi[0], in0, in1, &lx, &hx);
    bvhw_slot_bounds(n->lo[1], n->hi[1], in0, in1, &ly, &hy);
    bvhw_slot_bounds(n->lo[2], n->hi[2], in0, in1, &lz, &hz);
    bvhw_reduce_box(lx, ly, lz, hx, hy, hz, lo, hi);
}
#endif

/* The box of the BVH2 node that holds lanes `mask` of block b (a bvhw_sub
 * record's node: the BVH2 boxes are not kept once a scene is prepared): the
 * float min/max of their vertices, which is how the builder forms every box
 * (bvh_build.h), so the values are the node's. Only the sign of a zero can
 * differ (where -0 and 0 tie, the builder's merge order picks one, and so do
 * the orders here), and no result reads it: a slab distance from it differs
 * only in its sign, a node entered at t0 = +-0 never stops (the stop rule asks
 * t0 > 0), and an extent of +-0 is flat either way. box[6..7] are padding for
 * box_interval's four-float loads. Asked per stop candidate, so without a
 * branch on the mask (it varies from call to call). */
static inline void bvhw_lanes_box(const tri4_block *b, unsigned mask, float box[8])
{
#ifdef DP_BVHW_SSE
    __m128 lo, hi;
    bvhw_lanes_box4(b, mask, &lo, &hi);
    _mm_storeu_ps(box, lo);
    _mm_storeu_ps(box + 3, hi);
#else
    for (int a = 0; a < 3; a++) {
        float lo = INFINITY, hi = -INFINITY;
        for (int l = 0; l < 4; l++) {
            const int in = (mask >> l) & 1u;
            for (int k = 0; k < 3; k++) {
                float v = b->v[k][a][l], vl = in ? v : INFINITY, vh = in ? v : -INFINITY;
                lo = lo < vl ? lo : vl;
                hi = hi > vh ? hi : vh;
            }
        }
        box[a] = lo;
        box[3 + a] = hi;
    }
    box[6] = 0.0f;
#endif
    box[7] = 0.0f;
}

/* The box of a folded BVH2 node, mask its child slots of wide node n: the
 * float min/max of their boxes, as the builder's box of a node is of its
 * children's (bvhw_lanes_box says why only a zero's sign can differ, and why
 * nothing reads it). */
static inline void bvhw_slots_box(const bvhw_node *n, unsigned mask, float box[8])
{
#ifdef DP_BVHW_SSE
    __m128 lo, hi;
    bvhw_slots_box4(n, mask, &lo, &hi);
    _mm_storeu_ps(box, lo);
    _mm_storeu_ps(box + 3, hi);
#else
    for (int a = 0; a < 3; a++) {
        float lo = INFINITY, hi = -INFINITY;
        for (int i = 0; i < BVHW_WIDTH; i++) {
            const int in = (mask >> i) & 1u;
            float vl = in ? n->lo[a][i] : INFINITY, vh = in ? n->hi[a][i] : -INFINITY;
            lo = lo < vl ? lo : vl;
            hi = hi > vh ? hi : vh;
        }
        box[a] = lo;
        box[3 + a] = hi;
    }
    box[6] = 0.0f;
#endif
    box[7] = 0.0f;
}

typedef struct bvhw {
    bvhw_node *nodes;
    bvhw_folded *folded; /* per wide node */
    uint32_t nnodes;
    tri4_block *blocks;
    bvhw_sub *sub;       /* per block */
    uint32_t nblocks;
    uint32_t root;    /* child word of the whole tree (a leaf word for a one-leaf tree) */
    uint32_t root_ref;/* 0: the BVH2 root */
    float root_box[8];/* the whole tree's box, the BVH2 root's: lo x y z, hi x y z (box_interval
                       * reads four floats at each of root_box and root_box + 3) */
    const dp_alpha *alpha; /* the scene's alpha textures and leaf-order UVs (texture.h), owned by the
                            * scene; NULL when no triangle has one, and then no lookup is made */
} bvhw;

/* A tree with at least this many bytes of wide nodes and blocks does not stay
 * in the cache (the AMD VM's L3 is 32 MiB): its ordinary traversal composites
 * leaves a few node visits after their blocks were asked for
 * (tracew_loops.h, subtreew_loop). BVHW_LAG_BYTES, 64 MiB; tests set it
 * to 0 to run that path on small trees. */
#define BVHW_LAG_BYTES ((uint64_t)64 << 20)
extern uint64_t bvhw_lag_bytes;

/* Where one BVH2 node is in the wide tree (bvhw_parts): a child word whole
 * (mask BVHW_PART_WHOLE: a child slot's, or the root's), the slots in mask of
 * wide node `word` (a node folded into it), or the lanes in mask of the one
 * block leaf word `word` names (a node packed into it). word BVHW_EMPTY: none. */
#define BVHW_PART_WHOLE 0xffffffffu
typedef struct bvhw_part {
    uint32_t word, mask;
} bvhw_part;

/* Fills parts[0, nbvh2) for the wide tree w collapsed from a BVH2 of nbvh2
 * nodes (what the prefilter's measurement rays start from). */
void bvhw_parts(const bvhw *w, uint32_t nbvh2, bvhw_part *parts);

#endif
