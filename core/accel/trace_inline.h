/* trace_inline.h - the ray/box and ray/triangle kernels shared by the ordinary
 * and the prefiltered traversals (trace.c, trace_pf.c). Internal to core/.
 *
 * Crossings exactly on a shared edge or vertex are assigned to one triangle by a
 * top-left style ownership rule on the edge's direction in the ray's sheared 2D
 * space: both triangles see the same edge with opposite orientation, so exactly
 * one owns it, and an occlusion ray composites that crossing once. */
#ifndef DP_TRACE_INLINE_H
#define DP_TRACE_INLINE_H

#include <math.h>
#if defined(__SSE2__) && !defined(TRACEW_SCALAR)
#include <emmintrin.h>
#define DP_BOX_SSE 1 /* box_interval on four lanes (x, y, z, unused) */
#endif

#include "bvhw.h" /* BVHW_WIDTH: the wide node planes of ray_pre */
#include "trace.h"

/* pbrt's gamma(n) = n u / (1 - n u), u = 2^-24. */
#define DP_GAMMA(n) (((float)(n) * 0x1.0p-24f) / (1.0f - (float)(n) * 0x1.0p-24f))

/* The far-plane scale of the robust slab test (Ize 2013), for every box kernel. */
#define DP_SLAB_FAR_SCALE (1.0f + 2.0f * DP_GAMMA(3))

typedef struct ray_pre {
    dp_vec3 o;
    float inv[3];
    int kx, ky, kz;
    float sx, sy, sz;
    int neg[3];
    /* Wide-node slab planes (bvhw_node, offsets in floats from the node): the
     * entry plane of axis k is hi[k] where the direction is negative, else lo[k],
     * and the exit plane the other; chosen once per ray, not per node visit. */
    int wnear[3], wfar[3];
#ifdef DP_BOX_SSE
    __m128 o4, inv4, neg4; /* o and inv by lane; neg4: all ones where the direction is negative */
#endif
} ray_pre;

/* What follows from the origin, the reciprocals and the signs (p->inv, p->neg set). */
static inline __attribute__((always_inline)) void ray_plane_fields(const dp_ray *r, ray_pre *p)
{
    p->o = r->o;
    for (int i = 0; i < 3; i++) {
        p->wnear[i] = (p->neg[i] ? 3 * BVHW_WIDTH : 0) + i * BVHW_WIDTH;
        p->wfar[i] = (p->neg[i] ? 0 : 3 * BVHW_WIDTH) + i * BVHW_WIDTH;
    }
#ifdef DP_BOX_SSE
    p->o4 = _mm_setr_ps(r->o.x, r->o.y, r->o.z, 0.0f);
    p->inv4 = _mm_setr_ps(p->inv[0], p->inv[1], p->inv[2], 0.0f);
    p->neg4 = _mm_castsi128_ps(_mm_setr_epi32(-p->neg[0], -p->neg[1], -p->neg[2], 0));
#endif
}

static inline void ray_prepare(const dp_ray *r, ray_pre *p)
{
    float d[3] = {r->d.x, r->d.y, r->d.z};
    for (int i = 0; i < 3; i++) {
        p->inv[i] = 1.0f / d[i]; /* +-inf for a zero component; the slab test copes */
        p->neg[i] = signbit(d[i]) != 0;
    }
    ray_plane_fields(r, p);
    int kz = 0;
    if (fabsf(d[1]) > fabsf(d[kz]))
        kz = 1;
    if (fabsf(d[2]) > fabsf(d[kz]))
        kz = 2;
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    if (d[kz] < 0.0f) { /* keep the winding of the sheared space */
        int t = kx;
        kx = ky;
        ky = t;
    }
    p->kx = kx;
    p->ky = ky;
    p->kz = kz;
    p->sx = d[kx] / d[kz];
    p->sy = d[ky] / d[kz];
    p->sz = 1.0f / d[kz];
}

/* The part of ray_prepare that depends on the direction alone (trace.h's
 * dp_ray_dir), which many rays along one direction share: ray_prepare's own
 * values, so a ray set up from it (ray_prepare_dir) is the same bits. */
static inline void ray_dir_prepare(dp_vec3 dir, dp_ray_dir *out)
{
    dp_ray r = {.o = {0.0f, 0.0f, 0.0f}, .d = dir};
    ray_pre p;
    ray_prepare(&r, &p);
    for (int i = 0; i < 3; i++) {
        out->inv[i] = p.inv[i];
        out->neg[i] = p.neg[i];
    }
    out->kx = p.kx;
    out->ky = p.ky;
    out->kz = p.kz;
    out->sx = p.sx;
    out->sy = p.sy;
    out->sz = p.sz;
}

/* A ray's set-up from its origin and its direction's (ray_dir_prepare): what
 * ray_prepare computes, without the divisions. */
static inline void ray_prepare_dir(const dp_ray *r, const dp_ray_dir *pd, ray_pre *p)
{
    for (int i = 0; i < 3; i++) {
        p->inv[i] = pd->inv[i];
        p->neg[i] = pd->neg[i];
    }
    ray_plane_fields(r, p);
    p->kx = pd->kx;
    p->ky = pd->ky;
    p->kz = pd->kz;
    p->sx = pd->sx;
    p->sy = pd->sy;
    p->sz = pd->sz;
}

/* Does the edge p -> q (sheared 2D coordinates) belong to a triangle whose
 * determinant has the sign of det? Top-left rule on the oriented direction. */
static inline int edge_owned(float det, float px, float py, float qx, float qy)
{
    float ex = qx - px, ey = qy - py;
    if (det < 0.0f) {
        ex = -ex;
        ey = -ey;
    }
    return ey > 0.0f || (ey == 0.0f && ex > 0.0f);
}

/* Watertight intersection. On a hit with 0 < t < tmax returns 1 and fills t, b*. */
static inline int tri_hit(const ray_pre *r, const dp_tri *tri, float tmax, dp_hit *h)
{
    const int kx = r->kx, ky = r->ky, kz = r->kz;
    float a[3] = {tri->v[0].x - r->o.x, tri->v[0].y - r->o.y, tri->v[0].z - r->o.z};
    float b[3] = {tri->v[1].x - r->o.x, tri->v[1].y - r->o.y, tri->v[1].z - r->o.z};
    float c[3] = {tri->v[2].x - r->o.x, tri->v[2].y - r->o.y, tri->v[2].z - r->o.z};
    float ax = a[kx] - r->sx * a[kz], ay = a[ky] - r->sy * a[kz];
    float bx = b[kx] - r->sx * b[kz], by = b[ky] - r->sy * b[kz];
    float cx = c[kx] - r->sx * c[kz], cy = c[ky] - r->sy * c[kz];
    float u = cx * by - cy * bx;
    float v = ax * cy - ay * cx;
    float w = bx * ay - by * ax;
    if (u == 0.0f || v == 0.0f || w == 0.0f) {
        /* Products of floats are exact in double: the sign is then right. */
        u = (float)((double)cx * by - (double)cy * bx);
        v = (float)((double)ax * cy - (double)ay * cx);
        w = (float)((double)bx * ay - (double)by * ax);
    }
    if ((u < 0.0f || v < 0.0f || w < 0.0f) && (u > 0.0f || v > 0.0f || w > 0.0f))
        return 0;
    float det = u + v + w;
    if (det == 0.0f)
        return 0;
    if (u == 0.0f && !edge_owned(det, bx, by, cx, cy))
        return 0;
    if (v == 0.0f && !edge_owned(det, cx, cy, ax, ay))
        return 0;
    if (w == 0.0f && !edge_owned(det, ax, ay, bx, by))
        return 0;
    float az = r->sz * a[kz], bz = r->sz * b[kz], cz = r->sz * c[kz];
    float t = u * az + v * bz + w * cz;
    if (det < 0.0f) {
        t = -t;
        det = -det;
        u = -u;
        v = -v;
        w = -w;
    }
    if (!(t > 0.0f) || !(t < tmax * det))
        return 0;
    float inv = 1.0f / det;
    h->t = t * inv;
    /* Reject t within its own rounding error of 0 (pbrt-v4, Section 6.8.4): with
     * the origin offset this keeps a ray from re-hitting the surface it leaves,
     * even off large triangles whose sheared coordinates carry big errors. */
    float max_zt = fmaxf(fabsf(az), fmaxf(fabsf(bz), fabsf(cz)));
    float max_xt = fmaxf(fabsf(ax), fmaxf(fabsf(bx), fabsf(cx)));
    float max_yt = fmaxf(fabsf(ay), fmaxf(fabsf(by), fabsf(cy)));
    /* pbrt bounds the sheared x error by gamma(5)(max|x'| + max|z'|); the z term
     * comes from the shear x' = x - Sx z, so it is scaled by |Sx| here (0 for an
     * axis-aligned ray), which keeps the bound from rejecting real hits on
     * slivers far from the origin. */
    float max_az = fmaxf(fabsf(a[kz]), fmaxf(fabsf(b[kz]), fabsf(c[kz])));
    float dz = DP_GAMMA(3) * max_zt;
    float dx = DP_GAMMA(5) * (max_xt + 2.0f * fabsf(r->sx) * max_az);
    float dy = DP_GAMMA(5) * (max_yt + 2.0f * fabsf(r->sy) * max_az);
    float de = 2.0f * (DP_GAMMA(2) * max_xt * max_yt + dy * max_xt + dx * max_yt);
    float max_e = fmaxf(fabsf(u), fmaxf(fabsf(v), fabsf(w)));
    float dt = 3.0f * (DP_GAMMA(3) * max_e * max_zt + de * max_zt + dz * max_e) * inv;
    if (!(h->t > dt))
        return 0;
    h->b0 = u * inv;
    h->b1 = v * inv;
    h->b2 = w * inv;
    return h->t < tmax;
}

#ifdef DP_BOX_SSE
/* box_interval (below) of the box held in registers: bmin, bmax = (x, y, z, ignored). */
static inline int box_interval4(const ray_pre *r, __m128 bmin, __m128 bmax, float *t0, float *t1)
{
    /* The same operations as box_interval's loop, lane by lane, and the same
     * order of the running max/min (max_ss(a, b) = a > b ? a : b keeps b for a
     * NaN a), so the same bits. The fourth lane is never read back. */
    __m128 lo = _mm_mul_ps(_mm_sub_ps(bmin, r->o4), r->inv4);
    __m128 hi = _mm_mul_ps(_mm_sub_ps(bmax, r->o4), r->inv4);
    __m128 near = _mm_or_ps(_mm_andnot_ps(r->neg4, lo), _mm_and_ps(r->neg4, hi));
    __m128 far = _mm_mul_ps(_mm_or_ps(_mm_andnot_ps(r->neg4, hi), _mm_and_ps(r->neg4, lo)),
                            _mm_set1_ps(DP_SLAB_FAR_SCALE));
    __m128 n = _mm_max_ss(near, _mm_set_ss(-INFINITY));
    n = _mm_max_ss(_mm_shuffle_ps(near, near, 1), n);
    n = _mm_max_ss(_mm_shuffle_ps(near, near, 2), n);
    __m128 f = _mm_min_ss(far, _mm_set_ss(INFINITY));
    f = _mm_min_ss(_mm_shuffle_ps(far, far, 1), f);
    f = _mm_min_ss(_mm_shuffle_ps(far, far, 2), f);
    float lo_t = _mm_cvtss_f32(n), hi_t = _mm_cvtss_f32(f);
    *t0 = lo_t;
    *t1 = hi_t;
    return lo_t <= hi_t;
}
#endif

/* Raw slab interval [t0, t1] of the box (NaN-safe); 0 if the line misses it.
 * Reads four floats at bmin and at bmax (x, y, z and one it ignores: every
 * caller's boxes sit inside a larger record). */
static inline int box_interval(const ray_pre *r, const float bmin[3], const float bmax[3], float *t0, float *t1)
{
#ifdef DP_BOX_SSE
    return box_interval4(r, _mm_loadu_ps(bmin), _mm_loadu_ps(bmax), t0, t1);
#else
    const float o[3] = {r->o.x, r->o.y, r->o.z};
    float lo_t = -INFINITY, hi_t = INFINITY;
    for (int i = 0; i < 3; i++) {
        float lo = (bmin[i] - o[i]) * r->inv[i], hi = (bmax[i] - o[i]) * r->inv[i];
        if (r->neg[i]) {
            float t = lo;
            lo = hi;
            hi = t;
        }
        hi *= DP_SLAB_FAR_SCALE;
        lo_t = lo > lo_t ? lo : lo_t;
        hi_t = hi < hi_t ? hi : hi_t;
    }
    *t0 = lo_t;
    *t1 = hi_t;
    return lo_t <= hi_t;
#endif
}

/* Composites the leaf's triangles into *T (all but `skip`). Returns 1 when T fell
 * below DP_T_CUTOFF (then *T = 0 and the ray is done). Counts tests in *tests. */
static inline int leaf_transmittance(const dp_bvh *bvh, const bvh_node *nd, const ray_pre *r, uint32_t skip,
                                     float tmax, float *T, uint64_t *tests)
{
    for (uint32_t i = nd->first; i < nd->first + nd->count; i++) {
        dp_hit h;
        (*tests)++;
        if (i != skip && tri_hit(r, &bvh->tris[i], tmax, &h)) {
            float a = bvh->tris[i].alpha;
            if (bvh->wide.alpha) /* an alpha-textured card: opacity x coverage (texture.h) */
                a *= dp_alpha_coverage(bvh->wide.alpha, i, h.b0, h.b1, h.b2);
            *T *= 1.0f - a;
            if (*T < DP_T_CUTOFF) {
                *T = 0.0f;
                return 1;
            }
        }
    }
    return 0;
}

/* Slab test clamped to the ray's extent: entry distance in *tnear, or 0 if the
 * box is missed within (0, tmax). */
static inline int box_hit(const ray_pre *r, const float bmin[3], const float bmax[3], float tmax, float *tnear)
{
    float t0, t1;
    int hit = box_interval(r, bmin, bmax, &t0, &t1);
    t0 = t0 > 0.0f ? t0 : 0.0f;
    t1 = t1 < tmax ? t1 : tmax;
    *tnear = t0;
    return hit && t0 <= t1;
}
#endif
