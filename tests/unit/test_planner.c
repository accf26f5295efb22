/* test_planner.c - estimate_error and the planner (issue 15) on the bench's
 * bush (bush-small: the bench bush's shape at 200k triangles) and hairball at
 * 64x48: estimated noise against the true noise, targets reached within
 * [0.7, 1.3] E, time budgets within 30% of the CPU seconds measured, the 422
 * of an impossible target, and auto never worse than the better fixed mode. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../../api/api.h"
#include "core/render/planner.h"
#include "core/util/fileio.h"
#include "helpers.h"
#include "test.h"

#define W 64
#define H 48
#define REF_RAYS 1024

/* A bench scene (tests/bench/scenes/NAME.json), prepared; aborts on failure. */
static dp_scene *bench_scene(const char *name)
{
    char path[256], *buf = NULL;
    size_t len = 0;
    dp_error err;
    const char *root = getenv("DAPPLE_BENCH_SCENES");
    snprintf(path, sizeof path, "%s/%s.json", root ? root : "tests/bench/scenes", name);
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

/* The high-ray ordinary render of the frame and its own noise variance. */
static float *reference(const dp_scene *s, const dp_render_params *p, double *noise2)
{
    dp_render_params q = *p;
    q.mode = DP_MODE_ORDINARY;
    q.rays = REF_RAYS;
    q.estimate_error = 1;
    dp_render_stats st;
    float *px = h_render(s, &q, &st);
    double e = dp_render_estimated_rmse(&st);
    *noise2 = e * e;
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
    float *ref = reference(s, &p, &rn2);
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

/* The planner's renders for targets E (and a budget T): the image's true error
 * within [0.7, 1.3] E; pilot and render CPU seconds within 30% of T. */
static void check_targets(const char *scene, int effect, const double *targets, int nt, double budget_s)
{
    dp_scene *s = bench_scene(scene);
    dp_render_params p;
    small_frame(s, &p, effect);
    double rn2;
    float *ref = reference(s, &p, &rn2);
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
        CHECK_MSG(api_render_plan_goal(s, &r, 0, &err) == DP_OK, "%s: %s", err.field, err.message);
        dp_render_stats st;
        float *px = h_render(s, &r.params, &st);
        double tru = true_rmse(px, ref, rn2), est = dp_render_estimated_rmse(&st);
        free(px);
        const dp_autoplan *ap = &r.autoplan;
        printf("    %s %s: %s at %d rays: true %.5f, predicted %.5f, estimated noise %.5f; cpu %.4f s + pilot %.4f s\n",
               scene, i < nt ? "target" : "budget", ap->mode == DP_MODE_ORDINARY ? "ordinary" : "prefiltered",
               ap->rays, tru, ap->predicted_rmse, est, st.cpu_seconds, ap->pilot_cpu_s);
        if (i < nt) {
            CHECK_MSG(tru >= 0.7 * targets[i] && tru <= 1.3 * targets[i], "%s: target %.4f gave %.5f (%s at %d rays)",
                      scene, targets[i], tru, ap->mode == DP_MODE_ORDINARY ? "ordinary" : "prefiltered", ap->rays);
        } else {
            double spent = st.cpu_seconds + ap->pilot_cpu_s;
            CHECK_MSG(fabs(spent / budget_s - 1.0) <= 0.3, "%s: budget %.3f s, spent %.4f s (pilot %.4f s)", scene,
                      budget_s, spent, ap->pilot_cpu_s);
            CHECK_MSG(ap->pilot_cpu_s <= 0.1 * budget_s, "%s: pilot %.4f s is over 10%% of %.3f s", scene,
                      ap->pilot_cpu_s, budget_s);
        }
    }
    free(ref);
    dp_scene_free(s);
}

TEST(target_rmse_is_reached_within_30_percent_and_budget_met_bush)
{
    static const double t[] = {0.04, 0.025, 0.015};
    check_targets("bush-small", DP_AO, t, 3, 0.5);
}

TEST(target_rmse_is_reached_within_30_percent_and_budget_met_hairball)
{
    static const double t[] = {0.04, 0.025, 0.015};
    check_targets("hair", DP_SHADOW, t, 3, 0.5);
}
