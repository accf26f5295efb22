/* test_api_render.c - render requests into dp_render_params: defaults, every
 * field, the errors naming their field, the flat query form, the JSON views. */
#include <stdlib.h>
#include <string.h>

#include "../../api/api.h"
#include "helpers.h"
#include "test.h"

static const char *SCENE =
    "{\"name\":\"t\",\"geometry\":[{\"procedural\":\"ground\",\"size\":4}],"
    "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,4,-1],\"u\":[2,0,0],\"v\":[0,0,2]},"
    "{\"type\":\"point\",\"position\":[0,3,0]}],"
    "\"camera\":{\"eye\":[0,2,5],\"look_at\":[0,0,0]},\"effects\":[\"shadow\"]}";

/* Parses a render request against s; returns the status, filling r and err. */
static dp_status parse(const dp_scene *s, const char *json, api_render_req *r, dp_error *err)
{
    dp_error_clear(err);
    cJSON *root = cJSON_Parse(json);
    if (!root)
        return dp_fail(err, DP_ERR_INVALID, "", "test JSON did not parse");
    dp_status st = api_render_parse(root, s, r, err);
    cJSON_Delete(root);
    return st;
}

TEST(render_request_defaults_come_from_the_scene)
{
    dp_scene *s = h_scene(SCENE);
    api_render_req r;
    dp_error err;
    CHECK(parse(s, "{}", &r, &err) == DP_OK);
    CHECK(!strcmp(r.scene, "default"));
    CHECK(r.params.effect == DP_SHADOW && r.params.mode == DP_MODE_PREFILTERED);
    CHECK(r.params.width == 256 && r.params.height == 256 && r.params.spp == 4 && r.params.rays == 16);
    CHECK(r.params.camera.eye.z == 5.0f && r.params.seed == 1 && r.format == DP_IMG_PNG && !r.async);
    dp_scene_free(s);
}

TEST(render_request_reads_every_field)
{
    dp_scene *s = h_scene(SCENE);
    api_render_req r;
    dp_error err;
    const char *j = "{\"scene\":\"t\",\"effect\":\"ao\",\"force\":true,\"mode\":\"ordinary\",\"width\":64,"
                    "\"height\":32,\"spp\":2,\"rays\":8,\"light\":1,\"camera\":{\"fov_deg\":30,\"eye\":[1,2,3]},"
                    "\"ao_distance\":0.5,\"tile\":{\"x\":4,\"y\":2,\"width\":8,\"height\":6},\"seed\":77,"
                    "\"output\":\"shaded\",\"format\":\"exr\",\"async\":true}";
    CHECK_MSG(parse(s, j, &r, &err) == DP_OK, "%s: %s", err.field, err.message);
    const dp_render_params *p = &r.params;
    CHECK(!strcmp(r.scene, "t") && r.force && r.async && r.format == DP_IMG_EXR);
    CHECK(p->effect == DP_AO && p->mode == DP_MODE_ORDINARY && p->output == DP_OUT_SHADED);
    CHECK(p->width == 64 && p->height == 32 && p->spp == 2 && p->rays == 8 && p->light == 1 && p->seed == 77);
    CHECK(p->camera.fov_deg == 30.0f && p->camera.eye.x == 1.0f && p->camera.look_at.z == 0.0f);
    CHECK(p->ao_distance == 0.5f);
    CHECK(p->tile_x == 4 && p->tile_y == 2 && p->tile_w == 8 && p->tile_h == 6);
    CHECK(parse(s, "{\"format\":\"json\"}", &r, &err) == DP_OK && r.format == API_FMT_JSON);
    dp_scene_free(s);
}

TEST(render_request_errors_name_the_field)
{
    dp_scene *s = h_scene(SCENE);
    api_render_req r;
    dp_error err;
    struct {
        const char *json, *field;
        dp_status st;
    } bad[] = {
        {"{\"width\":\"abc\"}", "width", DP_ERR_INVALID},
        {"{\"width\":0}", "width", DP_ERR_INVALID},
        {"{\"width\":1e12}", "width", DP_ERR_INVALID},
        {"{\"height\":16385}", "height", DP_ERR_INVALID},
        {"{\"spp\":2.5}", "spp", DP_ERR_INVALID},
        {"{\"rays\":4097}", "rays", DP_ERR_INVALID},
        {"{\"camera\":{\"fov_deg\":1e999}}", "camera.fov_deg", DP_ERR_INVALID},
        {"{\"camera\":{\"eye\":[0,0]}}", "camera.eye", DP_ERR_INVALID},
        {"{\"camera\":{\"zoom\":2}}", "camera.zoom", DP_ERR_INVALID},
        {"{\"ao_distance\":-1}", "ao_distance", DP_ERR_INVALID},
        {"{\"effect\":\"ao\"}", "effect", DP_ERR_INVALID}, /* not declared, no force */
        {"{\"mode\":\"fast\"}", "mode", DP_ERR_INVALID},
        {"{\"light\":2}", "light", DP_ERR_INVALID},
        {"{\"seed\":-1}", "seed", DP_ERR_INVALID},
        {"{\"tile\":{\"x\":0,\"y\":0,\"width\":300,\"height\":4}}", "tile", DP_ERR_INVALID},
        {"{\"tile\":{\"x\":0,\"y\":0}}", "tile", DP_ERR_INVALID},
        {"{\"tile\":[0,0,4,4]}", "tile", DP_ERR_INVALID},
        {"{\"format\":\"gif\"}", "format", DP_ERR_INVALID},
        {"{\"async\":1}", "async", DP_ERR_INVALID},
        {"{\"scene\":7}", "scene", DP_ERR_INVALID},
        {"{\"spp\":4,\"spp\":5}", "spp", DP_ERR_INVALID},
        {"{\"sppp\":4}", "sppp", DP_ERR_INVALID},
        {"{\"width\":16384,\"height\":16384,\"spp\":64,\"rays\":64}", "rays", DP_ERR_TOO_LARGE},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        dp_status st = parse(s, bad[i].json, &r, &err);
        CHECK_MSG(st == bad[i].st && !strcmp(err.field, bad[i].field), "%s -> %d %s: %s", bad[i].json, st, err.field,
                  err.message);
        CHECK(err.message[0]);
    }
    dp_scene_free(s);
}

TEST(body_parser_rejects_malformed_and_non_objects)
{
    dp_error err;
    const char *bad[] = {"", "{", "{\"a\":1} x", "[1]", "nan", "{\"a\":NaN}", "\"s\""};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        dp_error_clear(&err);
        cJSON *v = api_parse_json_body(bad[i], strlen(bad[i]), &err);
        CHECK_MSG(!v && err.code == DP_ERR_INVALID, "%s", bad[i]);
    }
    cJSON *v = api_parse_json_body("{\"a\":1}\n", 8, &err);
    CHECK(v);
    cJSON_Delete(v);
}

/* Converts a query of n pairs and prints the resulting object canonically. */
static char *query(const api_kv *q, int n, dp_error *err)
{
    dp_error_clear(err);
    cJSON *o = api_render_query_to_json(q, n, err);
    char *s = o ? api_canonical_json(o, NULL) : NULL;
    cJSON_Delete(o);
    return s;
}

TEST(query_form_maps_flat_names_to_the_json_request)
{
    dp_error err;
    api_kv q[] = {{"scene", "default"}, {"effect", "ao"},         {"width", "64"},     {"camera.eye", "0,3,10"},
                  {"camera.fov_deg", "35"}, {"tile", "1,2,3,4"}, {"force", NULL},      {"async", "false"},
                  {"seed", "9"}};
    char *s = query(q, 9, &err);
    CHECK_MSG(s, "%s", err.message);
    CHECK_MSG(!strcmp(s, "{\"async\":false,\"camera\":{\"eye\":[0,3,10],\"fov_deg\":35},\"effect\":\"ao\",\"force\":"
                         "true,\"scene\":\"default\",\"seed\":9,\"tile\":{\"height\":4,\"width\":3,\"x\":1,\"y\":2},"
                         "\"width\":64}"),
              "%s", s);
    free(s);
    api_kv t[] = {{"tile.x", "1"}, {"tile.y", "2"}, {"tile.width", "3"}, {"tile.height", "4"}};
    s = query(t, 4, &err);
    CHECK(s && !strcmp(s, "{\"tile\":{\"height\":4,\"width\":3,\"x\":1,\"y\":2}}"));
    free(s);
    struct {
        api_kv kv[2];
        int n;
        const char *field;
    } bad[] = {
        {{{"width", "abc"}}, 1, "width"},
        {{{"width", ""}}, 1, "width"},
        {{{"camera.eye", "1,2"}}, 1, "camera.eye"},
        {{{"camera.eye", "1,2,3,4"}}, 1, "camera.eye"},
        {{{"colour", "red"}}, 1, "colour"},
        {{{"force", "maybe"}}, 1, "force"},
        {{{"tile", "1,2,3"}}, 1, "tile"},
        {{{"spp", "1"}, {"spp", "2"}}, 2, "spp"},
        {{{"tile", "1,2,3,4"}, {"tile.x", "1"}}, 2, "tile.x"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        s = query(bad[i].kv, bad[i].n, &err);
        CHECK_MSG(!s && err.code == DP_ERR_INVALID && !strcmp(err.field, bad[i].field), "%s: %s", bad[i].field,
                  err.field);
    }
    /* 1e999 is a number to the query parser; the request parser then names it as not finite. */
    dp_scene *sc = h_scene(SCENE);
    api_kv inf[] = {{"camera.fov_deg", "1e999"}};
    cJSON *o = api_render_query_to_json(inf, 1, &err);
    CHECK(o);
    api_render_req r;
    CHECK(api_render_parse(o, sc, &r, &err) == DP_ERR_INVALID && !strcmp(err.field, "camera.fov_deg"));
    cJSON_Delete(o);
    dp_scene_free(sc);
}

TEST(stats_and_plan_report_what_ran)
{
    dp_scene *s = h_scene(SCENE);
    api_render_req r;
    dp_error err;
    CHECK(parse(s, "{\"light\":1,\"spp\":2}", &r, &err) == DP_OK);
    dp_plan plan;
    dp_render_plan(s, &r.params, &plan);
    dp_render_stats st = {.render_seconds = 0.5, .camera_rays = 10, .occlusion_rays = 7, .node_visits = 3};
    cJSON *o = api_stats_json(&st, &plan, &r.params, 0.25);
    char *txt = api_json_compact(o);
    CHECK(txt && strstr(txt, "\"render_seconds\":0.25,\"camera_rays\":10,\"shadow_rays\":7,\"ao_rays\":0,"));
    CHECK(strstr(txt, "\"plan\":{\"effect\":\"shadow\",\"mode\":\"prefiltered\",\"light\":\"point\","
                      "\"rays_per_sample\":1,\"any_hit\":true"));
    free(txt);
    cJSON_Delete(o);
    char buf[640];
    api_plan_text(&plan, &r.params, buf, sizeof buf);
    CHECK_MSG(strstr(buf, "ran: camera rays (2 spp), shadow rays (1 per sample, point light, any-hit"), "%s", buf);
    CHECK(strstr(buf, "skipped: "));
    dp_scene_free(s);
}

TEST(scene_summary_while_loading_has_nulls)
{
    api_scene_view v = {.id = "abc", .name = "n", .state = "loading"};
    cJSON *o = api_scene_summary(&v);
    char *txt = api_json_compact(o);
    CHECK(txt && strstr(txt, "\"id\":\"abc\",\"name\":\"n\",\"state\":\"loading\",\"error\":null,\"triangles\":0"));
    CHECK(strstr(txt, "\"bounds\":null") && strstr(txt, "\"prefilter\":null") && strstr(txt, "\"bvh_nodes\":null"));
    free(txt);
    cJSON_Delete(o);
    dp_error e;
    dp_fail(&e, DP_ERR_TOO_LARGE, "", "over budget");
    v.state = "failed";
    v.error = &e;
    o = api_scene_summary(&v);
    txt = api_json_compact(o);
    CHECK(txt && strstr(txt, "\"error\":{\"code\":\"too_large\",\"message\":\"over budget\",\"field\":null}"));
    free(txt);
    cJSON_Delete(o);
}
