/* planner.c - `dapple_bench planner`: what the accuracy planner (issue 15)
 * chooses for a range of targets on one scene, and how that compares with the
 * cheapest fixed setting that meets each target.
 *
 * Per target E: the planner's plan (pilot, then dp_plan_choose), the planned
 * render's true RMSE against a high-ray ordinary reference of the same camera
 * samples (its own noise, from its halves, removed), the predicted and
 * estimated RMSE and the CPU seconds of pilot and render; then, from a grid of
 * plain renders (both modes, ray counts up to --max-rays), the cheapest one
 * per mode whose true RMSE is at most E and its CPU seconds. One JSON line per
 * target ({"kind":"planner",...}) goes to --out. Then mode auto at each of
 * --auto-rays: its pick's true RMSE and CPU seconds, and the CPU seconds each
 * fixed mode needs for that RMSE (log-log along its grid curve), one line each
 * ({"kind":"planner_auto",...}). CPU seconds are the render threads' own
 * (dp_render_stats.cpu_seconds), as the planner counts them. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "bench.h"
#include "core/render/planner.h"
#include "core/render/lambda_auto.h"
#include "report.h"

#define PL_MAX_GRID 40

typedef struct grid_point {
    dp_mode mode;
    int rays;
    double rmse, cpu;
} grid_point;

/* The ray counts of the fixed-setting grid: about 2^(k/2) up to max. */
static int grid_rays(int max, int *out)
{
    int n = 0;
    for (double r = 2.0; n < PL_MAX_GRID / 2 && (int)r <= max; r *= M_SQRT2) {
        int k = (int)lround(r);
        if (n == 0 || k != out[n - 1])
            out[n++] = k;
    }
    return n;
}

static double true_rmse(const float *px, const float *ref, size_t n, double ref_noise2)
{
    double s = 0.0;
    for (size_t i = 0; i < n; i++)
        s += ((double)px[i] - ref[i]) * ((double)px[i] - ref[i]);
    return sqrt(fmax(0.0, s / (double)n - ref_noise2));
}

static const char *mname(dp_mode m) { return m == DP_MODE_ORDINARY ? "ordinary" : "prefiltered"; }

int bh_cmd_planner(int argc, char **argv)
{
    const char *scene = NULL, *name = "scene", *effect = "ao", *out_path = NULL, *targets_s = "0.04,0.02,0.01";
    const char *auto_s = "4,16,64";
    int w = 64, h = 48, spp = 1, threads = 2, ref_rays = 1024, max_rays = 512;
    for (int i = 0; i + 1 < argc; i += 2) {
        const char *k = argv[i], *v = argv[i + 1];
        if (!strcmp(k, "--scene")) scene = v;
        else if (!strcmp(k, "--name")) name = v;
        else if (!strcmp(k, "--effect")) effect = v;
        else if (!strcmp(k, "--targets")) targets_s = v;
        else if (!strcmp(k, "--width")) w = atoi(v);
        else if (!strcmp(k, "--height")) h = atoi(v);
        else if (!strcmp(k, "--spp")) spp = atoi(v);
        else if (!strcmp(k, "--threads")) threads = atoi(v);
        else if (!strcmp(k, "--ref-rays")) ref_rays = atoi(v);
        else if (!strcmp(k, "--max-rays")) max_rays = atoi(v);
        else if (!strcmp(k, "--out")) out_path = v;
        else if (!strcmp(k, "--auto-rays")) auto_s = v;
    }
    double targets[BH_MAX_LIST];
    int nt = 0;
    char buf[512];
    snprintf(buf, sizeof buf, "%s", targets_s);
    char *tok[BH_MAX_LIST];
    int ntok = bh_split(buf, tok, BH_MAX_LIST);
    for (int i = 0; i < ntok; i++)
        if ((targets[nt] = atof(tok[i])) > 0.0)
            nt++;
    if (!scene || !out_path || nt == 0 || dp_effect_from_name(effect) < 0 || w < 1 || h < 1 || ref_rays < 2) {
        fprintf(stderr, "usage: dapple_bench planner --scene FILE.json --out FILE.jsonl [--name N --effect ao "
                        "--targets 0.04,0.02,0.01 --width 64 --height 48 --spp 1 --threads 2 --ref-rays 1024 "
                        "--max-rays 512]\n");
        return 2;
    }
    dp_error err;
    dp_scene *s = dp_scene_load_file(scene, &err);
    if (!s || dp_scene_prepare(s, threads, NULL, &err) != DP_OK) {
        fprintf(stderr, "planner: %s\n", err.message);
        dp_scene_free(s);
        return 1;
    }
    FILE *out = fopen(out_path, "a");
    size_t n = (size_t)w * (size_t)h;
    float *ref = malloc(n * sizeof *ref), *px = malloc(n * sizeof *px);
    grid_point grid[PL_MAX_GRID];
    int ng = 0, rc = 1;
    if (!out || !ref || !px)
        goto done;
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = dp_effect_from_name(effect);
    p.width = w, p.height = h, p.spp = spp, p.threads = threads;
    dp_lambda_auto_prepare(s, threads); /* the default lambda's calibrations, before any timing */
    dp_render_params q = p;
    q.mode = DP_MODE_ORDINARY;
    q.rays = ref_rays;
    q.estimate_error = 1;
    dp_render_stats st;
    if (dp_render(s, &q, ref, &st, &err) != DP_OK)
        goto fail;
    double rn = dp_render_estimated_rmse(&st);
    fprintf(stderr, "planner %s: reference %d rays, noise %.5f, %.2f s CPU\n", name, ref_rays, rn, st.cpu_seconds);
    /* The fixed settings: plain renders, as a user would ask for them. */
    int rays[PL_MAX_GRID / 2], nr = grid_rays(max_rays, rays);
    for (int m = 0; m < 2; m++)
        for (int i = 0; i < nr; i++) {
            q = p;
            q.mode = m ? DP_MODE_ORDINARY : DP_MODE_PREFILTERED;
            q.rays = rays[i];
            if (dp_render(s, &q, px, &st, &err) != DP_OK)
                goto fail;
            grid[ng++] = (grid_point){q.mode, rays[i], true_rmse(px, ref, n, rn * rn), st.cpu_seconds};
        }
    for (int t = 0; t < nt; t++) {
        dp_pilot pilot;
        dp_autoplan ap;
        dp_goal g = {.kind = DP_GOAL_TARGET_RMSE, .target_rmse = targets[t], .fixed_mode = -1};
        q = p;
        q.estimate_error = 1;
        dp_status ps = dp_pilot_run(s, &q, &g, 0, &pilot, &err);
        if (ps == DP_OK)
            ps = dp_plan_choose(&pilot, &q, &g, &ap, &err);
        fprintf(out, "{\"kind\":\"planner\",\"scene\":");
        bh_json_str(out, name);
        fprintf(out, ",\"effect\":\"%s\",\"width\":%d,\"height\":%d,\"spp\":%d,\"threads\":%d,\"ref_rays\":%d,"
                     "\"target\":%.6g", effect, w, h, spp, threads, ref_rays, targets[t]);
        if (ps == DP_OK) {
            q.mode = ap.mode;
            q.rays = ap.rays;
            q.traverse.lambda = ap.lambda; /* the plan's (lambda "auto" plans at 1) */
            if (dp_render(s, &q, px, &st, &err) != DP_OK)
                goto fail;
            double e = true_rmse(px, ref, n, rn * rn);
            fprintf(out, ",\"mode\":\"%s\",\"rays\":%d,\"achieved_rmse\":%.6g,\"predicted_rmse\":%.6g,"
                         "\"estimated_rmse\":%.6g,\"cpu_seconds\":%.6g,\"pilot_cpu_seconds\":%.6g,\"pilot_pixels\":%llu",
                    mname(ap.mode), ap.rays, e, ap.predicted_rmse, dp_render_estimated_rmse(&st), st.cpu_seconds,
                    ap.pilot_cpu_s, (unsigned long long)ap.pilot_pixels);
            fprintf(stderr, "planner %s: target %.4g -> %s %d rays: achieved %.5f, predicted %.5f, %.3f + %.3f s\n",
                    name, targets[t], mname(ap.mode), ap.rays, e, ap.predicted_rmse, st.cpu_seconds, ap.pilot_cpu_s);
        } else {
            fprintf(out, ",\"unreachable\":");
            bh_json_str(out, err.message);
        }
        for (int m = 0; m < 2; m++) {
            const grid_point *best = NULL;
            for (int i = 0; i < ng; i++)
                if ((int)grid[i].mode == m && grid[i].rmse <= targets[t] && (!best || grid[i].cpu < best->cpu))
                    best = &grid[i];
            const char *k = m ? "ordinary" : "prefiltered";
            if (best)
                fprintf(out, ",\"fixed_%s_rays\":%d,\"fixed_%s_rmse\":%.6g,\"fixed_%s_cpu_seconds\":%.6g", k,
                        best->rays, k, best->rmse, k, best->cpu);
        }
        fprintf(out, "}\n");
    }
    int arays[BH_MAX_LIST], na = bh_parse_ints(auto_s, arays);
    for (int a = 0; a < na; a++) {
        dp_pilot pilot;
        dp_autoplan ap;
        dp_goal g = {.kind = DP_GOAL_AUTO_MODE, .fixed_mode = -1};
        q = p;
        q.rays = arays[a];
        if (dp_pilot_run(s, &q, &g, 0, &pilot, &err) != DP_OK || dp_plan_choose(&pilot, &q, &g, &ap, &err) != DP_OK)
            goto fail;
        q.mode = ap.mode;
        q.rays = ap.rays;
        q.traverse.lambda = ap.lambda;
        if (dp_render(s, &q, px, &st, &err) != DP_OK)
            goto fail;
        double e = true_rmse(px, ref, n, rn * rn);
        fprintf(out, "{\"kind\":\"planner_auto\",\"scene\":");
        bh_json_str(out, name);
        fprintf(out, ",\"effect\":\"%s\",\"width\":%d,\"height\":%d,\"rays_asked\":%d,\"mode\":\"%s\",\"rays\":%d,"
                     "\"rmse\":%.6g,\"cpu_seconds\":%.6g,\"pilot_cpu_seconds\":%.6g",
                effect, w, h, arays[a], mname(ap.mode), ap.rays, e, st.cpu_seconds, ap.pilot_cpu_s);
        for (int m = 0; m < 2; m++) {
            rp_point c[PL_MAX_GRID];
            int nc = 0;
            for (int i = 0; i < ng; i++)
                if ((int)grid[i].mode == m)
                    c[nc++] = (rp_point){grid[i].rays, grid[i].cpu, fmax(grid[i].rmse, 1e-9), 0.0};
            double r, cpu;
            int how = rp_match_rmse(c, nc, e, &r, &cpu);
            if (how == 0 || how == 1)
                fprintf(out, ",\"%s_cpu_seconds_at_rmse\":%.6g", m ? "ordinary" : "prefiltered", cpu);
        }
        fprintf(out, "}\n");
        fprintf(stderr, "planner %s: auto at %d rays -> %s %d rays: rmse %.5f, %.3f + %.3f s\n", name, arays[a],
                mname(ap.mode), ap.rays, e, st.cpu_seconds, ap.pilot_cpu_s);
    }
    rc = 0;
    goto done;
fail:
    fprintf(stderr, "planner: %s\n", err.message);
done:
    if (out)
        fclose(out);
    free(ref);
    free(px);
    dp_scene_free(s);
    return rc;
}
