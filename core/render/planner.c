/* planner.c - the error and cost model built from a pilot's points
 * (pilot.c) and the choice of plan: the mode and rays that reach a target
 * RMSE at least cost, the least error within a CPU budget, or (mode auto) the
 * better mode at the time of the rays asked. */
#include "planner.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* The points of mode m (prefiltered falls back to ordinary's when it would not stop at nodes). */
static int mode_points(const dp_pilot *pl, dp_mode m, const dp_pilot_point **out)
{
    if (m == DP_MODE_PREFILTERED && !pl->has_prefiltered)
        m = DP_MODE_ORDINARY;
    int first = -1, n = 0;
    for (int i = 0; i < pl->npt; i++)
        if (pl->pt[i].mode == m) {
            if (first < 0)
                first = i;
            n++;
        }
    *out = first >= 0 ? &pl->pt[first] : NULL;
    return n;
}

/* The CPU seconds per pixel per ray of mode m between its two largest points. */
static double top_slope(const dp_pilot *pl, dp_mode m)
{
    const dp_pilot_point *pt;
    int np = mode_points(pl, m, &pt);
    if (np < 2)
        return 0.0;
    const dp_pilot_point *a = &pt[np - 2], *c = &pt[np - 1];
    return (c->cpu_per_pixel - a->cpu_per_pixel) / (c->rays - a->rays);
}

double dp_pilot_predict(const dp_pilot *pl, dp_mode m, int n, double *cpu_s)
{
    const dp_pilot_point *pt;
    int np = mode_points(pl, m, &pt);
    if (np == 0) {
        if (cpu_s)
            *cpu_s = INFINITY;
        return INFINITY;
    }
    double v, b2, cpu;
    if (np == 1 || n <= pt[0].rays || n >= pt[np - 1].rays) {
        const dp_pilot_point *e = n <= pt[0].rays ? &pt[0] : &pt[np - 1];
        v = e->noise2 * e->rays;
        b2 = e->bias2;
        const dp_pilot_point *a = n <= pt[0].rays ? &pt[0] : &pt[np > 1 ? np - 2 : 0];
        const dp_pilot_point *c = n <= pt[0].rays ? &pt[np > 1 ? 1 : 0] : &pt[np - 1];
        double slope = c->rays > a->rays ? (c->cpu_per_pixel - a->cpu_per_pixel) / (c->rays - a->rays) : 0.0;
        if (n > e->rays && m == DP_MODE_PREFILTERED && pl->has_prefiltered)
            slope = fmax(slope, top_slope(pl, DP_MODE_ORDINARY)); /* narrow cones stop nowhere: ordinary's cost */
        cpu = e->cpu_per_pixel + fmax(slope, 0.0) * (n - e->rays);
        cpu = fmax(cpu, 0.05 * pt[0].cpu_per_pixel);
    } else {
        int i = 0;
        while (i + 1 < np - 1 && n > pt[i + 1].rays)
            i++;
        const dp_pilot_point *a = &pt[i], *c = &pt[i + 1];
        double w = (log((double)n) - log((double)a->rays)) / (log((double)c->rays) - log((double)a->rays));
        v = (1.0 - w) * a->noise2 * a->rays + w * c->noise2 * c->rays;
        b2 = (1.0 - w) * a->bias2 + w * c->bias2;
        double wl = (double)(n - a->rays) / (double)(c->rays - a->rays);
        cpu = (1.0 - wl) * a->cpu_per_pixel + wl * c->cpu_per_pixel;
    }
    if (cpu_s)
        *cpu_s = cpu * (double)pl->frame_pixels;
    return sqrt(b2 + v / n);
}

static const char *mode_name(dp_mode m) { return m == DP_MODE_ORDINARY ? "ordinary" : "prefiltered"; }

/* The most rays per sample the limits allow for this request. */
static int max_rays(const dp_pilot *pl, const dp_render_params *p, const dp_goal *g)
{
    uint64_t lim = g->max_total_rays ? g->max_total_rays : DP_MAX_TOTAL_RAYS;
    uint64_t per = pl->frame_pixels * (uint64_t)p->spp;
    if (per == 0 || lim / per < 2)
        return 0;
    uint64_t n = lim / per - 1;
    return n > DP_MAX_RAYS ? DP_MAX_RAYS : (int)n;
}

/* Best plan of mode m for the goal: 1 and (*n, *e, *t) if one qualifies. For a
 * target: least CPU with error <= E; for a budget: least error with CPU <= T. */
/* The fewest rays the model is trusted at for mode m: prefiltered cones widen
 * as rays are removed, so below its smallest pilot point its noise is not the
 * measured one; ordinary rays are independent whatever their number. */
static int min_rays(const dp_pilot *pl, dp_mode m)
{
    const dp_pilot_point *pt;
    if (m == DP_MODE_PREFILTERED && pl->has_prefiltered && mode_points(pl, m, &pt) > 0 && pt[0].rays > DP_PLAN_MIN_RAYS)
        return pt[0].rays;
    return DP_PLAN_MIN_RAYS;
}

/* Whether n samples fill their correlated multi-jittered grid (dp_cmj: m =
 * ceil(sqrt n) columns, k = ceil(n / m) rows, full when n = m k: n = m^2 or
 * m (m - 1)). A count that leaves cells empty is stratified less well than the
 * full counts beside it: on the scopia bush at 128x96, ordinary at 7 rays has
 * 8% more variance per ray than at 6 (and 10 rays 27% more than 12), so it
 * costs more than its neighbours for its error, which the model, smooth in
 * N, cannot see. */
static int full_grid(int n)
{
    if (n <= 2)
        return 1;
    int m = (int)ceil(sqrt((double)n)), k = (n + m - 1) / m;
    return n == m * k;
}

/* The ray counts a plan may take. Without halves, full grids only: the
 * counts mode auto gives ordinary for a plain render. With halves (targets,
 * budgets, estimate_error) every count: each half is its own grid, and full
 * ones for both halves are too far apart at few rays (4, 8, 12, 18, 24 ...:
 * 5 rays would become 8); the pilot's points, halves themselves, carry their
 * partial cells into the model. */
static int good_rays(int n, int halves) { return halves || full_grid(n); }

static int best_of_mode(const dp_pilot *pl, dp_mode m, int nmax, const dp_goal *g, int halves, double left, int *bn,
                        double *be, double *bt)
{
    int found = 0;
    for (int n = min_rays(pl, m); n <= nmax; n++) {
        if (!good_rays(n, halves))
            continue;
        double t, e = dp_pilot_predict(pl, m, n, &t);
        if (g->kind == DP_GOAL_TARGET_RMSE) {
            if (e <= g->target_rmse && (!found || t < *bt)) {
                *bn = n, *be = e, *bt = t;
                found = 1;
            }
        } else if (t <= left && (!found || e < *be)) {
            *bn = n, *be = e, *bt = t;
            found = 1;
        }
    }
    return found;
}

/* Mode auto's ordinary: the most rays (a count good_rays allows, at least
 * DP_PLAN_MIN_RAYS) whose predicted CPU is within tp; its error and CPU in
 * *e, *t. Returns the rays. */
static int ordinary_in_time(const dp_pilot *pl, const dp_render_params *p, int nmax, double tp, double *e, double *t)
{
    int on = 0;
    *e = INFINITY, *t = 0.0;
    for (int k = DP_PLAN_MIN_RAYS; k <= nmax; k++) {
        if (!good_rays(k, p->estimate_error))
            continue;
        double tk, ek = dp_pilot_predict(pl, DP_MODE_ORDINARY, k, &tk);
        if (tk > tp && on > 0)
            break;
        on = k, *e = ek, *t = tk;
    }
    return on;
}

static void fill(dp_autoplan *o, dp_mode m, int n, double e, double t)
{
    o->mode = m;
    o->rays = n;
    o->predicted_rmse = e;
    o->predicted_cpu_s = t;
}

/* The runner-up when prefiltered was not piloted: its scout's noise alone at n
 * rays (a lower bound on its error: its bias only adds) and its cost, linear
 * in rays. */
static void scout_runner_up(const dp_pilot *pl, dp_autoplan *o, int n)
{
    o->other_mode = DP_MODE_PREFILTERED;
    o->other_rays = n;
    o->other_rmse = sqrt(pl->scout_vp / n);
    o->other_cpu_s = pl->scout_cp * (1.0 + n) * (double)pl->frame_pixels;
}

static void why_text(const dp_pilot *pl, dp_autoplan *o, const char *goal, const char *beat)
{
    char other[128] = "";
    int scouted = pl->pf_pruned && o->other_mode == DP_MODE_PREFILTERED;
    if (o->other_rays > 0)
        snprintf(other, sizeof other, "; %s: %s at %d rays (%s rmse %s%.4g, %.3g s CPU)", beat,
                 mode_name(o->other_mode), o->other_rays, scouted ? "not piloted, its noise alone:" : "predicted",
                 scouted ? ">= " : "", o->other_rmse, o->other_cpu_s);
    snprintf(o->why, sizeof o->why, "%s: %s at %d rays (predicted rmse %.4g, %.3g s CPU)%s; pilot %llu px, %.3g s CPU",
             goal, mode_name(o->mode), o->rays, o->predicted_rmse, o->predicted_cpu_s, other,
             (unsigned long long)o->pilot_pixels, o->pilot_cpu_s);
}

dp_status dp_plan_choose(const dp_pilot *pl, const dp_render_params *p, const dp_goal *g, dp_autoplan *o,
                         dp_error *err)
{
    memset(o, 0, sizeof *o);
    o->goal = g->kind;
    o->lambda = pl->lambda;
    o->pilot_cpu_s = pl->cpu_seconds;
    o->pilot_pixels = pl->pixels;
    int nmax = max_rays(pl, p, g);
    if (nmax < DP_PLAN_MIN_RAYS)
        return dp_fail(err, DP_ERR_TOO_LARGE, "rays", "the request traces over the limit of rays at %d rays per sample", DP_PLAN_MIN_RAYS);
    dp_mode modes[2] = {DP_MODE_PREFILTERED, DP_MODE_ORDINARY};
    int nm = 2, first = 0;
    if (!pl->has_prefiltered || pl->pf_pruned)
        first = 1; /* prefiltered would not stop at a node (it is ordinary), or its scout ruled it out */
    if (g->fixed_mode >= 0 && g->kind != DP_GOAL_AUTO_MODE) {
        first = g->fixed_mode == DP_MODE_ORDINARY ? 1 : 0;
        nm = first + 1;
    }
    char goal[64];
    if (g->kind == DP_GOAL_AUTO_MODE) {
        /* The rays asked, in prefiltered mode, against ordinary in the same time.
         * A comparison of errors, not a target to meet: prefiltered's bias is
         * taken at its mean, not plus the standard error that guards a target
         * (which at few pilot pixels would hand ordinary renders it loses). */
        dp_pilot mean;
        dp_pilot_shift_bias(pl, 1.0, &mean);
        pl = &mean;
        int n = p->rays;
        double tp, ep = dp_pilot_predict(pl, DP_MODE_PREFILTERED, n, &tp);
        double oe, ot;
        int on = ordinary_in_time(pl, p, nmax, tp, &oe, &ot);
        snprintf(goal, sizeof goal, "mode auto at %d rays", n);
        if (pl->pf_pruned) {
            /* Its noise alone at n rays costs more than ordinary's to the same error. */
            scout_runner_up(pl, o, n);
            on = ordinary_in_time(pl, p, nmax, o->other_cpu_s, &oe, &ot);
            fill(o, DP_MODE_ORDINARY, on, oe, ot);
        } else if (pl->has_prefiltered && ep <= oe) {
            fill(o, DP_MODE_PREFILTERED, n, ep, tp);
            o->other_mode = DP_MODE_ORDINARY, o->other_rays = on, o->other_rmse = oe, o->other_cpu_s = ot;
        } else {
            fill(o, DP_MODE_ORDINARY, on, oe, ot);
            if (pl->has_prefiltered)
                o->other_mode = DP_MODE_PREFILTERED, o->other_rays = n, o->other_rmse = ep, o->other_cpu_s = tp;
        }
        why_text(pl, o, goal, "in that time");
        return DP_OK;
    }
    double left = g->budget_cpu_s - pl->cpu_seconds;
    int found = 0;
    for (int i = first; i < nm; i++) {
        int n = 0;
        double e = 0.0, t = 0.0;
        if (!best_of_mode(pl, modes[i], nmax, g, p->estimate_error, left, &n, &e, &t))
            continue;
        int better = !found || (g->kind == DP_GOAL_TARGET_RMSE ? t < o->predicted_cpu_s : e < o->predicted_rmse);
        if (better) {
            if (found)
                o->other_mode = o->mode, o->other_rays = o->rays, o->other_rmse = o->predicted_rmse,
                o->other_cpu_s = o->predicted_cpu_s;
            fill(o, modes[i], n, e, t);
            found = 1;
        } else {
            o->other_mode = modes[i], o->other_rays = n, o->other_rmse = e, o->other_cpu_s = t;
        }
    }
    if (g->kind == DP_GOAL_TARGET_RMSE) {
        if (!found) {
            /* The smallest error within the limits, and what it costs. */
            double be = INFINITY, bt = 0.0;
            int bn = 0;
            dp_mode bm = modes[first];
            for (int i = first; i < nm; i++)
                for (int n = min_rays(pl, modes[i]); n <= nmax; n++) {
                    double t, e = dp_pilot_predict(pl, modes[i], n, &t);
                    if (e < be)
                        be = e, bt = t, bn = n, bm = modes[i];
                }
            return dp_fail(err, DP_ERR_UNPROCESSABLE, "target_rmse",
                           "target_rmse %.4g is out of reach: the smallest reachable error is %.4g (%s at %d rays, "
                           "predicted %.3g s CPU; pilot %.3g s)", g->target_rmse, be, mode_name(bm), bn, bt,
                           pl->cpu_seconds);
        }
        if (pl->pf_pruned && o->other_rays == 0) {
            double n = ceil(pl->scout_vp / (g->target_rmse * g->target_rmse));
            scout_runner_up(pl, o, (int)fmin(nmax, fmax(DP_PILOT_PF_MIN_RAYS, n)));
        }
        snprintf(goal, sizeof goal, "target_rmse %.4g", g->target_rmse);
        why_text(pl, o, goal, "cheapest other");
    } else {
        if (!found) {
            double t;
            dp_pilot_predict(pl, modes[first], min_rays(pl, modes[first]), &t);
            for (int i = first; i < nm; i++) {
                double ti;
                dp_pilot_predict(pl, modes[i], min_rays(pl, modes[i]), &ti);
                t = fmin(t, ti);
            }
            return dp_fail(err, DP_ERR_UNPROCESSABLE, "time_budget_ms",
                           "time_budget_ms %.4g is too small: the cheapest plan needs %.4g ms CPU after the "
                           "pilot's %.4g ms", g->budget_cpu_s * 1e3, t * 1e3, pl->cpu_seconds * 1e3);
        }
        snprintf(goal, sizeof goal, "time_budget_ms %.4g", g->budget_cpu_s * 1e3);
        why_text(pl, o, goal, "best other");
    }
    return DP_OK;
}
