/* mesh_material.c - the alpha source of an Assimp material (mesh.h's
 * dp_mesh_tex): which texture, which channel, mask or blend. */
#include "mesh_material.h"

#include <assimp/GltfMaterial.h>
#include <assimp/material.h>
#include <stdio.h>
#include <string.h>

/* A material's glTF alphaMode into *mode (DP_ALPHA_*, or -1 for OPAQUE);
 * returns 0 if the material has none (not glTF). */
static int gltf_mode(const struct aiMaterial *mat, int *mode, float *cutoff)
{
    struct aiString s;
    if (aiGetMaterialString(mat, AI_MATKEY_GLTF_ALPHAMODE, &s) != aiReturn_SUCCESS)
        return 0;
    *mode = !strcmp(s.data, "MASK") ? DP_ALPHA_MASK : !strcmp(s.data, "BLEND") ? DP_ALPHA_BLEND : -1;
    ai_real c;
    unsigned one = 1;
    if (aiGetMaterialFloatArray(mat, AI_MATKEY_GLTF_ALPHACUTOFF, &c, &one) == aiReturn_SUCCESS && c == c)
        *cutoff = (float)c;
    return 1;
}

/* An embedded texture ("*N") as a map. */
static dp_status embedded(const struct aiScene *sc, const char *path, const dp_mesh_tex *mt, const dp_alpha_opts *o,
                          int need_alpha, uint32_t *tex, dp_error *err)
{
    unsigned n = 0;
    if (sscanf(path + 1, "%u", &n) != 1 || !sc->mTextures || n >= sc->mNumTextures || !sc->mTextures[n] ||
        !sc->mTextures[n]->pcData)
        return dp_fail(err, DP_ERR_INVALID, mt->field, "mesh names embedded texture %s, which it does not hold", path);
    const struct aiTexture *t = sc->mTextures[n];
    char name[48];
    if (t->mHeight == 0) { /* compressed: mWidth bytes of a PNG, JPEG, ... */
        char hint[HINTMAXTEXTURELEN + 1];
        snprintf(hint, sizeof hint, "%s", t->achFormatHint);
        snprintf(name, sizeof name, "embedded%u.%s", n, hint[0] ? hint : "png");
        return dp_alpha_add_memory(mt->alpha, t->pcData, t->mWidth, name, o, need_alpha, tex, mt->field, err);
    }
    return dp_fail(err, DP_ERR_INVALID, mt->field, "embedded texture %s is uncompressed texels, not an image", path);
}

dp_status dp_mesh_material_tex(const struct aiScene *sc, unsigned material, const dp_mesh_tex *mt, uint32_t *tex,
                               dp_error *err)
{
    *tex = DP_NO_TEX;
    if (!sc->mMaterials || material >= sc->mNumMaterials || !sc->mMaterials[material])
        return DP_OK;
    const struct aiMaterial *mat = sc->mMaterials[material];
    dp_alpha_opts o = dp_alpha_opts_default();
    int mode = DP_ALPHA_BLEND, gltf = gltf_mode(mat, &mode, &o.cutoff);
    if (gltf && mode < 0 && !mt->have_mode) /* OPAQUE: the texture's alpha is ignored */
        return DP_OK;
    o.mode = mode < 0 ? DP_ALPHA_BLEND : mode;
    struct aiString path;
    enum aiTextureMapMode wrap[2] = {aiTextureMapMode_Wrap, aiTextureMapMode_Wrap};
    int need_alpha = 1;
    if (!gltf && aiGetMaterialTexture(mat, aiTextureType_OPACITY, 0, &path, NULL, NULL, NULL, NULL, wrap, NULL) ==
                     aiReturn_SUCCESS)
        need_alpha = 0; /* OBJ map_d: its alpha, or its only (last) channel */
    else if (aiGetMaterialTexture(mat, aiTextureType_DIFFUSE, 0, &path, NULL, NULL, NULL, NULL, wrap, NULL) !=
             aiReturn_SUCCESS)
        return DP_OK;
    o.clamp = wrap[0] == aiTextureMapMode_Clamp;
    if (mt->have_mode)
        o.mode = mt->opts.mode;
    if (mt->have_cutoff)
        o.cutoff = mt->opts.cutoff;
    if (mt->have_channel)
        o.channel = mt->opts.channel;
    if (mt->have_wrap)
        o.clamp = mt->opts.clamp;
    if (path.data[0] == '*')
        return embedded(sc, path.data, mt, &o, need_alpha, tex, err);
    if (!mt->root) /* uploaded bytes: no file system to read other files from */
        return DP_OK;
    char rel[1200];
    const char *p = path.data;
    while (p[0] == '.' && p[1] == '/')
        p += 2;
    if ((size_t)snprintf(rel, sizeof rel, "%s%s", mt->mesh_dir, p) >= sizeof rel)
        return dp_fail(err, DP_ERR_INVALID, mt->field, "texture path '%.200s' is too long", p);
    return dp_alpha_add_file(mt->alpha, mt->root, rel, &o, need_alpha, tex, mt->field, err);
}
