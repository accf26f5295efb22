/* test_planner.c - estimate_error and the planner (issue 15) on the bench's
 * bush (bush-small: the bench bush's shape at 200k triangles) and hairball at
 * 64x48: estimated noise against the true noise, targets reached within
 * [0.7, 1.3] E, time budgets within 30% of the CPU seconds measured, the 422
 * of an impossible target, and auto never worse than the better fixed mode. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../../api/api.h"
#include "core/render/planner.h"
#include "core/util/clock.h"
#include "core/util/fileio.h"
#include "helpers.h"
#include "test.h"

#define W 64
#define H 48

/* A bench scene (tests/bench/scenes/NAME.json), prepared; aborts on failure. */
static dp_scene *bench_scene(const char *name)
{
    char path[256], *buf = NULL;
    size_t len = 0;
    dp_error err;
    /* Beside tests/data (DAPPLE_TESTDATA) when the runner is told where that is. */
    const char *data = getenv("DAPPLE_TESTDATA");
    if (data && *data)
        snprintf(path, sizeof path, "%s/../bench/scenes/%s.json", data, name);
    else
        snprintf(path, sizeof path, "tests/bench/scenes/%s.json", name);
    if (dp_read_file(path, 1 << 20, "scene", &buf, &len, &err) != DP_OK) {
        fprintf(stderr, "    %s: %s\n", path, err.message);
        exit(3);
    }
    dp_scene *s = h_scene_pf(buf);
    free(buf);
    return s;
}

static void small_frame(const dp_scene *s, dp_render_params *p, int effect)
{
    dp_render_defaults(s, p);
    p->effect = effect;
    p->width = W;
    p->height = H;
    p->spp = 1;
    p->threads = 2;
}

/* Mean over the frame of (a - b)^2. */
static double msd(const float *a, const float *b, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += ((double)a[i] - b[i]) * ((double)a[i] - b[i]);
    return s / n;
}

/* Rays of the reference: the hairball's cost 4x the bush's, so it has fewer
 * (its noise is removed in quadrature either way). */
static int ref_rays(const char *scene) { return strcmp(scene, "hair") ? 512 : 256; }

/* The high-ray ordinary render of the frame and its own noise variance. */
static float *reference(const dp_scene *s, const dp_render_params *p, int rays, double *noise2, dp_render_stats *out)
{
    dp_render_params q = *p;
    q.mode = DP_MODE_ORDINARY;
    q.rays = rays;
    q.estimate_error = 1;
    dp_render_stats st;
    float *px = h_render(s, &q, &st);
    double e = dp_render_estimated_rmse(&st);
    *noise2 = e * e;
    if (out)
        *out = st;
    return px;
}

/* The true error of image px against the expectation: its RMSE against the
 * reference, less the reference's own noise. */
static double true_rmse(const float *px, const float *ref, double ref_noise2)
{
    return sqrt(fmax(0.0, msd(px, ref, W * H) - ref_noise2));
}

/* A plain estimate_error render of p in mode m at n rays: image, stats. */
static float *render_halves(const dp_scene *s, const dp_render_params *p, dp_mode m, int n, dp_render_stats *st)
{
    dp_render_params q = *p;
    q.mode = m;
    q.rays = n;
    q.estimate_error = 1;
    return h_render(s, &q, st);
}

/* Ordinary renders: their error against the reference is all noise, so the
 * halves' estimate must match it. */
static void check_estimate(const char *scene, int effect)
{
    dp_scene *s = bench_scene(scene);
    dp_render_params p;
    small_frame(s, &p, effect);
    double rn2;
    float *ref = reference(s, &p, ref_rays(scene), &rn2, NULL);
    static const int rays[] = {4, 16, 64};
    for (int i = 0; i < 3; i++) {
        dp_render_stats st;
        float *px = render_halves(s, &p, DP_MODE_ORDINARY, rays[i], &st);
        double est = dp_render_estimated_rmse(&st), tru = true_rmse(px, ref, rn2);
        free(px);
        CHECK_MSG(tru > 0.0 && fabs(est / tru - 1.0) <= 0.25, "%s %s at %d rays: estimated %.5f, true noise %.5f",
                  scene, dp_effect_name(effect), rays[i], est, tru);
    }
    free(ref);
    dp_scene_free(s);
}

TEST(estimated_rmse_agrees_with_true_noise_bush)
{
    check_estimate("bush-small", DP_AO);
}

TEST(estimated_rmse_agrees_with_true_noise_hairball)
{
    check_estimate("hair", DP_SHADOW);
}

/* For qsort: doubles in increasing order. */
static int by_value(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#define BUDGET_TRIES 5

/* The planner's renders for targets E (and a budget T): the image's true error
 * within [0.7, 1.3] E; pilot and render CPU seconds within 30% of T. */
static void check_targets(const char *scene, int effect, const double *targets, int nt)
{
    dp_scene *s = bench_scene(scene);
    dp_render_params p;
    small_frame(s, &p, effect);
    double rn2;
    dp_render_stats ref_st;
    float *ref = reference(s, &p, ref_rays(scene), &rn2, &ref_st);
    /* The budget: the reference's CPU time, so that it is as many rays
     * in a sanitized build as in an optimized one. */
    double budget_s = ref_st.cpu_seconds;
    for (int i = 0; i <= nt; i++) {
        api_render_req r;
        memset(&r, 0, sizeof r);
        r.params = p;
        r.params.estimate_error = 1;
        r.goal.fixed_mode = -1;
        if (i < nt) {
            r.goal.kind = DP_GOAL_TARGET_RMSE;
            r.goal.target_rmse = targets[i];
        } else {
            r.goal.kind = DP_GOAL_TIME_BUDGET;
            r.goal.budget_cpu_s = budget_s;
        }
        dp_error err;
        const api_render_req asked = r;
        dp_render_stats st;
        float *px = NULL;
        if (i < nt) {
            CHECK_MSG(api_render_plan_goal(s, &r, 0, &err) == DP_OK, "%s: %s", err.field, err.message);
            px = h_render(s, &r.params, &st);
        } else {
            /* The plan prices rays by the pilot's CPU seconds, and the render
             * spends them seconds later: on a shared machine the speed moves in
             * between (neighbours, caches, frequency). CI runs saw one try's
             * render 1.6x slower than its pilot, and the speed swing 0.14 <->
             * 0.22 s on a fixed render every second or two, so that no probe
             * before the pilot and after the render told a steady try from one
             * that was not. So the budget is judged by the median over five
             * plans and renders: a swing moves a try, not the median, unless it
             * moves three of the five the same way. */
            double ratio[BUDGET_TRIES], pilot_share[BUDGET_TRIES];
            for (int k = 0; k < BUDGET_TRIES; k++) {
                r = asked;
                CHECK_MSG(api_render_plan_goal(s, &r, 0, &err) == DP_OK, "%s: %s", err.field, err.message);
                free(px);
                px = h_render(s, &r.params, &st);
                const double spent = st.cpu_seconds + r.autoplan.pilot_cpu_s;
                ratio[k] = spent / budget_s;
                pilot_share[k] = r.autoplan.pilot_cpu_s / budget_s;
                printf("    %s budget: spent %.4f s of %.3f s (%.2fx; plan %.4f s, pilot %.4f s) at %d rays\n", scene,
                       spent, budget_s, ratio[k], r.autoplan.predicted_cpu_s + r.autoplan.pilot_cpu_s,
                       r.autoplan.pilot_cpu_s, r.autoplan.rays);
            }
            qsort(ratio, BUDGET_TRIES, sizeof ratio[0], by_value);
            qsort(pilot_share, BUDGET_TRIES, sizeof pilot_share[0], by_value);
            const double med = ratio[BUDGET_TRIES / 2], pilot_med = pilot_share[BUDGET_TRIES / 2];
            CHECK_MSG(fabs(med - 1.0) <= 0.3, "%s: the median of %d tries spent %.2fx the budget of %.3f s (tries "
                      "%.2f to %.2f)", scene, BUDGET_TRIES, med, budget_s, ratio[0], ratio[BUDGET_TRIES - 1]);
            CHECK_MSG(pilot_med <= 0.1, "%s: the median pilot took %.0f%% of %.3f s, over 10%%", scene,
                      100.0 * pilot_med, budget_s);
        }
        double tru = true_rmse(px, ref, rn2), est = dp_render_estimated_rmse(&st);
        free(px);
        const dp_autoplan *ap = &r.autoplan;
        printf("    %s %s: %s at %d rays: true %.5f, predicted %.5f, estimated noise %.5f; cpu %.4f s (predicted %.4f s) + "
               "pilot %.4f s\n", scene, i < nt ? "target" : "budget", ap->mode == DP_MODE_ORDINARY ? "ordinary" :
               "prefiltered", ap->rays, tru, ap->predicted_rmse, est, st.cpu_seconds, ap->predicted_cpu_s, ap->pilot_cpu_s);
        if (i < nt) {
            CHECK_MSG(tru >= 0.7 * targets[i] && tru <= 1.3 * targets[i], "%s: target %.4f gave %.5f (%s at %d rays)",
                      scene, targets[i], tru, ap->mode == DP_MODE_ORDINARY ? "ordinary" : "prefiltered", ap->rays);
        }
    }
    free(ref);
    dp_scene_free(s);
}

TEST(target_rmse_is_reached_within_30_percent_and_budget_met_bush)
{
    static const double t[] = {0.04, 0.025, 0.015};
    check_targets("bush-small", DP_AO, t, 3);
}

TEST(target_rmse_is_reached_within_30_percent_and_budget_met_hairball)
{
    static const double t[] = {0.05, 0.035, 0.025};
    check_targets("hair", DP_SHADOW, t, 3);
}

TEST(impossible_target_is_422_naming_target_rmse_with_the_floor)
{
    dp_scene *s = bench_scene("bush-small");
    dp_render_params p;
    small_frame(s, &p, DP_AO);
    api_render_req r;
    memset(&r, 0, sizeof r);
    r.params = p;
    r.params.estimate_error = 1;
    r.goal.kind = DP_GOAL_TARGET_RMSE;
    r.goal.target_rmse = 1e-4;
    r.goal.fixed_mode = -1;
    dp_error err;
    CHECK(api_render_plan_goal(s, &r, 0, &err) == DP_ERR_UNPROCESSABLE);
    CHECK(!strcmp(err.field, "target_rmse"));
    CHECK_MSG(strstr(err.message, "smallest reachable error") && strstr(err.message, "s CPU"), "%s", err.message);
    api_response res;
    api_response_init(&res);
    api_error_from_dp(&res, &err);
    CHECK(res.status == 422 && strstr(res.body, "\"field\":\"target_rmse\""));
    api_response_free(&res);
    /* The same target is reachable once the limits allow the rays: a small frame at 1e-4 never is, but a
     * limit on total rays makes an easy target impossible too. */
    r.params = p;
    r.params.estimate_error = 1;
    r.goal.target_rmse = 0.01;
    CHECK(api_render_plan_goal(s, &r, (uint64_t)W * H * 1 * 9, &err) == DP_ERR_UNPROCESSABLE);
    CHECK(!strcmp(err.field, "target_rmse"));
    dp_scene_free(s);
}

/* Mode auto at the rays asked: the mode it picks has the lower true error of
 * prefiltered at those rays and ordinary in the same predicted time (within a
 * factor tol: 1.1, the pilot's resolution, where the modes are clearly apart;
 * near ties below), and ordinary's count is a full stratified grid. */
static void check_auto(const char *scene, int effect, int rays, double tol)
{
    dp_scene *s = bench_scene(scene);
    dp_render_params p;
    small_frame(s, &p, effect);
    double rn2;
    float *ref = reference(s, &p, ref_rays(scene), &rn2, NULL);
    api_render_req r;
    memset(&r, 0, sizeof r);
    r.params = p;
    r.params.rays = rays;
    r.goal.kind = DP_GOAL_AUTO_MODE;
    r.goal.fixed_mode = -1;
    dp_error err;
    CHECK_MSG(api_render_plan_goal(s, &r, 0, &err) == DP_OK, "%s", err.message);
    const dp_autoplan *ap = &r.autoplan;
    CHECK(ap->other_rays > 0);
    /* A plain render's ordinary count fills its CMJ grid (m = ceil(sqrt n), k = ceil(n / m), n = m k). */
    int ord = ap->mode == DP_MODE_ORDINARY ? ap->rays : ap->other_rays, m = (int)ceil(sqrt((double)ord));
    CHECK_MSG(ord <= 2 || ord == m * ((ord + m - 1) / m), "%s: ordinary at %d rays leaves grid cells empty", scene, ord);
    dp_render_stats st;
    /* both at the plan's stop rule (prefilter.lambda "auto" plans at 1) */
    p.traverse = r.params.traverse;
    CHECK(p.traverse.lambda == 1.0f);
    float *a = render_halves(s, &p, ap->mode, ap->rays, &st);
    float *b = render_halves(s, &p, ap->other_mode, ap->other_rays, &st);
    double ea = true_rmse(a, ref, rn2), eb = true_rmse(b, ref, rn2);
    printf("    %s auto at %d rays: %s at %d (true %.5f), not %s at %d (true %.5f)\n", scene, rays,
           ap->mode ? "ordinary" : "prefiltered", ap->rays, ea, ap->other_mode ? "ordinary" : "prefiltered",
           ap->other_rays, eb);
    free(a);
    free(b);
    free(ref);
    CHECK_MSG(ea <= tol * eb, "%s: auto's pick has error %.5f, the other mode %.5f", scene, ea, eb);
    dp_scene_free(s);
}

TEST(mode_auto_picks_the_lower_error_at_equal_time_bush)
{
    check_auto("bush-small", DP_AO, 8, 1.1);
}

/* Close too where the build is slow: in the sanitizer build on an AMD EPYC
 * VM ordinary got 20 to 36 rays in prefiltered's 16 rays' time (errors 0.0449
 * to 0.0306 against prefiltered's 0.0415), so the same 20% as at 4 rays
 * (below); and once only 16 (0.0501, 1.21x: the instrumented code's CPU
 * time per ray, not the release build's, priced the modes). The sanitizer
 * build is held to 35%, the release build to 20%. */
#if defined(__SANITIZE_ADDRESS__)
#define HAIR16_TOL 1.35
#else
#define HAIR16_TOL 1.2
#endif
TEST(mode_auto_picks_the_lower_error_at_equal_time_hairball)
{
    check_auto("hair", DP_SHADOW, 16, HAIR16_TOL);
}

/* The pilot's pixels are the full render's: a strided render on the same
 * streams gives the same values at the tiles it renders, and the halves'
 * image is identical whatever the threads and tiles. */
TEST(strided_and_halved_renders_keep_the_full_renders_pixels)
{
    dp_scene *s = h_scene_pf("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":3000,\"seed\":2,\"opacity\":0.85},"
                             "{\"procedural\":\"ground\",\"size\":8}],\"effects\":[\"ao\"],\"ao\":{\"distance\":1}}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = 40;
    p.height = 24;
    p.spp = 2;
    p.rays = 6;
    p.estimate_error = 1;
    p.threads = 1;
    dp_render_stats s1, s2, s3;
    float *full = h_render(s, &p, &s1);
    dp_render_params q = p;
    q.threads = 3;
    q.tile_size = 5;
    float *other = h_render(s, &q, &s2);
    CHECK(memcmp(full, other, sizeof(float) * 40 * 24) == 0);
    CHECK_NEAR(dp_render_estimated_rmse(&s1), dp_render_estimated_rmse(&s2), 1e-9);
    CHECK(dp_render_estimated_rmse(&s1) > 0.0);
    q = p;
    q.tile_size = 4;
    q.tile_stride = 7;
    float *sparse = malloc(sizeof(float) * 40 * 24);
    for (int i = 0; i < 40 * 24; i++)
        sparse[i] = -1.0f;
    dp_error err;
    CHECK(dp_render(s, &q, sparse, &s3, &err) == DP_OK);
    int rendered = 0;
    for (int i = 0; i < 40 * 24; i++) {
        if (sparse[i] < 0.0f)
            continue;
        CHECK(sparse[i] == full[i]);
        rendered++;
    }
    CHECK(rendered == (int)s3.pixels && rendered == 16 * ((60 + 6) / 7));
    /* Packed (the pilot's buffers): only the rendered tiles' slots, the same values. */
    q.tile_packed = 1;
    float *packed = malloc(sizeof(float) * 16 * ((60 + 6) / 7));
    for (int i = 0; i < 16 * ((60 + 6) / 7); i++)
        packed[i] = -1.0f;
    CHECK(dp_render(s, &q, packed, &s3, &err) == DP_OK);
    int same = 0;
    for (int t = 0; t < 60; t += 7)
        for (int k = 0; k < 16; k++) {
            int x = (t % 10) * 4 + k % 4, y = (t / 10) * 4 + k / 4;
            same += packed[(t / 7) * 16 + k] == full[y * 40 + x];
        }
    CHECK(same == 16 * ((60 + 6) / 7));
    free(packed);
    /* The halves' image is the mean of its halves, so it is no plain render's: but
     * without estimate_error a render is what it always was. */
    q = p;
    q.estimate_error = 0;
    float *plain = h_render(s, &q, &s3);
    CHECK(memcmp(full, plain, sizeof(float) * 40 * 24) != 0);
    CHECK(dp_render_estimated_rmse(&s3) == 0.0);
    free(full);
    free(other);
    free(sparse);
    free(plain);
    dp_scene_free(s);
}

static dp_status parse(const dp_scene *s, const char *json, api_render_req *r, dp_error *err)
{
    dp_error_clear(err);
    cJSON *root = cJSON_Parse(json);
    dp_status st = api_render_parse(root, s, r, err);
    cJSON_Delete(root);
    return st;
}

TEST(planner_fields_are_checked_naming_the_field)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":4}],\"effects\":[\"ao\"]}");
    api_render_req r;
    dp_error err;
    CHECK(parse(s, "{\"target_rmse\":0.01}", &r, &err) == DP_OK);
    CHECK(r.goal.kind == DP_GOAL_TARGET_RMSE && r.goal.target_rmse == 0.01 && r.params.estimate_error &&
          r.goal.fixed_mode == -1);
    CHECK(parse(s, "{\"time_budget_ms\":250,\"mode\":\"ordinary\"}", &r, &err) == DP_OK);
    CHECK(r.goal.kind == DP_GOAL_TIME_BUDGET && fabs(r.goal.budget_cpu_s - 0.25) < 1e-12 &&
          r.goal.fixed_mode == DP_MODE_ORDINARY);
    CHECK(parse(s, "{\"mode\":\"auto\",\"rays\":8}", &r, &err) == DP_OK);
    CHECK(r.goal.kind == DP_GOAL_AUTO_MODE && r.params.rays == 8 && !r.params.estimate_error);
    CHECK(parse(s, "{\"estimate_error\":true,\"rays\":4}", &r, &err) == DP_OK && r.params.estimate_error &&
          r.goal.kind == DP_GOAL_NONE);
    static const struct {
        const char *json, *field;
    } bad[] = {
        {"{\"target_rmse\":0.01,\"rays\":8}", "rays"},
        {"{\"target_rmse\":0.01,\"time_budget_ms\":100}", "time_budget_ms"},
        {"{\"target_rmse\":0}", "target_rmse"},
        {"{\"target_rmse\":2}", "target_rmse"},
        {"{\"target_rmse\":\"small\"}", "target_rmse"},
        {"{\"time_budget_ms\":-5}", "time_budget_ms"},
        {"{\"time_budget_ms\":1e300}", "time_budget_ms"},
        {"{\"target_rmse\":0.01,\"estimate_error\":false}", "estimate_error"},
        {"{\"estimate_error\":1}", "estimate_error"},
        {"{\"estimate_error\":true,\"rays\":1}", "rays"},
        {"{\"mode\":\"best\"}", "mode"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        CHECK_MSG(parse(s, bad[i].json, &r, &err) == DP_ERR_INVALID, "%s passed", bad[i].json);
        CHECK_MSG(!strcmp(err.field, bad[i].field), "%s: field %s, not %s", bad[i].json, err.field, bad[i].field);
    }
    dp_scene_free(s);
}

TEST(pilot_stays_within_the_ray_limit)
{
    dp_scene *s = h_scene_pf("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":500,\"seed\":2},"
                             "{\"procedural\":\"ground\",\"size\":8}],\"effects\":[\"ao\"]}");
    api_render_req r;
    memset(&r, 0, sizeof r);
    dp_render_defaults(s, &r.params);
    r.params.width = 32;
    r.params.height = 24;
    r.params.spp = 64;
    r.params.estimate_error = 1;
    r.goal.kind = DP_GOAL_TARGET_RMSE;
    r.goal.target_rmse = 0.05;
    r.goal.fixed_mode = -1;
    dp_error err;
    /* One 2x2 tile of the pilot at 64 spp traces about 64 x 4 x 250 rays. */
    CHECK(api_render_plan_goal(s, &r, 20000, &err) == DP_ERR_TOO_LARGE && !strcmp(err.field, "spp"));
    dp_pilot pl;
    CHECK(dp_pilot_run(s, &r.params, NULL, 200000, &pl, &err) == DP_OK);
    CHECK(pl.pixels > 0 && (double)pl.pixels * 64 * 250 <= 200000 * 1.05);
    dp_scene_free(s);
}

/* A pilot runs inside a server's render job: its renders stop, with
 * DP_ERR_CANCELLED, when the job's cancel flag is set or its deadline
 * (--max-render-seconds) has passed, and a deadline not reached changes nothing. */
TEST(pilot_stops_on_cancel_and_at_its_deadline)
{
    dp_scene *s = h_scene_pf("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":2000,\"seed\":3,\"opacity\":0.85},"
                             "{\"procedural\":\"ground\",\"size\":8}],\"effects\":[\"ao\"]}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = 48;
    p.height = 32;
    p.spp = 1;
    p.estimate_error = 1;
    dp_error err;
    dp_pilot a, b;
    atomic_int cancel;
    atomic_init(&cancel, 1);
    p.cancel = &cancel;
    CHECK(dp_pilot_run(s, &p, NULL, 0, &a, &err) == DP_ERR_CANCELLED);
    atomic_store(&cancel, 0);
    p.deadline = dp_now_seconds() - 1.0;
    CHECK(dp_pilot_run(s, &p, NULL, 0, &a, &err) == DP_ERR_CANCELLED);
    p.deadline = dp_now_seconds() + 3600.0;
    CHECK(dp_pilot_run(s, &p, NULL, 0, &a, &err) == DP_OK);
    p.deadline = 0.0;
    p.cancel = NULL;
    CHECK(dp_pilot_run(s, &p, NULL, 0, &b, &err) == DP_OK);
    CHECK(a.npt == b.npt && a.pixels == b.pixels && a.npt > 0);
    for (int i = 0; i < a.npt && i < b.npt; i++)
        CHECK(a.pt[i].noise2 == b.pt[i].noise2 && a.pt[i].bias2 == b.pt[i].bias2);
    dp_scene_free(s);
}

/* A planned render's pilot is sized for the render it plans: for a loose
 * target on the bench's bush (prefiltered at a few rays) it traces a small
 * part of the rays of the goal-less pilot of the accuracy curve (a reference
 * of fewer rays, no 64-ray point, fewer pixels); for a tight one it keeps the
 * full reference. On the hairball at 4 rays, mode auto's scout already rules
 * prefiltered out (its noise alone costs more than ordinary's), and the
 * runner-up it reports is that scout's. Counts of rays, not seconds. */
TEST(pilot_is_sized_for_the_render_it_plans)
{
    dp_scene *s = bench_scene("bush-small");
    dp_render_params p;
    small_frame(s, &p, DP_AO);
    p.estimate_error = 1;
    dp_error err;
    dp_pilot curve, loose, tight;
    CHECK(dp_pilot_run(s, &p, NULL, 0, &curve, &err) == DP_OK);
    dp_goal g = {.kind = DP_GOAL_TARGET_RMSE, .target_rmse = 0.04, .fixed_mode = -1};
    CHECK(dp_pilot_run(s, &p, &g, 0, &loose, &err) == DP_OK);
    g.target_rmse = 0.005;
    CHECK(dp_pilot_run(s, &p, &g, 0, &tight, &err) == DP_OK);
    printf("    bush-small pilot rays: curve %llu (%llu px, ref %d), target 0.04 %llu (%llu px, ref %d), 0.005 %llu "
           "(%llu px, ref %d)\n", (unsigned long long)curve.rays, (unsigned long long)curve.pixels, curve.ref_rays,
           (unsigned long long)loose.rays, (unsigned long long)loose.pixels, loose.ref_rays,
           (unsigned long long)tight.rays, (unsigned long long)tight.pixels, tight.ref_rays);
    CHECK(curve.ref_rays == DP_PILOT_REF_RAYS && curve.pixels >= DP_PILOT_CURVE_MIN_PIXELS - 64);
    CHECK(loose.ref_rays < DP_PILOT_REF_RAYS && loose.pixels < curve.pixels && !loose.pf_pruned);
    CHECK(loose.rays * 4 < curve.rays);
    CHECK(tight.ref_rays == DP_PILOT_REF_RAYS);
    dp_autoplan ap;
    g.target_rmse = 0.04;
    CHECK(dp_plan_choose(&loose, &p, &g, &ap, &err) == DP_OK && ap.mode == DP_MODE_PREFILTERED);
    dp_scene_free(s);

}

/* The sizing rules on given scouts (no timing in them): a mode whose noise
 * alone costs over DP_PILOT_PRUNE_RATIO x the other's is not piloted (unless
 * asked for, or ordinary cannot reach the target at all); the reference
 * follows the target; the pixels follow the predicted render's cost, within
 * [DP_PILOT_MIN_PIXELS, the curve's]. */
TEST(pilot_design_prunes_and_scales_with_the_target)
{
    dp_render_params p;
    memset(&p, 0, sizeof p);
    p.width = 128;
    p.height = 96;
    p.rays = 4;
    dp_pilot pl;
    memset(&pl, 0, sizeof pl);
    pl.frame_pixels = 128 * 96;
    pl.has_prefiltered = 1;
    int ref, npf;
    double want = 1024;
    /* The hairball's scout at 128x96: prefiltered rays 2x the cost, 0.75x the noise. */
    dp_pilot_scout hair = {.vo = 0.037, .co = 1.2e-6, .vp = 0.028, .cp = 2.4e-6};
    dp_goal g = {.kind = DP_GOAL_AUTO_MODE, .fixed_mode = -1};
    dp_pilot_design(&pl, &p, &g, &hair, &ref, &npf, &want);
    CHECK(pl.pf_pruned && npf == 0 && pl.scout_vp == hair.vp);
    memset(&pl, 0, sizeof pl);
    pl.frame_pixels = 128 * 96;
    pl.has_prefiltered = 1;
    g.fixed_mode = DP_MODE_PREFILTERED; /* asked for: measured whatever it costs */
    want = 1024;
    dp_pilot_design(&pl, &p, &g, &hair, &ref, &npf, &want);
    CHECK(!pl.pf_pruned && npf >= 2);
    /* The bush's: prefiltered as cheap per ray, a sixth of the noise. */
    dp_pilot_scout bush = {.vo = 0.021, .co = 1.1e-6, .vp = 0.0038, .cp = 1.0e-6};
    dp_goal t = {.kind = DP_GOAL_TARGET_RMSE, .target_rmse = 0.04, .fixed_mode = -1};
    int ref_loose, ref_tight, npf_loose, npf_tight;
    double want_loose = 1024, want_tight = 1024;
    memset(&pl, 0, sizeof pl);
    pl.frame_pixels = 128 * 96;
    pl.has_prefiltered = 1;
    dp_pilot_design(&pl, &p, &t, &bush, &ref_loose, &npf_loose, &want_loose);
    CHECK(!pl.pf_pruned && npf_loose == 2 && ref_loose < DP_PILOT_REF_RAYS && want_loose == DP_PILOT_MIN_PIXELS);
    t.target_rmse = 0.002;
    dp_pilot_design(&pl, &p, &t, &bush, &ref_tight, &npf_tight, &want_tight);
    CHECK(!pl.pf_pruned && npf_tight == 3 && ref_tight == DP_PILOT_REF_RAYS && want_tight == 1024);
    /* Out of ordinary's reach (over 4096 rays): prefiltered is measured even at a high price. */
    dp_pilot_scout dear = {.vo = 0.03, .co = 1e-6, .vp = 0.03, .cp = 9e-6};
    t.target_rmse = 0.002;
    memset(&pl, 0, sizeof pl);
    pl.frame_pixels = 128 * 96;
    pl.has_prefiltered = 1;
    want = 1024;
    dp_pilot_design(&pl, &p, &t, &dear, &ref, &npf, &want);
    CHECK(!pl.pf_pruned && npf > 0);
    t.target_rmse = 0.02;
    dp_pilot_design(&pl, &p, &t, &dear, &ref, &npf, &want);
    CHECK(pl.pf_pruned && npf == 0);
}

/* A near tie: prefiltered at 4 rays has error 0.0752, ordinary 0.0872 at 6
 * rays and 0.0672 at 9, and the pilot's measured cost gave ordinary 6 to 9
 * rays in the same CPU time from run to run on one machine (an AMD EPYC VM,
 * the sanitizer build: a timing, not a bug). Either pick is then within the
 * pilot's precision; a pick that loses by more than 20% is not. The bush's
 * case is clear (0.023 against 0.041) and keeps 10%. */
TEST(mode_auto_picks_the_lower_error_at_equal_time_hairball_4_rays)
{
    check_auto("hair", DP_SHADOW, 4, 1.2);
}

/* A strided render (the pilot's) is held to the total-ray limit on the rays it
 * traces, not on the frame's: 1024x1024 at 2048 spp and 16 rays is over 2^34
 * as a whole and by half, a pilot lattice of 256 of its pixels is not. */
TEST(strided_render_is_limited_by_the_rays_it_traces)
{
    dp_scene *s = h_scene_pf("{\"geometry\":[{\"procedural\":\"ground\",\"size\":8}],\"effects\":[\"ao\"]}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = p.height = 1024;
    p.spp = 2048;
    p.rays = 16;
    dp_error err;
    CHECK(dp_render_validate(s, &p, 0, &err) == DP_ERR_TOO_LARGE && !strcmp(err.field, "rays"));
    p.tile_size = 2;
    p.tile_stride = 4099; /* 262144 tiles: 64 of them, 256 pixels */
    CHECK_MSG(dp_render_validate(s, &p, 0, &err) == DP_OK, "%s", err.message);
    p.tile_stride = 2; /* half the frame: still over */
    CHECK(dp_render_validate(s, &p, 0, &err) == DP_ERR_TOO_LARGE);
    dp_scene_free(s);
}
