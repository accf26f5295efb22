/* report.h - shared by report.c (records, derived numbers), markdown.c (tables)
 * and plot.c (gnuplot inputs) of `dapple_bench report`. */
#ifndef DP_BENCH_REPORT_H
#define DP_BENCH_REPORT_H

#include <cjson/cJSON.h>

#include "bench.h"

#define RP_MAX 64 /* points per curve, scenes, variants */

/* One point of an accuracy/time curve. */
typedef struct rp_point {
    double rays, cpu, rmse, bias; /* rmse: corrected for the reference's own noise */
} rp_point;

/* Prints x with 3 significant digits (whole numbers from 1000 up; "-" for NaN). */
void rp_num_print(FILE *f, double x);

/* Number field k of o, or NAN if absent. */
double rp_num(const cJSON *o, const char *k);

/* String field k of o, or "" if absent. */
const char *rp_str(const cJSON *o, const char *k);

/* The first record of `kind` matching scene and variant (each when non-NULL), or NULL. */
const cJSON *rp_find(const cJSON *arr, const char *kind, const char *scene, const char *variant);

/* The sweep points of (scene, variant), sorted by ray count. Returns how many (at most max). */
int rp_curve(const cJSON *arr, const char *scene, const char *variant, rp_point *p, int max);

/* Where the decreasing curve p reaches RMSE `target`, interpolated in log-log:
 * fills the ray count and CPU seconds there. Returns 0 (interpolated), -1 (the
 * first point is already at or below target: its values are given), 1
 * (extrapolated past the last point along the last segment) or 2 (no answer). */
int rp_match_rmse(const rp_point *p, int n, double target, double *rays, double *cpu);

/* RMSE of curve p at CPU time t (log-log interpolation, extended at the ends); NAN if n < 2. */
double rp_rmse_at_time(const rp_point *p, int n, double t);

/* Distinct values of string field k over records of kind (and scene), in order. Returns the count. */
int rp_distinct(const cJSON *arr, const char *kind, const char *scene, const char *k, const char **out, int max);

/* A peer record's Embree rays per CPU-second: its best query (a record from
 * before packets were timed: rtcOccluded1's). */
double peer_embree_best(const cJSON *peer);

/* Writes the Markdown report; image links are prefixed with img. */
void rp_markdown(FILE *f, const cJSON *meta, const cJSON *arr, const cJSON *derived, const char *img);

/* Writes DIR/plots.gp and its data files (accuracy per scene, scaling, planner). */
void rp_plots(const char *dir, const cJSON *arr);

/* planner_report.c: the planner's table (records of kind "planner"; nothing without them) and
 * DIR/planner.dat with its commands in gp (planner.png). */
void rp_planner_table(FILE *f, const cJSON *arr, const char *img);
void rp_planner_plot(const char *dir, const cJSON *arr, FILE *gp);

#endif
