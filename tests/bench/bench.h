/* bench.h - the in-process benchmark behind `make bench` (dapple_bench).
 *
 * One process loads a scene once and renders it side by side: ours in ordinary
 * mode, ours prefiltered (each basis), and Embree 3 tracing the same camera and
 * occlusion rays through a copy of core/render/render.c's visibility integrator
 * (bh_render). Results are JSON lines; `dapple_bench report` turns them into
 * Markdown tables, a JSON summary and gnuplot plots. Bench-only: nothing in
 * core/ or in `make test` depends on this code, Embree or gnuplot. */
#ifndef DP_BENCH_H
#define DP_BENCH_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "core/render/render.h"
#include "core/scene/scene.h"
#include "core/scene/scene_impl.h" /* tests read a scene's inside */

#define BH_MAX_LIST 32   /* entries in a comma-separated list argument */
#define BH_PATH 1024

/* A ray tracer the integrator can drive: ours (ordinary or prefiltered) or Embree. */
typedef struct bh_tracer {
    const char *name;
    void *ctx;
    /* Nearest hit, every triangle opaque: returns 1 and fills *hit, or 0 on a miss. */
    int (*nearest)(void *ctx, const dp_ray *ray, dp_hit *hit);
    /* Transmittance along the ray; `key` seeds prefiltered blending (ignored otherwise). */
    float (*transmittance)(void *ctx, const dp_ray *ray, uint64_t key);
    /* Optional (batch > 1): up to `batch` ordinary rays at once, T[i] for rays[i]. A
     * camera sample's occlusion rays go in batches of that many, in order. */
    int batch;
    void (*transmittance_n)(void *ctx, const dp_ray *rays, int n, float *T);
} bh_tracer;

typedef struct bh_stats {
    double seconds;     /* wall clock */
    double cpu_seconds; /* CPU time of the whole process over the render (all threads) */
    uint64_t camera_rays, occlusion_rays;
} bh_stats;

/* Context of our own tracers: the scene, and traversal parameters when prefiltered. */
typedef struct bh_ours {
    const dp_scene *s;
    const dp_prefilter *pf; /* NULL: ordinary traversal */
    pf_traverse_params tp;
} bh_ours;

/* harness.c */

/* Fills *tr with our tracer over o (ordinary when o->pf is NULL: then two
 * rays at once, as dp_render traces them, dp_trace_transmittance2). */
void bh_ours_tracer(bh_ours *o, bh_tracer *tr);

/* Renders p's visibility image (p->output must be visibility, whole image) with
 * tracer tr, exactly as dp_render does, except that light and hemisphere
 * samples are keyed by light_seed instead of p->seed (camera samples stay keyed
 * by p->seed): with light_seed == p->seed and our tracer, the image is
 * bit-identical to dp_render's. Returns DP_OK or a validation error. */
dp_status bh_render(const dp_scene *s, const dp_render_params *p, uint64_t light_seed, const bh_tracer *tr,
                    float *pixels, bh_stats *st, dp_error *err);

/* frac[pixel]: the share of the pixel's camera samples (p's camera, size, spp
 * and seed: bh_render's camera rays) that hit scene s, whose BVH is built. The
 * sweep's aggregate pixels: where camera rays meet the aggregate itself. */
void bh_camera_coverage(const dp_scene *s, const dp_render_params *p, float *frac);

/* split.c: where the error is. BH_SPLIT_AGGREGATE: every camera sample of the
 * pixel meets the aggregate itself (the scene without its "ground" entries);
 * BH_SPLIT_EDGE: some do (its silhouette); BH_SPLIT_REST: none (the ground,
 * the sky). */
enum { BH_SPLIT_REST, BH_SPLIT_EDGE, BH_SPLIT_AGGREGATE, BH_SPLIT_CLASSES };

/* Classes the pixels of p's image (its camera, size, spp and seed; p->threads
 * build the copy) into agg[] for the scene text (len bytes) of the file at
 * path, with each class's count. Returns 1, 0 for a scene without a ground
 * (nothing to split), -1 on an error (said on stderr). */
int bh_aggregate_pixels(const dp_render_params *p, const char *text, size_t len, const char *path, unsigned char *agg,
                        long count[BH_SPLIT_CLASSES]);

/* The mean squared error of px against ref over the n pixels whose agg[i] is
 * `which`, less the reference's own variance there (var[i]); NAN for none. */
double bh_region_mse(const float *px, const float *ref, const float *var, const unsigned char *agg, int which,
                     size_t n);

/* Image differences of test against ref over n pixels. */
typedef struct bh_diff {
    double rmse, bias, mae, max;
} bh_diff;

/* Computes RMSE, bias (mean of test - ref), MAE and max |test - ref|. */
bh_diff bh_compare(const float *test, const float *ref, size_t n);

/* Parses "1,4,9" into out[] (at most BH_MAX_LIST positive ints). Returns the count, or -1 if malformed. */
int bh_parse_ints(const char *s, int *out);

/* Splits "a,b,c" into out[] (pointers into buf, which is overwritten). Returns the count, or -1 if there are
 * more than max items. */
int bh_split(char *buf, char **out, int max);

/* Writes s as a JSON string literal (with quotes) to f. */
void bh_json_str(FILE *f, const char *s);

/* CPU seconds this process has used (all threads), from CLOCK_PROCESS_CPUTIME_ID. */
double bh_cpu_seconds(void);

/* Resident set size of this process in bytes (from /proc/self/statm), or 0. */
size_t bh_rss_bytes(void);

/* embree_peer.c: Embree 3 over the same triangles (stubs when built without it). */

typedef struct bh_embree bh_embree;

/* Nonzero when this binary was built with Embree. */
int bh_embree_available(void);

/* Embree's version string, or "unavailable". */
const char *bh_embree_version(void);

/* Builds an Embree scene over bvh->tris in their order (primID == our triangle
 * index, so a ray's `skip` means the same triangle) with `threads` threads;
 * robust: with RTC_SCENE_FLAG_ROBUST (robust traversal, no optimizations that
 * reduce arithmetic accuracy: the nearest Embree comes to the exactness ours
 * keeps), else its default. Returns NULL with why filled if Embree is unavailable or fails.
 * Fills the commit (BVH build) seconds and the bytes Embree allocated
 * (buffers and BVH). */
bh_embree *bh_embree_new(const dp_bvh *bvh, int threads, int robust, double *build_seconds, size_t *bytes,
                         char *why, size_t whylen);

/* Fills *tr with Embree's tracer: rtcIntersect1 for camera rays; rtcOccluded1
 * with a filter that multiplies transmittance and rejects every hit, counting
 * each triangle once per ray, for occlusion rays. */
void bh_embree_tracer(bh_embree *e, bh_tracer *tr);

/* Embree's packet queries (rtcOccluded4 or rtcOccluded8, width 4 or 8): a
 * camera sample's occlusion rays in packets of that many, with the same filter. */
void bh_embree_packet_tracer(bh_embree *e, int width, bh_tracer *tr);

/* Occlusion hits Embree reported more than once for one ray (spatial splits), so far. */
uint64_t bh_embree_duplicates(const bh_embree *e);

/* Releases the Embree scene and device; NULL is allowed. */
void bh_embree_free(bh_embree *e);

/* Entry points of the subcommands (sweep.c, scale.c, latency.c, planner.c, report.c). Each returns a process
 * exit status. */
int bh_cmd_sweep(int argc, char **argv);
int bh_cmd_planner(int argc, char **argv);
int bh_cmd_scale(int argc, char **argv);
int bh_cmd_latency(int argc, char **argv);
int bh_cmd_report(int argc, char **argv);

#endif
