/* scale.c - `dapple_bench scale`: cost against triangle count, same canopy.
 *
 * Procedural trees of N leaves (2 triangles each) whose leaf size shrinks as N
 * grows, so the canopy's optical depth stays the same (core/scene/procedural.c):
 * what changes is only how finely the same occluder is cut. Per size: load
 * (generate), BVH build and prefilter seconds, resident bytes, Embree's build
 * seconds and bytes, and the CPU time per wide occlusion ray (AO with 16 rays:
 * each ray stands for 2pi/16 sr; shadow from a rect light with 16 rays) in
 * ordinary, prefiltered and Embree traversal. Camera rays are timed on their
 * own (a pass whose occlusion rays return at once) and subtracted. */
#include "bench.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/clock.h"
#include "core/render/lambda_auto.h"

#define SCALE_MAX_EFFECTS 2

typedef struct scale_args {
    const char *out;
    int leaves[BH_MAX_LIST], nleaves;
    int width, height, spp, rays, threads;
    int effects[SCALE_MAX_EFFECTS], neffects;
    int embree;
} scale_args;

/* Parses the scaling flags into *a. Returns 0, or -1 after printing the usage. */
static int parse_args(int argc, char **argv, scale_args *a)
{
    memset(a, 0, sizeof *a);
    a->width = a->height = 64;
    a->spp = 4, a->rays = 16, a->threads = 2, a->embree = 1;
    a->effects[0] = DP_AO, a->effects[1] = DP_SHADOW, a->neffects = 2;
    a->nleaves = bh_parse_ints("50000,158114,500000", a->leaves);
    for (int i = 0; i + 1 < argc; i += 2) {
        const char *k = argv[i], *v = argv[i + 1];
        if (!strcmp(k, "--out")) a->out = v;
        else if (!strcmp(k, "--leaves")) a->nleaves = bh_parse_ints(v, a->leaves);
        else if (!strcmp(k, "--width")) a->width = atoi(v);
        else if (!strcmp(k, "--height")) a->height = atoi(v);
        else if (!strcmp(k, "--spp")) a->spp = atoi(v);
        else if (!strcmp(k, "--rays")) a->rays = atoi(v);
        else if (!strcmp(k, "--threads")) a->threads = atoi(v);
        else if (!strcmp(k, "--embree")) a->embree = atoi(v);
        else if (!strcmp(k, "--effects")) {
            char buf[64], *tok[SCALE_MAX_EFFECTS];
            snprintf(buf, sizeof buf, "%s", v);
            a->neffects = bh_split(buf, tok, SCALE_MAX_EFFECTS);
            for (int e = 0; e < a->neffects; e++)
                if ((a->effects[e] = dp_effect_from_name(tok[e])) < 0)
                    a->neffects = 0;
        } else {
            fprintf(stderr, "scale: unknown flag %s\n", k);
            return -1;
        }
    }
    if (!a->out || a->nleaves < 1 || a->neffects < 1 || a->rays < 2) {
        fprintf(stderr, "usage: dapple_bench scale --out FILE.jsonl [--leaves 50000,500000] [--effects ao,shadow]\n"
                        "  [--width W --height H --spp S --rays R (>= 2) --threads N --embree 0|1]\n");
        return -1;
    }
    return 0;
}

/* The scaling tree: N leaves over a ground plane, lit by a rect light, framed on the canopy. */
static int scene_text(int leaves, char *buf, size_t n)
{
    return snprintf(buf, n,
                    "{\"name\":\"tree-%d\",\"geometry\":[{\"procedural\":\"tree\",\"leaves\":%d,\"seed\":5,"
                    "\"opacity\":0.85},{\"procedural\":\"ground\",\"size\":12,\"opacity\":1.0}],"
                    "\"lights\":[{\"type\":\"rect\",\"corner\":[-3,8,1],\"u\":[1.5,0,0],\"v\":[0,0,1.5]}],"
                    "\"camera\":{\"eye\":[0,2.6,5.6],\"look_at\":[0,2.4,0],\"fov_deg\":34},"
                    "\"effects\":[\"ao\",\"shadow\"],\"ao\":{\"distance\":1.0}}",
                    leaves, leaves);
}

/* A transmittance query that traces nothing (for the camera-only pass). */
static float no_occlusion(void *ctx, const dp_ray *ray, uint64_t key)
{
    (void)ctx, (void)ray, (void)key;
    return 1.0f;
}

/* CPU seconds of a pass that traces only the camera rays (occlusion rays return 1 at once). */
static double camera_only(const dp_scene *s, const dp_render_params *p, const bh_tracer *tr, float *px)
{
    bh_tracer t = *tr;
    t.transmittance = no_occlusion;
    t.batch = 0; /* one by one, through no_occlusion */
    t.transmittance_n = NULL;
    bh_stats st;
    dp_error err;
    return bh_render(s, p, p->seed, &t, px, &st, &err) == DP_OK ? st.cpu_seconds : NAN;
}

/* Times one effect in all three traversals and writes its fields (a JSON fragment). */
static void time_effect(dp_scene *s, const scale_args *a, int effect, bh_embree *emb, float *px, FILE *out)
{
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = effect;
    p.width = a->width, p.height = a->height, p.spp = a->spp, p.rays = a->rays;
    p.threads = a->threads, p.tile_size = 8;
    bh_ours o = {s, NULL, p.traverse};
    bh_tracer to;
    bh_ours_tracer(&o, &to);
    double cam = camera_only(s, &p, &to, px);
    /* The scene's default lambda "auto" is calibrated before the timing, a
     * one-time cost per scene and effect as prefiltering is. */
    dp_lambda_auto_prepare(s, a->threads);
    const char *en = dp_effect_name(effect);
    for (int mode = 0; mode < 2; mode++) {
        p.mode = mode == 0 ? DP_MODE_ORDINARY : DP_MODE_PREFILTERED;
        dp_render_stats st;
        dp_error err;
        double c0 = bh_cpu_seconds();
        if (dp_render(s, &p, px, &st, &err) != DP_OK) {
            fprintf(stderr, "scale: %s\n", err.message);
            return;
        }
        double cpu = bh_cpu_seconds() - c0;
        const char *m = mode == 0 ? "ordinary" : "prefiltered";
        double per = st.occlusion_rays ? (cpu - cam) / (double)st.occlusion_rays : NAN;
        fprintf(out, ",\"%s_%s\":{\"cpu_seconds\":%.6f,\"wall_seconds\":%.6f,\"camera_cpu_seconds\":%.6f,"
                     "\"occlusion_rays\":%llu,\"us_per_ray\":%.5f,\"nodes_per_ray\":%.3f,\"tris_per_ray\":%.3f,"
                     "\"stops_per_ray\":%.3f}",
                en, m, cpu, st.render_seconds, cam, (unsigned long long)st.occlusion_rays, 1e6 * per,
                (double)st.occlusion_node_visits / (double)st.occlusion_rays,
                (double)st.occlusion_tri_tests / (double)st.occlusion_rays,
                (double)st.terminated_at_nodes / (double)st.occlusion_rays);
        fprintf(stderr, "  %-6s %-11s %.3f us/ray\n", en, m, 1e6 * per);
    }
    if (emb) {
        bh_tracer te;
        bh_embree_tracer(emb, &te);
        double ecam = camera_only(s, &p, &te, px);
        p.mode = DP_MODE_ORDINARY;
        bh_stats st;
        dp_error err;
        if (bh_render(s, &p, p.seed, &te, px, &st, &err) != DP_OK)
            return;
        double per = st.occlusion_rays ? (st.cpu_seconds - ecam) / (double)st.occlusion_rays : NAN;
        fprintf(out, ",\"%s_embree\":{\"cpu_seconds\":%.6f,\"wall_seconds\":%.6f,\"camera_cpu_seconds\":%.6f,"
                     "\"occlusion_rays\":%llu,\"us_per_ray\":%.5f}",
                en, st.cpu_seconds, st.seconds, ecam, (unsigned long long)st.occlusion_rays, 1e6 * per);
        fprintf(stderr, "  %-6s %-11s %.3f us/ray\n", en, "embree", 1e6 * per);
    }
}

/* Builds, prefilters and times one tree; writes a "scale" record. Returns 0 or -1. */
static int one_size(const scale_args *a, int leaves, FILE *out)
{
    char text[1024];
    scene_text(leaves, text, sizeof text);
    dp_error err;
    size_t rss0 = bh_rss_bytes();
    double t0 = dp_now_seconds();
    dp_load_opts lo = {"", 0, 0};
    dp_scene *s = dp_scene_parse(text, strlen(text), &lo, &err);
    if (!s) {
        fprintf(stderr, "scale: %s\n", err.message);
        return -1;
    }
    double load = dp_now_seconds() - t0;
    if (dp_scene_prepare(s, a->threads, NULL, &err) != DP_OK) {
        fprintf(stderr, "scale: %s\n", err.message);
        dp_scene_free(s);
        return -1;
    }
    size_t rss1 = bh_rss_bytes();
    fprintf(stderr, "scale: %u triangles: load %.2f s, build %.2f s, prefilter %.2f s\n", s->bvh.ntris, load,
            s->info.build_seconds, s->info.prefilter_seconds);
    bh_embree *emb = NULL;
    double ebuild = 0;
    size_t ebytes = 0, rss2 = rss1;
    if (a->embree && bh_embree_available()) {
        char why[256];
        emb = bh_embree_new(&s->bvh, a->threads, 0, &ebuild, &ebytes, why, sizeof why);
        if (!emb)
            fprintf(stderr, "scale: Embree skipped: %s\n", why);
        rss2 = bh_rss_bytes();
    }
    float *px = malloc((size_t)a->width * (size_t)a->height * sizeof *px);
    if (!px) {
        bh_embree_free(emb);
        dp_scene_free(s);
        return -1;
    }
    uint32_t n = s->bvh.ntris;
    fprintf(out, "{\"kind\":\"scale\",\"leaves\":%d,\"triangles\":%u,\"bvh_nodes\":%u,\"threads\":%d,"
                 "\"load_seconds\":%.6f,\"build_seconds\":%.6f,\"prefilter_seconds\":%.6f,"
                 "\"scene_bytes\":%zu,\"bvh_bytes\":%zu,\"prefilter_bytes\":%zu,\"rss_delta_bytes\":%zu,"
                 "\"embree\":%s,\"embree_build_seconds\":%.6f,\"embree_bytes\":%zu,\"embree_rss_delta_bytes\":%zu,"
                 "\"width\":%d,\"height\":%d,\"spp\":%d,\"rays\":%d",
            leaves, n, s->bvh.nnodes, a->threads, load, s->info.build_seconds, s->info.prefilter_seconds,
            dp_scene_bytes(s), bvh_bytes(&s->bvh), pf_bytes(&s->pf), rss1 > rss0 ? rss1 - rss0 : 0,
            emb ? "true" : "false", ebuild, ebytes, rss2 > rss1 ? rss2 - rss1 : 0, a->width, a->height, a->spp,
            a->rays);
    for (int e = 0; e < a->neffects; e++)
        time_effect(s, a, a->effects[e], emb, px, out);
    fprintf(out, "}\n");
    free(px);
    bh_embree_free(emb);
    dp_scene_free(s);
    return 0;
}

int bh_cmd_scale(int argc, char **argv)
{
    scale_args a;
    if (parse_args(argc, argv, &a) != 0)
        return 2;
    FILE *out = fopen(a.out, "a");
    if (!out) {
        fprintf(stderr, "scale: cannot open %s\n", a.out);
        return 1;
    }
    setvbuf(out, NULL, _IOLBF, 0);
    int rc = 0;
    for (int i = 0; i < a.nleaves && rc == 0; i++)
        rc = one_size(&a, a.leaves[i], out) == 0 ? 0 : 1;
    fclose(out);
    return rc;
}
