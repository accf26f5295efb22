/* lambda_auto.c - prefilter.lambda "auto" (lambda_auto.h): the calibration
 * renders, the choice, and the per-scene cache of calibrations. */
#include "lambda_auto.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/scene/scene_impl.h"
#include "core/util/clock.h"

const float pf_lambda_candidates[PF_LAMBDA_NCAND] = {1.0f, 0.7f, 0.5f};

/* Two light-sample streams of the calibration (any two fixed keys). */
#define CAL_LIGHT_SEED 0x6c616d6264610000ull

double pf_lambda_work(const dp_render_stats *rs)
{
    const double cone = (double)rs->occlusion_cone_visits, rays = (double)rs->occlusion_rays;
    return PF_WORK_VISIT * ((double)rs->occlusion_node_visits - cone) + PF_WORK_CONE * cone +
           PF_WORK_TEST * (double)rs->occlusion_tri_tests + PF_WORK_STOP * (double)rs->terminated_at_nodes +
           PF_WORK_CAND * (double)rs->occlusion_stop_candidates + PF_WORK_RAY * rays +
           (rs->lambda > 0.0f ? PF_WORK_PF_RAY * rays : 0.0);
}

/* Renders the calibration image twice (light seeds 0 and 1) into x and x + n;
 * *cost: the work per occlusion ray of both. */
static dp_status cal_pair(const dp_scene *s, dp_render_params *p, float *x, size_t n, double *cost, dp_error *err)
{
    double work = 0.0, rays = 0.0;
    for (int j = 0; j < 2; j++) {
        dp_render_stats rs;
        p->light_seed = CAL_LIGHT_SEED + (uint64_t)j;
        dp_status st = dp_render(s, p, x + (size_t)j * n, &rs, err);
        if (st != DP_OK)
            return st;
        work += pf_lambda_work(&rs);
        rays += (double)rs.occlusion_rays;
    }
    *cost = rays > 0.0 ? work / rays : 0.0;
    return DP_OK;
}

/* The mean over n pixels of (x1 - x2)^2 / 2, x2 n after x1: the noise
 * variance of one image of the pair. */
static double pair_noise2(const float *x1, size_t n)
{
    double v = 0.0;
    for (size_t i = 0; i < n; i++)
        v += ((double)x1[i] - x1[n + i]) * ((double)x1[i] - x1[n + i]) / 2.0;
    return v / (double)n;
}

/* The mean over n pixels of (x1 - a1)(x2 - a2), x2 and a2 n after x1 and a1:
 * the square of x's systematic difference from a, the part of it two
 * independent sets of light samples agree on (clamped at 0). */
static double sys_diff2(const float *x1, const float *a1, size_t n)
{
    double d = 0.0;
    for (size_t i = 0; i < n; i++)
        d += ((double)x1[i] - a1[i]) * ((double)x1[n + i] - a1[n + i]);
    return d > 0.0 ? d / (double)n : 0.0;
}

dp_status dp_lambda_calibrate(const dp_scene *s, int effect, int threads, pf_lambda_cal *out, dp_error *err)
{
    memset(out, 0, sizeof *out);
    double t0 = dp_now_seconds();
    const size_t n = (size_t)PF_LAMBDA_CAL_W * PF_LAMBDA_CAL_H;
    float *img = malloc((PF_LAMBDA_NCAND + 1) * 2 * n * sizeof *img);
    if (!img)
        return dp_fail(err, DP_ERR_NOMEM, "prefilter.lambda", "out of memory for the lambda calibration");
    float *exact = img + PF_LAMBDA_NCAND * 2 * n;
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = effect;
    p.width = PF_LAMBDA_CAL_W;
    p.height = PF_LAMBDA_CAL_H;
    p.spp = PF_LAMBDA_CAL_SPP;
    p.rays = PF_LAMBDA_CAL_RAYS;
    p.threads = threads;
    p.tile_size = 8;
    for (int k = 0; k < PF_LAMBDA_NCAND; k++) {
        out->lambda[k] = pf_lambda_candidates[k];
        out->shift[k] = NAN; /* until measured: a candidate not rendered is never chosen */
    }
    /* The exact render (ordinary traversal: no stops) on the same samples. */
    p.mode = DP_MODE_ORDINARY;
    dp_status st = cal_pair(s, &p, exact, n, &out->exact_cost, err);
    if (st == DP_OK)
        out->exact_noise2 = pair_noise2(exact, n);
    p.mode = DP_MODE_PREFILTERED;
    for (int k = 0; k < PF_LAMBDA_NCAND && st == DP_OK; k++) {
        p.traverse.lambda = pf_lambda_candidates[k];
        float *x = img + 2 * (size_t)k * n;
        if ((st = cal_pair(s, &p, x, n, &out->cost[k], err)) != DP_OK)
            break;
        double m = 0.0;
        for (size_t i = 0; i < n; i++)
            m += ((double)x[i] - img[i] + (double)x[n + i] - img[n + i]) / 2.0;
        out->noise2[k] = pair_noise2(x, n);
        out->shift[k] = m / (double)n;
        out->sys2[k] = sys_diff2(x, img, n);
        /* Stopping higher moves the mean further (on every bench scene): past
         * the limit here, every smaller candidate is past it too, so they are
         * not rendered (their shift stays NaN). */
        if (k > 0 && !(fabs(out->shift[k]) <= PF_LAMBDA_SHIFT_MAX))
            break;
    }
    if (st == DP_OK) {
        out->spp = PF_LAMBDA_CAL_SPP;
        out->rays = PF_LAMBDA_CAL_RAYS;
        out->valid = 1;
    }
    out->seconds = dp_now_seconds() - t0;
    free(img);
    return st;
}

int dp_lambda_choice(const pf_lambda_cal *cal, int spp, int rays)
{
    if (!cal->valid || spp < 1 || rays < 1)
        return 0;
    /* light noise goes as 1 / (camera samples x rays); the systematic part does not */
    const double scale = (double)cal->spp * cal->rays / ((double)spp * rays);
    const double base = cal->noise2[0] * scale * cal->cost[0];
    int best = 0;
    double best_e = base;
    for (int k = 1; k < PF_LAMBDA_NCAND; k++) {
        if (!(fabs(cal->shift[k]) <= PF_LAMBDA_SHIFT_MAX))
            continue;
        const double e = (cal->sys2[k] + cal->noise2[k] * scale) * cal->cost[k];
        if (e < best_e) {
            best = k;
            best_e = e;
        }
    }
    if (!(best > 0 && best_e <= PF_LAMBDA_GAIN * base))
        best = 0;
    /* Stopping must pay against the exact render, with PF_LAMBDA_STOP_GAIN's
     * margin (strictly: with no noise to remove, no stops): noise x cost,
     * which scale alike with the rays, plus what the candidate adds to
     * lambda 1's systematic error (0 at lambda 1). */
    if (cal->exact_cost > 0.0 && !((cal->sys2[best] + cal->noise2[best] * scale) * cal->cost[best] <
                                   PF_LAMBDA_STOP_GAIN * cal->exact_noise2 * scale * cal->exact_cost))
        return PF_LAMBDA_NO_STOPS;
    return best;
}

float dp_lambda_choose(const pf_lambda_cal *cal, int spp, int rays)
{
    const int k = dp_lambda_choice(cal, spp, rays);
    return k == PF_LAMBDA_NO_STOPS ? 0.0f : cal->lambda[k];
}

float dp_lambda_auto(const dp_scene *s, const dp_render_params *p, float *band)
{
    const int e = p->effect == DP_SHADOW ? 1 : 0;
    /* The calibrations are the one part of a scene a render writes: a cache,
     * filled once under the scene's lock (the calibration's own renders name
     * their lambda, so they do not come back here). */
    dp_scene *w = (dp_scene *)s;
    pthread_mutex_lock(&w->lambda_lock);
    if (!w->lambda_cal[e].tried) {
        dp_error err;
        pf_lambda_cal cal;
        (void)dp_lambda_calibrate(s, p->effect, p->threads, &cal, &err); /* on failure valid stays 0: lambda 1 */
        cal.tried = 1;
        w->lambda_cal[e] = cal;
    }
    const pf_lambda_cal cal = w->lambda_cal[e];
    pthread_mutex_unlock(&w->lambda_lock);
    const int k = dp_lambda_choice(&cal, p->spp, p->rays);
    if (band)
        *band = k > 0 ? p->traverse.band * PF_LAMBDA_AUTO_BAND : p->traverse.band;
    return k == PF_LAMBDA_NO_STOPS ? 0.0f : cal.lambda[k];
}

int dp_lambda_auto_stops(const dp_scene *s, const dp_render_params *p)
{
    pf_lambda_cal cal;
    dp_lambda_calibration(s, p->effect, &cal);
    return !cal.tried || dp_lambda_choice(&cal, p->spp, p->rays) != PF_LAMBDA_NO_STOPS;
}

int dp_lambda_auto_prepare(const dp_scene *s, int threads)
{
    int n = 0;
    for (int i = 0; i < dp_scene_effect_count(s); i++) {
        dp_render_params p;
        dp_render_defaults(s, &p);
        p.effect = dp_scene_effect(s, i);
        p.mode = DP_MODE_PREFILTERED;
        p.threads = threads;
        if (p.traverse.lambda != PF_LAMBDA_AUTO)
            continue;
        /* whether its rays could stop at all (the plan at "auto" would calibrate) */
        p.traverse.lambda = 1.0f;
        dp_plan plan;
        dp_render_plan(s, &p, &plan);
        p.traverse.lambda = PF_LAMBDA_AUTO;
        if (!plan.prefiltered)
            continue;
        pf_lambda_cal cal;
        dp_lambda_calibration(s, p.effect, &cal);
        if (cal.tried)
            continue;
        dp_lambda_auto(s, &p, NULL);
        n++;
    }
    return n;
}

void dp_lambda_calibration(const dp_scene *s, int effect, pf_lambda_cal *out)
{
    dp_scene *w = (dp_scene *)s;
    pthread_mutex_lock(&w->lambda_lock);
    *out = w->lambda_cal[effect == DP_SHADOW ? 1 : 0];
    pthread_mutex_unlock(&w->lambda_lock);
}
