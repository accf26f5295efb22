/* bvh.c - the BVH2 build's schedule (binned SAH, Wald 2007, "On fast
 * Construction of SAH-based Bounding Volume Hierarchies"; the split of one
 * range is bvh_sah.c's): the top of the tree is split level by level (the
 * root's binning in chunks on the build's threads, the nodes of a lower level
 * side by side) and numbered depth first, and the subtrees below are built in
 * parallel into private arrays that are then appended in a fixed order, so
 * the layout never depends on scheduling; then the triangles are reordered
 * into leaf order. Also the tree's lifetime (free, drop and restore the
 * triangles, bytes). */
#include "bvh_build.h"

#include "core/util/clock.h"
#include "core/util/mem.h"
#include "core/util/parallel.h"

#include <assert.h>
#include <stdlib.h>
#include <string.h>


/* A growable node array private to one builder. */
typedef struct nodevec {
    bvh_node *v;
    uint32_t n, cap;
} nodevec;

static int nodevec_reserve(nodevec *nv, uint32_t extra)
{
    if (nv->n + extra <= nv->cap)
        return 1;
    uint32_t cap = nv->cap ? nv->cap : 64;
    while (cap < nv->n + extra)
        cap *= 2;
    bvh_node *v = realloc(nv->v, (size_t)cap * sizeof *v);
    if (!v)
        return 0;
    nv->v = v;
    nv->cap = cap;
    return 1;
}


typedef struct subtree_task {
    uint32_t node;   /* global node index the subtree root goes to */
    uint32_t begin, end;
    uint32_t depth;  /* depth of the root */
    aabb box, cb;    /* its triangle box and centroid bounds */
    nodevec local;
    uint32_t max_depth;
    uint32_t base;   /* its local node k >= 1 goes to base + k of the tree */
    build_ctx *ctx;
} subtree_task;

static void set_box(bvh_node *nd, const aabb *b)
{
    for (int k = 0; k < 3; k++) {
        nd->bmin[k] = b->lo[k];
        nd->bmax[k] = b->hi[k];
    }
}


/* Builds the subtree of index[begin, end) (bounds *box, *cb) with its root at nv->v[node]. */
static void build_local(build_ctx *c, nodevec *nv, uint32_t node, uint32_t begin, uint32_t end, uint32_t depth,
                        const aabb *box, const aabb *cb, uint32_t *max_depth)
{
    set_box(&nv->v[node], box);
    if (depth > *max_depth)
        *max_depth = depth;
    split_out so;
    uint32_t mid = depth + 1 < BVH_MAX_DEPTH ? bvh_split_range(c, begin, end, box, cb, 1, &so) : 0;
    if (mid == 0) {
        nv->v[node].first = begin;
        nv->v[node].count = end - begin;
        return;
    }
    if (!nodevec_reserve(nv, 2)) {
        atomic_store(&c->oom, 1);
        nv->v[node].first = begin;
        nv->v[node].count = end - begin;
        return;
    }
    uint32_t left = nv->n;
    nv->n += 2;
    nv->v[node].first = left;
    nv->v[node].count = 0;
    build_local(c, nv, left, begin, mid, depth + 1, &so.box[0], &so.cb[0], max_depth);
    build_local(c, nv, left + 1, mid, end, depth + 1, &so.box[1], &so.cb[1], max_depth);
}

static void *subtree_main(void *arg)
{
    subtree_task *t = arg;
    /* a binary tree over m triangles has at most 2m - 1 nodes: reserved at
     * once, it never moves (pages never written stay unmapped) */
    if (nodevec_reserve(&t->local, 2 * (t->end - t->begin) - 1)) {
        t->local.n = 1;
        build_local(t->ctx, &t->local, 0, t->begin, t->end, t->depth, &t->box, &t->cb, &t->max_depth);
    } else {
        atomic_store(&t->ctx->oom, 1);
    }
    return NULL;
}

/* The top of the tree, split level by level before it is numbered. */
#define TOP_MAX_ITEMS 64 /* 2^(levels + 1) - 1 for the 5 levels of bvh_build_perm */
typedef struct top_item {
    uint32_t begin, end, depth;
    int levels;       /* levels left to split at the top */
    aabb box, cb;     /* its triangle box and centroid bounds */
    int task;         /* a subtree built in parallel below the top */
    uint32_t mid;     /* split point (0: a leaf) */
    split_out so;     /* the halves' bounds */
    int kid[2];       /* the halves' items */
} top_item;

typedef struct top_job {
    build_ctx *c;
    top_item *items;
    const int *list;
    int threads; /* for each split's binning */
} top_job;

/* Splits the items list[begin, end): their ranges are disjoint, so in any order. */
static int top_split_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    top_job *j = ctx;
    for (uint32_t i = begin; i < end; i++) {
        top_item *t = &j->items[j->list[i]];
        t->mid = bvh_split_range(j->c, t->begin, t->end, &t->box, &t->cb, j->threads, &t->so);
    }
    return 0;
}

/* Splits the top `levels` levels of index[0, n) (bounds *box, *cb) into
 * items[0..): one level at a time, the nodes of a level side by side on the
 * threads (a lone node bins on all of them). A range shorter than 4096 or at
 * the last level becomes a task. The splits are those of a depth-first pass:
 * each depends only on its own range. Returns the number of items. */
static int top_split(build_ctx *c, uint32_t n, const aabb *box, const aabb *cb, int levels, top_item *items)
{
    int list[TOP_MAX_ITEMS], next[TOP_MAX_ITEMS], nlist = 1, nitems = 1;
    memset(&items[0], 0, sizeof items[0]);
    items[0] = (top_item){.begin = 0, .end = n, .depth = 1, .levels = levels, .box = *box, .cb = *cb};
    list[0] = 0;
    while (nlist > 0) {
        int split[TOP_MAX_ITEMS], nsplit = 0, nnext = 0;
        for (int i = 0; i < nlist; i++) {
            top_item *t = &items[list[i]];
            t->task = t->levels == 0 || t->end - t->begin < 4096;
            if (!t->task)
                split[nsplit++] = list[i];
        }
        top_job j = {c, items, split, nsplit == 1 ? c->threads : 1};
        dp_parallel_for(nsplit == 1 ? 1 : c->threads, (uint32_t)nsplit, 1, top_split_run, &j);
        for (int i = 0; i < nsplit; i++) {
            top_item *t = &items[split[i]];
            if (t->mid == 0)
                continue;
            assert(nitems + 2 <= TOP_MAX_ITEMS);
            for (int h = 0; h < 2; h++) {
                top_item *k = &items[nitems];
                *k = (top_item){.begin = h ? t->mid : t->begin, .end = h ? t->end : t->mid, .depth = t->depth + 1,
                                .levels = t->levels - 1, .box = t->so.box[h], .cb = t->so.cb[h]};
                t->kid[h] = nitems;
                next[nnext++] = nitems++;
            }
        }
        memcpy(list, next, (size_t)nnext * sizeof *list);
        nlist = nnext;
    }
    return nitems;
}

/* Numbers the top depth first from item `it` at nv->v[node], as the serial
 * split did, recording the subtrees to build in parallel. */
static void top_number(build_ctx *c, nodevec *nv, const top_item *items, int it, uint32_t node,
                       subtree_task *tasks, int *ntasks, uint32_t *max_depth)
{
    const top_item *t = &items[it];
    if (t->task) {
        subtree_task *k = &tasks[(*ntasks)++];
        memset(k, 0, sizeof *k);
        k->node = node;
        k->begin = t->begin;
        k->end = t->end;
        k->depth = t->depth;
        k->box = t->box;
        k->cb = t->cb;
        k->ctx = c;
        return;
    }
    set_box(&nv->v[node], &t->box);
    if (t->depth > *max_depth)
        *max_depth = t->depth;
    if (t->mid == 0 || !nodevec_reserve(nv, 2)) {
        if (t->mid != 0)
            atomic_store(&c->oom, 1);
        nv->v[node].first = t->begin;
        nv->v[node].count = t->end - t->begin;
        return;
    }
    uint32_t left = nv->n;
    nv->n += 2;
    nv->v[node].first = left;
    nv->v[node].count = 0;
    top_number(c, nv, items, t->kid[0], left, tasks, ntasks, max_depth);
    top_number(c, nv, items, t->kid[1], left + 1, tasks, ntasks, max_depth);
}

/* Builds subtrees [begin, end) of the task list. Returns 0 (never stops early). */
static int subtrees_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    subtree_task *tasks = ctx;
    for (uint32_t i = begin; i < end; i++)
        subtree_main(&tasks[i]);
    return 0;
}


typedef struct append_job {
    const subtree_task *tasks;
    bvh_node *nodes;
} append_job;

/* Copies subtrees [begin, end) of the task list into the tree at their bases. */
static int append_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    append_job *j = ctx;
    for (uint32_t i = begin; i < end; i++) {
        const subtree_task *t = &j->tasks[i];
        for (uint32_t k = 0; k < t->local.n; k++) {
            bvh_node nd = t->local.v[k];
            if (nd.count == 0)
                nd.first += t->base;
            j->nodes[k == 0 ? t->node : t->base + k] = nd;
        }
    }
    return 0;
}

/* Triangle boxes and the identity permutation of [begin, end). */
static int prelude_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    build_ctx *c = ctx;
    for (uint32_t i = begin; i < end; i++) {
        aabb b = aabb_empty();
        for (int k = 0; k < 3; k++) {
            pt4 p = {{c->tris[i].v[k].x, c->tris[i].v[k].y, c->tris[i].v[k].z, 0.0f}};
            aabb_grow(&b, &p);
        }
        c->box[i] = b;
        c->index[i] = i;
    }
    return 0;
}

/* The triangles of leaf positions [begin, end) in leaf order. */
static int reorder_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    build_ctx *c = ctx;
    for (uint32_t i = begin; i < end; i++)
        c->out[i] = c->tris[c->index[i]];
    return 0;
}

dp_status bvh_build(dp_bvh *bvh, const dp_tri *tris, uint32_t n, int threads, dp_error *err)
{
    return bvh_build_perm(bvh, tris, n, threads, NULL, err);
}

dp_status bvh_build_perm(dp_bvh *bvh, const dp_tri *tris, uint32_t n, int threads, uint32_t **leaf_src,
                         dp_error *err)
{
    dp_status st = bvh_build_binary(bvh, tris, n, threads, leaf_src, err);
    if (st != DP_OK)
        return st;
    st = bvh_build_wide(bvh, threads, err);
    if (st != DP_OK && leaf_src) {
        free(*leaf_src);
        *leaf_src = NULL;
    }
    return st;
}

dp_status bvh_build_wide(dp_bvh *bvh, int threads, dp_error *err)
{
    double t0 = dp_now_seconds();
    dp_status st = bvhw_build(bvh, threads, err);
    if (st != DP_OK) {
        free(bvh->nodes);
        free(bvh->tris);
        memset(bvh, 0, sizeof *bvh);
        return st;
    }
    bvh->build_seconds += dp_now_seconds() - t0;
    return DP_OK;
}

dp_status bvh_build_binary(dp_bvh *bvh, const dp_tri *tris, uint32_t n, int threads, uint32_t **leaf_src,
                           dp_error *err)
{
    double t0 = dp_now_seconds();
    memset(bvh, 0, sizeof *bvh);
    build_ctx c = {0};
    nodevec nv = {0};
    /* Split serially into at most 2^levels subtrees whatever the thread count (so
     * the layout never depends on it); 32 subtrees balance uneven halves on a few cores. */
    const int levels = 5;
    subtree_task *tasks = calloc((size_t)1 << levels, sizeof *tasks);
    c.box = malloc((size_t)(n ? n : 1) * sizeof *c.box);
    c.index = malloc((size_t)(n ? n : 1) * sizeof *c.index);
    bvh->tris = malloc((size_t)(n ? n : 1) * sizeof *bvh->tris);
    /* The tree's nodes: at most 2n - 1, allocated once (huge pages, core/util/mem.h;
     * the unused end is never touched, so never resident). */
    nv.cap = n ? 2 * n - 1 : 1;
    nv.v = dp_alloc_big((size_t)nv.cap * sizeof *nv.v);
    if (!tasks || !c.box || !c.index || !bvh->tris || !nv.v)
        goto oom;
    c.tris = tris;
    c.out = bvh->tris;
    c.threads = threads;
    dp_parallel_for(threads, n, 65536, prelude_run, &c);
    int all_opaque = 1;
    for (uint32_t i = 0; i < n && all_opaque; i++)
        all_opaque = tris[i].alpha == 1.0f;
    nv.n = 1;
    uint32_t max_depth = 1;
    if (n == 0) {
        aabb e = {{0, 0, 0, 0}, {0, 0, 0, 0}};
        set_box(&nv.v[0], &e);
        nv.v[0].first = 0;
        nv.v[0].count = 0;
    } else {
        int ntasks = 0;
        aabb box, cb;
        bvh_range_bounds(&c, 0, n, &box, &cb);
        top_item items[TOP_MAX_ITEMS];
        top_split(&c, n, &box, &cb, levels, items);
        top_number(&c, &nv, items, 0, 0, tasks, &ntasks, &max_depth);
        dp_parallel_for(threads, (uint32_t)ntasks, 1, subtrees_run, tasks);
        /* Append each subtree's nodes in task order (placed here, copied on the
         * threads), relocating child indices. */
        for (int i = 0; i < ntasks && !atomic_load(&c.oom); i++) {
            subtree_task *t = &tasks[i];
            uint32_t extra = t->local.n - 1;
            if (!nodevec_reserve(&nv, extra)) {
                atomic_store(&c.oom, 1);
                break;
            }
            t->base = nv.n - 1; /* local index k >= 1 goes to base + k */
            nv.n += extra;
            if (t->max_depth > max_depth)
                max_depth = t->max_depth;
        }
        if (!atomic_load(&c.oom)) {
            append_job aj = {tasks, nv.v};
            dp_parallel_for(threads, (uint32_t)ntasks, 1, append_run, &aj);
        }
        for (int i = 0; i < ntasks; i++)
            free(tasks[i].local.v);
    }
    if (atomic_load(&c.oom))
        goto oom;
    dp_parallel_for(threads, n, 65536, reorder_run, &c);
    bvh->nodes = nv.v;
    bvh->nnodes = nv.n;
    bvh->ntris = n;
    bvh->depth = max_depth;
    bvh->all_opaque = all_opaque;
    free(tasks);
    free(c.box);
    if (leaf_src)
        *leaf_src = c.index;
    else
        free(c.index);
    bvh->build_seconds = dp_now_seconds() - t0;
    return DP_OK;
oom:
    free(tasks);
    free(c.box);
    free(c.index);
    free(nv.v);
    free(bvh->tris);
    memset(bvh, 0, sizeof *bvh);
    return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory building the BVH over %u triangles", n);
}

void bvh_free(dp_bvh *bvh)
{
    free(bvh->wide.nodes);
    free(bvh->wide.folded);
    free(bvh->wide.blocks);
    free(bvh->wide.sub);
    free(bvh->nodes);
    free(bvh->tris);
    memset(bvh, 0, sizeof *bvh);
}

const dp_tri *bvh_triangles(const dp_bvh *bvh, dp_tri **owned)
{
    *owned = NULL;
    if (bvh->tris)
        return bvh->tris;
    dp_tri *out = malloc(((size_t)bvh->ntris + 1) * sizeof *out);
    if (!out)
        return NULL;
    const bvhw *w = &bvh->wide;
    for (uint32_t b = 0; b < w->nblocks; b++)
        for (int l = 0; l < 4; l++) {
            uint32_t id = w->blocks[b].id[l];
            if (id == DP_NO_TRI)
                continue;
            assert(id < bvh->ntris);
            bvhw_block_triangle(w->blocks, bvhw_lane_ref(b, l), &out[id]);
        }
    *owned = out;
    return out;
}

void bvh_drop_triangles(dp_bvh *bvh)
{
    assert(bvh->ntris == 0 || bvh->wide.nblocks > 0);
    free(bvh->tris);
    bvh->tris = NULL;
}

dp_status bvh_restore_triangles(dp_bvh *bvh, dp_error *err)
{
    if (bvh->tris || bvh->ntris == 0)
        return DP_OK;
    if (!bvh_triangles(bvh, &bvh->tris))
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory for %u triangles", bvh->ntris);
    return DP_OK;
}

void bvh_drop_nodes(dp_bvh *bvh)
{
    assert(bvh->ntris == 0 || bvh->wide.nblocks > 0);
    free(bvh->nodes);
    bvh->nodes = NULL;
}

size_t bvh_bytes(const dp_bvh *bvh)
{
    return (bvh->nodes ? (size_t)bvh->nnodes * sizeof(bvh_node) : 0) +
           (bvh->tris ? (size_t)bvh->ntris * sizeof(dp_tri) : 0) +
           (size_t)bvh->wide.nnodes * (sizeof(bvhw_node) + sizeof(bvhw_folded)) + (size_t)bvh->wide.nblocks * (sizeof(tri4_block) + sizeof(bvhw_sub));
}
