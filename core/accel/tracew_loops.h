/* tracew_loops.h - the ordinary transmittance loops over the wide tree, on
 * the kernels of tracew_kernels.h: one ray (subtreew_loop, compositing its hit
 * leaves at once or, on a tree that does not stay in the cache, a few visits
 * late), and two rays at once (subtreew_packet2's shared stack,
 * subtreew_walks' walks taking turns). Internal to core/accel and
 * core/prefilter, compiled once per ISA path as the kernels are. */
#ifndef DP_TRACEW_LOOPS_H
#define DP_TRACEW_LOOPS_H

#include "tracew_kernels.h"

/* Trees of at least bvhw_lag_bytes (bvhw.h) of wide nodes and blocks
 * composite their leaves BVHW_LEAF_LAG visits late (subtreew_loop). */
#define BVHW_LEAF_LAG 3

static inline int bvhw_leaf_lag(const bvhw *w)
{
    return (uint64_t)w->nblocks * sizeof(tri4_block) + (uint64_t)w->nnodes * sizeof(bvhw_node) >= bvhw_lag_bytes;
}

/* subtreew_transmittance's loop: the hit leaves of a node are composited lag
 * node visits after its test, from a ring of lag + 1 leaf lists (lag 0: at
 * once, from the node).
 * lag is a constant at each call, so each copy is compiled for its own.
 * BVHW_LEAF_LAG on a tree that does not stay in the cache, so the blocks
 * bvhw_prefetch asked for have arrived: composited at once, the first load of
 * a block waited on memory for a fifth of an ordinary ray's traversal of the
 * 2M bush (perf); 1, 2, 3, 4 and 6 visits late took 1.02, 0.93, 0.82-0.90,
 * 0.83-0.88 and 0.85 of the plain loop's CPU time (320x240, 4 spp, 9 shadow
 * rays, one thread, alternated runs). On trees that stay in the cache it cost
 * 5-20% (grass AO, tube hair), so they composite at once. The order of the
 * crossings changes (the product's rounding); the set does not, and an opaque
 * crossing still ends the ray, at most BVHW_LEAF_LAG node visits later. */
static inline __attribute__((always_inline)) int subtreew_loop(const bvhw *w, uint32_t c, const ray_pre *r,
                                                               uint32_t skip, float tmax, float *T, uint64_t *visits,
                                                               uint64_t *tests, const int lag)
{
    uint32_t stack[BVHW_STACK + W];
    int sp = 0;
    stack[sp++] = c;
    /* T and the counters in locals: stores through T would otherwise make
     * the compiler reload the ray's floats at every node. */
    float t = *T;
    uint64_t nv = 0, nt = 0;
    int done = 0;
    const int ring = lag + 1;
    uint32_t pend[BVHW_LEAF_LAG + 1][W]; /* leaf lists, in slot order; pend[cur] is this visit's */
    int npend[BVHW_LEAF_LAG + 1] = {0}, cur = 0;
    while (sp > 0 && !done) {
        const bvhw_node *n = &w->nodes[stack[--sp]];
        nv++;
        float tn[W];
        int m = nodew_clamped(n, r, tmax, tn);
        int leaves = m & nodew_leaves(n);
        sp = push_any(w, stack, sp, n, m & ~leaves);
        if (lag)
            for (int l = leaves; l; l &= l - 1)
                bvhw_prefetch(w, n->child[__builtin_ctz((unsigned)l)]);
        if (lag == 0) { /* at once, from the node (a copy through the ring cost 4.8% of grass AO's instructions) */
            for (; leaves; leaves &= leaves - 1) {
                nv++;
                if (leafw_transmittance(w, n->child[__builtin_ctz((unsigned)leaves)], r, skip, tmax, &t, &nt, 0)) {
                    done = 1;
                    break;
                }
            }
            continue;
        }
        for (; leaves; leaves &= leaves - 1)
            pend[cur][npend[cur]++] = n->child[__builtin_ctz((unsigned)leaves)];
        /* the oldest list, lag visits old; its slot is the next visit's */
        cur = cur + 1 < ring ? cur + 1 : 0;
        for (int k = 0; k < npend[cur]; k++) {
            nv++;
            if (leafw_transmittance(w, pend[cur][k], r, skip, tmax, &t, &nt, 0)) {
                done = 1;
                break;
            }
        }
        npend[cur] = 0;
    }
    /* the last nodes' leaves, oldest first */
    for (int q = 1; q < ring && !done; q++) {
        const int s = (cur + q) % ring;
        for (int k = 0; k < npend[s] && !done; k++) {
            nv++;
            done = leafw_transmittance(w, pend[s][k], r, skip, tmax, &t, &nt, 0);
        }
    }
    *T = t;
    *visits += nv;
    *tests += nt;
    return done;
}

/* The subtree under child word c traced as an ordinary ray traces it (every
 * crossing composited) into *T: the ordinary transmittance traversal, and the
 * prefiltered one's where no node below can stop. Only the inner children of
 * a wide node are pushed, so what is popped is always a node (no leaf-or-node
 * branch a visit); its hit leaves are composited at once, or on a tree that
 * does not stay in the cache a few visits late (subtreew_loop). Returns 1 when
 * T fell below DP_T_CUTOFF (then *T = 0). */
static inline int subtreew_transmittance(const bvhw *w, uint32_t c, const ray_pre *r, uint32_t skip, float tmax,
                                         float *T, uint64_t *visits, uint64_t *tests)
{
    if (bvhw_is_leaf(c)) {
        (*visits)++;
        return leafw_transmittance(w, c, r, skip, tmax, T, tests, 0);
    }
    return bvhw_leaf_lag(w) ? subtreew_loop(w, c, r, skip, tmax, T, visits, tests, BVHW_LEAF_LAG)
                            : subtreew_loop(w, c, r, skip, tmax, T, visits, tests, 0);
}

/* One ray's walk in subtreew_walks: subtreew_loop's locals at BVHW_LEAF_LAG
 * (its stack, its ring of leaf lists, its transmittance so far and its
 * counters); walkw_step is that loop's lagged pass, step by step. */
typedef struct walkw {
    uint32_t stack[BVHW_STACK + W];
    int sp, done, cur;
    float t;
    uint64_t nv, nt;
    uint32_t pend[BVHW_LEAF_LAG + 1][W];
    int npend[BVHW_LEAF_LAG + 1];
} walkw;

static inline __attribute__((always_inline)) void walkw_start(walkw *a, uint32_t c, float t)
{
    a->sp = t > 0.0f;
    a->stack[0] = c;
    a->done = a->cur = 0;
    a->t = t;
    a->nv = a->nt = 0;
    for (int k = 0; k <= BVHW_LEAF_LAG; k++)
        a->npend[k] = 0;
}

/* One pass of subtreew_loop's loop at BVHW_LEAF_LAG for walk a: a node
 * popped and tested, its inner children pushed, the hit leaves of BVHW_LEAF_LAG
 * visits ago composited. A walk whose transmittance ends has sp 0 and done 1. */
static inline __attribute__((always_inline)) void walkw_step(const bvhw *w, walkw *a, const ray_pre *r, uint32_t skip,
                                                             float tmax)
{
    const bvhw_node *n = &w->nodes[a->stack[--a->sp]];
    a->nv++;
    float tn[W];
    int m = nodew_clamped(n, r, tmax, tn);
    int leaves = m & nodew_leaves(n);
    a->sp = push_any(w, a->stack, a->sp, n, m & ~leaves);
    for (int l = leaves; l; l &= l - 1)
        bvhw_prefetch(w, n->child[__builtin_ctz((unsigned)l)]);
    const int ring = BVHW_LEAF_LAG + 1;
    int cur = a->cur;
    for (; leaves; leaves &= leaves - 1)
        a->pend[cur][a->npend[cur]++] = n->child[__builtin_ctz((unsigned)leaves)];
    cur = cur + 1 < ring ? cur + 1 : 0;
    a->cur = cur;
    for (int k = 0; k < a->npend[cur]; k++) {
        a->nv++;
        if (leafw_transmittance(w, a->pend[cur][k], r, skip, tmax, &a->t, &a->nt, 0)) {
            a->sp = 0;
            a->done = 1;
            return;
        }
    }
    a->npend[cur] = 0;
}

/* subtreew_loop's end for a walk whose stack ran out: the last nodes' leaves, oldest first. */
static inline __attribute__((always_inline)) void walkw_drain(const bvhw *w, walkw *a, const ray_pre *r, uint32_t skip,
                                                              float tmax)
{
    const int ring = BVHW_LEAF_LAG + 1;
    for (int q = 1; q < ring && !a->done; q++) {
        const int s = (a->cur + q) % ring;
        for (int k = 0; k < a->npend[s] && !a->done; k++) {
            a->nv++;
            a->done = leafw_transmittance(w, a->pend[s][k], r, skip, tmax, &a->t, &a->nt, 0);
        }
    }
}

/* Two rays' ordinary transmittances through the tree under inner node c of a
 * tree that composites late (bvhw_leaf_lag), their walks interleaved a node
 * visit each: the two dependency chains of loads (a node's planes, then the
 * child it pushes) overlap, where one ray's walk waits on each in turn. Each
 * walk is subtreew_loop's, operation for operation and at its lag, so each T
 * has the bits a single ray's traversal gives it. T[i]: in, 1 to walk ray i
 * (0: none); out, its transmittance. On trees that composite at once the
 * shared stack of subtreew_packet2 is faster (cards 0.497 -> 0.461 s, scopia
 * 0.377 -> 0.339, grass 1.150 -> 1.088); four walks at once measured no
 * faster than two (cards and scopia, 16 rays). */
static inline void subtreew_walks(const bvhw *w, uint32_t c, const ray_pre *ra, const ray_pre *rb, uint32_t sa,
                                  uint32_t sb, float ta, float tb, float T[2], uint64_t *visits, uint64_t *tests)
{
    walkw a, b;
    walkw_start(&a, c, T[0]);
    walkw_start(&b, c, T[1]);
    while (a.sp > 0 && b.sp > 0) {
        walkw_step(w, &a, ra, sa, ta);
        walkw_step(w, &b, rb, sb, tb);
    }
    while (a.sp > 0)
        walkw_step(w, &a, ra, sa, ta);
    while (b.sp > 0)
        walkw_step(w, &b, rb, sb, tb);
    walkw_drain(w, &a, ra, sa, ta);
    walkw_drain(w, &b, rb, sb, tb);
    T[0] = a.done ? 0.0f : a.t;
    T[1] = b.done ? 0.0f : b.t;
    *visits += a.nv + b.nv;
    *tests += a.nt + b.nt;
}

/* Two rays through the tree under inner node c of a tree that composites at
 * once (!bvhw_leaf_lag) sharing one stack (a packet of two): each node is
 * fetched and popped once for both, tested against the rays whose bit its
 * entry carries, its hit children pushed with the bits of the rays that hit
 * them. A ray's own nodes come off in its own order (the preorder of its hit
 * tree, children lowest slot first) and its leaves in slot order at each, so
 * each T has the bits, visits and tests of a single ray's traversal. A ray
 * whose T ends drops out (its bit cleared at every later pop). T[i]: in, 1 to
 * trace ray i (0: none); out, its transmittance. A camera sample's rays share
 * their origin, so the two walks share most nodes near it. Measured against a
 * loop over up to 8 rays' bits (same stack): 4 and 8 rays at once were level
 * with two on shadow rays (cards 0.467 / 0.446 against 0.459 s, scopia 0.347 /
 * 0.330 against 0.348) and slower on AO's hemisphere (grass 1.164 / 1.213
 * against 1.141), so two. */
static inline void subtreew_packet2(const bvhw *w, uint32_t c, const ray_pre *ra, const ray_pre *rb, uint32_t sa,
                                    uint32_t sb, float ta, float tb, float T[2], uint64_t *visits, uint64_t *tests)
{
    uint32_t stack[BVHW_STACK]; /* a depth-first walk of the union of the two rays' trees: push_any's bound */
    uint8_t bits[BVHW_STACK];
    int sp = 0;
    unsigned alive = (T[0] > 0.0f) | (unsigned)(T[1] > 0.0f) << 1;
    float t[2] = {T[0], T[1]};
    uint64_t nv = 0, nt = 0;
    if (alive) {
        stack[0] = c;
        bits[0] = (uint8_t)alive;
        sp = 1;
    }
    while (sp > 0 && alive) {
        --sp;
        const unsigned who = bits[sp] & alive;
        if (!who)
            continue;
        const bvhw_node *n = &w->nodes[stack[sp]];
        float tn[W];
        int m0 = 0, m1 = 0;
        if (who & 1u) {
            nv++;
            m0 = nodew_clamped(n, ra, ta, tn);
        }
        if (who & 2u) {
            nv++;
            m1 = nodew_clamped(n, rb, tb, tn);
        }
        const int lf = nodew_leaves(n), inner = (m0 | m1) & ~lf;
        assert(sp + __builtin_popcount((unsigned)inner) <= BVHW_STACK); /* depth <= BVH_MAX_DEPTH bounds it */
        /* inner children, descending slot order (the lowest popped first) */
        for (int q = inner; q;) {
            const int i = 31 - __builtin_clz((unsigned)q);
            q &= ~(1 << i);
            stack[sp] = n->child[i];
            bits[sp++] = (uint8_t)((m0 >> i & 1) | (m1 >> i & 1) << 1);
            bvhw_prefetch_node(w, n->child[i]);
        }
        /* each ray's hit leaves, in slot order */
        for (int l = m0 & lf; l && (alive & 1u); l &= l - 1) {
            nv++;
            if (leafw_transmittance(w, n->child[__builtin_ctz((unsigned)l)], ra, sa, ta, &t[0], &nt, 0))
                alive &= ~1u;
        }
        for (int l = m1 & lf; l && (alive & 2u); l &= l - 1) {
            nv++;
            if (leafw_transmittance(w, n->child[__builtin_ctz((unsigned)l)], rb, sb, tb, &t[1], &nt, 0))
                alive &= ~2u;
        }
    }
    T[0] = t[0];
    T[1] = t[1];
    *visits += nv;
    *tests += nt;
}

#endif
