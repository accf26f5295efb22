/* scene.h - a scene: triangles with opacity, lights, camera, declared effects,
 * prefilter settings, and its BVH once built. Loaded from the JSON scene
 * description of API.md. */
#ifndef DP_SCENE_H
#define DP_SCENE_H

#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#include <cjson/cJSON.h>

#include "core/accel/bvh.h"
#include "core/prefilter/prefilter.h"
#include "core/util/dp_error.h"
#include "trilist.h"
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
} dp_prepare_info;

typedef struct dp_scene {
    char name[64];
    dp_trilist geom;         /* as loaded; the BVH holds a reordered copy */
    dp_light lights[DP_MAX_LIGHTS];
    int nlights;
    dp_camera camera;
    int effects[2];          /* declared effects in order */
    int neffects;
    float ao_distance;
    dp_prefilter_params prefilter;
    dp_vec3 bmin, bmax;
    dp_bvh bvh;
    dp_prefilter pf;         /* node opacities, once prepared */
    double load_seconds;
    dp_prepare_info info;
} dp_scene;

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

/* Builds the scene's BVH with `threads` threads. Returns DP_OK or DP_ERR_NOMEM. */
dp_status dp_scene_build(dp_scene *s, int threads, dp_error *err);

/* Makes a parsed scene renderable: builds the BVH and prefilters it (node
 * opacities), filling s->info. `cancel` (optional) stops it early with
 * DP_ERR_CANCELLED. Returns DP_OK, DP_ERR_NOMEM or DP_ERR_CANCELLED. */
dp_status dp_scene_prepare(dp_scene *s, int threads, const atomic_int *cancel, dp_error *err);

/* Resident bytes of the scene: triangles, BVH, node opacities. */
size_t dp_scene_bytes(const dp_scene *s);

/* Frees the scene and everything it owns; NULL is allowed. */
void dp_scene_free(dp_scene *s);

/* Parses a camera object over the defaults def (API.md: eye, look_at, up, fov_deg). */
dp_status dp_camera_parse(const cJSON *c, const char *prefix, const dp_camera *def, dp_camera *out, dp_error *err);

/* Parses "shadow"/"ao"; returns -1 otherwise. */
int dp_effect_from_name(const char *name);
const char *dp_effect_name(int effect);

/* Nonzero if the scene declares the effect. */
int dp_scene_has_effect(const dp_scene *s, int effect);

#endif
