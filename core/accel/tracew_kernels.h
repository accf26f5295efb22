/* tracew_kernels.h - the wide-BVH kernels: one slab test for all of a node's
 * children and one watertight test for a block of four triangles, on each ISA
 * path (isa.h). Internal to core/accel and core/prefilter; a translation unit
 * including it compiles one path, picked by the compiler flags it is built
 * with (tracew_<isa>.c, trace_pf_<isa>.c: -mavx2 for the AVX2 ones).
 *
 * Each SIMD lane performs exactly the scalar operations of trace_inline.h in
 * the same order (no fused multiply-adds: the Makefile's -ffp-contract=off),
 * so every path gives the same bits. _mm_max_ps(a, b) is (a > b ? a : b) and
 * _mm_min_ps(a, b) is (a < b ? a : b), the NaN-safe selects of box_interval
 * (the AVX versions too). A triangle lane whose edge function is exactly 0 (a
 * crossing on an edge or a vertex) is finished by the scalar tri_hit, whose
 * double-precision re-test and edge-ownership rule keep shared edges crossed
 * exactly once. */
#ifndef DP_TRACEW_KERNELS_H
#define DP_TRACEW_KERNELS_H

#include <assert.h>
#include <math.h>
#include <stddef.h>

#include "bvh.h"
#include "isa.h"
#include "trace_inline.h"

/* The path this translation unit compiles: TRACEW_SCALAR forces the portable one. */
/* TRACEW_ISA is the dp_isa value, as a number the preprocessor can compare. */
#if defined(TRACEW_SCALAR)
#define TRACEW_ISA 0
#elif defined(__AVX512F__) && defined(__AVX512VL__)
#include <immintrin.h>
#define TRACEW_ISA 3
#define DP_HAVE_SSE2 1
#elif defined(__AVX2__)
#include <immintrin.h>
#define TRACEW_ISA 2
#define DP_HAVE_SSE2 1
#elif defined(__SSE2__)
#include <emmintrin.h>
#define TRACEW_ISA 1
#define DP_HAVE_SSE2 1
#else
#define TRACEW_ISA 0
#endif
_Static_assert(DP_ISA_SCALAR == 0 && DP_ISA_SSE2 == 1 && DP_ISA_AVX2 == 2 && DP_ISA_AVX512 == 3, "TRACEW_ISA numbers");

#define W BVHW_WIDTH

/* Wide traversal stacks: at most W - 1 entries a level above the one popped. */
#define BVHW_STACK ((W - 1) * BVH_MAX_DEPTH + W)


/* ---- children slab tests ---- */

/* The W child planes at float offset off of node n (ray_pre.wnear, .wfar). */
_Static_assert(offsetof(bvhw_node, lo) == 0 && offsetof(bvhw_node, hi) == 3 * W * sizeof(float), "slab plane offsets");
static inline const float *nodew_plane(const bvhw_node *n, int off) { return (const float *)n + off; }

/* A node's slab distances before they are reduced over the axes: near[k][i]
 * and far[k][i] (far scaled by DP_SLAB_FAR_SCALE) of child i on axis k, the
 * values box_interval forms. The prefiltered traversal reads the intervals of
 * unions of children from them (slots_interval). */
typedef struct slab_axes {
    float near[3][W], far[3][W];
} slab_axes;

/* Clamped to the ray's extent [0, tmax]: bit i set if child i is hit, with its
 * entry distance in tn[i]. Unclamped (raw): the intervals [t0[i], t1[i]]
 * (t0 < 0 with the origin inside); bit i set if the line meets child i within
 * the ray's extent (t1 >= 0, t0 <= tmax). */
#if TRACEW_ISA == 0
static inline int nodew_test(const bvhw_node *n, const ray_pre *r, float tmax, int raw, float t0[W], float t1[W],
                             slab_axes *ax)
{
    const float o[3] = {r->o.x, r->o.y, r->o.z};
    int mask = 0;
    for (int i = 0; i < W; i++) {
        float lo_t = raw ? -INFINITY : 0.0f, hi_t = raw ? INFINITY : tmax;
        for (int k = 0; k < 3; k++) {
            float lo = (nodew_plane(n, r->wnear[k])[i] - o[k]) * r->inv[k];
            float hi = (nodew_plane(n, r->wfar[k])[i] - o[k]) * r->inv[k];
            hi *= DP_SLAB_FAR_SCALE;
            if (ax) {
                ax->near[k][i] = lo;
                ax->far[k][i] = hi;
            }
            lo_t = lo > lo_t ? lo : lo_t;
            hi_t = hi < hi_t ? hi : hi_t;
        }
        t0[i] = lo_t;
        if (t1)
            t1[i] = hi_t;
        mask |= (lo_t <= hi_t && (!raw || (hi_t >= 0.0f && lo_t <= tmax))) << i;
    }
    return mask;
}
#elif TRACEW_ISA == 1 || W == 4
static inline int nodew_test(const bvhw_node *n, const ray_pre *r, float tmax, int raw, float t0[W], float t1[W],
                             slab_axes *ax)
{
    const float o[3] = {r->o.x, r->o.y, r->o.z};
    const __m128 scale = _mm_set1_ps(DP_SLAB_FAR_SCALE), zero = _mm_setzero_ps(), tmax4 = _mm_set1_ps(tmax);
    int mask = 0;
    for (int c = 0; c < W; c += 4) {
        __m128 lo_t = raw ? _mm_set1_ps(-INFINITY) : zero, hi_t = raw ? _mm_set1_ps(INFINITY) : tmax4;
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) {
            __m128 ok = _mm_set1_ps(o[k]), ik = _mm_set1_ps(r->inv[k]);
            __m128 lo = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(nodew_plane(n, r->wnear[k]) + c), ok), ik);
            __m128 hi = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(nodew_plane(n, r->wfar[k]) + c), ok), ik);
            hi = _mm_mul_ps(hi, scale);
            if (ax) {
                _mm_storeu_ps(ax->near[k] + c, lo);
                _mm_storeu_ps(ax->far[k] + c, hi);
            }
            lo_t = _mm_max_ps(lo, lo_t);
            hi_t = _mm_min_ps(hi, hi_t);
        }
        _mm_storeu_ps(t0 + c, lo_t);
        if (t1)
            _mm_storeu_ps(t1 + c, hi_t);
        __m128 m = _mm_cmple_ps(lo_t, hi_t);
        if (raw)
            m = _mm_and_ps(m, _mm_and_ps(_mm_cmpge_ps(hi_t, zero), _mm_cmple_ps(lo_t, tmax4)));
        mask |= _mm_movemask_ps(m) << c;
    }
    return mask;
}
#else /* AVX2 and AVX-512 (256-bit, VL), eight children in one operation */
static inline int nodew_test(const bvhw_node *n, const ray_pre *r, float tmax, int raw, float t0[W], float t1[W],
                             slab_axes *ax)
{
    const float o[3] = {r->o.x, r->o.y, r->o.z};
    const __m256 scale = _mm256_set1_ps(DP_SLAB_FAR_SCALE), zero = _mm256_setzero_ps(), tmax8 = _mm256_set1_ps(tmax);
    __m256 lo_t = raw ? _mm256_set1_ps(-INFINITY) : zero, hi_t = raw ? _mm256_set1_ps(INFINITY) : tmax8;
#pragma GCC unroll 3
    for (int k = 0; k < 3; k++) {
        __m256 ok = _mm256_set1_ps(o[k]), ik = _mm256_set1_ps(r->inv[k]);
        __m256 lo = _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(nodew_plane(n, r->wnear[k])), ok), ik);
        __m256 hi = _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(nodew_plane(n, r->wfar[k])), ok), ik);
        hi = _mm256_mul_ps(hi, scale);
        if (ax) {
            _mm256_storeu_ps(ax->near[k], lo);
            _mm256_storeu_ps(ax->far[k], hi);
        }
        lo_t = _mm256_max_ps(lo, lo_t);
        hi_t = _mm256_min_ps(hi, hi_t);
    }
    _mm256_storeu_ps(t0, lo_t);
    if (t1)
        _mm256_storeu_ps(t1, hi_t);
#if TRACEW_ISA == 3 /* compares straight into a mask register */
    __mmask8 mk = _mm256_cmp_ps_mask(lo_t, hi_t, _CMP_LE_OQ);
    if (raw)
        mk &= _mm256_cmp_ps_mask(hi_t, zero, _CMP_GE_OQ) & _mm256_cmp_ps_mask(lo_t, tmax8, _CMP_LE_OQ);
    return (int)mk;
#endif
    __m256 m = _mm256_cmp_ps(lo_t, hi_t, _CMP_LE_OQ);
    if (raw)
        m = _mm256_and_ps(m, _mm256_and_ps(_mm256_cmp_ps(hi_t, zero, _CMP_GE_OQ),
                                           _mm256_cmp_ps(lo_t, tmax8, _CMP_LE_OQ)));
    return _mm256_movemask_ps(m);
}
#endif

static inline __attribute__((always_inline)) int nodew_clamped(const bvhw_node *n, const ray_pre *r, float tmax,
                                                               float tn[W])
{
    return nodew_test(n, r, tmax, 0, tn, NULL, NULL);
}

/* ax: where to keep the per-axis distances, or NULL. */
static inline __attribute__((always_inline)) int nodew_raw(const bvhw_node *n, const ray_pre *r, float tmax,
                                                           float t0[W], float t1[W], slab_axes *ax)
{
    return nodew_test(n, r, tmax, 1, t0, t1, ax);
}

/* The raw slab interval [*t0, *t1] of the union of the child boxes in mask
 * (nonzero), from their per-axis distances: 0 if the line misses it. The same
 * bits as box_interval on the union box (bvhw_slots_box) but for the sign of
 * a zero (no caller reads it: see bvhw_lanes_box): a union's plane is one of
 * its children's, and (p - o) * inv is monotone in p, so on each axis the
 * union's near distance is its children's least and its far one their
 * greatest. A NaN distance (the origin on a plane the ray runs along) is what
 * box_interval's running max (near) or min (far) skips, as -inf (+inf) would
 * be: it is read as that, so where the union's plane is such a plane, so is
 * the value taken. The axes are then reduced in box_interval's order. */
static inline int slots_interval(const slab_axes *ax, unsigned mask, float *t0, float *t1)
{
    float lo_t = -INFINITY, hi_t = INFINITY;
#if TRACEW_ISA >= 2 && W == 8
    const __m256i bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    const __m256 in = _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32((int)mask), bit), bit));
    const __m256 inf = _mm256_set1_ps(INFINITY), ninf = _mm256_set1_ps(-INFINITY);
    for (int k = 0; k < 3; k++) {
        /* max_ps(a, b) = a > b ? a : b: a NaN a gives -inf (min_ps: +inf) */
        __m256 l = _mm256_blendv_ps(inf, _mm256_max_ps(_mm256_loadu_ps(ax->near[k]), ninf), in);
        __m256 h = _mm256_blendv_ps(ninf, _mm256_min_ps(_mm256_loadu_ps(ax->far[k]), inf), in);
        __m128 l4 = _mm_min_ps(_mm256_castps256_ps128(l), _mm256_extractf128_ps(l, 1));
        __m128 h4 = _mm_max_ps(_mm256_castps256_ps128(h), _mm256_extractf128_ps(h, 1));
        l4 = _mm_min_ps(l4, _mm_shuffle_ps(l4, l4, 0x4e));
        h4 = _mm_max_ps(h4, _mm_shuffle_ps(h4, h4, 0x4e));
        l4 = _mm_min_ps(l4, _mm_shuffle_ps(l4, l4, 0xb1));
        h4 = _mm_max_ps(h4, _mm_shuffle_ps(h4, h4, 0xb1));
        const float lk = _mm_cvtss_f32(l4), hk = _mm_cvtss_f32(h4);
        lo_t = lk > lo_t ? lk : lo_t;
        hi_t = hk < hi_t ? hk : hi_t;
    }
#else
    for (int k = 0; k < 3; k++) {
        float lk = INFINITY, hk = -INFINITY;
        for (int i = 0; i < W; i++) {
            if (!(mask >> i & 1u))
                continue;
            const float a = ax->near[k][i] > -INFINITY ? ax->near[k][i] : -INFINITY; /* NaN: -inf */
            const float b = ax->far[k][i] < INFINITY ? ax->far[k][i] : INFINITY;     /* NaN: +inf */
            lk = a < lk ? a : lk;
            hk = b > hk ? b : hk;
        }
        lo_t = lk > lo_t ? lk : lo_t;
        hi_t = hk < hi_t ? hk : hi_t;
    }
#endif
    *t0 = lo_t;
    *t1 = hi_t;
    return lo_t <= hi_t;
}

/* ---- four triangles ---- */

/* The hits of a block, every lane tested against the same tmax. */
typedef struct tri4_hits {
    float t[4], b0[4], b1[4], b2[4];
} tri4_hits;

/* Lane l of a block as a triangle. */
static inline void tri4_lane(const tri4_block *b, int l, dp_tri *t)
{
    for (int k = 0; k < 3; k++)
        t->v[k] = v3(b->v[k][0][l], b->v[k][1][l], b->v[k][2][l]);
    t->alpha = b->alpha[l];
}

/* One lane by the scalar kernel. Returns 1 on a hit (filling lane l of h). */
static inline int tri4_lane_scalar(const tri4_block *b, int l, const ray_pre *r, float tmax, tri4_hits *h)
{
    dp_tri t;
    dp_hit hh;
    tri4_lane(b, l, &t);
    if (!tri_hit(r, &t, tmax, &hh))
        return 0;
    h->t[l] = hh.t;
    h->b0[l] = hh.b0;
    h->b1[l] = hh.b1;
    h->b2[l] = hh.b2;
    return 1;
}

static inline int tri4_scalar(const tri4_block *b, const ray_pre *r, float tmax, tri4_hits *h)
{
    int mask = 0;
    for (int l = 0; l < 4; l++)
        if (b->id[l] != DP_NO_TRI && tri4_lane_scalar(b, l, r, tmax, h))
            mask |= 1 << l;
    return mask;
}

#if DP_HAVE_SSE2
static inline __m128 abs4(__m128 x) { return _mm_andnot_ps(_mm_set1_ps(-0.0f), x); }
static inline __m128 max4(__m128 a, __m128 b) { return _mm_max_ps(a, b); }

static inline int tri4_sse2(const tri4_block *b, const ray_pre *r, float tmax, tri4_hits *h, int *ntri)
{
    const int kx = r->kx, ky = r->ky, kz = r->kz;
    const float o[3] = {r->o.x, r->o.y, r->o.z};
    const __m128 ox = _mm_set1_ps(o[kx]), oy = _mm_set1_ps(o[ky]), oz = _mm_set1_ps(o[kz]);
    const __m128 sx = _mm_set1_ps(r->sx), sy = _mm_set1_ps(r->sy), sz = _mm_set1_ps(r->sz);
    const __m128 zero = _mm_setzero_ps();
    __m128i ids = _mm_loadu_si128((const __m128i *)b->id);
    __m128 valid = _mm_castsi128_ps(_mm_xor_si128(_mm_cmpeq_epi32(ids, _mm_set1_epi32(-1)), _mm_set1_epi32(-1)));
    *ntri = __builtin_popcount((unsigned)_mm_movemask_ps(valid));
    /* Vertices relative to the origin, in the ray's permuted axes. */
    __m128 a_x = _mm_sub_ps(_mm_load_ps(b->v[0][kx]), ox), a_y = _mm_sub_ps(_mm_load_ps(b->v[0][ky]), oy),
           a_z = _mm_sub_ps(_mm_load_ps(b->v[0][kz]), oz);
    __m128 b_x = _mm_sub_ps(_mm_load_ps(b->v[1][kx]), ox), b_y = _mm_sub_ps(_mm_load_ps(b->v[1][ky]), oy),
           b_z = _mm_sub_ps(_mm_load_ps(b->v[1][kz]), oz);
    __m128 c_x = _mm_sub_ps(_mm_load_ps(b->v[2][kx]), ox), c_y = _mm_sub_ps(_mm_load_ps(b->v[2][ky]), oy),
           c_z = _mm_sub_ps(_mm_load_ps(b->v[2][kz]), oz);
    /* Shear. */
    __m128 ax = _mm_sub_ps(a_x, _mm_mul_ps(sx, a_z)), ay = _mm_sub_ps(a_y, _mm_mul_ps(sy, a_z));
    __m128 bx = _mm_sub_ps(b_x, _mm_mul_ps(sx, b_z)), by = _mm_sub_ps(b_y, _mm_mul_ps(sy, b_z));
    __m128 cx = _mm_sub_ps(c_x, _mm_mul_ps(sx, c_z)), cy = _mm_sub_ps(c_y, _mm_mul_ps(sy, c_z));
    __m128 u = _mm_sub_ps(_mm_mul_ps(cx, by), _mm_mul_ps(cy, bx));
    __m128 v = _mm_sub_ps(_mm_mul_ps(ax, cy), _mm_mul_ps(ay, cx));
    __m128 w = _mm_sub_ps(_mm_mul_ps(bx, ay), _mm_mul_ps(by, ax));
    /* Lanes on an edge or vertex go to the scalar kernel. */
    __m128 onedge = _mm_or_ps(_mm_or_ps(_mm_cmpeq_ps(u, zero), _mm_cmpeq_ps(v, zero)), _mm_cmpeq_ps(w, zero));
    int scalar_lanes = _mm_movemask_ps(_mm_and_ps(onedge, valid));
    __m128 anyneg = _mm_or_ps(_mm_or_ps(_mm_cmplt_ps(u, zero), _mm_cmplt_ps(v, zero)), _mm_cmplt_ps(w, zero));
    __m128 anypos = _mm_or_ps(_mm_or_ps(_mm_cmpgt_ps(u, zero), _mm_cmpgt_ps(v, zero)), _mm_cmpgt_ps(w, zero));
    __m128 ok = _mm_andnot_ps(_mm_or_ps(onedge, _mm_and_ps(anyneg, anypos)), valid);
    __m128 det = _mm_add_ps(_mm_add_ps(u, v), w);
    ok = _mm_and_ps(ok, _mm_cmpneq_ps(det, zero));
    int mask = 0;
    if (_mm_movemask_ps(ok)) {
        __m128 az = _mm_mul_ps(sz, a_z), bz = _mm_mul_ps(sz, b_z), cz = _mm_mul_ps(sz, c_z);
        __m128 t = _mm_add_ps(_mm_add_ps(_mm_mul_ps(u, az), _mm_mul_ps(v, bz)), _mm_mul_ps(w, cz));
        __m128 sign = _mm_and_ps(det, _mm_set1_ps(-0.0f)); /* negate where det < 0 (det != 0 here) */
        t = _mm_xor_ps(t, sign);
        det = _mm_xor_ps(det, sign);
        u = _mm_xor_ps(u, sign);
        v = _mm_xor_ps(v, sign);
        w = _mm_xor_ps(w, sign);
        const __m128 tmax4 = _mm_set1_ps(tmax);
        ok = _mm_and_ps(ok, _mm_and_ps(_mm_cmpgt_ps(t, zero), _mm_cmplt_ps(t, _mm_mul_ps(tmax4, det))));
        if (_mm_movemask_ps(ok)) {
            __m128 inv = _mm_div_ps(_mm_set1_ps(1.0f), det);
            __m128 ht = _mm_mul_ps(t, inv);
            /* The error bound of trace_inline.h's tri_hit, lane by lane. */
            __m128 max_zt = max4(abs4(az), max4(abs4(bz), abs4(cz)));
            __m128 max_xt = max4(abs4(ax), max4(abs4(bx), abs4(cx)));
            __m128 max_yt = max4(abs4(ay), max4(abs4(by), abs4(cy)));
            __m128 max_az = max4(abs4(a_z), max4(abs4(b_z), abs4(c_z)));
            const __m128 g2 = _mm_set1_ps(DP_GAMMA(2)), g3 = _mm_set1_ps(DP_GAMMA(3)), g5 = _mm_set1_ps(DP_GAMMA(5));
            const __m128 two = _mm_set1_ps(2.0f), three = _mm_set1_ps(3.0f);
            __m128 dz = _mm_mul_ps(g3, max_zt);
            __m128 dx = _mm_mul_ps(g5, _mm_add_ps(max_xt, _mm_mul_ps(_mm_mul_ps(two, abs4(sx)), max_az)));
            __m128 dy = _mm_mul_ps(g5, _mm_add_ps(max_yt, _mm_mul_ps(_mm_mul_ps(two, abs4(sy)), max_az)));
            __m128 de = _mm_mul_ps(two, _mm_add_ps(_mm_add_ps(_mm_mul_ps(_mm_mul_ps(g2, max_xt), max_yt),
                                                              _mm_mul_ps(dy, max_xt)),
                                                   _mm_mul_ps(dx, max_yt)));
            __m128 max_e = max4(abs4(u), max4(abs4(v), abs4(w)));
            __m128 dt = _mm_mul_ps(
                _mm_mul_ps(three, _mm_add_ps(_mm_add_ps(_mm_mul_ps(_mm_mul_ps(g3, max_e), max_zt),
                                                        _mm_mul_ps(de, max_zt)),
                                             _mm_mul_ps(dz, max_e))),
                inv);
            ok = _mm_and_ps(ok, _mm_and_ps(_mm_cmpgt_ps(ht, dt), _mm_cmplt_ps(ht, tmax4)));
            mask = _mm_movemask_ps(ok);
            if (mask) {
                _mm_storeu_ps(h->t, ht);
                _mm_storeu_ps(h->b0, _mm_mul_ps(u, inv));
                _mm_storeu_ps(h->b1, _mm_mul_ps(v, inv));
                _mm_storeu_ps(h->b2, _mm_mul_ps(w, inv));
            }
        }
    }
    while (scalar_lanes) {
        int l = __builtin_ctz((unsigned)scalar_lanes);
        scalar_lanes &= scalar_lanes - 1;
        if (tri4_lane_scalar(b, l, r, tmax, h))
            mask |= 1 << l;
    }
    return mask;
}
#endif

/* Number of real triangles in a block. */
static inline int tri4_count(const tri4_block *b)
{
    return (b->id[0] != DP_NO_TRI) + (b->id[1] != DP_NO_TRI) + (b->id[2] != DP_NO_TRI) + (b->id[3] != DP_NO_TRI);
}

/* The hit lanes of block b; *ntri: its number of triangles (the tests made). */
static inline __attribute__((always_inline)) int tri4(const tri4_block *b, const ray_pre *r, float tmax, tri4_hits *h,
                                                      int *ntri)
{
#if DP_HAVE_SSE2
    return tri4_sse2(b, r, tmax, h, ntri);
#else
    *ntri = tri4_count(b);
    return tri4_scalar(b, r, tmax, h);
#endif
}

/* Composites a leaf's blocks into *T (all but triangle `skip` and the first
 * block's lanes in lane_skip), lanes in order. Returns 1
 * when T fell below DP_T_CUTOFF (then *T = 0 and the ray is done). */
static inline __attribute__((always_inline)) int leafw_transmittance(const bvhw *w, uint32_t leaf,
                                                                     const ray_pre *r, uint32_t skip, float tmax,
                                                                     float *T, uint64_t *tests, int lane_skip)
{
    const tri4_block *b = &w->blocks[bvhw_leaf_first(leaf)];
    for (uint32_t k = bvhw_leaf_count(leaf); k > 0; k--, b++, lane_skip = 0) {
        tri4_hits h;
        int n, m;
        if (lane_skip) { /* prefiltered rays only: lanes already composited at a node */
            const int left = tri4_count(b) - __builtin_popcount((unsigned)lane_skip);
            if (left <= 0)
                continue;
            m = tri4(b, r, tmax, &h, &n) & ~lane_skip;
            n = left;
        } else {
            m = tri4(b, r, tmax, &h, &n);
        }
        *tests += (uint64_t)n;
        while (m) {
            int l = __builtin_ctz((unsigned)m);
            m &= m - 1;
            if (b->id[l] == skip)
                continue;
            /* An alpha-textured card blocks opacity x coverage at the crossing (texture.h). */
            float a = b->alpha[l];
            if (w->alpha)
                a *= dp_alpha_coverage(w->alpha, b->id[l], h.b0[l], h.b1[l], h.b2[l]);
            *T *= 1.0f - a;
            if (*T < DP_T_CUTOFF) {
                *T = 0.0f;
                return 1;
            }
        }
    }
    return 0;
}

static inline __attribute__((always_inline)) void bvhw_prefetch(const bvhw *w, uint32_t c);
static inline __attribute__((always_inline)) void bvhw_prefetch_node(const bvhw *w, uint32_t c);

/* Pushes the children of mask onto the stack so the nearest is popped first
 * (ties: the higher slot first), and starts loading what each will read. The
 * children are sorted in place on the stack (insertion by descending distance,
 * the farthest lowest): a sorted copy pushed afterwards became a memcpy (rep
 * movs) that cost a sixth of an occlusion ray. */
static inline int push_sorted(const bvhw *w, uint32_t *stack, float *stack_t, int sp, const bvhw_node *n, int mask,
                              const float tn[W])
{
    float local[W];
    const int base = sp;
    float *t = stack_t ? stack_t + base : local; /* distances of stack[base..sp) */
    assert(sp + __builtin_popcount((unsigned)mask) <= BVHW_STACK); /* depth <= BVH_MAX_DEPTH bounds the stack */
#if TRACEW_ISA == 3 && W == 8
    /* the hit children and their distances packed to the front, in slot order */
    uint32_t cs[W];
    float ts[W];
    _mm256_storeu_si256((__m256i *)cs,
                        _mm256_maskz_compress_epi32((__mmask8)mask, _mm256_loadu_si256((const __m256i *)n->child)));
    _mm256_storeu_ps(ts, _mm256_maskz_compress_ps((__mmask8)mask, _mm256_loadu_ps(tn)));
    for (int q = 0, nq = __builtin_popcount((unsigned)mask); q < nq; q++) {
        uint32_t ci = cs[q];
        float ti = ts[q];
#else
    while (mask) {
        int i = __builtin_ctz((unsigned)mask);
        mask &= mask - 1;
        uint32_t ci = n->child[i];
        float ti = tn[i];
#endif
        bvhw_prefetch(w, ci);
        int j = sp++;
        while (j > base && t[j - 1 - base] < ti) {
            stack[j] = stack[j - 1];
            t[j - base] = t[j - 1 - base];
            j--;
        }
        stack[j] = ci;
        t[j - base] = ti;
    }
    return sp;
}

#if TRACEW_ISA >= 2 && W == 8
/* push_any's order: entry m lists the set bits of m from the highest down,
 * one slot a nibble (generated: for each m, the slots i = 7..0 with bit i set,
 * the first in bits 0-3). */
static const uint32_t push_any_order[256] = {
    0x00000000u, 0x00000000u, 0x00000001u, 0x00000001u, 0x00000002u, 0x00000002u, 0x00000012u, 0x00000012u,
    0x00000003u, 0x00000003u, 0x00000013u, 0x00000013u, 0x00000023u, 0x00000023u, 0x00000123u, 0x00000123u,
    0x00000004u, 0x00000004u, 0x00000014u, 0x00000014u, 0x00000024u, 0x00000024u, 0x00000124u, 0x00000124u,
    0x00000034u, 0x00000034u, 0x00000134u, 0x00000134u, 0x00000234u, 0x00000234u, 0x00001234u, 0x00001234u,
    0x00000005u, 0x00000005u, 0x00000015u, 0x00000015u, 0x00000025u, 0x00000025u, 0x00000125u, 0x00000125u,
    0x00000035u, 0x00000035u, 0x00000135u, 0x00000135u, 0x00000235u, 0x00000235u, 0x00001235u, 0x00001235u,
    0x00000045u, 0x00000045u, 0x00000145u, 0x00000145u, 0x00000245u, 0x00000245u, 0x00001245u, 0x00001245u,
    0x00000345u, 0x00000345u, 0x00001345u, 0x00001345u, 0x00002345u, 0x00002345u, 0x00012345u, 0x00012345u,
    0x00000006u, 0x00000006u, 0x00000016u, 0x00000016u, 0x00000026u, 0x00000026u, 0x00000126u, 0x00000126u,
    0x00000036u, 0x00000036u, 0x00000136u, 0x00000136u, 0x00000236u, 0x00000236u, 0x00001236u, 0x00001236u,
    0x00000046u, 0x00000046u, 0x00000146u, 0x00000146u, 0x00000246u, 0x00000246u, 0x00001246u, 0x00001246u,
    0x00000346u, 0x00000346u, 0x00001346u, 0x00001346u, 0x00002346u, 0x00002346u, 0x00012346u, 0x00012346u,
    0x00000056u, 0x00000056u, 0x00000156u, 0x00000156u, 0x00000256u, 0x00000256u, 0x00001256u, 0x00001256u,
    0x00000356u, 0x00000356u, 0x00001356u, 0x00001356u, 0x00002356u, 0x00002356u, 0x00012356u, 0x00012356u,
    0x00000456u, 0x00000456u, 0x00001456u, 0x00001456u, 0x00002456u, 0x00002456u, 0x00012456u, 0x00012456u,
    0x00003456u, 0x00003456u, 0x00013456u, 0x00013456u, 0x00023456u, 0x00023456u, 0x00123456u, 0x00123456u,
    0x00000007u, 0x00000007u, 0x00000017u, 0x00000017u, 0x00000027u, 0x00000027u, 0x00000127u, 0x00000127u,
    0x00000037u, 0x00000037u, 0x00000137u, 0x00000137u, 0x00000237u, 0x00000237u, 0x00001237u, 0x00001237u,
    0x00000047u, 0x00000047u, 0x00000147u, 0x00000147u, 0x00000247u, 0x00000247u, 0x00001247u, 0x00001247u,
    0x00000347u, 0x00000347u, 0x00001347u, 0x00001347u, 0x00002347u, 0x00002347u, 0x00012347u, 0x00012347u,
    0x00000057u, 0x00000057u, 0x00000157u, 0x00000157u, 0x00000257u, 0x00000257u, 0x00001257u, 0x00001257u,
    0x00000357u, 0x00000357u, 0x00001357u, 0x00001357u, 0x00002357u, 0x00002357u, 0x00012357u, 0x00012357u,
    0x00000457u, 0x00000457u, 0x00001457u, 0x00001457u, 0x00002457u, 0x00002457u, 0x00012457u, 0x00012457u,
    0x00003457u, 0x00003457u, 0x00013457u, 0x00013457u, 0x00023457u, 0x00023457u, 0x00123457u, 0x00123457u,
    0x00000067u, 0x00000067u, 0x00000167u, 0x00000167u, 0x00000267u, 0x00000267u, 0x00001267u, 0x00001267u,
    0x00000367u, 0x00000367u, 0x00001367u, 0x00001367u, 0x00002367u, 0x00002367u, 0x00012367u, 0x00012367u,
    0x00000467u, 0x00000467u, 0x00001467u, 0x00001467u, 0x00002467u, 0x00002467u, 0x00012467u, 0x00012467u,
    0x00003467u, 0x00003467u, 0x00013467u, 0x00013467u, 0x00023467u, 0x00023467u, 0x00123467u, 0x00123467u,
    0x00000567u, 0x00000567u, 0x00001567u, 0x00001567u, 0x00002567u, 0x00002567u, 0x00012567u, 0x00012567u,
    0x00003567u, 0x00003567u, 0x00013567u, 0x00013567u, 0x00023567u, 0x00023567u, 0x00123567u, 0x00123567u,
    0x00004567u, 0x00004567u, 0x00014567u, 0x00014567u, 0x00024567u, 0x00024567u, 0x00124567u, 0x00124567u,
    0x00034567u, 0x00034567u, 0x00134567u, 0x00134567u, 0x00234567u, 0x00234567u, 0x01234567u, 0x01234567u,
};
#endif

/* Pushes the children of mask in descending slot order, so the lowest slot
 * is popped first, and starts loading each: the order of occlusion rays,
 * whose product of crossings is the same in any order up to rounding and
 * whose early end needs any blocking layer, not the nearest (Embree's any-hit
 * traversal does not sort either). Without the sort's insertion loop the push
 * has no data-dependent branch on the AVX paths (a permute by a table), and
 * the lowest slot first met fewer nodes than the highest on grass AO (README). */
static inline int push_any(const bvhw *w, uint32_t *stack, int sp, const bvhw_node *n, int mask)
{
    const int k = __builtin_popcount((unsigned)mask);
    assert(sp + k <= BVHW_STACK); /* and the stack has W words of slack for the 8-word store */
#if TRACEW_ISA >= 2 && W == 8
    const __m256i idx = _mm256_and_si256(_mm256_srlv_epi32(_mm256_set1_epi32((int)push_any_order[mask]),
                                                           _mm256_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28)),
                                         _mm256_set1_epi32(7));
    _mm256_storeu_si256((__m256i *)(stack + sp),
                        _mm256_permutevar8x32_epi32(_mm256_loadu_si256((const __m256i *)n->child), idx));
#else
    for (int j = sp; mask; j++) {
        int i = 31 - __builtin_clz((unsigned)mask);
        mask &= ~(1 << i);
        stack[j] = n->child[i];
    }
#endif
    for (int j = sp; j < sp + k; j++) /* only inner nodes are pushed (subtreew_loop) */
        bvhw_prefetch_node(w, stack[j]);
    return sp + k;
}

/* Bit i set where child slot i holds a leaf (or is empty: an empty slot's
 * box misses every ray, so a hit mask never has it). */
static inline int nodew_leaves(const bvhw_node *n)
{
#if TRACEW_ISA >= 2 && W == 8
    return _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_loadu_si256((const __m256i *)n->child)));
#else
    int m = 0;
    for (int i = 0; i < W; i++)
        m |= (int)(n->child[i] >> 31) << i;
    return m;
#endif
}

/* Starts loading what popping child word c will read: a wide node's two cache
 * lines, or a leaf's first block. */
static inline __attribute__((always_inline)) void bvhw_prefetch(const bvhw *w, uint32_t c)
{
    if (bvhw_is_leaf(c)) {
        const char *p = (const char *)&w->blocks[bvhw_leaf_first(c)];
        __builtin_prefetch(p);
        __builtin_prefetch(p + 64);
        __builtin_prefetch(p + 128);
    } else {
        bvhw_prefetch_node(w, c);
    }
}

/* Starts loading wide node c's planes (its first two cache lines). */
static inline __attribute__((always_inline)) void bvhw_prefetch_node(const bvhw *w, uint32_t c)
{
    const char *p = (const char *)&w->nodes[c];
    __builtin_prefetch(p);
    __builtin_prefetch(p + 64);
}


#endif
