/* mesh.h - triangle meshes from files (OBJ, PLY, glTF 2.0, ...) through Assimp.
 *
 * Every mesh of the file is triangulated and flattened into world space by
 * applying the file's node hierarchy transforms (each node's accumulated
 * transform applied to the meshes it references; a mesh referenced by two
 * nodes appears twice). Points and lines are ignored. Triangles are appended
 * to `out` with opacity `alpha` (dp_trilist_push drops and counts degenerate
 * ones). `field` names the JSON field in error messages, e.g. "geometry[0].mesh". */
#ifndef DP_MESH_H
#define DP_MESH_H

#include <stddef.h>

#include "core/util/dp_error.h"
#include "texture.h"
#include "trilist.h"

/* Where a mesh's alpha textures come from (mesh_material.c). With `override`
 * set, every triangle of the mesh reads that map; otherwise each material's
 * alpha source is looked up: OBJ map_d (its alpha, else its last channel), or
 * the alpha channel of map_Kd / glTF baseColorTexture (alphaMode OPAQUE: none;
 * MASK with alphaCutoff; BLEND), loaded beneath `root` relative to the mesh's
 * folder `mesh_dir` (embedded glTF textures from memory; root NULL: embedded
 * only). The item's own alpha_mode / alpha_cutoff / alpha_channel / alpha_wrap
 * (have_* set) win over the material's. Triangles take UV set 0. */
typedef struct dp_mesh_tex {
    dp_alpha *alpha;
    const char *root, *mesh_dir;
    uint32_t override;      /* a map index, or DP_NO_TEX */
    dp_alpha_opts opts;     /* the item's settings */
    int have_mode, have_cutoff, have_channel, have_wrap;
    const char *field;      /* "geometry[i].alpha_texture" */
    char field_buf[160];    /* where field points when dp_scene_alpha_item filled it */
    int none;               /* "alpha_texture": false: no textures at all */
} dp_mesh_tex;

/* Loads the mesh file rel beneath the folder root, opened once with
 * dp_path_open_beneath (no "..", no absolute path, no symlink leaving root,
 * regular files only) and read through that descriptor. Every other file the
 * mesh names (OBJ mtllib, glTF buffers and images) is opened the same way,
 * beneath root and relative to the mesh's folder; one that the rules refuse
 * fails the load (DP_ERR_INVALID naming the file), one that is missing is left
 * to Assimp. Returns DP_OK; DP_ERR_IO if the mesh cannot be read;
 * DP_ERR_INVALID if it is refused, cannot be parsed (message carries Assimp's
 * reason) or holds no triangles; DP_ERR_NOMEM/DP_ERR_TOO_LARGE from the list
 * (its limit bounds the load). On error `out` is left as it was. */
dp_status dp_mesh_load_at(const char *root, const char *rel, float alpha, dp_trilist *out, const char *field,
                          dp_error *err);

/* dp_mesh_load_at with alpha textures and UVs (mt may be NULL: none). */
dp_status dp_mesh_load_tex_at(const char *root, const char *rel, float alpha, const dp_mesh_tex *mt, dp_trilist *out,
                              const char *field, dp_error *err);

/* Loads the mesh file at path (any path: the command line's): dp_mesh_load_at
 * with its real folder as the root, so its other files must lie beneath it. */
dp_status dp_mesh_load(const char *path, float alpha, dp_trilist *out, const char *field, dp_error *err);

/* dp_mesh_load with alpha textures (mt's root and mesh_dir are set from path). */
dp_status dp_mesh_load_tex(const char *path, float alpha, dp_mesh_tex *mt, dp_trilist *out, const char *field,
                           dp_error *err);

/* Same from bytes in memory; `hint` is the format's extension ("obj", "ply", "gltf", "glb").
 * Used by the fuzzers and for uploaded meshes. */
dp_status dp_mesh_load_memory(const void *data, size_t size, const char *hint, float alpha, dp_trilist *out,
                              const char *field, dp_error *err);

#endif
