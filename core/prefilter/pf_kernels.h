/* pf_kernels.h - the prefilter's widest inner loops on the AVX2 path
 * (pf_kernels_avx2.c, built with -mavx2 on x86-64 and used where isa.c's
 * active path is AVX2 or wider): the per-triangle estimate over every sample
 * direction (prefilter.c's estimate_apply) and the estimate's set-up and
 * finish per node, eight directions at a time, and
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

/* The estimate's set-up for a box of extents e, for d < npad: inv_area[d] =
 * 1 / the box's outline area along w_d (0 where it has none), T[d] = 1,
 * S[d] = 0; and its finish: sv[d] = 1 - T[d], uv[d] = min(S[d], 1) where the
 * box has an outline, else 0 (prefilter.c's estimate_node, its SSE2 loops). */
void pf_estimate_setup_avx2(const float *dw, int npad, dp_vec3 e, float *inv_area, float *T, float *S);
void pf_estimate_finish_avx2(int npad, const float *inv_area, const float *T, const float *S, float *sv, float *uv);

/* pf_outline_areas, four directions at a time (the arrays 32-byte aligned). */
void pf_outline_areas_avx2(const pf_outline *o, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                           double ap[PF_OUTLINE_LANES], double a1[PF_OUTLINE_LANES], double a2[PF_OUTLINE_LANES],
                           double a12[PF_OUTLINE_LANES]);

#endif
