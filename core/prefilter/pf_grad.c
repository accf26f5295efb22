/* pf_grad.c - each node's gradient (prefilter.h, PF_GRAD_BYTES): where in its
 * box its triangles block, for the gradient stop rule (pf_grad_weight). */
#include "pf_grad.h"

#include <math.h>

static inline float v3_at(dp_vec3 v, int k) { return k == 0 ? v.x : k == 1 ? v.y : v.z; }

void pf_node_grad_build(const dp_bvh *bvh, const float *cov, float (*cen)[4], dp_prefilter *pf, uint32_t n)
{
    const bvh_node *nd = &bvh->nodes[n];
    double w = 0.0, m[3] = {0.0, 0.0, 0.0}; /* moments about the box's low corner */
    if (bvh_is_leaf(nd)) {
        for (uint32_t i = nd->first; i < nd->first + nd->count; i++) {
            const dp_tri *t = &bvh->tris[i];
            const dp_vec3 cr = v3_cross(v3_sub(t->v[1], t->v[0]), v3_sub(t->v[2], t->v[0]));
            const double a = 0.5 * (double)v3_len(cr) * t->alpha * (cov ? cov[i] : 1.0f);
            w += a;
            for (int k = 0; k < 3; k++)
                m[k] += a * (((double)v3_at(t->v[0], k) + v3_at(t->v[1], k) + v3_at(t->v[2], k)) / 3.0 - nd->bmin[k]);
        }
    } else {
        for (uint32_t ch = nd->first; ch < nd->first + 2; ch++) {
            const bvh_node *cn = &bvh->nodes[ch];
            const double cw = cen[ch][0];
            w += cw;
            for (int k = 0; k < 3; k++)
                m[k] += cw * ((double)cn->bmin[k] - nd->bmin[k] +
                              (double)cen[ch][1 + k] * ((double)cn->bmax[k] - cn->bmin[k]));
        }
    }
    double u[3], sum = 0.0;
    cen[n][0] = (float)w;
    for (int k = 0; k < 3; k++) {
        const double e = (double)nd->bmax[k] - nd->bmin[k];
        double cu = w > 0.0 && e > 0.0 ? m[k] / (w * e) : 0.5;
        cu = cu < 0.0 ? 0.0 : (cu > 1.0 ? 1.0 : cu);
        cen[n][1 + k] = (float)cu;
        u[k] = (cu - 0.5) * 6.0; /* the offset in units of e / 6 */
        sum += fabs(u[k]);
    }
    const double scale = sum > 1.0 ? 1.0 / sum : 1.0;
    int8_t *g = pf_node_grad(pf, n);
    for (int k = 0; k < 3; k++)
        g[k] = (int8_t)lrint(u[k] * scale * PF_GRAD_SCALE);
}
