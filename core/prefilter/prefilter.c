/* prefilter.c - node opacities, bottom-up by height, in parallel per height.
 *
 * Below the correlation height h_c a node's texels come from its own triangles:
 * the per-triangle projected-area estimate (DESIGN.md "Working formulas"), or
 * a k x k jittered grid of parallel rays across the node's box, traced against
 * the subtree (method measure, nodes that split a solid, and with method auto
 * the nodes whose pieces' arrangement could move the estimate). Above h_c a
 * node is composed from its two children's stored opacities under the
 * independence assumption, exactly from the areas of their boxes' outlines
 * (compose_node). Work per node is constant above h_c, so the total is linear. */
#include "prefilter.h"

#include <math.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#include <stdlib.h>
#include <string.h>

#include "core/util/clock.h"
#include "core/util/mem.h"
#include "core/util/parallel.h"
#include "core/util/sampling.h"
#include "core/accel/trace.h"
#include "pf_kernels.h"
#include "pf_outline.h"
#include "pf_grad.h"
#include "core/accel/isa.h"

#define CHUNK 64 /* nodes per work item */
_Static_assert(PF_TEXELS == PF_OUTLINE_DIRS, "composition's outlines are along the texel centres");

void pf_default_params(pf_build_params *p)
{
    p->basis = PF_CUBE3;
    p->classify = PF_CLASSIFY_AUTO;
    p->method = PF_METHOD_AUTO;
    p->hc = 2;
    p->samples = 2;
}

static const char *const method_names[] = {"estimate", "measure", "auto"};

int pf_method_from_name(const char *name)
{
    for (int m = 0; m < 3; m++)
        if (!strcmp(name, method_names[m]))
            return m;
    return -1;
}

const char *pf_method_name(int method) { return method >= 0 && method < 3 ? method_names[method] : "estimate"; }

size_t pf_bytes_per_node(int basis)
{
    size_t b = basis == PF_SH6 ? PF_SH6_STRIDE * sizeof(int16_t) : pf_a8_stride(basis);
    return b + 2 * sizeof(uint8_t);
}

size_t pf_bytes(const dp_prefilter *pf)
{
    return (size_t)pf->nnodes * pf_bytes_per_node(pf->params.basis) +
           (pf->stopw ? (size_t)pf->nwide * BVHW_WIDTH * sizeof *pf->stopw : 0);
}

/* One sample direction of a texel, with everything that depends only on it. */
typedef struct pf_dir {
    dp_vec3 w, t, b;  /* direction and the plane basis normal to it */
    dp_vec3 at, ab;   /* |t|, |b|: box half-extent projections are dot(half, at), dot(half, ab) */
    float inv[3];     /* 1 / w for slab tests */
    float cell_u, cell_v; /* its cell of the texel's k x k grid: s % k, s / k (sample s) */
    dp_ray_dir pre;   /* a measurement ray's set-up from w (every line along w shares it) */
    pf_lookup lk;
} pf_dir;

typedef struct pf_ctx {
    pf_dir *dirs;              /* PF_TEXELS x k^2, texel-major */
    float *dw;                 /* their w by component, structure of arrays: x at dw[0], y at
                                * dw[npad], z at dw[2 npad]; zero past PF_TEXELS k^2 */
    int npad;                  /* PF_TEXELS k^2 rounded up to a multiple of 8 */
    int avx2;                  /* the AVX2 loops (pf_kernels.h): the active ISA path is AVX2 or wider */
    bvhw_part *parts;          /* each node's part of the wide tree (measurement rays), or NULL */
    pf_dir centre[PF_TEXELS];  /* each texel's centre direction (composition) */
    pf_outline outline;        /* composition's outline areas along them (pf_outline.h) */
    dp_prefilter *pf;
    const dp_bvh *bvh;
    const float *cov;          /* per leaf-order triangle: mean coverage of its alpha texture, or NULL */
    uint32_t *tri_lo, *tri_hi; /* each subtree's contiguous triangle range */
    uint32_t *patch;           /* flat patch id per triangle (estimate method) */
    uint32_t *order;           /* node indices sorted by height */
    float (*cen)[4];           /* per node: its blocking's weight and centroid in its box's units (pf_node_grad_build) */
    uint32_t level_begin;      /* the current level's first slot in order */
    atomic_uint measured;      /* nodes measured by rays */
    const atomic_int *cancel;
} pf_ctx;

static void node_box(const bvh_node *n, dp_vec3 *lo, dp_vec3 *hi)
{
    *lo = v3(n->bmin[0], n->bmin[1], n->bmin[2]);
    *hi = v3(n->bmax[0], n->bmax[1], n->bmax[2]);
}

/* Stores 27 texel opacities in the node's slot of the chosen basis. */
static void store(dp_prefilter *pf, uint32_t n, const float alpha[PF_TEXELS])
{
    switch (pf->params.basis) {
    case PF_SH6: pf_fit_sh6(alpha, pf->sh + (size_t)n * PF_SH6_STRIDE); break;
    case PF_DC: pf->alpha8[(size_t)n * PF_DC_STRIDE] = pf_fit_dc(alpha); break;
    default: pf_fit_cube3(alpha, pf->alpha8 + (size_t)n * PF_CUBE3_STRIDE); break;
    }
}

/* Per-triangle estimate for all k^2 directions of every texel at once:
 * alpha(w) = 1 - prod_i (1 - a_i min(1, A_i |n_i.w| / A_B(w))) (DESIGN.md). Each
 * triangle's area vector is computed once per node, not once per direction. */
/* T[d] *= 1 - alpha min(1, |area . w_d| inv_area[d]) for every direction d
 * (four at a time on x86-64: the same operations in the same order per lane). */
static void estimate_apply(const pf_ctx *c, dp_vec3 area, float alpha, const float *inv_area, float *T, float *S)
{
    if (c->avx2) {
        pf_estimate_apply_avx2(c->dw, c->npad, area, alpha, inv_area, T, S);
        return;
    }
    const float *wx = c->dw, *wy = c->dw + c->npad, *wz = c->dw + 2 * c->npad;
#if defined(__SSE2__)
    const __m128 ax = _mm_set1_ps(area.x), ay = _mm_set1_ps(area.y), az = _mm_set1_ps(area.z);
    const __m128 al = _mm_set1_ps(alpha), one = _mm_set1_ps(1.0f), sign = _mm_set1_ps(-0.0f);
    for (int d = 0; d < c->npad; d += 4) {
        __m128 dot = _mm_add_ps(_mm_add_ps(_mm_mul_ps(ax, _mm_load_ps(wx + d)), _mm_mul_ps(ay, _mm_load_ps(wy + d))),
                                _mm_mul_ps(az, _mm_load_ps(wz + d)));
        __m128 cov = _mm_mul_ps(_mm_andnot_ps(sign, dot), _mm_load_ps(inv_area + d));
        cov = _mm_mul_ps(al, _mm_min_ps(cov, one)); /* alpha (cov < 1 ? cov : 1) */
        _mm_store_ps(T + d, _mm_mul_ps(_mm_load_ps(T + d), _mm_sub_ps(one, cov)));
        _mm_store_ps(S + d, _mm_add_ps(_mm_load_ps(S + d), cov));
    }
#else
    for (int d = 0; d < c->npad; d++) {
        float cov = fabsf(area.x * wx[d] + area.y * wy[d] + area.z * wz[d]) * inv_area[d];
        cov = alpha * (cov < 1.0f ? cov : 1.0f);
        T[d] *= 1.0f - cov;
        S[d] += cov;
    }
#endif
}

/* Per-triangle estimate for all k^2 directions of every texel at once:
 * alpha(w) = 1 - prod_i (1 - a_i min(1, A_i |n_i.w| / A_B(w))) (DESIGN.md). Each
 * triangle's area vector is computed once per node, not once per direction.
 * Returns how far the arrangement of the node's pieces could move the result:
 * the largest texel difference between the pieces' summed coverage
 * min(1, sum a_i c_i), which disjoint pieces would give, and the product,
 * which independent ones give. Zero for a single piece; small when the pieces
 * cover little of the box; large where overlap decides (stacked or crossed
 * cards), which only rays through the real triangles can tell. */
static float estimate_node(const pf_ctx *c, uint32_t n, float alpha[PF_TEXELS])
{
    const bvh_node *nd = &c->bvh->nodes[n];
    const int kk = c->pf->params.samples * c->pf->params.samples;
    dp_vec3 lo, hi;
    node_box(nd, &lo, &hi);
    dp_vec3 e = v3_sub(hi, lo);
    _Alignas(32) float T[PF_TEXELS * PF_MAX_SAMPLES * PF_MAX_SAMPLES];
    _Alignas(32) float inv_area[PF_TEXELS * PF_MAX_SAMPLES * PF_MAX_SAMPLES];
    _Alignas(32) float S[PF_TEXELS * PF_MAX_SAMPLES * PF_MAX_SAMPLES];
    const float *wx = c->dw, *wy = c->dw + c->npad, *wz = c->dw + 2 * c->npad;
#if defined(__SSE2__)
    const __m128 ex = _mm_set1_ps(e.x), ey = _mm_set1_ps(e.y), ez = _mm_set1_ps(e.z), sign = _mm_set1_ps(-0.0f);
    const __m128 one = _mm_set1_ps(1.0f), zero = _mm_setzero_ps();
    if (c->avx2)
        pf_estimate_setup_avx2(c->dw, c->npad, e, inv_area, T, S);
    else
        for (int d = 0; d < c->npad; d += 4) {
            __m128 awx = _mm_andnot_ps(sign, _mm_load_ps(wx + d)), awy = _mm_andnot_ps(sign, _mm_load_ps(wy + d)),
                   awz = _mm_andnot_ps(sign, _mm_load_ps(wz + d));
            __m128 box_area = _mm_add_ps(_mm_add_ps(_mm_mul_ps(_mm_mul_ps(awx, ey), ez), _mm_mul_ps(_mm_mul_ps(awy, ex), ez)),
                                         _mm_mul_ps(_mm_mul_ps(awz, ex), ey));
            __m128 pos = _mm_cmpgt_ps(box_area, zero);
            /* 1 / 0 is inf in a lane the mask then clears (floating-point exceptions stay masked) */
            _mm_store_ps(inv_area + d, _mm_and_ps(pos, _mm_div_ps(one, box_area)));
            _mm_store_ps(T + d, one);
            _mm_store_ps(S + d, zero);
        }
#else
    for (int d = 0; d < c->npad; d++) {
        dp_vec3 aw = v3_abs(v3(wx[d], wy[d], wz[d]));
        float box_area = aw.x * e.y * e.z + aw.y * e.x * e.z + aw.z * e.x * e.y;
        inv_area[d] = box_area > 0.0f ? 1.0f / box_area : 0.0f;
        T[d] = 1.0f;
        S[d] = 0.0f;
    }
#endif
    /* Triangles of one flat patch (the two halves of a leaf quad) never overlap:
     * their areas add before the independence product, else a quad that fills
     * its box would read as 1 - (1 - a/2)^2 instead of a. */
    enum { MAX_PATCHES = 256 };
    struct {
        uint32_t id;
        float alpha;
        dp_vec3 area;
    } pt[MAX_PATCHES];
    int np = 0;
    const int merge = c->patch != NULL;
    for (uint32_t i = c->tri_lo[n]; i < c->tri_hi[n]; i++) {
        const dp_tri *t = &c->bvh->tris[i];
        /* An alpha-textured card blocks its mean coverage of its area (pf_coverage.c). */
        const float cov = c->cov ? c->cov[i] : 1.0f;
        if (t->alpha == 0.0f || cov == 0.0f)
            continue;
        dp_vec3 av = v3_mul(v3_cross(v3_sub(t->v[1], t->v[0]), v3_sub(t->v[2], t->v[0])), 0.5f * cov);
        /* The pieces of a patch sit next to each other in leaf order: look back a few. */
        int j = np - 1;
        if (merge)
            while (j >= 0 && j >= np - 8 && pt[j].id != c->patch[i])
                j--;
        if (merge && j >= 0 && j >= np - 8) {
            pt[j].area = v3_dot(pt[j].area, av) >= 0.0f ? v3_add(pt[j].area, av) : v3_sub(pt[j].area, av);
            continue;
        }
        if (np == MAX_PATCHES) { /* flush: apply what is gathered */
            for (int q = 0; q < np; q++)
                estimate_apply(c, pt[q].area, pt[q].alpha, inv_area, T, S);
            np = 0;
        }
        pt[np].id = merge ? c->patch[i] : i;
        pt[np].alpha = t->alpha;
        pt[np].area = av;
        np++;
    }
    for (int q = 0; q < np; q++)
        estimate_apply(c, pt[q].area, pt[q].alpha, inv_area, T, S);
    /* Per direction, what it adds to its texel's opacity and summed coverage
     * (0 where the box has no outline: adding 0 leaves a sum's bits as they
     * are, so this equals skipping those directions); then the texels' sums,
     * in double and in direction order. */
    _Alignas(32) float sv[PF_TEXELS * PF_MAX_SAMPLES * PF_MAX_SAMPLES];
    _Alignas(32) float uv[PF_TEXELS * PF_MAX_SAMPLES * PF_MAX_SAMPLES];
#if defined(__SSE2__)
    if (c->avx2)
        pf_estimate_finish_avx2(c->npad, inv_area, T, S, sv, uv);
    else
        for (int d = 0; d < c->npad; d += 4) {
            __m128 pos = _mm_cmpgt_ps(_mm_load_ps(inv_area + d), zero);
            _mm_store_ps(sv + d, _mm_and_ps(pos, _mm_sub_ps(one, _mm_load_ps(T + d))));
            _mm_store_ps(uv + d, _mm_and_ps(pos, _mm_min_ps(_mm_load_ps(S + d), one)));
        }
#else
    for (int d = 0; d < c->npad; d++) {
        sv[d] = inv_area[d] > 0.0f ? 1.0f - T[d] : 0.0f;
        uv[d] = inv_area[d] > 0.0f ? (S[d] < 1.0f ? S[d] : 1.0f) : 0.0f;
    }
#endif
    float gap = 0.0f;
    int tx = 0;
#if defined(__SSE2__)
    if (kk == 4) {
        /* The default 2 x 2, two texels at a time: lane j holds texel tx + j,
         * its four samples summed in double in the scalar loop's order, so the
         * same bits (a sixth of the prefilter's instructions went to these
         * sums one texel at a time). */
        const __m128d quarter = _mm_set1_pd(4.0);
        __m128 g2 = _mm_setzero_ps();
        for (; tx + 2 <= PF_TEXELS; tx += 2) {
            const __m128 sa = _mm_load_ps(sv + tx * 4), sb = _mm_load_ps(sv + tx * 4 + 4);
            const __m128 ua = _mm_load_ps(uv + tx * 4), ub = _mm_load_ps(uv + tx * 4 + 4);
            /* (a0 b0 a1 b1) and (a2 b2 a3 b3) */
            const __m128 s01 = _mm_unpacklo_ps(sa, sb), s23 = _mm_unpackhi_ps(sa, sb);
            const __m128 u01 = _mm_unpacklo_ps(ua, ub), u23 = _mm_unpackhi_ps(ua, ub);
            __m128d s = _mm_add_pd(_mm_cvtps_pd(s01), _mm_cvtps_pd(_mm_movehl_ps(s01, s01)));
            s = _mm_add_pd(_mm_add_pd(s, _mm_cvtps_pd(s23)), _mm_cvtps_pd(_mm_movehl_ps(s23, s23)));
            __m128d u = _mm_add_pd(_mm_cvtps_pd(u01), _mm_cvtps_pd(_mm_movehl_ps(u01, u01)));
            u = _mm_add_pd(_mm_add_pd(u, _mm_cvtps_pd(u23)), _mm_cvtps_pd(_mm_movehl_ps(u23, u23)));
            const __m128 a = _mm_cvtpd_ps(_mm_div_pd(s, quarter));
            const __m128 g = _mm_cvtpd_ps(_mm_div_pd(_mm_sub_pd(u, s), quarter));
            alpha[tx] = _mm_cvtss_f32(a);
            alpha[tx + 1] = _mm_cvtss_f32(_mm_shuffle_ps(a, a, 1));
            /* gap = g > gap ? g : gap, texel by texel in order: max_ps(g, gap) is that per lane,
             * and the lanes' maxima are combined the same way below */
            g2 = _mm_max_ps(g, g2);
        }
        const float g0 = _mm_cvtss_f32(g2), g1 = _mm_cvtss_f32(_mm_shuffle_ps(g2, g2, 1));
        gap = g0 > gap ? g0 : gap;
        gap = g1 > gap ? g1 : gap;
    }
#endif
    for (; tx < PF_TEXELS; tx++) {
        const float *sk = sv + tx * kk, *uk = uv + tx * kk;
        double s, u;
        if (kk == 4) { /* the default 2 x 2: the loop below, unrolled */
            s = (((double)sk[0] + sk[1]) + sk[2]) + sk[3];
            u = (((double)uk[0] + uk[1]) + uk[2]) + uk[3];
        } else {
            s = u = 0.0;
            for (int k = 0; k < kk; k++) {
                s += sk[k];
                u += uk[k];
            }
        }
        alpha[tx] = (float)(s / kk);
        float g = (float)((u - s) / kk);
        gap = g > gap ? g : gap;
    }
    return gap;
}

/* Composition under independence, exactly: a line through the parent crosses
 * child i with probability P_i = A_i / A_p and both with P_12 = A_12 / A_p (areas
 * of the boxes' outlines along w), so
 * alpha_p = P_1 a_1 + P_2 a_2 - P_12 a_1 a_2. No sampling noise, 27 directions. */
static void compose_node(const pf_ctx *c, uint32_t n, float alpha[PF_TEXELS])
{
    const bvh_node *nd = &c->bvh->nodes[n];
    const bvh_node *n1 = &c->bvh->nodes[nd->first], *n2 = n1 + 1;
    const pf_box_d bp = pf_box_d_make(nd->bmin, nd->bmax), b1 = pf_box_d_make(n1->bmin, n1->bmax),
                   b2 = pf_box_d_make(n2->bmin, n2->bmax);
    _Alignas(32) double ap[PF_OUTLINE_LANES], a1[PF_OUTLINE_LANES], a2[PF_OUTLINE_LANES], a12[PF_OUTLINE_LANES];
    (c->avx2 ? pf_outline_areas_avx2 : pf_outline_areas)(&c->outline, &bp, &b1, &b2, ap, a1, a2, a12);
    const int cube3 = c->pf->params.basis == PF_CUBE3;
    const uint8_t *t1 = cube3 ? c->pf->alpha8 + (size_t)nd->first * PF_CUBE3_STRIDE : NULL;
    const uint8_t *t2 = cube3 ? t1 + PF_CUBE3_STRIDE : NULL;
    int tx = 0;
#if defined(__SSE2__)
    if (t1) {
        /* cube3, two texels at a time: the loop below lane by lane (min_pd(a,
         * b) is a < b ? a : b; the clamp by selects, so a NaN stays one; a
         * texel without an outline computed, then masked to 0) */
        const __m128d zero = _mm_setzero_pd(), one = _mm_set1_pd(1.0);
        const __m128 s255 = _mm_set1_ps(1.0f / 255.0f);
        for (; tx + 2 <= PF_TEXELS; tx += 2) {
            const __m128d p = _mm_load_pd(ap + tx), x1 = _mm_load_pd(a1 + tx), x2 = _mm_load_pd(a2 + tx);
            const __m128d o12 = _mm_min_pd(_mm_min_pd(_mm_load_pd(a12 + tx), x1), x2);
            const __m128d o1 = _mm_cvtps_pd(_mm_mul_ps(_mm_set_ps(0.0f, 0.0f, (float)t1[tx + 1], (float)t1[tx]), s255));
            const __m128d o2 = _mm_cvtps_pd(_mm_mul_ps(_mm_set_ps(0.0f, 0.0f, (float)t2[tx + 1], (float)t2[tx]), s255));
            __m128d a = _mm_sub_pd(_mm_add_pd(_mm_mul_pd(x1, o1), _mm_mul_pd(x2, o2)), _mm_mul_pd(_mm_mul_pd(o12, o1), o2));
            a = _mm_div_pd(a, p);
            const __m128d lt = _mm_cmplt_pd(a, zero), gt = _mm_cmpgt_pd(a, one);
            a = _mm_andnot_pd(lt, _mm_or_pd(_mm_and_pd(gt, one), _mm_andnot_pd(gt, a))); /* a < 0 ? 0 : a > 1 ? 1 : a */
            const __m128 f = _mm_cvtpd_ps(_mm_and_pd(_mm_cmpgt_pd(p, zero), a));
            alpha[tx] = _mm_cvtss_f32(f);
            alpha[tx + 1] = _mm_cvtss_f32(_mm_shuffle_ps(f, f, 1));
        }
    }
#endif
    for (; tx < PF_TEXELS; tx++) {
        if (!(ap[tx] > 0.0)) {
            alpha[tx] = 0.0f;
            continue;
        }
        /* the overlap is at most each outline (rounding aside) */
        double o12 = a12[tx] < a1[tx] ? a12[tx] : a1[tx];
        o12 = o12 < a2[tx] ? o12 : a2[tx];
        double o1, o2;
        if (t1) { /* cube3 at a texel's centre is that texel (the lookup's weights are 1 - 6e-8 and 6e-8 there) */
            o1 = (float)t1[tx] * (1.0f / 255.0f);
            o2 = (float)t2[tx] * (1.0f / 255.0f);
        } else {
            const pf_lookup *lk = &c->centre[tx].lk;
            o1 = pf_node_alpha(c->pf, nd->first, lk);
            o2 = pf_node_alpha(c->pf, nd->first + 1, lk);
        }
        double a = (a1[tx] * o1 + a2[tx] * o2 - o12 * o1 * o2) / ap[tx];
        alpha[tx] = (float)(a < 0.0 ? 0.0 : (a > 1.0 ? 1.0 : a));
    }
}

/* Slab test of the line o + s w against a box, with precomputed 1/w. */
static inline int line_box(dp_vec3 o, const float inv[3], const bvh_node *n)
{
    const float oc[3] = {o.x, o.y, o.z};
    float t0 = -INFINITY, t1 = INFINITY;
    for (int i = 0; i < 3; i++) {
        float lo = (n->bmin[i] - oc[i]) * inv[i], hi = (n->bmax[i] - oc[i]) * inv[i];
        if (inv[i] < 0.0f) {
            float t = lo;
            lo = hi;
            hi = t;
        }
        t0 = lo > t0 ? lo : t0;
        t1 = hi < t1 ? hi : t1;
    }
    return t0 <= t1;
}

/* Estimates, measures or composes the 27 texels of node n. The sample directions are the
 * same for every node (precomputed); the ray positions are jittered per node. */
static void prefilter_node(pf_ctx *c, uint32_t n)
{
    dp_prefilter *pf = c->pf;
    const bvh_node *nd = &c->bvh->nodes[n];
    pf_node_grad_build(c->bvh, c->cov, c->cen, pf, n);
    const int k = pf->params.samples, kk = k * k;
    const float fk = (float)k;
    const int must_measure = (pf->flags[n] & PF_FLAG_MEASURE) != 0;
    float alpha[PF_TEXELS];
    if (!(pf->height[n] < pf->params.hc || bvh_is_leaf(nd) || must_measure)) { /* above h_c */
        compose_node(c, n, alpha);
        store(pf, n, alpha);
        return;
    }
    if (pf->params.method != PF_METHOD_MEASURE && !must_measure) {
        float gap = estimate_node(c, n, alpha);
        /* auto: the estimate stands where no arrangement of the pieces could move it by more than PF_AUTO_GAP */
        if (pf->params.method == PF_METHOD_ESTIMATE || !(gap > PF_AUTO_GAP)) {
            store(pf, n, alpha);
            return;
        }
    }
    atomic_fetch_add_explicit(&c->measured, 1u, memory_order_relaxed);
    dp_vec3 lo, hi;
    node_box(nd, &lo, &hi);
    dp_vec3 centre = v3_mul(v3_add(lo, hi), 0.5f), half = v3_mul(v3_sub(hi, lo), 0.5f);
    float reach = v3_len(half) * 1.01f + 1e-30f;
    dp_rng rng = dp_rng_make(0x70726566696c74ull, n, 0);
    for (int tx = 0; tx < PF_TEXELS; tx++) {
        double sum = 0.0;
        int hits = 0;
        /* Lines are placed over the rectangle around the box's outline and those
         * missing the box are dropped; stratified passes repeat until k^2 lines
         * crossed it, so thin boxes are not judged from a line or two (or none,
         * which would read as fully transparent). */
        for (int pass = 0, s = 0; hits < kk && pass < 16; s = s + 1 == kk ? 0 : s + 1, pass += s == 0) {
            const pf_dir *d = &c->dirs[tx * kk + s];
            float et = v3_dot(half, d->at), eb = v3_dot(half, d->ab);
            float pt = et * (2.0f * ((d->cell_u + dp_rng_float(&rng)) / fk) - 1.0f);
            float pb = eb * (2.0f * ((d->cell_v + dp_rng_float(&rng)) / fk) - 1.0f);
            dp_vec3 o = v3_add(centre, v3_add(v3_add(v3_mul(d->t, pt), v3_mul(d->b, pb)), v3_mul(d->w, -reach)));
            if (!line_box(o, d->inv, nd))
                continue; /* outside the box's outline: not a line through the box */
            hits++;
            dp_ray r;
            memset(&r, 0, sizeof r);
            r.o = o;
            r.d = d->w;
            r.tmax = 2.0f * reach;
            r.skip = DP_NO_TRI;
            /* on the wide tree where the node has its part there (every node of a built tree) */
            const bvhw_part *part = c->parts ? &c->parts[n] : NULL;
            float t = part && part->word != BVHW_EMPTY ? dp_tracew_transmittance_part(c->bvh, part->word, part->mask, &r, &d->pre)
                                                       : dp_trace_transmittance_from(c->bvh, n, &r, NULL);
            sum += 1.0 - t;
        }
        alpha[tx] = hits ? (float)(sum / hits) : 0.0f;
    }
    store(pf, n, alpha);
}

/* Prefilters the nodes [begin, end) of the current level's slice of c->order.
 * Returns 1 once the build is cancelled, else 0. */
static int level_run(void *arg, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    pf_ctx *c = arg;
    if (c->cancel && atomic_load(c->cancel))
        return 1;
    for (uint32_t j = begin; j < end; j++)
        prefilter_node(c, c->order[c->level_begin + j]);
    return 0;
}

/* Fills c->dirs with k x k stratified directions inside each texel (fixed for
 * the whole build: the same seed every time) and c->centre with each texel's
 * centre direction. */
static void setup_dirs(pf_ctx *c, int k)
{
    dp_rng rng = dp_rng_make(0x646972ull, 0, 0);
    for (int tx = 0; tx < PF_TEXELS; tx++)
        for (int s = 0; s < k * k; s++) {
            pf_dir *d = &c->dirs[tx * k * k + s];
            d->w = pf_texel_dir(tx, ((float)(s % k) + dp_rng_float(&rng)) / (float)k,
                                ((float)(s / k) + dp_rng_float(&rng)) / (float)k);
            v3_basis(d->w, &d->t, &d->b);
            d->at = v3_abs(d->t);
            d->ab = v3_abs(d->b);
            d->inv[0] = 1.0f / d->w.x;
            d->inv[1] = 1.0f / d->w.y;
            d->inv[2] = 1.0f / d->w.z;
            d->cell_u = (float)(s % k);
            d->cell_v = (float)(s / k);
            dp_ray_dir_prepare(d->w, &d->pre);
            pf_lookup_init(&d->lk, d->w);
        }
    for (int i = 0; i < c->npad; i++) {
        dp_vec3 w = i < PF_TEXELS * k * k ? c->dirs[i].w : v3(0.0f, 0.0f, 0.0f);
        c->dw[i] = w.x;
        c->dw[c->npad + i] = w.y;
        c->dw[2 * c->npad + i] = w.z;
    }
    dp_vec3 w[PF_TEXELS], t[PF_TEXELS], b[PF_TEXELS];
    for (int tx = 0; tx < PF_TEXELS; tx++) {
        pf_dir *d = &c->centre[tx];
        d->w = pf_texel_dir(tx, 0.5f, 0.5f);
        v3_basis(d->w, &d->t, &d->b);
        pf_lookup_init(&d->lk, d->w);
        w[tx] = d->w;
        t[tx] = d->t;
        b[tx] = d->b;
    }
    pf_outline_init(&c->outline, w, t, b);
}

/* Sets every node's height (0 for leaves, capped at 255) and triangle range, counts the nodes of each height and lists them in c->order by height
 * (index order within one): level h is c->order[start[h] .. start[h + 1]). */
static void sort_by_height(const dp_bvh *bvh, dp_prefilter *pf, pf_ctx *c, uint32_t counts[256], uint32_t start[257])
{
    uint32_t nn = bvh->nnodes;
    /* Children have larger indices than parents, so a reverse sweep is bottom-up. */
    for (uint32_t i = nn; i-- > 0;) {
        const bvh_node *nd = &bvh->nodes[i];
        if (bvh_is_leaf(nd) || (nd->count == 0 && nd->first == 0)) { /* leaf, or the empty tree */
            pf->height[i] = 0;
            c->tri_lo[i] = nd->first;
            c->tri_hi[i] = nd->first + nd->count;
        } else {
            uint32_t l = nd->first, r = nd->first + 1;
            int h = 1 + (pf->height[l] > pf->height[r] ? pf->height[l] : pf->height[r]);
            pf->height[i] = (uint8_t)(h > 255 ? 255 : h);
            c->tri_lo[i] = c->tri_lo[l] < c->tri_lo[r] ? c->tri_lo[l] : c->tri_lo[r];
            c->tri_hi[i] = c->tri_hi[l] > c->tri_hi[r] ? c->tri_hi[l] : c->tri_hi[r];
        }
        counts[pf->height[i]]++;
    }
    start[0] = 0;
    for (int h = 0; h < 256; h++)
        start[h + 1] = start[h] + counts[h];
    uint32_t fill[256];
    memcpy(fill, start, sizeof fill);
    for (uint32_t i = 0; i < nn; i++)
        c->order[fill[pf->height[i]]++] = i;
}

/* Fills pf->stopw and pf->root_stop_d2 (prefilter.h) from the flags and
 * bvh's boxes: every node's stop bound, bottom-up, of which the wide tree's
 * children and root are kept. Returns DP_OK or DP_ERR_NOMEM. */
static dp_status pf_stop_bounds(dp_prefilter *pf, const dp_bvh *bvh, dp_error *err)
{
    const bvhw *w = &bvh->wide;
    float *d2 = malloc(((size_t)bvh->nnodes + 1) * sizeof *d2);
    free(pf->stopw);
    pf->stopw = dp_alloc_big(((size_t)w->nnodes + 1) * BVHW_WIDTH * sizeof *pf->stopw);
    if (!d2 || !pf->stopw) {
        free(d2);
        return dp_fail(err, DP_ERR_NOMEM, "prefilter", "out of memory for %u node bounds", bvh->nnodes);
    }
    /* Children have larger indices than parents: a reverse sweep is bottom-up. */
    for (uint32_t i = bvh->nnodes; i-- > 0;) {
        const bvh_node *nd = &bvh->nodes[i];
        float m = (pf->flags[i] & PF_FLAG_OPAQUE) ? INFINITY : bvh_node_d2(nd);
        if (!bvh_is_leaf(nd) && !(nd->count == 0 && nd->first == 0)) { /* not a leaf, not the empty tree */
            float l = d2[nd->first], r = d2[nd->first + 1];
            m = l < m ? l : m;
            m = r < m ? r : m;
        }
        d2[i] = m;
    }
    pf->nwide = w->nnodes;
    for (uint32_t k = 0; k < w->nnodes; k++)
        for (int i = 0; i < BVHW_WIDTH; i++)
            pf->stopw[(size_t)k * BVHW_WIDTH + i] = w->nodes[k].child[i] == BVHW_EMPTY ? INFINITY : d2[w->nodes[k].ref[i]];
    pf->root_stop_d2 = bvh->nnodes > 0 ? d2[w->root_ref] : INFINITY;
    free(d2);
    return DP_OK;
}

dp_status pf_build(dp_prefilter *pf, const dp_bvh *bvh, const pf_build_params *p, int threads,
                   const atomic_int *cancel, dp_error *err)
{
    double t0 = dp_now_seconds();
    memset(pf, 0, sizeof *pf);
    pf->params = *p;
    uint32_t nn = bvh->nnodes;
    pf->nnodes = nn;
    size_t per = pf_a8_stride(p->basis);
    pf_ctx c;
    memset(&c, 0, sizeof c);
    c.pf = pf;
    c.bvh = bvh;
    c.cov = bvh->wide.alpha ? bvh->wide.alpha->mean_cov : NULL;
    c.cancel = cancel;
    if (p->basis == PF_SH6)
        pf->sh = dp_calloc_big((size_t)nn * PF_SH6_STRIDE + 1, sizeof *pf->sh); /* the spare stays 0 */
    else
        pf->alpha8 = dp_alloc_big((size_t)nn * per + 1); /* read at random by prefiltered rays: huge pages */
    pf->flags = dp_calloc_big((size_t)nn + 1, 1);
    pf->height = dp_alloc_big((size_t)nn + 1);
    c.cen = malloc(((size_t)nn + 1) * sizeof *c.cen);
    c.tri_lo = malloc(((size_t)nn + 1) * sizeof *c.tri_lo);
    c.tri_hi = malloc(((size_t)nn + 1) * sizeof *c.tri_hi);
    c.order = malloc(((size_t)nn + 1) * sizeof *c.order);
    c.dirs = malloc((size_t)PF_TEXELS * (size_t)(p->samples * p->samples) * sizeof *c.dirs);
    c.npad = (PF_TEXELS * p->samples * p->samples + 7) & ~7;
    c.dw = aligned_alloc(32, 3 * (size_t)c.npad * sizeof *c.dw);
    c.avx2 = pf_kernels_avx2_built && dp_isa_active() >= DP_ISA_AVX2 && dp_isa_available(DP_ISA_AVX2);
    if (c.dirs && c.dw)
        setup_dirs(&c, p->samples);
    uint32_t counts[256] = {0};
    dp_status st = DP_OK;
    if ((!pf->sh && !pf->alpha8) || !pf->flags || !pf->height || !c.cen || !c.tri_lo || !c.tri_hi ||
        !c.order || !c.dirs || !c.dw) {
        st = dp_fail(err, DP_ERR_NOMEM, "prefilter", "out of memory prefiltering %u nodes", nn);
        goto done;
    }
    uint32_t start[257];
    sort_by_height(bvh, pf, &c, counts, start);
    if (p->method != PF_METHOD_MEASURE && !(c.patch = malloc(((size_t)bvh->ntris + 1) * sizeof *c.patch))) {
        st = dp_fail(err, DP_ERR_NOMEM, "prefilter", "out of memory prefiltering %u nodes", nn);
        goto done;
    }
    if (p->classify == PF_CLASSIFY_AUTO || c.patch) {
        long solid = pf_analyze(bvh, p->classify == PF_CLASSIFY_AUTO ? pf->flags : NULL, c.patch, p->hc, threads);
        if (solid < 0) {
            st = dp_fail(err, DP_ERR_NOMEM, "prefilter", "out of memory classifying %u nodes", nn);
            goto done;
        }
        if (p->classify == PF_CLASSIFY_AUTO)
            pf->solid_components = (uint32_t)solid;
    }
    if (p->classify == PF_CLASSIFY_OPAQUE)
        memset(pf->flags, PF_FLAG_OPAQUE, nn);
    /* Measurement rays cross a node's triangles on the wide tree, several times
     * faster than on the BVH2; without the map (no memory) they take the BVH2. */
    if (bvh->wide.nblocks > 0 && (c.parts = malloc(((size_t)nn + 1) * sizeof *c.parts)) != NULL)
        bvhw_parts(&bvh->wide, nn, c.parts);
    for (int h = 0; h < 256; h++) {
        if (!counts[h])
            continue;
        c.level_begin = start[h];
        dp_parallel_for(threads, counts[h], CHUNK, level_run, &c);
        if (cancel && atomic_load(cancel)) {
            st = dp_fail(err, DP_ERR_CANCELLED, "", "prefilter cancelled");
            goto done;
        }
    }
    pf->measured_nodes = atomic_load(&c.measured);
    for (uint32_t i = 0; i < nn; i++) {
        if (pf->flags[i] & PF_FLAG_OPAQUE)
            pf->opaque_nodes++;
        else
            pf->translucent_nodes++;
    }
    st = pf_stop_bounds(pf, bvh, err);
done:
    free(c.tri_lo);
    free(c.tri_hi);
    free(c.order);
    free(c.cen);
    free(c.dirs);
    free(c.dw);
    free(c.patch);
    free(c.parts);
    if (st != DP_OK) {
        pf_free(pf);
        return st;
    }
    pf->seconds = dp_now_seconds() - t0;
    return DP_OK;
}

void pf_free(dp_prefilter *pf)
{
    free(pf->alpha8);
    free(pf->sh);
    free(pf->flags);
    free(pf->height);
    free(pf->stopw);
    memset(pf, 0, sizeof *pf);
}
