/* planner_report.c - the planner's table and plot in `dapple_bench report`
 * (records of kind "planner", from `dapple_bench planner`). */
#include "report.h"

#include <math.h>
#include <string.h>

/* The cheapest fixed setting of a record (either mode) that met its target: mode, rays, CPU seconds. */
static int cheapest_fixed(const cJSON *o, const char **mode, double *rays, double *cpu)
{
    double cp = rp_num(o, "fixed_prefiltered_cpu_seconds"), co = rp_num(o, "fixed_ordinary_cpu_seconds");
    if (!isfinite(cp) && !isfinite(co))
        return 0;
    int pf = isfinite(cp) && (!isfinite(co) || cp <= co);
    *mode = pf ? "prefiltered" : "ordinary";
    *rays = rp_num(o, pf ? "fixed_prefiltered_rays" : "fixed_ordinary_rays");
    *cpu = pf ? cp : co;
    return 1;
}

void rp_planner_table(FILE *f, const cJSON *arr, const char *img)
{
    if (!rp_find(arr, "planner", NULL, NULL))
        return;
    fprintf(f, "### Accuracy-targeted renders (`target_rmse`)\n\n"
               "Per scene and target E: the planner's choice (a pilot on a sparse subset of the pixels, both "
               "modes, then the model error^2 = bias^2 + v/N and the cost per pixel), the planned render's RMSE "
               "against the high-ray ordinary reference of the same camera samples, the planner's prediction, "
               "the render's own estimate of its noise (from the halves of each pixel's rays; bias not "
               "included), CPU seconds of render + pilot, and the cheapest fixed setting of a grid of plain "
               "renders (both modes, rays 2..512 in steps of about sqrt 2) whose RMSE is at most E.\n\n");
    fprintf(f, "| scene | E | plan | RMSE | predicted | estimated noise | CPU s (render + pilot) | cheapest fixed "
               "| its CPU s | planner / fixed (render only) |\n|---|---|---|---|---|---|---|---|---|---|\n");
    const cJSON *o;
    cJSON_ArrayForEach(o, arr)
    {
        if (strcmp(rp_str(o, "kind"), "planner"))
            continue;
        fprintf(f, "| %s (%s, %.0fx%.0f) | ", rp_str(o, "scene"), rp_str(o, "effect"), rp_num(o, "width"),
                rp_num(o, "height"));
        rp_num_print(f, rp_num(o, "target"));
        double total = rp_num(o, "cpu_seconds") + rp_num(o, "pilot_cpu_seconds");
        if (cJSON_GetObjectItemCaseSensitive(o, "unreachable"))
            fprintf(f, " | unreachable (422) | - | - | - | - ");
        else {
            fprintf(f, " | %s, %.0f rays | ", rp_str(o, "mode"), rp_num(o, "rays"));
            rp_num_print(f, rp_num(o, "achieved_rmse"));
            fprintf(f, " | ");
            rp_num_print(f, rp_num(o, "predicted_rmse"));
            fprintf(f, " | ");
            rp_num_print(f, rp_num(o, "estimated_rmse"));
            fprintf(f, " | ");
            rp_num_print(f, rp_num(o, "cpu_seconds"));
            fprintf(f, " + ");
            rp_num_print(f, rp_num(o, "pilot_cpu_seconds"));
        }
        const char *fm;
        double fr, fc;
        if (cheapest_fixed(o, &fm, &fr, &fc)) {
            fprintf(f, " | %s, %.0f rays | ", fm, fr);
            rp_num_print(f, fc);
            fprintf(f, " | ");
            rp_num_print(f, total / fc);
            fprintf(f, " (");
            rp_num_print(f, rp_num(o, "cpu_seconds") / fc);
            fprintf(f, ") |\n");
        } else {
            fprintf(f, " | none in the grid | - | - |\n");
        }
    }
    if (rp_find(arr, "planner_auto", NULL, NULL)) {
        fprintf(f, "\n`mode: auto` at the rays asked: its pick, the RMSE reached and its CPU seconds, against the "
                   "CPU seconds each fixed mode needs for the same RMSE (log-log along the grid of plain renders; "
                   "- where the grid does not reach it).\n\n| scene | rays asked | auto's pick | RMSE | CPU s (render + "
                   "pilot) | prefiltered CPU s at that RMSE | ordinary CPU s at that RMSE | auto / better fixed (render "
                   "only) |\n|---|---|---|---|---|---|---|---|\n");
        cJSON_ArrayForEach(o, arr)
        {
            if (strcmp(rp_str(o, "kind"), "planner_auto"))
                continue;
            double c = rp_num(o, "cpu_seconds"), pc = rp_num(o, "pilot_cpu_seconds");
            double bp = rp_num(o, "prefiltered_cpu_seconds_at_rmse"), bo = rp_num(o, "ordinary_cpu_seconds_at_rmse");
            double best = isfinite(bp) && isfinite(bo) ? fmin(bp, bo) : isfinite(bp) ? bp : bo;
            fprintf(f, "| %s (%s) | %.0f | %s, %.0f rays | ", rp_str(o, "scene"), rp_str(o, "effect"),
                    rp_num(o, "rays_asked"), rp_str(o, "mode"), rp_num(o, "rays"));
            rp_num_print(f, rp_num(o, "rmse"));
            fprintf(f, " | ");
            rp_num_print(f, c);
            fprintf(f, " + ");
            rp_num_print(f, pc);
            fprintf(f, " | ");
            rp_num_print(f, bp);
            fprintf(f, " | ");
            rp_num_print(f, bo);
            fprintf(f, " | ");
            rp_num_print(f, (c + pc) / best);
            fprintf(f, " (");
            rp_num_print(f, c / best);
            fprintf(f, ") |\n");
        }
    }
    fprintf(f, "\n![Achieved against target RMSE, and CPU time against the cheapest fixed setting](%splanner.png)\n\n",
            img);
}

void rp_planner_plot(const char *dir, const cJSON *arr, FILE *gp)
{
    const char *scenes[RP_MAX];
    int ns = rp_distinct(arr, "planner", NULL, "scene", scenes, RP_MAX);
    if (ns == 0)
        return;
    char path[BH_PATH];
    snprintf(path, sizeof path, "%s/planner.dat", dir);
    FILE *d = fopen(path, "w");
    if (!d)
        return;
    for (int s = 0; s < ns; s++) {
        fprintf(d, "# %s: target achieved predicted render+pilot_cpu cheapest_fixed_cpu\n", scenes[s]);
        const cJSON *o;
        cJSON_ArrayForEach(o, arr)
        {
            const char *fm;
            double fr, fc = NAN;
            if (strcmp(rp_str(o, "kind"), "planner") || strcmp(rp_str(o, "scene"), scenes[s]) ||
                cJSON_GetObjectItemCaseSensitive(o, "unreachable"))
                continue;
            if (!cheapest_fixed(o, &fm, &fr, &fc))
                fc = NAN;
            fprintf(d, "%.6g %.6g %.6g %.6g %.6g\n", rp_num(o, "target"), rp_num(o, "achieved_rmse"),
                    rp_num(o, "predicted_rmse"), rp_num(o, "cpu_seconds") + rp_num(o, "pilot_cpu_seconds"), fc);
        }
        fprintf(d, "\n\n");
    }
    fclose(d);
    fprintf(gp, "set terminal pngcairo size 760,320 font ',8'\nset output 'planner.png'\nset multiplot layout 1,2\n"
                "set logscale xy\nset grid\nset key top left font ',7'\nset xlabel 'target RMSE'\n"
                "set ylabel 'achieved RMSE'\nset title 'Planned renders: achieved against target'\nplot x title "
                "'achieved = target' lc rgb '#202020', 0.7*x dt 2 lc rgb '#909090' title '0.7, 1.3 target', 1.3*x dt "
                "2 lc rgb '#909090' notitle");
    for (int s = 0; s < ns; s++)
        fprintf(gp, ", 'planner.dat' index %d using 1:2 with linespoints pt %d title '%s'", s, 5 + 2 * s, scenes[s]);
    fprintf(gp, "\nset ylabel 'CPU seconds'\nset title 'Planner (render + pilot) and the cheapest fixed setting'\nplot ");
    for (int s = 0; s < ns; s++)
        fprintf(gp, "%s'planner.dat' index %d using 1:4 with linespoints pt %d title '%s planner', 'planner.dat' index "
                    "%d using 1:5 with linespoints dt 2 pt %d title '%s fixed'",
                s ? ", " : "", s, 5 + 2 * s, scenes[s], s, 4 + 2 * s, scenes[s]);
    fprintf(gp, "\nunset multiplot\nunset output\nreset\n");
}
