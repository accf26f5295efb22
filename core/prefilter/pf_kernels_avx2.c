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

void pf_estimate_setup_avx2(const float *dw, int npad, dp_vec3 e, float *inv_area, float *T, float *S)
{
    const float *wx = dw, *wy = dw + npad, *wz = dw + 2 * npad;
    const __m256 ex = _mm256_set1_ps(e.x), ey = _mm256_set1_ps(e.y), ez = _mm256_set1_ps(e.z);
    const __m256 sign = _mm256_set1_ps(-0.0f), one = _mm256_set1_ps(1.0f), zero = _mm256_setzero_ps();
    for (int d = 0; d < npad; d += 8) {
        __m256 awx = _mm256_andnot_ps(sign, _mm256_load_ps(wx + d)), awy = _mm256_andnot_ps(sign, _mm256_load_ps(wy + d)),
               awz = _mm256_andnot_ps(sign, _mm256_load_ps(wz + d));
        __m256 box_area = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(awx, ey), ez),
                                                      _mm256_mul_ps(_mm256_mul_ps(awy, ex), ez)),
                                        _mm256_mul_ps(_mm256_mul_ps(awz, ex), ey));
        __m256 pos = _mm256_cmp_ps(box_area, zero, _CMP_GT_OQ);
        _mm256_store_ps(inv_area + d, _mm256_and_ps(pos, _mm256_div_ps(one, box_area)));
        _mm256_store_ps(T + d, one);
        _mm256_store_ps(S + d, zero);
    }
}

void pf_estimate_finish_avx2(int npad, const float *inv_area, const float *T, const float *S, float *sv, float *uv)
{
    const __m256 one = _mm256_set1_ps(1.0f), zero = _mm256_setzero_ps();
    for (int d = 0; d < npad; d += 8) {
        __m256 pos = _mm256_cmp_ps(_mm256_load_ps(inv_area + d), zero, _CMP_GT_OQ);
        _mm256_store_ps(sv + d, _mm256_and_ps(pos, _mm256_sub_ps(one, _mm256_load_ps(T + d))));
        _mm256_store_ps(uv + d, _mm256_and_ps(pos, _mm256_min_ps(_mm256_load_ps(S + d), one)));
    }
}

/* pf_outline_body.h on AVX2's four lanes (pf_outline.c's SSE2 loop is the same body) */
#define VD __m256d
#define VD_LANES 4
#define PF_OUTLINE_AREAS_FN pf_outline_areas_avx2
static inline VD vd_load(const double *p) { return _mm256_load_pd(p); }
static inline void vd_store(double *p, VD v) { _mm256_store_pd(p, v); }
static inline VD vd_set1(double x) { return _mm256_set1_pd(x); }
static inline VD vd_zero(void) { return _mm256_setzero_pd(); }
static inline VD vd_add(VD a, VD b) { return _mm256_add_pd(a, b); }
static inline VD vd_sub(VD a, VD b) { return _mm256_sub_pd(a, b); }
static inline VD vd_mul(VD a, VD b) { return _mm256_mul_pd(a, b); }
static inline VD vd_div(VD a, VD b) { return _mm256_div_pd(a, b); }
static inline VD vd_min(VD a, VD b) { return _mm256_min_pd(a, b); }
static inline VD vd_max(VD a, VD b) { return _mm256_max_pd(a, b); }
static inline VD vd_and(VD a, VD b) { return _mm256_and_pd(a, b); }
static inline VD vd_or(VD a, VD b) { return _mm256_or_pd(a, b); }
static inline VD vd_andnot(VD a, VD b) { return _mm256_andnot_pd(a, b); }
static inline VD vd_gt(VD a, VD b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
static inline VD vd_lt(VD a, VD b) { return _mm256_cmp_pd(a, b, _CMP_LT_OQ); }
static inline VD vd_le(VD a, VD b) { return _mm256_cmp_pd(a, b, _CMP_LE_OQ); }
#include "pf_outline_body.h"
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

void pf_estimate_setup_avx2(const float *dw, int npad, dp_vec3 e, float *inv_area, float *T, float *S)
{
    (void)dw, (void)npad, (void)e, (void)inv_area, (void)T, (void)S;
}

void pf_estimate_finish_avx2(int npad, const float *inv_area, const float *T, const float *S, float *sv, float *uv)
{
    (void)npad, (void)inv_area, (void)T, (void)S, (void)sv, (void)uv;
}
#endif
