/* api_render.c - render requests of API.md: the JSON body of POST /v1/renders
 * and the flat query of GET /v1/render, into dp_render_params. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "core/dapple.h"
#include "api.h"

static const char *const RENDER_KEYS[] = {"scene", "effect", "mode", "width", "height", "spp", "rays",
                                          "light", "camera", "ao_distance", "tile", "seed", "output",
                                          "format", "async", "force", "estimate_error", "target_rmse",
                                          "time_budget_ms", NULL};
static const char *const TILE_KEYS[] = {"x", "y", "width", "height", NULL};

#define TRY(x) DP_TRY(x)

/* Fails on a key given twice: cJSON keeps both and would read the first silently.
 * Quadratic in distinct keys: call it after the keys are checked against a short list. */
static dp_status check_dups(const cJSON *obj, const char *prefix, dp_error *err)
{
    char path[160];
    for (const cJSON *a = obj->child; a; a = a->next)
        for (const cJSON *b = a->next; b; b = b->next)
            if (a->string && b->string && strcmp(a->string, b->string) == 0)
                return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, prefix, a->string),
                               "%s is given twice", path);
    return DP_OK;
}

cJSON *api_parse_json_body(const char *body, size_t len, dp_error *err)
{
    if (!body || len == 0) {
        dp_fail(err, DP_ERR_INVALID, "", "the request needs a JSON body");
        return NULL;
    }
    const char *end = NULL;
    cJSON *root = cJSON_ParseWithLengthOpts(body, len, &end, 0);
    if (!root) {
        size_t at = end && end >= body ? (size_t)(end - body) : 0;
        dp_fail(err, DP_ERR_INVALID, "", "malformed JSON near byte %zu", at);
        return NULL;
    }
    /* Only whitespace may follow the value. */
    for (const char *p = end; p && p < body + len; p++)
        if (*p != ' ' && *p != '\n' && *p != '\r' && *p != '\t' && *p != '\0') {
            cJSON_Delete(root);
            dp_fail(err, DP_ERR_INVALID, "", "malformed JSON: trailing data at byte %zu", (size_t)(p - body));
            return NULL;
        }
    if (!cJSON_IsObject(root)) {
        cJSON_Delete(root);
        dp_fail(err, DP_ERR_INVALID, "", "the body must be a JSON object");
        return NULL;
    }
    return root;
}

dp_status api_render_scene_ref(const cJSON *req, char *scene, size_t n, dp_error *err)
{
    if (!cJSON_IsObject(req))
        return dp_fail(err, DP_ERR_INVALID, "", "a render request must be a JSON object");
    TRY(dp_json_check_keys(req, RENDER_KEYS, "", err));
    TRY(check_dups(req, "", err));
    TRY(dp_json_str(req, "scene", "default", scene, n, "", err));
    if (!scene[0])
        return dp_fail(err, DP_ERR_INVALID, "scene", "scene must name a resident scene (id or name)");
    return DP_OK;
}

/* Reads an integer field into an int, range-checked (so 1e12 never reaches a cast). */
static dp_status get_int(const cJSON *o, const char *key, int *dst, long lo, long hi, const char *prefix,
                         dp_error *err)
{
    int64_t v;
    TRY(dp_json_int(o, key, *dst, lo, hi, &v, prefix, err));
    *dst = (int)v;
    return DP_OK;
}

/* Reads a string field that must be one of names[]; *dst = index. */
static dp_status get_enum(const cJSON *o, const char *key, const char *const *names, int *dst, dp_error *err)
{
    char buf[32], list[128] = "";
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, key);
    if (!it)
        return DP_OK;
    TRY(dp_json_str(o, key, "", buf, sizeof buf, "", err));
    for (int i = 0; names[i]; i++) {
        if (strcmp(buf, names[i]) == 0) {
            *dst = i;
            return DP_OK;
        }
        snprintf(list + strlen(list), sizeof list - strlen(list), "%s%s", i ? ", " : "", names[i]);
    }
    return dp_fail(err, DP_ERR_INVALID, key, "%s must be one of %s", key, list);
}

/* target_rmse, time_budget_ms, estimate_error and mode auto (mode: the index
 * of the mode given, 2 auto, -1 none) into r->goal and r->params. */
static dp_status parse_goal(const cJSON *req, api_render_req *r, int mode, dp_error *err)
{
    dp_render_params *p = &r->params;
    dp_goal *g = &r->goal;
    memset(g, 0, sizeof *g);
    g->fixed_mode = mode == 0 ? DP_MODE_PREFILTERED : mode == 1 ? (int)DP_MODE_ORDINARY : -1;
    int has_target = cJSON_GetObjectItemCaseSensitive(req, "target_rmse") != NULL;
    int has_budget = cJSON_GetObjectItemCaseSensitive(req, "time_budget_ms") != NULL;
    int has_rays = cJSON_GetObjectItemCaseSensitive(req, "rays") != NULL;
    int has_est = cJSON_GetObjectItemCaseSensitive(req, "estimate_error") != NULL;
    TRY(dp_json_bool(req, "estimate_error", 0, &p->estimate_error, "", err));
    if (has_target && has_budget)
        return dp_fail(err, DP_ERR_INVALID, "time_budget_ms", "give target_rmse or time_budget_ms, not both");
    if (has_target || has_budget) {
        if (has_rays)
            return dp_fail(err, DP_ERR_INVALID, "rays", "rays is chosen by the planner when %s is given",
                           has_target ? "target_rmse" : "time_budget_ms");
        if (has_est && !p->estimate_error)
            return dp_fail(err, DP_ERR_INVALID, "estimate_error", "estimate_error is implied by %s",
                           has_target ? "target_rmse" : "time_budget_ms");
        p->estimate_error = 1;
    }
    if (has_target) {
        g->kind = DP_GOAL_TARGET_RMSE;
        TRY(dp_json_num(req, "target_rmse", 0.0, API_MIN_TARGET_RMSE, 1.0, &g->target_rmse, "", err));
    } else if (has_budget) {
        double ms;
        g->kind = DP_GOAL_TIME_BUDGET;
        TRY(dp_json_num(req, "time_budget_ms", 0.0, API_MIN_TIME_BUDGET_MS, API_MAX_TIME_BUDGET_MS, &ms, "", err));
        g->budget_cpu_s = ms * 1e-3;
    } else if (mode == 2) {
        g->kind = DP_GOAL_AUTO_MODE;
    }
    return DP_OK;
}

dp_status api_render_parse(const cJSON *req, const dp_scene *s, api_render_req *r, dp_error *err)
{
    memset(r, 0, sizeof *r);
    TRY(api_render_scene_ref(req, r->scene, sizeof r->scene, err));
    dp_render_params *p = &r->params;
    dp_render_defaults(s, p);
    static const char *const effects[] = {"shadow", "ao", NULL};
    static const char *const modes[] = {"prefiltered", "ordinary", "auto", NULL};
    static const char *const outputs[] = {"visibility", "shaded", NULL};
    int eff = p->effect, mode = (int)p->mode, out = (int)p->output;
    TRY(get_enum(req, "effect", effects, &eff, err));
    TRY(get_enum(req, "mode", modes, &mode, err));
    TRY(get_enum(req, "output", outputs, &out, err));
    p->effect = eff == 1 ? DP_AO : DP_SHADOW;
    p->mode = mode == 1 ? DP_MODE_ORDINARY : DP_MODE_PREFILTERED;
    int mode_given = cJSON_GetObjectItemCaseSensitive(req, "mode") != NULL;
    p->output = out == 1 ? DP_OUT_SHADED : DP_OUT_VISIBILITY;
    TRY(get_int(req, "width", &p->width, 1, DP_MAX_IMAGE_SIDE, "", err));
    TRY(get_int(req, "height", &p->height, 1, DP_MAX_IMAGE_SIDE, "", err));
    TRY(get_int(req, "spp", &p->spp, 1, DP_MAX_SPP, "", err));
    TRY(get_int(req, "rays", &p->rays, 1, DP_MAX_RAYS, "", err));
    TRY(get_int(req, "light", &p->light, 0, DP_MAX_LIGHTS - 1, "", err));
    double aod;
    TRY(dp_json_num(req, "ao_distance", p->ao_distance, 1e-30, 1e30, &aod, "", err));
    p->ao_distance = (float)aod;
    int64_t seed;
    TRY(dp_json_int(req, "seed", 1, 0, INT64_C(9007199254740992), &seed, "", err));
    p->seed = (uint64_t)seed;
    const cJSON *cam = cJSON_GetObjectItemCaseSensitive(req, "camera");
    if (cam) {
        /* Keys first (dp_camera_parse refuses unknown ones), then duplicates: the
         * other order is quadratic in a camera of 100k distinct keys (minutes
         * for one 1 MB body). */
        TRY(dp_camera_parse(cam, "camera", dp_scene_camera(s), &p->camera, err));
        TRY(check_dups(cam, "camera", err));
    }
    const cJSON *tile = cJSON_GetObjectItemCaseSensitive(req, "tile");
    if (tile && !cJSON_IsNull(tile)) {
        if (!cJSON_IsObject(tile))
            return dp_fail(err, DP_ERR_INVALID, "tile", "tile must be an object {x, y, width, height}");
        TRY(dp_json_check_keys(tile, TILE_KEYS, "tile", err));
        TRY(check_dups(tile, "tile", err));
        for (int i = 0; TILE_KEYS[i]; i++)
            if (!cJSON_GetObjectItemCaseSensitive(tile, TILE_KEYS[i]))
                return dp_fail(err, DP_ERR_INVALID, "tile", "tile needs x, y, width and height");
        TRY(get_int(tile, "x", &p->tile_x, 0, DP_MAX_IMAGE_SIDE, "tile", err));
        TRY(get_int(tile, "y", &p->tile_y, 0, DP_MAX_IMAGE_SIDE, "tile", err));
        TRY(get_int(tile, "width", &p->tile_w, 1, DP_MAX_IMAGE_SIDE, "tile", err));
        TRY(get_int(tile, "height", &p->tile_h, 1, DP_MAX_IMAGE_SIDE, "tile", err));
    }
    TRY(dp_json_bool(req, "async", 0, &r->async, "", err));
    TRY(dp_json_bool(req, "force", 0, &r->force, "", err));
    char fmt[16];
    TRY(dp_json_str(req, "format", "png", fmt, sizeof fmt, "", err));
    if (strcasecmp(fmt, "json") == 0) {
        r->format = API_FMT_JSON;
    } else {
        r->format = dp_image_format_from_name(fmt);
        if (r->format == DP_IMG_UNKNOWN)
            return dp_fail(err, DP_ERR_INVALID, "format", "format must be one of png, exr, tiff, pfm, json");
    }
    p->threads = 1;
    TRY(parse_goal(req, r, mode_given ? mode : -1, err));
    if (r->goal.kind == DP_GOAL_NONE || r->goal.kind == DP_GOAL_AUTO_MODE)
        return dp_render_validate(s, p, r->force, err);
    /* The planner picks the rays: everything else is checked at the fewest. */
    int rays = p->rays;
    p->rays = DP_PLAN_MIN_RAYS;
    dp_status st = dp_render_validate(s, p, r->force, err);
    p->rays = rays;
    return st;
}

/* ---- the flat query form ---- */

typedef enum qtype { Q_STR, Q_NUM, Q_VEC3, Q_BOOL, Q_TILE } qtype;

static const struct {
    const char *name;
    qtype type;
} QUERY[] = {
    {"scene", Q_STR},          {"effect", Q_STR},         {"mode", Q_STR},           {"output", Q_STR},
    {"format", Q_STR},         {"width", Q_NUM},          {"height", Q_NUM},         {"spp", Q_NUM},
    {"rays", Q_NUM},           {"light", Q_NUM},          {"ao_distance", Q_NUM},    {"seed", Q_NUM},
    {"camera.eye", Q_VEC3},    {"camera.look_at", Q_VEC3}, {"camera.up", Q_VEC3},    {"camera.fov_deg", Q_NUM},
    {"tile", Q_TILE},          {"tile.x", Q_NUM},         {"tile.y", Q_NUM},         {"tile.width", Q_NUM},
    {"tile.height", Q_NUM},    {"async", Q_BOOL},         {"force", Q_BOOL},         {"estimate_error", Q_BOOL},
    {"target_rmse", Q_NUM},    {"time_budget_ms", Q_NUM},
};

/* Parses a whole string as a number (1e999 becomes inf and is caught later as "must be finite"). */
static int parse_num(const char *s, double *out)
{
    char *end;
    if (!s || !*s)
        return -1;
    errno = 0;
    double v = strtod(s, &end);
    if (end == s || *end)
        return -1;
    if (isnan(v))
        return -1;
    *out = v;
    return 0;
}

/* Parses "a,b,c,..." into exactly n numbers. */
static int parse_list(const char *s, double *out, int n)
{
    char buf[256];
    if (!s || strlen(s) >= sizeof buf)
        return -1;
    snprintf(buf, sizeof buf, "%s", s);
    char *save = NULL, *tok = strtok_r(buf, ",", &save);
    for (int i = 0; i < n; i++) {
        if (!tok || parse_num(tok, &out[i]))
            return -1;
        tok = strtok_r(NULL, ",", &save);
    }
    return tok ? -1 : 0;
}

/* Returns obj[key] as an object, creating it. */
static cJSON *child_obj(cJSON *obj, const char *key)
{
    cJSON *c = cJSON_GetObjectItemCaseSensitive(obj, key);
    return c ? c : cJSON_AddObjectToObject(obj, key);
}

cJSON *api_render_query_to_json(const api_kv *q, int n, dp_error *err)
{
    cJSON *root = cJSON_CreateObject();
    if (!root) {
        dp_fail(err, DP_ERR_NOMEM, "", "out of memory");
        return NULL;
    }
    for (int i = 0; i < n; i++) {
        const char *k = q[i].key, *v = q[i].value;
        int t = -1;
        for (size_t j = 0; j < sizeof QUERY / sizeof QUERY[0]; j++)
            if (strcmp(k, QUERY[j].name) == 0)
                t = (int)j;
        if (t < 0) {
            dp_fail(err, DP_ERR_INVALID, k, "unknown query parameter %s", k);
            goto fail;
        }
        const char *dot = strchr(k, '.');
        cJSON *dst = dot ? child_obj(root, dot == k + 6 ? "camera" : "tile") : root;
        const char *leaf = dot ? dot + 1 : k;
        if (!dst || cJSON_GetObjectItemCaseSensitive(dst, leaf)) {
            dp_fail(err, DP_ERR_INVALID, k, dst ? "%s is given twice" : "out of memory", k);
            goto fail;
        }
        double d[4];
        switch (QUERY[t].type) {
        case Q_STR:
            cJSON_AddStringToObject(dst, leaf, v ? v : "");
            break;
        case Q_NUM:
            if (parse_num(v, &d[0])) {
                dp_fail(err, DP_ERR_INVALID, k, "%s must be a number", k);
                goto fail;
            }
            cJSON_AddNumberToObject(dst, leaf, d[0]);
            break;
        case Q_VEC3:
            if (parse_list(v, d, 3)) {
                dp_fail(err, DP_ERR_INVALID, k, "%s must be three comma-separated numbers", k);
                goto fail;
            }
            cJSON_AddItemToObject(dst, leaf, cJSON_CreateDoubleArray(d, 3));
            break;
        case Q_TILE: {
            cJSON *tl;
            if (parse_list(v, d, 4) || !(tl = cJSON_AddObjectToObject(dst, "tile"))) {
                dp_fail(err, DP_ERR_INVALID, k, "tile must be X,Y,WIDTH,HEIGHT");
                goto fail;
            }
            cJSON_AddNumberToObject(tl, "x", d[0]);
            cJSON_AddNumberToObject(tl, "y", d[1]);
            cJSON_AddNumberToObject(tl, "width", d[2]);
            cJSON_AddNumberToObject(tl, "height", d[3]);
            break;
        }
        case Q_BOOL:
            if (!v || !*v || !strcmp(v, "true") || !strcmp(v, "1"))
                cJSON_AddTrueToObject(dst, leaf);
            else if (!strcmp(v, "false") || !strcmp(v, "0"))
                cJSON_AddFalseToObject(dst, leaf);
            else {
                dp_fail(err, DP_ERR_INVALID, k, "%s must be true or false", k);
                goto fail;
            }
            break;
        }
    }
    return root;
fail:
    cJSON_Delete(root);
    return NULL;
}

const char *api_render_mime(dp_image_format fmt)
{
    return fmt == API_FMT_JSON ? "application/json" : dp_image_mime(fmt);
}
