/* pf_outline.h - the outlines of boxes seen along the 27 texel directions, as
 * composition reads them (prefilter.c, compose_node): each box's outline
 * area, and the area of the overlap of two boxes' outlines, in closed form,
 * for every direction at once.
 *
 * Seen along unit w, a box's outline is the zonogon of its three projected
 * axes u_a in the plane (t, b) normal to w: the intersection of three slabs
 * |m_k . (x - c)| <= sum_a h_a |m_k . u_a|, m_k normal to u_k. Two boxes'
 * outlines share their edge directions, so their overlap is the intersection
 * of three slabs too (each the overlap of the two boxes' slabs): the
 * parallelogram P of two of them, cut by the third. On P, in the coordinates
 * u = m_p . x and v = m_q . x, the third slab's function m_r . x is
 * alpha u + beta v, so the share of P that the third slab keeps is what a sum
 * of two uniform variables (widths |alpha| du and |beta| dv) gives to an
 * interval: a difference of the trapezoid distribution's CDF, piecewise
 * quadratic. No polygon is clipped, and no branch depends on the boxes, so
 * the directions go two at a time (SSE2) with the same operations in the same
 * order as the scalar loop: the same bits either way. */
#ifndef DP_PF_OUTLINE_H
#define DP_PF_OUTLINE_H

#include "core/util/vec.h"

#define PF_OUTLINE_DIRS 27
#define PF_OUTLINE_LANES 28 /* rounded up to pairs; the last lane is a copy of direction 0 */

/* A box in double precision, as composition reads it (once per node). */
typedef struct pf_box_d {
    double c[3], h[3];    /* centre, half extent */
    double e12, e02, e01; /* products of extents: its faces' areas */
} pf_box_d;

static inline pf_box_d pf_box_d_make(const float lo[3], const float hi[3])
{
    pf_box_d b;
    double e[3];
    for (int a = 0; a < 3; a++) {
        b.c[a] = 0.5 * ((double)lo[a] + hi[a]);
        b.h[a] = 0.5 * ((double)hi[a] - lo[a]);
        e[a] = (double)hi[a] - lo[a];
    }
    b.e12 = e[1] * e[2];
    b.e02 = e[0] * e[2];
    b.e01 = e[0] * e[1];
    return b;
}

/* What the areas need of each direction, by lane (pf_outline_init). */
typedef struct pf_outline {
    _Alignas(32) double mu[3][3][PF_OUTLINE_LANES]; /* (aligned: vector loads) slab slot i (0, 1: the pair spanning the plane; 2: the third), axis a: m_k . u_a */
    double g[3][3][PF_OUTLINE_LANES];  /* |m_k . u_a| */
    double w[3][PF_OUTLINE_LANES];     /* |w| by component: an outline's area is its faces' areas weighted by these */
    double area_uv[PF_OUTLINE_LANES];  /* area of x per unit of u v: 1 / |det(m_p; m_q)| */
    double alpha[PF_OUTLINE_LANES], beta[PF_OUTLINE_LANES]; /* m_r . x = alpha u + beta v (0 without a third slab) */
    double alpha_neg[PF_OUTLINE_LANES], beta_neg[PF_OUTLINE_LANES]; /* min(alpha, 0), min(beta, 0) */
    double cut[PF_OUTLINE_LANES];      /* 1 where the third axis projects to an edge direction of its own, else 0 */
} pf_outline;

/* For the directions w[i] with plane bases t[i], b[i] (unit, orthogonal). */
void pf_outline_init(pf_outline *o, const dp_vec3 w[PF_OUTLINE_DIRS], const dp_vec3 t[PF_OUTLINE_DIRS],
                     const dp_vec3 b[PF_OUTLINE_DIRS]);

/* Per direction: the outline areas of boxes p, b1, b2 and the area of the
 * overlap of b1's and b2's outlines (0 where one slab pair is apart: exact
 * separation). Lanes past PF_OUTLINE_DIRS are filled too. */
void pf_outline_areas(const pf_outline *o, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                      double ap[PF_OUTLINE_LANES], double a1[PF_OUTLINE_LANES], double a2[PF_OUTLINE_LANES],
                      double a12[PF_OUTLINE_LANES]);

/* The same, one direction at a time (what a build without SSE2 runs; the
 * tests hold the two to the same bits). */
void pf_outline_areas_scalar(const pf_outline *o, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                             double ap[PF_OUTLINE_LANES], double a1[PF_OUTLINE_LANES], double a2[PF_OUTLINE_LANES],
                             double a12[PF_OUTLINE_LANES]);

/* P(X <= x) for X the sum of two uniform variables on [0, a] and [0, b]
 * (0 <= a <= b): the trapezoid distribution's CDF. Exposed for the tests. */
double pf_trapezoid_cdf(double a, double b, double x);

#endif
