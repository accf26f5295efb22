/* scene_meta.c - the parts of a scene description other than geometry
 * (lights, camera, effects, ao, prefilter), which a scene file's description
 * holds too: parsed here for dp_scene_parse and the scene-file reader alike,
 * so the reader links none of geometry loading (meshes, textures, images). */
#include "scene_impl.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/util/jsonutil.h"

#define TRY(x) DP_TRY(x)

static const char *const LIGHT_KEYS[] = {"type", "corner", "u", "v", "center", "radius", "position",
                                         "direction", "angle_deg", NULL};

static dp_status parse_light(const cJSON *it, int idx, dp_light *l, dp_error *err)
{
    char pf[64], path[160], type[16];
    snprintf(pf, sizeof pf, "lights[%d]", idx);
    if (!cJSON_IsObject(it))
        return dp_fail(err, DP_ERR_INVALID, pf, "%s must be an object", pf);
    TRY(dp_json_check_keys(it, LIGHT_KEYS, pf, err));
    TRY(dp_json_str(it, "type", "", type, sizeof type, pf, err));
    memset(l, 0, sizeof *l);
    dp_vec3 none = v3(NAN, NAN, NAN);
    if (strcmp(type, "rect") == 0) {
        l->type = DP_LIGHT_RECT;
        TRY(dp_json_vec3(it, "corner", none, &l->p, pf, err));
        TRY(dp_json_vec3(it, "u", none, &l->u, pf, err));
        TRY(dp_json_vec3(it, "v", none, &l->v, pf, err));
        if (!v3_finite(l->p) || !v3_finite(l->u) || !v3_finite(l->v))
            return dp_fail(err, DP_ERR_INVALID, pf, "%s: a rect light needs corner, u and v", pf);
        if (!(v3_len(v3_cross(l->u, l->v)) > 0.0f))
            return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, "u"),
                           "%s: u and v must span a nonzero area", pf);
    } else if (strcmp(type, "sphere") == 0) {
        double r;
        l->type = DP_LIGHT_SPHERE;
        TRY(dp_json_vec3(it, "center", none, &l->p, pf, err));
        TRY(dp_json_num(it, "radius", -1.0, 1e-30, 1e30, &r, pf, err));
        if (!v3_finite(l->p) || r <= 0.0)
            return dp_fail(err, DP_ERR_INVALID, pf, "%s: a sphere light needs center and radius > 0", pf);
        l->radius = (float)r;
    } else if (strcmp(type, "point") == 0) {
        l->type = DP_LIGHT_POINT;
        TRY(dp_json_vec3(it, "position", none, &l->p, pf, err));
        if (!v3_finite(l->p))
            return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, "position"),
                           "%s: a point light needs position", pf);
    } else if (strcmp(type, "distant") == 0) {
        double a;
        l->type = DP_LIGHT_DISTANT;
        TRY(dp_json_vec3(it, "direction", none, &l->dir, pf, err));
        TRY(dp_json_num(it, "angle_deg", 0.0, 0.0, 179.0, &a, pf, err));
        if (!v3_finite(l->dir) || !(v3_len(l->dir) > 0.0f))
            return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, "direction"),
                           "%s.direction must be a nonzero vector", pf);
        l->dir = v3_norm(l->dir);
        l->angle_deg = (float)a;
    } else {
        return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, "type"),
                       "%s must be one of rect, sphere, point, distant", path);
    }
    return DP_OK;
}

static const char *const CAMERA_KEYS[] = {"eye", "look_at", "up", "fov_deg", NULL};

dp_status dp_camera_parse(const cJSON *c, const char *pf, const dp_camera *def, dp_camera *out, dp_error *err)
{
    double fov;
    if (!cJSON_IsObject(c))
        return dp_fail(err, DP_ERR_INVALID, pf, "%s must be an object", pf);
    TRY(dp_json_check_keys(c, CAMERA_KEYS, pf, err));
    TRY(dp_json_vec3(c, "eye", def->eye, &out->eye, pf, err));
    TRY(dp_json_vec3(c, "look_at", def->look_at, &out->look_at, pf, err));
    TRY(dp_json_vec3(c, "up", def->up, &out->up, pf, err));
    TRY(dp_json_num(c, "fov_deg", def->fov_deg, 0.0, 180.0, &fov, pf, err));
    char path[160];
    /* Checked as the float renders use: 179.99999999 rounds to 180 (found reviewing a fuzz finding). */
    if (!((float)fov > 0.0f && (float)fov < 180.0f))
        return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, "fov_deg"),
                       "%s must be in (0, 180)", path);
    out->fov_deg = (float)fov;
    dp_vec3 f = v3_sub(out->look_at, out->eye);
    if (!(v3_len(f) > 0.0f))
        return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, "look_at"),
                       "%s must differ from eye", path);
    if (!(v3_len(v3_cross(v3_norm(f), v3_norm(out->up))) > 1e-6f))
        return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, "up"),
                       "%s must not be parallel to the view direction", path);
    return DP_OK;
}

static const char *const AO_KEYS[] = {"distance", NULL};
static const char *const PF_KEYS[] = {"basis", "classify", "method", "hc", "samples", "lambda", "band",
                                      "min_height", "transmittance", "near", "stop_levels", NULL};

static dp_status parse_prefilter(const cJSON *pf, dp_prefilter_params *out, dp_error *err)
{
    char method[16], transmit[16], levels[16];
    pf_default_params(&out->build);
    pf_default_traverse(&out->traverse);
    out->traverse.lambda = PF_LAMBDA_AUTO; /* a scene's default: chosen per effect (core/render/lambda_auto.h) */
    snprintf(out->basis, sizeof out->basis, "cube3");
    snprintf(out->classify, sizeof out->classify, "auto");
    if (!pf)
        return DP_OK;
    if (!cJSON_IsObject(pf))
        return dp_fail(err, DP_ERR_INVALID, "prefilter", "prefilter must be an object");
    TRY(dp_json_check_keys(pf, PF_KEYS, "prefilter", err));
    TRY(dp_json_str(pf, "basis", "cube3", out->basis, sizeof out->basis, "prefilter", err));
    TRY(dp_json_str(pf, "classify", "auto", out->classify, sizeof out->classify, "prefilter", err));
    TRY(dp_json_str(pf, "method", "auto", method, sizeof method, "prefilter", err));
    TRY(dp_json_str(pf, "transmittance", "gradient", transmit, sizeof transmit, "prefilter", err));
    if ((out->traverse.transmittance = pf_transmittance_from_name(transmit)) < 0)
        return dp_fail(err, DP_ERR_INVALID, "prefilter.transmittance",
                       "prefilter.transmittance must be chord, flat or gradient");
    TRY(dp_json_str(pf, "stop_levels", "all", levels, sizeof levels, "prefilter", err));
    if ((out->traverse.stop_levels = pf_stop_levels_from_name(levels)) < 0)
        return dp_fail(err, DP_ERR_INVALID, "prefilter.stop_levels", "prefilter.stop_levels must be all or wide");
    const char *k = out->classify;
    if ((out->build.basis = pf_basis_from_name(out->basis)) < 0)
        return dp_fail(err, DP_ERR_INVALID, "prefilter.basis", "prefilter.basis must be cube3, sh6 or dc");
    if (!strcmp(k, "auto"))
        out->build.classify = PF_CLASSIFY_AUTO;
    else if (!strcmp(k, "translucent"))
        out->build.classify = PF_CLASSIFY_TRANSLUCENT;
    else if (!strcmp(k, "opaque"))
        out->build.classify = PF_CLASSIFY_OPAQUE;
    else
        return dp_fail(err, DP_ERR_INVALID, "prefilter.classify",
                       "prefilter.classify must be auto, translucent or opaque");
    if ((out->build.method = pf_method_from_name(method)) < 0)
        return dp_fail(err, DP_ERR_INVALID, "prefilter.method", "prefilter.method must be estimate, measure or auto");
    int64_t hc, samples, minh;
    double lambda, band, near;
    TRY(dp_json_int(pf, "hc", out->build.hc, 0, PF_MAX_HC, &hc, "prefilter", err));
    TRY(dp_json_int(pf, "samples", out->build.samples, 1, PF_MAX_SAMPLES, &samples, "prefilter", err));
    const cJSON *lj = cJSON_GetObjectItemCaseSensitive(pf, "lambda");
    if (cJSON_IsString(lj)) { /* "auto": chosen per effect by a calibration (core/render/lambda_auto.h) */
        if (strcmp(lj->valuestring, "auto") != 0)
            return dp_fail(err, DP_ERR_INVALID, "prefilter.lambda",
                           "prefilter.lambda must be a number in [0, 64] or \"auto\"");
        lambda = PF_LAMBDA_AUTO;
    } else if (lj) {
        TRY(dp_json_num(pf, "lambda", 1.0, 0.0, 64.0, &lambda, "prefilter", err));
    } else {
        lambda = PF_LAMBDA_AUTO;
    }
    TRY(dp_json_num(pf, "band", out->traverse.band, 0.0, 0.99, &band, "prefilter", err));
    TRY(dp_json_int(pf, "min_height", out->traverse.min_height, 0, 255, &minh, "prefilter", err));
    TRY(dp_json_num(pf, "near", out->traverse.near, 0.0, PF_NEAR_MAX, &near, "prefilter", err));
    out->build.hc = (int)hc;
    out->build.samples = (int)samples;
    out->traverse.lambda = (float)lambda;
    out->traverse.band = (float)band;
    out->traverse.min_height = (int)minh;
    out->traverse.near = (float)near;
    return DP_OK;
}

dp_status dp_scene_parse_meta(const cJSON *root, dp_scene *s, dp_error *err)
{
    int idx;
    dp_vec3 lo = s->bmin, hi = s->bmax;
    float diag = v3_len(v3_sub(hi, lo));

    const cJSON *lights = cJSON_GetObjectItemCaseSensitive(root, "lights");
    if (lights) {
        if (!cJSON_IsArray(lights))
            return dp_fail(err, DP_ERR_INVALID, "lights", "lights must be an array");
        if (cJSON_GetArraySize(lights) > DP_MAX_LIGHTS)
            return dp_fail(err, DP_ERR_INVALID, "lights", "lights holds more than %d lights", DP_MAX_LIGHTS);
        idx = 0;
        for (const cJSON *it = lights->child; it; it = it->next, idx++)
            TRY(parse_light(it, idx, &s->lights[s->nlights++], err));
    }

    dp_vec3 c = v3_mul(v3_add(lo, hi), 0.5f);
    dp_camera def = {v3_add(c, v3(0.0f, 0.25f * diag, 1.3f * diag)), c, v3(0, 1, 0), 40.0f};
    const cJSON *cam = cJSON_GetObjectItemCaseSensitive(root, "camera");
    s->camera = def;
    if (cam)
        TRY(dp_camera_parse(cam, "camera", &def, &s->camera, err));
    /* Coordinates up to 3e38 are accepted, so the default camera can overflow
     * float, or its view vector v3_len (beyond ~1e19), which every render checks
     * (both found fuzzing): such a scene must place its camera itself. */
    dp_vec3 view = v3_sub(s->camera.look_at, s->camera.eye);
    if (!v3_finite(s->camera.eye) || !v3_finite(s->camera.look_at) || !(v3_len(view) > 0.0f) ||
        !(v3_len(v3_cross(v3_norm(view), v3_norm(s->camera.up))) > 1e-6f))
        return dp_fail(err, DP_ERR_UNPROCESSABLE, "camera",
                       "the scene is too large for a default camera: give camera.eye and camera.look_at");

    const cJSON *eff = cJSON_GetObjectItemCaseSensitive(root, "effects");
    if (eff) {
        if (!cJSON_IsArray(eff) || cJSON_GetArraySize(eff) == 0 || cJSON_GetArraySize(eff) > 2)
            return dp_fail(err, DP_ERR_INVALID, "effects", "effects must be a non-empty array of shadow, ao");
        for (const cJSON *it = eff->child; it; it = it->next) {
            int e = cJSON_IsString(it) ? dp_effect_from_name(it->valuestring) : -1;
            if (e < 0)
                return dp_fail(err, DP_ERR_INVALID, "effects", "effects may hold only \"shadow\" and \"ao\"");
            if (dp_scene_has_effect(s, e))
                return dp_fail(err, DP_ERR_INVALID, "effects", "effects lists %s twice", dp_effect_name(e));
            s->effects[s->neffects++] = e;
        }
    } else {
        s->effects[s->neffects++] = s->nlights > 0 ? DP_SHADOW : DP_AO;
    }
    if (dp_scene_has_effect(s, DP_SHADOW) && s->nlights == 0)
        return dp_fail(err, DP_ERR_UNPROCESSABLE, "lights", "effect shadow needs at least one light");

    double aod = fmin(0.25 * diag, 1e30); /* finite even when diag overflowed; 1e30 is the largest allowed */
    const cJSON *ao = cJSON_GetObjectItemCaseSensitive(root, "ao");
    if (ao) {
        if (!cJSON_IsObject(ao))
            return dp_fail(err, DP_ERR_INVALID, "ao", "ao must be an object");
        TRY(dp_json_check_keys(ao, AO_KEYS, "ao", err));
        TRY(dp_json_num(ao, "distance", aod, 1e-30, 1e30, &aod, "ao", err));
    }
    s->ao_distance = (float)aod;

    return parse_prefilter(cJSON_GetObjectItemCaseSensitive(root, "prefilter"), &s->prefilter, err);
    return DP_OK;
}

int dp_effect_from_name(const char *name)
{
    if (strcmp(name, "shadow") == 0)
        return DP_SHADOW;
    if (strcmp(name, "ao") == 0)
        return DP_AO;
    return -1;
}

const char *dp_effect_name(int effect) { return effect == DP_AO ? "ao" : "shadow"; }

int dp_scene_has_effect(const dp_scene *s, int effect)
{
    for (int i = 0; i < s->neffects; i++)
        if (s->effects[i] == effect)
            return 1;
    return 0;
}
