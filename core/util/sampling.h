/* sampling.h - counter-based random streams and stratified sample patterns.
 *
 * Every random number is a pure function of (seed, pixel, camera sample, dimension),
 * never of a thread's history, so images are bit-identical for any thread count. */
#ifndef DP_SAMPLING_H
#define DP_SAMPLING_H

#include <stdint.h>

#include "vec.h"

/* SplitMix64's finaliser: a bijective 64-bit mixer. */
static inline uint64_t dp_mix64(uint64_t z)
{
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

/* A stream keyed by (seed, a, b): the n-th draw is mix64(key + n * golden). */
typedef struct dp_rng {
    uint64_t key;
    uint64_t n;
} dp_rng;

static inline dp_rng dp_rng_make(uint64_t seed, uint64_t a, uint64_t b)
{
    dp_rng r;
    r.key = dp_mix64(dp_mix64(seed ^ 0x6a09e667f3bcc909ull) ^ dp_mix64(a + 0x3c6ef372fe94f82bull) ^
                     dp_mix64(b * 0x9e3779b97f4a7c15ull + 0xa54ff53a5f1d36f1ull));
    r.n = 0;
    return r;
}

static inline uint64_t dp_rng_u64(dp_rng *r) { return dp_mix64(r->key + (++r->n) * 0x9e3779b97f4a7c15ull); }

static inline uint32_t dp_rng_u32(dp_rng *r) { return (uint32_t)(dp_rng_u64(r) >> 32); }

/* A 64-bit hash as a float uniform in [0, 1): its top 24 bits, so 1.0f is
 * never returned. */
static inline float dp_unit_float(uint64_t h) { return (float)(h >> 40) * 0x1.0p-24f; }

/* Uniform in [0, 1) from the stream (dp_unit_float of its next draw). */
static inline float dp_rng_float(dp_rng *r) { return dp_unit_float(dp_rng_u64(r)); }

/* Sample s of a correlated multi-jittered pattern of n points in [0,1)^2
 * (Kensler 2013, "Correlated Multi-Jittered Sampling"): stratified in 2D and in
 * each 1D projection for any n. `pattern` selects an independent scramble. */
void dp_cmj(uint32_t s, uint32_t n, uint32_t pattern, float *x, float *y);

/* Maps [0,1)^2 to a cosine-weighted direction around +z (Malley's method over
 * Shirley's concentric disk map). */
dp_vec3 dp_cosine_hemisphere(float u, float v);

/* Maps [0,1)^2 uniformly (in solid angle) to the cone of half-angle with cosine cos_max around +z. */
dp_vec3 dp_uniform_cone(float u, float v, float cos_max);

#endif
