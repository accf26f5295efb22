/* pilot.c - the planner's pilot (issue 15): renders of a sparse lattice of the
 * frame's pixels that measure, per mode, the noise, the prefiltered bias and
 * the CPU cost per pixel at a few ray counts, sized for the render they plan
 * (dp_pilot_design). The model they feed and the choice of plan are planner.c.
 *
 * Model: error^2(N) = bias^2(N) + v(N)/N per mode, N the occlusion
 * rays per camera sample. v(N) = N x (noise variance at N) is measured from the
 * independent halves of each pixel's rays at two or three N per mode and
 * interpolated in log N (constant outside the measured range: above it that
 * overstates the noise of stratified rays, so a target is met rather than
 * missed); bias^2 is measured against an ordinary render of the same pixels
 * (16 to DP_PILOT_REF_RAYS rays) from the product of both renders' halves, whose
 * noises are independent, and interpolated the same way (ordinary's is 0 by
 * definition: it is the reference's own estimator). Cost is
 * CPU seconds per pixel, linear in N between the points and extrapolated along
 * the nearest segment. */
#include "planner.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const int PF_RAYS[] = {DP_PILOT_PF_MIN_RAYS, 16, 64};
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
static double grid_bias2(const pilot_grid *g, const pilot_img *x, const pilot_img *r, double *se)
{
    *se = 0.0;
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
    *se = sqrt(var / (double)(n - 1));
    return mean + *se;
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

/* Counts a pilot render's CPU time and rays. */
static void account(dp_pilot *pl, const dp_render_stats *st)
{
    pl->cpu_seconds += st->cpu_seconds;
    pl->rays += st->camera_rays + st->occlusion_rays;
}

static void add_point(dp_pilot *pl, dp_mode m, int n, const dp_render_stats *st, double bias2, double se)
{
    if (pl->npt >= DP_PILOT_MAX_POINTS)
        return;
    dp_pilot_point *pt = &pl->pt[pl->npt++];
    double e = dp_render_estimated_rmse(st);
    pt->mode = m;
    pt->rays = n;
    pt->noise2 = e * e;
    pt->bias2 = bias2 > 0.0 ? bias2 : 0.0;
    pt->bias2_se = se;
    pt->cpu_per_pixel = st->pixels ? st->cpu_seconds / (double)st->pixels : 0.0;
    pl->pixels = st->pixels;
}

/* The accuracy curve's pilot pixels (no goal to size it from): about
 * frame/DP_PILOT_FRACTION within [DP_PILOT_CURVE_MIN_PIXELS, DP_PILOT_MAX_PIXELS]. */
static double curve_pixels(const pilot_grid *g)
{
    double frame = (double)g->w * (double)g->h, want = frame / DP_PILOT_FRACTION;
    return fmax(DP_PILOT_CURVE_MIN_PIXELS, fmin(DP_PILOT_MAX_PIXELS, want));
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

static void scout_take(const dp_render_stats *st, double *v, double *c)
{
    double e = dp_render_estimated_rmse(st);
    *v = e * e * ORD_RAYS;
    *c = st->pixels ? st->cpu_seconds / ((double)st->pixels * (1.0 + ORD_RAYS)) : 0.0;
}

/* The pilot a goal needs, sized from the scout for the render it plans:
 *  - E, the error the render will have: the target; for mode auto, the noise
 *    of the rays asked (prefiltered's, else ordinary's); for a budget,
 *    ordinary's noise at the rays the budget buys.
 *  - Each mode's render cost from its noise alone (bias only adds to it):
 *    prefiltered is not piloted when that already costs DP_PILOT_PRUNE_RATIO x
 *    ordinary's (the first points decide), nor its 64-ray point when 16 rays
 *    reach E with room to spare for its bias.
 *  - The reference: its noise enters the bias' standard error, about
 *    2 (noise2_x + noise2_ref) / sqrt(n) for n pixels; its share is kept at
 *    DP_PILOT_BIAS_SE_SHARE x E^2, and it doubles as ordinary's point at the
 *    rays ordinary would plan. A power of two in [ORD_RAYS, DP_PILOT_REF_RAYS]
 *    (ORD_RAYS: the 16-ray point is the reference).
 *  - Pixels: DP_PILOT_RENDER_SHARE of the cheaper render's predicted CPU,
 *    at least DP_PILOT_MIN_PIXELS, at most the curve's (*want on entry). */
void dp_pilot_design(dp_pilot *pl, const dp_render_params *p, const dp_goal *g, const dp_pilot_scout *sc,
                     int *ref_rays, int *npf, double *want)
{
    const double cap = *want; /* the curve's pixels: a planned pilot never takes more */
    double fp = (double)pl->frame_pixels, e2;
    int have_pf = sc->cp > 0.0;
    if (g->kind == DP_GOAL_TARGET_RMSE)
        e2 = g->target_rmse * g->target_rmse;
    else if (g->kind == DP_GOAL_AUTO_MODE)
        e2 = (have_pf ? sc->vp : sc->vo) / fmax(p->rays, 1);
    else
        e2 = sc->vo / fmax(DP_PLAN_MIN_RAYS, g->budget_cpu_s / (fp * fmax(sc->co, 1e-12)) - 1.0);
    e2 = fmax(e2, 1e-12);
    double no = fmin(DP_MAX_RAYS, fmax(DP_PLAN_MIN_RAYS, sc->vo / e2)), co = fp * sc->co * (1.0 + no);
    double np = 0.0, cp = INFINITY;
    if (have_pf) {
        np = g->kind == DP_GOAL_AUTO_MODE ? p->rays : fmin(DP_MAX_RAYS, fmax(PF_RAYS[0], sc->vp / e2));
        cp = fp * sc->cp * (1.0 + np);
    }
    int ord_in = g->fixed_mode != DP_MODE_PREFILTERED || !pl->has_prefiltered;
    int pf_in = have_pf;
    /* Not where ordinary cannot reach E at all: then prefiltered's floor may be the smaller error. */
    if (pf_in && ord_in && g->fixed_mode < 0 && sc->vo / e2 <= DP_MAX_RAYS && cp > DP_PILOT_PRUNE_RATIO * co) {
        pf_in = 0;
        pl->pf_pruned = 1;
        pl->scout_vp = sc->vp;
        pl->scout_cp = sc->cp;
    }
    *npf = !pf_in ? 0 : np * 2.0 <= PF_RAYS[1] ? 2 : 3;
    double cheap = fmin(ord_in ? co : INFINITY, pf_in ? cp : INFINITY);
    if (!isfinite(cheap))
        cheap = co;
    for (int pass = 0; pass < 2; pass++) {
        double n = pass == 0 ? DP_PILOT_MIN_PIXELS : *want;
        double r = ord_in ? no : 0.0;
        if (pf_in)
            r = fmax(r, sc->vo / (DP_PILOT_BIAS_SE_SHARE * e2 * sqrt(n) / 2.0));
        int rr = ORD_RAYS;
        while (rr < DP_PILOT_REF_RAYS && rr < r)
            rr *= 2;
        *ref_rays = rr;
        /* CPU per pilot pixel: its ordinary points, the reference, its prefiltered points. */
        double per = sc->co * ((1.0 + ORD_RAYS_LOW) + (1.0 + ORD_RAYS) + (rr > ORD_RAYS ? 1.0 + rr : 0.0));
        for (int i = 0; i < *npf; i++)
            per += sc->cp * (1.0 + PF_RAYS[i]);
        *want = per > 0.0 ? DP_PILOT_RENDER_SHARE * cheap / per : cap;
        *want = fmax(DP_PILOT_MIN_PIXELS, fmin(cap, *want));
    }
}

/* Fewer rays, wider cones, stops higher in the tree: the bias does not shrink
 * as rays are removed. Where noise hides a smaller point's bias, the larger
 * point's stands in (isotonic from the top). */
static void bias_isotonic(dp_pilot *pl)
{
    for (int i = pl->npt - 2; i >= 0; i--)
        if (pl->pt[i].mode == DP_MODE_PREFILTERED && pl->pt[i + 1].mode == DP_MODE_PREFILTERED &&
            pl->pt[i].bias2 < pl->pt[i + 1].bias2)
            pl->pt[i].bias2 = pl->pt[i + 1].bias2;
}

/* Measures the pilot's points on g's tiles (replacing any): the reference at
 * ref_rays (at ORD_RAYS it is the ordinary point itself), ordinary at
 * ORD_RAYS_LOW and ORD_RAYS, the first npf of PF_RAYS with their bias against
 * the reference. Adds their CPU to pl->cpu_seconds. Returns DP_OK or the
 * render's error. */
static dp_status measure(const dp_scene *s, const dp_render_params *p, const pilot_grid *g, int ref_rays, int npf,
                         dp_pilot *pl, float **buf, dp_error *err)
{
    pilot_img ref = {0}, img = {0};
    dp_render_stats st;
    dp_status rc;
    pl->npt = 0;
    pl->stride = g->stride;
    if ((rc = pilot_alloc(g, buf, &ref, &img, err)) != DP_OK)
        return rc;
    pl->ref_rays = ref_rays;
    if ((rc = pilot_render(s, p, g, DP_MODE_ORDINARY, ref_rays, &ref, &st, err)) != DP_OK)
        return rc;
    account(pl, &st);
    double e = dp_render_estimated_rmse(&st);
    pl->ref_noise2 = e * e;
    dp_render_stats ref_st = st, mid_st = st;
    if (ref_rays != ORD_RAYS) {
        if ((rc = pilot_render(s, p, g, DP_MODE_ORDINARY, ORD_RAYS, &img, &st, err)) != DP_OK)
            return rc;
        account(pl, &st);
        mid_st = st;
    }
    if ((rc = pilot_render(s, p, g, DP_MODE_ORDINARY, ORD_RAYS_LOW, &img, &st, err)) != DP_OK)
        return rc;
    account(pl, &st);
    add_point(pl, DP_MODE_ORDINARY, ORD_RAYS_LOW, &st, 0.0, 0.0);
    add_point(pl, DP_MODE_ORDINARY, ORD_RAYS, &mid_st, 0.0, 0.0);
    if (ref_rays != ORD_RAYS)
        add_point(pl, DP_MODE_ORDINARY, ref_rays, &ref_st, 0.0, 0.0);
    for (int i = 0; i < npf; i++) {
        if ((rc = pilot_render(s, p, g, DP_MODE_PREFILTERED, PF_RAYS[i], &img, &st, err)) != DP_OK)
            return rc;
        account(pl, &st);
        double se, b2 = grid_bias2(g, &img, &ref, &se);
        add_point(pl, DP_MODE_PREFILTERED, PF_RAYS[i], &st, b2, se);
    }
    bias_isotonic(pl);
    return DP_OK;
}

void dp_pilot_shift_bias(const dp_pilot *pl, double k, dp_pilot *out)
{
    *out = *pl;
    for (int i = 0; i < out->npt; i++)
        if (out->pt[i].mode == DP_MODE_PREFILTERED)
            out->pt[i].bias2 = fmax(0.0, out->pt[i].bias2 - k * out->pt[i].bias2_se);
    bias_isotonic(out);
}

/* What measuring the bias better may save: the plan from the bias as
 * measured (mean plus one standard error) against the plan from one standard
 * error below its mean (what four times the pixels may well find: the mean of
 * a few pixels moves by about that). For a target, the difference of their predicted CPU (fewer rays or
 * the other mode); for mode auto, 0 when both pick the same mode, else the
 * time the better error is worth (noise^2 ~ 1/time). */
static double refine_gain(const dp_pilot *pl, const dp_render_params *p, const dp_goal *g)
{
    dp_autoplan a, b;
    dp_error e;
    dp_pilot q;
    /* Mode auto compares on the mean already (dp_plan_choose): one more down. */
    dp_pilot_shift_bias(pl, g->kind == DP_GOAL_AUTO_MODE ? 1.0 : 2.0, &q);
    if (dp_plan_choose(&q, p, g, &b, &e) != DP_OK)
        return 0.0;
    if (dp_plan_choose(pl, p, g, &a, &e) != DP_OK)
        return b.predicted_cpu_s; /* out of reach as measured, within reach from the mean */
    if (g->kind == DP_GOAL_TARGET_RMSE) /* fewer rays, or the other mode */
        return fmax(0.0, a.predicted_cpu_s - b.predicted_cpu_s);
    if (a.mode == b.mode)
        return 0.0;
    double ea = dp_pilot_predict(&q, a.mode, a.rays, NULL);
    return ea > 0.0 ? b.predicted_cpu_s * fmax(0.0, 1.0 - (b.predicted_rmse / ea) * (b.predicted_rmse / ea)) : 0.0;
}

dp_status dp_pilot_run(const dp_scene *s, const dp_render_params *req, const dp_goal *goal, uint64_t max_rays,
                       dp_pilot *pl, dp_error *err)
{
    memset(pl, 0, sizeof *pl);
    dp_render_params fixed = *req;
    const dp_render_params *p = &fixed;
    pilot_grid g;
    grid_make(p, &g);
    pl->frame_pixels = (uint64_t)g.w * (uint64_t)g.h;
    /* prefilter.lambda "auto" plans and renders at lambda 1: auto's choice
     * moves with the rays (the error curve a plan reads must be one stop
     * rule's), and at the lambda it chose for the pilot's rays (0.5 on the
     * hairball at 1 spp) the pilot's bias guard made a target of 0.05 render
     * 0.034, under the 0.7 x target the planner promises; whether stops pay
     * at all is the plan's to judge, mode against mode */
    if (fixed.traverse.lambda == PF_LAMBDA_AUTO)
        fixed.traverse.lambda = 1.0f;
    pl->lambda = fixed.traverse.lambda;
    dp_render_params pq = *p;
    pq.mode = DP_MODE_PREFILTERED;
    pq.rays = PF_RAYS[0];
    dp_plan plan;
    dp_render_plan(s, &pq, &plan);
    pl->has_prefiltered = plan.prefiltered;
    const int planned = goal && goal->kind != DP_GOAL_NONE;
    float *buf = NULL;
    pilot_img ref = {0}, img = {0};
    dp_status rc = DP_OK;
    dp_render_stats st;
    const int npf_all = pl->has_prefiltered ? (int)(sizeof PF_RAYS / sizeof PF_RAYS[0]) : 0;
    int ref_rays = DP_PILOT_REF_RAYS, npf = npf_all;
    /* What one pilot pixel traces at most, in camera-plus-occlusion rays per
     * sample (the scout's are fewer than the pilot's). */
    double units = (1.0 + ORD_RAYS_LOW) + (1.0 + ORD_RAYS) + (1.0 + DP_PILOT_REF_RAYS);
    for (int i = 0; i < npf_all; i++)
        units += 1.0 + PF_RAYS[i];
    double allowed = INFINITY, want = curve_pixels(&g);
    dp_render_stats cal = {0};
    if (max_rays > 0) {
        allowed = (double)max_rays / (units * p->spp);
        if (allowed < DP_PILOT_TILE * DP_PILOT_TILE) {
            rc = dp_fail(err, DP_ERR_TOO_LARGE, "spp", "a pilot of %d pixels at %d spp would trace over the limit of "
                         "%llu rays", DP_PILOT_TILE * DP_PILOT_TILE, p->spp, (unsigned long long)max_rays);
            goto done;
        }
    }
    if (planned) {
        /* The scout: a sparse lattice of DP_PILOT_SCOUT_PIXELS at ORD_RAYS, each
         * mode, to price a pixel and size the pilot (one tile alone may be sky). */
        dp_pilot_scout sc = {0};
        g.stride = choose_stride(&g, fmin(DP_PILOT_SCOUT_PIXELS, allowed));
        if ((rc = pilot_alloc(&g, &buf, &ref, &img, err)) != DP_OK ||
            (rc = pilot_render(s, p, &g, DP_MODE_ORDINARY, ORD_RAYS, &img, &st, err)) != DP_OK)
            goto done;
        account(pl, &st);
        cal = st;
        scout_take(&st, &sc.vo, &sc.co);
        if (pl->has_prefiltered && goal->fixed_mode != DP_MODE_ORDINARY) {
            if ((rc = pilot_render(s, p, &g, DP_MODE_PREFILTERED, ORD_RAYS, &img, &st, err)) != DP_OK)
                goto done;
            account(pl, &st);
            scout_take(&st, &sc.vp, &sc.cp);
        }
        dp_pilot_design(pl, p, goal, &sc, &ref_rays, &npf, &want);
        units = (1.0 + ORD_RAYS_LOW) + (1.0 + ORD_RAYS) + (ref_rays > ORD_RAYS ? 1.0 + ref_rays : 0.0);
        double pf_units = 0.0;
        for (int i = 0; i < npf; i++)
            pf_units += 1.0 + PF_RAYS[i];
        /* CPU per pilot pixel: each mode's points at its own scout's price (a
         * prefiltered ray costs 1.1-1.3x an ordinary one on bush-small, 1.5x on
         * the hairball: at ordinary's price a budgeted pilot took 6.5% of the
         * budget in a sanitized build, not its 6%). */
        const double px_cpu = sc.co * units + (sc.cp > 0.0 ? sc.cp : sc.co) * pf_units;
        units += pf_units;
        if (max_rays > 0) /* what is left of the limit after the scout (both modes: at most twice its ordinary) */
            allowed = fmax(DP_PILOT_TILE * DP_PILOT_TILE, ((double)max_rays - 2.0 * (double)(cal.camera_rays +
                           cal.occlusion_rays)) / (units * p->spp));
        if (goal->kind == DP_GOAL_TIME_BUDGET) {
            double left = DP_PILOT_BUDGET_SHARE * goal->budget_cpu_s - pl->cpu_seconds;
            if (px_cpu > 0.0)
                allowed = fmin(allowed, fmax(0.0, left) / px_cpu);
        }
    }
    double scout_s = pl->cpu_seconds;
    g.stride = choose_stride(&g, fmin(want, allowed));
    if ((rc = measure(s, p, &g, ref_rays, npf, pl, &buf, err)) != DP_OK)
        goto done;
    if (planned && npf > 0 && goal->kind != DP_GOAL_TIME_BUDGET && pl->pixels < pl->frame_pixels) {
        /* Where the bias' standard error alone decides the mode, four times
         * the pixels halve it: worth it when the plan it may change saves more
         * than the larger pilot costs. */
        double more = fmin(fmin(curve_pixels(&g), allowed), 4.0 * (double)pl->pixels);
        double cost = (pl->cpu_seconds - scout_s) * more / (double)pl->pixels;
        if (more > 1.5 * (double)pl->pixels && refine_gain(pl, p, goal) > cost) {
            pilot_grid g2 = g;
            g2.stride = choose_stride(&g2, more);
            if (g2.stride < g.stride) {
                g = g2;
                pl->refined_from = pl->pixels;
                if ((rc = measure(s, p, &g, ref_rays, npf, pl, &buf, err)) != DP_OK)
                    goto done;
            }
        }
    }
    if (cal.pixels > pl->pixels)
        poststratify(pl, &cal);
done:
    free(buf);
    return rc;
}
