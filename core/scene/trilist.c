/* trilist.c - the growable triangle array: degenerate triangles are dropped on
 * the way in, growth doubles up to the list's limit, failures change nothing. */
#include "trilist.h"

#include <math.h>
#include <stdlib.h>

/* First allocation, in triangles: small enough for tiny scenes, big enough to
 * skip the first few doublings. */
#define DP_TRILIST_MIN_CAP 256u

/* Zeroes l: empty, no storage, default limit. */
void dp_trilist_init(dp_trilist *l)
{
    l->tris = NULL;
    l->count = 0;
    l->cap = 0;
    l->degenerate = 0;
    l->limit = 0;
    l->uv = NULL;
}

/* Frees the storage and leaves l empty (limit kept), so a second free is harmless. */
void dp_trilist_free(dp_trilist *l)
{
    uint32_t limit = l->limit;
    free(l->tris);
    free(l->uv);
    dp_trilist_init(l);
    l->limit = limit;
}

/* The limit in force: 0 and anything above the global bound mean the global bound. */
static uint32_t effective_limit(const dp_trilist *l)
{
    return (l->limit == 0 || l->limit > DP_MAX_TRIANGLES) ? DP_MAX_TRIANGLES : l->limit;
}

/* Nonzero if the triangle has a non-finite vertex or its edge cross product has
 * zero (or overflowing) length in float: the renderer normalises that very
 * vector, so anything it cannot normalise is useless geometry. Collinear and
 * repeated vertices land here too. */
int dp_tri_is_degenerate(dp_vec3 a, dp_vec3 b, dp_vec3 c)
{
    if (!v3_finite(a) || !v3_finite(b) || !v3_finite(c))
        return 1;
    dp_vec3 n = v3_cross(v3_sub(b, a), v3_sub(c, a));
    float len2 = v3_dot(n, n);
    /* Written so that NaN (inf - inf in an edge) also counts as degenerate. */
    return !(len2 > 0.0f && isfinite(len2));
}

/* Makes room for one more triangle; on failure l is untouched. */
static dp_status grow(dp_trilist *l, dp_error *err)
{
    uint32_t limit = effective_limit(l);
    if (l->count >= limit)
        return dp_fail(err, DP_ERR_TOO_LARGE, "geometry", "scene exceeds %u triangles", (unsigned)limit);
    if (l->count < l->cap)
        return DP_OK;
    /* Double, but never past the limit: the limit is what bounds memory. */
    uint32_t cap = l->cap < DP_TRILIST_MIN_CAP ? DP_TRILIST_MIN_CAP
                   : l->cap > limit / 2u        ? limit
                                                : l->cap * 2u;
    if (cap > limit)
        cap = limit;
    size_t bytes = (size_t)cap * sizeof(dp_tri);
    if (bytes / sizeof(dp_tri) != cap) /* only possible with a 32-bit size_t */
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "triangle list of %u triangles does not fit in memory",
                       (unsigned)cap);
    dp_tri *tris = realloc(l->tris, bytes);
    if (!tris)
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory growing the triangle list to %u triangles",
                       (unsigned)cap);
    l->tris = tris;
    if (l->uv) {
        dp_tri_uv *uv = realloc(l->uv, (size_t)cap * sizeof *uv);
        if (!uv) /* tris grew, cap did not: the list is as it was */
            return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory growing the UV list to %u triangles",
                           (unsigned)cap);
        l->uv = uv;
    }
    l->cap = cap;
    return DP_OK;
}

/* Starts the UV array: every triangle so far untextured. */
static dp_status start_uv(dp_trilist *l, dp_error *err)
{
    l->uv = malloc((size_t)(l->cap ? l->cap : 1) * sizeof *l->uv);
    if (!l->uv)
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory for the UVs of %u triangles", l->cap);
    for (uint32_t i = 0; i < l->count; i++)
        l->uv[i] = (dp_tri_uv){{0, 0, 0}, {0, 0, 0}, DP_NO_TEX};
    return DP_OK;
}

/* Appends (a, b, c, alpha) or counts it as dropped; see trilist.h. */
dp_status dp_trilist_push(dp_trilist *l, dp_vec3 a, dp_vec3 b, dp_vec3 c, float alpha, dp_error *err)
{
    return dp_trilist_push_uv(l, a, b, c, alpha, NULL, err);
}

/* Appends (a, b, c, alpha, uv) or counts it as dropped; see trilist.h. */
dp_status dp_trilist_push_uv(dp_trilist *l, dp_vec3 a, dp_vec3 b, dp_vec3 c, float alpha, const dp_tri_uv *uv,
                             dp_error *err)
{
    /* Callers validate opacity against the request; a non-finite one here is a bug. */
    if (!isfinite(alpha))
        return dp_fail(err, DP_ERR_INTERNAL, "geometry", "triangle opacity is not finite");
    if (dp_tri_is_degenerate(a, b, c)) {
        if (l->degenerate < UINT32_MAX) /* saturate: it is a statistic */
            l->degenerate++;
        return DP_OK;
    }
    dp_status st = grow(l, err);
    if (st == DP_OK && uv && uv->tex != DP_NO_TEX && !l->uv)
        st = start_uv(l, err);
    if (st != DP_OK)
        return st;
    if (l->uv)
        l->uv[l->count] = uv ? *uv : (dp_tri_uv){{0, 0, 0}, {0, 0, 0}, DP_NO_TEX};
    dp_tri *t = &l->tris[l->count++];
    t->v[0] = a;
    t->v[1] = b;
    t->v[2] = c;
    t->alpha = alpha;
    return DP_OK;
}

/* Appends the two halves of quad a b c d; all or nothing. */
dp_status dp_trilist_push_quad(dp_trilist *l, dp_vec3 a, dp_vec3 b, dp_vec3 c, dp_vec3 d, float alpha,
                               dp_error *err)
{
    uint32_t count = l->count, degenerate = l->degenerate;
    dp_status st = dp_trilist_push(l, a, b, c, alpha, err);
    if (st == DP_OK)
        st = dp_trilist_push(l, a, c, d, alpha, err);
    if (st != DP_OK) {
        /* The first half may have gone in: take it back so failure appends nothing. */
        l->count = count;
        l->degenerate = degenerate;
    }
    return st;
}
