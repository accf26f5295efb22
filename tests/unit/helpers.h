/* helpers.h - shared test fixtures: scenes from JSON, single rays, renders. */
#ifndef DP_TEST_HELPERS_H
#define DP_TEST_HELPERS_H

#include "core/render/render.h"
#include "core/scene/scene.h"
#include "core/scene/scene_impl.h" /* tests read a scene's inside */
#include "core/accel/trace.h"

/* Parses and builds a scene's BVH from JSON (no prefilter: its renders are
 * ordinary whatever the mode); aborts the test process on failure. */
dp_scene *h_scene(const char *json);

/* Parses and prepares (BVH and prefilter) a scene from JSON; aborts on failure. */
dp_scene *h_scene_pf(const char *json);
/* Built and prefiltered with the scene's settings, keeping what
 * dp_scene_prepare frees (the BVH2 nodes, the triangles): for tests that check
 * per-node data against the BVH2. Exits on error. */
dp_scene *h_scene_pf_keep(const char *json);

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

#endif
