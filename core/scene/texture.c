/* texture.c - a scene's resident coverage maps: 8-bit codes under the item's
 * mode and cutoff, with a mip pyramid and mean. Reading image files is
 * texture_load.c's (OpenImageIO), so the scene-file reader, which rebuilds
 * maps from their codes, pulls in no image library. */
#include "texture.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

dp_alpha_opts dp_alpha_opts_default(void)
{
    dp_alpha_opts o = {-1, DP_ALPHA_BLEND, 0.5f, 0};
    return o;
}

/* Code of coverage value x under o: mask gives 0 or 255. */
static uint8_t quantise(float x, const dp_alpha_opts *o)
{
    if (o->mode == DP_ALPHA_MASK)
        return x >= o->cutoff ? 255 : 0;
    return (uint8_t)lrintf((x > 0.0f ? (x < 1.0f ? x : 1.0f) : 0.0f) * 255.0f);
}

/* Room for one more map. */
static dp_status reserve(dp_alpha *a, dp_error *err)
{
    if (a->nmaps >= DP_TEX_MAX_MAPS)
        return dp_fail(err, DP_ERR_TOO_LARGE, "geometry", "a scene may use at most %u alpha textures",
                       DP_TEX_MAX_MAPS);
    if (a->nmaps < a->cap)
        return DP_OK;
    uint32_t cap = a->cap ? a->cap * 2 : 4;
    dp_coverage *m = realloc(a->maps, cap * sizeof *m);
    if (!m)
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory for alpha textures");
    a->maps = m;
    a->cap = cap;
    return DP_OK;
}

/* The pyramid's levels below level 0, each the 2x2 box mean (rounded) of the one above. */
static void build_mips(dp_coverage *m)
{
    for (uint32_t k = 1; k < m->nlevels; k++) {
        const uint8_t *src = m->texels + m->off[k - 1];
        uint8_t *dst = m->texels + m->off[k];
        uint32_t sw = m->lw[k - 1], sh = m->lh[k - 1];
        for (uint32_t y = 0; y < m->lh[k]; y++)
            for (uint32_t x = 0; x < m->lw[k]; x++) {
                uint32_t x0 = 2 * x < sw ? 2 * x : sw - 1, x1 = 2 * x + 1 < sw ? 2 * x + 1 : x0;
                uint32_t y0 = 2 * y < sh ? 2 * y : sh - 1, y1 = 2 * y + 1 < sh ? 2 * y + 1 : y0;
                unsigned s = src[(size_t)y0 * sw + x0] + src[(size_t)y0 * sw + x1] + src[(size_t)y1 * sw + x0] +
                             src[(size_t)y1 * sw + x1];
                dst[(size_t)y * m->lw[k] + x] = (uint8_t)((s + 2) / 4);
            }
    }
}

dp_status dp_alpha_add_codes(dp_alpha *a, const uint8_t *codes, uint32_t w, uint32_t h, const dp_coverage *settings,
                             uint32_t *index, dp_error *err)
{
    dp_status st = reserve(a, err);
    if (st != DP_OK)
        return st;
    if (w == 0 || h == 0 || w > DP_TEX_MAX_SIDE || h > DP_TEX_MAX_SIDE || (size_t)w * h > DP_TEX_MAX_TEXELS)
        return dp_fail(err, DP_ERR_TOO_LARGE, "geometry", "texture of %ux%u is over the limits", w, h);
    dp_coverage m = *settings;
    m.w = w;
    m.h = h;
    m.nlevels = 0;
    size_t total = 0;
    for (uint32_t lw = w, lh = h;; lw = (lw + 1) / 2, lh = (lh + 1) / 2) {
        m.lw[m.nlevels] = lw;
        m.lh[m.nlevels] = lh;
        m.off[m.nlevels++] = total;
        total += (size_t)lw * lh;
        if ((lw == 1 && lh == 1) || m.nlevels == DP_TEX_MAX_LEVELS)
            break;
    }
    if (!(m.texels = malloc(total)))
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory for a %ux%u texture", w, h);
    memcpy(m.texels, codes, (size_t)w * h);
    uint64_t sum = 0;
    for (size_t i = 0; i < (size_t)w * h; i++)
        sum += codes[i];
    build_mips(&m);
    m.mean = (double)sum / (255.0 * (double)w * h);
    a->maps[a->nmaps] = m;
    *index = a->nmaps++;
    return DP_OK;
}

dp_status dp_alpha_add_values(dp_alpha *a, const float *values, uint32_t w, uint32_t h, const dp_alpha_opts *o,
                              const char *source, uint32_t *index, dp_error *err)
{
    if (w == 0 || h == 0 || w > DP_TEX_MAX_SIDE || h > DP_TEX_MAX_SIDE || (size_t)w * h > DP_TEX_MAX_TEXELS)
        return dp_fail(err, DP_ERR_TOO_LARGE, "geometry", "texture of %ux%u is over the limits", w, h);
    uint8_t *codes = malloc((size_t)w * h);
    if (!codes)
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory for a %ux%u texture", w, h);
    for (size_t i = 0; i < (size_t)w * h; i++)
        codes[i] = quantise(values[i], o);
    dp_coverage m;
    memset(&m, 0, sizeof m);
    m.clamp = (uint8_t)(o->clamp != 0);
    m.mode = (uint8_t)o->mode;
    m.channel = (int8_t)o->channel;
    m.cutoff = o->cutoff;
    /* Camera rays see the card where a >= cutoff (mask codes are 0 or 255). */
    float cm = ceilf(o->cutoff * 255.0f - 1e-3f);
    m.camera_min = o->mode == DP_ALPHA_MASK ? 1 : (uint8_t)(cm < 1.0f ? 1.0f : cm > 255.0f ? 255.0f : cm);
    snprintf(m.source, sizeof m.source, "%s", source ? source : "");
    dp_status st = dp_alpha_add_codes(a, codes, w, h, &m, index, err);
    free(codes);
    return st;
}

void dp_alpha_free(dp_alpha *a)
{
    if (!a)
        return;
    for (uint32_t i = 0; i < a->nmaps; i++)
        free(a->maps[i].texels);
    free(a->maps);
    free(a->tri);
    free(a->mean_cov);
    memset(a, 0, sizeof *a);
}

size_t dp_alpha_bytes(const dp_alpha *a)
{
    size_t b = 0;
    for (uint32_t i = 0; i < a->nmaps; i++) {
        const dp_coverage *m = &a->maps[i];
        b += m->off[m->nlevels - 1] + (size_t)m->lw[m->nlevels - 1] * m->lh[m->nlevels - 1];
    }
    return b + (size_t)a->ntris * (sizeof(dp_tri_uv) + (a->mean_cov ? sizeof(float) : 0));
}
