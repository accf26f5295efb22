/* test_render.c - integrator values against analytic ones, and determinism. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/sampling.h"
#include "helpers.h"
#include "test.h"

static double mean(const float *px, int n)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += px[i];
    return s / n;
}

static int all_equal(const float *px, int n, float v)
{
    for (int i = 0; i < n; i++)
        if (px[i] != v)
            return 0;
    return 1;
}

/* A camera straight down at the origin from height h, seeing only the ground. */
static void look_down(dp_render_params *p, float h)
{
    p->camera.eye = v3(0, h, 0);
    p->camera.look_at = v3(0, 0, 0);
    p->camera.up = v3(0, 0, -1);
    p->camera.fov_deg = 30;
}

TEST(ao_of_open_plane_is_one)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":10,\"divisions\":8}],"
                          "\"effects\":[\"ao\"],\"ao\":{\"distance\":100}}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    look_down(&p, 3);
    p.width = p.height = 32;
    p.spp = 2;
    p.rays = 32;
    float *px = h_render(s, &p, NULL);
    CHECK(all_equal(px, 32 * 32, 1.0f));
    free(px);
    dp_scene_free(s);
}

TEST(ao_inside_closed_box_is_zero)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":24,\"displacement\":0,"
                          "\"radius\":5}],\"effects\":[\"ao\"],\"ao\":{\"distance\":100},"
                          "\"camera\":{\"eye\":[0,0,0],\"look_at\":[1,0.2,0.3],\"fov_deg\":90}}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = p.height = 24;
    p.rays = 16;
    float *px = h_render(s, &p, NULL);
    CHECK(all_equal(px, 24 * 24, 0.0f));
    free(px);
    dp_scene_free(s);
}

TEST(ao_under_semi_opaque_sheet_is_one_minus_alpha)
{
    /* A sheet far wider than its height: every AO ray crosses it once (the
     * cosine-weighted share of rays passing its edge is below 1e-7). */
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":20000},"
                          "{\"procedural\":\"ground\",\"size\":20000,\"y\":1,\"opacity\":0.4}],"
                          "\"effects\":[\"ao\"],\"ao\":{\"distance\":1e6}}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    look_down(&p, 0.5f);
    p.width = p.height = 16;
    p.rays = 64;
    float *px = h_render(s, &p, NULL);
    for (int i = 0; i < 16 * 16; i++)
        CHECK_NEAR(px[i], 0.6, 1e-5);
    /* Cut short of the sheet, nothing occludes. */
    p.ao_distance = 0.9f;
    free(px);
    px = h_render(s, &p, NULL);
    CHECK(all_equal(px, 16 * 16, 1.0f));
    free(px);
    dp_scene_free(s);
}

TEST(point_light_through_quad_is_one_minus_alpha)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":4},"
                          "{\"procedural\":\"ground\",\"size\":100,\"y\":2,\"opacity\":0.35}],"
                          "\"lights\":[{\"type\":\"point\",\"position\":[0,5,0]}],\"effects\":[\"shadow\"]}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    look_down(&p, 1.5f);
    p.width = p.height = 16;
    p.rays = 16; /* a point light traces one ray per sample whatever is asked */
    dp_render_stats st;
    float *px = h_render(s, &p, &st);
    for (int i = 0; i < 16 * 16; i++)
        CHECK(px[i] == 1.0f - 0.35f);
    CHECK(st.occlusion_rays == st.camera_rays);
    free(px);
    dp_scene_free(s);
}

TEST(light_fully_behind_opaque_wall_is_zero_and_half_covered_is_half)
{
    /* Ground point at the origin, a 2x2 rect light at height 4 over x in [-1,1]. An
     * opaque wall at height 2 covering x < 0 of the light's shadow cone casts
     * exactly half the light away from the centre of the image. */
    const char *full = "{\"geometry\":[{\"procedural\":\"ground\",\"size\":0.02},"
                       "{\"triangles\":[-50,2,-50, 50,2,-50, 50,2,50, -50,2,-50, 50,2,50, -50,2,50]}],"
                       "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,4,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
                       "\"effects\":[\"shadow\"]}";
    const char *half = "{\"geometry\":[{\"procedural\":\"ground\",\"size\":0.0002},"
                       "{\"triangles\":[-50,2,-50, 0,2,-50, 0,2,50, -50,2,-50, 0,2,50, -50,2,50]}],"
                       "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,4,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
                       "\"effects\":[\"shadow\"]}";
    dp_scene *s = h_scene(full);
    dp_render_params p;
    dp_render_defaults(s, &p);
    look_down(&p, 1.0f);
    p.camera.fov_deg = 0.5f;
    p.width = p.height = 8;
    p.rays = 64;
    float *px = h_render(s, &p, NULL);
    CHECK(all_equal(px, 64, 0.0f));
    free(px);
    dp_scene_free(s);
    /* The ground patch is 2e-4 wide, so every shading point sees the wall edge
     * project onto the light's midline within 1e-4 of the light's width: with 64
     * stratified rays the estimate is within 1/64 + 1e-4 of 1/2. */
    s = h_scene(half);
    p.camera.fov_deg = 0.005f;
    px = h_render(s, &p, NULL);
    for (int i = 0; i < 64; i++)
        CHECK_NEAR(px[i], 0.5, 1.0 / 64 + 1e-4);
    free(px);
    dp_scene_free(s);
}

TEST(render_is_identical_across_thread_counts)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":3000,\"seed\":4},"
                          "{\"procedural\":\"ground\",\"size\":12}],"
                          "\"lights\":[{\"type\":\"rect\",\"corner\":[-3,9,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
                          "\"camera\":{\"eye\":[0,3,10],\"look_at\":[0,2,0],\"fov_deg\":40},"
                          "\"effects\":[\"shadow\",\"ao\"]}");
    for (int e = 0; e < 2; e++) {
        dp_render_params p;
        dp_render_defaults(s, &p);
        p.effect = e;
        p.width = 61;
        p.height = 47;
        p.spp = 3;
        p.rays = 5;
        p.tile_size = 8;
        p.threads = 1;
        float *a = h_render(s, &p, NULL);
        p.threads = 2;
        float *b = h_render(s, &p, NULL);
        p.threads = 7;
        p.tile_size = 13;
        float *c = h_render(s, &p, NULL);
        CHECK(memcmp(a, b, sizeof(float) * 61 * 47) == 0);
        CHECK(memcmp(a, c, sizeof(float) * 61 * 47) == 0);
        /* A tile window is the same window of the full image. */
        p.tile_x = 17;
        p.tile_y = 9;
        p.tile_w = 20;
        p.tile_h = 30;
        float *t = h_render(s, &p, NULL);
        for (int y = 0; y < 30; y++)
            CHECK(memcmp(t + y * 20, a + (y + 9) * 61 + 17, sizeof(float) * 20) == 0);
        /* A different seed changes the noise. */
        p.tile_w = p.tile_h = 0;
        p.seed = 2;
        float *d = h_render(s, &p, NULL);
        CHECK(memcmp(a, d, sizeof(float) * 61 * 47) != 0);
        free(a);
        free(b);
        free(c);
        free(t);
        free(d);
    }
    dp_scene_free(s);
}

TEST(camera_miss_is_one_and_values_stay_in_unit_interval)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"hair\",\"strands\":400}],"
                          "\"lights\":[{\"type\":\"sphere\",\"center\":[0,4,0],\"radius\":0.5}],"
                          "\"effects\":[\"shadow\",\"ao\"]}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = p.height = 40;
    p.camera.eye = v3(0, 0, 30);
    p.camera.look_at = v3(20, 0, 0); /* looking past the hairball: all misses */
    float *px = h_render(s, &p, NULL);
    CHECK(all_equal(px, 1600, 1.0f));
    free(px);
    p.camera = s->camera;
    for (int o = 0; o < 2; o++) {
        p.output = o;
        for (int e = 0; e < 2; e++) {
            p.effect = e;
            px = h_render(s, &p, NULL);
            for (int i = 0; i < 1600; i++)
                CHECK(px[i] >= 0.0f && px[i] <= 1.0f);
            CHECK(mean(px, 1600) < 1.0);
            free(px);
        }
    }
    dp_scene_free(s);
}

/* Shadow of a small occluder over a plane, the whole scene moved by `shift` and
 * scaled by `scale`: visibility must not change (no acne, no lost shadows). */
static float *shifted_shadow(double shift, double scale, dp_render_stats *st)
{
    char json[2048];
    snprintf(json, sizeof json,
             "{\"geometry\":[{\"procedural\":\"ground\",\"size\":8,\"divisions\":3,"
             "\"transform\":{\"translate\":[%.17g,%.17g,%.17g],\"scale\":%.17g}},"
             "{\"procedural\":\"ground\",\"size\":2,\"y\":1,\"opacity\":0.5,"
             "\"transform\":{\"translate\":[%.17g,%.17g,%.17g],\"scale\":%.17g}}],"
             "\"lights\":[{\"type\":\"point\",\"position\":[%.17g,%.17g,%.17g]}],"
             "\"camera\":{\"eye\":[%.17g,%.17g,%.17g],\"look_at\":[%.17g,%.17g,%.17g],\"up\":[0,0,-1],"
             "\"fov_deg\":60},\"effects\":[\"shadow\"]}",
             shift, shift, shift, scale, shift, shift, shift, scale, shift + 2 * scale, shift + 3 * scale, shift, shift,
             shift + 6 * scale, shift + 0.3 * scale, shift, shift, shift);
    dp_scene *s = h_scene(json);
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = p.height = 64;
    p.spp = 1;
    float *px = h_render(s, &p, st);
    dp_scene_free(s);
    return px;
}

/* Is there a pixel of another value within 2 pixels of (x, y) in the 64x64 image? */
static int near_edge(const float *img, int x, int y)
{
    for (int dy = -2; dy <= 2; dy++)
        for (int dx = -2; dx <= 2; dx++) {
            int u = x + dx, v = y + dy;
            if (u >= 0 && v >= 0 && u < 64 && v < 64 && img[v * 64 + u] != img[y * 64 + x])
                return 1;
        }
    return 0;
}

TEST(shadows_survive_translation_to_1e6_and_scaling_to_1e_minus_6)
{
    float *ref = shifted_shadow(0, 1, NULL);
    int lit = 0, half = 0;
    for (int i = 0; i < 4096; i++) {
        lit += ref[i] == 1.0f;
        half += ref[i] == 0.5f;
    }
    CHECK_MSG(lit > 300 && half > 300 && lit + half == 4096, "lit %d half %d", lit, half);
    const double cases[][2] = {{1e5, 1}, {1e6, 1}, {0, 1e-6}, {0, 1e6}, {1e6, 1e3}};
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        float *px = shifted_shadow(cases[c][0], cases[c][1], NULL);
        int moved = 0, other = 0;
        for (int i = 0; i < 4096; i++) {
            other += px[i] != 1.0f && px[i] != 0.5f;
            if (px[i] != ref[i] && !near_edge(ref, i % 64, i / 64)) {
                moved++;
                fprintf(stderr, "    pixel (%d,%d): %g, reference %g\n", i % 64, i / 64, px[i], ref[i]);
            }
        }
        /* Values are exactly 1 or 1/2 (no acne), and a pixel may differ from the
         * reference only within 2 pixels of a shadow edge: at 1e6 coordinates are
         * quantised to 1/16, which moves edges by about one pixel here. */
        CHECK_MSG(other == 0, "shift %g scale %g: %d pixels neither lit nor shadowed", cases[c][0], cases[c][1],
                  other);
        CHECK_MSG(moved == 0, "shift %g scale %g: %d pixels away from any edge differ", cases[c][0], cases[c][1],
                  moved);
        free(px);
    }
    free(ref);
}

TEST(real_models_render_with_contact_shadows_and_open_ground)
{
    /* The Stanford bunny (copied with its licence into tests/data/models) on a
     * ground plane, seen from above: AO is exactly 1 on ground farther than
     * ao_distance from the bunny, and darker at its feet; its shadow falls away from the light. */
    char json[2048];
    snprintf(json, sizeof json,
             "{\"geometry\":[{\"mesh\":\"%s\",\"transform\":{\"scale\":20,\"translate\":[0.34,-0.66,0]}},"
             "{\"procedural\":\"ground\",\"size\":10}],"
             "\"lights\":[{\"type\":\"rect\",\"corner\":[4,4,-0.5],\"u\":[1,0,0],\"v\":[0,0,1]}],"
             "\"camera\":{\"eye\":[0,9,0.01],\"look_at\":[0,0,0],\"fov_deg\":40},"
             "\"effects\":[\"shadow\",\"ao\"],\"ao\":{\"distance\":0.5}}",
             h_data("models/stanford-bunny/stanford-bunny.obj"));
    dp_scene *s = h_scene_pf(json);
    CHECK(s->geom.count == 69451 + 2);
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = p.height = 48;
    p.rays = 32;
    p.effect = DP_AO;
    float *ao = h_render(s, &p, NULL);
    p.effect = DP_SHADOW;
    float *sh = h_render(s, &p, NULL);
    /* Corners of the view are ground more than 2 units from the bunny. */
    CHECK(ao[0] == 1.0f && ao[47] == 1.0f && ao[47 * 48] == 1.0f && ao[48 * 48 - 1] == 1.0f);
    /* The light stands off to +x: the bunny casts a shadow on the ground toward -x. */
    double dark = 1;
    int shadowed = 0;
    for (int i = 0; i < 48 * 48; i++) {
        CHECK(ao[i] >= 0 && ao[i] <= 1 && sh[i] >= 0 && sh[i] <= 1);
        dark = fmin(dark, ao[i]);
        shadowed += sh[i] < 0.2f && i % 48 < 24;
    }
    CHECK(dark < 0.8);
    CHECK(shadowed > 20);
    free(ao);
    free(sh);
    dp_scene_free(s);
}

TEST(stratified_patterns_are_unbiased_for_any_count)
{
    /* Over many patterns, the mean of every coordinate is 1/2 and each sample
     * falls in [0, 1)^2, also when n does not fill its m x k grid. */
    const uint32_t counts[] = {1, 2, 3, 5, 16, 17, 50, 512};
    for (size_t c = 0; c < sizeof counts / sizeof counts[0]; c++) {
        uint32_t n = counts[c];
        double sx = 0, sy = 0;
        int patterns = 20000 / (int)n + 50;
        for (int p = 0; p < patterns; p++)
            for (uint32_t s = 0; s < n; s++) {
                float x, y;
                dp_cmj(s, n, (uint32_t)p * 2654435761u + 7u, &x, &y);
                CHECK(x >= 0.0f && x < 1.0f && y >= 0.0f && y < 1.0f);
                sx += x;
                sy += y;
            }
        double total = (double)patterns * n;
        CHECK_MSG(fabs(sx / total - 0.5) < 0.01 && fabs(sy / total - 0.5) < 0.01, "n %u: mean (%.4f, %.4f)", n,
                  sx / total, sy / total);
    }
}
