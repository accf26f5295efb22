/* pf_grad.h - each node's gradient, computed while prefiltering (pf_grad.c). */
#ifndef DP_PF_GRAD_H
#define DP_PF_GRAD_H

#include "prefilter.h"

/* Node n's gradient (prefilter.h, PF_GRAD_BYTES) into its record in pf: the
 * weight (area x opacity x mean coverage cov, per leaf-order triangle, or 1
 * where cov is NULL) of its triangles and their centroid in units of its box
 * (0 to 1 per axis) into cen[n], from its triangles at a leaf and from its
 * children's cen (a lower level, done) above; then the int8 offsets of that
 * centroid from the centre. Nodes of one level may run at once. */
void pf_node_grad_build(const dp_bvh *bvh, const float *cov, float (*cen)[4], dp_prefilter *pf, uint32_t n);

#endif
