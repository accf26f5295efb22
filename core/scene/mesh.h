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
#include "trilist.h"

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

/* Loads the mesh file at path (any path: the command line's): dp_mesh_load_at
 * with its real folder as the root, so its other files must lie beneath it. */
dp_status dp_mesh_load(const char *path, float alpha, dp_trilist *out, const char *field, dp_error *err);

/* Same from bytes in memory; `hint` is the format's extension ("obj", "ply", "gltf", "glb").
 * Used by the fuzzers and for uploaded meshes. */
dp_status dp_mesh_load_memory(const void *data, size_t size, const char *hint, float alpha, dp_trilist *out,
                              const char *field, dp_error *err);

#endif
