/* scene_impl.h - the inside of a dp_scene, for core and core's own tests:
 * api/ and server/ hold the opaque handle of core/dapple.h and read a scene
 * through the accessors of scene.h. */
#ifndef DP_SCENE_IMPL_H
#define DP_SCENE_IMPL_H

#include <pthread.h>
#include <stdatomic.h>

#include "core/accel/bvh.h"
#include "core/prefilter/prefilter.h"
#include "core/util/vec.h"
#include "scene.h"
#include "trilist.h"

struct dp_scene {
    char name[64];
    dp_trilist geom;         /* as loaded; the BVH holds a reordered copy */
    dp_alpha alpha;          /* alpha textures; their leaf-order UVs once built (bvh.wide.alpha points here) */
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
    atomic_int refs;         /* references held (dp_scene_retain / dp_scene_release) */
    /* prefilter.lambda "auto": each effect's calibration, measured at its first
     * render (core/render/lambda_auto.c), under lambda_lock. */
    pthread_mutex_t lambda_lock;
    pf_lambda_cal lambda_cal[2];
    /* A scene read from a scene file: its tree and prefilter arrays point into
     * these bytes (core/io/scenefile_read.c) and are never freed one by one. */
    void *backing;
    size_t backing_bytes;
    int backing_mapped;      /* a read-only mapping of the file (munmap), else a dp_alloc_big copy (free) */
    unsigned char file_sum[32]; /* the backing file's verified checksum (its content id derives from it) */
};

/* Frees the scene and everything it owns, whatever its references; NULL is
 * allowed. Only dp_scene_release calls it, on the last reference. */
void dp_scene_destroy(dp_scene *s);

#endif
