/* plot.c - gnuplot inputs of `dapple_bench report`: DIR/plots.gp draws
 * DIR/accuracy.png (log-log RMSE against CPU seconds, a panel per scene, a line
 * per mode) and DIR/scaling.png (CPU time per wide ray against triangles). */
#include "report.h"

#include <math.h>
#include <string.h>

/* A fixed colour per variant, so every panel reads the same. */
static const char *variant_style(const char *v)
{
    if (!strcmp(v, "ordinary")) return "lc rgb '#202020' pt 7 dt 1";
    if (!strcmp(v, "embree")) return "lc rgb '#8c564b' pt 6 dt 2";
    if (!strcmp(v, "cube3")) return "lc rgb '#1f77b4' pt 5 dt 1";
    if (!strcmp(v, "sh6")) return "lc rgb '#2ca02c' pt 9 dt 1";
    if (!strcmp(v, "dc")) return "lc rgb '#ff7f0e' pt 11 dt 1";
    if (!strcmp(v, "cube3-translucent")) return "lc rgb '#d62728' pt 13 dt 3";
    if (!strcmp(v, "cube3-flat")) return "lc rgb '#6baed6' pt 4 dt 3";
    /* Settings variants (cube3-lambda=2, ...): the next of eight styles in order of first sight. */
    static const char *const other[] = {
        "lc rgb '#9467bd' pt 1 dt 4",  "lc rgb '#e377c2' pt 2 dt 4",  "lc rgb '#17becf' pt 3 dt 4",
        "lc rgb '#bcbd22' pt 4 dt 4",  "lc rgb '#7f7f7f' pt 8 dt 4",  "lc rgb '#aec7e8' pt 10 dt 4",
        "lc rgb '#ff9896' pt 12 dt 4", "lc rgb '#98df8a' pt 14 dt 4"};
    static const char *seen[64];
    static int nseen;
    int i = 0;
    while (i < nseen && strcmp(seen[i], v))
        i++;
    if (i == nseen && nseen < 64)
        seen[nseen++] = v;
    return other[i % 8];
}

/* Writes DIR/acc-SCENE.dat (an index block per variant: rays cpu rmse bias) and the panel's plot command. */
static void accuracy_panel(const char *dir, const cJSON *arr, const char *scene, FILE *gp)
{
    char path[BH_PATH];
    snprintf(path, sizeof path, "%s/acc-%s.dat", dir, scene);
    FILE *d = fopen(path, "w");
    if (!d)
        return;
    const char *vars[RP_MAX];
    int nv = rp_distinct(arr, "sweep", scene, "variant", vars, RP_MAX);
    for (int v = 0; v < nv; v++) {
        rp_point c[RP_MAX];
        int n = rp_curve(arr, scene, vars[v], c, RP_MAX);
        fprintf(d, "# %s: rays cpu_seconds rmse_corrected bias\n", vars[v]);
        for (int i = 0; i < n; i++)
            fprintf(d, "%.0f %.6g %.6g %.6g\n", c[i].rays, c[i].cpu, c[i].rmse, c[i].bias);
        fprintf(d, "\n\n");
    }
    fclose(d);
    const cJSON *sc = rp_find(arr, "scene", scene, NULL);
    fprintf(gp, "set title '%s (%.0fk tris, %s)'\n", scene, rp_num(sc, "triangles") / 1000, rp_str(sc, "effect"));
    fprintf(gp, "plot ");
    for (int v = 0; v < nv; v++)
        fprintf(gp, "%s'acc-%s.dat' index %d using 2:3 with linespoints %s title '%s'", v ? ", " : "", scene, v,
                variant_style(vars[v]), vars[v]);
    /* Ray counts beside the ordinary and cube3 points. */
    for (int v = 0; v < nv; v++)
        if (!strcmp(vars[v], "ordinary") || !strcmp(vars[v], "cube3"))
            fprintf(gp, ", 'acc-%s.dat' index %d using 2:3:(sprintf('%%d', $1)) with labels offset 0.6,0.5 font ',7' "
                        "notitle",
                    scene, v);
    fprintf(gp, "\n");
}

/* Writes DIR/scaling.dat and the scaling plot's commands (needs two sizes or more). */
static void scaling_plot(const char *dir, const cJSON *arr, FILE *gp)
{
    char path[BH_PATH];
    snprintf(path, sizeof path, "%s/scaling.dat", dir);
    FILE *d = fopen(path, "w");
    if (!d)
        return;
    fprintf(d, "# triangles ao_ordinary ao_prefiltered ao_embree shadow_ordinary shadow_prefiltered shadow_embree "
               "(CPU us per ray)\n");
    const cJSON *o;
    int n = 0;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "scale"))
            continue;
        fprintf(d, "%.0f", rp_num(o, "triangles"));
        static const char *k[] = {"ao_ordinary", "ao_prefiltered", "ao_embree", "shadow_ordinary",
                                  "shadow_prefiltered", "shadow_embree"};
        for (int i = 0; i < 6; i++) {
            double us = rp_num(cJSON_GetObjectItemCaseSensitive(o, k[i]), "us_per_ray");
            fprintf(d, isfinite(us) ? " %.6g" : " NaN", us);
        }
        fprintf(d, "\n");
        n++;
    }
    fclose(d);
    if (n < 2)
        return;
    fprintf(gp, "set terminal pngcairo size 640,420 font ',9'\nset output 'scaling.png'\n"
                "set logscale xy\nset grid\nset key top left\nset xlabel 'triangles'\nset format x '%%.0s%%c'\n"
                "set autoscale xfix\nset offsets graph 0.05, graph 0.05, 0, 0\n"
                "set ylabel 'CPU microseconds per occlusion ray'\n"
                "set title 'Same canopy, more and smaller leaves: cost of a wide ray'\n"
                "plot 'scaling.dat' using 1:2 with linespoints %s title 'AO ordinary', \\\n"
                "  '' using 1:3 with linespoints %s title 'AO prefiltered (cube3)', \\\n"
                "  '' using 1:4 with linespoints %s title 'AO Embree', \\\n"
                "  '' using 1:5 with linespoints %s dt 4 title 'shadow ordinary', \\\n"
                "  '' using 1:6 with linespoints %s dt 4 title 'shadow prefiltered (cube3)', \\\n"
                "  '' using 1:7 with linespoints %s dt 4 title 'shadow Embree'\nunset output\n",
            variant_style("ordinary"), variant_style("cube3"), variant_style("embree"), "lc rgb '#202020' pt 7",
            "lc rgb '#1f77b4' pt 5", "lc rgb '#8c564b' pt 6");
}

void rp_plots(const char *dir, const cJSON *arr)
{
    char path[BH_PATH];
    snprintf(path, sizeof path, "%s/plots.gp", dir);
    FILE *gp = fopen(path, "w");
    if (!gp)
        return;
    fprintf(gp, "# Generated by dapple_bench report; run from this folder: gnuplot plots.gp\n");
    const char *scenes[RP_MAX];
    int ns = rp_distinct(arr, "sweep", NULL, "scene", scenes, RP_MAX);
    if (ns > 0) {
        int cols = ns < 3 ? ns : 3, rows = (ns + cols - 1) / cols;
        fprintf(gp, "set terminal pngcairo size %d,%d font ',8'\nset output 'accuracy.png'\n", 330 * cols,
                290 * rows);
        fprintf(gp, "set logscale xy\nset grid\nset key top right font ',7' samplen 2\n"
                    "set xlabel 'CPU seconds' offset 0,0.5\nset ylabel 'RMSE' offset 1.5,0\n"
                    "set multiplot layout %d,%d\n", rows, cols);
        for (int s = 0; s < ns; s++)
            accuracy_panel(dir, arr, scenes[s], gp);
        fprintf(gp, "unset multiplot\nunset output\nreset\n");
    }
    scaling_plot(dir, arr, gp);
    rp_planner_plot(dir, arr, gp);
    fclose(gp);
}
