/* scene.h - a scene: triangles with opacity, lights, camera, declared effects,
 * prefilter settings, and its BVH once built. Loaded from the JSON scene
 * description of API.md. */
#ifndef DP_SCENE_H
#define DP_SCENE_H

#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#include <cjson/cJSON.h>

#include "core/prefilter/prefilter.h"
#include "core/util/dp_error.h"
#include "core/util/vec.h"

#define DP_MAX_LIGHTS 64

typedef enum dp_light_type { DP_LIGHT_RECT, DP_LIGHT_SPHERE, DP_LIGHT_POINT, DP_LIGHT_DISTANT } dp_light_type;

typedef struct dp_light {
    dp_light_type type;
    dp_vec3 p;      /* rect: corner; sphere: centre; point: position */
    dp_vec3 u, v;   /* rect edges */
    float radius;   /* sphere */
    dp_vec3 dir;    /* distant: unit direction the light travels */
    float angle_deg;/* distant: apparent diameter; 0 is a hard shadow */
} dp_light;

typedef struct dp_camera {
    dp_vec3 eye, look_at, up;
    float fov_deg; /* vertical field of view */
} dp_camera;

enum { DP_EFFECT_SHADOW = 1, DP_EFFECT_AO = 2 };
typedef enum dp_effect { DP_SHADOW = 0, DP_AO = 1 } dp_effect;

typedef struct dp_prefilter_params {
    char basis[8];    /* "cube3", "sh6", "dc" */
    char classify[16];/* "auto", "translucent", "opaque" */
    pf_build_params build;       /* the same, parsed, plus method, h_c and samples */
    pf_traverse_params traverse; /* defaults for renders: lambda, band, min_height */
} dp_prefilter_params;

/* What preparing the scene (BVH build and prefilter) measured. */
typedef struct dp_prepare_info {
    double build_seconds;
    double prefilter_seconds;
    uint32_t translucent_nodes;
    uint32_t opaque_nodes;
    uint32_t measured_nodes; /* measured by rays rather than estimated or composed (0 from a file) */
} dp_prepare_info;

/* A scene: an opaque handle, reference counted. It is created with one
 * reference (dp_scene_parse, dp_scene_load_file, dp_scenefile_read); whoever
 * shares it takes another with dp_scene_retain and gives it back with
 * dp_scene_release. Once prepared it is immutable, so holders on many threads
 * may read and render it at once. Its inside (scene_impl.h) is core's own. */
typedef struct dp_scene dp_scene;

typedef struct dp_load_opts {
    const char *base_dir;  /* mesh paths are relative to this ("" or NULL: cwd) */
    int confine;           /* reject absolute paths, ".." and symlinks leaving base_dir */
    uint32_t max_triangles;/* 0: DP_MAX_TRIANGLES */
} dp_load_opts;

/* Parses a scene description (JSON text of `len` bytes) and loads its geometry.
 * Returns a new scene (without BVH) or NULL with err filled: DP_ERR_INVALID names
 * the field; DP_ERR_UNPROCESSABLE for a scene with no usable triangles. */
dp_scene *dp_scene_parse(const char *json, size_t len, const dp_load_opts *opts, dp_error *err);

/* Parses the parts of a scene description other than geometry (lights, camera,
 * effects, ao, prefilter) into s, whose bounds must be set (camera and AO
 * defaults derive from them). Returns DP_OK or DP_ERR_INVALID/UNPROCESSABLE. */
dp_status dp_scene_parse_meta(const cJSON *root, dp_scene *s, dp_error *err);

/* Reads and parses a scene file; mesh paths are relative to the file's folder. */
dp_scene *dp_scene_load_file(const char *path, dp_error *err);

/* Parses scene text (len bytes) as if it were the file at path: mesh paths
 * relative to path's folder, as dp_scene_load_file reads them. */
dp_scene *dp_scene_parse_as_file(const char *json, size_t len, const char *path, dp_error *err);

/* Builds the scene's BVH with `threads` threads. Returns DP_OK or DP_ERR_NOMEM. */
dp_status dp_scene_build(dp_scene *s, int threads, dp_error *err);

/* Makes a parsed scene renderable: builds the BVH and prefilters it (node
 * opacities), filling s->info, then frees what renders never read (the loaded
 * triangles, the BVH2 nodes). `cancel` (optional) stops it early with
 * DP_ERR_CANCELLED. Returns DP_OK, DP_ERR_NOMEM, DP_ERR_CANCELLED, or
 * DP_ERR_INVALID for a scene prepared already (once is all it takes). */
dp_status dp_scene_prepare(dp_scene *s, int threads, const atomic_int *cancel, dp_error *err);

/* Resident bytes of the scene: triangles, BVH, node opacities. */
size_t dp_scene_bytes(const dp_scene *s);

/* Takes another reference to s. Returns s. */
dp_scene *dp_scene_retain(dp_scene *s);

/* Gives back one reference; the last frees the scene and everything it owns.
 * NULL is allowed. */
void dp_scene_release(dp_scene *s);

/* Gives back the caller's reference, as dp_scene_release (the name that code
 * owning a scene alone uses); NULL is allowed. */
void dp_scene_free(dp_scene *s);

/* ---- handle.c: what api/ and server/ may read of a scene ---- */

/* What a scene holds and what loading and building it measured. */
typedef struct dp_scene_stats {
    uint32_t triangles;       /* as loaded */
    uint32_t degenerate;      /* degenerate triangles dropped while loading */
    uint32_t bvh_nodes, bvh_triangles;
    size_t bvh_bytes;
    double load_seconds, bvh_build_seconds;
    dp_prepare_info prepare;  /* of the last dp_scene_prepare, or as a scene file recorded it */
    uint32_t pf_nodes, pf_translucent_nodes, pf_opaque_nodes; /* of the node opacities held */
    size_t pf_bytes;
    int all_opaque;           /* every triangle opaque: occlusion is any-hit */
    uint32_t alpha_textures;  /* coverage maps held (texture.h) */
    uint32_t textured_triangles; /* triangles reading one (once built) */
    size_t alpha_bytes;
} dp_scene_stats;

/* One alpha texture of a scene, for its summary. */
typedef struct dp_alpha_info {
    const char *source;       /* the file (or embedded image) and channel */
    uint32_t width, height;
    const char *mode;         /* "blend" or "mask" */
    float cutoff;
    const char *wrap;         /* "repeat" or "clamp" */
    double mean_coverage;
} dp_alpha_info;

/* Fills *out with alpha texture i (0 <= i < stats.alpha_textures). Returns 0, or -1 if there is none. */
int dp_scene_alpha_info_get(const dp_scene *s, uint32_t i, dp_alpha_info *out);

/* Fills *out from s. */
void dp_scene_get_stats(const dp_scene *s, dp_scene_stats *out);

/* The scene's name ("" if it has none). */
const char *dp_scene_name(const dp_scene *s);

/* The bounds of the scene's triangles. */
void dp_scene_bounds(const dp_scene *s, dp_vec3 *min, dp_vec3 *max);

/* The default camera (the description's, or one framing the bounds). */
const dp_camera *dp_scene_camera(const dp_scene *s);

/* The lights: their count, and light i (0 <= i < count). */
int dp_scene_light_count(const dp_scene *s);
const dp_light *dp_scene_light(const dp_scene *s, int i);

/* The declared effects in order: their count, and effect i (DP_SHADOW or DP_AO). */
int dp_scene_effect_count(const dp_scene *s);
int dp_scene_effect(const dp_scene *s, int i);

/* The default AO ray length. */
float dp_scene_ao_distance(const dp_scene *s);

/* The prefilter settings: to read, and to change on a scene not yet prepared
 * (a prepared scene's node opacities were built with the settings it has). */
const dp_prefilter_params *dp_scene_prefilter(const dp_scene *s);
dp_prefilter_params *dp_scene_prefilter_settings(dp_scene *s);

/* Parses a camera object over the defaults def (API.md: eye, look_at, up, fov_deg). */
dp_status dp_camera_parse(const cJSON *c, const char *prefix, const dp_camera *def, dp_camera *out, dp_error *err);

/* Parses "shadow"/"ao"; returns -1 otherwise. */
int dp_effect_from_name(const char *name);
const char *dp_effect_name(int effect);

/* Nonzero if the scene declares the effect. */
int dp_scene_has_effect(const dp_scene *s, int effect);

#endif
