/* cmd_render.c - `dappled render`: the flags become the render request of
 * API.md (POST /v1/renders), validated by api_render_parse exactly as an HTTP
 * client's is, so a bad value fails with the same field; then load, render,
 * write the image, print the statistics. Flags that are no part of a request
 * (threads, scheduling tile, prefilter settings) are checked here. */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "api/api.h"
#include "core/dapple.h"
#include "cli.h"

/* Prints the flags of `dappled render` to f. */
static void render_usage(FILE *f)
{
    fprintf(f,
            "usage: dappled render SCENE.json|default -o OUT.{png,exr,tiff,pfm} [flags]\n"
            "(every flag takes its value as --flag VALUE or --flag=VALUE)\n\n"
            "  -o, --output-file F  image to write; the extension picks the format\n"
            "  --effect E        shadow | ao (default: the scene's first effect)\n"
            "  --force           render an effect the scene does not declare\n"
            "  --mode M          prefiltered | ordinary | auto (default prefiltered; auto: the planner's pilot\n"
            "                    picks the mode with the lower predicted error in the time of the rays asked)\n"
            "  --width W         1..16384 (default 256)\n"
            "  --height H        1..16384 (default 256)\n"
            "  --spp N           camera samples per pixel, 1..4096 (default 4)\n"
            "  --rays N          occlusion rays per camera sample, 1..4096 (default 16)\n"
            "  --target-rmse E   instead of --rays: the planner picks mode and rays that reach RMSE E at least cost\n"
            "  --time-budget-ms T instead of --rays: the least error within T ms of CPU time, pilot included\n"
            "  --estimate-error  render two interleaved halves of the rays; print estimated_rmse\n"
            "  --light I         light index for shadow (default 0)\n"
            "  --ao-distance D   AO ray length (default: the scene's ao.distance)\n"
            "  --output O        visibility | shaded (default visibility)\n"
            "  --seed S          random seed (default 1)\n"
            "  --threads N       render and build threads (default: online cores)\n"
            "  --isa PATH        scalar | sse2 | avx2 | avx512 | auto: the traversal kernels' SIMD path (default:\n"
            "                    $DAPPLE_ISA, else the best this CPU runs; every path gives the same image)\n"
            "  --tile X,Y,W,H    render only that window of the image\n"
            "  --tile-size N     scheduling tile side in pixels (default 32)\n"
            "  --camera-eye X,Y,Z --camera-look-at X,Y,Z --camera-up X,Y,Z --camera-fov DEG\n"
            "prefiltering (override the scene's prefilter block):\n"
            "  --basis B         cube3 | sh6 | dc\n"
            "  --classify C      auto | translucent | opaque\n"
            "  --pf-method M     estimate | measure | auto (how nodes below h_c get their opacity)\n"
            "  --hc N            correlation height, 0..16\n"
            "  --pf-samples K    K x K rays or directions per texel, 1..16\n"
            "  --lambda L        stop at nodes smaller than the cone width / L, 0..64 (0: never), or auto\n"
            "                    (the default): chosen per scene and effect by a calibration render (README)\n"
            "  --band B          blending band, 0..0.99\n"
            "  --min-height N    lowest node height a ray may stop at\n"
            "  --near K          stop only at nodes K or more diagonals from the ray's origin, 0..16\n"
            "                    (default: 2 for shadow rays, 0 for AO rays)\n"
            "  --transmittance T gradient | chord | flat: a stop composites (1 - alpha)^(chord / mean chord), the chord\n"
            "                    weighted by the node's density where the ray crosses it (gradient, default), or\n"
            "                    unweighted (chord), or 1 - alpha (flat)\n"
            "  --stop-levels S   all | wide: stop at any BVH2 level, or at the wide tree's children only\n");
}

/* The flags that take a value. Those before F_NREQUEST are fields of the render
 * request, named as in GET /v1/render's flat query; the rest are the command's own. */
enum {
    F_EFFECT,
    F_MODE,
    F_OUTPUT,
    F_WIDTH,
    F_HEIGHT,
    F_SPP,
    F_RAYS,
    F_LIGHT,
    F_AO_DISTANCE,
    F_SEED,
    F_TILE,
    F_EYE,
    F_LOOK_AT,
    F_UP,
    F_FOV,
    F_TARGET_RMSE,
    F_TIME_BUDGET,
    F_NREQUEST,
    F_THREADS = F_NREQUEST,
    F_TILE_SIZE,
    F_BASIS,
    F_CLASSIFY,
    F_PF_METHOD,
    F_HC,
    F_PF_SAMPLES,
    F_LAMBDA,
    F_BAND,
    F_MIN_HEIGHT,
    F_NEAR,
    F_TRANSMITTANCE,
    F_STOP_LEVELS,
    F_ISA,
    F_NVALUES,
    F_FORCE = F_NVALUES,
    F_ESTIMATE,
    F_OUTPUT_FILE,
    F_HELP
};

static const struct {
    const char *flag;  /* without the leading "--" */
    const char *query; /* the request field, NULL for the command's own flags */
} FLAGS[F_NVALUES] = {
    [F_EFFECT] = {"effect", "effect"},
    [F_MODE] = {"mode", "mode"},
    [F_OUTPUT] = {"output", "output"},
    [F_WIDTH] = {"width", "width"},
    [F_HEIGHT] = {"height", "height"},
    [F_SPP] = {"spp", "spp"},
    [F_RAYS] = {"rays", "rays"},
    [F_LIGHT] = {"light", "light"},
    [F_AO_DISTANCE] = {"ao-distance", "ao_distance"},
    [F_SEED] = {"seed", "seed"},
    [F_TILE] = {"tile", "tile"},
    [F_EYE] = {"camera-eye", "camera.eye"},
    [F_LOOK_AT] = {"camera-look-at", "camera.look_at"},
    [F_UP] = {"camera-up", "camera.up"},
    [F_FOV] = {"camera-fov", "camera.fov_deg"},
    [F_TARGET_RMSE] = {"target-rmse", "target_rmse"},
    [F_TIME_BUDGET] = {"time-budget-ms", "time_budget_ms"},
    [F_THREADS] = {"threads", NULL},
    [F_TILE_SIZE] = {"tile-size", NULL},
    [F_BASIS] = {"basis", NULL},
    [F_CLASSIFY] = {"classify", NULL},
    [F_PF_METHOD] = {"pf-method", NULL},
    [F_HC] = {"hc", NULL},
    [F_PF_SAMPLES] = {"pf-samples", NULL},
    [F_LAMBDA] = {"lambda", NULL},
    [F_BAND] = {"band", NULL},
    [F_MIN_HEIGHT] = {"min-height", NULL},
    [F_NEAR] = {"near", NULL},
    [F_TRANSMITTANCE] = {"transmittance", NULL},
    [F_STOP_LEVELS] = {"stop-levels", NULL},
    [F_ISA] = {"isa", NULL},
};

/* What the command line asked for. */
typedef struct render_args {
    const char *scene_path, *out_path;
    const char *value[F_NVALUES]; /* the last value given for each flag, NULL if absent */
    int force, estimate;
    dp_image_format fmt; /* from out_path's extension */
    int threads;
} render_args;

/* Prints "dappled render: FIELD: MSG". Returns 2, the exit status of bad input. */
static int bad(const char *field, const char *msg)
{
    fprintf(stderr, "dappled render: %s: %s\n", field, msg);
    return 2;
}

/* Parses a whole-string finite number that fits a float. Returns 0 on success. */
static int parse_float(const char *s, float *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || end == s || *end || !isfinite(v) || fabs(v) > 3e38)
        return -1;
    *out = (float)v;
    return 0;
}

/* Parses argv (getopt_long: "--flag value" or "--flag=value") into a. Returns -1
 * to go on, or the exit status (0 after --help, 2 on a usage error, printed). */
static int render_parse_flags(int argc, char **argv, render_args *a)
{
    struct option opts[F_HELP + 2];
    for (int i = 0; i < F_NVALUES; i++)
        opts[i] = (struct option){FLAGS[i].flag, required_argument, NULL, i};
    opts[F_FORCE] = (struct option){"force", no_argument, NULL, F_FORCE};
    opts[F_ESTIMATE] = (struct option){"estimate-error", no_argument, NULL, F_ESTIMATE};
    opts[F_OUTPUT_FILE] = (struct option){"output-file", required_argument, NULL, 'o'};
    opts[F_HELP] = (struct option){"help", no_argument, NULL, 'h'};
    opts[F_HELP + 1] = (struct option){NULL, 0, NULL, 0};
    memset(a, 0, sizeof *a);
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, ":ho:", opts, NULL)) != -1) {
        if (c == 'h') {
            render_usage(stdout);
            return 0;
        } else if (c == 'o') {
            a->out_path = optarg;
        } else if (c == F_FORCE) {
            a->force = 1;
        } else if (c == F_ESTIMATE) {
            a->estimate = 1;
        } else if (c >= 0 && c < F_NVALUES) {
            a->value[c] = optarg;
        } else {
            if (c == '?')
                render_usage(stderr);
            return srv_opt_fail("render", c, argv);
        }
    }
    if (optind < argc)
        a->scene_path = argv[optind++];
    if (optind < argc)
        return bad(argv[optind], "unexpected argument");
    if (!a->scene_path) {
        render_usage(stderr);
        return bad("scene", "a scene file (or \"default\") is required");
    }
    if (!a->out_path)
        return bad("-o", "an output image path is required");
    a->fmt = dp_image_format_from_path(a->out_path);
    if (a->fmt == DP_IMG_UNKNOWN)
        return bad("-o", "the output extension must be .png, .exr, .tif/.tiff or .pfm");
    long threads = sysconf(_SC_NPROCESSORS_ONLN);
    if (threads < 1)
        threads = 1;
    if (threads > DP_MAX_THREADS)
        threads = DP_MAX_THREADS;
    if (a->value[F_THREADS] && srv_parse_long(a->value[F_THREADS], 1, DP_MAX_THREADS, &threads))
        return bad("threads", "must be an integer in 1..256");
    a->threads = (int)threads;
    dp_error e;
    if (a->value[F_ISA] && dp_isa_select(a->value[F_ISA], &e) != DP_OK)
        return bad("isa", e.message);
    return -1;
}

/* The render request of API.md that a's flags describe, in the JSON an HTTP
 * client would POST (the scene is the loaded file, so "scene" is left out).
 * Returns a new object, or NULL with err naming the field. */
static cJSON *render_request(const render_args *a, dp_error *err)
{
    static const char *const formats[] = {[DP_IMG_PNG] = "png", [DP_IMG_EXR] = "exr", [DP_IMG_TIFF] = "tiff",
                                          [DP_IMG_PFM] = "pfm"};
    api_kv q[F_NREQUEST + 3];
    int n = 0;
    for (int i = 0; i < F_NREQUEST; i++)
        if (a->value[i])
            q[n++] = (api_kv){FLAGS[i].query, a->value[i]};
    if (a->force)
        q[n++] = (api_kv){"force", "true"};
    if (a->estimate)
        q[n++] = (api_kv){"estimate_error", "true"};
    q[n++] = (api_kv){"format", formats[a->fmt]};
    return api_render_query_to_json(q, n, err);
}

/* Applies the flags that are no part of a render request to p and to the
 * scene's prefilter settings. Returns 0, or 2 with the message printed. */
static int render_own_settings(const render_args *a, dp_scene *s, int prepared, dp_render_params *p)
{
    static const int build[] = {F_BASIS, F_CLASSIFY, F_PF_METHOD, F_HC, F_PF_SAMPLES};
    long v;
    p->threads = a->threads;
    if (a->value[F_TILE_SIZE]) {
        if (srv_parse_long(a->value[F_TILE_SIZE], 1, 4096, &v)) {
            fprintf(stderr, "dappled render: tile-size: must be an integer in 1..4096\n");
            return 2;
        }
        p->tile_size = (int)v;
    }
    for (size_t i = 0; i < sizeof build / sizeof build[0]; i++) {
        const char *val = a->value[build[i]];
        char flag[32];
        snprintf(flag, sizeof flag, "--%s", FLAGS[build[i]].flag);
        if (!val)
            continue;
        if (prepared) {
            fprintf(stderr, "dappled render: %s: a prefiltered scene file's build settings are fixed\n", flag);
            return 2;
        }
        if (srv_build_flag("render", dp_scene_prefilter_settings(s), flag, val) < 0)
            return 2;
    }
    if (a->value[F_MIN_HEIGHT]) {
        if (srv_parse_long(a->value[F_MIN_HEIGHT], 0, 255, &v))
            return bad("prefilter.min_height", "must be an integer in 0..255");
        p->traverse.min_height = (int)v;
    }
    const char *lambda = a->value[F_LAMBDA], *band = a->value[F_BAND], *tr = a->value[F_TRANSMITTANCE];
    if (lambda && !strcmp(lambda, "auto"))
        p->traverse.lambda = PF_LAMBDA_AUTO;
    else if (lambda && (parse_float(lambda, &p->traverse.lambda) || p->traverse.lambda < 0 || p->traverse.lambda > 64))
        return bad("prefilter.lambda", "must be a number in [0, 64] or auto");
    if (band && (parse_float(band, &p->traverse.band) || p->traverse.band < 0 || p->traverse.band > 0.99f))
        return bad("prefilter.band", "must be a number in [0, 0.99]");
    const char *near = a->value[F_NEAR];
    if (near && (parse_float(near, &p->traverse.near) || !(p->traverse.near >= 0) || p->traverse.near > PF_NEAR_MAX))
        return bad("prefilter.near", "must be a number in [0, 16]");
    if (tr && (p->traverse.transmittance = pf_transmittance_from_name(tr)) < 0)
        return bad("prefilter.transmittance", "must be chord, flat or gradient");
    const char *lv = a->value[F_STOP_LEVELS];
    if (lv && (p->traverse.stop_levels = pf_stop_levels_from_name(lv)) < 0)
        return bad("prefilter.stop_levels", "must be all or wide");
    return 0;
}

/* The render parameters of a over the loaded scene: the request validated by
 * api_render_parse, then the command's own settings, then core's check of the
 * whole. Returns 0, or 2 with the message naming the field printed. */
static int render_params(const render_args *a, const cJSON *req, dp_scene *s, int prepared, api_render_req *r)
{
    dp_error err;
    dp_error_clear(&err);
    if (api_render_parse(req, s, r, &err) != DP_OK) {
        fprintf(stderr, "dappled render: %s: %s\n", err.field, err.message);
        return 2;
    }
    dp_render_params *p = &r->params;
    int rc = render_own_settings(a, s, prepared, p);
    if (rc)
        return rc;
    int rays = p->rays;
    if (r->goal.kind == DP_GOAL_TARGET_RMSE || r->goal.kind == DP_GOAL_TIME_BUDGET)
        p->rays = DP_PLAN_MIN_RAYS; /* the planner picks them: the rest is checked at the fewest */
    dp_status vs = dp_render_validate(s, p, r->force, &err);
    p->rays = rays;
    if (vs != DP_OK) {
        fprintf(stderr, "dappled render: %s: %s\n", err.field, err.message);
        return 2;
    }
    return 0;
}

/* Builds the scene (and prefilters it, for a prefiltered render) unless it came
 * prepared, then renders p's window into *px (malloc'ed, caller frees).
 * Returns 0, or 1 with the message printed. */
static int render_run(dp_scene *s, api_render_req *r, int prepared, float **px, dp_render_stats *st, dp_plan *plan)
{
    dp_error err;
    dp_error_clear(&err);
    const dp_render_params *p = &r->params;
    /* Ordinary renders need no node opacities: skip the prefilter (a planner may pick either mode). */
    int ordinary = p->mode == DP_MODE_ORDINARY && (r->goal.kind == DP_GOAL_NONE || r->goal.fixed_mode >= 0);
    if (!prepared && (ordinary ? dp_scene_build(s, p->threads, &err)
                               : dp_scene_prepare(s, p->threads, NULL, &err)) != DP_OK) {
        fprintf(stderr, "dappled render: %s\n", err.message);
        return 1;
    }
    if (api_render_plan_goal(s, r, 0, &err) != DP_OK) {
        fprintf(stderr, "dappled render: %s: %s\n", err.field, err.message);
        return 2;
    }
    int wx, wy, ww, wh;
    dp_render_window(p, &wx, &wy, &ww, &wh);
    *px = malloc((size_t)ww * (size_t)wh * sizeof **px);
    if (!*px) {
        fprintf(stderr, "dappled render: out of memory for a %dx%d image\n", ww, wh);
        return 1;
    }
    if (dp_render(s, p, *px, st, &err) != DP_OK) {
        fprintf(stderr, "dappled render: %s\n", err.message);
        free(*px);
        *px = NULL;
        return 1;
    }
    dp_render_plan(s, p, plan); /* after: the render calibrated lambda "auto" if it had to */
    return 0;
}

/* n per ray, 0 for no rays. */
static double per_ray(uint64_t n, uint64_t rays) { return rays ? (double)n / (double)rays : 0.0; }

/* v as printf's %g prints it: a float setting shows as the decimal it was given as. */
static double as_g(double v)
{
    char buf[64];
    snprintf(buf, sizeof buf, "%g", v);
    return strtod(buf, NULL);
}

/* The statistics line (also stored in the image as "dapple:stats"): seconds to
 * the microsecond, rates to the unit, averages per occlusion ray to 2 or 3 places.
 * Returns its compact text (malloc'ed), or NULL out of memory. */
static char *stats_text(const dp_scene *s, const api_render_req *r, const dp_plan *plan, const dp_render_stats *st)
{
    const dp_render_params *p = &r->params;
    double secs = st->render_seconds;
    dp_scene_stats ss;
    dp_scene_get_stats(s, &ss);
    double pfs = ss.prepare.prefilter_seconds;
    uint64_t orays = st->occlusion_rays;
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "render_seconds", api_json_fixed(secs, 6));
    cJSON_AddNumberToObject(o, "camera_rays", (double)st->camera_rays);
    cJSON_AddNumberToObject(o, "occlusion_rays", (double)orays);
    cJSON_AddNumberToObject(o, "rays_per_second",
                            api_json_fixed(secs > 0 ? (double)(st->camera_rays + orays) / secs : 0, 0));
    cJSON_AddNumberToObject(o, "occlusion_rays_per_second", api_json_fixed(secs > 0 ? (double)orays / secs : 0, 0));
    cJSON_AddNumberToObject(o, "node_visits", (double)st->node_visits);
    cJSON_AddNumberToObject(o, "triangle_tests", (double)st->tri_tests);
    cJSON_AddNumberToObject(o, "occlusion_node_visits", (double)st->occlusion_node_visits);
    cJSON_AddNumberToObject(o, "occlusion_triangle_tests", (double)st->occlusion_tri_tests);
    cJSON_AddNumberToObject(o, "terminated_at_nodes", (double)st->terminated_at_nodes);
    cJSON_AddNumberToObject(o, "cone_node_visits", (double)st->occlusion_cone_visits);
    cJSON_AddNumberToObject(o, "stop_candidates", (double)st->occlusion_stop_candidates);
    cJSON_AddNumberToObject(o, "triangles", ss.triangles);
    cJSON_AddNumberToObject(o, "degenerate_dropped", ss.degenerate);
    cJSON_AddNumberToObject(o, "alpha_textures", ss.alpha_textures);
    cJSON_AddNumberToObject(o, "textured_triangles", ss.textured_triangles);
    cJSON_AddNumberToObject(o, "bvh_nodes", ss.bvh_nodes);
    cJSON_AddNumberToObject(o, "bvh_bytes", (double)ss.bvh_bytes);
    cJSON_AddNumberToObject(o, "build_seconds", api_json_fixed(ss.bvh_build_seconds, 6));
    cJSON_AddNumberToObject(o, "load_seconds", api_json_fixed(ss.load_seconds, 6));
    cJSON_AddNumberToObject(o, "threads", p->threads);
    cJSON_AddStringToObject(o, "isa", dp_isa_name(dp_isa_active()));
    cJSON_AddNumberToObject(o, "prefilter_seconds", api_json_fixed(pfs, 6));
    cJSON_AddNumberToObject(o, "prefilter_bytes", (double)ss.pf_bytes);
    cJSON_AddNumberToObject(o, "translucent_nodes", ss.pf_translucent_nodes);
    cJSON_AddNumberToObject(o, "opaque_nodes", ss.pf_opaque_nodes);
    cJSON_AddNumberToObject(o, "measured_nodes", ss.prepare.measured_nodes);
    cJSON_AddNumberToObject(o, "prefilter_nodes_per_second", api_json_fixed(pfs > 0 ? ss.pf_nodes / pfs : 0.0, 0));
    cJSON_AddNumberToObject(o, "node_visits_per_occlusion_ray",
                            api_json_fixed(per_ray(st->occlusion_node_visits, orays), 2));
    cJSON_AddNumberToObject(o, "triangle_tests_per_occlusion_ray",
                            api_json_fixed(per_ray(st->occlusion_tri_tests, orays), 2));
    cJSON_AddNumberToObject(o, "terminations_per_occlusion_ray",
                            api_json_fixed(per_ray(st->terminated_at_nodes, orays), 3));
    cJSON_AddBoolToObject(o, "prefiltered", plan->prefiltered);
    api_json_add_stop_rule(o, plan, st);
    cJSON_AddStringToObject(o, "effect", dp_effect_name(p->effect));
    cJSON_AddNumberToObject(o, "rays_per_sample", plan->rays_per_sample);
    cJSON_AddStringToObject(o, "plan", plan->notes);
    cJSON_AddNumberToObject(o, "cpu_seconds", api_json_fixed(st->cpu_seconds, 6));
    cJSON_AddStringToObject(o, "mode", p->mode == DP_MODE_ORDINARY ? "ordinary" : "prefiltered");
    cJSON_AddNumberToObject(o, "rays", p->rays);
    if (p->estimate_error)
        cJSON_AddNumberToObject(o, "estimated_rmse", api_json_fixed(dp_render_estimated_rmse(st), 6));
    if (r->autoplan.goal != DP_GOAL_NONE) {
        cJSON_AddNumberToObject(o, "predicted_rmse", api_json_fixed(r->autoplan.predicted_rmse, 6));
        cJSON_AddNumberToObject(o, "pilot_seconds", api_json_fixed(r->autoplan.pilot_cpu_s, 6));
        cJSON_AddItemToObject(o, "planner", api_autoplan_json(&r->autoplan));
    }
    char *text = o ? cJSON_PrintUnformatted(o) : NULL;
    cJSON_Delete(o);
    return text;
}

/* The settings a render ran with (stored in the image as "dapple:settings").
 * Returns its compact text (malloc'ed), or NULL out of memory. */
static char *settings_text(const dp_scene *s, const dp_render_params *p)
{
    const dp_prefilter_params *pp = dp_scene_prefilter(s);
    const pf_build_params *bp = &pp->build;
    int win[4];
    dp_render_window(p, &win[0], &win[1], &win[2], &win[3]);
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "scene", dp_scene_name(s));
    cJSON_AddStringToObject(o, "effect", dp_effect_name(p->effect));
    cJSON_AddStringToObject(o, "mode", p->mode == DP_MODE_ORDINARY ? "ordinary" : "prefiltered");
    cJSON_AddNumberToObject(o, "width", p->width);
    cJSON_AddNumberToObject(o, "height", p->height);
    cJSON_AddNumberToObject(o, "spp", p->spp);
    cJSON_AddNumberToObject(o, "rays", p->rays);
    cJSON_AddNumberToObject(o, "light", p->light);
    char seed[24]; /* its exact digits: a cJSON number keeps 15 */
    snprintf(seed, sizeof seed, "%llu", (unsigned long long)p->seed);
    cJSON_AddRawToObject(o, "seed", seed);
    cJSON_AddStringToObject(o, "output", p->output == DP_OUT_SHADED ? "shaded" : "visibility");
    if (p->estimate_error) /* other ray patterns: part of what reproduces the image */
        cJSON_AddTrueToObject(o, "estimate_error");
    cJSON_AddItemToObject(o, "tile", cJSON_CreateIntArray(win, 4));
    cJSON *pf = cJSON_AddObjectToObject(o, "prefilter");
    cJSON_AddStringToObject(pf, "basis", pf_basis_name(bp->basis));
    cJSON_AddStringToObject(pf, "classify", pp->classify);
    cJSON_AddNumberToObject(pf, "hc", bp->hc);
    cJSON_AddNumberToObject(pf, "samples", bp->samples);
    if (p->traverse.lambda == PF_LAMBDA_AUTO)
        cJSON_AddStringToObject(pf, "lambda", "auto");
    else
        cJSON_AddNumberToObject(pf, "lambda", as_g(p->traverse.lambda));
    cJSON_AddNumberToObject(pf, "band", as_g(p->traverse.band));
    cJSON_AddNumberToObject(pf, "min_height", p->traverse.min_height);
    cJSON_AddNumberToObject(pf, "near", as_g(pf_near_for_effect(&p->traverse, p->effect == DP_SHADOW)));
    cJSON_AddStringToObject(pf, "transmittance", pf_transmittance_name(p->traverse.transmittance));
    cJSON_AddStringToObject(pf, "stop_levels", pf_stop_levels_name(p->traverse.stop_levels));
    char *text = o && pf ? cJSON_PrintUnformatted(o) : NULL;
    cJSON_Delete(o);
    return text;
}

/* Writes the rendered window to a's output file with the settings and
 * statistics as metadata. Returns 0, or 1 with the message printed. */
static int render_write(const render_args *a, const dp_scene *s, const dp_render_params *p, const char *stats,
                        const float *px)
{
    char *settings = settings_text(s, p);
    if (!settings) {
        fprintf(stderr, "dappled render: out of memory\n");
        return 1;
    }
    int wx, wy, ww, wh;
    dp_render_window(p, &wx, &wy, &ww, &wh);
    dp_kv meta[] = {{"dapple:settings", settings}, {"dapple:stats", stats}, {"Software", "dapple"}};
    dp_error err;
    dp_error_clear(&err);
    dp_status st = dp_image_write(a->out_path, a->fmt, ww, wh, 1, px, meta, 3, &err);
    free(settings);
    if (st != DP_OK) {
        fprintf(stderr, "dappled render: %s\n", err.message);
        return 1;
    }
    return 0;
}

int srv_cmd_render(int argc, char **argv)
{
    render_args a;
    int rc = render_parse_flags(argc, argv, &a);
    if (rc >= 0)
        return rc;
    dp_error err;
    dp_error_clear(&err);
    cJSON *req = render_request(&a, &err);
    if (!req) {
        fprintf(stderr, "dappled render: %s: %s\n", err.field, err.message);
        return err.code == DP_ERR_NOMEM ? 1 : 2;
    }
    dp_scene *s;
    int prepared;
    rc = srv_load_scene("render", a.scene_path, &s, &prepared);
    if (rc) {
        cJSON_Delete(req);
        return rc;
    }
    api_render_req r;
    float *px = NULL;
    dp_render_stats st;
    dp_plan plan;
    rc = render_params(&a, req, s, prepared, &r);
    cJSON_Delete(req);
    if (rc == 0)
        rc = render_run(s, &r, prepared, &px, &st, &plan);
    if (rc == 0) {
        char *stats = stats_text(s, &r, &plan, &st);
        rc = stats ? render_write(&a, s, &r.params, stats, px) : 1;
        if (!stats)
            fprintf(stderr, "dappled render: out of memory\n");
        else if (rc == 0)
            printf("%s\n", stats);
        free(stats);
    }
    free(px);
    dp_scene_release(s);
    return rc;
}
