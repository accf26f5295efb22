/* test_pf_chord.c - what a stop composites and when: the transmittance on the
 * mean chord, (1 - alpha) raised to the ray's chord over the node's mean
 * chord, its bounds, the mean of the ratio over the lines through a box, the
 * dark bias it removes from wide rays through hair and grass (split from
 * test_prefilter.c), and the blend's one draw per ray. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/prefilter/prefilter.h"
#include "core/util/sampling.h"
#include "helpers.h"
#include "test.h"

TEST(chord_transmittance_is_one_minus_alpha_on_the_mean_chord_and_stays_in_unit_interval)
{
    const float cube[3] = {1, 1, 1};
    const float a = 0.6f;
    /* Along an axis every chord through a cube is the mean chord V / A_B = 1. */
    CHECK_NEAR(pf_chord_ratio(cube, v3(1, 0, 0), 2.0f, 3.0f), 1.0, 1e-6);
    CHECK_NEAR(pf_stop_transmittance(PF_TRANSMIT_CHORD, a, cube, v3(0, -3, 0), 1.0f, 1.0f + 1.0f / 3), 0.4, 1e-6);
    /* The main diagonal: chord sqrt 3, mean chord 1 / sqrt 3, so (1 - a)^3. */
    dp_vec3 diag = v3_norm(v3(1, 1, 1));
    CHECK_NEAR(pf_chord_ratio(cube, diag, 5.0f, 5.0f + sqrtf(3.0f)), 3.0, 1e-5);
    CHECK_NEAR(pf_stop_transmittance(PF_TRANSMIT_CHORD, a, cube, diag, 5.0f, 5.0f + sqrtf(3.0f)), 0.064, 1e-5);
    /* Scale-free in the direction's length. */
    CHECK_NEAR(pf_chord_ratio(cube, v3(2, 2, 2), 5.0f, 5.0f + 0.5f), 3.0, 1e-5);
    /* A corner grazed over a short chord sees little of the node. */
    CHECK(pf_stop_transmittance(PF_TRANSMIT_CHORD, a, cube, diag, 5.0f, 5.01f) > 0.98f);
    /* The paper's rule, and the cases that fall back to it or to the ends. */
    CHECK(pf_stop_transmittance(PF_TRANSMIT_FLAT, a, cube, diag, 5.0f, 5.0f + sqrtf(3.0f)) == 1.0f - a);
    const float flat[3] = {1, 0, 1};
    CHECK(pf_stop_transmittance(PF_TRANSMIT_CHORD, a, flat, diag, 5.0f, 5.5f) == 1.0f - a);
    CHECK(isnan(pf_chord_ratio(flat, diag, 5.0f, 5.5f)));
    CHECK(pf_stop_transmittance(PF_TRANSMIT_CHORD, a, cube, diag, 5.0f, 4.0f) == 1.0f - a);
    CHECK(pf_stop_transmittance(PF_TRANSMIT_CHORD, a, cube, diag, NAN, 4.0f) == 1.0f - a);
    CHECK(pf_stop_transmittance(PF_TRANSMIT_CHORD, 0.0f, cube, diag, 5.0f, 6.0f) == 1.0f);
    CHECK(pf_stop_transmittance(PF_TRANSMIT_CHORD, 1.0f, cube, diag, 5.0f, 6.0f) == 0.0f);
    CHECK(pf_stop_transmittance(PF_TRANSMIT_CHORD, 0.5f, cube, diag, 0.0f, 1e30f) == exp2f(-16.0f));
    /* Hostile values: always a number in [0, 1]. */
    const float vals[] = {0.0f, 1e-38f, 1e-7f, 0.5f, 1.0f, 3e38f, INFINITY, -1.0f, NAN};
    const int nv = (int)(sizeof vals / sizeof vals[0]);
    for (int i = 0; i < nv; i++)
        for (int j = 0; j < nv; j++)
            for (int k = 0; k < nv; k++) {
                const float e[3] = {vals[i], vals[j], 1.0f};
                float T = pf_stop_transmittance(PF_TRANSMIT_CHORD, vals[k] < 1.0f ? 0.7f : vals[k], e,
                                                v3(vals[j], 1.0f, vals[k]), vals[i], vals[k]);
                CHECK_MSG(T >= 0.0f && T <= 1.0f, "T = %g for %g %g %g", T, vals[i], vals[j], vals[k]);
            }
}

TEST(chord_ratio_averages_to_one_over_the_lines_through_a_box)
{
    /* Cauchy: over lines of one direction spread uniformly across a convex
     * body's outline, the mean chord is V / A_B. So the stop rule's exponent
     * averages to 1 and a node's stored opacity stays its mean. */
    const float bmin[3] = {-1.0f, -0.25f, -0.5f}, bmax[3] = {1.0f, 0.25f, 0.5f};
    const float e[3] = {2.0f, 0.5f, 1.0f};
    dp_rng r = dp_rng_make(11, 0, 0);
    for (int dir = 0; dir < 8; dir++) {
        dp_vec3 d = v3_norm(v3(dp_rng_float(&r) - 0.5f, dp_rng_float(&r) - 0.5f, dp_rng_float(&r) - 0.5f));
        dp_vec3 u = v3_norm(v3_cross(d, fabsf(d.x) < 0.9f ? v3(1, 0, 0) : v3(0, 1, 0))), w = v3_cross(d, u);
        double sum = 0;
        int hits = 0;
        for (int i = 0; i < 200000; i++) {
            float pu = (dp_rng_float(&r) - 0.5f) * 3.0f, pw = (dp_rng_float(&r) - 0.5f) * 3.0f;
            dp_ray ray;
            memset(&ray, 0, sizeof ray);
            ray.o = v3_add(v3_add(v3_mul(u, pu), v3_mul(w, pw)), v3_mul(d, -10.0f));
            ray.d = d;
            ray.tmax = 100;
            float t0, t1;
            if (!dp_ray_box(&ray, bmin, bmax, &t0, &t1))
                continue;
            float x = pf_chord_ratio(e, d, t0, t1);
            CHECK(x >= 0.0f && x <= 16.0f);
            sum += x;
            hits++;
        }
        CHECK(hits > 10000);
        CHECK_NEAR(sum / hits, 1.0, 0.01);
    }
}

/* Mean of a render of s at `rays` rays in mode m (prefiltered with transmittance t). */
static double mean_render(dp_scene *s, int effect, int mode, int transmit, int rays)
{
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = effect;
    p.mode = mode;
    p.traverse.transmittance = transmit;
    p.width = p.height = 24;
    p.spp = 4;
    p.rays = rays;
    p.threads = 2;
    float *px = h_render(s, &p, NULL);
    double m = 0;
    for (int i = 0; i < 24 * 24; i++)
        m += px[i];
    free(px);
    return m / (24 * 24);
}

TEST(chord_transmittance_removes_most_of_the_dark_bias_of_wide_rays_through_hair_and_grass)
{
    /* Wide rays stop at big nodes: composited flat, a node darkens a ray that
     * grazes its corner as much as one through its middle, and rays leaving a
     * surface next to a node mostly graze. The chord rule keeps the mean. */
    const char *scenes[] = {
        "{\"geometry\":[{\"procedural\":\"hair\",\"strands\":5000,\"seed\":5},"
        "{\"procedural\":\"ground\",\"size\":8,\"y\":-1.2}],"
        "\"camera\":{\"eye\":[0,1,4.5],\"look_at\":[0,-0.3,0],\"fov_deg\":45},\"effects\":[\"ao\"],"
        "\"ao\":{\"distance\":1}}",
        "{\"geometry\":[{\"procedural\":\"grass\",\"blades\":20000,\"size\":2,\"seed\":3,\"opacity\":0.85},"
        "{\"procedural\":\"ground\",\"size\":4}],"
        "\"camera\":{\"eye\":[0,0.8,1.2],\"look_at\":[0,0.1,0],\"fov_deg\":40},\"effects\":[\"ao\"],"
        "\"ao\":{\"distance\":0.3}}"};
    const char *names[] = {"hair", "grass"};
    for (int i = 0; i < 2; i++) {
        dp_scene *s = h_scene_pf(scenes[i]);
        double ref = mean_render(s, DP_AO, DP_MODE_ORDINARY, PF_TRANSMIT_CHORD, 256);
        double chord = mean_render(s, DP_AO, DP_MODE_PREFILTERED, PF_TRANSMIT_CHORD, 9) - ref;
        double flat = mean_render(s, DP_AO, DP_MODE_PREFILTERED, PF_TRANSMIT_FLAT, 9) - ref;
        printf("    %s AO, 9 rays, bias against ordinary at 256: chord %+.4f, flat %+.4f\n", names[i], chord, flat);
        /* Measured: hair +0.0005 against -0.0102, grass -0.0142 against -0.0247
         * (grass keeps part of its bias). */
        CHECK_MSG(fabs(chord) < 0.65 * fabs(flat), "%s: chord %+.4f vs flat %+.4f", names[i], chord, flat);
        if (i == 0)
            CHECK_MSG(fabs(chord) < 0.003, "hair: chord bias %+.4f", chord);
        dp_scene_free(s);
    }
}

/* The blend draws once per ray: a node of size ratio r (diag / (lambda w))
 * stops where r <= pf_blend_scale(key, band), which over rays is probability
 * 1 for r <= 1 - band, 0 for r >= 1 and (1 - r) / band in between (DESIGN.md's
 * rule); the same key always draws the same; band 0 is the hard rule. */
TEST(blend_draw_stops_a_node_in_the_band_with_probability_one_minus_r_over_band)
{
    const float band = 0.5f, rs[] = {0.3f, 0.55f, 0.7f, 0.85f, 0.99f, 1.0f, 1.2f};
    const int n = 200000;
    for (size_t k = 0; k < sizeof rs / sizeof rs[0]; k++) {
        int stops = 0;
        for (int i = 0; i < n; i++) {
            uint64_t key = dp_mix64((uint64_t)i * 0x9e3779b97f4a7c15ull + 17);
            float s = pf_blend_scale(key, band);
            CHECK(s > 1.0f - band && s <= 1.0f);
            CHECK(s == pf_blend_scale(key, band));
            stops += rs[k] <= s;
        }
        double want = rs[k] <= 1.0f - band ? 1.0 : rs[k] >= 1.0f ? 0.0 : (1.0 - rs[k]) / band;
        double got = (double)stops / n;
        CHECK(fabs(got - want) < 0.005);
    }
    CHECK(pf_blend_scale(12345, 0.0f) == 1.0f);
}

/* The roulette after a stop keeps the expected transmittance: a ray at T below
 * PF_ROULETTE_T survives with probability T / PF_ROULETTE_T and then carries
 * PF_ROULETTE_T, so the mean over rays is T (within sampling error), for each
 * of a ray's successive draws; a given key and draw always decide alike. */
TEST(roulette_after_a_stop_keeps_the_expected_transmittance)
{
    const float Ts[] = {0.0002f, 0.004f, 0.02f, 0.049f};
    const int n = 200000;
    for (size_t k = 0; k < sizeof Ts / sizeof Ts[0]; k++)
        for (unsigned draw = 1; draw <= 3; draw++) {
            double sum = 0;
            for (int i = 0; i < n; i++) {
                uint64_t key = dp_mix64((uint64_t)i * 0x9e3779b97f4a7c15ull + 99);
                int s = pf_roulette_survives(key, draw, Ts[k]);
                CHECK(s == pf_roulette_survives(key, draw, Ts[k]));
                sum += s ? PF_ROULETTE_T : 0.0;
            }
            double mean = sum / n, sd = sqrt(Ts[k] * (PF_ROULETTE_T - Ts[k]) / n);
            CHECK(fabs(mean - Ts[k]) < 5 * sd + 1e-9);
        }
    /* at or above the threshold a ray always survives */
    CHECK(pf_roulette_survives(1, 1, PF_ROULETTE_T));
}
