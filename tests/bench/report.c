/* report.c - `dapple_bench report DIR`: JSON lines in, results out.
 *
 * Reads DIR/meta.json and every record of DIR/{sweep,settings,scale,isa,server,planner}.jsonl and
 * writes DIR/results.md (Markdown tables), DIR/results.json (the records plus
 * what is derived from them) and gnuplot inputs (plot.c). Derived numbers:
 * the paper's Figure 1 comparison (the ordinary ray count whose RMSE matches
 * prefiltered at 9 rays, and the CPU-time ratio; interpolated in log-log),
 * RMSE at equal time, rays per CPU second against Embree, and the 10M / 100k
 * scaling ratios. */
#include "report.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

double rp_num(const cJSON *o, const char *k)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsNumber(v) ? v->valuedouble : NAN;
}

const char *rp_str(const cJSON *o, const char *k)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsString(v) ? v->valuestring : "";
}

/* Appends every JSON line of path to arr; a missing file adds nothing. Returns the count. */
static int load_lines(const char *path, cJSON *arr)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return 0;
    static char line[1 << 16];
    int n = 0;
    while (fgets(line, sizeof line, f)) {
        cJSON *o = cJSON_Parse(line);
        if (o) {
            cJSON_AddItemToArray(arr, o);
            n++;
        }
    }
    fclose(f);
    return n;
}

/* The first record of `kind` (and scene, if given) in arr, or NULL. */
const cJSON *rp_find(const cJSON *arr, const char *kind, const char *scene, const char *variant)
{
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), kind))
            continue;
        if (scene && strcmp(rp_str(o, "scene"), scene))
            continue;
        if (variant && strcmp(rp_str(o, "variant"), variant))
            continue;
        return o;
    }
    return NULL;
}

int rp_curve(const cJSON *arr, const char *scene, const char *variant, rp_point *p, int max)
{
    int n = 0;
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "sweep") || strcmp(rp_str(o, "scene"), scene) ||
            strcmp(rp_str(o, "variant"), variant) || n == max)
            continue;
        p[n].rays = rp_num(o, "rays");
        p[n].cpu = rp_num(o, "cpu_seconds");
        p[n].rmse = fmax(rp_num(o, "rmse_corrected"), 1e-9);
        p[n].bias = rp_num(o, "bias");
        n++;
    }
    for (int i = 1; i < n; i++) /* insertion sort by rays */
        for (int j = i; j > 0 && p[j].rays < p[j - 1].rays; j--) {
            rp_point t = p[j];
            p[j] = p[j - 1];
            p[j - 1] = t;
        }
    return n;
}

int rp_match_rmse(const rp_point *p, int n, double target, double *rays, double *cpu)
{
    if (n < 1 || !(target > 0))
        return 2;
    if (target >= p[0].rmse) {
        *rays = p[0].rays;
        *cpu = p[0].cpu;
        return -1;
    }
    for (int i = 0; i + 1 < n; i++)
        if (p[i].rmse >= target && target >= p[i + 1].rmse) {
            double f = (log(target) - log(p[i].rmse)) / (log(p[i + 1].rmse) - log(p[i].rmse));
            if (!isfinite(f))
                f = 0;
            *rays = exp(log(p[i].rays) + f * (log(p[i + 1].rays) - log(p[i].rays)));
            *cpu = exp(log(p[i].cpu) + f * (log(p[i + 1].cpu) - log(p[i].cpu)));
            return 0;
        }
    if (n < 2)
        return 2;
    /* Below every point: extend the last segment in log-log (noise-limited ordinary falls as rays^-1/2). */
    const rp_point *a = &p[n - 2], *b = &p[n - 1];
    double f = (log(target) - log(a->rmse)) / (log(b->rmse) - log(a->rmse));
    if (!isfinite(f) || f < 1)
        return 2;
    *rays = exp(log(a->rays) + f * (log(b->rays) - log(a->rays)));
    *cpu = exp(log(a->cpu) + f * (log(b->cpu) - log(a->cpu)));
    return 1;
}

double rp_rmse_at_time(const rp_point *p, int n, double t)
{
    if (n < 2)
        return NAN;
    int i = 0;
    while (i + 2 < n && p[i + 1].cpu < t)
        i++;
    double f = (log(t) - log(p[i].cpu)) / (log(p[i + 1].cpu) - log(p[i].cpu));
    return exp(log(p[i].rmse) + f * (log(p[i + 1].rmse) - log(p[i].rmse)));
}

/* Lists the distinct values of string field k over records of kind, in order of appearance. */
int rp_distinct(const cJSON *arr, const char *kind, const char *scene, const char *k, const char **out, int max)
{
    int n = 0;
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), kind) || (scene && strcmp(rp_str(o, "scene"), scene)))
            continue;
        const char *v = rp_str(o, k);
        int seen = 0;
        for (int i = 0; i < n; i++)
            seen |= !strcmp(out[i], v);
        if (!seen && n < max)
            out[n++] = v;
    }
    return n;
}

/* Adds the derived Figure 1 rows (one per scene and prefiltered variant) to results. */
static void figure1(const cJSON *arr, cJSON *derived)
{
    const char *scenes[RP_MAX], *vars[RP_MAX];
    int ns = rp_distinct(arr, "sweep", NULL, "scene", scenes, RP_MAX);
    cJSON *rows = cJSON_AddArrayToObject(derived, "figure1");
    for (int s = 0; s < ns; s++) {
        rp_point ord[RP_MAX], emb[RP_MAX], pf[RP_MAX];
        int no = rp_curve(arr, scenes[s], "ordinary", ord, RP_MAX);
        int ne = rp_curve(arr, scenes[s], "embree", emb, RP_MAX);
        int nv = rp_distinct(arr, "sweep", scenes[s], "variant", vars, RP_MAX);
        for (int v = 0; v < nv; v++) {
            const cJSON *any = rp_find(arr, "sweep", scenes[s], vars[v]);
            if (strcmp(rp_str(any, "mode"), "prefiltered"))
                continue;
            int np = rp_curve(arr, scenes[s], vars[v], pf, RP_MAX);
            const rp_point *p9 = NULL;
            for (int i = 0; i < np; i++)
                if (pf[i].rays == 9)
                    p9 = &pf[i];
            if (!p9 || no < 1)
                continue;
            cJSON *r = cJSON_CreateObject();
            cJSON_AddStringToObject(r, "scene", scenes[s]);
            cJSON_AddStringToObject(r, "variant", vars[v]);
            cJSON_AddNumberToObject(r, "pf_rmse", p9->rmse);
            cJSON_AddNumberToObject(r, "pf_bias", p9->bias);
            cJSON_AddNumberToObject(r, "pf_cpu_seconds", p9->cpu);
            double rays = NAN, cpu = NAN;
            int flag = rp_match_rmse(ord, no, p9->rmse, &rays, &cpu);
            cJSON_AddNumberToObject(r, "ordinary_rays", flag == 2 ? NAN : rays);
            cJSON_AddNumberToObject(r, "ordinary_cpu_seconds", flag == 2 ? NAN : cpu);
            cJSON_AddNumberToObject(r, "ordinary_flag", flag);
            cJSON_AddNumberToObject(r, "speedup_ordinary", flag == 2 ? NAN : cpu / p9->cpu);
            double o9 = NAN;
            for (int i = 0; i < no; i++)
                if (ord[i].rays == 9)
                    o9 = ord[i].rmse;
            cJSON_AddNumberToObject(r, "ordinary9_rmse", o9);
            cJSON_AddNumberToObject(r, "equal_time_rmse_ratio", rp_rmse_at_time(ord, no, p9->cpu) / p9->rmse);
            if (ne > 0) {
                double er = NAN, ec = NAN;
                int ef = rp_match_rmse(emb, ne, p9->rmse, &er, &ec);
                cJSON_AddNumberToObject(r, "embree_rays", ef == 2 ? NAN : er);
                cJSON_AddNumberToObject(r, "embree_cpu_seconds", ef == 2 ? NAN : ec);
                cJSON_AddNumberToObject(r, "embree_flag", ef);
                cJSON_AddNumberToObject(r, "speedup_embree", ef == 2 ? NAN : ec / p9->cpu);
            }
            cJSON_AddItemToArray(rows, r);
        }
    }
}

/* Adds 10M / 100k (largest / smallest tree) cost ratios to results. */
static void scaling_ratios(const cJSON *arr, cJSON *derived)
{
    const cJSON *lo = NULL, *hi = NULL, *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "scale"))
            continue;
        if (!lo || rp_num(o, "triangles") < rp_num(lo, "triangles"))
            lo = o;
        if (!hi || rp_num(o, "triangles") > rp_num(hi, "triangles"))
            hi = o;
    }
    if (!lo || lo == hi)
        return;
    cJSON *r = cJSON_AddObjectToObject(derived, "scaling");
    cJSON_AddNumberToObject(r, "triangles_small", rp_num(lo, "triangles"));
    cJSON_AddNumberToObject(r, "triangles_large", rp_num(hi, "triangles"));
    static const char *keys[] = {"ao_ordinary", "ao_prefiltered", "ao_embree", "shadow_ordinary", "shadow_prefiltered",
                                 "shadow_embree"};
    for (size_t k = 0; k < sizeof keys / sizeof *keys; k++) {
        const cJSON *a = cJSON_GetObjectItemCaseSensitive(lo, keys[k]);
        const cJSON *b = cJSON_GetObjectItemCaseSensitive(hi, keys[k]);
        if (a && b)
            cJSON_AddNumberToObject(r, keys[k], rp_num(b, "us_per_ray") / rp_num(a, "us_per_ray"));
    }
}

/* Adds the geometric means over scenes of ours / Embree (rays per CPU second, BVH build seconds). */
double peer_embree_best(const cJSON *peer)
{
    double b = rp_num(peer, "embree_best_rays_per_cpu_second");
    return isfinite(b) ? b : rp_num(peer, "embree_rays_per_cpu_second");
}

static void peer_summary(const cJSON *arr, cJSON *derived)
{
    double lr = 0, lr1 = 0, lb = 0, lrr = 0, lrr1 = 0;
    int n = 0, nb = 0, nr = 0;
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "peer"))
            continue;
        const double ours = rp_num(o, "ours_rays_per_cpu_second");
        double r = ours / peer_embree_best(o), r1 = ours / rp_num(o, "embree_rays_per_cpu_second");
        if (isfinite(r) && r > 0 && isfinite(r1) && r1 > 0) {
            lr += log(r);
            lr1 += log(r1);
            n++;
        }
        /* against Embree's robust mode, where the run measured it */
        double rr = ours / rp_num(o, "embree_robust_best_rays_per_cpu_second"),
               rr1 = ours / rp_num(o, "embree_robust1_rays_per_cpu_second");
        if (isfinite(rr) && rr > 0 && isfinite(rr1) && rr1 > 0) {
            lrr += log(rr);
            lrr1 += log(rr1);
            nr++;
        }
        const char *sn = rp_str(o, "scene");
        double b = rp_num(rp_find(arr, "scene", sn, NULL), "build_seconds") /
                   rp_num(rp_find(arr, "embree_build", sn, NULL), "build_seconds");
        if (isfinite(b) && b > 0) {
            lb += log(b);
            nb++;
        }
    }
    if (n == 0)
        return;
    cJSON *r = cJSON_AddObjectToObject(derived, "peer");
    cJSON_AddNumberToObject(r, "scenes", n);
    cJSON_AddNumberToObject(r, "rays_per_cpu_second_ours_over_embree", exp(lr / n));
    cJSON_AddNumberToObject(r, "rays_per_cpu_second_ours_over_embree1", exp(lr1 / n));
    if (nr) {
        cJSON_AddNumberToObject(r, "robust_scenes", nr);
        cJSON_AddNumberToObject(r, "rays_per_cpu_second_ours_over_embree_robust", exp(lrr / nr));
        cJSON_AddNumberToObject(r, "rays_per_cpu_second_ours_over_embree_robust1", exp(lrr1 / nr));
    }
    if (nb)
        cJSON_AddNumberToObject(r, "build_seconds_ours_over_embree", exp(lb / nb));
}

int bh_cmd_report(int argc, char **argv)
{
    if (argc < 1) {
        fprintf(stderr, "usage: dapple_bench report DIR [--img-prefix P]\n");
        return 2;
    }
    const char *dir = argv[0], *img = argc >= 3 && !strcmp(argv[1], "--img-prefix") ? argv[2] : "";
    char path[BH_PATH];
    cJSON *arr = cJSON_CreateArray();
    int n = 0;
    static const char *files[] = {"sweep.jsonl", "settings.jsonl", "scale.jsonl", "isa.jsonl", "server.jsonl",
                                  "planner.jsonl"};
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        snprintf(path, sizeof path, "%s/%s", dir, files[i]);
        n += load_lines(path, arr);
    }
    snprintf(path, sizeof path, "%s/meta.json", dir);
    cJSON *meta = cJSON_CreateObject();
    FILE *mf = fopen(path, "r");
    if (mf) {
        static char buf[1 << 14];
        size_t len = fread(buf, 1, sizeof buf - 1, mf);
        buf[len] = 0;
        fclose(mf);
        cJSON *m = cJSON_Parse(buf);
        if (m) {
            cJSON_Delete(meta);
            meta = m;
        }
    }
    cJSON *derived = cJSON_CreateObject();
    figure1(arr, derived);
    scaling_ratios(arr, derived);
    peer_summary(arr, derived);

    cJSON *all = cJSON_CreateObject();
    cJSON_AddItemToObject(all, "meta", meta);
    cJSON_AddItemToObject(all, "derived", derived);
    cJSON_AddItemToObject(all, "records", arr);
    snprintf(path, sizeof path, "%s/results.json", dir);
    FILE *jf = fopen(path, "w");
    char *text = cJSON_Print(all);
    if (jf && text)
        fprintf(jf, "%s\n", text);
    if (jf)
        fclose(jf);
    free(text);
    snprintf(path, sizeof path, "%s/results.md", dir);
    FILE *md = fopen(path, "w");
    if (!md) {
        cJSON_Delete(all);
        return 1;
    }
    rp_markdown(md, meta, arr, derived, img);
    fclose(md);
    rp_plots(dir, arr);
    cJSON_Delete(all);
    fprintf(stderr, "report: %d records -> %s/results.md, results.json, plot inputs\n", n, dir);
    return 0;
}
