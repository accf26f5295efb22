/* pf_basis.h - directional opacity bases for prefiltered nodes (DESIGN.md).
 *
 * Opacity is symmetric, alpha(w) = alpha(-w), so three cube faces (x, y, z) of
 * 3x3 texels cover every direction: 27 texels. Prefiltering always measures the
 * 27 texels; a basis then stores them as they are (`cube3`, 8-bit), as spherical
 * harmonics of bands 0 and 2 (`sh6`, band 1 vanishes by symmetry), or as one
 * value (`dc`). */
#ifndef DP_PF_BASIS_H
#define DP_PF_BASIS_H

#include <stdint.h>

#include "core/util/vec.h"

#define PF_TEXELS 27

typedef enum pf_basis { PF_CUBE3 = 0, PF_SH6 = 1, PF_DC = 2 } pf_basis;

/* Bytes one node's opacity takes in each basis. */
#define PF_CUBE3_BYTES 27
#define PF_SH6_COEFFS 6
#define PF_SH_SCALE 8192.0f /* int16 fixed point: +-4 with 1.2e-4 steps */

/* Per-ray precomputation: everything about a lookup that depends only on the
 * direction, so evaluating a node costs four byte loads (cube3) or a 6-term
 * dot product (sh6). */
typedef struct pf_lookup {
    uint16_t texel[4];
    float weight[4];
    float sh[PF_SH6_COEFFS];
} pf_lookup;

/* Parses "cube3", "sh6", "dc"; returns -1 otherwise. */
int pf_basis_from_name(const char *name);
const char *pf_basis_name(int basis);

/* Prepares lookups for direction w (need not be unit). */
void pf_lookup_init(pf_lookup *lk, dp_vec3 w);

/* The direction of texel t at face coordinates (u, v) in [-1, 1]^2 of its cell:
 * cell_u, cell_v in [0, 1) pick the point inside the texel. Unit length. */
dp_vec3 pf_texel_dir(int t, float cell_u, float cell_v);

/* Solid angle of texel t (the 27 sum to 2 pi). */
float pf_texel_solid_angle(int t);

/* Evaluations, clamped to [0, 1]. */
float pf_eval_cube3(const uint8_t *texels, const pf_lookup *lk);
float pf_eval_sh6(const int16_t *coeffs, const pf_lookup *lk);
static inline float pf_eval_dc(uint8_t v) { return (float)v * (1.0f / 255.0f); }

/* Fits the stored representations from 27 texel opacities in [0, 1]. */
void pf_fit_cube3(const float alpha[PF_TEXELS], uint8_t out[PF_CUBE3_BYTES]);
void pf_fit_sh6(const float alpha[PF_TEXELS], int16_t out[PF_SH6_COEFFS]);
uint8_t pf_fit_dc(const float alpha[PF_TEXELS]);

/* 8-bit quantisation of an opacity (round to nearest). */
static inline uint8_t pf_quantize(float a)
{
    a = a < 0.0f ? 0.0f : (a > 1.0f ? 1.0f : a);
    return (uint8_t)(a * 255.0f + 0.5f);
}

#endif
