/* trace_pf_body.h - the cone traversal over prefiltered nodes on the wide
 * tree (trace_pf.c states the rule), compiled once per ISA path by
 * trace_pf_<isa>.c, which define TRACE_PF_FN as that path's function name. */
#include <assert.h>
#include <math.h>

#include "core/accel/tracew_kernels.h"
#include "core/util/sampling.h"
#include "prefilter.h"
#include "trace_pf_isa.h"

typedef struct pf_entry {
    uint32_t child; /* wide child word */
    uint32_t ref;   /* the BVH2 node it stands for: opacities, flags, heights */
    float t0, t1;
    float d2;       /* squared box diagonal */
    uint32_t slot;  /* where its box is: wide node << 3 | child slot (fewer wide nodes than blocks, < 2^28), or
                     * PF_ROOT_SLOT (bvhw.root_box) */
} pf_entry;
#define PF_ROOT_SLOT UINT32_MAX
_Static_assert(BVHW_WIDTH <= 8, "a slot word holds the child slot in 3 bits");

/* Squared diagonals of the children's boxes (bvh_node_d2's operations lane by
 * lane, so the same bits), all W at once. */
static inline void children_d2(const bvhw_node *n, float d2[W])
{
#if TRACEW_ISA >= 2 && W == 8
    const __m256 dx = _mm256_sub_ps(_mm256_load_ps(n->hi[0]), _mm256_load_ps(n->lo[0]));
    const __m256 dy = _mm256_sub_ps(_mm256_load_ps(n->hi[1]), _mm256_load_ps(n->lo[1]));
    const __m256 dz = _mm256_sub_ps(_mm256_load_ps(n->hi[2]), _mm256_load_ps(n->lo[2]));
    _mm256_storeu_ps(d2, _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                                       _mm256_mul_ps(dz, dz)));
#else
    for (int i = 0; i < W; i++) {
        float dx = n->hi[0][i] - n->lo[0][i], dy = n->hi[1][i] - n->lo[1][i], dz = n->hi[2][i] - n->lo[2][i];
        d2[i] = dx * dx + dy * dy + dz * dz;
    }
#endif
}

/* The extents of entry e's box (a stop's chord), read at a stop only: the
 * slot's box is the BVH2 node's bit for bit, as the root box is the root's. */
static inline void pf_entry_ext(const bvhw *w, const pf_entry *e, float ext[3])
{
    if (e->slot == PF_ROOT_SLOT) {
        for (int k = 0; k < 3; k++)
            ext[k] = w->root_box[3 + k] - w->root_box[k];
        return;
    }
    const bvhw_node *n = &w->nodes[e->slot >> 3];
    const unsigned i = e->slot & 7u;
    for (int k = 0; k < 3; k++)
        ext[k] = n->hi[k][i] - n->lo[k][i];
}

/* What the traversal of one ray carries. */
typedef struct pf_ray {
    const dp_prefilter *pf;
    const pf_traverse_params *tp;
    const dp_ray *ray;
    pf_lookup lk;     /* set at the first stop (lk_ready) */
    int lk_ready;
    uint64_t key;     /* the ray's: its roulette draws */
    unsigned roulettes;
    float inv_lambda; /* 1 / lambda times the ray's blend draw (pf_blend_scale) */
    float near2;      /* near squared: a stop needs t0^2 >= near^2 d2 */
} pf_ray;

/* The cone's reach (width / lambda, scaled by the ray's blend draw) at distance t. */
static inline float pf_reach(const pf_ray *q, float t)
{
    return (q->ray->cone.width0 + q->ray->cone.spread * t) * q->inv_lambda;
}

/* The size test of the stop rule, inlined where it is asked (no memory
 * touched): a node crossed whole over [t0, t1] whose squared diagonal d2 is
 * below the cone's reach at entry (the blend is in the reach), and at least
 * near diagonals from the origin. Most nodes fail it. */
static inline __attribute__((always_inline)) int pf_small_enough(const pf_ray *q, float t0, float t1, float d2)
{
    float reach = pf_reach(q, t0);
    return t0 > 0.0f && t1 < q->ray->tmax && d2 < reach * reach && d2 * q->near2 <= t0 * t0;
}

/* The rest of the stop rule at BVH2 node `ref` (box extents ext), for a node
 * pf_small_enough passed. Returns 0 if the ray descends (an opaque node, or one
 * below min_height); 1 if it stopped (*T composited); 2 if it stopped and the
 * ray ends: T fell below DP_T_CUTOFF, or below PF_ROULETTE_T and the roulette
 * ended it (then *T = 0; a survivor carries PF_ROULETTE_T). Only then are the
 * opacities read. */
static int pf_stop_at(pf_ray *q, uint32_t ref, const float ext[3], float t0, float t1, float *T)
{
    if ((q->pf->flags[ref] & PF_FLAG_OPAQUE) || (q->tp->min_height != 0 && q->pf->height[ref] < q->tp->min_height))
        return 0;
    if (!q->lk_ready) { /* the direction's texel weights, at the ray's first stop only */
        pf_lookup_init(&q->lk, q->ray->d);
        q->lk_ready = 1;
    }
    *T *= pf_stop_transmittance(q->tp->transmittance, pf_node_alpha(q->pf, ref, &q->lk), ext, q->ray->d, t0, t1);
    if (*T < PF_ROULETTE_T) {
        if (*T < DP_T_CUTOFF || !pf_roulette_survives(q->key, ++q->roulettes, *T)) {
            *T = 0.0f;
            return 2;
        }
        *T = PF_ROULETTE_T;
    }
    return 1;
}

/* Bit j set where the folded node j (of n) is small enough for the cone
 * somewhere in the entry's span (far: the cone's reach at its end). */
static inline unsigned pf_candidates(const float *d2, int n, float far)
{
#if defined(DP_BOX_SSE) && BVHW_FOLDED == 6
    /* bvhw_folded's d2 holds 6 floats and its refs follow: lanes past n are masked off */
    const __m128 f2 = _mm_set1_ps(far * far);
    return (unsigned)(_mm_movemask_ps(_mm_cmplt_ps(_mm_loadu_ps(d2), f2)) |
                      _mm_movemask_ps(_mm_cmplt_ps(_mm_loadu_ps(d2 + 4), f2)) << 4) &
           ((1u << n) - 1u);
#else
    unsigned cand = 0;
    for (int j = 0; j < n; j++)
        cand |= (unsigned)(d2[j] < far * far) << j;
    return cand;
#endif
}

/* The stop rule at the BVH2 nodes inside an entry, ancestors first (below:
 * packed into a leaf block, or folded into a wide node), once a candidate's
 * raw interval [x0, x1] is known (met: the line meets its box). Where the ray
 * does not meet it within [0, tmax], nothing inside it is met within the ray
 * either, so the child slots or lanes under it (mask) are done (into *skip)
 * and 1 is returned; else 0. */
static inline int pf_candidate_out(const pf_ray *q, int met, float x0, float x1, unsigned mask, int *skip)
{
    if (met && !(x1 < 0.0f) && !(x0 > q->ray->tmax))
        return 0;
    *skip |= (int)mask;
    return 1;
}

/* A stop at candidate ref (box extents ext) that pf_small_enough passed:
 * counted, its mask done. Returns 1 when the ray ended (pf_stop_at returned 2). */
static inline int pf_candidate_stop(pf_ray *q, uint32_t ref, const float ext[3], float x0, float x1, unsigned mask,
                                    int *skip, float *T, uint64_t *stops)
{
    int fs = pf_stop_at(q, ref, ext, x0, x1, T);
    if (fs) {
        (*stops)++;
        *skip |= (int)mask;
    }
    return fs == 2;
}

/* The BVH2 nodes packed into leaf block blk (record sb): their boxes are their
 * lanes' (bvhw_lanes_box) and their squared diagonals the boxes', tested
 * against far as pf_candidates would. Returns the lanes done; *done = 1 when
 * the ray ended. */
static int pf_stop_packed(pf_ray *q, const ray_pre *r, const bvhw_sub *sb, const tri4_block *blk, float far,
                          float *T, uint64_t *stops, int *done)
{
    int skip = 0;
    for (unsigned cand = (1u << sb->n) - 1u; cand; cand &= cand - 1) { /* in order: ancestors first */
        const int j = __builtin_ctz(cand);
        const unsigned mask = bvhw_sub_mask(sb, j);
        if (mask & (unsigned)skip)
            continue;
        float x0, x1, ext[4];
#if defined(DP_BOX_SSE) && defined(DP_BVHW_SSE)
        __m128 lo, hi; /* in registers: no scalar stores for box_interval's loads to wait on */
        bvhw_lanes_box4(blk, mask, &lo, &hi);
        _mm_storeu_ps(ext, _mm_sub_ps(hi, lo));
#else
        float bx[8];
        bvhw_lanes_box(blk, mask, bx);
        for (int k = 0; k < 3; k++)
            ext[k] = bx[3 + k] - bx[k];
#endif
        /* its squared diagonal is its box's (bvh_box_d2's operations: the same bits) */
        const float dj = ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2];
        if (!(dj < far * far)) /* pf_candidates' test */
            continue;
#if defined(DP_BOX_SSE) && defined(DP_BVHW_SSE)
        const int met = box_interval4(r, lo, hi, &x0, &x1);
#else
        const int met = box_interval(r, bx, bx + 3, &x0, &x1);
#endif
        if (pf_candidate_out(q, met, x0, x1, mask, &skip) || !pf_small_enough(q, x0, x1, dj))
            continue;
        if (pf_candidate_stop(q, bvhw_sub_ref(sb, j), ext, x0, x1, mask, &skip, T, stops)) {
            *done = 1;
            break;
        }
    }
    return skip;
}

/* The BVH2 nodes folded into wide node wn (record fo; candidates cand from
 * pf_candidates over their squared diagonals): their boxes are the unions of
 * the slots under them (bvhw_slots_box), and their intervals come from the
 * node's slab distances ax (slots_interval), so a box is formed only at a
 * stop, for its chord. Returns the slots done; *done = 1 when the ray ended. */
static int pf_stop_folded(pf_ray *q, const slab_axes *ax, const bvhw_node *wn, const bvhw_folded *fo, unsigned cand,
                          float *T, uint64_t *stops, int *done)
{
    int skip = 0;
    while (cand) { /* in order: ancestors first */
        int j = __builtin_ctz(cand);
        cand &= cand - 1;
        if (fo->mask[j] & skip)
            continue;
        float x0, x1;
        const int met = slots_interval(ax, fo->mask[j], &x0, &x1);
        if (pf_candidate_out(q, met, x0, x1, fo->mask[j], &skip) || !pf_small_enough(q, x0, x1, fo->d2[j]))
            continue;
        float ext[4];
#if defined(DP_BVHW_SSE)
        __m128 lo, hi;
        bvhw_slots_box4(wn, fo->mask[j], &lo, &hi);
        _mm_storeu_ps(ext, _mm_sub_ps(hi, lo));
#else
        float bx[8];
        bvhw_slots_box(wn, fo->mask[j], bx);
        for (int k = 0; k < 3; k++)
            ext[k] = bx[3 + k] - bx[k];
#endif
        if (pf_candidate_stop(q, fo->ref[j], ext, x0, x1, fo->mask[j], &skip, T, stops)) {
            *done = 1;
            break;
        }
    }
    return skip;
}

/* The cone traversal over the wide tree (one body for every ISA path). Stop
 * candidates are the BVH2 nodes of the wide tree's children and those folded
 * into each wide node (bvhw_folded), ancestors first, so a ray can stop at any
 * BVH2 level, as on the binary tree. */
float TRACE_PF_FN(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp, const dp_ray *ray,
                  uint64_t key, dp_trace_stats *st)
{
    const bvhw *w = &bvh->wide;
    ray_pre r;
    ray_prepare(ray, &r);
    pf_ray q = {.pf = pf, .tp = tp, .ray = ray, .key = key,
                .inv_lambda = tp->lambda > 0.0f ? pf_blend_scale(key, tp->band) / tp->lambda : 0.0f,
                .near2 = tp->near > 0.0f ? tp->near * tp->near : 0.0f}; /* unresolved (PF_NEAR_EFFECT): 0 */
    const float tmax = ray->tmax;
    float T = 1.0f;
    uint64_t visits = 0, tests = 0, stops = 0;
    pf_entry stack[BVHW_STACK];
    int sp = 0;
    const float *rb = w->root_box;
    float t0, t1;
    if (box_interval(&r, rb, rb + 3, &t0, &t1) && t1 >= 0.0f && t0 <= tmax)
        stack[sp++] = (pf_entry){w->root, w->root_ref, t0, t1, bvh_box_d2(rb, rb + 3), PF_ROOT_SLOT};
    while (sp > 0) {
        pf_entry e = stack[--sp];
        visits++;
        int s = 0;
        if (pf_small_enough(&q, e.t0, e.t1, e.d2)) {
            float ext[3];
            pf_entry_ext(w, &e, ext);
            s = pf_stop_at(&q, e.ref, ext, e.t0, e.t1, &T);
        }
        stops += s != 0;
        if (s == 2)
            break;
        if (s == 1)
            continue;
        /* No node below is translucent and small enough for the cone anywhere in
         * this entry's span (opaque solids, narrow cones near the origin): the
         * subtree costs what an ordinary ray costs. */
        const float far = pf_reach(&q, e.t1 < tmax ? e.t1 : tmax);
        if (!(pf->stop_d2[e.ref] < far * far)) {
            visits--; /* counted again as the subtree's root */
            if (subtreew_transmittance(w, e.child, &r, ray->skip, tmax, &T, &visits, &tests))
                break;
            continue;
        }
        if (bvhw_is_leaf(e.child)) {
            /* The BVH2 nodes packed into the block: where one stops, its lanes are done. */
            const bvhw_sub *sb = &w->sub[bvhw_leaf_first(e.child)];
            int done = 0, lane_skip = pf_stop_packed(&q, &r, sb, &w->blocks[bvhw_leaf_first(e.child)], far, &T,
                                                     &stops, &done);
            if (done || leafw_transmittance(w, e.child, &r, ray->skip, tmax, &T, &tests, lane_skip))
                break;
            continue;
        }
        /* The folded levels: a node small enough somewhere in this one's span
         * is tested exactly; where one stops, the children under it are done.
         * This is part of the wide node's visit, as its children's box tests are. */
        const bvhw_node *n = &w->nodes[e.child];
        const bvhw_folded *fo = &w->folded[e.child];
        unsigned cand = pf_candidates(fo->d2, fo->n, far);
        float c0[W], c1[W];
        slab_axes ax;
        /* two inlined copies: the one without candidates keeps no distances */
        int m = cand ? nodew_raw(n, &r, tmax, c0, c1, &ax) : nodew_raw(n, &r, tmax, c0, c1, NULL);
        int done = 0, skip = cand ? pf_stop_folded(&q, &ax, n, fo, cand, &T, &stops, &done) : 0;
        if (done)
            break;
        m &= ~skip;
        /* Pushed in descending slot order, the lowest popped first, as the
         * ordinary traversal's push_any (a product of stops and crossings is
         * the same in any order up to rounding): no sort. Each child's node or
         * block starts loading, and the records it may stop at inside. */
        assert(sp + __builtin_popcount((unsigned)m) <= BVHW_STACK); /* depth <= BVH_MAX_DEPTH bounds it */
        float cd2[W];
        children_d2(n, cd2);
        while (m) {
            int i = 31 - __builtin_clz((unsigned)m);
            m &= ~(1 << i);
            uint32_t c = n->child[i];
            stack[sp++] = (pf_entry){c, n->ref[i], c0[i], c1[i], cd2[i], e.child << 3 | (uint32_t)i};
            bvhw_prefetch(w, c);
            __builtin_prefetch(&pf->stop_d2[n->ref[i]]); /* read first when it is popped */
            const char *f = bvhw_is_leaf(c) ? (const char *)&w->sub[bvhw_leaf_first(c)] : (const char *)&w->folded[c];
            __builtin_prefetch(f); /* a record is at most 64 bytes: its first and last byte's lines */
            __builtin_prefetch(f + (bvhw_is_leaf(c) ? sizeof(bvhw_sub) : sizeof(bvhw_folded)) - 1);
        }
    }
    if (st) {
        st->node_visits += visits;
        st->tri_tests += tests;
        st->terminated_at_nodes += stops;
    }
    return T;
}
