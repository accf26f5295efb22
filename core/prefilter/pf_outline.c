/* pf_outline.c - outline areas and overlaps of boxes along the texel
 * directions (pf_outline.h): the per-direction set-up, and the areas, two
 * directions at a time where SSE2 is there and one at a time elsewhere, with
 * the same operations in the same order (max and min as SSE2's maxpd and
 * minpd: x > y ? x : y, x < y ? x : y); the vector loop is
 * pf_outline_body.h's, shared with the AVX2 path. */
#include "pf_outline.h"

#include <math.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

static void setup_dir(pf_outline *o, int l, dp_vec3 w, dp_vec3 t, dp_vec3 b)
{
    /* u_a = (t_a, b_a): where box axis a projects; m_k normal to u_k */
    const double ut[3] = {t.x, t.y, t.z}, ub[3] = {b.x, b.y, b.z};
    double m[3][2], len[3], mu[3][3];
    for (int k = 0; k < 3; k++) {
        m[k][0] = -ub[k];
        m[k][1] = ut[k];
        len[k] = sqrt(m[k][0] * m[k][0] + m[k][1] * m[k][1]);
        for (int a = 0; a < 3; a++)
            mu[k][a] = m[k][0] * ut[a] + m[k][1] * ub[a];
    }
    /* the pair of axes whose normals are least parallel; the third slab only if
     * its axis projects to a direction of its own */
    double best = -1.0;
    int sp = 0, sq = 1;
    for (int p = 0; p < 3; p++)
        for (int q = p + 1; q < 3; q++) {
            double x = fabs(m[p][0] * m[q][1] - m[p][1] * m[q][0]);
            if (x > best) {
                best = x;
                sp = p;
                sq = q;
            }
        }
    int r = 3 - sp - sq;
    double xr_p = fabs(m[r][0] * m[sp][1] - m[r][1] * m[sp][0]);
    double xr_q = fabs(m[r][0] * m[sq][1] - m[r][1] * m[sq][0]);
    int cut = len[r] > 1e-6 && xr_p > 1e-6 * len[r] && xr_q > 1e-6 * len[r];
    const int slot[3] = {sp, sq, r};
    for (int i = 0; i < 3; i++)
        for (int a = 0; a < 3; a++) {
            o->mu[i][a][l] = i < 2 || cut ? mu[slot[i]][a] : 0.0;
            o->g[i][a][l] = fabs(o->mu[i][a][l]);
        }
    o->w[0][l] = fabs((double)w.x);
    o->w[1][l] = fabs((double)w.y);
    o->w[2][l] = fabs((double)w.z);
    /* x = minv (u, v) for u = m_p . x, v = m_q . x */
    double a = m[sp][0], bb = m[sp][1], c = m[sq][0], e = m[sq][1], det = a * e - bb * c;
    double minv[2][2] = {{e / det, -bb / det}, {-c / det, a / det}};
    o->area_uv[l] = 1.0 / fabs(det);
    o->alpha[l] = cut ? m[r][0] * minv[0][0] + m[r][1] * minv[1][0] : 0.0;
    o->beta[l] = cut ? m[r][0] * minv[0][1] + m[r][1] * minv[1][1] : 0.0;
    o->alpha_neg[l] = o->alpha[l] < 0.0 ? o->alpha[l] : 0.0;
    o->beta_neg[l] = o->beta[l] < 0.0 ? o->beta[l] : 0.0;
    o->cut[l] = cut ? 1.0 : 0.0;
}

void pf_outline_init(pf_outline *o, const dp_vec3 w[PF_OUTLINE_DIRS], const dp_vec3 t[PF_OUTLINE_DIRS],
                     const dp_vec3 b[PF_OUTLINE_DIRS])
{
    for (int l = 0; l < PF_OUTLINE_LANES; l++) {
        int i = l < PF_OUTLINE_DIRS ? l : 0;
        setup_dir(o, l, w[i], t[i], b[i]);
    }
}

static inline double max_d(double x, double y) { return x > y ? x : y; }
static inline double min_d(double x, double y) { return x < y ? x : y; }

double pf_trapezoid_cdf(double a, double b, double x)
{
    double y = (a + b) - x;
    if (!(x > 0.0))
        return 0.0;
    if (!(y > 0.0))
        return 1.0;
    if (x < a)
        return (x * x) / ((2.0 * a) * b);
    if (x <= b)
        return (2.0 * x - a) / (2.0 * b);
    return 1.0 - (y * y) / ((2.0 * a) * b);
}

/* One direction (lane l): the scalar form of the loop below. */
static void areas_lane(const pf_outline *o, int l, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                       double *ap, double *a1, double *a2, double *a12)
{
    const double w0 = o->w[0][l], w1 = o->w[1][l], w2 = o->w[2][l];
    *ap = (w0 * p->e12 + w1 * p->e02) + w2 * p->e01;
    *a1 = (w0 * b1->e12 + w1 * b1->e02) + w2 * b1->e01;
    *a2 = (w0 * b2->e12 + w1 * b2->e02) + w2 * b2->e01;
    double lo[3], hi[3];
    for (int i = 0; i < 3; i++) {
        const double m0 = o->mu[i][0][l], m1 = o->mu[i][1][l], m2 = o->mu[i][2][l];
        const double g0 = o->g[i][0][l], g1 = o->g[i][1][l], g2 = o->g[i][2][l];
        double s1 = (b1->c[0] * m0 + b1->c[1] * m1) + b1->c[2] * m2, r1 = (b1->h[0] * g0 + b1->h[1] * g1) + b1->h[2] * g2;
        double s2 = (b2->c[0] * m0 + b2->c[1] * m1) + b2->c[2] * m2, r2 = (b2->h[0] * g0 + b2->h[1] * g1) + b2->h[2] * g2;
        lo[i] = max_d(s1 - r1, s2 - r2);
        hi[i] = min_d(s1 + r1, s2 + r2);
    }
    double du = hi[0] - lo[0], dv = hi[1] - lo[1], d2 = hi[2] - lo[2];
    double area = (du * dv) * o->area_uv[l];
    double least = ((o->alpha[l] * lo[0] + o->beta[l] * lo[1]) + o->alpha_neg[l] * du) + o->beta_neg[l] * dv;
    double wa = fabs(o->alpha[l]) * du, wb = fabs(o->beta[l]) * dv, a = min_d(wa, wb), b = max_d(wa, wb);
    double frac = max_d(pf_trapezoid_cdf(a, b, hi[2] - least) - pf_trapezoid_cdf(a, b, lo[2] - least), 0.0);
    const int cut = o->cut[l] > 0.0;
    double v = cut ? area * frac : area;
    *a12 = du > 0.0 && dv > 0.0 && (!cut || d2 > 0.0) ? v : 0.0;
}

#if defined(__SSE2__)
/* pf_outline_body.h on SSE2's two lanes */
#define VD __m128d
#define VD_LANES 2
#define PF_OUTLINE_AREAS_FN pf_outline_areas
static inline VD vd_load(const double *p) { return _mm_load_pd(p); }
static inline void vd_store(double *p, VD v) { _mm_store_pd(p, v); }
static inline VD vd_set1(double x) { return _mm_set1_pd(x); }
static inline VD vd_zero(void) { return _mm_setzero_pd(); }
static inline VD vd_add(VD a, VD b) { return _mm_add_pd(a, b); }
static inline VD vd_sub(VD a, VD b) { return _mm_sub_pd(a, b); }
static inline VD vd_mul(VD a, VD b) { return _mm_mul_pd(a, b); }
static inline VD vd_div(VD a, VD b) { return _mm_div_pd(a, b); }
static inline VD vd_min(VD a, VD b) { return _mm_min_pd(a, b); }
static inline VD vd_max(VD a, VD b) { return _mm_max_pd(a, b); }
static inline VD vd_and(VD a, VD b) { return _mm_and_pd(a, b); }
static inline VD vd_or(VD a, VD b) { return _mm_or_pd(a, b); }
static inline VD vd_andnot(VD a, VD b) { return _mm_andnot_pd(a, b); }
static inline VD vd_gt(VD a, VD b) { return _mm_cmpgt_pd(a, b); }
static inline VD vd_lt(VD a, VD b) { return _mm_cmplt_pd(a, b); }
static inline VD vd_le(VD a, VD b) { return _mm_cmple_pd(a, b); }
#include "pf_outline_body.h"
#else
void pf_outline_areas(const pf_outline *o, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                      double ap[PF_OUTLINE_LANES], double a1[PF_OUTLINE_LANES], double a2[PF_OUTLINE_LANES],
                      double a12[PF_OUTLINE_LANES])
{
    for (int l = 0; l < PF_OUTLINE_LANES; l++)
        areas_lane(o, l, p, b1, b2, ap + l, a1 + l, a2 + l, a12 + l);
}
#endif

void pf_outline_areas_scalar(const pf_outline *o, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                             double ap[PF_OUTLINE_LANES], double a1[PF_OUTLINE_LANES], double a2[PF_OUTLINE_LANES],
                             double a12[PF_OUTLINE_LANES])
{
    for (int l = 0; l < PF_OUTLINE_LANES; l++)
        areas_lane(o, l, p, b1, b2, ap + l, a1 + l, a2 + l, a12 + l);
}
