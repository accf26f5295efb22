/* pf_basis.c - cube3, sh6 and dc directional opacity: texel geometry, fitting
 * and per-ray evaluation. */
#include "pf_basis.h"

#include <math.h>
#include <string.h>

/* Real SH constants of bands 0 and 2 (DESIGN.md "Working formulas"). */
#define SH_Y00 0.282095f
#define SH_C2A 1.092548f
#define SH_C20 0.315392f
#define SH_C22 0.546274f

static void sh_basis(dp_vec3 w, float y[PF_SH6_COEFFS])
{
    y[0] = SH_Y00;
    y[1] = SH_C2A * w.x * w.y;
    y[2] = SH_C2A * w.y * w.z;
    y[3] = SH_C20 * (3.0f * w.z * w.z - 1.0f);
    y[4] = SH_C2A * w.x * w.z;
    y[5] = SH_C22 * (w.x * w.x - w.y * w.y);
}

int pf_basis_from_name(const char *name)
{
    if (strcmp(name, "cube3") == 0)
        return PF_CUBE3;
    if (strcmp(name, "sh6") == 0)
        return PF_SH6;
    if (strcmp(name, "dc") == 0)
        return PF_DC;
    return -1;
}

const char *pf_basis_name(int basis) { return basis == PF_SH6 ? "sh6" : basis == PF_DC ? "dc" : "cube3"; }

/* Face f's (u, v) axes: the two other axes in cyclic order. */
static inline void face_axes(int f, int *a, int *b)
{
    *a = (f + 1) % 3;
    *b = (f + 2) % 3;
}

static inline dp_vec3 face_dir(int f, float u, float v)
{
    float c[3];
    int a, b;
    face_axes(f, &a, &b);
    c[f] = 1.0f;
    c[a] = u;
    c[b] = v;
    return v3_norm(v3(c[0], c[1], c[2]));
}

dp_vec3 pf_texel_dir(int t, float cell_u, float cell_v)
{
    int f = t / 9, j = (t % 9) / 3, i = t % 3;
    float u = -1.0f + (2.0f * ((float)i + cell_u)) / 3.0f;
    float v = -1.0f + (2.0f * ((float)j + cell_v)) / 3.0f;
    return face_dir(f, u, v);
}

/* Solid angle of the face rectangle [0,u]x[0,v] at unit distance:
 * atan(uv / sqrt(1 + u^2 + v^2)) (the standard cube-map texel formula). */
static double area_element(double u, double v) { return atan2(u * v, sqrt(1.0 + u * u + v * v)); }

float pf_texel_solid_angle(int t)
{
    int j = (t % 9) / 3, i = t % 3;
    double u0 = -1.0 + 2.0 * i / 3.0, u1 = u0 + 2.0 / 3.0;
    double v0 = -1.0 + 2.0 * j / 3.0, v1 = v0 + 2.0 / 3.0;
    return (float)(area_element(u1, v1) - area_element(u0, v1) - area_element(u1, v0) + area_element(u0, v0));
}

void pf_lookup_init(pf_lookup *lk, dp_vec3 w)
{
    w = v3_norm(w);
    float c[3] = {w.x, w.y, w.z};
    int f = 0;
    if (fabsf(c[1]) > fabsf(c[f]))
        f = 1;
    if (fabsf(c[2]) > fabsf(c[f]))
        f = 2;
    if (c[f] < 0.0f) { /* alpha(w) = alpha(-w): fold onto the positive face */
        c[0] = -c[0];
        c[1] = -c[1];
        c[2] = -c[2];
    }
    int a, b;
    face_axes(f, &a, &b);
    float u = c[f] > 0.0f ? c[a] / c[f] : 0.0f, v = c[f] > 0.0f ? c[b] / c[f] : 0.0f;
    /* Texel centres sit at -2/3, 0, 2/3: continuous texel coordinates, clamped at the face edge. */
    float x = (u + 1.0f) * 1.5f - 0.5f, y = (v + 1.0f) * 1.5f - 0.5f;
    x = fminf(fmaxf(x, 0.0f), 2.0f);
    y = fminf(fmaxf(y, 0.0f), 2.0f);
    int i0 = x >= 1.0f ? 1 : 0, j0 = y >= 1.0f ? 1 : 0;
    float fx = x - (float)i0, fy = y - (float)j0;
    int base = f * 9;
    lk->texel[0] = (uint16_t)(base + j0 * 3 + i0);
    lk->texel[1] = (uint16_t)(base + j0 * 3 + i0 + 1);
    lk->texel[2] = (uint16_t)(base + (j0 + 1) * 3 + i0);
    lk->texel[3] = (uint16_t)(base + (j0 + 1) * 3 + i0 + 1);
    lk->weight[0] = (1.0f - fx) * (1.0f - fy);
    lk->weight[1] = fx * (1.0f - fy);
    lk->weight[2] = (1.0f - fx) * fy;
    lk->weight[3] = fx * fy;
    sh_basis(w, lk->sh);
}

float pf_eval_cube3(const uint8_t *texels, const pf_lookup *lk)
{
    float a = lk->weight[0] * texels[lk->texel[0]] + lk->weight[1] * texels[lk->texel[1]] +
              lk->weight[2] * texels[lk->texel[2]] + lk->weight[3] * texels[lk->texel[3]];
    a *= 1.0f / 255.0f;
    return a > 1.0f ? 1.0f : a;
}

float pf_eval_sh6(const int16_t *coeffs, const pf_lookup *lk)
{
    float a = 0.0f;
    for (int k = 0; k < PF_SH6_COEFFS; k++)
        a += (float)coeffs[k] * lk->sh[k];
    a *= 1.0f / PF_SH_SCALE;
    return a < 0.0f ? 0.0f : (a > 1.0f ? 1.0f : a);
}

void pf_fit_cube3(const float alpha[PF_TEXELS], uint8_t out[PF_CUBE3_BYTES])
{
    for (int t = 0; t < PF_TEXELS; t++)
        out[t] = pf_quantize(alpha[t]);
}

void pf_fit_sh6(const float alpha[PF_TEXELS], int16_t out[PF_SH6_COEFFS])
{
    /* Projection by quadrature over the 27 texels; x2 for the antipodal half,
     * where the even band-0/band-2 functions take the same values. */
    double c[PF_SH6_COEFFS] = {0};
    for (int t = 0; t < PF_TEXELS; t++) {
        float y[PF_SH6_COEFFS];
        sh_basis(pf_texel_dir(t, 0.5f, 0.5f), y);
        double w = 2.0 * pf_texel_solid_angle(t) * alpha[t];
        for (int k = 0; k < PF_SH6_COEFFS; k++)
            c[k] += w * y[k];
    }
    for (int k = 0; k < PF_SH6_COEFFS; k++) {
        double q = round(c[k] * PF_SH_SCALE);
        out[k] = (int16_t)(q > 32767 ? 32767 : (q < -32768 ? -32768 : q));
    }
}

uint8_t pf_fit_dc(const float alpha[PF_TEXELS])
{
    double s = 0.0, w = 0.0;
    for (int t = 0; t < PF_TEXELS; t++) {
        double o = pf_texel_solid_angle(t);
        s += o * alpha[t];
        w += o;
    }
    return pf_quantize((float)(s / w));
}
