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

dp_status dp_lambda_calibrate(const dp_scene *s, int effect, int threads, pf_lambda_cal *out, dp_error *err)
{
    memset(out, 0, sizeof *out);
    double t0 = dp_now_seconds();
    const size_t n = (size_t)PF_LAMBDA_CAL_W * PF_LAMBDA_CAL_H;
    float *img = malloc(PF_LAMBDA_NCAND * 2 * n * sizeof *img);
    if (!img)
        return dp_fail(err, DP_ERR_NOMEM, "prefilter.lambda", "out of memory for the lambda calibration");
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = effect;
    p.mode = DP_MODE_PREFILTERED;
    p.width = PF_LAMBDA_CAL_W;
    p.height = PF_LAMBDA_CAL_H;
    p.spp = PF_LAMBDA_CAL_SPP;
    p.rays = PF_LAMBDA_CAL_RAYS;
    p.threads = threads;
    p.tile_size = 8;
    dp_status st = DP_OK;
    for (int k = 0; k < PF_LAMBDA_NCAND; k++) {
        out->lambda[k] = pf_lambda_candidates[k];
        out->shift[k] = NAN; /* until measured: a candidate not rendered is never chosen */
    }
    for (int k = 0; k < PF_LAMBDA_NCAND && st == DP_OK; k++) {
        p.traverse.lambda = pf_lambda_candidates[k];
        double work = 0.0, rays = 0.0;
        for (int j = 0; j < 2 && st == DP_OK; j++) {
            dp_render_stats rs;
            p.light_seed = CAL_LIGHT_SEED + (uint64_t)j;
            st = dp_render(s, &p, img + (2 * (size_t)k + (size_t)j) * n, &rs, err);
            work += (double)rs.occlusion_node_visits + 0.5 * (double)rs.occlusion_tri_tests +
                    3.0 * (double)rs.terminated_at_nodes;
            rays += (double)rs.occlusion_rays;
        }
        if (st != DP_OK)
            break;
        out->cost[k] = rays > 0.0 ? work / rays : 0.0;
        const float *a1 = img, *a2 = img + n, *x1 = img + 2 * (size_t)k * n, *x2 = x1 + n;
        double v = 0.0, m = 0.0, d = 0.0;
        for (size_t i = 0; i < n; i++) {
            const double e1 = (double)x1[i] - a1[i], e2 = (double)x2[i] - a2[i];
            v += ((double)x1[i] - x2[i]) * ((double)x1[i] - x2[i]) / 2.0;
            m += (e1 + e2) / 2.0;
            d += e1 * e2;
        }
        out->noise2[k] = v / (double)n;
        out->shift[k] = m / (double)n;
        out->sys2[k] = d > 0.0 ? d / (double)n : 0.0;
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
    return best > 0 && best_e <= PF_LAMBDA_GAIN * base ? best : 0;
}

float dp_lambda_choose(const pf_lambda_cal *cal, int spp, int rays)
{
    const int k = dp_lambda_choice(cal, spp, rays);
    return k > 0 ? cal->lambda[k] : 1.0f;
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
    return k > 0 ? cal.lambda[k] : 1.0f;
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
        dp_plan plan;
        dp_render_plan(s, &p, &plan);
        if (!plan.prefiltered || p.traverse.lambda != PF_LAMBDA_AUTO)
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
