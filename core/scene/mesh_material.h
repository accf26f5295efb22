/* mesh_material.h - the alpha texture of an Assimp material (internal to core/scene). */
#ifndef DP_MESH_MATERIAL_H
#define DP_MESH_MATERIAL_H

#include <assimp/scene.h>

#include "mesh.h"

/* The coverage map of material `material` of sc under mt's rules (mesh.h),
 * added to mt->alpha: *tex is its index, or DP_NO_TEX if the material has no
 * alpha source. Returns DP_OK or the texture's error, naming mt->field. */
dp_status dp_mesh_material_tex(const struct aiScene *sc, unsigned material, const dp_mesh_tex *mt, uint32_t *tex,
                               dp_error *err);

#endif
