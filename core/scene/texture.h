/* texture.h - alpha-textured cards: resident 8-bit coverage maps and the UVs
 * of the triangles that read them.
 *
 * A coverage map is one channel of an image (OpenImageIO, core/io/image.h),
 * read once per scene and quantised to 8 bits: code c means coverage c / 255.
 * Mask mode stores only 0 and 255 (the cutoff is applied at load), so every
 * lookup is the same: a crossing at UV (u, v) of a triangle of opacity o
 * composites T *= 1 - o * a(u, v), the texel nearest below (u, v) at level 0
 * (v = 0 is the image's bottom row, as OBJ and Assimp's glTF reader give it).
 * Camera rays hit a textured triangle where a(u, v) >= its cutoff (mask and
 * blend alike: one deterministic rule, no random stream in nearest-hit).
 * Level k > 0 of the pyramid is the 2x2 box mean of level k - 1, rounded (at
 * an odd edge the last row or column stands for the missing one): the
 * per-triangle mean coverage of the prefilter's estimate (pf_coverage.c)
 * reads a coarser level only for a UV triangle spanning more than
 * PF_COV_MAX_SPAN texels.
 *
 * The per-triangle records (dp_tri_uv) live beside the triangles: parallel to
 * a dp_trilist while loading, in leaf order beside the wide BVH's blocks once
 * built (dp_hit.tri and tri4_block.id index them). Flat arrays, no pointers
 * inside records. */
#ifndef DP_TEXTURE_H
#define DP_TEXTURE_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "core/util/dp_error.h"

#define DP_NO_TEX 0xffffffffu          /* a triangle without an alpha texture */
#define DP_TEX_MAX_SIDE 16384u         /* a texture wider or taller is refused (413) */
#define DP_TEX_MAX_TEXELS (64u << 20)  /* so is one with more texels than this */
#define DP_TEX_MAX_MAPS 256u           /* distinct coverage maps in one scene */
#define DP_TEX_MAX_LEVELS 16

typedef enum dp_alpha_mode { DP_ALPHA_BLEND = 0, DP_ALPHA_MASK = 1 } dp_alpha_mode;

/* How a geometry item reads its alpha texture. */
typedef struct dp_alpha_opts {
    int channel;     /* image channel; -1: the alpha channel, else the last */
    int mode;        /* dp_alpha_mode */
    float cutoff;    /* mask: covered where value >= cutoff; camera rays: hit where a >= cutoff */
    int clamp;       /* 0: UVs wrap (repeat); 1: clamp to the edge */
} dp_alpha_opts;

/* One resident coverage map with its mip pyramid. */
typedef struct dp_coverage {
    uint32_t w, h;                      /* level 0 */
    uint32_t nlevels;
    uint32_t lw[DP_TEX_MAX_LEVELS], lh[DP_TEX_MAX_LEVELS];
    size_t off[DP_TEX_MAX_LEVELS];      /* level k starts at texels + off[k] */
    uint8_t *texels;                    /* every level, row 0 = the image's top row */
    uint8_t camera_min;                 /* camera rays hit where the code >= this */
    uint8_t clamp;
    uint8_t mode;
    int8_t channel;                     /* as asked (-1: default) */
    float cutoff;
    double mean;                        /* mean coverage of level 0, in [0, 1] */
    char source[160];                   /* the file (and channel) it came from, for the summary */
    unsigned char sha256[32];           /* of the image file's bytes */
} dp_coverage;

/* A triangle's UVs (vertex k at (u[k], v[k])) and its coverage map. */
typedef struct dp_tri_uv {
    float u[3], v[3];
    uint32_t tex; /* index into dp_alpha.maps, or DP_NO_TEX */
} dp_tri_uv;

/* A scene's coverage maps and, once built, its triangles' records in leaf order. */
typedef struct dp_alpha {
    dp_coverage *maps;
    uint32_t nmaps, cap;
    dp_tri_uv *tri;  /* leaf order (NULL until the BVH is built) */
    uint32_t ntris, textured; /* records, and how many of them have a map */
    float *mean_cov; /* per leaf-order triangle: mean coverage over its UV triangle (pf_coverage.c) */
} dp_alpha;

/* Default options: the alpha (or last) channel, blend, cutoff 0.5, wrap. */
dp_alpha_opts dp_alpha_opts_default(void);

/* Adds (or finds: same bytes, channel, mode, cutoff, wrap) the coverage map of
 * the image file rel beneath root, opened with dp_path_open_beneath. With
 * need_alpha, an image without an alpha channel gives *index = DP_NO_TEX and
 * DP_OK (a map_Kd that is only colour). Returns DP_OK; DP_ERR_IO if missing,
 * DP_ERR_INVALID if refused or undecodable or the channel does not exist,
 * DP_ERR_TOO_LARGE if over the limits, DP_ERR_NOMEM; field names it. */
dp_status dp_alpha_add_file(dp_alpha *a, const char *root, const char *rel, const dp_alpha_opts *o, int need_alpha,
                            uint32_t *index, const char *field, dp_error *err);

/* The same from an image in memory (a glTF's embedded texture); `name` is
 * reported and its extension picks the reader ("png", "jpg", ...). */
dp_status dp_alpha_add_memory(dp_alpha *a, const void *data, size_t size, const char *name, const dp_alpha_opts *o,
                              int need_alpha, uint32_t *index, const char *field, dp_error *err);

/* Builds a map from one channel of w x h values in [0, 1] (row 0 at the top)
 * under o's mode and cutoff, appending it (no dedup). Returns DP_OK or
 * DP_ERR_NOMEM/DP_ERR_TOO_LARGE. */
dp_status dp_alpha_add_values(dp_alpha *a, const float *values, uint32_t w, uint32_t h, const dp_alpha_opts *o,
                              const char *source, uint32_t *index, dp_error *err);

/* Appends a map of w x h codes (row 0 at the top) with the settings (mode,
 * cutoff, camera_min, clamp, channel, source, sha256) of *settings, building
 * its pyramid and mean (a scene file's maps). Returns DP_OK or
 * DP_ERR_NOMEM/DP_ERR_TOO_LARGE. */
dp_status dp_alpha_add_codes(dp_alpha *a, const uint8_t *codes, uint32_t w, uint32_t h, const dp_coverage *settings,
                             uint32_t *index, dp_error *err);

/* Frees everything a holds and zeroes it; NULL is allowed. */
void dp_alpha_free(dp_alpha *a);

/* Resident bytes of the maps and records. */
size_t dp_alpha_bytes(const dp_alpha *a);

/* The texel index of coordinate x (in texels) along a side of n texels. */
static inline uint32_t dp_cov_wrap(float x, uint32_t n, int clamp)
{
    float f = floorf(x);
    if (clamp)
        return !(f > 0.0f) ? 0u : f >= (float)n ? n - 1u : (uint32_t)f;
    float r = x - (float)n * floorf(x / (float)n); /* in [0, n] (n on rounding up) */
    uint32_t i = r >= 0.0f && r < (float)n ? (uint32_t)r : 0u; /* NaN and n go to 0 */
    return i < n ? i : n - 1u;
}

/* The 8-bit code of map m at (u, v), level 0. */
static inline unsigned dp_cov_code(const dp_coverage *m, float u, float v)
{
    uint32_t x = dp_cov_wrap(u * (float)m->w, m->w, m->clamp);
    uint32_t y = dp_cov_wrap((1.0f - v) * (float)m->h, m->h, m->clamp);
    return m->texels[(size_t)y * m->w + x];
}

/* The interpolated UV of a hit with barycentrics (b0, b1, b2). */
static inline void dp_tri_uv_at(const dp_tri_uv *t, float b0, float b1, float b2, float *u, float *v)
{
    *u = b0 * t->u[0] + b1 * t->u[1] + b2 * t->u[2];
    *v = b0 * t->v[0] + b1 * t->v[1] + b2 * t->v[2];
}

/* The code under a crossing of leaf-order triangle tri at barycentrics (b0,
 * b1, b2), with its map in *m; -1 if the triangle is untextured. */
static inline int dp_alpha_code_at(const dp_alpha *a, uint32_t tri, float b0, float b1, float b2,
                                   const dp_coverage **m)
{
    const dp_tri_uv *t = &a->tri[tri];
    if (t->tex == DP_NO_TEX)
        return -1;
    float u, v;
    dp_tri_uv_at(t, b0, b1, b2, &u, &v);
    *m = &a->maps[t->tex];
    return (int)dp_cov_code(*m, u, v);
}

/* Coverage in [0, 1] of leaf-order triangle tri at a crossing (1 if untextured). */
static inline float dp_alpha_coverage(const dp_alpha *a, uint32_t tri, float b0, float b1, float b2)
{
    const dp_coverage *m;
    int c = dp_alpha_code_at(a, tri, b0, b1, b2, &m);
    return c < 0 ? 1.0f : (float)c * (1.0f / 255.0f);
}

/* Nonzero if a camera ray hitting leaf-order triangle tri there sees it. */
static inline int dp_alpha_camera_hit(const dp_alpha *a, uint32_t tri, float b0, float b1, float b2)
{
    const dp_coverage *m;
    int c = dp_alpha_code_at(a, tri, b0, b1, b2, &m);
    return c < 0 || c >= m->camera_min;
}

#endif
