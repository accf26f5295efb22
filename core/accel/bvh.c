/* bvh.c - binned SAH build (Wald 2007, "On fast Construction of SAH-based
 * Bounding Volume Hierarchies"), with the top of the tree split level by
 * level (the root's binning in chunks on the build's threads, the nodes of a
 * lower level side by side) and numbered depth first, and the subtrees below built in
 * parallel into private arrays that are then appended in a fixed order, so
 * the layout never depends on scheduling. One pass bins all three axes; the
 * triangle boxes are partitioned along with the index, so a range is read
 * sequentially; a split hands its children their boxes and centroid bounds,
 * so no range is scanned twice. */
#include "bvh.h"

#include "core/util/clock.h"
#include "core/util/mem.h"
#include "core/util/parallel.h"

#include <assert.h>
#include <float.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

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
    aabb *box;         /* triangle boxes, permuted with index[] so a range's boxes are contiguous */
    uint32_t *index;   /* permutation being partitioned */
    const dp_tri *tris; /* the input */
    dp_tri *out;       /* the triangles in leaf order (bvh->tris) */
    int threads;
    atomic_int oom;    /* set by any thread that runs out of memory */
} build_ctx;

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

/* Bin of a centroid offset times the axis scale, clamped to the bins. Near
 * FLT_MAX an extent overflows to inf, its scale is 0 and the product NaN
 * (found by the mesh fuzzer, UBSan): casting that to int is undefined, so NaN goes to bin 0. */
static inline int bin_index(float f)
{
    return f > 0.0f ? (f < (float)BVH_BINS ? (int)f : BVH_BINS - 1) : 0;
}

/* bin_index((p - lo) * scale) of every lane. */
static inline void bin_index4(const pt4 *p, const pt4 *lo, const pt4 *scale, int out[4])
{
    pt4 f = pt4_offset_scale(p, lo, scale);
#if defined(__SSE2__)
    __m128 v = _mm_load_ps(f.v);
    __m128i i = _mm_cvttps_epi32(v); /* (int)f where 0 < f < BVH_BINS */
    __m128i pos = _mm_castps_si128(_mm_cmpgt_ps(v, _mm_setzero_ps())); /* false for NaN */
    __m128i in = _mm_castps_si128(_mm_cmplt_ps(v, _mm_set1_ps((float)BVH_BINS)));
    i = _mm_or_si128(_mm_and_si128(in, i), _mm_andnot_si128(in, _mm_set1_epi32(BVH_BINS - 1)));
    _mm_storeu_si128((__m128i *)out, _mm_and_si128(pos, i));
#else
    for (int k = 0; k < 4; k++)
        out[k] = bin_index(f.v[k]);
#endif
}

/* The bins of one axis. Only occupied bins are initialised and visited (bit b
 * of `used`): near the leaves a range holds a few triangles, and sweeping all
 * BVH_BINS bins of three axes at every node cost more than the binning itself.
 * A split after an empty bin costs exactly what the split after the occupied
 * bin before it costs (same triangles on each side, same boxes), and ties keep
 * the first candidate, so visiting occupied bins only chooses the same split. */
typedef struct axis_bins {
    aabb box[BVH_BINS];
    uint32_t count[BVH_BINS];
    uint32_t used;
    float lo, scale;
    int valid;
} axis_bins;
_Static_assert(BVH_BINS <= 32, "one bit per bin in axis_bins.used");

/* Bins index[begin, end) into ab (set up by bins_setup) on its valid axes. */
static void bin_chunk(const build_ctx *c, uint32_t begin, uint32_t end, const pt4 *lo4, const pt4 *scale4,
                      axis_bins ab[3])
{
    const int valid[3] = {ab[0].valid, ab[1].valid, ab[2].valid};
    for (uint32_t i = begin; i < end; i++) {
        const aabb *tb = &c->box[i];
        pt4 cen = aabb_center(tb);
        int bins[4];
        bin_index4(&cen, lo4, scale4, bins);
        for (int axis = 0; axis < 3; axis++) {
            axis_bins *a = &ab[axis];
            if (!valid[axis])
                continue;
            int b = bins[axis];
            if (!(a->used & (1u << b))) {
                a->used |= 1u << b;
                a->box[b] = aabb_empty();
                a->count[b] = 0;
            }
            a->count[b]++;
            aabb_merge(&a->box[b], tb);
        }
    }
}

/* Empty bins for centroid bounds *cb; the per-axis offset and scale as vectors. */
static void bins_setup(const aabb *cb, axis_bins ab[3], pt4 *lo4, pt4 *scale4)
{
    *lo4 = (pt4){{0, 0, 0, 0}};
    *scale4 = (pt4){{0, 0, 0, 0}};
    for (int axis = 0; axis < 3; axis++) {
        float lo = cb->lo[axis], hi = cb->hi[axis];
        ab[axis].valid = hi > lo;
        ab[axis].lo = lo;
        ab[axis].scale = ab[axis].valid ? (float)BVH_BINS / (hi - lo) : 0.0f;
        ab[axis].used = 0;
        lo4->v[axis] = lo;
        scale4->v[axis] = ab[axis].scale;
    }
}

/* Adds the bins of src (binned after dst's triangles) to dst. A box merge keeps
 * the later of equal values, as the one-pass binning does, so binning in chunks
 * and adding them in order gives the same bits. */
static void bins_add(axis_bins dst[3], const axis_bins src[3])
{
    for (int axis = 0; axis < 3; axis++)
        for (uint32_t m = src[axis].used; m; m &= m - 1) {
            int b = __builtin_ctz(m);
            if (!(dst[axis].used & (1u << b))) {
                dst[axis].used |= 1u << b;
                dst[axis].box[b] = aabb_empty();
                dst[axis].count[b] = 0;
            }
            dst[axis].count[b] += src[axis].count[b];
            aabb_merge(&dst[axis].box[b], &src[axis].box[b]);
        }
}

/* Ranges at least this long are binned in chunks on the build's threads. */
#define BIN_PARALLEL_MIN 65536u
#define BIN_CHUNK 16384u

typedef struct bin_job {
    const build_ctx *c;
    uint32_t begin, end;
    pt4 lo4, scale4;
    axis_bins (*part)[3]; /* per chunk */
} bin_job;

static int bin_job_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    bin_job *j = ctx;
    for (uint32_t k = begin; k < end; k++) {
        uint32_t b = j->begin + k * BIN_CHUNK, e = b + BIN_CHUNK < j->end ? b + BIN_CHUNK : j->end;
        bin_chunk(j->c, b, e, &j->lo4, &j->scale4, j->part[k]);
    }
    return 0;
}

/* Bins index[begin, end) on every axis whose centroid extent is positive. */
static void bin_range(const build_ctx *c, uint32_t begin, uint32_t end, const aabb *cb, int threads,
                      axis_bins ab[3])
{
    pt4 lo4, scale4;
    bins_setup(cb, ab, &lo4, &scale4);
    uint32_t n = end - begin, nchunks = (n + BIN_CHUNK - 1) / BIN_CHUNK;
    bin_job j = {c, begin, end, lo4, scale4, NULL};
    if (threads > 1 && n >= BIN_PARALLEL_MIN)
        j.part = malloc((size_t)nchunks * sizeof *j.part);
    if (!j.part) { /* one thread, a short range, or no memory for the chunks: one pass */
        bin_chunk(c, begin, end, &lo4, &scale4, ab);
        return;
    }
    for (uint32_t k = 0; k < nchunks; k++)
        memcpy(j.part[k], ab, sizeof j.part[k]);
    dp_parallel_for(threads, nchunks, 1, bin_job_run, &j);
    for (uint32_t k = 0; k < nchunks; k++)
        bins_add(ab, j.part[k]);
    free(j.part);
}

/* The cheapest split of one axis's bins: the SAH cost of splitting after bin
 * *bin (left: bins <= *bin). Candidates in increasing bin order; a lower cost
 * than *best replaces it (strictly, so the first of equal costs stays). */
static void best_split(const axis_bins *a, int axis, float *best, int *best_axis, int *best_bin)
{
    float right_area[BVH_BINS];
    uint32_t right_count[BVH_BINS];
    aabb acc = aabb_empty();
    uint32_t cnt = 0;
    /* right_*[q]: what lies in the bins above occupied bin q */
    for (uint32_t m = a->used; m; m &= ~(1u << (31 - __builtin_clz(m)))) {
        int q = 31 - __builtin_clz(m);
        right_area[q] = aabb_half_area(&acc);
        right_count[q] = cnt;
        aabb_merge(&acc, &a->box[q]);
        cnt += a->count[q];
    }
    acc = aabb_empty();
    cnt = 0;
    for (uint32_t m = a->used; m; m &= m - 1) {
        int q = __builtin_ctz(m);
        aabb_merge(&acc, &a->box[q]);
        cnt += a->count[q];
        if (right_count[q] == 0)
            continue;
        float cost = aabb_half_area(&acc) * (float)cnt + right_area[q] * (float)right_count[q];
        if (cost < *best) {
            *best = cost;
            *best_axis = axis;
            *best_bin = q;
        }
    }
}

/* Bounds of index[begin, end): triangle boxes and centroids. */
static void range_bounds(const build_ctx *c, uint32_t begin, uint32_t end, aabb *box, aabb *cb)
{
    *box = aabb_empty();
    *cb = aabb_empty();
    for (uint32_t i = begin; i < end; i++) {
        pt4 cen = aabb_center(&c->box[i]);
        aabb_merge(box, &c->box[i]);
        aabb_grow(cb, &cen);
    }
}

/* The two halves of a split: their triangle boxes and centroid bounds. */
typedef struct split_out {
    aabb box[2], cb[2];
} split_out;

/* Chooses a split of index[begin, end) (triangle box *box, centroid bounds
 * *cb) and partitions it, filling *out with the halves' bounds (the merges of
 * their bins and of their centroids: min and max, so the same as a pass over
 * each half). Returns the split point, or 0 if a leaf is cheaper (or
 * unavoidable). */
static uint32_t split_range(build_ctx *c, uint32_t begin, uint32_t end, const aabb *box, const aabb *cb,
                            int threads, split_out *out)
{
    uint32_t n = end - begin;
    if (n <= 1)
        return 0;
    axis_bins ab[3];
    bin_range(c, begin, end, cb, threads, ab);
    float best_cost = FLT_MAX;
    int best_axis = -1, best_bin = 0;
    for (int axis = 0; axis < 3; axis++)
        if (ab[axis].valid)
            best_split(&ab[axis], axis, &best_cost, &best_axis, &best_bin);

    /* SAH with traversal cost 1 and intersection cost 1 (relative to the parent's area). */
    float leaf_cost = (float)n;
    float parent_area = aabb_half_area(box);
    if (best_axis >= 0 && parent_area > 0.0f && n <= BVH_MAX_LEAF &&
        1.0f + best_cost / parent_area >= leaf_cost)
        return 0;

    uint32_t mid;
    if (best_axis < 0) {
        /* All centroids coincide: split by position in the list to bound leaf size. */
        if (n <= BVH_MAX_LEAF)
            return 0;
        mid = begin + n / 2;
    } else {
        const axis_bins *a = &ab[best_axis];
        const float lo = a->lo, scale = a->scale;
        aabb lcb = aabb_empty(), rcb = aabb_empty();
        uint32_t i = begin, j = end;
        while (i < j) {
            pt4 cen = aabb_center(&c->box[i]);
            int b = bin_index((cen.v[best_axis] - lo) * scale);
            if (b <= best_bin) {
                aabb_grow(&lcb, &cen);
                i++;
            } else {
                aabb_grow(&rcb, &cen);
                j--;
                uint32_t t = c->index[i];
                c->index[i] = c->index[j];
                c->index[j] = t;
                aabb tb = c->box[i];
                c->box[i] = c->box[j];
                c->box[j] = tb;
            }
        }
        if (i != begin && i != end) {
            out->box[0] = out->box[1] = aabb_empty();
            for (uint32_t m = a->used; m; m &= m - 1) {
                int q = __builtin_ctz(m);
                aabb_merge(&out->box[q > best_bin], &a->box[q]);
            }
            out->cb[0] = lcb;
            out->cb[1] = rcb;
            return i;
        }
        mid = begin + n / 2;
    }
    range_bounds(c, begin, mid, &out->box[0], &out->cb[0]);
    range_bounds(c, mid, end, &out->box[1], &out->cb[1]);
    return mid;
}

/* Builds the subtree of index[begin, end) (bounds *box, *cb) with its root at nv->v[node]. */
static void build_local(build_ctx *c, nodevec *nv, uint32_t node, uint32_t begin, uint32_t end, uint32_t depth,
                        const aabb *box, const aabb *cb, uint32_t *max_depth)
{
    set_box(&nv->v[node], box);
    if (depth > *max_depth)
        *max_depth = depth;
    split_out so;
    uint32_t mid = depth + 1 < BVH_MAX_DEPTH ? split_range(c, begin, end, box, cb, 1, &so) : 0;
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
        t->mid = split_range(j->c, t->begin, t->end, &t->box, &t->cb, j->threads, &t->so);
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
        range_bounds(&c, 0, n, &box, &cb);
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
    dp_status ws = bvhw_build(bvh, threads, err);
    if (ws != DP_OK) {
        if (leaf_src) {
            free(*leaf_src);
            *leaf_src = NULL;
        }
        free(bvh->nodes);
        free(bvh->tris);
        memset(bvh, 0, sizeof *bvh);
        return ws;
    }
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

size_t bvh_bytes(const dp_bvh *bvh)
{
    return (size_t)bvh->nnodes * sizeof(bvh_node) + (bvh->tris ? (size_t)bvh->ntris * sizeof(dp_tri) : 0) +
           (size_t)bvh->wide.nnodes * (sizeof(bvhw_node) + sizeof(bvhw_folded)) + (size_t)bvh->wide.nblocks * (sizeof(tri4_block) + sizeof(bvhw_sub));
}
