/* texture.c - loading alpha textures into a scene's resident coverage maps:
 * the file opened beneath the scene root (the rules mesh paths obey), decoded
 * by core/io/image.cpp, quantised to 8 bits under the item's mode and cutoff,
 * given a mip pyramid, and shared by every item that reads the same bytes the
 * same way. */
#include "texture.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/io/image.h"
#include "core/util/hash.h"
#include "core/util/path.h"

/* Bytes of a texture file we read into memory at most (a PNG of 16384^2 RGBA
 * compresses far below this; a bigger file is refused as too large). */
#define DP_TEX_MAX_FILE ((size_t)1 << 30)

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

dp_status dp_alpha_add_values(dp_alpha *a, const float *values, uint32_t w, uint32_t h, const dp_alpha_opts *o,
                              const char *source, uint32_t *index, dp_error *err)
{
    dp_status st = reserve(a, err);
    if (st != DP_OK)
        return st;
    if (w == 0 || h == 0 || w > DP_TEX_MAX_SIDE || h > DP_TEX_MAX_SIDE || (size_t)w * h > DP_TEX_MAX_TEXELS)
        return dp_fail(err, DP_ERR_TOO_LARGE, "geometry", "texture of %ux%u is over the limits", w, h);
    dp_coverage m;
    memset(&m, 0, sizeof m);
    m.w = w;
    m.h = h;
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
    uint64_t sum = 0;
    for (size_t i = 0; i < (size_t)w * h; i++) {
        m.texels[i] = quantise(values[i], o);
        sum += m.texels[i];
    }
    build_mips(&m);
    m.mean = (double)sum / (255.0 * (double)w * h);
    m.clamp = (uint8_t)(o->clamp != 0);
    m.mode = (uint8_t)o->mode;
    m.channel = (int8_t)o->channel;
    m.cutoff = o->cutoff;
    /* Camera rays see the card where a >= cutoff (mask codes are 0 or 255). */
    float cm = ceilf(o->cutoff * 255.0f - 1e-3f);
    m.camera_min = o->mode == DP_ALPHA_MASK ? 1 : (uint8_t)(cm < 1.0f ? 1.0f : cm > 255.0f ? 255.0f : cm);
    snprintf(m.source, sizeof m.source, "%s", source ? source : "");
    a->maps[a->nmaps] = m;
    *index = a->nmaps++;
    return DP_OK;
}

/* An existing map of the same bytes read the same way, or DP_NO_TEX. */
static uint32_t find_map(const dp_alpha *a, const unsigned char sha[32], const dp_alpha_opts *o)
{
    for (uint32_t i = 0; i < a->nmaps; i++) {
        const dp_coverage *m = &a->maps[i];
        if (!memcmp(m->sha256, sha, 32) && m->channel == o->channel && m->mode == o->mode &&
            m->cutoff == o->cutoff && m->clamp == (o->clamp != 0))
            return i;
    }
    return DP_NO_TEX;
}

dp_status dp_alpha_add_memory(dp_alpha *a, const void *data, size_t size, const char *name, const dp_alpha_opts *o,
                              int need_alpha, uint32_t *index, const char *field, dp_error *err)
{
    unsigned char sha[32];
    dp_sha256 c;
    dp_sha256_init(&c);
    dp_sha256_update(&c, data, size);
    dp_sha256_final(&c, sha);
    /* need_alpha only asks whether the image has alpha: a found map answers it. */
    if ((*index = find_map(a, sha, o)) != DP_NO_TEX)
        return DP_OK;
    int w = 0, h = 0;
    float *values = NULL;
    dp_status st = dp_image_decode_channel(data, size, name, o->channel, need_alpha, DP_TEX_MAX_SIDE,
                                           DP_TEX_MAX_TEXELS, &w, &h, &values, field, err);
    if (st != DP_OK)
        return st;
    if (!values) /* no alpha channel, and only alpha was asked for */
        return DP_OK;
    char source[160];
    if (o->channel >= 0)
        snprintf(source, sizeof source, "%.140s#%d", name, o->channel);
    else
        snprintf(source, sizeof source, "%.150s", name);
    st = dp_alpha_add_values(a, values, (uint32_t)w, (uint32_t)h, o, source, index, err);
    free(values);
    if (st != DP_OK)
        return dp_fail(err, st, field, "%s: %s", name, err ? err->message : "cannot keep the texture");
    memcpy(a->maps[*index].sha256, sha, 32);
    return DP_OK;
}

dp_status dp_alpha_add_file(dp_alpha *a, const char *root, const char *rel, const dp_alpha_opts *o, int need_alpha,
                            uint32_t *index, const char *field, dp_error *err)
{
    *index = DP_NO_TEX;
    int fd;
    dp_error oe;
    dp_status st = dp_path_open_beneath(root, rel, field, &fd, &oe);
    const char *reason = oe.message;
    size_t fl = strlen(field);
    if (st != DP_OK && strncmp(reason, field, fl) == 0 && reason[fl] == ':')
        reason += fl + 2; /* the field is named once, by us */
    if (st == DP_ERR_IO)
        return dp_fail(err, DP_ERR_IO, field, "%s: cannot read alpha texture '%s': %s", field, rel, reason);
    if (st != DP_OK)
        return dp_fail(err, st, field, "%s: alpha texture refused: %s", field, reason);
    struct stat sb;
    if (fstat(fd, &sb) != 0) {
        close(fd);
        return dp_fail(err, DP_ERR_IO, field, "cannot read alpha texture '%s': %s", rel, strerror(errno));
    }
    if ((uint64_t)sb.st_size > DP_TEX_MAX_FILE) {
        close(fd);
        return dp_fail(err, DP_ERR_TOO_LARGE, field, "alpha texture '%s' is %lld bytes; at most %zu", rel,
                       (long long)sb.st_size, DP_TEX_MAX_FILE);
    }
    size_t n = (size_t)sb.st_size;
    unsigned char *buf = malloc(n ? n : 1);
    if (!buf) {
        close(fd);
        return dp_fail(err, DP_ERR_NOMEM, field, "out of memory reading '%s'", rel);
    }
    size_t got = 0;
    while (got < n) {
        ssize_t r = pread(fd, buf + got, n - got, (off_t)got);
        if (r <= 0)
            break;
        got += (size_t)r;
    }
    close(fd);
    if (got != n) {
        free(buf);
        return dp_fail(err, DP_ERR_IO, field, "cannot read alpha texture '%s'", rel);
    }
    st = dp_alpha_add_memory(a, buf, n, rel, o, need_alpha, index, field, err);
    free(buf);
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
