/* planner.c - the pilot, the error and cost model, and the choice of plan.
 *
 * Model (issue 15): error^2(N) = bias^2(N) + v(N)/N per mode, N the occlusion
 * rays per camera sample. v(N) = N x (noise variance at N) is measured from the
 * independent halves of each pixel's rays at two or three N per mode and
 * interpolated in log N (constant outside the measured range: above it that
 * overstates the noise of stratified rays, so a target is met rather than
 * missed); bias^2 is measured against a DP_PILOT_REF_RAYS ordinary render of
 * the same pixels, less both renders' own noise, and interpolated the same way
 * (ordinary's is 0 by definition: it is the reference's own estimator). Cost is
 * CPU seconds per pixel, linear in N between the points and extrapolated along
 * the nearest segment. */
#include "planner.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const int PF_RAYS[] = {4, 16, 64};
#define ORD_RAYS 16
#define ORD_RAYS_LOW 4

static int gcd(int a, int b)
{
    while (b) {
        int t = a % b;
        a = b;
        b = t;
    }
    return a;
}

/* Calls fn on the index (into the window's row-major pixels) of every pixel of
 * the pilot's tiles: tile t of the window's DP_PILOT_TILE grid, t % stride == 0. */
typedef struct pilot_grid {
    int w, h, tiles_x, ntiles, stride;
} pilot_grid;

static void grid_make(const dp_render_params *p, pilot_grid *g)
{
    int x, y;
    dp_render_window(p, &x, &y, &g->w, &g->h);
    g->tiles_x = (g->w + DP_PILOT_TILE - 1) / DP_PILOT_TILE;
    g->ntiles = g->tiles_x * ((g->h + DP_PILOT_TILE - 1) / DP_PILOT_TILE);
    g->stride = 1;
}

/* Slots of the pilot's packed buffers (tile_packed): DP_PILOT_TILE^2 per tile taken. */
static size_t grid_slots(const pilot_grid *g)
{
    return (size_t)((g->ntiles + g->stride - 1) / g->stride) * DP_PILOT_TILE * DP_PILOT_TILE;
}

/* One render of the pilot's pixels (packed): the image and its even half. */
typedef struct pilot_img {
    float *full, *half;
    int rays;
} pilot_img;

/* The bias^2 of image x against the reference r, over the pilot's pixels, as
 * the mean of (A - C)(B - D) for the halves A, B of x and C, D of r: the
 * halves' noises are independent, so the product's expectation is the squared
 * bias alone, with no noise terms to subtract (a difference of squares would
 * leave the much larger noise^2 of both renders in its variance). Returns the
 * mean plus its standard error (may be negative; the caller clamps). */
static double grid_bias2(const pilot_grid *g, const pilot_img *x, const pilot_img *r)
{
    double sum = 0.0, sum2 = 0.0;
    uint64_t n = 0;
    double xa = (x->rays + 1) / 2, xb = x->rays / 2, ra = (r->rays + 1) / 2, rb = r->rays / 2;
    for (int t = 0; t < g->ntiles; t += g->stride) {
        int x0 = (t % g->tiles_x) * DP_PILOT_TILE, y0 = (t / g->tiles_x) * DP_PILOT_TILE;
        size_t base = (size_t)(t / g->stride) * DP_PILOT_TILE * DP_PILOT_TILE;
        for (int y = y0; y < y0 + DP_PILOT_TILE && y < g->h; y++)
            for (int xx = x0; xx < x0 + DP_PILOT_TILE && xx < g->w; xx++) {
                size_t i = base + (size_t)(y - y0) * DP_PILOT_TILE + (size_t)(xx - x0);
                double a = x->half[i], b = (x->rays * (double)x->full[i] - xa * a) / xb;
                double c = r->half[i], d = (r->rays * (double)r->full[i] - ra * c) / rb;
                double prod = (a - c) * (b - d);
                sum += prod;
                sum2 += prod * prod;
                n++;
            }
    }
    if (n < 2)
        return 0.0;
    /* Plus one standard error: a small pilot's bias is uncertain, and a bias
     * taken too small plans a render that misses its target. */
    double mean = sum / (double)n, var = fmax(0.0, sum2 / (double)n - mean * mean);
    return mean + sqrt(var / (double)(n - 1));
}

/* Renders the pilot's tiles of p in mode m at n rays, with halves. */
static dp_status pilot_render(const dp_scene *s, const dp_render_params *p, const pilot_grid *g, dp_mode m, int n,
                              pilot_img *img, dp_render_stats *st, dp_error *err)
{
    dp_render_params q = *p;
    img->rays = n;
    q.half_a = img->half;
    q.mode = m;
    q.rays = n;
    q.estimate_error = 1;
    q.tile_size = DP_PILOT_TILE;
    q.tile_stride = g->stride;
    q.tile_packed = 1;
    q.tiles_done = NULL;
    memset(st, 0, sizeof *st);
    return dp_render(s, &q, img->full, st, err);
}

static void add_point(dp_pilot *pl, dp_mode m, int n, const dp_render_stats *st, double bias2)
{
    if (pl->npt >= DP_PILOT_MAX_POINTS)
        return;
    dp_pilot_point *pt = &pl->pt[pl->npt++];
    double e = dp_render_estimated_rmse(st);
    pt->mode = m;
    pt->rays = n;
    pt->noise2 = e * e;
    pt->bias2 = bias2 > 0.0 ? bias2 : 0.0;
    pt->cpu_per_pixel = st->pixels ? st->cpu_seconds / (double)st->pixels : 0.0;
    pl->pixels = st->pixels;
}

/* The pilot's pixel count: about frame/DP_PILOT_FRACTION within the bounds,
 * and within `allowed` pixels if a budget set that. */
static double pilot_want(const pilot_grid *g, double allowed)
{
    double frame = (double)g->w * (double)g->h, want = frame / DP_PILOT_FRACTION;
    want = fmax(DP_PILOT_MIN_PIXELS, fmin(DP_PILOT_MAX_PIXELS, want));
    return fmin(want, allowed);
}

/* The stride that gives about `want` pixels, coprime with the tile columns so
 * the tiles spread over the frame instead of lining up in a column. */
static int choose_stride(const pilot_grid *g, double want)
{
    /* At most `want` pixels: whole tiles, and a stride that picks no more of them. */
    double tiles = fmax(1.0, floor(want / (DP_PILOT_TILE * DP_PILOT_TILE)));
    int stride = (int)fmax(1.0, ceil((double)g->ntiles / tiles));
    if (stride >= g->ntiles)
        return g->ntiles;
    while (stride > 1 && g->tiles_x > 1 && gcd(stride, g->tiles_x) != 1 && stride < g->ntiles)
        stride++;
    return stride;
}

/* A budget cut the pilot below its calibration's pixels: so few tiles may hold
 * more sky or more canopy than the frame. The calibration's ordinary point at
 * ORD_RAYS, on more pixels, rescales every point's cost and its noise and bias
 * by the ratio of its own to the pilot's at the same setting. */
static void poststratify(dp_pilot *pl, const dp_render_stats *cal)
{
    const dp_pilot_point *o = NULL;
    for (int i = 0; i < pl->npt; i++)
        if (pl->pt[i].mode == DP_MODE_ORDINARY && pl->pt[i].rays == ORD_RAYS)
            o = &pl->pt[i];
    if (!o || !(o->cpu_per_pixel > 0.0))
        return;
    double e = dp_render_estimated_rmse(cal), fc = cal->cpu_seconds / (double)cal->pixels / o->cpu_per_pixel;
    double fn = o->noise2 > 0.0 ? e * e / o->noise2 : 1.0;
    for (int i = 0; i < pl->npt; i++) {
        pl->pt[i].cpu_per_pixel *= fc;
        pl->pt[i].noise2 *= fn;
        pl->pt[i].bias2 *= fn;
    }
}

/* (Re)allocates the four packed images of the pilot's pixels at g's stride
 * (*buf is freed first). Returns DP_OK or DP_ERR_NOMEM. */
static dp_status pilot_alloc(const pilot_grid *g, float **buf, pilot_img *ref, pilot_img *img, dp_error *err)
{
    size_t n = grid_slots(g);
    free(*buf);
    *buf = malloc(sizeof(float) * n * 4);
    if (!*buf)
        return dp_fail(err, DP_ERR_NOMEM, "", "out of memory for the pilot's %zu pixels", n);
    ref->full = *buf, ref->half = *buf + n;
    img->full = *buf + 2 * n, img->half = *buf + 3 * n;
    return DP_OK;
}

dp_status dp_pilot_run(const dp_scene *s, const dp_render_params *p, double cpu_cap, uint64_t max_rays, dp_pilot *pl,
                       dp_error *err)
{
    memset(pl, 0, sizeof *pl);
    pilot_grid g;
    grid_make(p, &g);
    pl->frame_pixels = (uint64_t)g.w * (uint64_t)g.h;
    dp_render_params pq = *p;
    pq.mode = DP_MODE_PREFILTERED;
    pq.rays = PF_RAYS[0];
    dp_plan plan;
    dp_render_plan(s, &pq, &plan);
    pl->has_prefiltered = plan.prefiltered;
    float *buf = NULL;
    pilot_img ref = {0}, img = {0};
    dp_status rc = DP_OK;
    dp_render_stats st;
    /* What one pilot pixel traces, in camera-plus-occlusion rays per sample. */
    double units = (1.0 + ORD_RAYS_LOW) + (1.0 + ORD_RAYS) + (1.0 + DP_PILOT_REF_RAYS);
    if (pl->has_prefiltered)
        for (size_t i = 0; i < sizeof PF_RAYS / sizeof PF_RAYS[0]; i++)
            units += 1.0 + PF_RAYS[i];
    double allowed = INFINITY;
    dp_render_stats cal = {0};
    if (max_rays > 0) {
        allowed = (double)max_rays / (units * p->spp);
        if (allowed < DP_PILOT_TILE * DP_PILOT_TILE) {
            rc = dp_fail(err, DP_ERR_TOO_LARGE, "spp", "a pilot of %d pixels at %d spp would trace over the limit of "
                         "%llu rays", DP_PILOT_TILE * DP_PILOT_TILE, p->spp, (unsigned long long)max_rays);
            goto done;
        }
    }
    if (cpu_cap > 0.0) {
        /* Calibration: a sparse lattice of DP_PILOT_CALIBRATION_PIXELS, ordinary,
         * to price a pilot pixel (one tile alone may be sky, and cost nothing). */
        g.stride = choose_stride(&g, DP_PILOT_CALIBRATION_PIXELS);
        if ((rc = pilot_alloc(&g, &buf, &ref, &img, err)) != DP_OK ||
            (rc = pilot_render(s, p, &g, DP_MODE_ORDINARY, ORD_RAYS, &img, &st, err)) != DP_OK)
            goto done;
        pl->cpu_seconds += st.cpu_seconds;
        cal = st;
        double per_ray = st.pixels ? st.cpu_seconds / ((double)st.pixels * (1.0 + ORD_RAYS)) : 0.0;
        double left = DP_PILOT_BUDGET_SHARE * cpu_cap - pl->cpu_seconds;
        if (per_ray > 0.0)
            allowed = fmin(allowed, fmax(0.0, left) / (per_ray * units));
    }
    g.stride = choose_stride(&g, pilot_want(&g, allowed));
    pl->stride = g.stride;
    if ((rc = pilot_alloc(&g, &buf, &ref, &img, err)) != DP_OK)
        goto done;
    /* The reference first: each point's bias is measured against it. */
    pl->ref_rays = DP_PILOT_REF_RAYS;
    if ((rc = pilot_render(s, p, &g, DP_MODE_ORDINARY, DP_PILOT_REF_RAYS, &ref, &st, err)) != DP_OK)
        goto done;
    pl->cpu_seconds += st.cpu_seconds;
    double e = dp_render_estimated_rmse(&st);
    pl->ref_noise2 = e * e;
    dp_render_stats ref_st = st;
    if ((rc = pilot_render(s, p, &g, DP_MODE_ORDINARY, ORD_RAYS, &img, &st, err)) != DP_OK)
        goto done;
    pl->cpu_seconds += st.cpu_seconds;
    dp_render_stats mid_st = st;
    if ((rc = pilot_render(s, p, &g, DP_MODE_ORDINARY, ORD_RAYS_LOW, &img, &st, err)) != DP_OK)
        goto done;
    pl->cpu_seconds += st.cpu_seconds;
    add_point(pl, DP_MODE_ORDINARY, ORD_RAYS_LOW, &st, 0.0);
    add_point(pl, DP_MODE_ORDINARY, ORD_RAYS, &mid_st, 0.0);
    add_point(pl, DP_MODE_ORDINARY, DP_PILOT_REF_RAYS, &ref_st, 0.0);
    for (size_t i = 0; pl->has_prefiltered && i < sizeof PF_RAYS / sizeof PF_RAYS[0]; i++) {
        if ((rc = pilot_render(s, p, &g, DP_MODE_PREFILTERED, PF_RAYS[i], &img, &st, err)) != DP_OK)
            goto done;
        pl->cpu_seconds += st.cpu_seconds;
        add_point(pl, DP_MODE_PREFILTERED, PF_RAYS[i], &st, grid_bias2(&g, &img, &ref));
    }
    if (cal.pixels > pl->pixels)
        poststratify(pl, &cal);
    /* Fewer rays, wider cones, stops higher in the tree: the bias does not shrink
     * as rays are removed. Where noise hides a smaller point's bias, the larger
     * point's stands in (isotonic from the top). */
    for (int i = pl->npt - 2; i >= 0; i--)
        if (pl->pt[i].mode == DP_MODE_PREFILTERED && pl->pt[i + 1].mode == DP_MODE_PREFILTERED &&
            pl->pt[i].bias2 < pl->pt[i + 1].bias2)
            pl->pt[i].bias2 = pl->pt[i + 1].bias2;
done:
    free(buf);
    return rc;
}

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

static int best_of_mode(const dp_pilot *pl, dp_mode m, int nmax, const dp_goal *g, double left, int *bn, double *be,
                        double *bt)
{
    int found = 0;
    for (int n = min_rays(pl, m); n <= nmax; n++) {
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

static void fill(dp_autoplan *o, dp_mode m, int n, double e, double t)
{
    o->mode = m;
    o->rays = n;
    o->predicted_rmse = e;
    o->predicted_cpu_s = t;
}

static void why_text(dp_autoplan *o, const char *goal, const char *beat)
{
    char other[128] = "";
    if (o->other_rays > 0)
        snprintf(other, sizeof other, "; %s: %s at %d rays (predicted rmse %.4g, %.3g s CPU)", beat,
                 mode_name(o->other_mode), o->other_rays, o->other_rmse, o->other_cpu_s);
    snprintf(o->why, sizeof o->why, "%s: %s at %d rays (predicted rmse %.4g, %.3g s CPU)%s; pilot %llu px, %.3g s CPU",
             goal, mode_name(o->mode), o->rays, o->predicted_rmse, o->predicted_cpu_s, other,
             (unsigned long long)o->pilot_pixels, o->pilot_cpu_s);
}

dp_status dp_plan_choose(const dp_pilot *pl, const dp_render_params *p, const dp_goal *g, dp_autoplan *o,
                         dp_error *err)
{
    memset(o, 0, sizeof *o);
    o->goal = g->kind;
    o->pilot_cpu_s = pl->cpu_seconds;
    o->pilot_pixels = pl->pixels;
    int nmax = max_rays(pl, p, g);
    if (nmax < DP_PLAN_MIN_RAYS)
        return dp_fail(err, DP_ERR_TOO_LARGE, "rays", "the request traces over the limit of rays at %d rays per sample", DP_PLAN_MIN_RAYS);
    dp_mode modes[2] = {DP_MODE_PREFILTERED, DP_MODE_ORDINARY};
    int nm = 2, first = 0;
    if (!pl->has_prefiltered)
        first = 1; /* prefiltered would not stop at a node: it is ordinary */
    if (g->fixed_mode >= 0 && g->kind != DP_GOAL_AUTO_MODE) {
        first = g->fixed_mode == DP_MODE_ORDINARY ? 1 : 0;
        nm = first + 1;
    }
    char goal[64];
    if (g->kind == DP_GOAL_AUTO_MODE) {
        /* The rays asked, in prefiltered mode, against ordinary in the same time. */
        int n = p->rays;
        double tp, ep = dp_pilot_predict(pl, DP_MODE_PREFILTERED, n, &tp);
        int on = 0;
        double oe = INFINITY, ot = 0.0;
        for (int k = DP_PLAN_MIN_RAYS; k <= nmax; k++) {
            double t, e = dp_pilot_predict(pl, DP_MODE_ORDINARY, k, &t);
            if (t > tp && on > 0)
                break;
            on = k, oe = e, ot = t;
        }
        snprintf(goal, sizeof goal, "mode auto at %d rays", n);
        if (pl->has_prefiltered && ep <= oe) {
            fill(o, DP_MODE_PREFILTERED, n, ep, tp);
            o->other_mode = DP_MODE_ORDINARY, o->other_rays = on, o->other_rmse = oe, o->other_cpu_s = ot;
        } else {
            fill(o, DP_MODE_ORDINARY, on, oe, ot);
            if (pl->has_prefiltered)
                o->other_mode = DP_MODE_PREFILTERED, o->other_rays = n, o->other_rmse = ep, o->other_cpu_s = tp;
        }
        why_text(o, goal, "in that time");
        return DP_OK;
    }
    double left = g->budget_cpu_s - pl->cpu_seconds;
    int found = 0;
    for (int i = first; i < nm; i++) {
        int n = 0;
        double e = 0.0, t = 0.0;
        if (!best_of_mode(pl, modes[i], nmax, g, left, &n, &e, &t))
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
        snprintf(goal, sizeof goal, "target_rmse %.4g", g->target_rmse);
        why_text(o, goal, "cheapest other");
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
        why_text(o, goal, "best other");
    }
    return DP_OK;
}
