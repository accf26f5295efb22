/* bvh.c - binned SAH build (Wald 2007, "On fast Construction of SAH-based
 * Bounding Volume Hierarchies"), with the top of the tree split serially and
 * the subtrees below built in parallel into private arrays that are then
 * appended in a fixed order, so the layout never depends on scheduling. */
#include "bvh.h"

#include "core/util/clock.h"
#include "core/util/parallel.h"

#include <float.h>
#include <stdlib.h>
#include <string.h>

typedef struct aabb {
    dp_vec3 lo, hi;
} aabb;

static inline aabb aabb_empty(void)
{
    aabb b = {v3(FLT_MAX, FLT_MAX, FLT_MAX), v3(-FLT_MAX, -FLT_MAX, -FLT_MAX)};
    return b;
}
static inline void aabb_grow(aabb *b, dp_vec3 p) { b->lo = v3_min(b->lo, p); b->hi = v3_max(b->hi, p); }
static inline void aabb_merge(aabb *b, const aabb *o) { b->lo = v3_min(b->lo, o->lo); b->hi = v3_max(b->hi, o->hi); }
static inline float aabb_half_area(const aabb *b)
{
    dp_vec3 e = v3_sub(b->hi, b->lo);
    if (e.x < 0.0f)
        return 0.0f;
    return e.x * e.y + e.y * e.z + e.z * e.x;
}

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

typedef struct build_ctx {
    aabb *tri_box;     /* per original triangle */
    dp_vec3 *centroid; /* per original triangle */
    uint32_t *index;   /* permutation being partitioned */
    int oom;
} build_ctx;

typedef struct subtree_task {
    uint32_t node;   /* global node index the subtree root goes to */
    uint32_t begin, end;
    uint32_t depth;  /* depth of the root */
    nodevec local;
    uint32_t max_depth;
    build_ctx *ctx;
} subtree_task;

static void set_box(bvh_node *nd, const aabb *b)
{
    nd->bmin[0] = b->lo.x; nd->bmin[1] = b->lo.y; nd->bmin[2] = b->lo.z;
    nd->bmax[0] = b->hi.x; nd->bmax[1] = b->hi.y; nd->bmax[2] = b->hi.z;
}

/* Bin of a centroid offset times the axis scale, clamped to the bins. Near
 * FLT_MAX an extent overflows to inf, its scale is 0 and the product NaN
 * (found by the mesh fuzzer, UBSan): casting that to int is undefined, so NaN goes to bin 0. */
static inline int bin_index(float f)
{
    return f > 0.0f ? (f < (float)BVH_BINS ? (int)f : BVH_BINS - 1) : 0;
}

/* Chooses a split of index[begin, end) and partitions it. Returns the split
 * point, or 0 if a leaf is cheaper (or unavoidable). */
static uint32_t split_range(build_ctx *c, uint32_t begin, uint32_t end, const aabb *box)
{
    uint32_t n = end - begin;
    if (n <= 1)
        return 0;
    aabb cb = aabb_empty();
    for (uint32_t i = begin; i < end; i++)
        aabb_grow(&cb, c->centroid[c->index[i]]);

    float best_cost = FLT_MAX;
    int best_axis = -1, best_bin = 0;
    for (int axis = 0; axis < 3; axis++) {
        float lo = v3_get(cb.lo, axis), hi = v3_get(cb.hi, axis);
        if (!(hi > lo))
            continue;
        float scale = (float)BVH_BINS / (hi - lo);
        aabb bins[BVH_BINS];
        uint32_t counts[BVH_BINS] = {0};
        for (int b = 0; b < BVH_BINS; b++)
            bins[b] = aabb_empty();
        for (uint32_t i = begin; i < end; i++) {
            uint32_t t = c->index[i];
            int b = bin_index((v3_get(c->centroid[t], axis) - lo) * scale);
            counts[b]++;
            aabb_merge(&bins[b], &c->tri_box[t]);
        }
        float right_area[BVH_BINS];
        uint32_t right_count[BVH_BINS];
        aabb acc = aabb_empty();
        uint32_t cnt = 0;
        for (int b = BVH_BINS - 1; b > 0; b--) {
            aabb_merge(&acc, &bins[b]);
            cnt += counts[b];
            right_area[b] = aabb_half_area(&acc);
            right_count[b] = cnt;
        }
        acc = aabb_empty();
        cnt = 0;
        for (int b = 0; b < BVH_BINS - 1; b++) {
            aabb_merge(&acc, &bins[b]);
            cnt += counts[b];
            if (cnt == 0 || right_count[b + 1] == 0)
                continue;
            float cost = aabb_half_area(&acc) * (float)cnt + right_area[b + 1] * (float)right_count[b + 1];
            if (cost < best_cost) {
                best_cost = cost;
                best_axis = axis;
                best_bin = b;
            }
        }
    }

    /* SAH with traversal cost 1 and intersection cost 1 (relative to the parent's area). */
    float leaf_cost = (float)n;
    float parent_area = aabb_half_area(box);
    if (best_axis >= 0 && parent_area > 0.0f && n <= BVH_MAX_LEAF &&
        1.0f + best_cost / parent_area >= leaf_cost)
        return 0;

    if (best_axis < 0) {
        /* All centroids coincide: split by position in the list to bound leaf size. */
        if (n <= BVH_MAX_LEAF)
            return 0;
        return begin + n / 2;
    }
    float lo = v3_get(cb.lo, best_axis);
    float scale = (float)BVH_BINS / (v3_get(cb.hi, best_axis) - lo);
    uint32_t i = begin, j = end;
    while (i < j) {
        uint32_t t = c->index[i];
        int b = bin_index((v3_get(c->centroid[t], best_axis) - lo) * scale);
        if (b <= best_bin) {
            i++;
        } else {
            j--;
            c->index[i] = c->index[j];
            c->index[j] = t;
        }
    }
    if (i == begin || i == end)
        return begin + n / 2;
    return i;
}

static aabb range_box(const build_ctx *c, uint32_t begin, uint32_t end)
{
    aabb b = aabb_empty();
    for (uint32_t i = begin; i < end; i++)
        aabb_merge(&b, &c->tri_box[c->index[i]]);
    return b;
}

/* Builds the subtree of index[begin, end) with its root at nv->v[node]. */
static void build_local(build_ctx *c, nodevec *nv, uint32_t node, uint32_t begin, uint32_t end, uint32_t depth,
                        uint32_t *max_depth)
{
    aabb box = range_box(c, begin, end);
    set_box(&nv->v[node], &box);
    if (depth > *max_depth)
        *max_depth = depth;
    uint32_t mid = depth + 1 < BVH_MAX_DEPTH ? split_range(c, begin, end, &box) : 0;
    if (mid == 0) {
        nv->v[node].first = begin;
        nv->v[node].count = end - begin;
        return;
    }
    if (!nodevec_reserve(nv, 2)) {
        c->oom = 1;
        nv->v[node].first = begin;
        nv->v[node].count = end - begin;
        return;
    }
    uint32_t left = nv->n;
    nv->n += 2;
    nv->v[node].first = left;
    nv->v[node].count = 0;
    build_local(c, nv, left, begin, mid, depth + 1, max_depth);
    build_local(c, nv, left + 1, mid, end, depth + 1, max_depth);
}

static void *subtree_main(void *arg)
{
    subtree_task *t = arg;
    if (nodevec_reserve(&t->local, 1)) {
        t->local.n = 1;
        build_local(t->ctx, &t->local, 0, t->begin, t->end, t->depth, &t->max_depth);
    } else {
        t->ctx->oom = 1;
    }
    return NULL;
}

/* Splits serially down to `levels` levels, recording subtrees to build in parallel. */
static void build_top(build_ctx *c, nodevec *nv, uint32_t node, uint32_t begin, uint32_t end, uint32_t depth,
                      int levels, subtree_task *tasks, int *ntasks, uint32_t *max_depth)
{
    if (levels == 0 || end - begin < 4096) {
        subtree_task *t = &tasks[(*ntasks)++];
        memset(t, 0, sizeof *t);
        t->node = node;
        t->begin = begin;
        t->end = end;
        t->depth = depth;
        t->ctx = c;
        return;
    }
    aabb box = range_box(c, begin, end);
    set_box(&nv->v[node], &box);
    if (depth > *max_depth)
        *max_depth = depth;
    uint32_t mid = split_range(c, begin, end, &box);
    if (mid == 0) {
        nv->v[node].first = begin;
        nv->v[node].count = end - begin;
        return;
    }
    if (!nodevec_reserve(nv, 2)) {
        c->oom = 1;
        nv->v[node].first = begin;
        nv->v[node].count = end - begin;
        return;
    }
    uint32_t left = nv->n;
    nv->n += 2;
    nv->v[node].first = left;
    nv->v[node].count = 0;
    build_top(c, nv, left, begin, mid, depth + 1, levels - 1, tasks, ntasks, max_depth);
    build_top(c, nv, left + 1, mid, end, depth + 1, levels - 1, tasks, ntasks, max_depth);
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


dp_status bvh_build(dp_bvh *bvh, const dp_tri *tris, uint32_t n, int threads, dp_error *err)
{
    double t0 = dp_now_seconds();
    memset(bvh, 0, sizeof *bvh);
    build_ctx c = {0};
    nodevec nv = {0};
    /* Split serially into at most 2^levels subtrees whatever the thread count (so
     * the layout never depends on it); 32 subtrees balance uneven halves on a few cores. */
    const int levels = 5;
    subtree_task *tasks = calloc((size_t)1 << levels, sizeof *tasks);
    c.tri_box = malloc((size_t)(n ? n : 1) * sizeof *c.tri_box);
    c.centroid = malloc((size_t)(n ? n : 1) * sizeof *c.centroid);
    c.index = malloc((size_t)(n ? n : 1) * sizeof *c.index);
    bvh->tris = malloc((size_t)(n ? n : 1) * sizeof *bvh->tris);
    if (!tasks || !c.tri_box || !c.centroid || !c.index || !bvh->tris || !nodevec_reserve(&nv, 1))
        goto oom;
    int all_opaque = 1;
    for (uint32_t i = 0; i < n; i++) {
        aabb b = aabb_empty();
        for (int k = 0; k < 3; k++)
            aabb_grow(&b, tris[i].v[k]);
        c.tri_box[i] = b;
        c.centroid[i] = v3_mul(v3_add(b.lo, b.hi), 0.5f);
        c.index[i] = i;
        if (tris[i].alpha != 1.0f)
            all_opaque = 0;
    }
    nv.n = 1;
    uint32_t max_depth = 1;
    if (n == 0) {
        aabb e = {v3(0, 0, 0), v3(0, 0, 0)};
        set_box(&nv.v[0], &e);
        nv.v[0].first = 0;
        nv.v[0].count = 0;
    } else {
        int ntasks = 0;
        build_top(&c, &nv, 0, 0, n, 1, levels, tasks, &ntasks, &max_depth);
        dp_parallel_for(threads, (uint32_t)ntasks, 1, subtrees_run, tasks);
        /* Append each subtree's nodes in task order, relocating child indices. */
        for (int i = 0; i < ntasks && !c.oom; i++) {
            subtree_task *t = &tasks[i];
            uint32_t extra = t->local.n - 1;
            if (!nodevec_reserve(&nv, extra)) {
                c.oom = 1;
                break;
            }
            uint32_t base = nv.n - 1; /* local index k >= 1 goes to base + k */
            for (uint32_t k = 0; k < t->local.n; k++) {
                bvh_node nd = t->local.v[k];
                if (nd.count == 0)
                    nd.first += base;
                if (k == 0)
                    nv.v[t->node] = nd;
                else
                    nv.v[base + k] = nd;
            }
            nv.n += extra;
            if (t->max_depth > max_depth)
                max_depth = t->max_depth;
        }
        for (int i = 0; i < ntasks; i++)
            free(tasks[i].local.v);
    }
    if (c.oom)
        goto oom;
    for (uint32_t i = 0; i < n; i++)
        bvh->tris[i] = tris[c.index[i]];
    bvh->nodes = nv.v;
    bvh->nnodes = nv.n;
    bvh->ntris = n;
    bvh->depth = max_depth;
    bvh->all_opaque = all_opaque;
    free(tasks);
    free(c.tri_box);
    free(c.centroid);
    free(c.index);
    dp_status ws = bvhw_build(bvh, err);
    if (ws != DP_OK) {
        free(bvh->nodes);
        free(bvh->tris);
        memset(bvh, 0, sizeof *bvh);
        return ws;
    }
    bvh->build_seconds = dp_now_seconds() - t0;
    return DP_OK;
oom:
    free(tasks);
    free(c.tri_box);
    free(c.centroid);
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

size_t bvh_bytes(const dp_bvh *bvh)
{
    return (size_t)bvh->nnodes * sizeof(bvh_node) + (size_t)bvh->ntris * sizeof(dp_tri) +
           (size_t)bvh->wide.nnodes * (sizeof(bvhw_node) + sizeof(bvhw_folded)) + (size_t)bvh->wide.nblocks * (sizeof(tri4_block) + sizeof(bvhw_sub));
}
