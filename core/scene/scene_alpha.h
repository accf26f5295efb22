/* scene_alpha.h - a geometry item's alpha-texture fields and the leaf-order
 * UV records of a built scene (internal to core/scene). */
#ifndef DP_SCENE_ALPHA_H
#define DP_SCENE_ALPHA_H

#include <cjson/cJSON.h>

#include "core/accel/bvh.h"
#include "mesh.h"
#include "scene.h"
#include "texture.h"

/* Parses item it's alpha_channel, alpha_mode, alpha_cutoff and alpha_wrap into
 * *mt and loads its alpha_texture (if any) into alpha as mt->override, under
 * o's path rules ("alpha_texture": false sets mt->none: the mesh's
 * materials are not read for alpha). Returns DP_OK or an error naming the field
 * (pf.alpha_texture for the texture itself). */
dp_status dp_scene_alpha_item(const cJSON *it, const char *pf, const dp_load_opts *o, dp_alpha *alpha,
                              dp_mesh_tex *mt, dp_error *err);

/* The first number of a triangles item's "uv" array (6 a triangle: u v of
 * each vertex), checked against ntris, into *first (NULL when the item has
 * neither uv nor texture). Returns DP_OK, or DP_ERR_INVALID naming pf.uv (uv
 * without a texture, a texture without uv, the wrong size). */
dp_status dp_scene_alpha_uv_start(const cJSON *it, const char *pf, uint32_t ntris, uint32_t tex, const cJSON **first,
                                  dp_error *err);

/* Reads triangle k's six UV numbers at *e (advancing it) into *out with tex. */
dp_status dp_scene_alpha_uv_next(const cJSON **e, const char *pf, uint32_t k, uint32_t tex, dp_tri_uv *out,
                                 dp_error *err);

/* Puts the loaded triangles' UV records (geom->uv, NULL: none) into leaf order
 * (leaf_src from bvh_build_perm) in alpha->tri and points the wide tree at
 * alpha, so traversals look textures up; clears bvh->all_opaque then. Returns
 * DP_OK or DP_ERR_NOMEM. */
dp_status dp_scene_alpha_attach(dp_alpha *alpha, const dp_trilist *geom, const uint32_t *leaf_src, dp_bvh *bvh,
                                dp_error *err);

#endif
