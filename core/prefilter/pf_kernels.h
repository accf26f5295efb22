/* pf_kernels.h - the prefilter's two widest inner loops on the AVX2 path
 * (pf_kernels_avx2.c, built with -mavx2 on x86-64 and used where isa.c's
 * active path is AVX2 or wider): the per-triangle estimate over every sample
 * direction (prefilter.c's estimate_apply), eight directions at a time, and
 * composition's outline areas (pf_outline.c), four at a time. Each runs the
 * same operations per lane in the same order as the SSE2 and scalar loops (no
 * fused multiply-add: -mavx2 alone), so node opacities have the same bits on
 * every path (tests/unit/test_isa.c). */
#ifndef DP_PF_KERNELS_H
#define DP_PF_KERNELS_H

#include "core/util/vec.h"
#include "pf_outline.h"

extern const int pf_kernels_avx2_built;

/* T[d] *= 1 - alpha min(1, |area . w_d| inv_area[d]), S[d] += that coverage, for
 * d < npad (a multiple of 8; dw: x, y, z rows of npad each; all 32-byte aligned). */
void pf_estimate_apply_avx2(const float *dw, int npad, dp_vec3 area, float alpha, const float *inv_area, float *T,
                            float *S);

/* pf_outline_areas, four directions at a time (the arrays 32-byte aligned). */
void pf_outline_areas_avx2(const pf_outline *o, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                           double ap[PF_OUTLINE_LANES], double a1[PF_OUTLINE_LANES], double a2[PF_OUTLINE_LANES],
                           double a12[PF_OUTLINE_LANES]);

#endif
