/* vec.h - small 3-vector math, all inline. */
#ifndef DP_VEC_H
#define DP_VEC_H

#include <math.h>

typedef struct dp_vec3 {
    float x, y, z;
} dp_vec3;

static inline dp_vec3 v3(float x, float y, float z) { dp_vec3 r = {x, y, z}; return r; }
static inline dp_vec3 v3_add(dp_vec3 a, dp_vec3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline dp_vec3 v3_sub(dp_vec3 a, dp_vec3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline dp_vec3 v3_mul(dp_vec3 a, float s) { return v3(a.x * s, a.y * s, a.z * s); }
static inline dp_vec3 v3_hadamard(dp_vec3 a, dp_vec3 b) { return v3(a.x * b.x, a.y * b.y, a.z * b.z); }
static inline float v3_dot(dp_vec3 a, dp_vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline dp_vec3 v3_cross(dp_vec3 a, dp_vec3 b)
{
    return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static inline float v3_len(dp_vec3 a) { return sqrtf(v3_dot(a, a)); }
static inline dp_vec3 v3_norm(dp_vec3 a)
{
    float l = v3_len(a);
    return l > 0.0f ? v3_mul(a, 1.0f / l) : a;
}
static inline dp_vec3 v3_abs(dp_vec3 a) { return v3(fabsf(a.x), fabsf(a.y), fabsf(a.z)); }
static inline dp_vec3 v3_min(dp_vec3 a, dp_vec3 b)
{
    return v3(a.x < b.x ? a.x : b.x, a.y < b.y ? a.y : b.y, a.z < b.z ? a.z : b.z);
}
static inline dp_vec3 v3_max(dp_vec3 a, dp_vec3 b)
{
    return v3(a.x > b.x ? a.x : b.x, a.y > b.y ? a.y : b.y, a.z > b.z ? a.z : b.z);
}
static inline float v3_get(dp_vec3 a, int i) { return i == 0 ? a.x : (i == 1 ? a.y : a.z); }
static inline int v3_finite(dp_vec3 a) { return isfinite(a.x) && isfinite(a.y) && isfinite(a.z); }

/* An orthonormal basis around unit n (Duff et al. 2017, "Building an Orthonormal Basis, Revisited"). */
static inline void v3_basis(dp_vec3 n, dp_vec3 *t, dp_vec3 *b)
{
    float sign = copysignf(1.0f, n.z);
    float a = -1.0f / (sign + n.z);
    float c = n.x * n.y * a;
    *t = v3(1.0f + sign * n.x * n.x * a, sign * c, -sign * n.x);
    *b = v3(c, sign + n.y * n.y * a, -n.y);
}

#endif
