/* pf_outline_body.h - pf_outline_areas' vector loop, one body for every width:
 * included by pf_outline.c (SSE2, two directions a lane set) and
 * pf_kernels_avx2.c (AVX2, four), each defining first
 *   VD, VD_LANES                       the vector of doubles and its lanes
 *   vd_load, vd_store, vd_set1, vd_zero
 *   vd_add, vd_sub, vd_mul, vd_div, vd_min, vd_max (maxpd/minpd: x > y ? x : y, x < y ? x : y)
 *   vd_and, vd_or, vd_andnot (~a & b), vd_gt, vd_lt, vd_le (all-ones masks)
 *   PF_OUTLINE_AREAS_FN                the function's name
 * Every lane runs pf_outline.c's scalar areas_lane's operations in its
 * order, so every width gives the same bits. */

static inline VD vd_sel(VD m, VD a, VD b) { return vd_or(vd_and(m, a), vd_andnot(m, b)); }

/* pf_trapezoid_cdf on a vector: every case computed, then chosen in the scalar form's order. */
static inline VD vd_cdf(VD a, VD b, VD x)
{
    const VD zero = vd_zero(), one = vd_set1(1.0), two = vd_set1(2.0);
    VD y = vd_sub(vd_add(a, b), x), two_ab = vd_mul(vd_mul(two, a), b);
    VD q1 = vd_div(vd_mul(x, x), two_ab);
    VD q2 = vd_div(vd_sub(vd_mul(two, x), a), vd_mul(two, b));
    VD q3 = vd_sub(one, vd_div(vd_mul(y, y), two_ab));
    VD r = vd_sel(vd_le(x, b), q2, q3);
    r = vd_sel(vd_lt(x, a), q1, r);
    r = vd_sel(vd_gt(y, zero), r, one);
    return vd_sel(vd_gt(x, zero), r, zero);
}

static inline VD vd_dot3(const double v[3], const double *m0, const double *m1, const double *m2, int l)
{
    return vd_add(vd_add(vd_mul(vd_set1(v[0]), vd_load(m0 + l)), vd_mul(vd_set1(v[1]), vd_load(m1 + l))),
                  vd_mul(vd_set1(v[2]), vd_load(m2 + l)));
}

static inline VD vd_face_area(const pf_outline *o, const pf_box_d *b, int l)
{
    return vd_add(vd_add(vd_mul(vd_load(o->w[0] + l), vd_set1(b->e12)), vd_mul(vd_load(o->w[1] + l), vd_set1(b->e02))),
                  vd_mul(vd_load(o->w[2] + l), vd_set1(b->e01)));
}

void PF_OUTLINE_AREAS_FN(const pf_outline *o, const pf_box_d *p, const pf_box_d *b1, const pf_box_d *b2,
                         double ap[PF_OUTLINE_LANES], double a1[PF_OUTLINE_LANES], double a2[PF_OUTLINE_LANES],
                         double a12[PF_OUTLINE_LANES])
{
    const VD zero = vd_zero(), sign = vd_set1(-0.0);
    for (int l = 0; l < PF_OUTLINE_LANES; l += VD_LANES) {
        vd_store(ap + l, vd_face_area(o, p, l));
        vd_store(a1 + l, vd_face_area(o, b1, l));
        vd_store(a2 + l, vd_face_area(o, b2, l));
        VD lo[3], hi[3];
        for (int i = 0; i < 3; i++) {
            VD s1 = vd_dot3(b1->c, o->mu[i][0], o->mu[i][1], o->mu[i][2], l);
            VD r1 = vd_dot3(b1->h, o->g[i][0], o->g[i][1], o->g[i][2], l);
            VD s2 = vd_dot3(b2->c, o->mu[i][0], o->mu[i][1], o->mu[i][2], l);
            VD r2 = vd_dot3(b2->h, o->g[i][0], o->g[i][1], o->g[i][2], l);
            lo[i] = vd_max(vd_sub(s1, r1), vd_sub(s2, r2));
            hi[i] = vd_min(vd_add(s1, r1), vd_add(s2, r2));
        }
        VD du = vd_sub(hi[0], lo[0]), dv = vd_sub(hi[1], lo[1]), d2 = vd_sub(hi[2], lo[2]);
        VD area = vd_mul(vd_mul(du, dv), vd_load(o->area_uv + l));
        VD al = vd_load(o->alpha + l), be = vd_load(o->beta + l);
        VD least = vd_add(vd_add(vd_add(vd_mul(al, lo[0]), vd_mul(be, lo[1])), vd_mul(vd_load(o->alpha_neg + l), du)),
                          vd_mul(vd_load(o->beta_neg + l), dv));
        VD wa = vd_mul(vd_andnot(sign, al), du), wb = vd_mul(vd_andnot(sign, be), dv);
        VD a = vd_min(wa, wb), b = vd_max(wa, wb);
        VD frac = vd_max(vd_sub(vd_cdf(a, b, vd_sub(hi[2], least)), vd_cdf(a, b, vd_sub(lo[2], least))), zero);
        VD cutv = vd_load(o->cut + l), cut = vd_gt(cutv, zero);
        VD v = vd_sel(cut, vd_mul(area, frac), area);
        VD keep = vd_and(vd_and(vd_gt(du, zero), vd_gt(dv, zero)), vd_or(vd_le(cutv, zero), vd_gt(d2, zero)));
        vd_store(a12 + l, vd_and(keep, v));
    }
}
