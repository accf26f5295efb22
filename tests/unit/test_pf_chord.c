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

/* The power a stop takes, against pow in double: every 1 - alpha a float
 * alpha in [0, 1) gives near 1 (2^-24 apart), a geometric grid down to 2^-24,
 * and chords 0 to 16 (the cap). Within a float's last bit (2^-23 relative)
 * while the exact value is above 2^-120, closer than libm's float formula
 * exp2f(x * log2f(y)) was (its exponent is rounded to a float first); 0 once
 * the exact value is below 2^-127; never above 1; exact where both are exact
 * (powers of two to whole powers). */
TEST(stop_power_is_within_a_float_bit_of_the_exact_power)
{
    double worst = 0.0, worst_libm = 0.0;
    int checked = 0;
    for (int i = 0; i <= 2000; i++) {
        float y = i < 1000 ? 1.0f - (float)i * 0x1p-24f : exp2f(-24.0f * (float)(i - 1000) / 1000.0f);
        for (int j = 0; j <= 160; j++) {
            float x = j < 160 ? (float)j * 0.1f : 16.0f;
            double want = pow((double)y, (double)x);
            float got = pf_pow_unit(y, x), libm = exp2f(x * log2f(y));
            CHECK(got >= 0.0f && got <= 1.0f);
            if (want > 0x1p-120) {
                double rel = fabs((double)got - want) / want, rl = fabs((double)libm - want) / want;
                worst = rel > worst ? rel : worst;
                worst_libm = rl > worst_libm ? rl : worst_libm;
                checked++;
            } else if (want < 0x1p-127) {
                CHECK(got == 0.0f);
            }
        }
    }
    printf("    %d powers checked: worst relative error %.3g (libm's float formula: %.3g)\n", checked, worst,
           worst_libm);
    CHECK_MSG(worst <= 0x1p-23, "worst relative error %.3g", worst);
    CHECK(pf_pow_unit(0.5f, 3.0f) == 0.125f);
    CHECK(pf_pow_unit(0.25f, 2.0f) == 0.0625f);
    CHECK(pf_pow_unit(1.0f, 16.0f) == 1.0f);
    CHECK(pf_pow_unit(0.7f, 0.0f) == 1.0f);
}

/* pf_stop_transmittance for a box at the origin with no gradient (where the
 * gradient rule is the chord rule). */
static float stop_T(int mode, float alpha, const float e[3], dp_vec3 d, float t0, float t1)
{
    static const float lo[3] = {0, 0, 0};
    static const int8_t g[PF_GRAD_BYTES] = {0, 0, 0};
    return pf_stop_transmittance(mode, alpha, lo, e, g, v3(0, 0, 0), d, t0, t1);
}

TEST(chord_transmittance_is_one_minus_alpha_on_the_mean_chord_and_stays_in_unit_interval)
{
    const float cube[3] = {1, 1, 1};
    const float a = 0.6f;
    /* Along an axis every chord through a cube is the mean chord V / A_B = 1. */
    CHECK_NEAR(pf_chord_ratio(cube, v3(1, 0, 0), 2.0f, 3.0f), 1.0, 1e-6);
    CHECK_NEAR(stop_T(PF_TRANSMIT_CHORD, a, cube, v3(0, -3, 0), 1.0f, 1.0f + 1.0f / 3), 0.4, 1e-6);
    /* The main diagonal: chord sqrt 3, mean chord 1 / sqrt 3, so (1 - a)^3. */
    dp_vec3 diag = v3_norm(v3(1, 1, 1));
    CHECK_NEAR(pf_chord_ratio(cube, diag, 5.0f, 5.0f + sqrtf(3.0f)), 3.0, 1e-5);
    CHECK_NEAR(stop_T(PF_TRANSMIT_CHORD, a, cube, diag, 5.0f, 5.0f + sqrtf(3.0f)), 0.064, 1e-5);
    /* Scale-free in the direction's length. */
    CHECK_NEAR(pf_chord_ratio(cube, v3(2, 2, 2), 5.0f, 5.0f + 0.5f), 3.0, 1e-5);
    /* A corner grazed over a short chord sees little of the node. */
    CHECK(stop_T(PF_TRANSMIT_CHORD, a, cube, diag, 5.0f, 5.01f) > 0.98f);
    /* The paper's rule, and the cases that fall back to it or to the ends. */
    CHECK(stop_T(PF_TRANSMIT_FLAT, a, cube, diag, 5.0f, 5.0f + sqrtf(3.0f)) == 1.0f - a);
    const float flat[3] = {1, 0, 1};
    CHECK(stop_T(PF_TRANSMIT_CHORD, a, flat, diag, 5.0f, 5.5f) == 1.0f - a);
    CHECK(isnan(pf_chord_ratio(flat, diag, 5.0f, 5.5f)));
    CHECK(stop_T(PF_TRANSMIT_CHORD, a, cube, diag, 5.0f, 4.0f) == 1.0f - a);
    CHECK(stop_T(PF_TRANSMIT_CHORD, a, cube, diag, NAN, 4.0f) == 1.0f - a);
    CHECK(stop_T(PF_TRANSMIT_CHORD, 0.0f, cube, diag, 5.0f, 6.0f) == 1.0f);
    CHECK(stop_T(PF_TRANSMIT_CHORD, 1.0f, cube, diag, 5.0f, 6.0f) == 0.0f);
    CHECK(stop_T(PF_TRANSMIT_CHORD, 0.5f, cube, diag, 0.0f, 1e30f) == exp2f(-16.0f));
    /* Hostile values: always a number in [0, 1]. */
    const float vals[] = {0.0f, 1e-38f, 1e-7f, 0.5f, 1.0f, 3e38f, INFINITY, -1.0f, NAN};
    const int nv = (int)(sizeof vals / sizeof vals[0]);
    for (int i = 0; i < nv; i++)
        for (int j = 0; j < nv; j++)
            for (int k = 0; k < nv; k++) {
                const float e[3] = {vals[i], vals[j], 1.0f};
                float T = stop_T(PF_TRANSMIT_CHORD, vals[k] < 1.0f ? 0.7f : vals[k], e,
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
        double sum = 0;
        int hits = 0;
        for (int i = 0; i < 200000; i++) {
            dp_ray ray;
            float t0, t1;
            if (!h_line_across_box(&r, v3(0, 0, 0), d, 3.0f, 10.0f, bmin, bmax, &ray, &t0, &t1))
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

/* Mean of a render of s at `rays` rays in mode m (prefiltered with transmittance t, at lambda 1: the
 * rule under test stops there, where "auto" may choose to stop nowhere). */
static double mean_render(dp_scene *s, int effect, int mode, int transmit, int rays)
{
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = effect;
    p.mode = mode;
    p.traverse.transmittance = transmit;
    p.traverse.lambda = 1.0f;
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

TEST(chord_and_gradient_transmittance_remove_the_dark_bias_of_wide_rays_through_hair_and_grass)
{
    /* Wide rays stop at big nodes: composited flat, a node darkens a ray that
     * grazes its corner as much as one through its middle, and rays leaving a
     * surface next to a node mostly graze. The chord rule keeps the mean. In
     * grass the blades taper, so a node's blocking lies low and every node a
     * ray crosses near the ground blocks it more than one it crosses high: the
     * gradient rule weights each chord by that, which the chord rule cannot. */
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
        double grad = mean_render(s, DP_AO, DP_MODE_PREFILTERED, PF_TRANSMIT_GRADIENT, 9) - ref;
        printf("    %s AO, 9 rays, bias against ordinary at 256: gradient %+.4f, chord %+.4f, flat %+.4f\n", names[i],
               grad, chord, flat);
        /* Measured: hair +0.0005 against -0.0102, grass -0.0142 against -0.0247
         * (grass keeps part of its bias with the chord rule). */
        CHECK_MSG(fabs(chord) < 0.65 * fabs(flat), "%s: chord %+.4f vs flat %+.4f", names[i], chord, flat);
        if (i == 0)
            CHECK_MSG(fabs(chord) < 0.003 && fabs(grad) < 0.003, "hair: chord bias %+.4f, gradient %+.4f", chord,
                      grad);
        else
            CHECK_MSG(fabs(grad) < 0.5 * fabs(chord), "grass: gradient %+.4f vs chord %+.4f", grad, chord);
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

/* RMSE and largest difference of a against b over n pixels. */
static void rmse_max(const float *a, const float *b, int n, double *rmse, double *mx)
{
    double s = 0, m = 0;
    for (int i = 0; i < n; i++) {
        double d = fabs((double)a[i] - b[i]);
        s += d * d;
        m = d > m ? d : m;
    }
    *rmse = sqrt(s / n);
    *mx = m;
}

/* Stops next to the origin: a shadow ray leaving a leaf stops, by default,
 * only at nodes at least PF_NEAR_SHADOW diagonals away, which takes the
 * bright and dark outliers of nodes seen from too close out of a bush's
 * penumbrae (RMSE and largest error against a converged ordinary render both
 * fall); AO rays keep near 0 unless the scene asks, so their image is the one
 * of an explicit near 0. */
TEST(shadow_rays_do_not_stop_at_nodes_next_to_their_origin)
{
    dp_scene *s = h_scene_pf(
        "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":30000,\"seed\":3,\"opacity\":0.85,\"height\":3},"
        "{\"procedural\":\"ground\",\"size\":12}],"
        "\"lights\":[{\"type\":\"rect\",\"corner\":[-4.5,6,2],\"u\":[1.5,0,0],\"v\":[0,0,1.5]}],"
        "\"camera\":{\"eye\":[0.8,2.6,4.6],\"look_at\":[0.6,1.2,0],\"fov_deg\":45},"
        "\"effects\":[\"shadow\",\"ao\"],\"ao\":{\"distance\":1}}");
    const int W = 32, H = 24, N = W * H;
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = DP_SHADOW;
    p.width = W;
    p.height = H;
    p.spp = 4;
    p.threads = 2;
    CHECK(pf_near_for_effect(&p.traverse, 1) == PF_NEAR_SHADOW && pf_near_for_effect(&p.traverse, 0) == 0.0f);
    p.mode = DP_MODE_ORDINARY;
    p.rays = 400;
    float *ref = h_render(s, &p, NULL);
    p.mode = DP_MODE_PREFILTERED;
    p.rays = 9;
    float *def = h_render(s, &p, NULL);
    p.traverse.near = 0.0f;
    float *zero = h_render(s, &p, NULL);
    double r_def, m_def, r_zero, m_zero;
    rmse_max(def, ref, N, &r_def, &m_def);
    rmse_max(zero, ref, N, &r_zero, &m_zero);
    printf("    shadow, 9 rays, against ordinary at 400: near 2 RMSE %.4f max %.3f, near 0 RMSE %.4f max %.3f\n", r_def,
           m_def, r_zero, m_zero);
    CHECK(r_def < 0.9 * r_zero);
    CHECK(m_def < m_zero);
    free(ref);
    free(def);
    free(zero);
    /* AO: the default is near 0 */
    p.effect = DP_AO;
    p.traverse.near = PF_NEAR_EFFECT;
    float *a = h_render(s, &p, NULL);
    p.traverse.near = 0.0f;
    float *b = h_render(s, &p, NULL);
    CHECK(!memcmp(a, b, sizeof(float) * (size_t)N));
    free(a);
    free(b);
    dp_scene_free(s);
}
