/* test_trace.c - transmittance through semi-opaque triangles, crossing counts on
 * shared edges and vertices, watertightness of closed meshes. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/sampling.h"
#include "helpers.h"
#include "test.h"

TEST(semi_opaque_quad_transmits_one_minus_alpha)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"triangles\":[-1,0,-1, 1,0,-1, 1,0,1,  -1,0,-1, 1,0,1, -1,0,1],"
                          "\"opacity\":0.3}], \"effects\":[\"ao\"]}");
    float t = h_transmit(s, v3(0.1f, -1.0f, 0.2f), v3(0, 1, 0), 2.0f);
    CHECK(t == 1.0f - 0.3f);
    /* Short of the quad, and the quad behind the origin, do not count. */
    CHECK(h_transmit(s, v3(0.1f, -1.0f, 0.2f), v3(0, 1, 0), 0.5f) == 1.0f);
    CHECK(h_transmit(s, v3(0.1f, 1.0f, 0.2f), v3(0, 1, 0), 5.0f) == 1.0f);
    dp_scene_free(s);
}

TEST(transmittance_of_k_layers_is_power)
{
    for (int k = 1; k <= 40; k += 13) {
        char json[65536];
        int n = snprintf(json, sizeof json, "{\"geometry\":[");
        for (int i = 0; i < k; i++)
            n += snprintf(json + n, sizeof json - (size_t)n,
                          "%s{\"triangles\":[-1,%d,-1, 1,%d,-1, 1,%d,1, -1,%d,-1, 1,%d,1, -1,%d,1],\"opacity\":0.25}",
                          i ? "," : "", i, i, i, i, i, i);
        snprintf(json + n, sizeof json - (size_t)n, "],\"effects\":[\"ao\"]}");
        dp_scene *s = h_scene(json);
        /* Tilted rays in random directions through the stack: every layer crossed once. */
        dp_rng r = dp_rng_make(5, (uint64_t)k, 0);
        for (int j = 0; j < 200; j++) {
            dp_vec3 o = v3(dp_rng_float(&r) * 0.2f - 0.1f, -0.5f, dp_rng_float(&r) * 0.2f - 0.1f);
            dp_vec3 d = v3_norm(v3(dp_rng_float(&r) * 0.02f - 0.01f, 1.0f, dp_rng_float(&r) * 0.02f - 0.01f));
            float t = h_transmit(s, o, d, 1e4f);
            /* Below DP_T_CUTOFF a ray stops and reports 0. */
            double expect = pow(0.75, k) >= DP_T_CUTOFF ? pow(0.75, k) : 0.0;
            CHECK_NEAR(t, expect, 1e-6 * expect + 1e-7);
        }
        dp_scene_free(s);
    }
}

TEST(ray_through_shared_diagonal_counts_one_crossing)
{
    /* One quad as two triangles sharing the diagonal (-1,-1)-(1,1), both windings. */
    const char *scenes[] = {
        "{\"geometry\":[{\"triangles\":[-1,-1,0, 1,-1,0, 1,1,0,  -1,-1,0, 1,1,0, -1,1,0],\"opacity\":0.5}],"
        "\"effects\":[\"ao\"]}",
        "{\"geometry\":[{\"triangles\":[-1,-1,0, 1,-1,0, 1,1,0,  -1,-1,0, -1,1,0, 1,1,0],\"opacity\":0.5}],"
        "\"effects\":[\"ao\"]}"};
    for (int sc = 0; sc < 2; sc++) {
        dp_scene *s = h_scene(scenes[sc]);
        /* Axis-aligned rays exactly through points of the diagonal. */
        for (int i = -8; i <= 8; i++) {
            float c = (float)i / 8.0f * 0.9f;
            CHECK(h_transmit(s, v3(c, c, -1), v3(0, 0, 1), 2) == 0.5f);
            CHECK(h_transmit(s, v3(c, c, 1), v3(0, 0, -1), 2) == 0.5f);
        }
        /* Random oblique rays aimed at points on the diagonal: once, never 0 or 2 times. */
        dp_rng r = dp_rng_make(11, (uint64_t)sc, 0);
        for (int j = 0; j < 20000; j++) {
            float c = dp_rng_float(&r) * 1.8f - 0.9f;
            dp_vec3 target = v3(c, c, 0);
            dp_vec3 d = v3_norm(v3(dp_rng_float(&r) - 0.5f, dp_rng_float(&r) - 0.5f, 1.0f));
            dp_vec3 o = v3_sub(target, v3_mul(d, 2.0f));
            float t = h_transmit(s, o, d, 4.0f);
            CHECK_MSG(t == 0.5f, "ray %d through (%g,%g,0): T=%g", j, c, c, t);
        }
        dp_scene_free(s);
    }
}

TEST(ray_through_shared_vertex_counts_one_crossing)
{
    /* A 4x4 ground grid: interior vertices are shared by up to six triangles. */
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":4,\"divisions\":4,"
                          "\"opacity\":0.5}],\"effects\":[\"ao\"]}");
    for (int i = -1; i <= 1; i++)
        for (int j = -1; j <= 1; j++) {
            CHECK(h_transmit(s, v3((float)i, 1.0f, (float)j), v3(0, -1, 0), 2.0f) == 0.5f);
            CHECK(h_transmit(s, v3((float)i, -1.0f, (float)j), v3(0, 1, 0), 2.0f) == 0.5f);
            /* Along each edge through the vertex, at its midpoints. */
            CHECK(h_transmit(s, v3((float)i + 0.5f, 1.0f, (float)j), v3(0, -1, 0), 2.0f) == 0.5f);
            CHECK(h_transmit(s, v3((float)i, 1.0f, (float)j + 0.5f), v3(0, -1, 0), 2.0f) == 0.5f);
        }
    dp_scene_free(s);
}

TEST(closed_mesh_never_leaks_under_a_million_rays)
{
    /* A watertight displaced sphere with opacity 1/2: a ray from inside to far
     * outside crosses the surface an odd number of times, so T must be an odd
     * power of 1/2 (exact in float). 0 or an even count is a leak or a double count. */
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":200,\"displacement\":0.3,"
                          "\"opacity\":0.5,\"seed\":3}],\"effects\":[\"ao\"]}");
    dp_rng r = dp_rng_make(99, 0, 0);
    const dp_bvh *g = &s->bvh; /* its leaf-order triangles: the loaded order went with the build */
    long bad = 0;
    for (int i = 0; i < 1000000; i++) {
        dp_vec3 o = v3((dp_rng_float(&r) - 0.5f) * 0.4f, (dp_rng_float(&r) - 0.5f) * 0.4f,
                       (dp_rng_float(&r) - 0.5f) * 0.4f);
        dp_vec3 d;
        if (i % 4 == 0) {
            /* Aim exactly at a vertex or an edge midpoint: the hardest cases. */
            const dp_tri *t = &g->tris[dp_rng_u32(&r) % g->ntris];
            dp_vec3 target = (i % 8 == 0) ? t->v[0] : v3_mul(v3_add(t->v[0], t->v[1]), 0.5f);
            d = v3_norm(v3_sub(target, o));
        } else {
            float z = dp_rng_float(&r) * 2.0f - 1.0f, ph = dp_rng_float(&r) * 6.2831853f;
            float sz = sqrtf(fmaxf(0.0f, 1.0f - z * z));
            d = v3(sz * cosf(ph), sz * sinf(ph), z);
        }
        float t = h_transmit(s, o, d, 100.0f);
        int e;
        float m = frexpf(t, &e); /* t = 0.5 * 2^e for a power of two */
        int crossings = 1 - e;
        if (!(t > 0.0f) || m != 0.5f || crossings % 2 != 1)
            bad++;
    }
    CHECK_MSG(bad == 0, "%ld of 1000000 rays leaked or double counted", bad);
    dp_scene_free(s);
}

TEST(opaque_scene_stops_at_first_hit)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":32}],\"effects\":[\"ao\"]}");
    CHECK(s->bvh.all_opaque);
    dp_ray r;
    memset(&r, 0, sizeof r);
    r.o = v3(0, 0, 0);
    r.d = v3(0, 0, 1);
    r.tmax = 100;
    r.skip = DP_NO_TRI;
    dp_trace_stats st = {0};
    CHECK(dp_trace_transmittance(&s->bvh, &r, &st) == 0.0f);
    dp_trace_stats st2 = {0};
    dp_hit h;
    CHECK(dp_trace_nearest(&s->bvh, &r, &h, &st2));
    CHECK(st.tri_tests <= st2.tri_tests);
    dp_scene_free(s);
}

TEST(nearest_hit_is_the_closest_layer)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":2,\"y\":3,\"opacity\":0.1},"
                          "{\"procedural\":\"ground\",\"size\":2,\"y\":1,\"opacity\":0.1},"
                          "{\"procedural\":\"ground\",\"size\":2,\"y\":2,\"opacity\":0.1}],\"effects\":[\"ao\"]}");
    dp_ray r;
    memset(&r, 0, sizeof r);
    r.o = v3(0.3f, 10, 0.1f);
    r.d = v3(0, -1, 0);
    r.tmax = INFINITY;
    r.skip = DP_NO_TRI;
    dp_hit h;
    CHECK(dp_trace_nearest(&s->bvh, &r, &h, NULL));
    CHECK_NEAR(h.t, 7.0, 1e-5);
    dp_vec3 p, e;
    dp_tri t;
    bvhw_block_triangle(s->bvh.wide.blocks, h.lane, &t);
    dp_hit_point(&t, &h, &p, &e);
    CHECK_NEAR(p.y, 3.0, 1e-6);
    CHECK(e.y >= 0.0f && e.y < 1e-5f);
    dp_scene_free(s);
}
