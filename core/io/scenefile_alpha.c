/* scenefile_alpha.c - the alpha-texture sections of scene files
 * (scenefile_alpha.h): packed from a scene's coverage maps, checked and
 * copied back on read. */
#include "scenefile_alpha.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

dp_status sf_alpha_pack(const dp_alpha *a, sf_map **maps, uint32_t *nmaps, unsigned char **codes, size_t *ncodes)
{
    uint32_t n = a ? a->nmaps : 0;
    size_t total = 0;
    for (uint32_t i = 0; i < n; i++)
        total += (size_t)a->maps[i].w * a->maps[i].h;
    *maps = calloc(n + 1, sizeof **maps);
    *codes = malloc(total + 1);
    if (!*maps || !*codes) {
        free(*maps);
        free(*codes);
        *maps = NULL;
        *codes = NULL;
        return DP_ERR_NOMEM;
    }
    for (size_t i = 0, at = 0; i < n; i++) {
        const dp_coverage *m = &a->maps[i];
        sf_map *f = &(*maps)[i];
        *f = (sf_map){m->w, m->h, m->camera_min, m->clamp, m->mode, m->channel, m->cutoff, {0}, {0}};
        memcpy(f->sha256, m->sha256, sizeof f->sha256);
        memcpy(f->source, m->source, sizeof f->source);
        memcpy(*codes + at, m->texels, (size_t)m->w * m->h);
        at += (size_t)m->w * m->h;
    }
    *nmaps = n;
    *ncodes = total;
    return DP_OK;
}

const char *sf_alpha_check(const dp_tri_uv *uv, uint64_t nrec, const sf_map *maps, uint64_t nmaps, uint64_t ncodes,
                           uint32_t nt)
{
    uint64_t codes = 0;
    if ((nrec != 0 && nrec != nt) || nmaps > DP_TEX_MAX_MAPS || (nrec == 0 && nmaps != 0))
        return "the alpha-texture sections disagree with the triangles";
    for (uint64_t i = 0; i < nmaps; i++) {
        const sf_map *f = &maps[i];
        if (f->w == 0 || f->h == 0 || f->w > DP_TEX_MAX_SIDE || f->h > DP_TEX_MAX_SIDE ||
            (uint64_t)f->w * f->h > DP_TEX_MAX_TEXELS || f->mode > DP_ALPHA_MASK || f->clamp > 1 ||
            !(f->cutoff >= 0.0f && f->cutoff <= 1.0f) || memchr(f->source, 0, sizeof f->source) == NULL)
            return "an alpha texture's size or settings are invalid";
        codes += (uint64_t)f->w * f->h;
    }
    if (codes != ncodes)
        return "the alpha textures' codes do not fill their section";
    for (uint64_t i = 0; i < nrec; i++) {
        if (uv[i].tex != DP_NO_TEX && uv[i].tex >= nmaps)
            return "a triangle names an alpha texture the file does not hold";
        for (int k = 0; k < 3; k++)
            if (!(fabsf(uv[i].u[k]) <= 1e6f && fabsf(uv[i].v[k]) <= 1e6f))
                return "a texture coordinate is not finite or beyond 1e6";
    }
    return NULL;
}

dp_status sf_alpha_copy(dp_scene *s, const dp_tri_uv *uv, uint32_t nrec, const sf_map *maps, uint32_t nmaps,
                        const uint8_t *codes)
{
    if (nrec == 0)
        return DP_OK;
    dp_alpha *a = &s->alpha;
    if (!(a->tri = malloc((size_t)nrec * sizeof *a->tri)))
        return DP_ERR_NOMEM;
    memcpy(a->tri, uv, (size_t)nrec * sizeof *a->tri);
    a->ntris = nrec;
    for (uint32_t i = 0; i < nrec; i++)
        a->textured += a->tri[i].tex != DP_NO_TEX;
    for (uint32_t i = 0; i < nmaps; i++) {
        dp_coverage set;
        memset(&set, 0, sizeof set);
        set.camera_min = maps[i].camera_min;
        set.clamp = maps[i].clamp;
        set.mode = maps[i].mode;
        set.channel = maps[i].channel;
        set.cutoff = maps[i].cutoff;
        memcpy(set.sha256, maps[i].sha256, sizeof set.sha256);
        memcpy(set.source, maps[i].source, sizeof set.source);
        uint32_t idx;
        if (dp_alpha_add_codes(a, codes, maps[i].w, maps[i].h, &set, &idx, NULL) != DP_OK)
            return DP_ERR_NOMEM;
        codes += (size_t)maps[i].w * maps[i].h;
    }
    s->bvh.all_opaque = 0;
    return DP_OK;
}
