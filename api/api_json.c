/* api_json.c - the JSON views of API.md: scene summaries, render statistics,
 * the plan line, health. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api.h"

#include <math.h>

/* Seconds to the microsecond: JSON stays short and readable. */
static double secs(double s) { return round(s * 1e6) / 1e6; }

static cJSON *vec3_json(dp_vec3 v)
{
    double d[3] = {v.x, v.y, v.z};
    return cJSON_CreateDoubleArray(d, 3);
}

static cJSON *camera_json(const dp_camera *c)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddItemToObject(o, "eye", vec3_json(c->eye));
    cJSON_AddItemToObject(o, "look_at", vec3_json(c->look_at));
    cJSON_AddItemToObject(o, "up", vec3_json(c->up));
    cJSON_AddNumberToObject(o, "fov_deg", c->fov_deg);
    return o;
}

/* A light as the scene description spells it. */
static cJSON *light_json(const dp_light *l)
{
    cJSON *o = cJSON_CreateObject();
    switch (l->type) {
    case DP_LIGHT_RECT:
        cJSON_AddStringToObject(o, "type", "rect");
        cJSON_AddItemToObject(o, "corner", vec3_json(l->p));
        cJSON_AddItemToObject(o, "u", vec3_json(l->u));
        cJSON_AddItemToObject(o, "v", vec3_json(l->v));
        break;
    case DP_LIGHT_SPHERE:
        cJSON_AddStringToObject(o, "type", "sphere");
        cJSON_AddItemToObject(o, "center", vec3_json(l->p));
        cJSON_AddNumberToObject(o, "radius", l->radius);
        break;
    case DP_LIGHT_POINT:
        cJSON_AddStringToObject(o, "type", "point");
        cJSON_AddItemToObject(o, "position", vec3_json(l->p));
        break;
    default:
        cJSON_AddStringToObject(o, "type", "distant");
        cJSON_AddItemToObject(o, "direction", vec3_json(l->dir));
        cJSON_AddNumberToObject(o, "angle_deg", l->angle_deg);
        break;
    }
    return o;
}

cJSON *api_scene_summary(const api_scene_view *v)
{
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return NULL;
    const dp_scene *s = v->scene;
    cJSON_AddStringToObject(o, "id", v->id);
    cJSON_AddStringToObject(o, "name", v->name ? v->name : "");
    cJSON_AddStringToObject(o, "state", v->state);
    if (v->error && v->error->code != DP_OK) {
        cJSON *e = cJSON_AddObjectToObject(o, "error");
        cJSON_AddStringToObject(e, "code", api_code_name(api_code_from_dp(v->error->code)));
        cJSON_AddStringToObject(e, "message", v->error->message);
        if (v->error->field[0])
            cJSON_AddStringToObject(e, "field", v->error->field);
        else
            cJSON_AddNullToObject(e, "field");
    } else {
        cJSON_AddNullToObject(o, "error");
    }
    dp_scene_stats ss;
    if (s)
        dp_scene_get_stats(s, &ss);
    cJSON_AddNumberToObject(o, "triangles", s ? ss.triangles : v->triangles);
    if (s) {
        cJSON_AddNumberToObject(o, "degenerate_dropped", ss.degenerate);
        cJSON_AddNumberToObject(o, "bvh_nodes", ss.bvh_nodes);
    } else {
        cJSON_AddNullToObject(o, "bvh_nodes");
    }
    cJSON_AddNumberToObject(o, "bytes", (double)v->bytes);
    if (!s) {
        static const char *nulls[] = {"bounds", "effects", "lights", "camera", "prefilter"};
        for (size_t i = 0; i < sizeof nulls / sizeof nulls[0]; i++)
            cJSON_AddNullToObject(o, nulls[i]);
    } else {
        dp_vec3 bmin, bmax;
        dp_scene_bounds(s, &bmin, &bmax);
        cJSON *b = cJSON_AddObjectToObject(o, "bounds");
        cJSON_AddItemToObject(b, "min", vec3_json(bmin));
        cJSON_AddItemToObject(b, "max", vec3_json(bmax));
        cJSON *eff = cJSON_AddArrayToObject(o, "effects");
        for (int i = 0; i < dp_scene_effect_count(s); i++)
            cJSON_AddItemToArray(eff, cJSON_CreateString(dp_effect_name(dp_scene_effect(s, i))));
        cJSON *ls = cJSON_AddArrayToObject(o, "lights");
        for (int i = 0; i < dp_scene_light_count(s); i++)
            cJSON_AddItemToArray(ls, light_json(dp_scene_light(s, i)));
        cJSON_AddItemToObject(o, "camera", camera_json(dp_scene_camera(s)));
        cJSON_AddNumberToObject(o, "ao_distance", dp_scene_ao_distance(s));
        const dp_prefilter_params *pp = dp_scene_prefilter(s);
        cJSON *pf = cJSON_AddObjectToObject(o, "prefilter");
        cJSON_AddStringToObject(pf, "basis", pp->basis);
        cJSON_AddStringToObject(pf, "classify", pp->classify);
        cJSON_AddNumberToObject(pf, "seconds", secs(ss.prepare.prefilter_seconds));
        cJSON_AddNumberToObject(pf, "translucent_nodes", ss.prepare.translucent_nodes);
        cJSON_AddNumberToObject(pf, "opaque_nodes", ss.prepare.opaque_nodes);
        cJSON_AddStringToObject(pf, "method", pf_method_name(pp->build.method));
        cJSON_AddNumberToObject(pf, "measured_nodes", ss.prepare.measured_nodes);
        cJSON_AddStringToObject(pf, "transmittance", pf_transmittance_name(pp->traverse.transmittance));
        cJSON_AddStringToObject(pf, "stop_levels", pf_stop_levels_name(pp->traverse.stop_levels));
        if (pp->traverse.lambda == PF_LAMBDA_AUTO) {
            cJSON_AddStringToObject(pf, "lambda", "auto");
            /* what each calibrated effect's render at the scene's default spp and rays takes */
            cJSON *ch = NULL;
            dp_render_params dp;
            dp_render_defaults(s, &dp);
            for (int i = 0; i < dp_scene_effect_count(s); i++) {
                pf_lambda_cal cal;
                dp_lambda_calibration(s, dp_scene_effect(s, i), &cal);
                if (!cal.tried)
                    continue;
                if (!ch)
                    ch = cJSON_AddObjectToObject(pf, "lambda_chosen");
                cJSON_AddNumberToObject(ch, dp_effect_name(dp_scene_effect(s, i)),
                                        api_json_fixed(dp_lambda_choose(&cal, dp.spp, dp.rays), 3));
            }
        } else {
            cJSON_AddNumberToObject(pf, "lambda", pp->traverse.lambda);
        }
        cJSON_AddBoolToObject(o, "all_opaque", ss.all_opaque);
        cJSON_AddNumberToObject(o, "textured_triangles", ss.textured_triangles);
        cJSON *at = cJSON_AddArrayToObject(o, "alpha_textures");
        dp_alpha_info ai;
        for (uint32_t i = 0; dp_scene_alpha_info_get(s, i, &ai) == 0; i++) {
            cJSON *t = cJSON_CreateObject();
            cJSON_AddStringToObject(t, "source", ai.source);
            cJSON_AddNumberToObject(t, "width", ai.width);
            cJSON_AddNumberToObject(t, "height", ai.height);
            cJSON_AddStringToObject(t, "mode", ai.mode);
            cJSON_AddNumberToObject(t, "cutoff", api_json_fixed(ai.cutoff, 4));
            cJSON_AddStringToObject(t, "wrap", ai.wrap);
            cJSON_AddNumberToObject(t, "mean_coverage", api_json_fixed(ai.mean_coverage, 4));
            cJSON_AddItemToArray(at, t);
        }
    }
    cJSON_AddNumberToObject(o, "load_seconds", secs(v->load_seconds));
    if (s)
        cJSON_AddNumberToObject(o, "build_seconds", secs(ss.prepare.build_seconds));
    else
        cJSON_AddNullToObject(o, "build_seconds");
    cJSON_AddNumberToObject(o, "prepare_seconds", secs(v->prepare_seconds));
    cJSON_AddNumberToObject(o, "renders", v->renders);
    if (v->source) {
        cJSON_AddStringToObject(o, "source", v->source);
        cJSON_AddNumberToObject(o, "source_seconds", secs(v->source_seconds));
    } else {
        cJSON_AddNullToObject(o, "source");
        cJSON_AddNullToObject(o, "source_seconds");
    }
    return o;
}

void api_json_add_stop_rule(cJSON *o, const dp_plan *plan, const dp_render_stats *st)
{
    if (plan->prefiltered && st->lambda > 0.0f) {
        cJSON_AddNumberToObject(o, "lambda", api_json_fixed(st->lambda, 3));
        cJSON_AddNumberToObject(o, "band", api_json_fixed(st->band, 3));
    } else if (plan->no_stops) {
        cJSON_AddNumberToObject(o, "lambda", 0);
    }
}

cJSON *api_stats_json(const dp_render_stats *st, const dp_plan *plan, const dp_render_params *p, double wall_s)
{
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return NULL;
    int ao = plan->effect == DP_AO;
    cJSON_AddNumberToObject(o, "render_seconds", secs(wall_s));
    cJSON_AddNumberToObject(o, "camera_rays", (double)st->camera_rays);
    cJSON_AddNumberToObject(o, "shadow_rays", ao ? 0.0 : (double)st->occlusion_rays);
    cJSON_AddNumberToObject(o, "ao_rays", ao ? (double)st->occlusion_rays : 0.0);
    cJSON_AddNumberToObject(o, "occlusion_rays", (double)st->occlusion_rays);
    cJSON_AddNumberToObject(o, "node_visits", (double)st->node_visits);
    cJSON_AddNumberToObject(o, "triangle_tests", (double)st->tri_tests);
    cJSON_AddStringToObject(o, "isa", dp_isa_name(dp_isa_active()));
    cJSON_AddNumberToObject(o, "terminated_at_nodes", (double)st->terminated_at_nodes);
    double rays = (double)(st->camera_rays + st->occlusion_rays);
    cJSON_AddNumberToObject(o, "rays_per_second", wall_s > 0 ? round(rays / wall_s) : 0.0);
    cJSON_AddNumberToObject(o, "tiles", st->tiles);
    cJSON_AddNumberToObject(o, "cpu_seconds", secs(st->cpu_seconds));
    if (p->estimate_error)
        cJSON_AddNumberToObject(o, "estimated_rmse", api_json_fixed(dp_render_estimated_rmse(st), 6));
    cJSON *pl = cJSON_AddObjectToObject(o, "plan");
    cJSON_AddStringToObject(pl, "effect", dp_effect_name(plan->effect));
    cJSON_AddStringToObject(pl, "mode", p->mode == DP_MODE_ORDINARY ? "ordinary" : "prefiltered");
    if (!ao)
        cJSON_AddStringToObject(pl, "light", plan->light_kind);
    cJSON_AddNumberToObject(pl, "rays_per_sample", plan->rays_per_sample);
    cJSON_AddBoolToObject(pl, "any_hit", plan->any_hit);
    cJSON_AddBoolToObject(pl, "prefiltered", plan->prefiltered);
    api_json_add_stop_rule(pl, plan, st);
    cJSON_AddStringToObject(pl, "skipped", plan->notes);
    return o;
}

const char *api_plan_text(const dp_plan *plan, const dp_render_params *p, char *buf, size_t n)
{
    int ao = plan->effect == DP_AO;
    snprintf(buf, n, "ran: camera rays (%d spp), %s rays (%d per sample%s%s%s, %s, %s); skipped: %s", p->spp,
             ao ? "ao" : "shadow", plan->rays_per_sample, ao ? "" : ", ", ao ? "" : plan->light_kind,
             ao ? "" : " light", plan->any_hit ? "any-hit" : "composited transmittance",
             plan->prefiltered ? "prefiltered node opacities" : "ordinary traversal", plan->notes);
    for (char *c = buf; *c; c++)
        if ((unsigned char)*c < 0x20 || (unsigned char)*c >= 0x7f)
            *c = '?';
    return buf;
}

cJSON *api_health_json(const char *version, double uptime_s)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "status", "ok");
    cJSON_AddStringToObject(o, "version", version);
    cJSON_AddNumberToObject(o, "uptime_s", round(uptime_s * 1e3) / 1e3);
    return o;
}

char *api_json_compact(const cJSON *obj)
{
    char *s = obj ? cJSON_PrintUnformatted(obj) : NULL;
    if (!s)
        return NULL;
    for (char *c = s; *c; c++)
        if ((unsigned char)*c >= 0x80)
            *c = '?'; /* header values stay ASCII */
    return s;
}

double api_json_fixed(double v, int decimals)
{
    char buf[512];
    if (!isfinite(v) || fabs(v) > 1e300)
        return v;
    snprintf(buf, sizeof buf, "%.*f", decimals, v);
    return strtod(buf, NULL);
}
