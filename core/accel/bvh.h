/* bvh.h - a binned-SAH bounding volume hierarchy over triangles.
 *
 * Nodes and triangles live in flat arrays addressed by 32-bit indices (no
 * pointers), so the structure can be written to a file and mapped back.
 * The children of an interior node are adjacent: `first` and `first + 1`. */
#ifndef DP_BVH_H
#define DP_BVH_H

#include <stddef.h>
#include <stdint.h>

#include "core/util/dp_error.h"
#include "core/scene/trilist.h"
#include "bvhw.h"

#define BVH_MAX_LEAF 8    /* triangles per leaf at most */
#define BVH_BINS 32       /* SAH bins per axis */
#define BVH_MAX_DEPTH 64  /* traversal stacks are sized by this */

typedef struct bvh_node {
    float bmin[3];
    uint32_t first; /* leaf: first triangle; interior: index of the left child */
    float bmax[3];
    uint32_t count; /* leaf: number of triangles (> 0); interior: 0 */
} bvh_node;

typedef struct dp_bvh {
    bvh_node *nodes;
    uint32_t nnodes;
    dp_tri *tris;     /* the scene's triangles in leaf order */
    uint32_t ntris;
    uint32_t depth;   /* longest root-to-leaf path, in nodes */
    int all_opaque;   /* every triangle has alpha == 1 */
    bvhw wide;        /* the 4-wide tree the traversals run on (bvhw.h) */
    double build_seconds;
} dp_bvh;

/* Builds over a copy of tris[0..n) using up to `threads` threads (n may be 0: an
 * empty tree). The result is the same for any thread count. Returns DP_OK or
 * DP_ERR_NOMEM, in which case *bvh is zeroed. */
dp_status bvh_build(dp_bvh *bvh, const dp_tri *tris, uint32_t n, int threads, dp_error *err);

/* bvh_build that also hands back the leaf order: (*leaf_src)[i] is the input
 * index of leaf-order triangle i (malloc'ed, the caller frees it; NULL on
 * failure), for data kept beside the triangles (their UVs). */
dp_status bvh_build_perm(dp_bvh *bvh, const dp_tri *tris, uint32_t n, int threads, uint32_t **leaf_src,
                         dp_error *err);

/* bvh_build_perm in its two steps, for a caller that frees the input in
 * between (the wide tree then reuses its memory): the BVH2 and the leaf-order
 * copy of the triangles (bvh->wide empty), then the wide tree over them (on
 * failure the whole tree is freed and *bvh zeroed). build_seconds is their sum. */
dp_status bvh_build_binary(dp_bvh *bvh, const dp_tri *tris, uint32_t n, int threads, uint32_t **leaf_src,
                           dp_error *err);
dp_status bvh_build_wide(dp_bvh *bvh, int threads, dp_error *err);

/* Builds bvh->wide from the BVH2 nodes and triangles with up to `threads`
 * threads (bvh_build calls it). Deterministic: the same BVH2 gives the same
 * wide tree, whatever the thread count. Returns DP_OK or DP_ERR_NOMEM (then
 * bvh->wide is zeroed and the BVH2 is left as it was). */
dp_status bvhw_build(dp_bvh *bvh, int threads, dp_error *err);

/* The triangles in leaf order (bvh->tris's order): bvh->tris where the BVH
 * still holds it (*owned = NULL), else a copy rebuilt from the wide tree's
 * blocks, the one a prepared scene keeps, into a malloc'ed array the caller
 * frees (*owned). NULL when out of memory. */
const dp_tri *bvh_triangles(const dp_bvh *bvh, dp_tri **owned);

/* Frees bvh->tris once the wide tree is built and the prefilter has read it:
 * renders read the blocks only (a hit names its lane, dp_hit.lane), and a
 * scene file is written from bvh_triangles. The BVH2 traversals of trace.h
 * and pf_build need it back (bvh_restore_triangles). */
void bvh_drop_triangles(dp_bvh *bvh);

/* Rebuilds bvh->tris from the blocks (a no-op if it is there). Returns DP_OK
 * or DP_ERR_NOMEM. */
dp_status bvh_restore_triangles(dp_bvh *bvh, dp_error *err);

/* Frees bvh->nodes once the prefilter has read them (nnodes and depth stay:
 * the per-node arrays are indexed by BVH2 node). Renders read the wide tree
 * only: its slots, folded records and root box hold the BVH2 boxes a
 * prefiltered ray reads, and a packed block's inside nodes have their lanes'
 * box (bvhw_lanes_box). The BVH2 traversals of trace.h, bvhw_build, pf_build
 * and pf_stop_bounds need them: they cannot be brought back. */
void bvh_drop_nodes(dp_bvh *bvh);

/* Frees what bvh_build allocated and zeroes *bvh. */
void bvh_free(dp_bvh *bvh);

/* Resident bytes of the nodes and triangles it holds. */
size_t bvh_bytes(const dp_bvh *bvh);

static inline int bvh_is_leaf(const bvh_node *n) { return n->count != 0; }

/* Squared diagonal of the box lo, hi (the prefiltered stop test's size). */
static inline float bvh_box_d2(const float lo[3], const float hi[3])
{
    float dx = hi[0] - lo[0], dy = hi[1] - lo[1], dz = hi[2] - lo[2];
    return dx * dx + dy * dy + dz * dz;
}

/* Squared diagonal of the node's box. */
static inline float bvh_node_d2(const bvh_node *n) { return bvh_box_d2(n->bmin, n->bmax); }

#endif
