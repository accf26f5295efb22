/* trilist.h - a growable flat array of triangles with per-triangle opacity.
 *
 * Loaders and procedural generators append to a dp_trilist; degenerate and
 * non-finite triangles are dropped at the door and counted, so nothing later
 * has to check for them. */
#ifndef DP_TRILIST_H
#define DP_TRILIST_H

#include <stddef.h>
#include <stdint.h>

#include "core/util/dp_error.h"
#include "core/util/vec.h"
#include "texture.h"

/* Upper bound on triangles in one scene: keeps memory and index math sane. */
#define DP_MAX_TRIANGLES (64u * 1024u * 1024u)

typedef struct dp_tri {
    dp_vec3 v[3];
    float alpha; /* fraction of light one crossing blocks, in [0, 1] */
} dp_tri;

typedef struct dp_trilist {
    dp_tri *tris;
    uint32_t count;
    uint32_t cap;
    uint32_t degenerate; /* dropped: zero area or non-finite vertices */
    uint32_t limit;      /* 0 means DP_MAX_TRIANGLES */
    dp_tri_uv *uv;       /* parallel to tris once any triangle has an alpha texture, else NULL */
} dp_trilist;

void dp_trilist_init(dp_trilist *l);
void dp_trilist_free(dp_trilist *l);

/* Appends triangle (a, b, c) with opacity alpha; drops it (and counts it in
 * l->degenerate) if it is degenerate or non-finite. Returns DP_OK, or
 * DP_ERR_NOMEM / DP_ERR_TOO_LARGE, in which case nothing is appended. */
dp_status dp_trilist_push(dp_trilist *l, dp_vec3 a, dp_vec3 b, dp_vec3 c, float alpha, dp_error *err);

/* Appends triangle (a, b, c) with opacity alpha and UVs/texture *uv (NULL:
 * untextured), as dp_trilist_push does. */
dp_status dp_trilist_push_uv(dp_trilist *l, dp_vec3 a, dp_vec3 b, dp_vec3 c, float alpha, const dp_tri_uv *uv,
                             dp_error *err);

/* Appends the quad a b c d (two triangles a b c, a c d). */
dp_status dp_trilist_push_quad(dp_trilist *l, dp_vec3 a, dp_vec3 b, dp_vec3 c, dp_vec3 d, float alpha,
                               dp_error *err);

/* Returns nonzero if the triangle has zero area (in float) or a non-finite vertex. */
int dp_tri_is_degenerate(dp_vec3 a, dp_vec3 b, dp_vec3 c);

#endif
