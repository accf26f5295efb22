/* api_plan.c - accuracy-targeted renders (issue 15): a request's goal
 * (target_rmse, time_budget_ms, mode auto) through the core's pilot and
 * planner into the mode and rays it renders with; the "planner" statistics;
 * the error-vs-time curve of GET /v1/scenes/{id}/accuracy. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "api.h"

static const char *mode_name(dp_mode m) { return m == DP_MODE_ORDINARY ? "ordinary" : "prefiltered"; }

static const char *goal_name(dp_goal_kind k)
{
    switch (k) {
    case DP_GOAL_TARGET_RMSE: return "target_rmse";
    case DP_GOAL_TIME_BUDGET: return "time_budget_ms";
    case DP_GOAL_AUTO_MODE: return "mode_auto";
    default: return "none";
    }
}

dp_status api_render_plan_goal(const dp_scene *s, api_render_req *r, uint64_t max_total_rays, dp_error *err)
{
    dp_autoplan *ap = &r->autoplan;
    memset(ap, 0, sizeof *ap);
    if (r->goal.kind == DP_GOAL_NONE)
        return DP_OK;
    dp_render_params *p = &r->params;
    r->goal.max_total_rays = max_total_rays;
    dp_pilot pilot;
    dp_status st = dp_pilot_run(s, p, &r->goal, max_total_rays ? max_total_rays : DP_MAX_TOTAL_RAYS, &pilot, err);
    if (st != DP_OK)
        return st;
    if ((st = dp_plan_choose(&pilot, p, &r->goal, ap, err)) != DP_OK)
        return st;
    p->mode = ap->mode;
    p->rays = ap->rays;
    p->traverse.lambda = ap->lambda; /* prefilter.lambda "auto": the one the pilot fixed */
    if (p->rays < 2 && p->estimate_error)
        p->rays = 2; /* the halves need two; the plan's cost is that of one more ray */
    return dp_render_validate(s, p, 1, err);
}

cJSON *api_autoplan_json(const dp_autoplan *ap)
{
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return NULL;
    cJSON_AddStringToObject(o, "goal", goal_name(ap->goal));
    cJSON_AddStringToObject(o, "mode", mode_name(ap->mode));
    cJSON_AddNumberToObject(o, "rays", ap->rays);
    cJSON_AddNumberToObject(o, "predicted_rmse", api_json_fixed(ap->predicted_rmse, 6));
    cJSON_AddNumberToObject(o, "predicted_cpu_seconds", api_json_fixed(ap->predicted_cpu_s, 6));
    cJSON_AddNumberToObject(o, "pilot_cpu_seconds", api_json_fixed(ap->pilot_cpu_s, 6));
    cJSON_AddNumberToObject(o, "pilot_pixels", (double)ap->pilot_pixels);
    if (ap->other_rays > 0) {
        cJSON *x = cJSON_AddObjectToObject(o, "runner_up");
        cJSON_AddStringToObject(x, "mode", mode_name(ap->other_mode));
        cJSON_AddNumberToObject(x, "rays", ap->other_rays);
        cJSON_AddNumberToObject(x, "predicted_rmse", api_json_fixed(ap->other_rmse, 6));
        cJSON_AddNumberToObject(x, "predicted_cpu_seconds", api_json_fixed(ap->other_cpu_s, 6));
    }
    cJSON_AddStringToObject(o, "why", ap->why);
    return o;
}

void api_stats_add_plan(cJSON *stats, const dp_autoplan *ap)
{
    if (!stats || ap->goal == DP_GOAL_NONE)
        return;
    cJSON_AddNumberToObject(stats, "predicted_rmse", api_json_fixed(ap->predicted_rmse, 6));
    cJSON_AddNumberToObject(stats, "pilot_seconds", api_json_fixed(ap->pilot_cpu_s, 6));
    cJSON *pl = cJSON_GetObjectItemCaseSensitive(stats, "plan");
    cJSON_AddItemToObject(pl ? pl : stats, "planner", api_autoplan_json(ap));
}

/* Ray counts the curve's fit is sampled at: powers of two up to the limit. */
#define API_CURVE_MAX_RAYS 4096

cJSON *api_accuracy_json(const dp_pilot *pilot, const dp_render_params *p)
{
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return NULL;
    cJSON_AddStringToObject(o, "effect", dp_effect_name(p->effect));
    cJSON_AddNumberToObject(o, "width", p->width);
    cJSON_AddNumberToObject(o, "height", p->height);
    cJSON_AddNumberToObject(o, "spp", p->spp);
    cJSON_AddNumberToObject(o, "pilot_pixels", (double)pilot->pixels);
    cJSON_AddNumberToObject(o, "pilot_cpu_seconds", api_json_fixed(pilot->cpu_seconds, 6));
    cJSON_AddNumberToObject(o, "reference_rays", pilot->ref_rays);
    cJSON_AddStringToObject(o, "error", "rmse against the ordinary expectation (noise from halves, bias against "
                                        "the reference), per pixel");
    cJSON_AddStringToObject(o, "seconds", "cpu seconds of the whole frame, predicted from the pilot's cost");
    cJSON *modes = cJSON_AddObjectToObject(o, "modes");
    for (int m = 0; m < 2; m++) {
        dp_mode mode = m == 0 ? DP_MODE_PREFILTERED : DP_MODE_ORDINARY;
        if (mode == DP_MODE_PREFILTERED && !pilot->has_prefiltered) {
            cJSON_AddNullToObject(modes, "prefiltered");
            continue;
        }
        cJSON *mo = cJSON_AddObjectToObject(modes, mode_name(mode));
        cJSON *pts = cJSON_AddArrayToObject(mo, "points");
        for (int i = 0; i < pilot->npt; i++) {
            const dp_pilot_point *pt = &pilot->pt[i];
            if (pt->mode != mode)
                continue;
            cJSON *x = cJSON_CreateObject();
            cJSON_AddNumberToObject(x, "rays", pt->rays);
            cJSON_AddNumberToObject(x, "rmse", api_json_fixed(sqrt(pt->noise2 + pt->bias2), 6));
            cJSON_AddNumberToObject(x, "noise", api_json_fixed(sqrt(pt->noise2), 6));
            cJSON_AddNumberToObject(x, "bias", api_json_fixed(sqrt(pt->bias2), 6));
            cJSON_AddNumberToObject(x, "seconds", api_json_fixed(pt->cpu_per_pixel * (double)pilot->frame_pixels, 6));
            cJSON_AddItemToArray(pts, x);
        }
        cJSON *fit = cJSON_AddArrayToObject(mo, "fit");
        for (int n = 1; n <= API_CURVE_MAX_RAYS; n *= 2) {
            double t, e = dp_pilot_predict(pilot, mode, n, &t);
            cJSON *x = cJSON_CreateObject();
            cJSON_AddNumberToObject(x, "rays", n);
            cJSON_AddNumberToObject(x, "rmse", api_json_fixed(e, 6));
            cJSON_AddNumberToObject(x, "seconds", api_json_fixed(t, 6));
            cJSON_AddItemToArray(fit, x);
        }
    }
    return o;
}

const char *api_plan_text_goal(const dp_autoplan *ap, char *buf, size_t n)
{
    size_t len = strlen(buf);
    if (ap->goal != DP_GOAL_NONE && len < n)
        snprintf(buf + len, n - len, "; planner: %s", ap->why);
    for (char *c = buf; *c; c++)
        if ((unsigned char)*c < 0x20 || (unsigned char)*c >= 0x7f)
            *c = '?';
    return buf;
}

cJSON *api_accuracy_query_to_json(const char *id, const api_kv *q, int n, dp_error *err)
{
    static const char *const refused[] = {"scene", "rays", "target_rmse", "time_budget_ms", "async", "format", NULL};
    for (int i = 0; i < n; i++)
        for (int k = 0; refused[k]; k++)
            if (strcmp(q[i].key, refused[k]) == 0) {
                dp_fail(err, DP_ERR_INVALID, q[i].key, "%s is no parameter of the accuracy curve (it measures every "
                        "ray count of both modes for the scene in the path)", q[i].key);
                return NULL;
            }
    cJSON *o = api_render_query_to_json(q, n, err);
    if (o && !cJSON_AddStringToObject(o, "scene", id)) {
        cJSON_Delete(o);
        dp_fail(err, DP_ERR_NOMEM, "", "out of memory");
        return NULL;
    }
    return o;
}
