/* test_pf_gradient.c - the gradient rule (prefilter.h, PF_TRANSMIT_GRADIENT):
 * the weight is the linear density at the chord's midpoint, it keeps a node's
 * mean, it is the chord rule where a node has no gradient, it stays in [0, 1]
 * for any bytes, and the prefilter's gradients are the centroids of each
 * subtree's blocking, composed bottom-up. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/prefilter/prefilter.h"
#include "core/util/sampling.h"
#include "helpers.h"
#include "test.h"

static const float ORIGIN[3] = {0, 0, 0}, CUBE[3] = {1, 1, 1};

TEST(gradient_weight_is_the_linear_density_at_the_chord_midpoint)
{
    /* u_x = 1: rho = rho0 (1 + (2x - 1)) = 2 rho0 x over the unit cube. */
    const int8_t gx[PF_GRAD_BYTES] = {127, 0, 0};
    const dp_vec3 up = v3(0, 1, 0);
    /* along y at x = 0.75 (midpoint y = 0.5): 1.5; at x = 0.25: 0.5; at the face x = 0: 0 */
    CHECK_NEAR(pf_grad_weight(gx, ORIGIN, CUBE, v3(0.75f, -1, 0.5f), up, 1.0f, 2.0f), 1.5, 1e-6);
    CHECK_NEAR(pf_grad_weight(gx, ORIGIN, CUBE, v3(0.25f, -1, 0.5f), up, 1.0f, 2.0f), 0.5, 1e-6);
    CHECK(pf_grad_weight(gx, ORIGIN, CUBE, v3(0.0f, -1, 0.5f), up, 1.0f, 2.0f) == 0.0f);
    /* a midpoint off the box (rounding at a face) counts as the face */
    CHECK(pf_grad_weight(gx, ORIGIN, CUBE, v3(-5.0f, -1, 0.5f), up, 1.0f, 2.0f) == 0.0f);
    CHECK_NEAR(pf_grad_weight(gx, ORIGIN, CUBE, v3(7.0f, -1, 0.5f), up, 1.0f, 2.0f), 2.0, 1e-6);
    /* the weight scales the chord's exponent: (1 - a)^(1.5 x), x = 1 along an axis */
    const float a = 0.6f;
    CHECK_NEAR(pf_stop_transmittance(PF_TRANSMIT_GRADIENT, a, ORIGIN, CUBE, gx, v3(0.75f, -1, 0.5f), up, 1.0f, 2.0f),
               pow(0.4, 1.5), 1e-6);
    CHECK_NEAR(pf_stop_transmittance(PF_TRANSMIT_CHORD, a, ORIGIN, CUBE, gx, v3(0.75f, -1, 0.5f), up, 1.0f, 2.0f),
               0.4, 1e-6);
    /* a box elsewhere: only the position inside it counts */
    const float lo[3] = {10, 20, 30}, e[3] = {2, 4, 8};
    const int8_t gz[PF_GRAD_BYTES] = {0, 0, -127}; /* blocking toward low z */
    CHECK_NEAR(pf_grad_weight(gz, lo, e, v3(11, 22, 32), v3(1, 0, 0), -1.0f, 1.0f), 1.5, 1e-6);
    CHECK_NEAR(pf_grad_weight(gz, lo, e, v3(11, 22, 36), v3(1, 0, 0), -1.0f, 1.0f), 0.5, 1e-6);
}

TEST(gradient_rule_is_the_chord_rule_without_a_gradient_and_keeps_a_node_mean)
{
    const int8_t zero[PF_GRAD_BYTES] = {0, 0, 0}, g[PF_GRAD_BYTES] = {50, -40, 30};
    const float lo[3] = {-1.0f, 2.0f, 0.5f}, e[3] = {0.7f, 1.3f, 0.4f};
    const float hi[3] = {lo[0] + e[0], lo[1] + e[1], lo[2] + e[2]};
    dp_rng r = dp_rng_make(11, 0, 0);
    for (int dir = 0; dir < 24; dir++) {
        dp_vec3 d = v3_norm(v3(dp_rng_float(&r) - 0.5f, dp_rng_float(&r) - 0.5f, dp_rng_float(&r) - 0.5f));
        dp_vec3 c = v3(lo[0] + 0.5f * e[0], lo[1] + 0.5f * e[1], lo[2] + 0.5f * e[2]);
        double sum_x = 0, sum_xf = 0;
        int hits = 0;
        for (int i = 0; i < 100000; i++) {
            dp_ray ray;
            float t0, t1;
            /* the box lies within 0.76 of c */
            if (!h_line_across_box(&r, c, d, 1.6f, 5.0f, lo, hi, &ray, &t0, &t1))
                continue;
            float x = pf_chord_ratio(e, d, t0, t1);
            float f = pf_grad_weight(g, lo, e, ray.o, d, t0, t1);
            CHECK(f >= 0.0f && f <= 2.0f);
            sum_x += x;
            sum_xf += (double)x * f;
            hits++;
            /* no gradient: the chord rule, to the bit */
            const float alpha = 0.05f + 0.9f * dp_rng_float(&r);
            CHECK(pf_stop_transmittance(PF_TRANSMIT_GRADIENT, alpha, lo, e, zero, ray.o, d, t0, t1) ==
                  pf_stop_transmittance(PF_TRANSMIT_CHORD, alpha, lo, e, zero, ray.o, d, t0, t1));
        }
        CHECK(hits > 10000);
        /* Midpoints of parallel chords lie symmetrically about the box's
         * centre, so the weight averages to 1 over them: the exponent keeps
         * its mean, 1, and the node its stored opacity. */
        CHECK_NEAR(sum_x / hits, 1.0, 0.01);
        CHECK_NEAR(sum_xf / hits, 1.0, 0.01);
    }
    /* Any bytes (a mapped file's) and hostile rays: a transmittance in [0, 1]. */
    const int8_t extremes[][PF_GRAD_BYTES] = {{-128, -128, -128}, {127, 127, 127}, {-128, 127, 0}};
    const float vals[] = {0.0f, 1e-7f, 0.5f, 3e38f, INFINITY, -1.0f, NAN};
    const int nv = (int)(sizeof vals / sizeof vals[0]);
    for (int k = 0; k < 3; k++)
        for (int i = 0; i < nv; i++)
            for (int j = 0; j < nv; j++) {
                float T = pf_stop_transmittance(PF_TRANSMIT_GRADIENT, 0.7f, lo, CUBE, extremes[k],
                                                v3(vals[i], vals[j], 0.3f), v3(1, vals[j], 0.5f), vals[i], vals[j]);
                CHECK_MSG(T >= 0.0f && T <= 1.0f, "T = %g for %g %g", T, vals[i], vals[j]);
            }
}

/* The blocking weight and its moments over node n's subtree, from its triangles. */
static void subtree_moments(const dp_bvh *b, uint32_t n, double *w, double m[3])
{
    const bvh_node *nd = &b->nodes[n];
    if (nd->count == 0) {
        subtree_moments(b, nd->first, w, m);
        subtree_moments(b, nd->first + 1, w, m);
        return;
    }
    for (uint32_t i = nd->first; i < nd->first + nd->count; i++) {
        const dp_tri *t = &b->tris[i];
        dp_vec3 cr = v3_cross(v3_sub(t->v[1], t->v[0]), v3_sub(t->v[2], t->v[0]));
        double a = 0.5 * (double)v3_len(cr) * t->alpha;
        *w += a;
        m[0] += a * ((double)t->v[0].x + t->v[1].x + t->v[2].x) / 3.0;
        m[1] += a * ((double)t->v[0].y + t->v[1].y + t->v[2].y) / 3.0;
        m[2] += a * ((double)t->v[0].z + t->v[1].z + t->v[2].z) / 3.0;
    }
}

TEST(node_gradient_is_the_centroid_of_its_subtree_blocking)
{
    /* Tapered grass blades (wide at the root: most of their area is low) and a
     * tilted card of another opacity, weighted by opacity. */
    dp_scene *s = h_scene_pf_keep(
        "{\"geometry\":[{\"procedural\":\"grass\",\"blades\":3000,\"size\":2,\"seed\":3,\"opacity\":0.85},"
        "{\"triangles\":[0,0.5,0, 1,0.9,0, 1,0.5,1, 0,0.5,0, 1,0.5,1, 0,0.1,1],\"opacity\":0.3}],"
        "\"effects\":[\"ao\"]}");
    const dp_bvh *b = &s->bvh;
    CHECK(b->nodes && b->tris && b->nnodes > 1000);
    int worst = 0;
    double gy_sum = 0;
    uint32_t tall = 0;
    for (uint32_t n = 0; n < b->nnodes; n++) {
        const bvh_node *nd = &b->nodes[n];
        double w = 0, m[3] = {0, 0, 0}, u[3], sum = 0;
        subtree_moments(b, n, &w, m);
        for (int k = 0; k < 3; k++) {
            double lo = nd->bmin[k], e = (double)nd->bmax[k] - lo;
            double cu = w > 0 && e > 0 ? (m[k] / w - lo) / e : 0.5;
            cu = cu < 0 ? 0 : cu > 1 ? 1 : cu;
            u[k] = (cu - 0.5) * 6.0;
            sum += fabs(u[k]);
        }
        for (int k = 0; k < 3; k++) {
            int want = (int)lrint(u[k] * (sum > 1 ? 1 / sum : 1) * 127.0);
            int got = pf_node_grad(&s->pf, n)[k];
            worst = abs(got - want) > worst ? abs(got - want) : worst;
        }
        if (nd->bmax[1] - nd->bmin[1] > 0.15f) { /* spans most of a blade's height */
            gy_sum += pf_node_grad(&s->pf, n)[1];
            tall++;
        }
    }
    printf("    %u nodes: gradient within %d of the subtree's centroid; mean y gradient of %u tall nodes %.1f\n",
           b->nnodes, worst, tall, gy_sum / tall);
    CHECK_MSG(worst <= 1, "a node's gradient is %d off its subtree's centroid", worst);
    CHECK(tall > 100 && gy_sum / tall < -20.0); /* the blades' blocking lies low */
    dp_scene_free(s);
}
