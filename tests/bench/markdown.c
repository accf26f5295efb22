/* markdown.c - the Markdown tables of `dapple_bench report` (results.md). */
#include "report.h"

#include <math.h>
#include <string.h>

void rp_num_print(FILE *f, double x)
{
    if (!isfinite(x))
        fprintf(f, "-");
    else if (fabs(x) >= 1000)
        fprintf(f, "%.0f", x);
    else
        fprintf(f, "%.3g", x);
}

/* Machine, command and the commit and date of each stage. */
static void header(FILE *f, const cJSON *meta, const cJSON *arr)
{
    fprintf(f, "Machine: %s. Command: `%s` (%s run, %s threads, Embree %s).", rp_str(meta, "machine"),
            rp_str(meta, "command"), cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(meta, "quick")) ? "QUICK" : "full",
            rp_str(meta, "threads"), rp_str(meta, "embree"));
    const cJSON *o;
    int n = 0;
    cJSON_ArrayForEach(o, arr)
    {
        if (!strcmp(rp_str(o, "kind"), "stage"))
            fprintf(f, "%s %s: commit `%s`, %s", n++ ? ";" : " Stages:", rp_str(o, "stage"), rp_str(o, "commit"),
                    rp_str(o, "date"));
    }
    if (n == 0)
        fprintf(f, " Date: %s. Commit: `%s`.", rp_str(meta, "date"), rp_str(meta, "commit"));
    fprintf(f, "\n\n");
    fprintf(f, "Times are CPU seconds of the rendering process (all threads), so other processes on a shared "
               "machine slow them less than wall time; quote the ratios. RMSE is against the converged "
               "reference, with the reference's own noise removed in quadrature.\n\n");
}

/* The equal-RMSE table (prefiltered at 9 rays against ordinary and Embree). */
static void figure1_table(FILE *f, const cJSON *derived)
{
    fprintf(f, "### Equal RMSE (the paper's Figure 1)\n\n");
    fprintf(f, "Prefiltered at 9 rays per camera sample against ordinary and Embree at the ray count that gives "
               "the same RMSE (interpolated in log-log between measured ray counts; `~` marks an extrapolation "
               "past the largest count, `<=` that ordinary at 1 ray is already as good).\n\n");
    fprintf(f, "| scene | basis | RMSE @ 9 rays | bias | ordinary RMSE @ 9 | ordinary rays, same RMSE | "
               "speed-up: ours ordinary / prefiltered | Embree / prefiltered | ordinary RMSE / prefiltered "
               "RMSE at equal time |\n|---|---|---|---|---|---|---|---|---|\n");
    const cJSON *r;
    cJSON_ArrayForEach(r, cJSON_GetObjectItemCaseSensitive(derived, "figure1"))
    {
        int fo = (int)rp_num(r, "ordinary_flag"), fe = (int)rp_num(r, "embree_flag");
        const char *po = fo == 1 ? "~" : fo == -1 ? "<=" : "";
        const char *pe = fe == 1 ? "~" : fe == -1 ? "<=" : "";
        fprintf(f, "| %s | %s | ", rp_str(r, "scene"), rp_str(r, "variant"));
        rp_num_print(f, rp_num(r, "pf_rmse"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(r, "pf_bias"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(r, "ordinary9_rmse"));
        fprintf(f, " | %s", fo == -1 ? "<= " : po);
        rp_num_print(f, rp_num(r, "ordinary_rays"));
        fprintf(f, " | %s", po);
        rp_num_print(f, rp_num(r, "speedup_ordinary"));
        fprintf(f, "x | %s", pe);
        rp_num_print(f, rp_num(r, "speedup_embree"));
        fprintf(f, "x | ");
        rp_num_print(f, rp_num(r, "equal_time_rmse_ratio"));
        fprintf(f, " |\n");
    }
    fprintf(f, "\n");
}

/* One table per scene: RMSE and CPU seconds for every variant at every ray count. */
static void sweep_tables(FILE *f, const cJSON *arr)
{
    const char *scenes[RP_MAX], *vars[RP_MAX];
    int ns = rp_distinct(arr, "sweep", NULL, "scene", scenes, RP_MAX);
    fprintf(f, "### Accuracy against time\n\nEach cell: RMSE / CPU seconds. `cube3-translucent` is cube3 with "
               "every node classified translucent: the paper's independence assumption everywhere, closed meshes "
               "included.\n\n");
    for (int s = 0; s < ns; s++) {
        const cJSON *sc = rp_find(arr, "scene", scenes[s], NULL);
        int nv = rp_distinct(arr, "sweep", scenes[s], "variant", vars, RP_MAX);
        fprintf(f, "**%s** (", scenes[s]);
        rp_num_print(f, rp_num(sc, "triangles"));
        fprintf(f, " triangles, %s, %.0fx%.0f, %.0f spp)\n\n| rays |", rp_str(sc, "effect"), rp_num(sc, "width"),
                rp_num(sc, "height"), rp_num(sc, "spp"));
        for (int v = 0; v < nv; v++)
            fprintf(f, " %s |", vars[v]);
        fprintf(f, "\n|---|");
        for (int v = 0; v < nv; v++)
            fprintf(f, "---|");
        fprintf(f, "\n");
        rp_point c[RP_MAX][RP_MAX];
        int nc[RP_MAX];
        for (int v = 0; v < nv; v++)
            nc[v] = rp_curve(arr, scenes[s], vars[v], c[v], RP_MAX);
        for (int i = 0; i < nc[0]; i++) {
            fprintf(f, "| %.0f |", c[0][i].rays);
            for (int v = 0; v < nv; v++) {
                fprintf(f, " ");
                if (i < nc[v]) {
                    rp_num_print(f, c[v][i].rmse);
                    fprintf(f, " / ");
                    rp_num_print(f, c[v][i].cpu);
                }
                fprintf(f, " |");
            }
            fprintf(f, "\n");
        }
        fprintf(f, "\n");
    }
}

/* Bias against RMSE at 9 rays and at the largest ray count: where bias dominates. */
static void bias_table(FILE *f, const cJSON *arr)
{
    const char *scenes[RP_MAX], *vars[RP_MAX];
    int ns = rp_distinct(arr, "sweep", NULL, "scene", scenes, RP_MAX);
    fprintf(f, "### Bias\n\nbias = mean(test - reference); bias^2 / RMSE^2 is the share of the squared error "
               "that more rays cannot remove.\n\n| scene | variant | bias @ 9 | RMSE @ 9 | bias @ max rays | RMSE @ "
               "max rays | bias^2 / RMSE^2 @ max |\n|---|---|---|---|---|---|---|\n");
    for (int s = 0; s < ns; s++) {
        int nv = rp_distinct(arr, "sweep", scenes[s], "variant", vars, RP_MAX);
        for (int v = 0; v < nv; v++) {
            rp_point c[RP_MAX];
            int n = rp_curve(arr, scenes[s], vars[v], c, RP_MAX);
            const rp_point *p9 = NULL, *pm = n ? &c[n - 1] : NULL;
            for (int i = 0; i < n; i++)
                if (c[i].rays == 9)
                    p9 = &c[i];
            if (!pm)
                continue;
            fprintf(f, "| %s | %s | ", scenes[s], vars[v]);
            rp_num_print(f, p9 ? p9->bias : NAN);
            fprintf(f, " | ");
            rp_num_print(f, p9 ? p9->rmse : NAN);
            fprintf(f, " | ");
            rp_num_print(f, pm->bias);
            fprintf(f, " | ");
            rp_num_print(f, pm->rmse);
            fprintf(f, " (%.0f rays) | %.0f%% |\n", pm->rays, 100.0 * fmin(1.0, pm->bias * pm->bias / (pm->rmse * pm->rmse)));
        }
    }
    fprintf(f, "\n");
}

/* The record of `kind` for (scene, variant) at `rays`, or NULL. */
static const cJSON *record_at(const cJSON *arr, const char *kind, const char *scene, const char *variant, int rays)
{
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (!strcmp(rp_str(o, "kind"), kind) && !strcmp(rp_str(o, "scene"), scene) &&
            !strcmp(rp_str(o, "variant"), variant) && rp_num(o, "rays") == rays)
            return o;
    }
    return NULL;
}

/* Field k of the sweep record of (scene, variant) at `rays`, or NAN. */
static double sweep_at(const cJSON *arr, const char *scene, const char *variant, int rays, const char *k)
{
    return rp_num(record_at(arr, "sweep", scene, variant, rays), k);
}

/* Where the error is (sweep "split" records at 9 rays): the pixels whose camera
 * samples all meet the aggregate, some of them (its silhouette), or none (the
 * ground), each class's share of ordinary's squared error, how much each
 * variant cuts it, and the ceiling that leaves: the speed-up over ordinary if
 * the variant's ground pixels were exact at no cost, the rest as it leaves them. */
static void split_table(FILE *f, const cJSON *arr)
{
    const char *scenes[RP_MAX], *vars[RP_MAX];
    int ns = rp_distinct(arr, "split", NULL, "scene", scenes, RP_MAX), rows = 0;
    for (int s = 0; s < ns; s++) {
        const cJSON *sc = rp_find(arr, "scene", scenes[s], NULL), *o = record_at(arr, "split", scenes[s], "ordinary", 9);
        if (!sc || !o)
            continue;
        const char *cls[3] = {"aggregate", "edge", "rest"};
        double px[3], eo[3], tot = 0.0;
        for (int k = 0; k < 3; k++) {
            char key[32];
            snprintf(key, sizeof key, "%s_pixels", cls[k]);
            px[k] = rp_num(sc, key);
            snprintf(key, sizeof key, "mse_%s", cls[k]);
            eo[k] = px[k] * rp_num(o, key);
            tot += eo[k];
        }
        if (!(tot > 0.0))
            continue;
        if (rows++ == 0)
            fprintf(f, "### Where the error is\n\nAt 9 rays, each pixel classed by its camera samples: all on the "
                       "aggregate (the scene without its ground: occlusion rays start inside it, where cones are "
                       "too narrow to stop at nodes), some (its silhouette), none (the ground). Shares of "
                       "ordinary's squared error; a variant's cut is ordinary's mean squared error over its own on "
                       "those pixels (reference noise removed). Ceiling: the equal-RMSE speed-up over ordinary if "
                       "the variant made every ground pixel exact at no extra cost and left the others as it "
                       "does.\n\n| scene | pixels: aggregate / edge / ground | ordinary's squared error: "
                       "aggregate / edge / ground | variant | stops per ray | its cut: aggregate / edge / ground | "
                       "its CPU / ordinary's | ceiling |\n|---|---|---|---|---|---|---|---|\n");
        int nv = rp_distinct(arr, "split", scenes[s], "variant", vars, RP_MAX);
        for (int v = 0; v < nv; v++) {
            const cJSON *x = record_at(arr, "split", scenes[s], vars[v], 9);
            if (!x || (strcmp(vars[v], "cube3") && strncmp(vars[v], "cube3-lambda=", 13)))
                continue; /* the default basis, at lambda 1 and as each lambda row has it */
            double cut[3], left = 0.0;
            for (int k = 0; k < 3; k++) {
                char key[32];
                snprintf(key, sizeof key, "mse_%s", cls[k]);
                double m = rp_num(x, key);
                cut[k] = m > 0.0 ? rp_num(o, key) / m : NAN;
                if (k < 2)
                    left += px[k] * m;
            }
            fprintf(f, "| %s | %.0f / %.0f / %.0f | %.0f%% / %.0f%% / %.0f%% | %s | ", scenes[s], px[0], px[1], px[2],
                    100.0 * eo[0] / tot, 100.0 * eo[1] / tot, 100.0 * eo[2] / tot, vars[v]);
            rp_num_print(f, sweep_at(arr, scenes[s], vars[v], 9, "terminated_at_nodes") /
                                sweep_at(arr, scenes[s], vars[v], 9, "occlusion_rays"));
            fprintf(f, " | ");
            for (int k = 0; k < 3; k++) {
                rp_num_print(f, cut[k]);
                fprintf(f, k < 2 ? " / " : " | ");
            }
            rp_num_print(f, sweep_at(arr, scenes[s], vars[v], 9, "cpu_seconds") /
                                sweep_at(arr, scenes[s], "ordinary", 9, "cpu_seconds"));
            fprintf(f, " | ");
            rp_num_print(f, left > 0.0 ? tot / left : NAN);
            fprintf(f, "x |\n");
        }
    }
    if (rows)
        fprintf(f, "\n");
}

/* Reference settings, cost and their own noise against the smallest RMSE measured. */
static void reference_table(FILE *f, const cJSON *arr)
{
    fprintf(f, "### References\n\nEach reference is the mean of two ordinary renders with the sweep's camera samples "
               "and independent light/hemisphere samples; half the RMSE between the two is the reference's own "
               "noise.\n\n| scene | effect | image, spp | rays per camera sample | CPU s to render | its noise "
               "(RMSE) | smallest RMSE measured | (noise / smallest)^2 |\n|---|---|---|---|---|---|---|---|\n");
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "scene"))
            continue;
        double small = INFINITY;
        const cJSON *p;
        cJSON_ArrayForEach(p, arr)
        {
            if (!strcmp(rp_str(p, "kind"), "sweep") && !strcmp(rp_str(p, "scene"), rp_str(o, "scene")))
                small = fmin(small, rp_num(p, "rmse"));
        }
        double noise = rp_num(o, "ref_noise_rmse");
        fprintf(f, "| %s | %s | %.0fx%.0f, %.0f | %.0f (2 x %.0f) | ", rp_str(o, "scene"), rp_str(o, "effect"),
                rp_num(o, "width"), rp_num(o, "height"), rp_num(o, "spp"), rp_num(o, "ref_total_rays"),
                rp_num(o, "ref_rays"));
        if (cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(o, "ref_cached")))
            fprintf(f, "cached");
        else
            rp_num_print(f, rp_num(o, "ref_seconds"));
        fprintf(f, " | ");
        rp_num_print(f, noise);
        fprintf(f, " | ");
        rp_num_print(f, small);
        fprintf(f, " | %.1f%% |\n", 100.0 * noise * noise / (small * small));
    }
    fprintf(f, "\n");
}

/* Fields keys[0..n) of o, joined by " / " ("-" for one that is missing). */
static void joined_print(FILE *f, const cJSON *o, const char *const *keys, int n)
{
    for (int k = 0; k < n; k++) {
        if (k)
            fprintf(f, " / ");
        rp_num_print(f, rp_num(o, keys[k]));
    }
}

/* Embree against ours in ordinary mode: build, bytes, rays per CPU-second, agreement. */
static void peer_table(FILE *f, const cJSON *arr, const cJSON *derived)
{
    fprintf(f, "### Embree 3 on the same rays (ordinary mode)\n\nSame triangles (primID = our index), same camera and "
               "occlusion rays through the same integrator; Embree's occlusion filter multiplies transmittance and "
               "rejects hits, counting a triangle once per ray. Rays = camera + occlusion rays. Ours traces a "
               "camera sample's occlusion rays two at a time, as `dp_render` does; Embree one at a time "
               "(rtcOccluded1) and in packets of 4 and 8 (rtcOccluded4/8), its best of the three being the "
               "figure. The robust columns time the same three queries on a second Embree scene built with "
               "RTC_SCENE_FLAG_ROBUST (robust traversal, no optimizations that reduce arithmetic accuracy): "
               "the nearest Embree comes to the exactness ours always keeps.\n\n"
               "| scene | triangles | BVH build s: ours / Embree | resident bytes per triangle: ours (BVH + "
               "triangles) / Embree | rays per CPU-second: ours / Embree 1 / 4 / 8 | ours / Embree's best | ours "
               "/ Embree 1 | Embree robust 1 / 4 / 8 | ours / robust best | RMSE(Embree - ours) | noise level | "
               "duplicate hits |\n"
               "|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "peer"))
            continue;
        const char *sn = rp_str(o, "scene");
        const cJSON *sc = rp_find(arr, "scene", sn, NULL), *eb = rp_find(arr, "embree_build", sn, NULL);
        double tris = rp_num(sc, "triangles");
        fprintf(f, "| %s | ", sn);
        rp_num_print(f, tris);
        fprintf(f, " | ");
        rp_num_print(f, rp_num(sc, "build_seconds"));
        fprintf(f, " / ");
        rp_num_print(f, rp_num(eb, "build_seconds"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(sc, "bvh_bytes") / tris);
        fprintf(f, " / ");
        rp_num_print(f, rp_num(eb, "bytes") / tris);
        fprintf(f, " | ");
        static const char *const rays[] = {"ours_rays_per_cpu_second", "embree_rays_per_cpu_second",
                                           "embree4_rays_per_cpu_second", "embree8_rays_per_cpu_second"};
        static const char *const robust[] = {"embree_robust1_rays_per_cpu_second", "embree_robust4_rays_per_cpu_second",
                                             "embree_robust8_rays_per_cpu_second"};
        joined_print(f, o, rays, 4);
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "ours_rays_per_cpu_second") / peer_embree_best(o));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "ours_rays_per_cpu_second") / rp_num(o, "embree_rays_per_cpu_second"));
        fprintf(f, " | ");
        joined_print(f, o, robust, 3);
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "ours_rays_per_cpu_second") / rp_num(o, "embree_robust_best_rays_per_cpu_second"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "rmse_embree_vs_ours"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "rmse_noise_level"));
        fprintf(f, " | %.0f |\n", rp_num(o, "embree_duplicate_hits"));
    }
    const cJSON *ps = cJSON_GetObjectItemCaseSensitive(derived, "peer");
    if (ps) {
        fprintf(f, "\nGeometric mean over the %.0f scenes: ours / Embree = ", rp_num(ps, "scenes"));
        rp_num_print(f, rp_num(ps, "rays_per_cpu_second_ours_over_embree"));
        fprintf(f, " in rays per CPU-second (Embree's best query; ");
        rp_num_print(f, rp_num(ps, "rays_per_cpu_second_ours_over_embree1"));
        fprintf(f, " against rtcOccluded1)");
        if (isfinite(rp_num(ps, "rays_per_cpu_second_ours_over_embree_robust"))) {
            fprintf(f, "; against Embree's robust mode ");
            rp_num_print(f, rp_num(ps, "rays_per_cpu_second_ours_over_embree_robust"));
            fprintf(f, " (its best query; ");
            rp_num_print(f, rp_num(ps, "rays_per_cpu_second_ours_over_embree_robust1"));
            fprintf(f, " against its rtcOccluded1, over %.0f scenes)", rp_num(ps, "robust_scenes"));
        }
        fprintf(f, "; BVH build seconds ours / Embree = ");
        rp_num_print(f, rp_num(ps, "build_seconds_ours_over_embree"));
        fprintf(f, ".\n");
    }
    int same = 1, any = 0;
    cJSON_ArrayForEach(o, arr)
    {
        if (!strcmp(rp_str(o, "kind"), "identity")) {
            any = 1;
            same &= rp_num(o, "ordinary_max_diff") == 0 && !(rp_num(o, "cube3_max_diff") > 0);
        }
    }
    if (any)
        fprintf(f, "\nThe bench integrator that drives Embree reproduces `dp_render` bit for bit with our tracer: %s.\n",
                same ? "max |difference| = 0 on every scene (ordinary and prefiltered)" : "NO - see identity records");
    fprintf(f, "\n");
}

/* Prefilter seconds, per node and bytes per node, per scene and variant. */
static void prefilter_table(FILE *f, const cJSON *arr)
{
    fprintf(f, "### Prefiltering cost\n\n| scene | basis | seconds | nodes | ns per node | bytes per node | "
               "translucent / opaque nodes |\n|---|---|---|---|---|---|---|\n");
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "prefilter"))
            continue;
        double nodes = rp_num(o, "nodes");
        fprintf(f, "| %s | %s | ", rp_str(o, "scene"), rp_str(o, "variant"));
        rp_num_print(f, rp_num(o, "seconds"));
        fprintf(f, " | ");
        rp_num_print(f, nodes);
        fprintf(f, " | ");
        rp_num_print(f, 1e9 * rp_num(o, "seconds") / nodes);
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "bytes") / nodes);
        fprintf(f, " | %.0f / %.0f |\n", rp_num(o, "translucent_nodes"), rp_num(o, "opaque_nodes"));
    }
    fprintf(f, "\n");
}

/* The scaling table and the largest / smallest cost ratios. */
static void scale_table(FILE *f, const cJSON *arr, const cJSON *derived)
{
    fprintf(f, "### Scaling: the same canopy cut into more, smaller leaves\n\nCPU microseconds per occlusion ray "
               "(camera rays timed separately and subtracted); AO and rect-light shadow rays, 16 per camera "
               "sample (wide: each AO ray stands for 2pi/16 sr).\n\n| triangles | build s (us/tri) | prefilter s "
               "(us/tri) | bytes/tri: scene / Embree | Embree build s | AO us/ray: ordinary / prefiltered / Embree | "
               "shadow us/ray: ordinary / prefiltered / Embree | AO node visits per ray: ordinary / prefiltered |\n"
               "|---|---|---|---|---|---|---|---|\n");
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "scale"))
            continue;
        double t = rp_num(o, "triangles");
        fprintf(f, "| ");
        rp_num_print(f, t);
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "build_seconds"));
        fprintf(f, " (");
        rp_num_print(f, 1e6 * rp_num(o, "build_seconds") / t);
        fprintf(f, ") | ");
        rp_num_print(f, rp_num(o, "prefilter_seconds"));
        fprintf(f, " (");
        rp_num_print(f, 1e6 * rp_num(o, "prefilter_seconds") / t);
        fprintf(f, ") | ");
        rp_num_print(f, rp_num(o, "scene_bytes") / t);
        fprintf(f, " / ");
        rp_num_print(f, rp_num(o, "embree_bytes") / t);
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "embree_build_seconds"));
        static const char *fx[] = {"ao", "shadow"}, *md[] = {"ordinary", "prefiltered", "embree"};
        for (int e = 0; e < 2; e++) {
            fprintf(f, " | ");
            for (int m = 0; m < 3; m++) {
                char k[32];
                snprintf(k, sizeof k, "%s_%s", fx[e], md[m]);
                rp_num_print(f, rp_num(cJSON_GetObjectItemCaseSensitive(o, k), "us_per_ray"));
                fprintf(f, m < 2 ? " / " : "");
            }
        }
        fprintf(f, " | ");
        rp_num_print(f, rp_num(cJSON_GetObjectItemCaseSensitive(o, "ao_ordinary"), "nodes_per_ray"));
        fprintf(f, " / ");
        rp_num_print(f, rp_num(cJSON_GetObjectItemCaseSensitive(o, "ao_prefiltered"), "nodes_per_ray"));
        fprintf(f, " |\n");
    }
    const cJSON *r = cJSON_GetObjectItemCaseSensitive(derived, "scaling");
    if (r) {
        fprintf(f, "\nCost per wide ray, largest / smallest tree (");
        rp_num_print(f, rp_num(r, "triangles_large"));
        fprintf(f, " / ");
        rp_num_print(f, rp_num(r, "triangles_small"));
        fprintf(f, " triangles): AO ordinary x");
        rp_num_print(f, rp_num(r, "ao_ordinary"));
        fprintf(f, ", prefiltered x");
        rp_num_print(f, rp_num(r, "ao_prefiltered"));
        fprintf(f, ", Embree x");
        rp_num_print(f, rp_num(r, "ao_embree"));
        fprintf(f, "; shadow ordinary x");
        rp_num_print(f, rp_num(r, "shadow_ordinary"));
        fprintf(f, ", prefiltered x");
        rp_num_print(f, rp_num(r, "shadow_prefiltered"));
        fprintf(f, ", Embree x");
        rp_num_print(f, rp_num(r, "shadow_embree"));
        fprintf(f, ".\n");
    }
    fprintf(f, "\n");
}

/* Goodput under overload (clients retrying at once at multiples of the queue
 * bound) and the polite client's latency beside it. */
static void overload_table(FILE *f, const cJSON *arr)
{
    const cJSON *one = NULL, *o;
    cJSON_ArrayForEach(o, arr)
        if (!strcmp(rp_str(o, "kind"), "server_overload") && rp_num(o, "multiple") == 1)
            one = o;
    if (!one)
        return;
    fprintf(f, "### Server under overload\n\nClients that ignore `Retry-After` and send the next request the moment an "
               "answer is in (`dapple_httpload --retry-at-once`), at multiples of the queue bound (%.0f); %s.\n\n"
               "| connections | renders answered 200 / s | of 1x | 503 answers / s | p50 ms |\n|---|---|---|---|---|\n",
            rp_num(one, "queue"), rp_str(one, "render"));
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "server_overload"))
            continue;
        fprintf(f, "| %.0f (%.0fx) | ", rp_num(o, "clients"), rp_num(o, "multiple"));
        rp_num_print(f, rp_num(o, "ok_per_second"));
        fprintf(f, " | %.0f%% | ", 100.0 * rp_num(o, "ok_per_second") / rp_num(one, "ok_per_second"));
        rp_num_print(f, rp_num(o, "busy_per_second"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "p50_ms"));
        fprintf(f, " |\n");
    }
    const cJSON *fa = rp_find(arr, "server_fairness", NULL, NULL);
    if (fa) {
        fprintf(f, "\nA polite client (one connection from 127.0.0.2, honours `Retry-After`): p50 ");
        rp_num_print(f, rp_num(fa, "idle_p50_ms"));
        fprintf(f, " ms on the idle server, ");
        rp_num_print(f, rp_num(fa, "beside_p50_ms"));
        fprintf(f, " ms (p90 ");
        rp_num_print(f, rp_num(fa, "beside_p90_ms"));
        fprintf(f, ") beside %.0f hammering connections: %.0f renders, %.0f 503s.\n", rp_num(fa, "hammer_connections"),
                rp_num(fa, "beside_ok"), rp_num(fa, "beside_busy"));
    }
    fprintf(f, "\n");
}

/* HTTP against in-process latency, and throughput under concurrent clients. */
static void server_table(FILE *f, const cJSON *arr)
{
    const cJSON *ov = rp_find(arr, "server_overhead", NULL, NULL);
    if (!ov && !rp_find(arr, "server_load", NULL, NULL)) {
        const cJSON *sk = rp_find(arr, "server_skipped", NULL, NULL);
        if (sk)
            fprintf(f, "### Server\n\nSkipped: %s\n\n", rp_str(sk, "why"));
        return;
    }
    fprintf(f, "### Server overhead (`dappled serve` on 127.0.0.1)\n\n");
    if (ov) {
        fprintf(f, "A %s render, %.0f requests one after another, in 4 rounds interleaved with the same render "
                   "in process (dp_render, the server's %.0f threads and 1 thread), latencies pooled.\n\n"
                   "| | p50 ms | p99 ms |\n|---|---|---|\n| in process, %.0f threads | ",
                rp_str(ov, "render"), rp_num(ov, "requests"), rp_num(ov, "threads"), rp_num(ov, "threads"));
        rp_num_print(f, rp_num(ov, "inprocess_p50_ms"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(ov, "inprocess_p99_ms"));
        fprintf(f, " |\n| in process, 1 thread | ");
        rp_num_print(f, rp_num(ov, "inprocess1_p50_ms"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(ov, "inprocess1_p99_ms"));
        fprintf(f, " |\n| HTTP | ");
        rp_num_print(f, rp_num(ov, "http_p50_ms"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(ov, "http_p99_ms"));
        fprintf(f, " |\n| HTTP - in process (%.0f threads) | ", rp_num(ov, "threads"));
        rp_num_print(f, rp_num(ov, "http_p50_ms") - rp_num(ov, "inprocess_p50_ms"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(ov, "http_p99_ms") - rp_num(ov, "inprocess_p99_ms"));
        fprintf(f, " |\n\n");
    }
    fprintf(f, "| concurrent clients | requests | errors | requests/s | p50 ms | p99 ms | render |\n"
               "|---|---|---|---|---|---|---|\n");
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "server_load"))
            continue;
        fprintf(f, "| %.0f | %.0f | %.0f | ", rp_num(o, "clients"), rp_num(o, "requests"), rp_num(o, "errors"));
        rp_num_print(f, rp_num(o, "requests_per_second"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "p50_ms"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(o, "p99_ms"));
        fprintf(f, " | %s |\n", rp_str(o, "render"));
    }
    fprintf(f, "\n");
    overload_table(f, arr);
}

/* One row per ISA path and mode: the same render on each (isa stage of run.sh). */
static void isa_table(FILE *f, const cJSON *arr)
{
    if (!rp_find(arr, "isa", NULL, NULL))
        return;
    fprintf(f, "### ISA paths (one thread, shadow, 4 spp x 16 rays)\n\n"
               "| scene | path | mode | rays/s | occlusion rays/s | node visits / ray | triangle tests / ray | "
               "stops / ray |\n|---|---|---|---|---|---|---|---|\n");
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "isa"))
            continue;
        const cJSON *st = cJSON_GetObjectItemCaseSensitive(o, "stats");
        fprintf(f, "| %s | %s | %s | ", rp_str(o, "scene"), rp_str(o, "isa"), rp_str(o, "mode"));
        rp_num_print(f, rp_num(st, "rays_per_second"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(st, "occlusion_rays_per_second"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(st, "node_visits_per_occlusion_ray"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(st, "triangle_tests_per_occlusion_ray"));
        fprintf(f, " | ");
        rp_num_print(f, rp_num(st, "terminations_per_occlusion_ray"));
        fprintf(f, " |\n");
    }
    fprintf(f, "\n");
}

void rp_markdown(FILE *f, const cJSON *meta, const cJSON *arr, const cJSON *derived, const char *img)
{
    header(f, meta, arr);
    figure1_table(f, derived);
    fprintf(f, "![RMSE against CPU seconds, log-log, per scene](%saccuracy.png)\n\n", img);
    sweep_tables(f, arr);
    bias_table(f, arr);
    split_table(f, arr);
    reference_table(f, arr);
    peer_table(f, arr, derived);
    prefilter_table(f, arr);
    scale_table(f, arr, derived);
    if (rp_find(arr, "scale", NULL, NULL))
        fprintf(f, "![CPU time per wide ray against triangles](%sscaling.png)\n\n", img);
    isa_table(f, arr);
    server_table(f, arr);
    rp_planner_table(f, arr, img);
}
