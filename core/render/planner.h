/* planner.h - accuracy- and time-targeted renders: a pilot on a sparse subset
 * of the frame measures, per mode, the noise, the prefiltered bias and the CPU
 * cost per pixel at a few ray counts; a model built from those points,
 *     error^2(mode, N) = bias^2(mode, N) + c(mode, N) / N,   cost = cpu(mode, N) x pixels,
 * picks the mode and ray count that reach a target RMSE at least cost, the least
 * error within a CPU budget, or (mode auto) the better mode at the time of the
 * rays asked.
 *
 * Error here is the RMSE of the image against its expectation in ordinary mode
 * (the high-ray ordinary render of the same camera samples): noise from the
 * halves of each pixel's rays (dp_render_estimated_rmse), bias from a
 * high-ray ordinary render of the pilot's pixels. The pilot renders on the same
 * per-pixel random streams as the full render (render.c), so its pixels are the
 * full render's pixels at the same settings. */
#ifndef DP_PLANNER_H
#define DP_PLANNER_H

#include "core/render/render.h"

#define DP_PILOT_MAX_POINTS 8
#define DP_PILOT_TILE 2            /* the pilot's tile side: small tiles on a lattice spread the pilot over the frame */
#define DP_PILOT_SCOUT_PIXELS 256  /* a planned render's pilot first measures both modes at 16 rays on this many */
#define DP_PILOT_MIN_PIXELS 256    /* a planned render's pilot never looks at fewer (or the whole frame, or what a
                                    * time budget or the ray limit allows) */
#define DP_PILOT_MAX_PIXELS 4096   /* nor at more */
#define DP_PILOT_RENDER_SHARE 0.10 /* a planned render's pilot aims at this share of its cheapest predicted render */
#define DP_PILOT_CURVE_MIN_PIXELS 1024 /* the accuracy curve's pilot (no goal): frame/32 within this and the max */
#define DP_PILOT_FRACTION 32
#define DP_PILOT_REF_RAYS 128      /* the most rays of the pilot's ordinary reference (the curve's) */
#define DP_PILOT_BIAS_SE_SHARE 0.1 /* the reference's noise adds at most this x E^2 to the bias' standard error */
#define DP_PILOT_PRUNE_RATIO 1.5   /* prefiltered is not piloted when its noise alone costs this x ordinary's */
#define DP_PILOT_PF_MIN_RAYS 4     /* prefiltered's fewest pilot rays (its points: 4, 16, 64) */
#define DP_PLAN_MIN_RAYS 2         /* a planned render's halves need two rays per sample */
#define DP_PILOT_BUDGET_SHARE 0.06 /* a time-budgeted pilot aims at this share of the budget (stated limit: 10%) */

typedef struct dp_pilot_point {
    dp_mode mode;
    int rays;
    double noise2;        /* per-pixel noise variance of the image (from its halves) */
    double bias2;         /* mean squared bias against the ordinary reference plus one standard error, >= 0 */
    double bias2_se;      /* that standard error */
    double cpu_per_pixel; /* CPU seconds per pixel (camera and occlusion rays of every sample) */
} dp_pilot_point;

typedef struct dp_pilot {
    dp_pilot_point pt[DP_PILOT_MAX_POINTS]; /* ordinary points first, then prefiltered, by rays */
    int npt;
    int has_prefiltered;  /* prefiltered mode stops at nodes for this request (else it is ordinary) */
    int ref_rays;
    double ref_noise2;    /* the reference's own noise variance */
    uint64_t pixels;      /* pilot pixels */
    uint64_t frame_pixels;/* pixels of the requested window */
    int stride;           /* every stride-th DP_PILOT_TILE tile of the window */
    double cpu_seconds;   /* the pilot's CPU time, scout included */
    uint64_t rays;        /* camera and occlusion rays it traced, scout included */
    uint64_t refined_from;/* > 0: the points were measured again on more pixels than these (the bias decided) */
    int pf_pruned;        /* prefiltered was not piloted: its noise alone, from the scout, cost too much */
    double scout_vp, scout_cp; /* then its scout: N x noise^2 and CPU seconds per pixel and ray, at 16 rays */
    float lambda;         /* the lambda of every prefiltered point: the request's, or 1 where it asks
                           * prefilter.lambda "auto" (dp_pilot_run), and the render's */
} dp_pilot;

typedef enum dp_goal_kind { DP_GOAL_NONE = 0, DP_GOAL_TARGET_RMSE, DP_GOAL_TIME_BUDGET, DP_GOAL_AUTO_MODE } dp_goal_kind;

typedef struct dp_goal {
    dp_goal_kind kind;
    double target_rmse;    /* DP_GOAL_TARGET_RMSE: > 0 */
    double budget_cpu_s;   /* DP_GOAL_TIME_BUDGET: CPU seconds for pilot and render together */
    int fixed_mode;        /* -1: the planner picks the mode; else the dp_mode asked */
    uint64_t max_total_rays; /* camera + occlusion rays a render may trace (0: DP_MAX_TOTAL_RAYS) */
} dp_goal;

typedef struct dp_autoplan {
    dp_goal_kind goal;
    dp_mode mode;
    int rays;
    double predicted_rmse;
    double predicted_cpu_s;  /* the render's, pilot not included */
    double pilot_cpu_s;
    uint64_t pilot_pixels;
    /* The runner-up: the other mode's best plan for the same goal (rays 0: none). */
    dp_mode other_mode;
    int other_rays;
    double other_rmse, other_cpu_s;
    float lambda;            /* the pilot's lambda (dp_pilot): the render's, so that it is the one planned */
    char why[256];           /* why this plan won, header-safe */
} dp_autoplan;

/* Runs the pilot for request p (its window, spp, seed, effect, camera, cancel
 * and deadline) on s. With a goal (not NULL, not DP_GOAL_NONE) it is sized for
 * the render it plans: a scout of both modes at 16 rays on
 * DP_PILOT_SCOUT_PIXELS, then the points and the reference that goal needs
 * on about DP_PILOT_RENDER_SHARE of the cheaper mode's predicted render (a
 * time budget: at most DP_PILOT_BUDGET_SHARE of it). Without one (the
 * accuracy curve) every point, a DP_PILOT_REF_RAYS reference, frame/32
 * pixels. max_rays > 0 limits the rays it traces (fewer pixels;
 * DP_ERR_TOO_LARGE naming spp if not even one tile fits).
 * Returns DP_OK, DP_ERR_CANCELLED, DP_ERR_NOMEM, or a validation error. */
dp_status dp_pilot_run(const dp_scene *s, const dp_render_params *p, const dp_goal *goal, uint64_t max_rays,
                       dp_pilot *pilot, dp_error *err);

/* A planned pilot's scout: one point per mode at 16 rays on DP_PILOT_SCOUT_PIXELS. */
typedef struct dp_pilot_scout {
    double vo, co;        /* ordinary: N x noise^2, CPU seconds per pixel and ray (camera ray included) */
    double vp, cp;        /* prefiltered, the same (0: not scouted) */
} dp_pilot_scout;

/* The pilot goal g needs after scout sc (dp_pilot_run's sizing, for tests):
 * the reference's rays, how many of the prefiltered points (4, 16, 64) to
 * measure (0: prefiltered ruled out, pl->pf_pruned set), and the pixels
 * (*want: the most on entry). pl needs frame_pixels and has_prefiltered. */
void dp_pilot_design(dp_pilot *pl, const dp_render_params *p, const dp_goal *g, const dp_pilot_scout *sc,
                     int *ref_rays, int *npf, double *want);

/* A copy of pl whose prefiltered bias^2 is k standard errors lower (k = 1:
 * the mean as measured), clamped at 0 and non-increasing in N again. */
void dp_pilot_shift_bias(const dp_pilot *pl, double k, dp_pilot *out);

/* The model's predicted RMSE and render CPU seconds (pixels of the window) for
 * mode m at n rays per sample. Returns the RMSE; *cpu_s if not NULL. */
double dp_pilot_predict(const dp_pilot *pilot, dp_mode m, int n, double *cpu_s);

/* Chooses the plan for goal g from the pilot (p: the request, spp and window).
 * Returns DP_OK, or DP_ERR_UNPROCESSABLE naming target_rmse (or time_budget_ms)
 * with the smallest reachable error (or time) and its predicted time (or error). */
dp_status dp_plan_choose(const dp_pilot *pilot, const dp_render_params *p, const dp_goal *g, dp_autoplan *out,
                         dp_error *err);

#endif
