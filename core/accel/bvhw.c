/* bvhw.c - collapses the BVH2 into the wide tree of bvhw.h.
 *
 * Greedy SAH-aware collapse: a wide node starts from a BVH2 node's two
 * children and repeatedly replaces its interior child of largest surface area
 * by that child's two children, until it has BVHW_WIDTH or only leaves are left
 * (opening the largest box first removes the most expected node visits, the
 * SAH argument of Wald et al. 2008 and Ylitie et al. 2017). Wide nodes are
 * numbered in depth-first order, children after their parent, so a subtree
 * is contiguous; the result depends only on the BVH2. A BVH2 subtree of at
 * most BVHW_PACK triangles becomes one block (the SAH's leaves are small, for
 * the prefilter's sake, and a block tests four at once); the BVH2 nodes inside
 * it stay stop candidates for prefiltered rays (bvhw_sub).
 *
 * In parallel: the wide nodes at depth COLLAPSE_SPLIT_DEPTH root subtrees
 * (tasks) that are first counted (a dry run of the same collapse: how many
 * wide nodes and blocks each makes), so the serial top can number them as
 * the one depth-first pass would, and then collapsed at those numbers on the
 * threads. The numbering, and so the tree, is the serial pass's. */
#include "bvh.h"

#include "core/util/mem.h"
#include "core/util/parallel.h"

#include <assert.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

uint64_t bvhw_lag_bytes = BVHW_LAG_BYTES;

/* Wide nodes at this depth (the root's children are at 1) root the parallel tasks. */
#define COLLAPSE_SPLIT_DEPTH 2
#define COLLAPSE_MAX_TASKS (BVHW_WIDTH * BVHW_WIDTH)

typedef struct collapse_task {
    uint32_t n2;             /* the BVH2 node the task's wide node stands for */
    uint32_t node, block;    /* where its first wide node and block go */
    uint32_t nnodes, nblocks; /* how many it makes */
} collapse_task;

typedef struct collapse_ctx {
    const dp_bvh *b2;
    bvhw *w;
    uint32_t *sub_first, *sub_count; /* per BVH2 node: its subtree's triangle range */
    uint32_t next_node, next_block;  /* where the next wide node and block go */
    int dry;                         /* count only: write nothing */
    int split;                       /* wide nodes at depth COLLAPSE_SPLIT_DEPTH are tasks */
    int plan;                        /* (with split) list the tasks; else take them in order */
    collapse_task *tasks;
    uint32_t ntasks;
} collapse_ctx;

static float half_area(const bvh_node *n)
{
    float x = n->bmax[0] - n->bmin[0], y = n->bmax[1] - n->bmin[1], z = n->bmax[2] - n->bmin[2];
    return x * y + y * z + z * x;
}

/* Copies triangles [first, first + n) of the BVH2 into block b, lanes in order. */
static void fill_block(collapse_ctx *c, tri4_block *blk, uint32_t first, uint32_t n)
{
    memset(blk, 0, sizeof *blk);
    for (uint32_t l = 0; l < 4; l++) {
        if (l >= n) {
            blk->id[l] = DP_NO_TRI;
            continue;
        }
        const dp_tri *t = &c->b2->tris[first + l];
        for (int k = 0; k < 3; k++) {
            blk->v[k][0][l] = t->v[k].x;
            blk->v[k][1][l] = t->v[k].y;
            blk->v[k][2][l] = t->v[k].z;
        }
        blk->alpha[l] = t->alpha;
        blk->id[l] = first + l;
    }
}

/* Records the BVH2 nodes strictly under `top` (pre-order: ancestors first) as
 * stop candidates of its packed block, each with the lanes it holds. */
static void record_sub(collapse_ctx *c, bvhw_sub *sub, uint32_t top, uint32_t n2)
{
    const bvh_node *nodes = c->b2->nodes;
    if (n2 != top) {
        assert(sub->n < BVHW_SUB && n2 - nodes[top].first < BVHW_SUB_SPAN); /* wide_leaf packs no other */
        uint32_t lane0 = c->sub_first[n2] - c->sub_first[top];
        sub->first = nodes[top].first;
        sub->node[sub->n] = (uint8_t)((((1u << c->sub_count[n2]) - 1) << lane0) | (n2 - nodes[top].first) << 4);
        sub->n++;
    }
    if (!bvh_is_leaf(&nodes[n2])) {
        record_sub(c, sub, top, nodes[n2].first);
        record_sub(c, sub, top, nodes[n2].first + 1);
    }
}

/* Appends the subtree's triangles as blocks of four: one packed block, with the
 * BVH2 nodes inside it as stop candidates, for a subtree of at most BVHW_PACK
 * triangles; a larger BVH2 leaf takes ceil(count / 4) blocks. Returns the
 * child word. */
static uint32_t emit_leaf(collapse_ctx *c, uint32_t n2)
{
    uint32_t first = c->next_block, count = c->sub_count[n2], nb = (count + 3) / 4;
    assert(nb >= 1 && nb <= BVHW_LEAF_BLOCKS);
    c->next_block += nb;
    if (c->dry)
        return BVHW_LEAF | (first << 3) | nb;
    for (uint32_t b = 0; b < nb; b++) {
        uint32_t k = first + b;
        fill_block(c, &c->w->blocks[k], c->sub_first[n2] + 4 * b, count - 4 * b < 4 ? count - 4 * b : 4);
        memset(&c->w->sub[k], 0, sizeof c->w->sub[k]);
    }
    if (nb == 1)
        record_sub(c, &c->w->sub[first], n2, n2);
    return BVHW_LEAF | (first << 3) | nb;
}

/* Nonzero if every node strictly under `top`, from n2 down, is numbered
 * within BVHW_SUB_SPAN of top's first child (a bvhw_sub record's offsets). The
 * builder numbers a subtree's nodes contiguously, children after their parent,
 * so its trees always are; a tree of any other origin might not be. */
static int inside_near(const bvh_node *nodes, uint32_t top, uint32_t n2)
{
    if (n2 != top && n2 - nodes[top].first >= BVHW_SUB_SPAN)
        return 0;
    return bvh_is_leaf(&nodes[n2]) ||
           (inside_near(nodes, top, nodes[n2].first) && inside_near(nodes, top, nodes[n2].first + 1));
}

/* A BVH2 node the wide tree keeps whole as a leaf: a BVH2 leaf, or a subtree
 * of at most BVHW_PACK triangles whose inside nodes a bvhw_sub can name. */
static int wide_leaf(const collapse_ctx *c, uint32_t n2)
{
    const bvh_node *nodes = c->b2->nodes;
    return bvh_is_leaf(&nodes[n2]) || (c->sub_count[n2] <= BVHW_PACK && inside_near(nodes, n2, n2));
}

/* Collapses the subtree under BVH2 node n2, a wide node at `depth` (or a
 * leaf). Returns its child word. */
static uint32_t collapse(collapse_ctx *c, uint32_t n2, int depth)
{
    const bvh_node *nodes = c->b2->nodes;
    if (wide_leaf(c, n2))
        return emit_leaf(c, n2);
    if (c->split && depth == COLLAPSE_SPLIT_DEPTH) {
        if (c->plan) {
            assert(c->ntasks < COLLAPSE_MAX_TASKS);
            c->tasks[c->ntasks++].n2 = n2;
            return 0;
        }
        collapse_task *t = &c->tasks[c->ntasks++];
        assert(t->n2 == n2);
        t->node = c->next_node;
        t->block = c->next_block;
        c->next_node += t->nnodes;
        c->next_block += t->nblocks;
        return t->node; /* its root comes first */
    }
    uint32_t kid[BVHW_WIDTH] = {nodes[n2].first, nodes[n2].first + 1};
    bvhw_folded fo;
    memset(&fo, 0, sizeof fo);
    int nk = 2;
    while (nk < BVHW_WIDTH) {
        int best = -1;
        float best_area = -1.0f;
        for (int i = 0; i < nk; i++) {
            float a = half_area(&nodes[kid[i]]);
            if (!wide_leaf(c, kid[i]) && a > best_area) {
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
        fo.ref[fo.n] = open;
        fo.d2[fo.n] = bvh_node_d2(&nodes[open]);
        fo.mask[fo.n] = (uint8_t)((1u << best) | (1u << nk));
        fo.n++;
        kid[nk++] = nodes[open].first + 1;
    }
    uint32_t wi = c->next_node++;
    if (c->dry) {
        for (int i = 0; i < nk; i++)
            collapse(c, kid[i], depth + 1);
        return wi;
    }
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
        uint32_t cw = collapse(c, kid[i], depth + 1);
        c->w->nodes[wi].child[i] = cw; /* nodes[] does not move: sized up front */
    }
    return wi;
}

/* Fills sub_first and sub_count: the subtree's triangle range. The builder
 * lays a subtree's triangles out as one contiguous run, but a scene file's
 * tree need only cover every triangle once, so a subtree whose children's
 * runs do not follow each other gets BVHW_NOT_RUN and is never packed. */
#define BVHW_NOT_RUN UINT32_MAX
static void subtree_ranges(collapse_ctx *c, uint32_t n2)
{
    const bvh_node *nd = &c->b2->nodes[n2];
    if (bvh_is_leaf(nd)) {
        c->sub_first[n2] = nd->first;
        c->sub_count[n2] = nd->count;
        return;
    }
    uint32_t l = nd->first, r = nd->first + 1;
    subtree_ranges(c, l);
    subtree_ranges(c, r);
    c->sub_first[n2] = c->sub_first[l];
    if (c->sub_count[l] == BVHW_NOT_RUN || c->sub_count[r] == BVHW_NOT_RUN ||
        c->sub_first[r] != c->sub_first[l] + c->sub_count[l])
        c->sub_count[n2] = BVHW_NOT_RUN;
    else
        c->sub_count[n2] = c->sub_count[l] + c->sub_count[r];
}


/* Counts (pass 0) or collapses (pass 1) tasks [begin, end) of the collapse_ctx's list. */
typedef struct task_job {
    const collapse_ctx *top;
    int pass;
} task_job;

static int task_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    const task_job *j = ctx;
    for (uint32_t i = begin; i < end; i++) {
        collapse_task *t = &j->top->tasks[i];
        collapse_ctx c = *j->top;
        c.split = 0;
        c.dry = j->pass == 0;
        c.next_node = c.dry ? 0 : t->node;
        c.next_block = c.dry ? 0 : t->block;
        collapse(&c, t->n2, COLLAPSE_SPLIT_DEPTH);
        if (c.dry) {
            t->nnodes = c.next_node;
            t->nblocks = c.next_block;
        }
    }
    return 0;
}

static void bvhw_release(bvhw *w)
{
    free(w->nodes);
    free(w->folded);
    free(w->blocks);
    free(w->sub);
    memset(w, 0, sizeof *w);
}

dp_status bvhw_build(dp_bvh *bvh, int threads, dp_error *err)
{
    bvhw_release(&bvh->wide);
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
    collapse_task tasks[COLLAPSE_MAX_TASKS];
    collapse_ctx c = {.b2 = bvh, .w = &w, .sub_first = malloc((size_t)bvh->nnodes * sizeof(uint32_t)),
                      .sub_count = malloc((size_t)bvh->nnodes * sizeof(uint32_t)), .tasks = tasks};
    /* 64-byte aligned, large ones in huge pages (core/util/mem.h) */
    w.nodes = dp_alloc_big((size_t)ninterior * sizeof *w.nodes);
    w.blocks = dp_alloc_big((size_t)nblocks * sizeof *w.blocks);
    w.folded = dp_alloc_big((size_t)ninterior * sizeof *w.folded);
    w.sub = dp_alloc_big((size_t)nblocks * sizeof *w.sub);
    if (!w.nodes || !w.blocks || !w.folded || !w.sub || !c.sub_first || !c.sub_count)
        goto oom;
    subtree_ranges(&c, 0);
    /* list the tasks, count them on the threads, number the top, fill the tasks */
    c.split = c.plan = c.dry = 1;
    collapse(&c, 0, 0);
    task_job job = {&c, 0};
    dp_parallel_for(threads, c.ntasks, 1, task_run, &job);
    c.plan = c.dry = 0;
    c.next_node = c.next_block = 0;
    c.ntasks = 0;
    w.root = collapse(&c, 0, 0);
    job.pass = 1;
    dp_parallel_for(threads, c.ntasks, 1, task_run, &job);
    w.nnodes = c.next_node;
    w.nblocks = c.next_block;
    w.root_ref = 0;
    for (int k = 0; k < 3; k++) {
        w.root_box[k] = bvh->nodes[0].bmin[k];
        w.root_box[3 + k] = bvh->nodes[0].bmax[k];
    }
    assert(w.nnodes <= ninterior && w.nblocks <= nblocks);
    /* Packing leaves the arrays' ends unused: pages never touched are never
     * resident, so they are not copied to tighter arrays (bvh_bytes counts
     * what is used). */
    free(c.sub_first);
    free(c.sub_count);
    bvh->wide = w;
    return DP_OK;
oom:
    bvhw_release(&w);
    free(c.sub_first);
    free(c.sub_count);
    return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory building the wide BVH over %u triangles", bvh->ntris);
}

void bvhw_parts(const bvhw *w, uint32_t nbvh2, bvhw_part *parts)
{
    for (uint32_t i = 0; i < nbvh2; i++)
        parts[i] = (bvhw_part){BVHW_EMPTY, 0};
    if (w->root_ref < nbvh2 && w->root != BVHW_EMPTY)
        parts[w->root_ref] = (bvhw_part){w->root, BVHW_PART_WHOLE};
    for (uint32_t k = 0; k < w->nnodes; k++) {
        const bvhw_node *n = &w->nodes[k];
        for (int i = 0; i < BVHW_WIDTH; i++)
            if (n->child[i] != BVHW_EMPTY && n->ref[i] < nbvh2)
                parts[n->ref[i]] = (bvhw_part){n->child[i], BVHW_PART_WHOLE};
        const bvhw_folded *f = &w->folded[k];
        for (int j = 0; j < f->n; j++)
            if (f->ref[j] < nbvh2)
                parts[f->ref[j]] = (bvhw_part){k, f->mask[j]};
    }
    for (uint32_t b = 0; b < w->nblocks; b++) {
        const bvhw_sub *s = &w->sub[b];
        for (int j = 0; j < s->n; j++) {
            uint32_t ref = bvhw_sub_ref(s, j);
            if (ref < nbvh2)
                parts[ref] = (bvhw_part){BVHW_LEAF | b << 3 | 1u, bvhw_sub_mask(s, j)};
        }
    }
}
