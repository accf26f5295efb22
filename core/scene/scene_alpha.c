/* scene_alpha.c - a geometry item's alpha-texture fields (alpha_texture,
 * alpha_channel, alpha_mode, alpha_cutoff, alpha_wrap, uv), and the
 * leaf-order UV records a built scene keeps beside its blocks. */
#include "scene_alpha.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/jsonutil.h"
#include "core/util/path.h"

/* it[key], which must be the string a (*out = 0) or b (*out = 1); sets *have. */
static dp_status choice(const cJSON *it, const char *key, const char *a, const char *b, const char *pf, int *out,
                        int *have, dp_error *err)
{
    char v[16], path[160];
    DP_TRY(dp_json_str(it, key, "", v, sizeof v, pf, err));
    if (strcmp(v, a) && strcmp(v, b))
        return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, key), "%s must be \"%s\" or \"%s\"",
                       path, a, b);
    *out = !strcmp(v, b);
    *have = 1;
    return DP_OK;
}

dp_status dp_scene_alpha_item(const cJSON *it, const char *pf, const dp_load_opts *o, dp_alpha *alpha,
                              dp_mesh_tex *mt, dp_error *err)
{
    char field[160];
    memset(mt, 0, sizeof *mt);
    mt->alpha = alpha;
    mt->override = DP_NO_TEX;
    mt->opts = dp_alpha_opts_default();
    dp_json_path(field, sizeof field, pf, "alpha_texture");
    const cJSON *tex = cJSON_GetObjectItemCaseSensitive(it, "alpha_texture");
    const cJSON *ch = cJSON_GetObjectItemCaseSensitive(it, "alpha_channel");
    const cJSON *md = cJSON_GetObjectItemCaseSensitive(it, "alpha_mode");
    const cJSON *co = cJSON_GetObjectItemCaseSensitive(it, "alpha_cutoff");
    const cJSON *wr = cJSON_GetObjectItemCaseSensitive(it, "alpha_wrap");
    if (ch) {
        int64_t c;
        DP_TRY(dp_json_int(it, "alpha_channel", -1, 0, 63, &c, pf, err));
        mt->opts.channel = (int)c;
        mt->have_channel = 1;
    }
    if (md)
        DP_TRY(choice(it, "alpha_mode", "blend", "mask", pf, &mt->opts.mode, &mt->have_mode, err));
    if (co) {
        double c;
        DP_TRY(dp_json_num(it, "alpha_cutoff", 0.5, 0.0, 1.0, &c, pf, err));
        mt->opts.cutoff = (float)c;
        mt->have_cutoff = 1;
    }
    if (wr)
        DP_TRY(choice(it, "alpha_wrap", "repeat", "clamp", pf, &mt->opts.clamp, &mt->have_wrap, err));
    snprintf(mt->field_buf, sizeof mt->field_buf, "%s", field);
    mt->field = mt->field_buf;
    if (!tex)
        return DP_OK;
    if (cJSON_IsFalse(tex)) { /* the mesh's materials' alpha is ignored: its cards are their geometry */
        mt->none = 1;
        return DP_OK;
    }
    if (!cJSON_IsString(tex) || !tex->valuestring[0])
        return dp_fail(err, DP_ERR_INVALID, field, "%s must be a non-empty string or false", field);
    /* The same rules as mesh paths: confined beneath the root for the server,
     * relative to the scene file's folder (absolute allowed) on the command line. */
    const char *rel = tex->valuestring;
    if (o && o->confine)
        return dp_alpha_add_file(alpha, o->base_dir, rel, &mt->opts, 0, &mt->override, field, err);
    char full[PATH_MAX];
    DP_TRY(dp_path_resolve(rel, o ? o->base_dir : NULL, 0, field, full, sizeof full, err));
    char *slash = strrchr(full, '/');
    if (!slash)
        return dp_alpha_add_file(alpha, ".", full, &mt->opts, 0, &mt->override, field, err);
    *slash = '\0';
    return dp_alpha_add_file(alpha, full[0] ? full : "/", slash + 1, &mt->opts, 0, &mt->override, field, err);
}

dp_status dp_scene_alpha_uv_start(const cJSON *it, const char *pf, uint32_t ntris, uint32_t tex, const cJSON **first,
                                  dp_error *err)
{
    char path[160];
    dp_json_path(path, sizeof path, pf, "uv");
    const cJSON *uv = cJSON_GetObjectItemCaseSensitive(it, "uv");
    *first = NULL;
    if (tex == DP_NO_TEX && !uv)
        return DP_OK;
    if (tex == DP_NO_TEX)
        return dp_fail(err, DP_ERR_INVALID, path, "%s is read only with an alpha_texture", path);
    if (!uv)
        return dp_fail(err, DP_ERR_INVALID, path,
                       "%s: triangles with an alpha_texture need uv (6 numbers a triangle)", path);
    if (!cJSON_IsArray(uv) || (uint32_t)cJSON_GetArraySize(uv) != 6u * ntris)
        return dp_fail(err, DP_ERR_INVALID, path, "%s must be an array of 6 numbers per triangle (%u)", path,
                       6u * ntris);
    *first = uv->child;
    return DP_OK;
}

dp_status dp_scene_alpha_uv_next(const cJSON **e, const char *pf, uint32_t k, uint32_t tex, dp_tri_uv *out,
                                 dp_error *err)
{
    char path[160];
    out->tex = tex;
    for (int q = 0; q < 6; q++, *e = (*e)->next) {
        if (!cJSON_IsNumber(*e) || !isfinite((*e)->valuedouble) || fabs((*e)->valuedouble) > 1e6)
            return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, "uv"),
                           "%s[%u] must be a finite number within 1e6", path, 6u * k + (unsigned)q);
        (q & 1 ? out->v : out->u)[q / 2] = (float)(*e)->valuedouble;
    }
    return DP_OK;
}

dp_status dp_scene_alpha_attach(dp_alpha *alpha, const dp_trilist *geom, const uint32_t *leaf_src, dp_bvh *bvh,
                                dp_error *err)
{
    free(alpha->tri);
    alpha->tri = NULL;
    alpha->ntris = 0;
    bvh->wide.alpha = NULL;
    if (!geom->uv)
        return DP_OK;
    uint32_t n = geom->count;
    if (!(alpha->tri = malloc(((size_t)n + 1) * sizeof *alpha->tri)))
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory for the UVs of %u triangles", n);
    alpha->textured = 0;
    for (uint32_t i = 0; i < n; i++) {
        alpha->tri[i] = geom->uv[leaf_src[i]];
        alpha->textured += alpha->tri[i].tex != DP_NO_TEX;
    }
    alpha->ntris = n;
    bvh->wide.alpha = alpha;
    bvh->all_opaque = 0; /* a card lets light through where its texture does */
    return DP_OK;
}
