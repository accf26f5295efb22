/* test_pf_outline.c - composition's outline areas (core/prefilter/pf_outline.h)
 * against an independent construction: each box's outline as the convex hull
 * of its eight projected corners, the overlap as one hull clipped by the
 * other's edges, areas by the shoelace formula. Also the trapezoid CDF the
 * closed form rests on, and the SSE2 loop against the scalar one, bit for bit. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/prefilter/pf_basis.h"
#include "core/prefilter/pf_outline.h"
#include "core/util/sampling.h"
#include "test.h"

typedef struct pt2 {
    double x, y;
} pt2;

static double cross2(pt2 o, pt2 a, pt2 b) { return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x); }

static int pt_less(const void *pa, const void *pb)
{
    const pt2 *a = pa, *b = pb;
    return a->x < b->x ? -1 : a->x > b->x ? 1 : (a->y < b->y ? -1 : a->y > b->y);
}

/* Counter-clockwise convex hull of n points (monotone chain); returns its size. */
static int hull(pt2 *p, int n, pt2 *h)
{
    qsort(p, (size_t)n, sizeof *p, pt_less);
    int k = 0;
    for (int i = 0; i < n; i++) {
        while (k >= 2 && cross2(h[k - 2], h[k - 1], p[i]) <= 0.0)
            k--;
        h[k++] = p[i];
    }
    for (int i = n - 2, lo = k + 1; i >= 0; i--) {
        while (k >= lo && cross2(h[k - 2], h[k - 1], p[i]) <= 0.0)
            k--;
        h[k++] = p[i];
    }
    return k > 1 ? k - 1 : k;
}

static double poly_area(const pt2 *p, int n)
{
    double a = 0.0;
    for (int i = 0; i < n; i++) {
        int j = (i + 1) % n;
        a += p[i].x * p[j].y - p[j].x * p[i].y;
    }
    return 0.5 * fabs(a);
}

/* The outline of box [lo, hi] along w (plane basis t, b): its hull. */
static int outline(const double lo[3], const double hi[3], dp_vec3 t, dp_vec3 b, pt2 *h)
{
    pt2 c[8];
    for (int i = 0; i < 8; i++) {
        double x = i & 1 ? hi[0] : lo[0], y = i & 2 ? hi[1] : lo[1], z = i & 4 ? hi[2] : lo[2];
        c[i].x = x * t.x + y * t.y + z * t.z;
        c[i].y = x * b.x + y * b.y + z * b.z;
    }
    return hull(c, 8, h);
}

/* Area of the intersection of two convex counter-clockwise polygons (Sutherland-Hodgman). */
static double overlap(const pt2 *a, int na, const pt2 *b, int nb)
{
    pt2 cur[64], nxt[64];
    int n = na;
    memcpy(cur, a, sizeof(pt2) * (size_t)na);
    for (int e = 0; e < nb && n > 0; e++) {
        pt2 p = b[e], q = b[(e + 1) % nb];
        int m = 0;
        for (int i = 0; i < n; i++) {
            pt2 s = cur[i], f = cur[(i + 1) % n];
            double ds = cross2(p, q, s), df = cross2(p, q, f);
            if (ds >= 0.0)
                nxt[m++] = s;
            if ((ds >= 0.0) != (df >= 0.0)) {
                double k = ds / (ds - df);
                nxt[m++] = (pt2){s.x + k * (f.x - s.x), s.y + k * (f.y - s.y)};
            }
        }
        n = m;
        memcpy(cur, nxt, sizeof(pt2) * (size_t)n);
    }
    return n >= 3 ? poly_area(cur, n) : 0.0;
}

/* A random box: centre within `spread` of `at`, extents up to `size`; one axis flat with probability 1/8. */
static void random_box(dp_rng *r, const double at[3], double spread, double size, float lo[3], float hi[3])
{
    int flat = dp_rng_float(r) < 0.125f ? (int)(dp_rng_float(r) * 3.0f) % 3 : -1;
    for (int a = 0; a < 3; a++) {
        double c = at[a] + spread * (2.0 * dp_rng_float(r) - 1.0), e = a == flat ? 0.0 : size * dp_rng_float(r);
        lo[a] = (float)(c - 0.5 * e);
        hi[a] = (float)(c + 0.5 * e);
        if (hi[a] < lo[a])
            hi[a] = lo[a];
    }
}

/* Directions: the 27 texel centres, or random ones (with axis-aligned and face-diagonal ones mixed in). */
static void directions(int texels, dp_rng *r, dp_vec3 *w, dp_vec3 *t, dp_vec3 *b)
{
    for (int i = 0; i < PF_OUTLINE_DIRS; i++) {
        if (texels)
            w[i] = pf_texel_dir(i, 0.5f, 0.5f);
        else if (i < 3)
            w[i] = v3(i == 0, i == 1, i == 2);
        else if (i < 6)
            w[i] = v3_norm(v3(i != 3, i != 4, i != 5));
        else
            w[i] = v3_norm(v3(2.0f * dp_rng_float(r) - 1.0f, 2.0f * dp_rng_float(r) - 1.0f, 2.0f * dp_rng_float(r) - 1.0f));
        v3_basis(w[i], &t[i], &b[i]);
    }
}

TEST(outline_overlaps_match_clipped_hulls_for_random_boxes_and_directions)
{
    dp_rng r = dp_rng_make(0x6f75746c, 1, 0);
    double worst = 0.0, worst_area = 0.0;
    int cases = 0, separated = 0, cut = 0;
    for (int set = 0; set < 12; set++) {
        dp_vec3 w[PF_OUTLINE_DIRS], t[PF_OUTLINE_DIRS], b[PF_OUTLINE_DIRS];
        directions(set == 0, &r, w, t, b);
        pf_outline o;
        pf_outline_init(&o, w, t, b);
        for (int l = 0; l < PF_OUTLINE_DIRS; l++)
            cut += o.cut[l] > 0.0;
        for (int k = 0; k < 400; k++) {
            /* near the origin and far from it; boxes of similar and of very different sizes */
            const double far = k % 4 == 3 ? 1000.0 : 0.0, at[3] = {far, -0.5 * far, 0.25 * far};
            double s1 = k % 3 == 0 ? 1e-3 : 1.0, s2 = k % 5 == 0 ? 1e-3 : 1.0;
            float lo1[3], hi1[3], lo2[3], hi2[3];
            random_box(&r, at, 0.5, s1, lo1, hi1);
            random_box(&r, at, 0.5 * (k % 2 ? 1.0 : 1e-3), s2, lo2, hi2);
            float lp[3], hp[3];
            for (int a = 0; a < 3; a++) {
                lp[a] = fminf(lo1[a], lo2[a]);
                hp[a] = fmaxf(hi1[a], hi2[a]);
            }
            pf_box_d bp = pf_box_d_make(lp, hp), b1 = pf_box_d_make(lo1, hi1), b2 = pf_box_d_make(lo2, hi2);
            _Alignas(16) double ap[PF_OUTLINE_LANES], a1[PF_OUTLINE_LANES], a2[PF_OUTLINE_LANES], a12[PF_OUTLINE_LANES];
            pf_outline_areas(&o, &bp, &b1, &b2, ap, a1, a2, a12);
            for (int l = 0; l < PF_OUTLINE_DIRS; l++) {
                double dl1[3], dh1[3], dl2[3], dh2[3], dlp[3], dhp[3];
                for (int a = 0; a < 3; a++) {
                    dl1[a] = lo1[a], dh1[a] = hi1[a], dl2[a] = lo2[a], dh2[a] = hi2[a];
                    dlp[a] = lp[a], dhp[a] = hp[a];
                }
                pt2 h1[16], h2[16], hp2[16];
                int n1 = outline(dl1, dh1, t[l], b[l], h1), n2 = outline(dl2, dh2, t[l], b[l], h2);
                int np = outline(dlp, dhp, t[l], b[l], hp2);
                double want = n1 >= 3 && n2 >= 3 ? overlap(h1, n1, h2, n2) : 0.0;
                double wp = np >= 3 ? poly_area(hp2, np) : 0.0;
                double w1 = n1 >= 3 ? poly_area(h1, n1) : 0.0, w2 = n2 >= 3 ? poly_area(h2, n2) : 0.0;
                /* Relative to the parent's outline, as composition divides by it. A third
                 * axis that projects within 1e-6 of another's direction adds no slab of its
                 * own (pf_outline_init), which leaves out an edge at most 1e-6 of the
                 * outline's size; and the hulls' corners far from the origin carry the
                 * coordinates' rounding (1e3 x 1e-16). */
                double faces = bp.e12 + bp.e02 + bp.e01, scale = wp > 0.0 ? wp : 1.0, tol = 1e-6 + (far > 0.0 ? 1e-6 : 0.0) * (1e-3 / sqrt(scale));
                double err = fabs(a12[l] - want) / scale;
                CHECK_MSG(err <= tol, "set %d case %d dir %d: overlap %.12g, clipped hulls %.12g (parent %.6g)", set,
                          k, l, a12[l], want, wp);
                /* An outline's area comes from w, the hull from the float basis t, b: they
                 * are orthonormal to a float's precision, so the two agree to about 1e-7
                 * of the box's faces (more of a grazing outline's own area). */
                CHECK_MSG(fabs(ap[l] - wp) <= 1e-6 * faces, "outline area %.12g, hull %.12g", ap[l], wp);
                CHECK_MSG(fabs(a1[l] - w1) <= 1e-6 * faces && fabs(a2[l] - w2) <= 1e-6 * faces,
                          "children's outline areas %.12g %.12g, hulls %.12g %.12g", a1[l], a2[l], w1, w2);
                CHECK(a12[l] >= 0.0);
                worst = err > worst ? err : worst;
                if (far == 0.0)
                    worst_area = err > worst_area ? err : worst_area;
                separated += want == 0.0 && a12[l] == 0.0;
                cases++;
            }
        }
    }
    printf("    %d overlaps (%d separated, %d of the directions with a third edge), worst error %.3g of the parent's"
           " outline (%.3g near the origin)\n", cases, separated, cut, worst, worst_area);
    CHECK(separated > cases / 20 && cases - separated > cases / 20); /* both kinds of case were met */
    CHECK(cut > 11 * PF_OUTLINE_DIRS / 2);
}

/* The SSE2 loop and the scalar one run the same operations in the same order. */
TEST(outline_areas_are_the_same_bits_two_directions_at_a_time_and_one_at_a_time)
{
    dp_rng r = dp_rng_make(0x6f75746c, 2, 0);
    int cases = 0;
    for (int set = 0; set < 4; set++) {
        dp_vec3 w[PF_OUTLINE_DIRS], t[PF_OUTLINE_DIRS], b[PF_OUTLINE_DIRS];
        directions(set == 0, &r, w, t, b);
        pf_outline o;
        pf_outline_init(&o, w, t, b);
        for (int k = 0; k < 2000; k++) {
            const double at[3] = {k % 7 == 0 ? 300.0 : 0.0, 0.0, 0.0};
            float lo1[3], hi1[3], lo2[3], hi2[3];
            random_box(&r, at, 0.5, k % 3 ? 1.0 : 1e-4, lo1, hi1);
            random_box(&r, at, 0.5, 1.0, lo2, hi2);
            pf_box_d b1 = pf_box_d_make(lo1, hi1), b2 = pf_box_d_make(lo2, hi2);
            _Alignas(16) double v[4][PF_OUTLINE_LANES], s[4][PF_OUTLINE_LANES];
            pf_outline_areas(&o, &b1, &b1, &b2, v[0], v[1], v[2], v[3]);
            pf_outline_areas_scalar(&o, &b1, &b1, &b2, s[0], s[1], s[2], s[3]);
            CHECK_MSG(memcmp(v, s, sizeof v) == 0, "set %d case %d: the two loops differ", set, k);
            cases++;
        }
    }
    CHECK(cases == 8000);
}

/* P(A + B <= x), A ~ U[0, a], B ~ U[0, b]: against a midpoint sum of the
 * convolution, its symmetry F(a + b - x) = 1 - F(x), its median (a + b) / 2,
 * continuity where the pieces meet, and the degenerate widths. */
TEST(trapezoid_cdf_is_the_distribution_of_a_sum_of_two_uniforms)
{
    const double widths[][2] = {{1.0, 1.0}, {0.25, 1.0}, {1e-6, 2.0}, {3.0, 3.5}};
    for (int c = 0; c < 4; c++) {
        double a = widths[c][0], b = widths[c][1];
        for (int i = -2; i <= 42; i++) {
            double x = (a + b) * i / 40.0;
            /* P(A + B <= x) = E_A[clamp((x - A) / b, 0, 1)], a 4000-point midpoint sum over A */
            double num = 0.0;
            for (int k = 0; k < 4000; k++) {
                double y = (x - a * (k + 0.5) / 4000.0) / b;
                num += y < 0.0 ? 0.0 : (y > 1.0 ? 1.0 : y);
            }
            num /= 4000.0;
            double f = pf_trapezoid_cdf(a, b, x);
            CHECK_MSG(fabs(f - num) < 1e-6, "a %g b %g x %g: %.9g, integral %.9g", a, b, x, f, num);
            CHECK_NEAR(pf_trapezoid_cdf(a, b, (a + b) - x), 1.0 - f, 1e-12);
        }
        CHECK_NEAR(pf_trapezoid_cdf(a, b, 0.5 * (a + b)), 0.5, 1e-12);
        CHECK_NEAR(pf_trapezoid_cdf(a, b, a * (1.0 - 1e-12)), pf_trapezoid_cdf(a, b, a * (1.0 + 1e-12)), 1e-9);
        CHECK_NEAR(pf_trapezoid_cdf(a, b, b * (1.0 - 1e-12)), pf_trapezoid_cdf(a, b, b * (1.0 + 1e-12)), 1e-9);
    }
    /* one width 0: uniform on [0, b]; both 0: a step at 0 */
    CHECK_NEAR(pf_trapezoid_cdf(0.0, 2.0, 0.5), 0.25, 1e-15);
    CHECK(pf_trapezoid_cdf(0.0, 0.0, 1e-300) == 1.0 && pf_trapezoid_cdf(0.0, 0.0, 0.0) == 0.0);
    CHECK(pf_trapezoid_cdf(1.0, 1.0, NAN) == 0.0);
}
