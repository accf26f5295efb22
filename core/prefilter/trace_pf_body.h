/* trace_pf_body.h - the cone traversal over prefiltered nodes on the wide
 * tree (trace_pf.c states the rule), compiled once per ISA path by
 * trace_pf_<isa>.c, which define TRACE_PF_FN as that path's function name. */
#include <assert.h>
#include <math.h>

#include "core/accel/tracew_loops.h"
#include "core/util/sampling.h"
#include "prefilter.h"
#include "trace_pf_isa.h"

typedef struct pf_entry {
    uint32_t child; /* wide child word: a node or leaf under which a node may stop */
    float far;      /* the cone's reach at the end of its span within the ray (pf_reach) */
} pf_entry;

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

/* The stop rule's size tests for all W children of wide node n at once (hit
 * mask m, raw intervals c0, c1, stop bounds sb: pf->stopw's for n), lane by
 * lane the operations of pf_small_enough and of the subtree bound (pf_reach at
 * the span's end within the ray, against the bound), so the same bits as one
 * child at a time. Returns the children of m small enough to stop at; *below:
 * those under which a node may stop; far: each child's reach at its span's end. */
static inline unsigned pf_children(const pf_ray *q, const bvhw_node *n, const float *sb, const float c0[W],
                                   const float c1[W], unsigned m, float far[W], unsigned *below)
{
    const dp_ray *ray = q->ray;
#if TRACEW_ISA >= 2 && W == 8
    const __m256 w0 = _mm256_set1_ps(ray->cone.width0), sp = _mm256_set1_ps(ray->cone.spread);
    const __m256 il = _mm256_set1_ps(q->inv_lambda), tmax = _mm256_set1_ps(ray->tmax);
    const __m256 t0 = _mm256_loadu_ps(c0), t1 = _mm256_loadu_ps(c1);
    /* the squared diagonal: bvh_node_d2's operations */
    const __m256 dx = _mm256_sub_ps(_mm256_load_ps(n->hi[0]), _mm256_load_ps(n->lo[0]));
    const __m256 dy = _mm256_sub_ps(_mm256_load_ps(n->hi[1]), _mm256_load_ps(n->lo[1]));
    const __m256 dz = _mm256_sub_ps(_mm256_load_ps(n->hi[2]), _mm256_load_ps(n->lo[2]));
    const __m256 d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
    const __m256 reach = _mm256_mul_ps(_mm256_add_ps(w0, _mm256_mul_ps(sp, t0)), il);
    __m256 small = _mm256_and_ps(_mm256_cmp_ps(t0, _mm256_setzero_ps(), _CMP_GT_OQ), _mm256_cmp_ps(t1, tmax, _CMP_LT_OQ));
    small = _mm256_and_ps(small, _mm256_cmp_ps(d2, _mm256_mul_ps(reach, reach), _CMP_LT_OQ));
    small = _mm256_and_ps(small, _mm256_cmp_ps(_mm256_mul_ps(d2, _mm256_set1_ps(q->near2)), _mm256_mul_ps(t0, t0),
                                               _CMP_LE_OQ));
    /* min_ps(a, b) = a < b ? a : b: the span's end within the ray */
    const __m256 fr = _mm256_mul_ps(_mm256_add_ps(w0, _mm256_mul_ps(sp, _mm256_min_ps(t1, tmax))), il);
    _mm256_storeu_ps(far, fr);
    *below = m & (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(_mm256_load_ps(sb), _mm256_mul_ps(fr, fr), _CMP_LT_OQ));
    return m & (unsigned)_mm256_movemask_ps(small);
#else
    unsigned small = 0, bl = 0;
    for (int i = 0; i < W; i++) {
        const float dx = n->hi[0][i] - n->lo[0][i], dy = n->hi[1][i] - n->lo[1][i], dz = n->hi[2][i] - n->lo[2][i];
        small |= (unsigned)pf_small_enough(q, c0[i], c1[i], dx * dx + dy * dy + dz * dz) << i;
        far[i] = pf_reach(q, c1[i] < ray->tmax ? c1[i] : ray->tmax);
        bl |= (unsigned)(sb[i] < far[i] * far[i]) << i;
    }
    *below = m & bl;
    return m & small;
#endif
}

/* The rest of the stop rule at BVH2 node `ref` (box lo + [0, ext]), for a node
 * pf_small_enough passed. Returns 0 if the ray descends (an opaque node, or one
 * below min_height); 1 if it stopped (*T composited); 2 if it stopped and the
 * ray ends: T fell below DP_T_CUTOFF, or below PF_ROULETTE_T and the roulette
 * ended it (then *T = 0; a survivor carries PF_ROULETTE_T). Only then are the
 * opacities read. */
static int pf_stop_at(pf_ray *q, uint32_t ref, const float lo[3], const float ext[3], float t0, float t1, float *T)
{
    if ((q->pf->flags[ref] & PF_FLAG_OPAQUE) || (q->tp->min_height != 0 && q->pf->height[ref] < q->tp->min_height))
        return 0;
    if (!q->lk_ready) { /* the direction's texel weights, at the ray's first stop only */
        pf_lookup_init(&q->lk, q->ray->d);
        q->lk_ready = 1;
    }
    *T *= pf_stop_transmittance(q->tp->transmittance, pf_node_alpha(q->pf, ref, &q->lk), lo, ext,
                                pf_node_grad(q->pf, ref), q->ray->o, q->ray->d, t0, t1);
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

/* A stop at candidate ref (box lo + [0, ext]) that pf_small_enough passed:
 * counted, its mask done. Returns 1 when the ray ended (pf_stop_at returned 2). */
static inline int pf_candidate_stop(pf_ray *q, uint32_t ref, const float lo[3], const float ext[3], float x0, float x1,
                                    unsigned mask, int *skip, float *T, uint64_t *stops)
{
    int fs = pf_stop_at(q, ref, lo, ext, x0, x1, T);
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
                          float *T, uint64_t *stops, uint64_t *cands, int *done)
{
    int skip = 0;
    for (unsigned cand = (1u << sb->n) - 1u; cand; cand &= cand - 1) { /* in order: ancestors first */
        const int j = __builtin_ctz(cand);
        const unsigned mask = bvhw_sub_mask(sb, j);
        if (mask & (unsigned)skip)
            continue;
        float x0, x1, ext[4], bl[4];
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
        (*cands)++; /* its box formed */
        if (!(dj < far * far)) /* pf_candidates' test */
            continue;
#if defined(DP_BOX_SSE) && defined(DP_BVHW_SSE)
        const int met = box_interval4(r, lo, hi, &x0, &x1);
#else
        const int met = box_interval(r, bx, bx + 3, &x0, &x1);
#endif
        if (pf_candidate_out(q, met, x0, x1, mask, &skip) || !pf_small_enough(q, x0, x1, dj))
            continue;
#if defined(DP_BOX_SSE) && defined(DP_BVHW_SSE)
        _mm_storeu_ps(bl, lo); /* a stop's only: its gradient's box */
#else
        memcpy(bl, bx, 3 * sizeof *bl);
#endif
        if (pf_candidate_stop(q, bvhw_sub_ref(sb, j), bl, ext, x0, x1, mask, &skip, T, stops)) {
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
                          float *T, uint64_t *stops, uint64_t *cands, int *done)
{
    int skip = 0;
    while (cand) { /* in order: ancestors first */
        int j = __builtin_ctz(cand);
        cand &= cand - 1;
        if (fo->mask[j] & skip)
            continue;
        float x0, x1;
        (*cands)++; /* its interval formed */
        const int met = slots_interval(ax, fo->mask[j], &x0, &x1);
        if (pf_candidate_out(q, met, x0, x1, fo->mask[j], &skip) || !pf_small_enough(q, x0, x1, fo->d2[j]))
            continue;
        float ext[4], bl[4];
#if defined(DP_BVHW_SSE)
        __m128 lo, hi;
        bvhw_slots_box4(wn, fo->mask[j], &lo, &hi);
        _mm_storeu_ps(ext, _mm_sub_ps(hi, lo));
        _mm_storeu_ps(bl, lo);
#else
        float bx[8];
        bvhw_slots_box(wn, fo->mask[j], bx);
        for (int k = 0; k < 3; k++) {
            ext[k] = bx[3 + k] - bx[k];
            bl[k] = bx[k];
        }
#endif
        if (pf_candidate_stop(q, fo->ref[j], bl, ext, x0, x1, fo->mask[j], &skip, T, stops)) {
            *done = 1;
            break;
        }
    }
    return skip;
}

/* The cone traversal over the wide tree (one body for every ISA path). Stop
 * candidates are the BVH2 nodes of the wide tree's children and those folded
 * into each wide node (bvhw_folded), ancestors first, so a ray can stop at any
 * BVH2 level, as on the binary tree. A wide node's children are judged all at
 * once (pf_children): those small enough are stopped at there, those under
 * which nothing can stop are traced as an ordinary ray traces them, and only
 * the rest are pushed. In a node: its folded nodes' stops, then its children's
 * stops, then its ordinary children, then (popped, lowest slot first) the rest
 * (a product of stops and crossings is the same in any order up to rounding). */
float TRACE_PF_FN(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp, const dp_ray *ray,
                  uint64_t key, dp_trace_stats *st)
{
    const bvhw *w = &bvh->wide;
    assert(pf->stopw && pf->nwide == w->nnodes); /* pf_build and the scene-file reader fill it */
    ray_pre r;
    ray_prepare(ray, &r);
    pf_ray q = {.pf = pf, .tp = tp, .ray = ray, .key = key,
                .inv_lambda = tp->lambda > 0.0f ? pf_blend_scale(key, tp->band) / tp->lambda : 0.0f,
                .near2 = tp->near > 0.0f ? tp->near * tp->near : 0.0f}; /* unresolved (PF_NEAR_EFFECT): 0 */
    const float tmax = ray->tmax;
    float T = 1.0f;
    uint64_t visits = 0, tests = 0, stops = 0, cone = 0, cands = 0; /* cone: visits judged here; cands: folded
                                                                 * or packed nodes' boxes formed */
    pf_entry stack[BVHW_STACK];
    int sp = 0;
    const float *rb = w->root_box;
    float t0, t1;
    if (box_interval(&r, rb, rb + 3, &t0, &t1) && t1 >= 0.0f && t0 <= tmax) {
        /* the root, as pf_children judges a child */
        int s = 0;
        if (pf_small_enough(&q, t0, t1, bvh_box_d2(rb, rb + 3))) {
            const float ext[3] = {rb[3] - rb[0], rb[4] - rb[1], rb[5] - rb[2]};
            s = pf_stop_at(&q, w->root_ref, rb, ext, t0, t1, &T);
        }
        const float far = pf_reach(&q, t1 < tmax ? t1 : tmax);
        if (s) {
            visits++;
            cone++;
            stops++;
        } else if (pf->root_stop_d2 < far * far) {
            stack[sp++] = (pf_entry){w->root, far};
        } else {
            subtreew_transmittance(w, w->root, &r, ray->skip, tmax, &T, &visits, &tests);
        }
    }
    while (sp > 0) {
        const pf_entry e = stack[--sp];
        visits++;
        cone++;
        if (bvhw_is_leaf(e.child)) {
            /* The BVH2 nodes packed into the block: where one stops, its lanes are done. */
            const bvhw_sub *sb = &w->sub[bvhw_leaf_first(e.child)];
            int done = 0, lane_skip = tp->stop_levels == PF_STOP_WIDE
                                          ? 0
                                          : pf_stop_packed(&q, &r, sb, &w->blocks[bvhw_leaf_first(e.child)], e.far,
                                                           &T, &stops, &cands, &done);
            if (done || leafw_transmittance(w, e.child, &r, ray->skip, tmax, &T, &tests, lane_skip))
                break;
            continue;
        }
        /* The folded levels: a node small enough somewhere in this one's span
         * is tested exactly; where one stops, the children under it are done.
         * This is part of the wide node's visit, as its children's box tests are. */
        const bvhw_node *n = &w->nodes[e.child];
        const bvhw_folded *fo = &w->folded[e.child];
        unsigned cand = tp->stop_levels == PF_STOP_WIDE ? 0u : pf_candidates(fo->d2, fo->n, e.far);
        float c0[W], c1[W];
        slab_axes ax;
        /* two inlined copies: the one without candidates keeps no distances */
        unsigned m = (unsigned)(cand ? nodew_raw(n, &r, tmax, c0, c1, &ax) : nodew_raw(n, &r, tmax, c0, c1, NULL));
        int done = 0, skip = cand ? pf_stop_folded(&q, &ax, n, fo, cand, &T, &stops, &cands, &done) : 0;
        if (done)
            break;
        m &= ~(unsigned)skip;
        float far[W];
        unsigned below, small = m ? pf_children(&q, n, &pf->stopw[(size_t)e.child * W], c0, c1, m, far, &below) : 0;
        while (small) { /* rare: the children small enough, lowest slot first */
            const int i = __builtin_ctz(small);
            small &= small - 1;
            const float ext[3] = {n->hi[0][i] - n->lo[0][i], n->hi[1][i] - n->lo[1][i], n->hi[2][i] - n->lo[2][i]};
            const float bl[3] = {n->lo[0][i], n->lo[1][i], n->lo[2][i]};
            const int s = pf_stop_at(&q, n->ref[i], bl, ext, c0[i], c1[i], &T);
            if (s) {
                visits++;
                cone++;
                stops++;
                m &= ~(1u << i);
                if (s == 2) {
                    done = 1;
                    break;
                }
            }
        }
        if (done)
            break;
        /* No node below these is translucent and small enough for the cone
         * anywhere in its span (opaque solids, narrow cones near the origin):
         * each subtree costs what an ordinary ray costs. */
        for (unsigned o = m & ~below; o; o &= o - 1)
            if (subtreew_transmittance(w, n->child[__builtin_ctz(o)], &r, ray->skip, tmax, &T, &visits, &tests)) {
                done = 1;
                break;
            }
        if (done)
            break;
        /* Pushed in descending slot order, the lowest popped first, as the
         * ordinary traversal's push_any: no sort. Each child's node or block
         * starts loading, and the records it may stop at inside. */
        m &= below;
        assert(sp + __builtin_popcount(m) <= BVHW_STACK); /* depth <= BVH_MAX_DEPTH bounds it */
        while (m) {
            const int i = 31 - __builtin_clz(m);
            m &= ~(1u << i);
            const uint32_t c = n->child[i];
            stack[sp++] = (pf_entry){c, far[i]};
            bvhw_prefetch(w, c);
            if (bvhw_is_leaf(c)) {
                __builtin_prefetch(&w->sub[bvhw_leaf_first(c)]);
            } else { /* a record is at most 64 bytes: its first and last byte's lines */
                __builtin_prefetch(&w->folded[c]);
                __builtin_prefetch((const char *)&w->folded[c] + sizeof(bvhw_folded) - 1);
                __builtin_prefetch(&pf->stopw[(size_t)c * W]);
            }
        }
    }
    if (st) {
        st->node_visits += visits;
        st->cone_visits += cone;
        st->stop_candidates += cands;
        st->tri_tests += tests;
        st->terminated_at_nodes += stops;
    }
    return T;
}
