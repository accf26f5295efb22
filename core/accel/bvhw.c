/* bvhw.c - collapses the BVH2 into the wide tree of bvhw.h.
 *
 * Greedy SAH-aware collapse: a wide node starts from a BVH2 node's two
 * children and repeatedly replaces its interior child of largest surface area
 * by that child's two children, until it has BVHW_WIDTH or only leaves are left
 * (opening the largest box first removes the most expected node visits, the
 * SAH argument of Wald et al. 2008 and Ylitie et al. 2017). Wide nodes are
 * numbered in depth-first order, children after their parent, so a subtree
 * is contiguous; the result depends only on the BVH2. */
#include "bvh.h"

#include <assert.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct collapse_ctx {
    const dp_bvh *b2;
    bvhw *w;
} collapse_ctx;

static float half_area(const bvh_node *n)
{
    float x = n->bmax[0] - n->bmin[0], y = n->bmax[1] - n->bmin[1], z = n->bmax[2] - n->bmin[2];
    return x * y + y * z + z * x;
}

/* Appends the leaf's triangles as blocks of four. Returns its child word. */
static uint32_t emit_leaf(collapse_ctx *c, const bvh_node *n)
{
    uint32_t first = c->w->nblocks, nb = (n->count + 3) / 4;
    assert(nb >= 1 && nb <= BVHW_LEAF_BLOCKS);
    for (uint32_t b = 0; b < nb; b++) {
        tri4_block *blk = &c->w->blocks[c->w->nblocks++];
        memset(blk, 0, sizeof *blk);
        for (int l = 0; l < 4; l++) {
            uint32_t i = 4 * b + (uint32_t)l;
            if (i >= n->count) {
                blk->id[l] = DP_NO_TRI;
                continue;
            }
            const dp_tri *t = &c->b2->tris[n->first + i];
            for (int k = 0; k < 3; k++) {
                blk->v[k][0][l] = t->v[k].x;
                blk->v[k][1][l] = t->v[k].y;
                blk->v[k][2][l] = t->v[k].z;
            }
            blk->alpha[l] = t->alpha;
            blk->id[l] = n->first + i;
        }
    }
    return BVHW_LEAF | (first << 3) | nb;
}

/* Collapses the subtree under BVH2 node n2. Returns its child word. */
static uint32_t collapse(collapse_ctx *c, uint32_t n2)
{
    const bvh_node *nodes = c->b2->nodes;
    if (bvh_is_leaf(&nodes[n2]))
        return emit_leaf(c, &nodes[n2]);
    uint32_t kid[BVHW_WIDTH] = {nodes[n2].first, nodes[n2].first + 1};
    bvhw_folded fo;
    memset(&fo, 0, sizeof fo);
    int nk = 2;
    while (nk < BVHW_WIDTH) {
        int best = -1;
        float best_area = -1.0f;
        for (int i = 0; i < nk; i++) {
            float a = half_area(&nodes[kid[i]]);
            if (!bvh_is_leaf(&nodes[kid[i]]) && a > best_area) {
                best = i;
                best_area = a;
            }
        }
        if (best < 0)
            break;
        uint32_t open = kid[best];
        kid[best] = nodes[open].first;
        /* Every folded node above slot `best` now covers the new slot too. */
        for (int j = 0; j < fo.n; j++)
            if (fo.mask[j] & (1u << best))
                fo.mask[j] |= (uint8_t)(1u << nk);
        const bvh_node *o = &nodes[open];
        float dx = o->bmax[0] - o->bmin[0], dy = o->bmax[1] - o->bmin[1], dz = o->bmax[2] - o->bmin[2];
        fo.ref[fo.n] = open;
        fo.d2[fo.n] = dx * dx + dy * dy + dz * dz;
        fo.mask[fo.n] = (uint8_t)((1u << best) | (1u << nk));
        fo.n++;
        kid[nk++] = nodes[open].first + 1;
    }
    uint32_t wi = c->w->nnodes++;
    c->w->folded[wi] = fo;
    bvhw_node *wn = &c->w->nodes[wi];
    for (int i = 0; i < BVHW_WIDTH; i++) {
        for (int k = 0; k < 3; k++) {
            wn->lo[k][i] = i < nk ? nodes[kid[i]].bmin[k] : INFINITY;
            wn->hi[k][i] = i < nk ? nodes[kid[i]].bmax[k] : -INFINITY;
        }
        wn->child[i] = BVHW_EMPTY;
        wn->ref[i] = i < nk ? kid[i] : 0;
    }
    for (int i = 0; i < nk; i++) {
        uint32_t cw = collapse(c, kid[i]);
        c->w->nodes[wi].child[i] = cw; /* nodes[] does not move: sized up front */
    }
    return wi;
}

dp_status bvhw_build(dp_bvh *bvh, dp_error *err)
{
    free(bvh->wide.nodes);
    free(bvh->wide.folded);
    free(bvh->wide.blocks);
    memset(&bvh->wide, 0, sizeof bvh->wide);
    if (bvh->nnodes == 0 || bvh->ntris == 0)
        return DP_OK;
    /* Upper bounds: one wide node per BVH2 interior node, ceil(count / 4) blocks per leaf. */
    uint64_t nblocks = 0, ninterior = 0;
    for (uint32_t i = 0; i < bvh->nnodes; i++) {
        if (bvh_is_leaf(&bvh->nodes[i]))
            nblocks += (bvh->nodes[i].count + 3) / 4;
        else
            ninterior++;
    }
    if (nblocks >= (1u << 28))
        return dp_fail(err, DP_ERR_TOO_LARGE, "geometry", "%llu triangle blocks exceed the wide BVH's index range",
                       (unsigned long long)nblocks);
    bvhw w = {0};
    /* aligned_alloc wants a size that is a multiple of the alignment. */
    size_t nbytes = ((size_t)(ninterior ? ninterior : 1) * sizeof *w.nodes + 63) & ~(size_t)63;
    size_t bbytes = ((size_t)nblocks * sizeof *w.blocks + 63) & ~(size_t)63;
    w.nodes = aligned_alloc(64, nbytes);
    w.blocks = aligned_alloc(64, bbytes);
    w.folded = malloc((size_t)(ninterior ? ninterior : 1) * sizeof *w.folded);
    if (!w.nodes || !w.blocks || !w.folded) {
        free(w.nodes);
        free(w.blocks);
        free(w.folded);
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory building the wide BVH over %u triangles",
                       bvh->ntris);
    }
    collapse_ctx c = {bvh, &w};
    w.root = collapse(&c, 0);
    w.root_ref = 0;
    assert(w.nnodes <= ninterior && w.nblocks == nblocks);
    bvh->wide = w;
    return DP_OK;
}
