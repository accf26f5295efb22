/* sampling.c - stratified patterns and warps. */
#include "sampling.h"

#include <math.h>

#define DP_PI 3.14159265358979323846f

/* Kensler's hash-based permutation of [0, l): a bijection for each pattern p. */
static uint32_t cmj_permute(uint32_t i, uint32_t l, uint32_t p)
{
    uint32_t w = l - 1;
    w |= w >> 1;
    w |= w >> 2;
    w |= w >> 4;
    w |= w >> 8;
    w |= w >> 16;
    do {
        i ^= p;
        i *= 0xe170893du;
        i ^= p >> 16;
        i ^= (i & w) >> 4;
        i ^= p >> 8;
        i *= 0x0929eb3fu;
        i ^= p >> 23;
        i ^= (i & w) >> 1;
        i *= 1u | p >> 27;
        i *= 0x6935fa69u;
        i ^= (i & w) >> 11;
        i *= 0x74dcb303u;
        i ^= (i & w) >> 2;
        i *= 0x9e501cc3u;
        i ^= (i & w) >> 2;
        i *= 0xc860a3dfu;
        i &= w;
        i ^= i >> 5;
    } while (i >= l);
    return (i + p) % l;
}

static float cmj_randfloat(uint32_t i, uint32_t p)
{
    i ^= p;
    i ^= i >> 17;
    i ^= i >> 10;
    i *= 0xb36534e5u;
    i ^= i >> 12;
    i ^= i >> 21;
    i *= 0x93fc4795u;
    i ^= 0xdf6e307fu;
    i ^= i >> 17;
    i *= 1u | p >> 18;
    return (float)(i >> 8) * 0x1.0p-24f;
}

void dp_cmj(uint32_t s, uint32_t n, uint32_t pattern, float *x, float *y)
{
    if (n <= 1) {
        *x = cmj_randfloat(s, pattern * 0xa399d265u);
        *y = cmj_randfloat(s, pattern * 0x711ad6a5u);
        return;
    }
    uint32_t m = (uint32_t)ceilf(sqrtf((float)n));
    uint32_t k = (n + m - 1) / m;
    /* When n does not fill the m x k grid, a pattern-dependent choice of n of its
     * cells (not always the first n) keeps every cell equally likely: otherwise the
     * unfilled last row would bias the mean (n = 512: E[y] = 0.484). */
    uint32_t c = n == m * k ? s : cmj_permute(s, m * k, pattern * 0x51633e2du);
    uint32_t sx = cmj_permute(c % m, m, pattern * 0xa511e9b3u);
    uint32_t sy = cmj_permute(c / m, k, pattern * 0x63d83595u);
    float jx = cmj_randfloat(c, pattern * 0xa399d265u);
    float jy = cmj_randfloat(c, pattern * 0x711ad6a5u);
    float fx = ((float)(c % m) + ((float)sy + jx) / (float)k) / (float)m;
    float fy = ((float)(c / m) + ((float)sx + jy) / (float)m) / (float)k;
    /* Rounding may reach 1.0f; keep the half-open domain callers rely on. */
    *x = fx < 1.0f ? fx : 0x1.fffffep-1f;
    *y = fy < 1.0f ? fy : 0x1.fffffep-1f;
}

dp_vec3 dp_cosine_hemisphere(float u, float v)
{
    float a = 2.0f * u - 1.0f, b = 2.0f * v - 1.0f;
    float r, phi;
    if (a == 0.0f && b == 0.0f)
        return v3(0.0f, 0.0f, 1.0f);
    if (fabsf(a) > fabsf(b)) {
        r = a;
        phi = (DP_PI / 4.0f) * (b / a);
    } else {
        r = b;
        phi = (DP_PI / 2.0f) - (DP_PI / 4.0f) * (a / b);
    }
    float x = r * cosf(phi), y = r * sinf(phi);
    float z2 = 1.0f - x * x - y * y;
    return v3(x, y, z2 > 0.0f ? sqrtf(z2) : 0.0f);
}

dp_vec3 dp_uniform_cone(float u, float v, float cos_max)
{
    float cz = 1.0f - u * (1.0f - cos_max);
    float sz = sqrtf(fmaxf(0.0f, 1.0f - cz * cz));
    float phi = 2.0f * DP_PI * v;
    return v3(sz * cosf(phi), sz * sinf(phi), cz);
}
