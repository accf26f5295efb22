/* pf_coverage.h - mean coverage of each alpha-textured triangle over its UV
 * footprint (an exact integral over the texels it covers), the weight the
 * prefilter's estimate gives the triangle's projected area. */
#ifndef DP_PF_COVERAGE_H
#define DP_PF_COVERAGE_H

#include "core/scene/texture.h"
#include "core/util/dp_error.h"

/* Fills a->mean_cov (one per leaf-order record of a->tri; 1 for untextured
 * ones) with up to `threads` threads; a scene without records gets NULL.
 * Returns DP_OK or DP_ERR_NOMEM (then a->mean_cov is NULL). */
dp_status pf_coverage_build(dp_alpha *a, int threads, dp_error *err);

/* The mean coverage of one record t over a's maps (tests). Returns it, or -1 when out of memory. */
float pf_coverage_of_uv(const dp_alpha *a, const dp_tri_uv *t, dp_error *err);

#endif
