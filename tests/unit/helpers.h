/* helpers.h - shared test fixtures: scenes from JSON, single rays, renders. */
#ifndef DP_TEST_HELPERS_H
#define DP_TEST_HELPERS_H

#include "core/render/render.h"
#include "core/scene/scene.h"
#include "core/scene/scene_impl.h" /* tests read a scene's inside */
#include "core/accel/trace.h"
#include "core/util/sampling.h"

/* Parses and builds a scene's BVH from JSON (no prefilter: its renders are
 * ordinary whatever the mode); aborts the test process on failure. */
dp_scene *h_scene(const char *json);
/* Parses a scene from JSON and loads its triangles, in the loaded order
 * (s->geom.tris; dp_scene_build frees them once the BVH has its own copy);
 * aborts on failure. */
dp_scene *h_scene_loaded(const char *json);

/* Parses and prepares (BVH and prefilter) a scene from JSON; aborts on failure. */
dp_scene *h_scene_pf(const char *json);
/* Built and prefiltered with the scene's settings, keeping what
 * dp_scene_prepare frees (the BVH2 nodes, the triangles): for tests that check
 * per-node data against the BVH2. Exits on error. */
dp_scene *h_scene_pf_keep(const char *json);

/* The scene's prefiltered traversal settings for a direct call of the
 * tracers, which take lambda as given: a scene's "auto" (the default,
 * resolved per render by dp_render) becomes 1. */
pf_traverse_params h_traverse(const dp_scene *s);

/* Parses a scene expecting failure; returns the error (scene freed if it loaded). */
dp_error h_scene_error(const char *json, const dp_load_opts *opts);

/* Transmittance of one occlusion ray from o toward o + d*tmax. */
float h_transmit(const dp_scene *s, dp_vec3 o, dp_vec3 d, float tmax);

/* Renders p into a new malloc'ed buffer (w*h floats of the window); aborts on error. */
float *h_render(const dp_scene *s, const dp_render_params *p, dp_render_stats *st);

/* Path of a file under tests/data (from $DAPPLE_TESTDATA, else "tests/data"). */
const char *h_data(const char *rel);

/* Writes text to a new temporary file with the given suffix; returns its path (static buffer rotation). */
const char *h_tmpfile(const char *suffix, const char *text);

/* The procedural tree of `leaves` leaves over a ground plane, lit by a rect
 * light, seen from above; extra: more members of the scene object (",\"prefilter\":{...}"). */
#define H_TREE_WITH(leaves, extra)                                                                         \
    "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":" #leaves ",\"seed\":7},"                           \
    "{\"procedural\":\"ground\",\"size\":20}],"                                                             \
    "\"lights\":[{\"type\":\"rect\",\"corner\":[-3,9,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"                    \
    "\"camera\":{\"eye\":[1.5,9,1.5],\"look_at\":[1.5,0,0.5],\"up\":[0,0,-1],\"fov_deg\":40},"              \
    "\"effects\":[\"shadow\",\"ao\"],\"ao\":{\"distance\":2}" extra "}"
#define H_TREE(leaves) H_TREE_WITH(leaves, "")

/* A line of unit direction d through a uniform point of the square of side
 * `side` centred on c in the plane normal to d, starting `back` before that
 * plane (two draws from r); its interval across the box lo..hi in *t0, *t1.
 * Returns whether it crosses the box: lines of one direction spread uniformly
 * across the box's outline, as the chord-rule tests need. */
int h_line_across_box(dp_rng *r, dp_vec3 c, dp_vec3 d, float side, float back, const float lo[3], const float hi[3],
                      dp_ray *ray, float *t0, float *t1);

/* Mean of a[i] - b[i], and of |a[i] - b[i]|, over n values. */
double h_mean_diff(const float *a, const float *b, int n);
double h_mean_abs_diff(const float *a, const float *b, int n);

#endif
