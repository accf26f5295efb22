/* cmd_render.c - `dappled render`: load, build, render, write, report. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/io/image.h"
#include "core/render/render.h"
#include "core/scene/scene.h"
#include "cli.h"

static void render_usage(FILE *f)
{
    fprintf(f,
            "usage: dappled render SCENE.json|default -o OUT.{png,exr,tiff,pfm} [flags]\n\n"
            "  -o, --output-file F  image to write; the extension picks the format\n"
            "  --effect E        shadow | ao (default: the scene's first effect)\n"
            "  --force           render an effect the scene does not declare\n"
            "  --mode M          prefiltered | ordinary (default prefiltered)\n"
            "  --width W         1..16384 (default 256)\n"
            "  --height H        1..16384 (default 256)\n"
            "  --spp N           camera samples per pixel, 1..4096 (default 4)\n"
            "  --rays N          occlusion rays per camera sample, 1..4096 (default 16)\n"
            "  --light I         light index for shadow (default 0)\n"
            "  --ao-distance D   AO ray length (default: the scene's ao.distance)\n"
            "  --output O        visibility | shaded (default visibility)\n"
            "  --seed S          random seed (default 1)\n"
            "  --threads N       render and build threads (default: online cores)\n"
            "  --tile X,Y,W,H    render only that window of the image\n"
            "  --tile-size N     scheduling tile side in pixels (default 32)\n"
            "  --camera-eye X,Y,Z --camera-look-at X,Y,Z --camera-up X,Y,Z --camera-fov DEG\n"
            "prefiltering (override the scene's prefilter block):\n"
            "  --basis B         cube3 | sh6 | dc\n"
            "  --classify C      auto | translucent | opaque\n"
            "  --pf-method M     estimate | measure (how nodes below h_c get their opacity)\n"
            "  --hc N            correlation height, 0..16\n"
            "  --pf-samples K    K x K rays or directions per texel, 1..16\n"
            "  --lambda L        stop at nodes smaller than L x the cone width, 0..64 (0: never)\n"
            "  --band B          blending band, 0..0.99\n"
            "  --min-height N    lowest node height a ray may stop at\n"
            "  --transmittance T chord | flat: a stop composites (1 - alpha)^(chord / mean chord), or 1 - alpha\n");
}

static int bad(const char *field, const char *msg)
{
    fprintf(stderr, "dappled render: %s: %s\n", field, msg);
    return 2;
}

/* Parses a whole-string integer in [lo, hi]. Returns 0 on success. */
static int parse_int(const char *s, long lo, long hi, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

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

static int parse_vec3(const char *s, dp_vec3 *out)
{
    char buf[256], *save = NULL;
    float c[3];
    snprintf(buf, sizeof buf, "%s", s);
    char *tok = strtok_r(buf, ",", &save);
    for (int i = 0; i < 3; i++) {
        if (!tok || parse_float(tok, &c[i]))
            return -1;
        tok = strtok_r(NULL, ",", &save);
    }
    if (tok)
        return -1;
    *out = v3(c[0], c[1], c[2]);
    return 0;
}

static double per_ray(uint64_t n, uint64_t rays) { return rays ? (double)n / (double)rays : 0.0; }

/* Writes the statistics line (also stored in the image as "dapple:stats"). */
static void format_stats(char *buf, size_t n, const dp_scene *s, const dp_render_params *p, const dp_plan *plan,
                         const dp_render_stats *st)
{
    double rps = st->render_seconds > 0 ? (double)(st->camera_rays + st->occlusion_rays) / st->render_seconds : 0;
    snprintf(buf, n,
             "{\"render_seconds\":%.6f,\"camera_rays\":%llu,\"occlusion_rays\":%llu,\"rays_per_second\":%.0f,"
             "\"occlusion_rays_per_second\":%.0f,\"node_visits\":%llu,\"triangle_tests\":%llu,"
             "\"occlusion_node_visits\":%llu,\"occlusion_triangle_tests\":%llu,\"terminated_at_nodes\":%llu,\"triangles\":%u,\"degenerate_dropped\":%u,\"bvh_nodes\":%u,"
             "\"bvh_bytes\":%zu,\"build_seconds\":%.6f,\"load_seconds\":%.6f,\"threads\":%d,"
             "\"prefilter_seconds\":%.6f,\"prefilter_bytes\":%zu,\"translucent_nodes\":%u,\"opaque_nodes\":%u,"
             "\"prefilter_nodes_per_second\":%.0f,\"node_visits_per_occlusion_ray\":%.2f,"
             "\"triangle_tests_per_occlusion_ray\":%.2f,\"terminations_per_occlusion_ray\":%.3f,"
             "\"prefiltered\":%s,\"effect\":\"%s\",\"rays_per_sample\":%d,\"plan\":\"%s\"}",
             st->render_seconds, (unsigned long long)st->camera_rays, (unsigned long long)st->occlusion_rays, rps,
             st->render_seconds > 0 ? (double)st->occlusion_rays / st->render_seconds : 0,
             (unsigned long long)st->node_visits, (unsigned long long)st->tri_tests,
             (unsigned long long)st->occlusion_node_visits, (unsigned long long)st->occlusion_tri_tests,
             (unsigned long long)st->terminated_at_nodes, s->geom.count, s->geom.degenerate, s->bvh.nnodes,
             bvh_bytes(&s->bvh), s->bvh.build_seconds, s->load_seconds, p->threads, s->info.prefilter_seconds,
             pf_bytes(&s->pf), s->pf.translucent_nodes, s->pf.opaque_nodes,
             s->info.prefilter_seconds > 0 ? s->pf.nnodes / s->info.prefilter_seconds : 0.0,
             per_ray(st->occlusion_node_visits, st->occlusion_rays), per_ray(st->occlusion_tri_tests, st->occlusion_rays),
             per_ray(st->terminated_at_nodes, st->occlusion_rays), plan->prefiltered ? "true" : "false",
             dp_effect_name(p->effect),
             plan->rays_per_sample, plan->notes);
}

int srv_cmd_render(int argc, char **argv)
{
    const char *scene_path = NULL, *out_path = NULL;
    const char *effect = NULL, *mode = NULL, *output = NULL, *tile = NULL;
    const char *opt_w = NULL, *opt_h = NULL, *opt_spp = NULL, *opt_rays = NULL, *opt_seed = NULL;
    const char *opt_threads = NULL, *opt_light = NULL, *opt_aod = NULL, *opt_ts = NULL;
    const char *opt_eye = NULL, *opt_at = NULL, *opt_up = NULL, *opt_fov = NULL;
    const char *opt_basis = NULL, *opt_classify = NULL, *opt_method = NULL, *opt_hc = NULL, *opt_pfs = NULL;
    const char *opt_lambda = NULL, *opt_band = NULL, *opt_minh = NULL, *opt_transmit = NULL;
    int force = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char **slot = NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            render_usage(stdout);
            return 0;
        } else if (!strcmp(a, "--force")) {
            force = 1;
            continue;
        }
        else if (!strcmp(a, "-o") || !strcmp(a, "--output-file")) slot = &out_path;
        else if (!strcmp(a, "--effect")) slot = &effect;
        else if (!strcmp(a, "--mode")) slot = &mode;
        else if (!strcmp(a, "--output")) slot = &output;
        else if (!strcmp(a, "--width")) slot = &opt_w;
        else if (!strcmp(a, "--height")) slot = &opt_h;
        else if (!strcmp(a, "--spp")) slot = &opt_spp;
        else if (!strcmp(a, "--rays")) slot = &opt_rays;
        else if (!strcmp(a, "--seed")) slot = &opt_seed;
        else if (!strcmp(a, "--threads")) slot = &opt_threads;
        else if (!strcmp(a, "--light")) slot = &opt_light;
        else if (!strcmp(a, "--ao-distance")) slot = &opt_aod;
        else if (!strcmp(a, "--tile")) slot = &tile;
        else if (!strcmp(a, "--tile-size")) slot = &opt_ts;
        else if (!strcmp(a, "--camera-eye")) slot = &opt_eye;
        else if (!strcmp(a, "--camera-look-at")) slot = &opt_at;
        else if (!strcmp(a, "--camera-up")) slot = &opt_up;
        else if (!strcmp(a, "--camera-fov")) slot = &opt_fov;
        else if (!strcmp(a, "--basis")) slot = &opt_basis;
        else if (!strcmp(a, "--classify")) slot = &opt_classify;
        else if (!strcmp(a, "--pf-method")) slot = &opt_method;
        else if (!strcmp(a, "--hc")) slot = &opt_hc;
        else if (!strcmp(a, "--pf-samples")) slot = &opt_pfs;
        else if (!strcmp(a, "--lambda")) slot = &opt_lambda;
        else if (!strcmp(a, "--band")) slot = &opt_band;
        else if (!strcmp(a, "--min-height")) slot = &opt_minh;
        else if (!strcmp(a, "--transmittance")) slot = &opt_transmit;
        else if (a[0] == '-' && a[1]) {
            render_usage(stderr);
            return bad(a, "unknown flag");
        } else if (!scene_path) {
            scene_path = a;
            continue;
        } else {
            return bad(a, "unexpected argument");
        }
        if (i + 1 >= argc)
            return bad(a, "needs a value");
        *slot = argv[++i];
    }
    if (!scene_path) {
        render_usage(stderr);
        return bad("scene", "a scene file (or \"default\") is required");
    }
    if (!out_path)
        return bad("-o", "an output image path is required");
    dp_image_format fmt = dp_image_format_from_path(out_path);
    if (fmt == DP_IMG_UNKNOWN)
        return bad("-o", "the output extension must be .png, .exr, .tif/.tiff or .pfm");

    long threads = sysconf(_SC_NPROCESSORS_ONLN);
    long v;
    if (threads < 1)
        threads = 1;
    if (threads > DP_MAX_THREADS)
        threads = DP_MAX_THREADS;
    if (opt_threads && parse_int(opt_threads, 1, DP_MAX_THREADS, &threads))
        return bad("threads", "must be an integer in 1..256");

    dp_error err;
    dp_error_clear(&err);
    dp_scene *s;
    int prepared;
    int lrc = srv_load_scene("render", scene_path, &s, &prepared);
    if (lrc)
        return lrc;
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.threads = (int)threads;
    int rc = 2;
    if (effect && (p.effect = dp_effect_from_name(effect)) < 0) {
        rc = bad("effect", "must be shadow or ao");
        goto out;
    }
    if (mode) {
        if (!strcmp(mode, "prefiltered"))
            p.mode = DP_MODE_PREFILTERED;
        else if (!strcmp(mode, "ordinary"))
            p.mode = DP_MODE_ORDINARY;
        else {
            rc = bad("mode", "must be prefiltered or ordinary");
            goto out;
        }
    }
    if (output) {
        if (!strcmp(output, "visibility"))
            p.output = DP_OUT_VISIBILITY;
        else if (!strcmp(output, "shaded"))
            p.output = DP_OUT_SHADED;
        else {
            rc = bad("output", "must be visibility or shaded");
            goto out;
        }
    }
    struct {
        const char *opt, *field;
        long lo, hi;
        int *dst;
    } ints[] = {{opt_w, "width", 1, DP_MAX_IMAGE_SIDE, &p.width},   {opt_h, "height", 1, DP_MAX_IMAGE_SIDE, &p.height},
                {opt_spp, "spp", 1, DP_MAX_SPP, &p.spp},            {opt_rays, "rays", 1, DP_MAX_RAYS, &p.rays},
                {opt_light, "light", 0, DP_MAX_LIGHTS - 1, &p.light}, {opt_ts, "tile-size", 1, 4096, &p.tile_size}};
    for (size_t i = 0; i < sizeof ints / sizeof ints[0]; i++) {
        if (!ints[i].opt)
            continue;
        if (parse_int(ints[i].opt, ints[i].lo, ints[i].hi, &v)) {
            fprintf(stderr, "dappled render: %s: must be an integer in %ld..%ld\n", ints[i].field, ints[i].lo,
                    ints[i].hi);
            goto out;
        }
        *ints[i].dst = (int)v;
    }
    if (opt_seed) {
        char *end;
        errno = 0;
        unsigned long long sd = strtoull(opt_seed, &end, 10);
        if (errno || end == opt_seed || *end || opt_seed[0] == '-') {
            rc = bad("seed", "must be a non-negative integer");
            goto out;
        }
        p.seed = sd;
    }
    if (opt_aod && (parse_float(opt_aod, &p.ao_distance) || !(p.ao_distance > 0))) {
        rc = bad("ao_distance", "must be a finite number > 0");
        goto out;
    }
    if ((opt_eye && parse_vec3(opt_eye, &p.camera.eye)) || (opt_at && parse_vec3(opt_at, &p.camera.look_at)) ||
        (opt_up && parse_vec3(opt_up, &p.camera.up))) {
        rc = bad("camera", "vectors are three comma-separated finite numbers");
        goto out;
    }
    if (opt_fov && parse_float(opt_fov, &p.camera.fov_deg)) {
        rc = bad("camera.fov_deg", "must be a number in (0, 180)");
        goto out;
    }
    if (tile) {
        long t[4];
        char buf[128], *save = NULL, *tok;
        snprintf(buf, sizeof buf, "%s", tile);
        tok = strtok_r(buf, ",", &save);
        for (int i = 0; i < 4; i++) {
            if (!tok || parse_int(tok, 0, DP_MAX_IMAGE_SIDE, &t[i])) {
                rc = bad("tile", "must be X,Y,W,H (non-negative integers)");
                goto out;
            }
            tok = strtok_r(NULL, ",", &save);
        }
        p.tile_x = (int)t[0];
        p.tile_y = (int)t[1];
        p.tile_w = (int)t[2];
        p.tile_h = (int)t[3];
    }
    pf_build_params *bp = &s->prefilter.build;
    const char *bflags[] = {"--basis", "--classify", "--pf-method", "--hc", "--pf-samples"};
    const char *bvals[] = {opt_basis, opt_classify, opt_method, opt_hc, opt_pfs};
    for (int i = 0; i < 5; i++)
        if (bvals[i] && (prepared || srv_build_flag("render", &s->prefilter, bflags[i], bvals[i]) < 0)) {
            if (prepared)
                fprintf(stderr, "dappled render: %s: a prefiltered scene file's build settings are fixed\n",
                        bflags[i]);
            goto out;
        }
    if (opt_minh) {
        if (parse_int(opt_minh, 0, 255, &v)) {
            rc = bad("prefilter.min_height", "must be an integer in 0..255");
            goto out;
        }
        p.traverse.min_height = (int)v;
    }
    if (opt_lambda && (parse_float(opt_lambda, &p.traverse.lambda) || p.traverse.lambda < 0 ||
                       p.traverse.lambda > 64)) {
        rc = bad("prefilter.lambda", "must be a number in [0, 64]");
        goto out;
    }
    if (opt_band && (parse_float(opt_band, &p.traverse.band) || p.traverse.band < 0 || p.traverse.band > 0.99f)) {
        rc = bad("prefilter.band", "must be a number in [0, 0.99]");
        goto out;
    }
    if (opt_transmit && (p.traverse.transmittance = pf_transmittance_from_name(opt_transmit)) < 0) {
        rc = bad("prefilter.transmittance", "must be chord or flat");
        goto out;
    }
    if (dp_render_validate(s, &p, force, &err) != DP_OK) {
        fprintf(stderr, "dappled render: %s: %s\n", err.field, err.message);
        goto out;
    }
    rc = 1;
    /* Ordinary renders need no node opacities: skip the prefilter. */
    if (!prepared && (p.mode == DP_MODE_ORDINARY ? dp_scene_build(s, p.threads, &err)
                                                 : dp_scene_prepare(s, p.threads, NULL, &err)) != DP_OK) {
        fprintf(stderr, "dappled render: %s\n", err.message);
        goto out;
    }
    int wx, wy, ww, wh;
    dp_render_window(&p, &wx, &wy, &ww, &wh);
    float *px = malloc((size_t)ww * (size_t)wh * sizeof *px);
    if (!px) {
        fprintf(stderr, "dappled render: out of memory for a %dx%d image\n", ww, wh);
        goto out;
    }
    dp_render_stats st;
    dp_plan plan;
    dp_render_plan(s, &p, &plan);
    if (dp_render(s, &p, px, &st, &err) != DP_OK) {
        fprintf(stderr, "dappled render: %s\n", err.message);
        free(px);
        goto out;
    }
    char stats[2048], settings[1024];
    format_stats(stats, sizeof stats, s, &p, &plan, &st);
    snprintf(settings, sizeof settings,
             "{\"scene\":\"%s\",\"effect\":\"%s\",\"mode\":\"%s\",\"width\":%d,\"height\":%d,\"spp\":%d,"
             "\"rays\":%d,\"light\":%d,\"seed\":%llu,\"output\":\"%s\",\"tile\":[%d,%d,%d,%d],"
             "\"prefilter\":{\"basis\":\"%s\",\"classify\":\"%s\",\"hc\":%d,\"samples\":%d,\"lambda\":%g,"
             "\"band\":%g,\"min_height\":%d,\"transmittance\":\"%s\"}}",
             s->name, dp_effect_name(p.effect), p.mode == DP_MODE_ORDINARY ? "ordinary" : "prefiltered", p.width,
             p.height, p.spp, p.rays, p.light, (unsigned long long)p.seed,
             p.output == DP_OUT_SHADED ? "shaded" : "visibility", wx, wy, ww, wh, pf_basis_name(bp->basis),
             s->prefilter.classify, bp->hc, bp->samples, (double)p.traverse.lambda, (double)p.traverse.band,
             p.traverse.min_height, pf_transmittance_name(p.traverse.transmittance));
    dp_kv meta[] = {{"dapple:settings", settings}, {"dapple:stats", stats}, {"Software", "dapple"}};
    if (dp_image_write(out_path, fmt, ww, wh, 1, px, meta, 3, &err) != DP_OK) {
        fprintf(stderr, "dappled render: %s\n", err.message);
        free(px);
        goto out;
    }
    free(px);
    printf("%s\n", stats);
    rc = 0;
out:
    dp_scene_free(s);
    return rc;
}
