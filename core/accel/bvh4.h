/* bvh4.h - the 4-wide BVH that ordinary and prefiltered traversals run on.
 *
 * Built by collapsing the binned-SAH BVH2 (bvh.h): each wide node takes the
 * BVH2 node's children and opens the largest of them (by surface area) until it
 * has four, the greedy SAH-aware collapse of Embree's BVH4 and of Ylitie, Karras
 * and Laine 2017. Child boxes are stored structure-of-arrays so one slab test
 * covers all four; each child keeps the index of the BVH2 node it came from, so
 * the prefilter's per-node opacities, flags and heights (indexed by BVH2 node)
 * serve the wide tree unchanged. Leaves are runs of 4-triangle blocks laid out
 * for the SIMD watertight test (Embree's Triangle4). Flat arrays and 32-bit
 * indices: nothing here holds a pointer. */
#ifndef DP_BVH4_H
#define DP_BVH4_H

#include <stddef.h>
#include <stdint.h>

#include "core/scene/trilist.h"

#ifndef DP_NO_TRI
#define DP_NO_TRI 0xffffffffu /* no triangle (also in trace.h) */
#endif
#define BVH4_EMPTY 0xffffffffu /* an unused child slot */
#define BVH4_LEAF 0x80000000u  /* child word: leaf flag | first block << 3 | block count */
#define BVH4_LEAF_BLOCKS 7u    /* at most this many blocks per leaf (BVH2 leaves hold <= 8 triangles) */

static inline int bvh4_is_leaf(uint32_t c) { return c != BVH4_EMPTY && (c & BVH4_LEAF); }
static inline uint32_t bvh4_leaf_first(uint32_t c) { return (c & ~BVH4_LEAF) >> 3; }
static inline uint32_t bvh4_leaf_count(uint32_t c) { return c & BVH4_LEAF_BLOCKS; }

/* One wide node: 128 bytes, two cache lines. An empty slot has lo = +inf and
 * hi = -inf on every axis, which every slab test misses. */
typedef struct bvh4_node {
    float lo[3][4], hi[3][4]; /* [axis][child] */
    uint32_t child[4];        /* wide node index, a leaf word, or BVH4_EMPTY */
    uint32_t ref[4];          /* the BVH2 node the child stands for */
} bvh4_node;

/* Four triangles, structure of arrays. Unused lanes have id DP_NO_TRI. */
typedef struct bvh4_tris {
    float v[3][3][4]; /* [vertex][axis][lane] */
    float alpha[4];
    uint32_t id[4];   /* index into the BVH2's leaf-ordered triangles */
} bvh4_tris;

typedef struct bvh4 {
    bvh4_node *nodes;
    uint32_t nnodes;
    bvh4_tris *blocks;
    uint32_t nblocks;
    uint32_t root;    /* child word of the whole tree (a leaf word for a one-leaf tree) */
    uint32_t root_ref;/* 0: the BVH2 root */
} bvh4;

#endif
