/* lambda_auto.h - prefilter.lambda "auto": the stop rule's lambda chosen per
 * scene and effect by measurement.
 *
 * Stopping at larger nodes (lambda < 1) trades noise for a systematic error:
 * on the 2M bush lambda 0.7 renders a lower RMSE in less time, on grass it
 * darkens the image, on tube hair it costs more than it saves (README,
 * "Choosing lambda per scene"). A calibration renders a small image of the
 * scene's own camera at each candidate lambda, twice, on the same camera
 * samples and independent light samples, and so measures without a
 * reference what each candidate changes: its noise, its mean shift and its
 * per-pixel systematic difference from lambda 1 (the part two independent
 * sets of light samples agree on), and its cost per ray. A render then takes
 * the candidate of least predicted error x cost at its own rays:
 *     E(lambda) = (sys2 + noise2 x calibration rays / render rays) x cost,
 * among those whose mean moves less than PF_LAMBDA_SHIFT_MAX, if it beats
 * lambda 1 by PF_LAMBDA_GAIN; else lambda 1. The same two renders without
 * stops (the ordinary traversal: the exact estimator, the ordinary image)
 * then judge whether stopping pays at all: unless the chosen candidate's
 * noise2 x cost is at most PF_LAMBDA_STOP_GAIN x the exact render's, the
 * render stops nowhere (PF_LAMBDA_NO_STOPS, lambda 0), so real assets whose
 * leaves are large for the cone, or whose closed strands end ordinary rays
 * at once, render at ordinary's cost and image. Deterministic: fixed seeds, a cost counted in
 * node visits, tests and stops (pf_lambda_work), not in seconds, and the
 * scene's own camera whatever the request's. */
#ifndef DP_LAMBDA_AUTO_H
#define DP_LAMBDA_AUTO_H

#include "core/render/render.h"

#define PF_LAMBDA_CAL_W 32
#define PF_LAMBDA_CAL_H 24
#define PF_LAMBDA_CAL_SPP 16
#define PF_LAMBDA_CAL_RAYS 4
#define PF_LAMBDA_SHIFT_MAX 0.001 /* a candidate may move the image's mean by at most this */
#define PF_LAMBDA_GAIN 0.95       /* ... and must predict at most this x lambda 1's error x cost */
/* Stopping anywhere must predict at most this x the exact render's noise^2 x
 * cost: the calibration's cones are wider than a render's (coarser pixels, 4
 * rays), so it overstates what stops remove. Its predicted gain against the
 * gain the bench sweep measured at 9 rays (64x48, 25 spp): bush 12 / 11.7,
 * hairball 3.1 / 2.0, stacked cards 3.4 / 1.3, grass 1.16 / 0.79, scopia
 * 1.10 / 0.90 (README, "Where stopping does not pay"). */
#define PF_LAMBDA_STOP_GAIN 0.8

/* The work of a render's occlusion rays in units of an ordinary traversal's
 * node visit, fitted to instruction counts (callgrind, 9 bench scenes at the
 * calibration's size, ordinary and lambda 1, 0.7, 0.5: within 3% of each
 * render's difference from ordinary; README "Choosing lambda per scene"): a
 * visit the prefiltered traversal judges itself (its children's stop tests)
 * 2.45, a triangle test 0.57, a stop 2.75, a folded or packed node judged
 * 1.69; each ray 13 (its light sample, set-up and entry), a prefiltered
 * one 0.56 more. */
#define PF_WORK_VISIT 1.0
#define PF_WORK_CONE 2.45
#define PF_WORK_TEST 0.57
#define PF_WORK_STOP 2.75
#define PF_WORK_CAND 1.69
#define PF_WORK_RAY 13.0
#define PF_WORK_PF_RAY 0.56
double pf_lambda_work(const dp_render_stats *rs);

/* dp_lambda_choice where the exact render beats every candidate: no stops. */
#define PF_LAMBDA_NO_STOPS (-1)

/* The candidates, lambda 1 first. */
extern const float pf_lambda_candidates[PF_LAMBDA_NCAND];

/* Where "auto" chooses a lambda below 1, its render blends over this times
 * the band (prefilter.band): on the bush and the hairball, lambda 0.7 with
 * band 0.25 rendered 12-17% less error^2 x time than with 0.5, on two camera
 * seeds each, and the stacked cards 15% less (README, "Choosing lambda per
 * scene"). The calibration cannot judge the band itself: it measures each
 * candidate's difference from lambda 1 at the full band, and a narrower band
 * differs more from that even where it is nearer the truth (given the band as
 * candidates, it kept 0.5 on every bench scene). */
#define PF_LAMBDA_AUTO_BAND 0.5f

/* Measures effect's calibration on prepared scene s with `threads` threads.
 * Returns DP_OK, or the render's error (out->valid stays 0). */
dp_status dp_lambda_calibrate(const dp_scene *s, int effect, int threads, pf_lambda_cal *out, dp_error *err);

/* The candidate a render of spp x rays samples takes by cal: its index (0,
 * lambda 1, when cal is not valid; PF_LAMBDA_NO_STOPS), and its lambda (0
 * for no stops). */
int dp_lambda_choice(const pf_lambda_cal *cal, int spp, int rays);
float dp_lambda_choose(const pf_lambda_cal *cal, int spp, int rays);

/* The lambda of render p on s (its traverse.lambda PF_LAMBDA_AUTO): the
 * effect's calibration, measured at the first such render and kept in the
 * scene (under its lambda_lock), then dp_lambda_choice; *band (if not NULL)
 * gets p's band, times PF_LAMBDA_AUTO_BAND below lambda 1; 0 where stopping
 * does not pay (PF_LAMBDA_NO_STOPS: dp_render_plan then traces ordinary rays).
 * 1 (and p's band) if the calibration failed (out of memory); a failed one is
 * not run again. */
float dp_lambda_auto(const dp_scene *s, const dp_render_params *p, float *band);

/* 0 where render p (traverse.lambda "auto") is known to stop nowhere: its
 * effect's calibration is measured and chooses PF_LAMBDA_NO_STOPS; else 1.
 * Never calibrates (dp_render_plan asks it; dp_render calibrates). */
int dp_lambda_auto_stops(const dp_scene *s, const dp_render_params *p);

/* Calibrates, with `threads` threads, every effect s declares whose
 * prefiltered renders take lambda "auto" (the default), as the first such
 * render would; already measured ones are not measured again. A server calls
 * it while it prepares a scene, so that no render waits for a calibration.
 * Returns how many effects it calibrated now. */
int dp_lambda_auto_prepare(const dp_scene *s, int threads);

/* The effect's calibration once measured (*out zeroed otherwise). */
void dp_lambda_calibration(const dp_scene *s, int effect, pf_lambda_cal *out);

#endif
