/* test_lambda_auto.c - prefilter.lambda "auto" (core/render/lambda_auto.h):
 * the choice from a calibration (analytic records), the calibration itself
 * (deterministic across thread counts, no reference needed), renders that use
 * it (the chosen lambda's image bit for bit), and the setting's parsing. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/io/scenefile.h"
#include "core/render/lambda_auto.h"
#include "helpers.h"
#include "test.h"

/* A calibration at 4 x 4 samples: lambda 1 with noise^2 n0 and cost 1, and the
 * other candidates as given. */
static pf_lambda_cal cal_of(double n0, const double noise2[2], const double sys2[2], const double shift[2],
                            const double cost[2])
{
    pf_lambda_cal c;
    memset(&c, 0, sizeof c);
    c.valid = 1;
    c.spp = 4;
    c.rays = 4;
    for (int k = 0; k < PF_LAMBDA_NCAND; k++)
        c.lambda[k] = pf_lambda_candidates[k];
    c.noise2[0] = n0;
    c.cost[0] = 1.0;
    for (int k = 1; k < PF_LAMBDA_NCAND; k++) {
        c.noise2[k] = noise2[k - 1];
        c.sys2[k] = sys2[k - 1];
        c.shift[k] = shift[k - 1];
        c.cost[k] = cost[k - 1];
    }
    return c;
}

TEST(lambda_choice_weighs_noise_at_the_render_rays_against_systematic_error_and_cost)
{
    CHECK(pf_lambda_candidates[0] == 1.0f && pf_lambda_candidates[1] == 0.7f && pf_lambda_candidates[2] == 0.5f);
    /* less noise, no systematic error, cheaper: the smallest lambda */
    pf_lambda_cal c = cal_of(1e-4, (double[]){8e-5, 6e-5}, (double[]){0, 0}, (double[]){0, 0}, (double[]){0.9, 0.8});
    CHECK(dp_lambda_choose(&c, 4, 4) == 0.5f);
    /* a systematic error, which many samples expose (N = spp x rays, noise^2 x 16 / N): at N = 16,
     * E(0.5) = (2e-6 + 6e-5) 0.8 = 4.96e-5 beats E(0.7) = 7.2e-5 and 1e-4; at N = 400, E(0.7) = 2.88e-6
     * beats E(0.5) = 3.52e-6; with a systematic error for 0.7 too (1e-6), at N = 3200 both lose to
     * lambda 1's 5e-7 */
    c = cal_of(1e-4, (double[]){8e-5, 6e-5}, (double[]){0, 2e-6}, (double[]){0, 0}, (double[]){0.9, 0.8});
    CHECK(dp_lambda_choose(&c, 4, 4) == 0.5f);
    CHECK(dp_lambda_choose(&c, 16, 25) == 0.7f);
    c.sys2[1] = 1e-6;
    CHECK(dp_lambda_choose(&c, 64, 50) == 1.0f);
    /* a mean shift past PF_LAMBDA_SHIFT_MAX rules a candidate out, whatever its error */
    c = cal_of(1e-4, (double[]){1e-5, 1e-5}, (double[]){0, 0}, (double[]){-0.0011, 0.0011}, (double[]){1, 1});
    CHECK(dp_lambda_choose(&c, 4, 4) == 1.0f);
    c.shift[1] = -0.0009;
    CHECK(dp_lambda_choose(&c, 4, 4) == 0.7f);
    /* cost counts: less noise bought by 30% more work is no gain at 0.9 x the noise */
    c = cal_of(1e-4, (double[]){9e-5, 9e-5}, (double[]){0, 0}, (double[]){0, 0}, (double[]){1.3, 1.3});
    CHECK(dp_lambda_choose(&c, 4, 4) == 1.0f);
    /* a gain under 5% keeps lambda 1 (PF_LAMBDA_GAIN) */
    c = cal_of(1e-4, (double[]){9.6e-5, 9.7e-5}, (double[]){0, 0}, (double[]){0, 0}, (double[]){1, 1});
    CHECK(dp_lambda_choose(&c, 4, 4) == 1.0f);
    c.noise2[1] = 9.4e-5;
    CHECK(dp_lambda_choose(&c, 4, 4) == 0.7f);
    /* no calibration, or no noise to remove (an opaque scene): lambda 1 */
    c.valid = 0;
    CHECK(dp_lambda_choose(&c, 4, 4) == 1.0f);
    c = cal_of(0.0, (double[]){0, 0}, (double[]){0, 0}, (double[]){0, 0}, (double[]){1, 1});
    CHECK(dp_lambda_choose(&c, 4, 4) == 1.0f);
    /* the exact render measured too: the candidate chosen must predict at most
     * PF_LAMBDA_STOP_GAIN x its noise^2 x cost, its systematic error against
     * lambda 1 included, or no stops */
    CHECK(PF_LAMBDA_STOP_GAIN == 0.8);
    c = cal_of(1e-4, (double[]){8e-5, 6e-5}, (double[]){0, 2e-6}, (double[]){0, 0}, (double[]){0.9, 0.8});
    c.exact_noise2 = 1e-4;
    c.exact_cost = 0.63; /* 0.8 x 6.3e-5 = 5.04e-5 against 0.5's (2e-6 + 6e-5) x 0.8 = 4.96e-5: stops pay */
    CHECK(dp_lambda_choice(&c, 4, 4) == 2 && dp_lambda_choose(&c, 4, 4) == 0.5f);
    c.exact_cost = 0.61; /* 4.88e-5: they would without 0.5's systematic error, not with it */
    CHECK(dp_lambda_choose(&c, 4, 4) == 0.0f);
    CHECK(dp_lambda_choice(&c, 4, 4) == PF_LAMBDA_NO_STOPS && dp_lambda_choose(&c, 4, 4) == 0.0f);
    /* at N = 400 the choice is 0.7 (above): 8e-5 x 0.9 = 7.2e-5 against 0.8 x 1e-4 x 0.91 */
    c.exact_cost = 0.91;
    CHECK(dp_lambda_choose(&c, 16, 25) == 0.7f);
    c.exact_cost = 0.89;
    CHECK(dp_lambda_choose(&c, 16, 25) == 0.0f);
    /* the same noise for more work (nothing stops: an opaque solid, cones too narrow) */
    c = cal_of(1e-4, (double[]){1e-4, 1e-4}, (double[]){0, 0}, (double[]){0, 0}, (double[]){1, 1});
    c.exact_noise2 = 1e-4;
    c.exact_cost = 0.97;
    for (int n = 1; n <= 4096; n *= 4)
        CHECK(dp_lambda_choose(&c, 1, n) == 0.0f);
    /* no noise at all (every pixel lit or in full shadow): nothing to gain, no stops */
    c = cal_of(0.0, (double[]){0, 0}, (double[]){0, 0}, (double[]){0, 0}, (double[]){1, 1});
    c.exact_cost = 0.97;
    CHECK(dp_lambda_choose(&c, 4, 4) == 0.0f);
    /* no exact render measured (exact_cost 0): the candidates alone */
    c.exact_cost = 0.0;
    CHECK(dp_lambda_choose(&c, 4, 4) == 1.0f);
}

static const char *const FOLIAGE =
    "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":30000,\"seed\":4,\"opacity\":0.85,\"branches\":0},"
    "{\"procedural\":\"ground\",\"size\":8}],"
    "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,6,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
    "\"effects\":[\"shadow\",\"ao\"],\"ao\":{\"distance\":0.6},\"prefilter\":{\"lambda\":\"auto\"}}";

/* On free-floating leaves stopping at larger nodes removes noise at little
 * systematic cost, so the calibration picks lambda < 1, the same with 1 and 3
 * threads (fixed seeds, costs in counts, not seconds); a render asking "auto"
 * is the chosen lambda's render bit for bit and reports it. */
TEST(lambda_auto_calibrates_once_per_effect_and_renders_as_the_lambda_it_chose)
{
    dp_scene *s = h_scene_pf(FOLIAGE);
    CHECK(s->prefilter.traverse.lambda == PF_LAMBDA_AUTO);
    dp_error err;
    pf_lambda_cal one, three;
    CHECK(dp_lambda_calibrate(s, DP_SHADOW, 1, &one, &err) == DP_OK);
    CHECK(dp_lambda_calibrate(s, DP_SHADOW, 3, &three, &err) == DP_OK);
    CHECK(one.valid && three.valid);
    for (int k = 0; k < PF_LAMBDA_NCAND; k++)
        CHECK(one.noise2[k] == three.noise2[k] && one.sys2[k] == three.sys2[k] && one.shift[k] == three.shift[k] &&
              one.cost[k] == three.cost[k]);
    printf("    foliage shadow: noise %.5f / %.5f / %.5f, sys %.5f / %.5f, shift %+.5f / %+.5f, cost %.1f / %.1f / "
           "%.1f\n",
           sqrt(one.noise2[0]), sqrt(one.noise2[1]), sqrt(one.noise2[2]), sqrt(one.sys2[1]), sqrt(one.sys2[2]),
           one.shift[1], one.shift[2], one.cost[0], one.cost[1], one.cost[2]);
    /* stopping higher: less noise and less work a ray */
    CHECK(one.noise2[2] < one.noise2[1] && one.noise2[1] < one.noise2[0]);
    CHECK(one.cost[2] < one.cost[0]);
    /* and a larger shift, which the calibration's pruning takes for granted */
    CHECK(fabs(one.shift[2]) >= fabs(one.shift[1]));
    /* and stops pay: the exact render's noise^2 x cost is several times theirs */
    CHECK(one.exact_cost > 0.0 && one.noise2[1] * one.cost[1] < 0.5 * one.exact_noise2 * one.exact_cost);
    CHECK(one.exact_noise2 == three.exact_noise2 && one.exact_cost == three.exact_cost);
    const float chosen = dp_lambda_choose(&one, 2, 9);
    CHECK_MSG(chosen > 0.0f && chosen < 1.0f, "chose %g", chosen);

    pf_lambda_cal none;
    dp_lambda_calibration(s, DP_SHADOW, &none);
    CHECK(!none.valid); /* nothing measured before a render asks */
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = DP_SHADOW;
    p.width = 24;
    p.height = 18;
    p.spp = 2;
    p.rays = 9;
    p.threads = 2;
    dp_render_stats st;
    float *autoimg = h_render(s, &p, &st);
    CHECK(st.lambda == chosen);
    /* below lambda 1, half the scene's band */
    const int ck = dp_lambda_choice(&one, 2, 9);
    const float band = ck > 0 ? p.traverse.band * PF_LAMBDA_AUTO_BAND : p.traverse.band;
    CHECK(ck > 0 && one.lambda[ck] == chosen && st.band == band && band == 0.25f);
    dp_lambda_calibration(s, DP_SHADOW, &none);
    CHECK(none.valid && none.noise2[0] == one.noise2[0]); /* kept in the scene */
    p.traverse.lambda = chosen;
    p.traverse.band = band;
    float *fixed = h_render(s, &p, &st);
    CHECK(!memcmp(autoimg, fixed, sizeof(float) * 24 * 18));
    CHECK(st.lambda == chosen);
    p.traverse.lambda = 1.0f;
    p.traverse.band = 0.5f;
    float *one_img = h_render(s, &p, &st);
    CHECK(memcmp(autoimg, one_img, sizeof(float) * 24 * 18) != 0);
    /* AO has its own calibration */
    dp_lambda_calibration(s, DP_AO, &none);
    CHECK(!none.valid);
    p.effect = DP_AO;
    p.traverse.lambda = PF_LAMBDA_AUTO;
    free(h_render(s, &p, &st));
    dp_lambda_calibration(s, DP_AO, &none);
    CHECK(none.valid && st.lambda > 0.0f);
    /* ordinary mode never calibrates nor reports a lambda */
    p.mode = DP_MODE_ORDINARY;
    free(h_render(s, &p, &st));
    CHECK(st.lambda == 0.0f);
    free(autoimg);
    free(fixed);
    free(one_img);
    dp_scene_free(s);
}

/* The bench's grass (AO from the ground into tapered blades): lambda 0.7
 * would darken the image (README, "Choosing lambda per scene"), which the
 * calibration sees as a mean shift (0.5 is then not rendered), and at lambda
 * 1 the noise its stops remove does not pay for their work: auto stops
 * nowhere, and the render is the ordinary one bit for bit, its plan saying
 * why. An opaque closed mesh has no node to stop at: the same. */
static void check_no_stops(dp_scene *s, int effect, const pf_lambda_cal *c)
{
    CHECK(dp_lambda_choose(c, 25, 9) == 0.0f && dp_lambda_choose(c, 4, 100) == 0.0f);
    CHECK(c->exact_cost > 0.0 && !(c->noise2[0] * c->cost[0] <= PF_LAMBDA_STOP_GAIN * c->exact_noise2 * c->exact_cost));
    s->lambda_cal[effect == DP_SHADOW ? 1 : 0] = *c; /* as the first render would have measured it */
    s->lambda_cal[effect == DP_SHADOW ? 1 : 0].tried = 1;
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = effect;
    p.width = 20;
    p.height = 15;
    p.spp = 2;
    p.rays = 9;
    p.threads = 2;
    CHECK(p.traverse.lambda == PF_LAMBDA_AUTO && p.mode == DP_MODE_PREFILTERED);
    dp_plan plan;
    dp_render_plan(s, &p, &plan);
    CHECK(!plan.prefiltered && plan.no_stops && strstr(plan.notes, "lambda auto measured no gain"));
    dp_render_stats st;
    float *a = h_render(s, &p, &st);
    CHECK(st.lambda == 0.0f && st.terminated_at_nodes == 0);
    p.mode = DP_MODE_ORDINARY;
    float *o = h_render(s, &p, &st);
    CHECK(a && o && !memcmp(a, o, sizeof(float) * 20 * 15));
    free(a);
    free(o);
}

TEST(lambda_auto_stops_nowhere_where_stops_do_not_pay_and_keeps_the_shift_limit)
{
    dp_error err;
    dp_scene *g = dp_scene_load_file("tests/bench/scenes/grass.json", &err);
    CHECK_MSG(g, "%s", err.message);
    CHECK(dp_scene_prepare(g, 2, NULL, &err) == DP_OK);
    pf_lambda_cal c;
    CHECK(dp_lambda_calibrate(g, DP_AO, 2, &c, &err) == DP_OK);
    printf("    grass AO: shift %+.5f at 0.7 (the limit %g); noise^2 x cost at 1: %.3g, exact: %.3g\n", c.shift[1],
           PF_LAMBDA_SHIFT_MAX, c.noise2[0] * c.cost[0], c.exact_noise2 * c.exact_cost);
    /* past the limit at 0.7: 0.5 (which moves it further) is not rendered */
    CHECK(c.shift[1] < -PF_LAMBDA_SHIFT_MAX && isnan(c.shift[2]));
    check_no_stops(g, DP_AO, &c);
    dp_scene_free(g);
    dp_scene *b = h_scene_pf("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":12}],"
                             "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,3,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
                             "\"effects\":[\"shadow\"],\"prefilter\":{\"lambda\":\"auto\"}}");
    CHECK(dp_lambda_calibrate(b, DP_SHADOW, 2, &c, &err) == DP_OK);
    CHECK(c.noise2[0] == c.exact_noise2); /* nothing stopped: lambda 1's image is the exact one */
    check_no_stops(b, DP_SHADOW, &c);
    dp_scene_free(b);
}

TEST(lambda_auto_is_the_default_parsed_kept_in_scene_files_and_anything_else_refused)
{
    const char *bad[] = {"\"Auto\"", "\"fast\"", "\"\"", "-1", "65", "true"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        char json[256];
        snprintf(json, sizeof json, "{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,0]}],\"effects\":[\"ao\"],"
                                    "\"prefilter\":{\"lambda\":%s}}",
                 bad[i]);
        dp_error err;
        dp_error_clear(&err);
        dp_scene *s = dp_scene_parse(json, strlen(json), NULL, &err);
        CHECK_MSG(!s && !strcmp(err.field, "prefilter.lambda"), "lambda %s: field '%s'", bad[i], err.field);
        dp_scene_free(s);
    }
    /* "auto" is the default: a prefilter block without lambda, or none at all;
     * a number named is kept */
    const char *blocks[] = {"", ",\"prefilter\":{}", ",\"prefilter\":{\"band\":0.5}", ",\"prefilter\":{\"lambda\":1}",
                            ",\"prefilter\":{\"lambda\":0}"};
    const float want[] = {PF_LAMBDA_AUTO, PF_LAMBDA_AUTO, PF_LAMBDA_AUTO, 1.0f, 0.0f};
    for (int i = 0; i < 5; i++) {
        char json[256];
        snprintf(json, sizeof json, "{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,0]}],\"effects\":[\"ao\"]%s}",
                 blocks[i]);
        dp_error err;
        dp_scene *d = dp_scene_parse(json, strlen(json), NULL, &err);
        CHECK_MSG(d, "%s: %s", blocks[i], err.message);
        if (d)
            CHECK_MSG(d->prefilter.traverse.lambda == want[i], "%s: lambda %g", blocks[i], d->prefilter.traverse.lambda);
        dp_scene_free(d);
    }
    /* a scene file of an "auto" scene reads back "auto" */
    dp_scene *s = h_scene_pf(FOLIAGE);
    char path[] = "/tmp/dapple_lambda_auto_XXXXXX";
    int fd = mkstemp(path);
    CHECK(fd >= 0);
    close(fd);
    dp_error err;
    CHECK(dp_scenefile_write(s, "lambda-auto", path, &err) == DP_OK);
    dp_scene *r = dp_scenefile_read(path, NULL, &err);
    CHECK_MSG(r, "%s", err.message);
    if (r)
        CHECK(r->prefilter.traverse.lambda == PF_LAMBDA_AUTO);
    unlink(path);
    dp_scene_free(r);
    dp_scene_free(s);
}

/* What a server runs while it prepares a scene: each declared effect whose
 * prefiltered renders take "auto" is calibrated once, as its first render
 * would be (that render then takes the same lambda); one that names a lambda,
 * or declares an effect that never stops at a node, is not. */
TEST(lambda_auto_prepare_calibrates_each_declared_auto_effect_once)
{
    dp_scene *s = h_scene_pf(FOLIAGE);
    CHECK(dp_lambda_auto_prepare(s, 2) == 2);
    pf_lambda_cal c[2];
    dp_lambda_calibration(s, DP_SHADOW, &c[0]);
    dp_lambda_calibration(s, DP_AO, &c[1]);
    CHECK(c[0].valid && c[1].valid);
    CHECK(dp_lambda_auto_prepare(s, 2) == 0); /* measured already */
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = DP_SHADOW;
    p.width = 16;
    p.height = 12;
    dp_render_stats st;
    free(h_render(s, &p, &st));
    CHECK(st.lambda == dp_lambda_choose(&c[0], p.spp, p.rays));
    dp_scene_free(s);
    /* a lambda named: nothing to calibrate; an AO-only scene: only AO */
    const char *fixed = "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":2000,\"seed\":4}],"
                        "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,6,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
                        "\"effects\":[\"shadow\",\"ao\"],\"prefilter\":{\"lambda\":1}}";
    s = h_scene_pf(fixed);
    CHECK(dp_lambda_auto_prepare(s, 2) == 0);
    dp_scene_free(s);
    s = h_scene_pf("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":2000,\"seed\":4}],\"effects\":[\"ao\"]}");
    CHECK(dp_lambda_auto_prepare(s, 2) == 1);
    dp_lambda_calibration(s, DP_SHADOW, &c[0]);
    CHECK(!c[0].tried);
    dp_scene_free(s);
}
