/* render.h - the integrators: `shadow` (visibility of one light) and `ao`
 * (cosine-weighted ambient occlusion), on tiles spread over threads.
 *
 * Conventions (API.md): pixel (0,0) is the top-left; a camera sample whose ray
 * misses contributes 1; shadow is the area-uniform mean of transmittance over
 * the light (no cosine, no 1/r^2); ao is the cosine-weighted mean transmittance
 * over the hemisphere of the geometric normal turned toward the viewer, rays cut
 * at ao_distance. The shading point's own triangle never occludes it. */
#ifndef DP_RENDER_H
#define DP_RENDER_H

#include <stdatomic.h>
#include <stdint.h>

#include "core/util/dp_error.h"
#include "core/scene/scene.h"
#include "core/accel/trace.h"
#include "core/util/parallel.h" /* DP_MAX_THREADS, the limit on threads */

/* Limits of API.md. */
#define DP_MAX_IMAGE_SIDE 16384
#define DP_MAX_SPP 4096
#define DP_MAX_RAYS 4096
#define DP_MAX_TOTAL_RAYS (UINT64_C(1) << 34)

typedef enum dp_mode { DP_MODE_PREFILTERED = 0, DP_MODE_ORDINARY = 1 } dp_mode;
typedef enum dp_output { DP_OUT_VISIBILITY = 0, DP_OUT_SHADED = 1 } dp_output;

typedef struct dp_render_params {
    int effect;        /* DP_SHADOW or DP_AO */
    dp_mode mode;
    int width, height;
    int spp;           /* camera samples per pixel */
    int rays;          /* occlusion rays per camera sample */
    int light;         /* index into the scene's lights */
    dp_camera camera;
    float ao_distance; /* > 0 */
    int tile_x, tile_y, tile_w, tile_h; /* window to render; tile_w == 0: whole image */
    uint64_t seed;
    uint64_t light_seed; /* 0: seed. Else the light and hemisphere samples' streams (and the prefiltered
                          * blending's) are keyed by it, the camera samples still by seed: the same pixels
                          * with independent ray noise (lambda_auto.c's calibration) */
    dp_output output;
    int threads;       /* 0: one */
    int tile_size;     /* scheduling tile side in pixels; 0: 32 */
    pf_traverse_params traverse; /* prefiltered stops: lambda, band, min_height (scene's defaults) */
    int estimate_error; /* render each sample's rays as two interleaved halves (independent patterns) and
                         * report the noise of their mean (dp_render_estimated_rmse) */
    int tile_stride;   /* 0 or 1: every scheduling tile; k > 1: only tiles t with t % k == 0, the
                        * other pixels left as they are (the planner's pilot: a sparse subset of the
                        * frame on the same per-pixel streams as the full render) */
    int tile_packed;   /* pixels (and half_a) hold only the rendered tiles: tile t's tile_size^2 slots at
                        * (t / tile_stride) x tile_size^2, row-major in the tile (an
                        * edge tile's slots outside the window left as they are): a pilot's buffers are
                        * the size of the pilot, not of the frame */
    float *half_a;     /* optional, with estimate_error: receives each pixel's value from its even rays
                        * alone (the window's layout); the odd half is (N full - n_a half_a) / n_b */
    const atomic_int *cancel;  /* optional: nonzero asks the render to stop */
    double deadline;           /* optional (0: none): past this dp_now_seconds() the render stops like a
                                * cancelled one (checked per row: a server's --max-render-seconds) */
    atomic_int *tiles_done;    /* optional: incremented as tiles finish */
} dp_render_params;

/* What a render does, decided from scene and request before any ray is traced
 * ("simulate only what the scene calls for"). */
typedef struct dp_plan {
    int effect;
    int rays_per_sample; /* occlusion rays actually traced per camera sample */
    int any_hit;         /* every triangle opaque: first hit ends an occlusion ray */
    int prefiltered;     /* occlusion rays stop at prefiltered nodes */
    int no_stops;        /* prefilter.lambda "auto" measured no gain from stops at these rays: ordinary rays */
    char light_kind[16]; /* "rect", "sphere", "point", "distant", or "" for ao */
    char notes[384];     /* what was skipped and why, '; '-separated */
} dp_plan;

typedef struct dp_render_stats {
    double render_seconds;
    uint64_t camera_rays;
    uint64_t occlusion_rays;
    uint64_t node_visits;           /* all rays */
    uint64_t tri_tests;             /* all rays */
    uint64_t occlusion_node_visits; /* shadow and AO rays only */
    uint64_t occlusion_tri_tests;
    uint64_t terminated_at_nodes;
    uint64_t occlusion_cone_visits; /* of occlusion_node_visits, those the prefiltered traversal judged
                                     * itself (a stop's size test for every child); the rest cost what an
                                     * ordinary ray's visit costs */
    uint64_t occlusion_stop_candidates; /* folded or packed BVH2 nodes a stop was judged at */
    int tiles;
    double cpu_seconds;             /* CPU time of the rendering threads, summed over tiles */
    uint64_t pixels;                /* pixels rendered */
    /* estimate_error: the sum over pixels of (A - B)^2, A and B the pixel's values
     * from each half of its rays alone, and the halves' ray counts per sample. */
    double half_diff2;
    int half_rays[2];
    float lambda;                   /* the lambda prefiltered rays stopped by (prefilter.lambda "auto":
                                     * the one chosen); 0 for a render that stops at no node */
    float band;                     /* and the blending band (with "auto": the chosen candidate's) */
} dp_render_stats;

/* Fills p with the defaults for scene s: its first effect, prefiltered, 256x256,
 * spp 4, rays 16, light 0, its camera and AO distance, seed 1, visibility. */
void dp_render_defaults(const dp_scene *s, dp_render_params *p);

/* Checks p against the scene and the limits. Returns DP_OK or DP_ERR_INVALID /
 * DP_ERR_TOO_LARGE naming the field. `force` allows an effect the scene does not declare. */
dp_status dp_render_validate(const dp_scene *s, const dp_render_params *p, int force, dp_error *err);

/* Decides the passes for p on s. */
void dp_render_plan(const dp_scene *s, const dp_render_params *p, dp_plan *plan);

/* Number of pixels in the requested window (tile_w x tile_h, or the whole image). */
int dp_render_window(const dp_render_params *p, int *x, int *y, int *w, int *h);

/* Renders the window into pixels (w*h floats, top row first). The scene's BVH must
 * be built. Returns DP_OK, DP_ERR_CANCELLED (pixels incomplete: cancelled, or past
 * p->deadline), or a validation error. */
dp_status dp_render(const dp_scene *s, const dp_render_params *p, float *pixels, dp_render_stats *stats,
                    dp_error *err);

/* The noise (RMSE against the expectation) of an estimate_error render's pixels,
 * from its halves: with n_a + n_b = N rays per sample, the image's mean is
 * (n_a A + n_b B) / N, whose variance is var(A - B) n_a n_b / N^2 (half the RMS
 * difference when n_a = n_b). 0 when nothing was estimated (no halves, or a
 * single unwidened ray: no ray noise at all). */
double dp_render_estimated_rmse(const dp_render_stats *st);

/* Adds b's counts, times and halves into a (renders of disjoint windows of one request). */
void dp_render_stats_add(dp_render_stats *a, const dp_render_stats *b);

#endif
