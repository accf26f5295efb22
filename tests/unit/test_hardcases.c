/* test_hardcases.c - numerically hard cases stay finite, in [0, 1] and right:
 * axis-aligned and grazing rays, coplanar and sliver triangles, 10^5 layers,
 * opacity exactly 0 and 1, single triangles, lights inside geometry, extreme
 * AO distances and extreme ray cones. */
#include <float.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/prefilter/prefilter.h"
#include "core/util/sampling.h"
#include "helpers.h"
#include "test.h"

static int finite_unit(const float *px, int n)
{
    for (int i = 0; i < n; i++)
        if (!(px[i] >= 0.0f && px[i] <= 1.0f))
            return 0;
    return 1;
}

TEST(axis_aligned_rays_with_origin_on_slab_planes_are_nan_safe)
{
    /* Zero direction components give 1/0 = inf; an origin exactly on a box face
     * gives 0 * inf = NaN in the slab test, which must not drop or admit boxes. */
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":2,\"divisions\":2,\"opacity\":0.5}],"
                          "\"effects\":[\"ao\"]}");
    const float xs[] = {-1.0f, -0.5f, 0.0f, 0.5f, 1.0f};
    for (int i = 0; i < 5; i++)
        for (int j = 0; j < 5; j++) {
            float t = h_transmit(s, v3(xs[i], -1.0f, xs[j]), v3(0, 1, 0), 2.0f);
            /* Interior points cross exactly once; corners and rims of the square at most once. */
            CHECK(t == 0.5f || (t == 1.0f && (fabsf(xs[i]) == 1.0f || fabsf(xs[j]) == 1.0f)));
        }
    /* -0.0 direction components behave like +0.0. */
    CHECK(h_transmit(s, v3(0.25f, -1.0f, 0.25f), v3(-0.0f, 1.0f, -0.0f), 2.0f) == 0.5f);
    dp_scene_free(s);
}

TEST(grazing_rays_in_the_plane_of_a_face_do_not_hit_it)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":2,\"opacity\":1}],\"effects\":[\"ao\"]}");
    dp_rng r = dp_rng_make(1, 2, 3);
    for (int i = 0; i < 2000; i++) {
        float a = dp_rng_float(&r) * 6.2831853f;
        dp_vec3 d = v3(cosf(a), 0.0f, sinf(a));
        float t = h_transmit(s, v3(-3.0f * d.x, 0.0f, -3.0f * d.z), d, 6.0f);
        CHECK(t == 1.0f);
    }
    dp_scene_free(s);
}

TEST(coplanar_overlapping_triangles_each_count)
{
    /* Two copies of the same quad: a ray through both composites both. */
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":2,\"opacity\":0.5},"
                          "{\"procedural\":\"ground\",\"size\":2,\"opacity\":0.5}],\"effects\":[\"ao\"]}");
    CHECK(h_transmit(s, v3(0.3f, -1, 0.2f), v3(0, 1, 0), 2) == 0.25f);
    CHECK(h_transmit(s, v3(0.3f, 1, 0.2f), v3(0.01f, -1, 0), 2) == 0.25f);
    dp_scene_free(s);
}

TEST(sliver_triangles_are_hit_or_missed_consistently)
{
    /* A 1e-6-wide sliver pair forming a thin rectangle: rays inside it cross once. */
    dp_scene *s = h_scene("{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 1,1e-6,0,  0,0,0, 1,1e-6,0, 0,1e-6,0],"
                          "\"opacity\":0.5}],\"effects\":[\"ao\"]}");
    for (int i = 1; i < 100; i++) {
        float x = (float)i / 100.0f;
        float t = h_transmit(s, v3(x, 0.5e-6f, -1), v3(0, 0, 1), 2);
        CHECK_MSG(t == 0.5f, "x %g: T %g", x, t);
    }
    dp_scene_free(s);
}

TEST(transmittance_through_1e5_layers_reaches_zero_without_nan)
{
    char *json = malloc(12 * 1024 * 1024);
    CHECK(json);
    for (int pass = 0; pass < 2; pass++) {
        const double alpha = pass == 0 ? 0.01 : 1e-6;
        size_t n = (size_t)sprintf(json, "{\"geometry\":[{\"opacity\":%g,\"triangles\":[", alpha);
        for (int i = 0; i < 100000; i++)
            n += (size_t)sprintf(json + n, "%s-1,%d,-1, 1,%d,-1, 0,%d,1", i ? "," : "", i, i, i);
        sprintf(json + n, "]}],\"effects\":[\"ao\"]}");
        dp_scene *s = h_scene(json);
        CHECK(s->geom.count == 100000);
        dp_trace_stats st = {0};
        dp_ray r;
        memset(&r, 0, sizeof r);
        r.o = v3(0.0f, -0.5f, -0.2f);
        r.d = v3(0, 1, 0);
        r.tmax = 2e5f;
        r.skip = DP_NO_TRI;
        float t = dp_trace_transmittance(&s->bvh, &r, &st);
        if (pass == 0) {
            /* 0.99^917 < 1e-4: the ray stops there, far short of 10^5 tests. */
            CHECK(t == 0.0f);
            CHECK(st.tri_tests < 20000);
        } else {
            double expect = exp(1e5 * log1p(-1e-6));
            CHECK_NEAR(t, expect, 1e-2);
        }
        dp_scene_free(s);
    }
    free(json);
}

TEST(opacity_exactly_zero_and_one)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":2,\"opacity\":0},"
                          "{\"procedural\":\"ground\",\"size\":2,\"y\":1,\"opacity\":1}],\"effects\":[\"ao\"]}");
    CHECK(h_transmit(s, v3(0.1f, -1, 0.1f), v3(0, 1, 0), 1.5f) == 1.0f); /* only the alpha-0 sheet */
    CHECK(h_transmit(s, v3(0.1f, -1, 0.1f), v3(0, 1, 0), 3.0f) == 0.0f);
    dp_scene_free(s);
}

TEST(single_triangle_scene_renders_in_both_modes)
{
    const float a = 0.7f;
    dp_scene *s = h_scene_pf("{\"geometry\":[{\"triangles\":[-1,0,-1, 1,0,-1, 0,0,1],\"opacity\":0.7}],"
                             "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,3,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
                             "\"effects\":[\"shadow\",\"ao\"]}");
    CHECK(s->bvh.nnodes == 1);
    /* Occlusion rays leave from the one triangle and skip it, and nothing else is
     * there: every visibility is exactly 1, hit or miss, in either mode. */
    for (int m = 0; m < 2; m++)
        for (int e = 0; e < 2; e++) {
            dp_render_params p;
            dp_render_defaults(s, &p);
            p.mode = m;
            p.effect = e;
            p.width = p.height = 16;
            float *px = h_render(s, &p, NULL);
            for (int i = 0; i < 256; i++)
                CHECK_MSG(px[i] == 1.0f, "mode %d effect %d pixel %d: %.9g", m, e, i, px[i]);
            free(px);
        }
    /* A ray through it keeps exactly 1 - a; a zero-width cone never stops at the
     * node, so the prefiltered answer is the same float. */
    dp_ray r;
    memset(&r, 0, sizeof r);
    r.o = v3(0.0f, -1.0f, 0.0f);
    r.d = v3(0, 1, 0);
    r.tmax = INFINITY;
    r.skip = DP_NO_TRI;
    const pf_traverse_params tp = h_traverse(s);
    CHECK(dp_trace_transmittance(&s->bvh, &r, NULL) == 1.0f - a);
    CHECK(dp_trace_transmittance_pf(&s->bvh, &s->pf, &tp, &r, 1, NULL) == 1.0f - a);
    /* An enormous cone stops at the root, crossed whole: its box is flat, so the
     * chord rule is undefined and the stop keeps 1 - alpha(node, d) exactly. */
    r.cone.width0 = 1e30f;
    pf_lookup lk;
    pf_lookup_init(&lk, r.d);
    float alpha = pf_node_alpha(&s->pf, 0, &lk);
    CHECK(alpha > 0.0f && alpha < 1.0f);
    CHECK(dp_trace_transmittance_pf(&s->bvh, &s->pf, &tp, &r, 1, NULL) == 1.0f - alpha);
    dp_scene_free(s);
}

TEST(light_inside_closed_geometry_casts_full_shadow_outside)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":24,\"displacement\":0,"
                          "\"radius\":0.5,\"transform\":{\"translate\":[0,2,0]}},"
                          "{\"procedural\":\"ground\",\"size\":4}],"
                          "\"lights\":[{\"type\":\"sphere\",\"center\":[0,2,0],\"radius\":0.2}],"
                          "\"camera\":{\"eye\":[0,1,3],\"look_at\":[0,0,0]},\"effects\":[\"shadow\"]}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = p.height = 16;
    p.camera.eye = v3(0, 1, 0);
    p.camera.look_at = v3(0, 0, 0);
    p.camera.up = v3(0, 0, -1);
    float *px = h_render(s, &p, NULL);
    for (int i = 0; i < 256; i++)
        CHECK(px[i] == 0.0f); /* the ground sees the light only through the opaque blob */
    free(px);
    dp_scene_free(s);
}

TEST(tiny_and_huge_ao_distances_give_exact_images)
{
    dp_scene *s = h_scene_pf("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":2000},"
                             "{\"procedural\":\"ground\",\"size\":10}],\"effects\":[\"ao\"]}");
    /* 100 is past every chord of the scene (ground 10 wide, tree 3 high): every
     * longer AO ray meets the same triangles and crosses the same nodes whole,
     * so the image is the same float for float. 1e-30 reaches nothing. */
    const float dists[] = {1e-30f, 100.0f, 1e6f, 1e30f, FLT_MAX};
    for (int m = 0; m < 2; m++) {
        float *far = NULL;
        for (int i = 0; i < 5; i++) {
            dp_render_params p;
            dp_render_defaults(s, &p);
            p.mode = m;
            p.width = p.height = 16;
            p.ao_distance = dists[i];
            float *px = h_render(s, &p, NULL);
            CHECK(finite_unit(px, 256));
            if (i == 0) {
                for (int k = 0; k < 256; k++)
                    CHECK(px[k] == 1.0f);
            } else if (i == 1) {
                int dark = 0;
                for (int k = 0; k < 256; k++)
                    dark += px[k] < 1.0f;
                CHECK(dark > 0); /* the comparison below means something */
                far = px;
                continue;
            } else {
                CHECK_MSG(memcmp(px, far, 256 * sizeof(float)) == 0, "mode %d: ao_distance %g differs from 100", m,
                          (double)dists[i]);
            }
            free(px);
        }
        free(far);
    }
    dp_scene_free(s);
}

TEST(zero_and_enormous_ray_cones_give_exact_transmittance)
{
    dp_scene *s = h_scene_pf("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":5000},"
                             "{\"procedural\":\"ground\",\"size\":10}],\"effects\":[\"ao\"]}");
    dp_rng r = dp_rng_make(4, 4, 4);
    const pf_traverse_params tp = h_traverse(s);
    /* A zero cone and one whose width squared underflows to 0 never stop at a node:
     * the ordinary transmittance, bit for bit. Enormous cones stop at the first
     * translucent node crossed whole, with certainty (r = 0, no random draw): all
     * three give the same float, and it differs from the ordinary one somewhere. */
    const float widths[][2] = {{0, 0}, {1e-30f, 1e-30f}, {1e30f, 1e30f}, {FLT_MAX, 0}, {0, FLT_MAX}};
    int differs = 0;
    for (int i = 0; i < 2000; i++) {
        dp_ray ray;
        memset(&ray, 0, sizeof ray);
        ray.o = v3(dp_rng_float(&r) * 6 - 3, dp_rng_float(&r) * 0.1f + 0.01f, dp_rng_float(&r) * 6 - 3);
        ray.d = v3_norm(v3(dp_rng_float(&r) - 0.5f, 1.0f, dp_rng_float(&r) - 0.5f));
        ray.tmax = i % 2 ? 20.0f : INFINITY;
        ray.skip = DP_NO_TRI;
        const float ordinary = dp_trace_transmittance(&s->bvh, &ray, NULL);
        float t[5];
        for (int c = 0; c < 5; c++) {
            ray.cone.width0 = widths[c][0];
            ray.cone.spread = widths[c][1];
            t[c] = dp_trace_transmittance_pf(&s->bvh, &s->pf, &tp, &ray, (uint64_t)i, NULL);
            CHECK_MSG(t[c] >= 0.0f && t[c] <= 1.0f, "cone %d ray %d: T %g", c, i, t[c]);
        }
        CHECK_MSG(t[0] == ordinary && t[1] == ordinary, "ray %d: T %.9g, %.9g, ordinary %.9g", i, t[0], t[1],
                  ordinary);
        CHECK_MSG(t[2] == t[3] && t[2] == t[4], "ray %d: enormous cones give %.9g, %.9g, %.9g", i, t[2], t[3], t[4]);
        differs += t[2] != ordinary;
    }
    CHECK(differs > 0);
    dp_scene_free(s);
}
