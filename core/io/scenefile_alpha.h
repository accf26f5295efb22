/* scenefile_alpha.h - the alpha-texture sections of a scene file (format
 * version 2; internal to core/io): TXUV, the leaf-order UV records
 * (dp_tri_uv); TXMP, one sf_map per coverage map; TXPX, every map's level-0
 * codes in map order (the pyramid is rebuilt on read). */
#ifndef DP_SCENEFILE_ALPHA_H
#define DP_SCENEFILE_ALPHA_H

#include <stddef.h>
#include <stdint.h>

#include "core/scene/scene_impl.h"

/* One coverage map's settings as stored. */
typedef struct sf_map {
    uint32_t w, h;
    uint8_t camera_min, clamp, mode;
    int8_t channel;
    float cutoff;
    unsigned char sha256[32];
    char source[160];
} sf_map;
_Static_assert(sizeof(sf_map) == 208 && sizeof(dp_tri_uv) == 28, "texture layouts");

/* The TXMP and TXPX contents of a (NULL: none) as malloc'ed arrays the caller
 * frees (never NULL on success, even when empty). Returns DP_OK or DP_ERR_NOMEM. */
dp_status sf_alpha_pack(const dp_alpha *a, sf_map **maps, uint32_t *nmaps, unsigned char **codes, size_t *ncodes);

/* Checks the three sections (nrec records, nmaps maps, ncodes codes) against
 * a file of nt triangles: no records or one per triangle, each naming a map or
 * none, with finite UVs; maps within the loaders' limits whose codes fill
 * TXPX exactly. Returns NULL if sound, else why not. */
const char *sf_alpha_check(const dp_tri_uv *uv, uint64_t nrec, const sf_map *maps, uint64_t nmaps, uint64_t ncodes,
                           uint32_t nt);

/* Copies checked sections into s->alpha (attached to the wide tree once it is
 * built: s->bvh.wide.alpha = &s->alpha when s->alpha.tri). Returns DP_OK or
 * DP_ERR_NOMEM (s keeps what was allocated, for dp_scene_free). */
dp_status sf_alpha_copy(dp_scene *s, const dp_tri_uv *uv, uint32_t nrec, const sf_map *maps, uint32_t nmaps,
                        const uint8_t *codes);

#endif
