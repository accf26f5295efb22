/* pf_kernels_avx2.c - pf_kernels.h's loops with AVX2 (built with -mavx2 on
 * x86-64, Makefile); the lane operations are those of prefilter.c's
 * estimate_apply and pf_outline.c's pf_outline_areas, written out for
 * 256-bit vectors. */
#include "pf_kernels.h"

#if defined(__AVX2__)
#include <immintrin.h>

const int pf_kernels_avx2_built = 1;

void pf_estimate_apply_avx2(const float *dw, int npad, dp_vec3 area, float alpha, const float *inv_area, float *T,
                            float *S)
{
    const float *wx = dw, *wy = dw + npad, *wz = dw + 2 * npad;
    const __m256 ax = _mm256_set1_ps(area.x), ay = _mm256_set1_ps(area.y), az = _mm256_set1_ps(area.z);
    const __m256 al = _mm256_set1_ps(alpha), one = _mm256_set1_ps(1.0f), sign = _mm256_set1_ps(-0.0f);
    for (int d = 0; d < npad; d += 8) {
        __m256 dot = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(ax, _mm256_load_ps(wx + d)),
                                                 _mm256_mul_ps(ay, _mm256_load_ps(wy + d))),
                                   _mm256_mul_ps(az, _mm256_load_ps(wz + d)));
        __m256 cov = _mm256_mul_ps(_mm256_andnot_ps(sign, dot), _mm256_load_ps(inv_area + d));
        cov = _mm256_mul_ps(al, _mm256_min_ps(cov, one));
        _mm256_store_ps(T + d, _mm256_mul_ps(_mm256_load_ps(T + d), _mm256_sub_ps(one, cov)));
        _mm256_store_ps(S + d, _mm256_add_ps(_mm256_load_ps(S + d), cov));
    }
}

static inline __m256d sel_pd(__m256d m, __m256d a, __m256d b) { return _mm256_blendv_pd(b, a, m); }

/* pf_trapezoid_cdf, four lanes: every case computed, then chosen in its order. */
static inline __m256d cdf_pd(__m256d a, __m256d b, __m256d x)
{
    const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0), two = _mm256_set1_pd(2.0);
    __m256d y = _mm256_sub_pd(_mm256_add_pd(a, b), x), two_ab = _mm256_mul_pd(_mm256_mul_pd(two, a), b);
    __m256d q1 = _mm256_div_pd(_mm256_mul_pd(x, x), two_ab);
    __m256d q2 = _mm256_div_pd(_mm256_sub_pd(_mm256_mul_pd(two, x), a), _mm256_mul_pd(two, b));
    __m256d q3 = _mm256_sub_pd(one, _mm256_div_pd(_mm256_mul_pd(y, y), two_ab));
    __m256d r = sel_pd(_mm256_cmp_pd(x, b, _CMP_LE_OQ), q2, q3);
    r = sel_pd(_mm256_cmp_pd(x, a, _CMP_LT_OQ), q1, r);
    r = sel_pd(_mm256_cmp_pd(y, zero, _CMP_GT_OQ), r, one);
    return sel_pd(_mm256_cmp_pd(x, zero, _CMP_GT_OQ), r, zero);
}

static inline __m256d dot3_pd(const double v[3], const double *m0, const double *m1, const double *m2, int l)
{
    return _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(_mm256_set1_pd(v[0]), _mm256_load_pd(m0 + l)),
                                       _mm256_mul_pd(_mm256_set1_pd(v[1]), _mm256_load_pd(m1 + l))),
                         _mm256_mul_pd(_mm256_set1_pd(v[2]), _mm256_load_pd(m2 + l)));
}

static inline __m256d face_area_pd(const pf_outline *o, const pf_box_d *b, int l)
{
    return _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(_mm256_load_pd(o->w[0] + l), _mm256_set1_pd(b->e12)),
                                       _mm256_mul_pd(_mm256_load_pd(o->w[1] + l), _mm256_set1_pd(b->e02))),
                         _mm256_mul_pd(_mm256_load_pd(o->w[2] + l), _mm256_set1_pd(b->e01)));
}

void pf_outline_areas_avx2(const pf_outline *o, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                           double ap[PF_OUTLINE_LANES], double a1[PF_OUTLINE_LANES], double a2[PF_OUTLINE_LANES],
                           double a12[PF_OUTLINE_LANES])
{
    const __m256d zero = _mm256_setzero_pd(), sign = _mm256_set1_pd(-0.0);
    for (int l = 0; l < PF_OUTLINE_LANES; l += 4) {
        _mm256_store_pd(ap + l, face_area_pd(o, p, l));
        _mm256_store_pd(a1 + l, face_area_pd(o, b1, l));
        _mm256_store_pd(a2 + l, face_area_pd(o, b2, l));
        __m256d lo[3], hi[3];
        for (int i = 0; i < 3; i++) {
            __m256d s1 = dot3_pd(b1->c, o->mu[i][0], o->mu[i][1], o->mu[i][2], l);
            __m256d r1 = dot3_pd(b1->h, o->g[i][0], o->g[i][1], o->g[i][2], l);
            __m256d s2 = dot3_pd(b2->c, o->mu[i][0], o->mu[i][1], o->mu[i][2], l);
            __m256d r2 = dot3_pd(b2->h, o->g[i][0], o->g[i][1], o->g[i][2], l);
            lo[i] = _mm256_max_pd(_mm256_sub_pd(s1, r1), _mm256_sub_pd(s2, r2));
            hi[i] = _mm256_min_pd(_mm256_add_pd(s1, r1), _mm256_add_pd(s2, r2));
        }
        __m256d du = _mm256_sub_pd(hi[0], lo[0]), dv = _mm256_sub_pd(hi[1], lo[1]), d2 = _mm256_sub_pd(hi[2], lo[2]);
        __m256d area = _mm256_mul_pd(_mm256_mul_pd(du, dv), _mm256_load_pd(o->area_uv + l));
        __m256d al = _mm256_load_pd(o->alpha + l), be = _mm256_load_pd(o->beta + l);
        __m256d least = _mm256_add_pd(_mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(al, lo[0]), _mm256_mul_pd(be, lo[1])),
                                                    _mm256_mul_pd(_mm256_load_pd(o->alpha_neg + l), du)),
                                      _mm256_mul_pd(_mm256_load_pd(o->beta_neg + l), dv));
        __m256d wa = _mm256_mul_pd(_mm256_andnot_pd(sign, al), du), wb = _mm256_mul_pd(_mm256_andnot_pd(sign, be), dv);
        __m256d a = _mm256_min_pd(wa, wb), b = _mm256_max_pd(wa, wb);
        __m256d frac = _mm256_max_pd(_mm256_sub_pd(cdf_pd(a, b, _mm256_sub_pd(hi[2], least)),
                                                   cdf_pd(a, b, _mm256_sub_pd(lo[2], least))), zero);
        __m256d cutv = _mm256_load_pd(o->cut + l), cut = _mm256_cmp_pd(cutv, zero, _CMP_GT_OQ);
        __m256d v = sel_pd(cut, _mm256_mul_pd(area, frac), area);
        __m256d keep = _mm256_and_pd(_mm256_and_pd(_mm256_cmp_pd(du, zero, _CMP_GT_OQ), _mm256_cmp_pd(dv, zero, _CMP_GT_OQ)),
                                     _mm256_or_pd(_mm256_cmp_pd(cutv, zero, _CMP_LE_OQ), _mm256_cmp_pd(d2, zero, _CMP_GT_OQ)));
        _mm256_store_pd(a12 + l, _mm256_and_pd(keep, v));
    }
}
#else
/* Not x86-64: prefilter.c never calls these (pf_kernels_avx2_built is 0); they only link. */
const int pf_kernels_avx2_built = 0;

void pf_estimate_apply_avx2(const float *dw, int npad, dp_vec3 area, float alpha, const float *inv_area, float *T,
                            float *S)
{
    (void)dw, (void)npad, (void)area, (void)alpha, (void)inv_area, (void)T, (void)S;
}

void pf_outline_areas_avx2(const pf_outline *o, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                           double ap[PF_OUTLINE_LANES], double a1[PF_OUTLINE_LANES], double a2[PF_OUTLINE_LANES],
                           double a12[PF_OUTLINE_LANES])
{
    pf_outline_areas(o, p, b1, b2, ap, a1, a2, a12);
}
#endif
