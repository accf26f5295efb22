/* sweep.c - `dapple_bench sweep`: what accuracy costs in time, for one scene.
 *
 * Loads and builds the scene once, prefilters it once per variant (cube3, sh6,
 * dc; cube3-translucent = cube3 with every node translucent, the paper's
 * independence assumption everywhere, to show the leaks classification removes), builds
 * Embree over the same triangles, and renders every variant at every ray
 * count, interleaved (ray count outer, variant inner) so that load from other
 * processes hits all variants alike. Each image is compared with a converged
 * ordinary reference: the mean of two renders that share the sweep's camera
 * samples (same seed) but have independent light/hemisphere samples, so the
 * RMSE measures occlusion error, not camera-sample aliasing, which is common to
 * every mode. Their difference gives the reference's own noise, which is
 * reported and subtracted in quadrature (rmse_corrected). */
#include "bench.h"
#include "core/render/lambda_auto.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "core/util/clock.h"
#include "core/util/hash.h"
#include "core/io/image.h"

#define MAX_VARIANTS 12
#define REF_LIGHT_SEED 0x5eed0000u /* + 1, + 2: the two reference halves */

typedef struct sweep_args {
    const char *scene, *name, *ref_name, *out, *ref_dir, *img_dir;
    int effect, width, height, spp, threads, ref_rays, repeat, peer_rays;
    uint64_t seed;
    int rays[BH_MAX_LIST], nrays;
    char modes_buf[256];
    char *modes[MAX_VARIANTS];
    int nmodes;
} sweep_args;

typedef struct variant {
    const char *name;
    int kind; /* 0 ordinary, 1 prefiltered, 2 embree */
    dp_prefilter pf;
    pf_build_params bp;
    pf_traverse_params tp;
} variant;

/* A prefiltered variant's name: BASIS[-OPTION]..., options translucent,
 * measure, flat (the paper's T *= 1 - alpha at a stop), chord (no gradient), hc=N, samples=K,
 * lambda=X (or lambda=auto: one such variant a sweep, as the calibration is
 * kept in the scene), band=X, near=X, min_height=N over the scene's
 * own settings (cube3-lambda=2-hc=3). Returns 0, or -1 for an unknown option. */
static int variant_options(const char *name, pf_build_params *bp, pf_traverse_params *tp)
{
    const char *o = strchr(name, '-');
    while (o) {
        o++;
        size_t n = strcspn(o, "-");
        char opt[64];
        snprintf(opt, sizeof opt, "%.*s", (int)(n < sizeof opt ? n : sizeof opt - 1), o);
        char *eq = strchr(opt, '=');
        double v = eq ? atof(eq + 1) : 0;
        if (eq)
            *eq = 0;
        if (!strcmp(opt, "translucent") && !eq)
            bp->classify = PF_CLASSIFY_TRANSLUCENT;
        else if (pf_method_from_name(opt) >= 0 && !eq)
            bp->method = pf_method_from_name(opt);
        else if (!strcmp(opt, "hc") && eq)
            bp->hc = (int)v;
        else if (!strcmp(opt, "samples") && eq)
            bp->samples = (int)v;
        else if (!strcmp(opt, "lambda") && eq)
            tp->lambda = !strcmp(eq + 1, "auto") ? PF_LAMBDA_AUTO : (float)v;
        else if (!strcmp(opt, "band") && eq)
            tp->band = (float)v;
        else if (!strcmp(opt, "near") && eq)
            tp->near = (float)v;
        else if (!strcmp(opt, "min_height") && eq)
            tp->min_height = (int)v;
        else if (!strcmp(opt, "flat") && !eq)
            tp->transmittance = PF_TRANSMIT_FLAT;
        else if (!strcmp(opt, "chord") && !eq)
            tp->transmittance = PF_TRANSMIT_CHORD;
        else if (!strcmp(opt, "wide") && !eq)
            tp->stop_levels = PF_STOP_WIDE;
        else
            return -1;
        o = strchr(o, '-');
    }
    return 0;
}

/* Parses the sweep's flags into *a. Returns 0, or -1 after printing why. */
static int parse_args(int argc, char **argv, sweep_args *a)
{
    memset(a, 0, sizeof *a);
    a->effect = DP_SHADOW;
    a->width = 64, a->height = 48, a->spp = 25, a->threads = 2, a->ref_rays = 256, a->repeat = 1;
    a->seed = 1;
    a->ref_dir = "build/bench/ref";
    a->peer_rays = 16;
    snprintf(a->modes_buf, sizeof a->modes_buf, "ordinary,cube3,sh6,dc,embree");
    a->nrays = bh_parse_ints("1,4,9,16,25", a->rays);
    for (int i = 0; i < argc; i++) {
        const char *k = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v) {
            fprintf(stderr, "sweep: %s needs a value\n", k);
            return -1;
        }
        i++;
        if (!strcmp(k, "--scene")) a->scene = v;
        else if (!strcmp(k, "--name")) a->name = v;
        else if (!strcmp(k, "--ref-name")) a->ref_name = v;
        else if (!strcmp(k, "--out")) a->out = v;
        else if (!strcmp(k, "--ref-dir")) a->ref_dir = v;
        else if (!strcmp(k, "--images")) a->img_dir = v;
        else if (!strcmp(k, "--effect")) a->effect = dp_effect_from_name(v);
        else if (!strcmp(k, "--width")) a->width = atoi(v);
        else if (!strcmp(k, "--height")) a->height = atoi(v);
        else if (!strcmp(k, "--spp")) a->spp = atoi(v);
        else if (!strcmp(k, "--threads")) a->threads = atoi(v);
        else if (!strcmp(k, "--ref-rays")) a->ref_rays = atoi(v);
        else if (!strcmp(k, "--repeat")) a->repeat = atoi(v);
        else if (!strcmp(k, "--peer-rays")) a->peer_rays = atoi(v);
        else if (!strcmp(k, "--seed")) a->seed = strtoull(v, NULL, 10);
        else if (!strcmp(k, "--rays")) a->nrays = bh_parse_ints(v, a->rays);
        else if (!strcmp(k, "--modes")) snprintf(a->modes_buf, sizeof a->modes_buf, "%s", v);
        else {
            fprintf(stderr, "sweep: unknown flag %s\n", k);
            return -1;
        }
    }
    if ((a->nmodes = bh_split(a->modes_buf, a->modes, MAX_VARIANTS)) < 0) {
        fprintf(stderr, "sweep: at most %d modes\n", MAX_VARIANTS);
        return -1;
    }
    if (!a->ref_name)
        a->ref_name = a->name;
    if (!a->scene || !a->name || !a->out || a->effect < 0 || a->nrays < 1 || a->width < 1 || a->height < 1 ||
        a->spp < 1 || a->ref_rays < 1 || a->repeat < 1 || a->nmodes < 1) {
        fprintf(stderr, "usage: dapple_bench sweep --scene FILE.json --name NAME --out FILE.jsonl [--effect shadow|ao]\n"
                        "  [--ref-name NAME (the cached reference's name; default NAME)]\n"
                        "  [--width W --height H --spp S --rays 1,4,9 --modes ordinary,cube3,sh6,dc,cube3-translucent,cube3-lambda=2-hc=3,embree]\n"
                        "  [--ref-rays R --ref-dir DIR --images DIR --threads N --seed S --repeat K --peer-rays R]\n");
        return -1;
    }
    return 0;
}

/* Render parameters for one sweep point. */
static void params_for(const dp_scene *s, const sweep_args *a, int mode, int rays, dp_render_params *p)
{
    dp_render_defaults(s, p);
    p->effect = a->effect;
    p->mode = mode;
    p->width = a->width;
    p->height = a->height;
    p->spp = a->spp;
    p->rays = rays;
    p->seed = a->seed;
    p->threads = a->threads;
    p->tile_size = 8; /* small images: keep both threads busy to the end */
    p->output = DP_OUT_VISIBILITY;
}

/* Reads the whole file into a malloc'ed buffer; NULL if it cannot. */
static char *slurp(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = n >= 0 ? malloc((size_t)n + 1) : NULL;
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    fclose(f);
    if (buf) {
        buf[n] = 0;
        *len = (size_t)n;
    }
    return buf;
}

/* A fingerprint of everything that shapes the reference besides its own
 * settings: the scene text and a tiny ordinary render (16x12, 4 spp, 4 rays),
 * so a change in core's sampling, traversal or geometry code retires cached
 * references instead of comparing new renders with stale ones. Fills hex. */
static int ref_fingerprint(const dp_scene *s, const sweep_args *a, const char *text, size_t len,
                           char hex[DP_SHA256_HEX])
{
    dp_render_params p;
    params_for(s, a, DP_MODE_ORDINARY, 4, &p);
    p.width = 16, p.height = 12, p.spp = 4;
    float px[16 * 12];
    bh_ours o = {s, NULL, {0, 0, 0, PF_TRANSMIT_CHORD, 0, PF_STOP_ALL}};
    bh_tracer tr;
    bh_ours_tracer(&o, &tr);
    dp_error err;
    if (bh_render(s, &p, REF_LIGHT_SEED, &tr, px, NULL, &err) != DP_OK)
        return -1;
    dp_sha256 h;
    unsigned char d[DP_SHA256_BYTES];
    dp_sha256_init(&h);
    dp_sha256_update(&h, text, len);
    dp_sha256_update(&h, px, sizeof px);
    dp_sha256_final(&h, d);
    dp_hex_encode(d, sizeof d, hex);
    return 0;
}

/* Loads a cached reference half, or renders and caches it. Returns 0 or -1. */
static int reference_half(const dp_scene *s, const sweep_args *a, const char *path, uint64_t light_seed,
                          float *px, double *seconds, int *cached)
{
    int w, h, c;
    float *img = NULL;
    dp_error err;
    if (dp_image_read(path, &w, &h, &c, &img, &err) == DP_OK) {
        int ok = w == a->width && h == a->height && c == 1;
        if (ok)
            memcpy(px, img, (size_t)w * (size_t)h * sizeof *px);
        free(img);
        if (ok) {
            *cached = 1;
            return 0;
        }
    }
    dp_render_params p;
    params_for(s, a, DP_MODE_ORDINARY, a->ref_rays, &p);
    bh_ours o = {s, NULL, {0, 0, 0, PF_TRANSMIT_CHORD, 0, PF_STOP_ALL}};
    bh_tracer tr;
    bh_ours_tracer(&o, &tr);
    bh_stats st;
    if (bh_render(s, &p, light_seed, &tr, px, &st, &err) != DP_OK) {
        fprintf(stderr, "sweep: reference: %s\n", err.message);
        return -1;
    }
    *seconds += st.cpu_seconds;
    *cached = 0;
    char meta[256];
    snprintf(meta, sizeof meta, "ordinary, %d spp, %d rays, seed %llu, light seed %llu", a->spp, a->ref_rays,
             (unsigned long long)a->seed, (unsigned long long)light_seed);
    dp_kv kv = {"dapple:bench_reference", meta};
    if (dp_image_write(path, DP_IMG_EXR, a->width, a->height, 1, px, &kv, 1, &err) != DP_OK)
        fprintf(stderr, "sweep: cannot cache reference %s: %s\n", path, err.message);
    return 0;
}

/* Writes a PNG of px under the images folder (if one was given). */
static void save_png(const sweep_args *a, const char *what, int rays, const float *px)
{
    if (!a->img_dir)
        return;
    char path[BH_PATH];
    snprintf(path, sizeof path, "%s/%s-%s-%d.png", a->img_dir, a->name, what, rays);
    dp_error err;
    if (dp_image_write(path, DP_IMG_PNG, a->width, a->height, 1, px, NULL, 0, &err) != DP_OK)
        fprintf(stderr, "sweep: %s\n", err.message);
}

/* Sets up the variants named on the command line: prefilters and Embree. Returns the count or -1. */
static int setup_variants(dp_scene *s, const sweep_args *a, variant *v, bh_embree **emb, FILE *out)
{
    int n = 0;
    *emb = NULL;
    for (int i = 0; i < a->nmodes; i++) {
        variant *x = &v[n];
        memset(x, 0, sizeof *x);
        x->name = a->modes[i];
        dp_error err;
        if (!strcmp(x->name, "ordinary")) {
            x->kind = 0;
        } else if (!strcmp(x->name, "embree")) {
            char why[256];
            double secs = 0;
            size_t bytes = 0;
            *emb = bh_embree_new(&s->bvh, a->threads, 0, &secs, &bytes, why, sizeof why);
            fprintf(out, "{\"kind\":\"embree_build\",\"scene\":");
            bh_json_str(out, a->name);
            if (!*emb) {
                fprintf(stderr, "sweep: Embree skipped: %s\n", why);
                fprintf(out, ",\"available\":false,\"why\":");
                bh_json_str(out, why);
                fprintf(out, "}\n");
                continue;
            }
            fprintf(out, ",\"available\":true,\"version\":\"%s\",\"build_seconds\":%.6f,\"bytes\":%zu}\n",
                    bh_embree_version(), secs, bytes);
            x->kind = 2;
        } else {
            char base[16];
            snprintf(base, sizeof base, "%.*s", (int)strcspn(x->name, "-"), x->name);
            x->kind = 1;
            x->bp = s->prefilter.build;
            x->bp.basis = pf_basis_from_name(base);
            x->tp = s->prefilter.traverse;
            /* A scene's default lambda is "auto": a variant traces lambda 1
             * unless it names one (cube3-lambda=auto is the default's row). */
            if (x->tp.lambda == PF_LAMBDA_AUTO)
                x->tp.lambda = 1.0f;
            if (x->bp.basis < 0 || variant_options(x->name, &x->bp, &x->tp) != 0) {
                fprintf(stderr, "sweep: unknown mode %s\n", x->name);
                return -1;
            }
            if (pf_build(&x->pf, &s->bvh, &x->bp, a->threads, NULL, &err) != DP_OK) {
                fprintf(stderr, "sweep: prefilter %s: %s\n", x->name, err.message);
                return -1;
            }
            /* lambda auto: calibrated here, before any render is timed (a one-time
             * cost per scene and effect, as prefiltering is), on this variant's opacities */
            pf_lambda_cal cal;
            memset(&cal, 0, sizeof cal);
            if (x->tp.lambda == PF_LAMBDA_AUTO) {
                s->pf = x->pf;
                dp_status cs = dp_lambda_calibrate(s, a->effect, a->threads, &cal, &err);
                memset(&s->pf, 0, sizeof s->pf);
                if (cs != DP_OK) {
                    fprintf(stderr, "sweep: lambda calibration %s: %s\n", x->name, err.message);
                    return -1;
                }
                cal.tried = 1;
                s->lambda_cal[a->effect == DP_SHADOW ? 1 : 0] = cal;
                fprintf(stderr, "sweep %s: %s: lambda %.2f at 9 rays (calibration %.2f s)\n", a->name, x->name,
                        dp_lambda_choose(&cal, a->spp, 9), cal.seconds);
            }
            fprintf(out, "{\"kind\":\"prefilter\",\"scene\":");
            bh_json_str(out, a->name);
            fprintf(out, ",\"variant\":\"%s\",\"seconds\":%.6f,\"bytes\":%zu,\"nodes\":%u,\"translucent_nodes\":%u,"
                         "\"opaque_nodes\":%u,\"solid_components\":%u,\"measured_nodes\":%u",
                    x->name, x->pf.seconds, pf_bytes(&x->pf), x->pf.nnodes, x->pf.translucent_nodes,
                    x->pf.opaque_nodes, x->pf.solid_components, x->pf.measured_nodes);
            if (cal.valid)
                fprintf(out, ",\"lambda_calibration_seconds\":%.6f,\"lambda_at_9_rays\":%.2f", cal.seconds,
                        dp_lambda_choose(&cal, a->spp, 9));
            fprintf(out, "}\n");
        }
        n++;
    }
    return n;
}

/* One timed render: wall and CPU seconds, and dp_render's ray statistics. */
typedef struct run {
    double wall, cpu;
    dp_render_stats rs;
} run;

/* Renders one variant at `rays` (the run with the least CPU time of a->repeat)
 * into px. Ours go through dp_render, Embree through the harness. Returns 0 or -1. */
static int render_variant(dp_scene *s, const sweep_args *a, variant *v, bh_embree *emb, int rays, float *px,
                          run *best)
{
    dp_render_params p;
    params_for(s, a, v->kind == 1 ? DP_MODE_PREFILTERED : DP_MODE_ORDINARY, rays, &p);
    if (v->kind == 1)
        p.traverse = v->tp;
    dp_error err;
    best->cpu = INFINITY;
    for (int r = 0; r < a->repeat; r++) {
        run cur;
        memset(&cur, 0, sizeof cur);
        if (v->kind == 2) {
            bh_tracer tr;
            bh_embree_tracer(emb, &tr);
            bh_stats bs;
            if (bh_render(s, &p, a->seed, &tr, px, &bs, &err) != DP_OK)
                goto fail;
            cur.wall = bs.seconds;
            cur.cpu = bs.cpu_seconds;
            cur.rs.camera_rays = bs.camera_rays;
            cur.rs.occlusion_rays = bs.occlusion_rays;
        } else {
            memset(&s->pf, 0, sizeof s->pf);
            if (v->kind == 1)
                s->pf = v->pf; /* shared arrays: the variant keeps ownership */
            double c0 = bh_cpu_seconds();
            dp_status rc = dp_render(s, &p, px, &cur.rs, &err);
            cur.cpu = bh_cpu_seconds() - c0;
            cur.wall = cur.rs.render_seconds;
            memset(&s->pf, 0, sizeof s->pf);
            if (rc != DP_OK)
                goto fail;
        }
        if (cur.cpu < best->cpu)
            *best = cur;
    }
    return 0;
fail:
    fprintf(stderr, "sweep: render %s at %d rays: %s\n", v->name, rays, err.message);
    return -1;
}

/* Checks that the harness reproduces dp_render bit for bit (ordinary and, if
 * present, the first prefiltered variant) and writes an "identity" record. */
static int identity_check(dp_scene *s, const sweep_args *a, variant *v, int nv, FILE *out)
{
    size_t n = (size_t)a->width * (size_t)a->height;
    float *x = malloc(n * sizeof *x), *y = malloc(n * sizeof *y);
    int rc = -1;
    if (!x || !y)
        goto done;
    fprintf(out, "{\"kind\":\"identity\",\"scene\":");
    bh_json_str(out, a->name);
    for (int pass = 0; pass < 2; pass++) {
        variant *pv = NULL;
        for (int i = 0; i < nv && !pv; i++)
            if (v[i].kind == 1 && v[i].tp.lambda != PF_LAMBDA_AUTO) /* the harness's tracer takes a lambda as given */
                pv = &v[i];
        if (pass == 1 && !pv)
            break;
        variant ord;
        memset(&ord, 0, sizeof ord);
        ord.name = "ordinary";
        variant *use = pass == 0 ? &ord : pv;
        run rs;
        if (render_variant(s, a, use, NULL, 4, x, &rs) != 0)
            goto done;
        dp_render_params p;
        params_for(s, a, pass ? DP_MODE_PREFILTERED : DP_MODE_ORDINARY, 4, &p);
        bh_ours o = {s, pass ? &pv->pf : NULL, pass ? pv->tp : p.traverse};
        o.tp.near = pf_near_for_effect(&p.traverse, p.effect == DP_SHADOW); /* as dp_render resolves it */
        bh_tracer tr;
        bh_ours_tracer(&o, &tr);
        bh_stats bs;
        dp_error err;
        if (bh_render(s, &p, a->seed, &tr, y, &bs, &err) != DP_OK)
            goto done;
        bh_diff d = bh_compare(y, x, n);
        fprintf(out, ",\"%s_max_diff\":%.9g,\"%s_dp_render_cpu_seconds\":%.6f,\"%s_harness_cpu_seconds\":%.6f",
                use->name, d.max, use->name, rs.cpu, use->name, bs.cpu_seconds);
        if (d.max != 0.0)
            fprintf(stderr, "sweep: WARNING: harness differs from dp_render (%s): max %g\n", use->name, d.max);
    }
    fprintf(out, "}\n");
    rc = 0;
done:
    free(x);
    free(y);
    return rc;
}

/* Embree's queries on the same rays as ours (rtcOccluded1, 4, 8; from query
 * `first` on): rays per CPU-second and the RMSE of each image against ours
 * (img: scratch). */
typedef struct peer_queries {
    double cpu[3], rps[3], rmse[3];
} peer_queries;

static const char *const peer_query_name[3] = {"rtcOccluded1", "rtcOccluded4", "rtcOccluded8"};

/* Returns 0, or -1 with err filled. */
static int peer_queries_run(dp_scene *s, const dp_render_params *p, uint64_t seed, bh_embree *e, int first,
                            const float *ours, float *img, size_t n, peer_queries *q, dp_error *err)
{
    for (int k = first; k < 3; k++) {
        bh_tracer t;
        bh_stats st;
        if (k == 0)
            bh_embree_tracer(e, &t);
        else
            bh_embree_packet_tracer(e, k == 1 ? 4 : 8, &t);
        if (bh_render(s, p, seed, &t, img, &st, err) != DP_OK)
            return -1;
        q->cpu[k] = st.cpu_seconds;
        q->rps[k] = (double)(st.camera_rays + st.occlusion_rays) / st.cpu_seconds;
        q->rmse[k] = bh_compare(img, ours, n).rmse;
    }
    return 0;
}

/* The fastest of the three queries. */
static int peer_best(const peer_queries *q)
{
    return q->rps[0] >= q->rps[1] && q->rps[0] >= q->rps[2] ? 0 : q->rps[1] >= q->rps[2] ? 1 : 2;
}

/* Peer check at a->peer_rays: Embree's image against ours with the same rays, and
 * ours with independent light samples (the noise level); Embree's packet
 * queries (4 and 8 rays) timed as well, its best being the peer's speed; and
 * the same three in Embree's robust mode (RTC_SCENE_FLAG_ROBUST, a scene of
 * its own: the nearest Embree comes to the exactness ours keeps). Writes a
 * "peer" record. */
static void peer_check(dp_scene *s, const sweep_args *a, bh_embree *emb, const float *ref, FILE *out)
{
    size_t n = (size_t)a->width * (size_t)a->height;
    float *ours = malloc(n * sizeof *ours), *ours2 = malloc(n * sizeof *ours2), *em = malloc(n * sizeof *em);
    float *pk = malloc(n * sizeof *pk);
    bh_embree *rob = NULL;
    if (!ours || !ours2 || !em || !pk)
        goto done;
    dp_render_params p;
    params_for(s, a, DP_MODE_ORDINARY, a->peer_rays, &p);
    bh_ours o = {s, NULL, p.traverse};
    bh_tracer to, te;
    bh_ours_tracer(&o, &to);
    bh_embree_tracer(emb, &te);
    bh_stats so, so2, se;
    dp_error err;
    if (bh_render(s, &p, a->seed, &to, ours, &so, &err) != DP_OK ||
        bh_render(s, &p, a->seed, &te, em, &se, &err) != DP_OK ||
        bh_render(s, &p, a->seed + 7777, &to, ours2, &so2, &err) != DP_OK)
        goto done;
    bh_diff de = bh_compare(em, ours, n), dn = bh_compare(ours2, ours, n);
    bh_diff dre = bh_compare(em, ref, n), dro = bh_compare(ours, ref, n);
    double ro = (double)(so.camera_rays + so.occlusion_rays) / so.cpu_seconds;
    double re = (double)(se.camera_rays + se.occlusion_rays) / se.cpu_seconds;
    /* Embree's packet queries on the same rays: its best is the peer's figure */
    peer_queries qd = {{se.cpu_seconds}, {re}, {de.rmse}}, qr;
    if (peer_queries_run(s, &p, a->seed, emb, 1, ours, pk, n, &qd, &err) != 0)
        goto done;
    char why[256];
    double rob_build = 0;
    size_t rob_bytes = 0;
    rob = bh_embree_new(&s->bvh, a->threads, 1, &rob_build, &rob_bytes, why, sizeof why);
    if (!rob)
        fprintf(stderr, "sweep: Embree's robust mode skipped: %s\n", why);
    else if (peer_queries_run(s, &p, a->seed, rob, 0, ours, pk, n, &qr, &err) != 0)
        goto done;
    const int bd = peer_best(&qd), br = rob ? peer_best(&qr) : 0;
    fprintf(out, "{\"kind\":\"peer\",\"scene\":");
    bh_json_str(out, a->name);
    fprintf(out, ",\"rays\":%d,\"rmse_embree_vs_ours\":%.6g,\"max_embree_vs_ours\":%.6g,\"rmse_noise_level\":%.6g,"
                 "\"rmse_embree_vs_ref\":%.6g,\"rmse_ours_vs_ref\":%.6g,\"ours_cpu_seconds\":%.6f,\"ours2_cpu_seconds\":%.6f,"
                 "\"embree_cpu_seconds\":%.6f,\"ours_wall_seconds\":%.6f,\"embree_wall_seconds\":%.6f,"
                 "\"ours_rays_per_cpu_second\":%.1f,\"embree_rays_per_cpu_second\":%.1f,"
                 "\"camera_rays\":%llu,\"occlusion_rays\":%llu,\"embree_duplicate_hits\":%llu,"
                 "\"embree4_cpu_seconds\":%.6f,\"embree4_rays_per_cpu_second\":%.1f,\"rmse_embree4_vs_ours\":%.6g,"
                 "\"embree8_cpu_seconds\":%.6f,\"embree8_rays_per_cpu_second\":%.1f,\"rmse_embree8_vs_ours\":%.6g,"
                 "\"embree_best_rays_per_cpu_second\":%.1f,\"embree_best\":\"%s\"",
            a->peer_rays, de.rmse, de.max, dn.rmse, dre.rmse, dro.rmse, so.cpu_seconds, so2.cpu_seconds, se.cpu_seconds,
            so.seconds, se.seconds, ro, re,
            (unsigned long long)so.camera_rays, (unsigned long long)so.occlusion_rays,
            (unsigned long long)bh_embree_duplicates(emb), qd.cpu[1], qd.rps[1], qd.rmse[1], qd.cpu[2], qd.rps[2],
            qd.rmse[2], qd.rps[bd], peer_query_name[bd]);
    if (rob)
        fprintf(out, ",\"embree_robust_build_seconds\":%.6f,\"embree_robust_bytes\":%zu,"
                     "\"embree_robust1_rays_per_cpu_second\":%.1f,\"embree_robust4_rays_per_cpu_second\":%.1f,"
                     "\"embree_robust8_rays_per_cpu_second\":%.1f,\"embree_robust_best_rays_per_cpu_second\":%.1f,"
                     "\"embree_robust_best\":\"%s\",\"rmse_embree_robust_vs_ours\":%.6g",
                rob_build, rob_bytes, qr.rps[0], qr.rps[1], qr.rps[2], qr.rps[br], peer_query_name[br], qr.rmse[0]);
    fprintf(out, "}\n");
done:
    bh_embree_free(rob);
    free(ours);
    free(ours2);
    free(em);
    free(pk);
}

int bh_cmd_sweep(int argc, char **argv)
{
    sweep_args a;
    if (parse_args(argc, argv, &a) != 0)
        return 2;
    FILE *out = fopen(a.out, "a");
    if (!out) {
        fprintf(stderr, "sweep: cannot open %s\n", a.out);
        return 1;
    }
    setvbuf(out, NULL, _IOLBF, 0);
    int rc = 1;
    dp_error err;
    size_t len = 0;
    char *text = slurp(a.scene, &len);
    dp_scene *s = text ? dp_scene_load_file(a.scene, &err) : NULL;
    size_t n = (size_t)a.width * (size_t)a.height;
    float *ref = malloc(n * sizeof *ref), *half[2] = {malloc(n * sizeof(float)), malloc(n * sizeof(float))};
    float *px = malloc(n * sizeof *px), *refvar = malloc(n * sizeof *refvar);
    unsigned char *agg = malloc(n);
    long nsplit[BH_SPLIT_CLASSES] = {0};
    int split = 0;
    variant v[MAX_VARIANTS];
    int nv = 0;
    bh_embree *emb = NULL;
    if (!s) {
        fprintf(stderr, "sweep: %s: %s\n", a.scene, text ? err.message : "cannot read");
        goto done;
    }
    if (!ref || !half[0] || !half[1] || !px || dp_scene_build(s, a.threads, &err) != DP_OK)
        goto done;
    fprintf(stderr, "sweep %s: %u triangles, BVH %.2f s\n", a.name, s->bvh.ntris, s->bvh.build_seconds);
    nv = setup_variants(s, &a, v, &emb, out);
    if (nv < 0)
        goto done;

    /* The reference, cached by size, samples, seed and the fingerprint. */
    char hex[DP_SHA256_HEX], path[2][BH_PATH];
    if (ref_fingerprint(s, &a, text, len, hex) != 0)
        goto done;
    mkdir(a.ref_dir, 0777);
    double ref_seconds = 0;
    int cached[2];
    for (int i = 0; i < 2; i++) {
        snprintf(path[i], sizeof path[i], "%s/%s-%s-%dx%d-spp%d-seed%llu-rays%d-half%d-%.12s.exr", a.ref_dir, a.ref_name,
                 dp_effect_name(a.effect), a.width, a.height, a.spp, (unsigned long long)a.seed, a.ref_rays, i + 1,
                 hex);
        if (reference_half(s, &a, path[i], REF_LIGHT_SEED + (uint64_t)i + 1, half[i], &ref_seconds, &cached[i]))
            goto done;
    }
    for (size_t i = 0; i < n; i++)
        ref[i] = 0.5f * (half[0][i] + half[1][i]);
    /* per pixel, the variance of the reference's mean: (h0 - h1)^2 / 4 estimates it */
    for (size_t i = 0; i < n && refvar; i++)
        refvar[i] = 0.25f * (half[0][i] - half[1][i]) * (half[0][i] - half[1][i]);
    bh_diff hd = bh_compare(half[0], half[1], n);
    double ref_sigma = hd.rmse / 2.0; /* RMSE of the mean of two independent halves */
    save_png(&a, "reference", 2 * a.ref_rays, ref);
    fprintf(stderr, "sweep %s: reference %s (%.1f s), its noise %.5f\n", a.name,
            cached[0] && cached[1] ? "cached" : "rendered", ref_seconds, ref_sigma);

    if (identity_check(s, &a, v, nv, out) != 0)
        goto done;
    dp_render_params cam;
    params_for(s, &a, DP_MODE_ORDINARY, 1, &cam); /* the whole scene's camera and samples */
    if (!refvar || !agg || (split = bh_aggregate_pixels(&cam, text, len, a.scene, agg, nsplit)) < 0)
        goto done;
    for (int r = 0; r < a.nrays; r++) {
        for (int k = 0; k < nv; k++) {
            run st;
            if (render_variant(s, &a, &v[k], emb, a.rays[r], px, &st) != 0)
                goto done;
            bh_diff d = bh_compare(px, ref, n);
            double corr = sqrt(fmax(0.0, d.rmse * d.rmse - ref_sigma * ref_sigma));
            fprintf(out, "{\"kind\":\"sweep\",\"scene\":");
            bh_json_str(out, a.name);
            fprintf(out, ",\"effect\":\"%s\",\"mode\":\"%s\",\"variant\":\"%s\",\"rays\":%d,\"cpu_seconds\":%.6f,\"wall_seconds\":%.6f,"
                         "\"camera_rays\":%llu,\"occlusion_rays\":%llu,\"occlusion_node_visits\":%llu,"
                         "\"terminated_at_nodes\":%llu,\"rmse\":%.6g,\"rmse_corrected\":%.6g,\"bias\":%.6g,"
                         "\"mae\":%.6g,\"max\":%.6g}\n",
                    dp_effect_name(a.effect), v[k].kind == 0 ? "ordinary" : v[k].kind == 1 ? "prefiltered" : "embree",
                    v[k].name, a.rays[r], st.cpu, st.wall, (unsigned long long)st.rs.camera_rays,
                    (unsigned long long)st.rs.occlusion_rays, (unsigned long long)st.rs.occlusion_node_visits,
                    (unsigned long long)st.rs.terminated_at_nodes, d.rmse, corr, d.bias, d.mae, d.max);
            if (split) { /* mean squared errors per class, the reference's noise removed */
                fprintf(out, "{\"kind\":\"split\",\"scene\":");
                bh_json_str(out, a.name);
                fprintf(out, ",\"variant\":\"%s\",\"rays\":%d,\"mse_aggregate\":%.6g,\"mse_edge\":%.6g,"
                             "\"mse_rest\":%.6g}\n",
                        v[k].name, a.rays[r], bh_region_mse(px, ref, refvar, agg, BH_SPLIT_AGGREGATE, n),
                        bh_region_mse(px, ref, refvar, agg, BH_SPLIT_EDGE, n),
                        bh_region_mse(px, ref, refvar, agg, BH_SPLIT_REST, n));
            }
            fprintf(stderr, "  %-12s rays %4d  %8.3f cpu-s %7.3f s  rmse %.5f  bias %+.5f\n", v[k].name, a.rays[r],
                    st.cpu, st.wall, d.rmse, d.bias);
            if (a.rays[r] == 9)
                save_png(&a, v[k].name, 9, px);
        }
    }
    if (emb)
        peer_check(s, &a, emb, ref, out);
    fprintf(out, "{\"kind\":\"scene\",\"scene\":");
    bh_json_str(out, a.name);
    fprintf(out, ",\"file\":");
    bh_json_str(out, a.scene);
    fprintf(out, ",\"effect\":\"%s\",\"width\":%d,\"height\":%d,\"spp\":%d,\"threads\":%d,\"seed\":%llu,"
                 "\"triangles\":%u,\"bvh_nodes\":%u,\"load_seconds\":%.6f,\"build_seconds\":%.6f,\"bvh_bytes\":%zu,"
                 "\"ref_rays\":%d,\"ref_total_rays\":%d,\"ref_seconds\":%.3f,\"ref_cached\":%s,"
                 "\"ref_halves_rmse\":%.6g,\"ref_noise_rmse\":%.6g,\"all_opaque\":%s,\"pixels\":%zu,"
                 "\"aggregate_pixels\":%ld,\"edge_pixels\":%ld,\"rest_pixels\":%ld}\n",
            dp_effect_name(a.effect), a.width, a.height, a.spp, a.threads, (unsigned long long)a.seed, s->bvh.ntris,
            s->bvh.nnodes, s->load_seconds, s->bvh.build_seconds, bvh_bytes(&s->bvh), a.ref_rays, 2 * a.ref_rays,
            ref_seconds, cached[0] && cached[1] ? "true" : "false", hd.rmse, ref_sigma,
            s->bvh.all_opaque ? "true" : "false", n, split ? nsplit[BH_SPLIT_AGGREGATE] : 0L,
            split ? nsplit[BH_SPLIT_EDGE] : 0L, split ? nsplit[BH_SPLIT_REST] : (long)n);
    rc = 0;
done:
    for (int k = 0; k < nv; k++)
        pf_free(&v[k].pf);
    bh_embree_free(emb);
    dp_scene_free(s);
    free(text);
    free(ref);
    free(half[0]);
    free(half[1]);
    free(px);
    free(refvar);
    free(agg);
    fclose(out);
    return rc;
}
