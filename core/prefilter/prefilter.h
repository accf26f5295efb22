/* prefilter.h - prefiltered directional opacity for every BVH node (Lacewell,
 * Burley, Boulos, Shirley 2008) and the classification that keeps connected,
 * closed geometry from leaking light.
 *
 * All data live in flat per-node arrays indexed like bvh->nodes, so they can be
 * written to a file and mapped back. */
#ifndef DP_PREFILTER_H
#define DP_PREFILTER_H

#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <math.h>

#include "core/accel/bvh.h"
#include "core/util/dp_error.h"
#include "pf_basis.h"
#include "core/accel/trace.h"

enum { PF_CLASSIFY_AUTO = 0, PF_CLASSIFY_TRANSLUCENT = 1, PF_CLASSIFY_OPAQUE = 2 };
enum { PF_METHOD_ESTIMATE = 0, PF_METHOD_MEASURE = 1, PF_METHOD_AUTO = 2 };
/* auto: a node below h_c is measured by rays where the largest texel gap between
 * its pieces' summed coverage and the independence product exceeds this (how far
 * their arrangement could move the estimate), estimated elsewhere. */
#define PF_AUTO_GAP 0.05f
#define PF_FLAG_OPAQUE 1u  /* holds part of a solid: rays never stop here, they descend */
#define PF_FLAG_MEASURE 2u /* its children split a solid: measured from triangles, not composed */

#define PF_MAX_SAMPLES 16
#define PF_MAX_HC 16

/* What determines the prefiltered data (so it goes into a scene's content hash). */
typedef struct pf_build_params {
    int basis;    /* PF_CUBE3, PF_SH6, PF_DC */
    int classify; /* PF_CLASSIFY_* */
    int method;   /* below h_c: PF_METHOD_ESTIMATE (per-triangle projected area), _MEASURE (rays)
                   * or _AUTO (the estimate where the arrangement cannot matter, rays elsewhere) */
    int hc;       /* correlation height: nodes of height < hc come from their triangles, above by composition */
    int samples;  /* k: k x k jittered rays (or directions) per texel */
} pf_build_params;

typedef struct dp_prefilter {
    pf_build_params params;
    uint32_t nnodes;
    uint8_t *alpha8;   /* per node, cube3: 27 texels and its gradient (PF_CUBE3_STRIDE bytes); dc: 1 and
                        * its gradient (PF_DC_STRIDE); NULL for sh6 */
    int16_t *sh;       /* sh6, per node: 6 coefficients, then its gradient (PF_SH6_STRIDE int16); NULL otherwise */
    uint8_t *flags;    /* PF_FLAG_* per node */
    uint8_t *height;   /* 0 for leaves */
    /* A node's stop bound: the smallest squared diagonal of a node in its
     * subtree (itself included) that is not opaque, +inf if none: no cone
     * narrower than that can stop anywhere below. Traversal reads it only for
     * the wide tree's children and its root, so only those are kept (pf_build
     * computes every node's and keeps these; a scene file holds these). */
    float *stopw;      /* per wide node, W floats: the stop bound of the BVH2 node each child slot
                        * stands for (+inf for an empty slot), so a traversal tests all of a node's
                        * children at once */
    uint32_t nwide;    /* wide nodes stopw covers */
    float root_stop_d2;/* the stop bound of the wide tree's root (bvhw.root_ref) */
    uint32_t translucent_nodes, opaque_nodes;
    uint32_t solid_components; /* closed connected pieces found by classification */
    uint32_t measured_nodes;   /* nodes whose opacity was measured by rays (this build; 0 once read from a file) */
    double seconds;
} dp_prefilter;

/* The defaults: cube3, classify auto, method auto, h_c 2, 2x2 samples (measured best accuracy per second). */
void pf_default_params(pf_build_params *p);

/* Computes node opacities for bvh with `threads` threads; the result does not
 * depend on the thread count. Returns DP_OK, DP_ERR_NOMEM or DP_ERR_CANCELLED
 * (then *pf is zeroed). */
dp_status pf_build(dp_prefilter *pf, const dp_bvh *bvh, const pf_build_params *p, int threads,
                   const atomic_int *cancel, dp_error *err);

/* Parses "estimate", "measure", "auto"; returns -1 otherwise. */
int pf_method_from_name(const char *name);
const char *pf_method_name(int method);

/* Frees the arrays and zeroes *pf. */
void pf_free(dp_prefilter *pf);

/* Resident bytes of the per-node arrays (stopw's included). */
size_t pf_bytes(const dp_prefilter *pf);

/* Bytes per BVH2 node: the chosen basis's record (opacities and gradient: cube3 30, sh6 16,
 * dc 4) plus flags and height. */
size_t pf_bytes_per_node(int basis);

/* A node's record holds its opacity and, right after, its gradient
 * (PF_GRAD_BYTES, below): a stop reads both, and from one place they come in
 * one or two cache lines (a separate array cost the bush's prefiltered shadow
 * rays 20-28% more CPU, a miss per stop). */
#define PF_GRAD_BYTES 3
#define PF_CUBE3_STRIDE (PF_CUBE3_BYTES + PF_GRAD_BYTES) /* bytes */
#define PF_DC_STRIDE (1 + PF_GRAD_BYTES)                 /* bytes */
#define PF_SH6_STRIDE 8 /* int16: the 6 coefficients, then the gradient's bytes and one spare (0) */

/* Bytes of alpha8 per node for basis cube3 or dc. */
static inline size_t pf_a8_stride(int basis) { return basis == PF_DC ? PF_DC_STRIDE : PF_CUBE3_STRIDE; }

/* Node n's gradient (PF_GRAD_BYTES int8, pf_grad_weight), in its record. */
static inline int8_t *pf_node_grad(const dp_prefilter *pf, uint32_t n)
{
    switch (pf->params.basis) {
    case PF_SH6: return (int8_t *)(pf->sh + (size_t)n * PF_SH6_STRIDE + PF_SH6_COEFFS);
    case PF_DC: return (int8_t *)(pf->alpha8 + (size_t)n * PF_DC_STRIDE + 1);
    default: return (int8_t *)(pf->alpha8 + (size_t)n * PF_CUBE3_STRIDE + PF_CUBE3_BYTES);
    }
}

/* Opacity of node n in the direction prepared in lk. */
static inline float pf_node_alpha(const dp_prefilter *pf, uint32_t n, const pf_lookup *lk)
{
    switch (pf->params.basis) {
    case PF_SH6: return pf_eval_sh6(pf->sh + (size_t)n * PF_SH6_STRIDE, lk);
    case PF_DC: return pf_eval_dc(pf->alpha8[(size_t)n * PF_DC_STRIDE]);
    default: return pf_eval_cube3(pf->alpha8 + (size_t)n * PF_CUBE3_STRIDE, lk);
    }
}

/* How a stop composites a node: PF_TRANSMIT_CHORD, T *= (1 - alpha)^(l / lbar)
 * with l the ray's chord through the box and lbar = V / A_B(w) the mean chord
 * (Cauchy), so a ray grazing a corner sees less of the node than one through its
 * middle (the node as an exponential medium, as foliage is); PF_TRANSMIT_GRADIENT
 * (the default), the same with the chord weighted by the node's density at the
 * chord's midpoint over its mean (pf_grad_weight): a linear fit of where in the
 * box its triangles block, so a ray through the dense base of grass blades sees
 * more of the node than one through their tips; PF_TRANSMIT_FLAT, T *= 1 -
 * alpha, the paper's. Flat boxes (a zero extent) composite flat in every mode. */
enum { PF_TRANSMIT_CHORD = 0, PF_TRANSMIT_FLAT = 1, PF_TRANSMIT_GRADIENT = 2 };

/* A node's gradient: 3 int8 in its record, u_a = g_a / 127 for the axes a. The
 * node's triangles' blocking (area x opacity x mean coverage) has its centroid
 * at offset c_a from the box's centre; a density linear in position with that
 * centroid is rho(p) = rho0 (1 + sum_a u_a (2 (p_a - lo_a) / e_a - 1)) with
 * u_a = c_a / (e_a / 6) (e / 6: the largest offset a linear density that stays
 * >= 0 has), scaled down so that sum |u_a| <= 1 (rho >= 0 in the whole box). */
#define PF_GRAD_SCALE 127.0f

/* Where a ray may stop: PF_STOP_ALL, at any BVH2 level (the wide tree's
 * children, the levels folded into its nodes and the nodes packed into its
 * blocks); PF_STOP_WIDE, at the wide tree's children only, so sizes step by
 * about 2x in diagonal between the levels a ray chooses from, and a node's
 * visit makes no stop test inside it (README, "Which levels a ray stops at"). */
enum { PF_STOP_ALL = 0, PF_STOP_WIDE = 1 };

/* prefilter.lambda "auto": each effect's lambda is chosen among
 * PF_LAMBDA_CANDIDATES by a calibration render of the scene (core/render/
 * lambda_auto.h), at the first render that asks for it. */
#define PF_LAMBDA_AUTO (-1.0f)
#define PF_LAMBDA_NCAND 3

/* One effect's calibration (lambda_auto.c): for each candidate lambda, on the
 * same camera samples and two independent sets of light samples, the image's
 * per-pixel noise variance, its mean and per-pixel systematic difference from
 * lambda 1, and a cost per occlusion ray (pf_lambda_work); and the same for
 * the exact render (no stops: the ordinary traversal). */
typedef struct pf_lambda_cal {
    int valid;           /* measured (else: not yet, or it could not be) */
    int tried;           /* a calibration ran (valid or not): a failed one is not run again per render */
    int spp, rays;       /* the calibration render's */
    float lambda[PF_LAMBDA_NCAND];
    double noise2[PF_LAMBDA_NCAND]; /* mean over pixels of (x1 - x2)^2 / 2 */
    double shift[PF_LAMBDA_NCAND];  /* mean over pixels of x - x(lambda 1) */
    double sys2[PF_LAMBDA_NCAND];   /* mean of (x1 - a1)(x2 - a2), >= 0: the part of that difference the
                                     * light samples do not average away */
    double cost[PF_LAMBDA_NCAND];   /* work per occlusion ray (pf_lambda_work) */
    double exact_noise2, exact_cost; /* the exact render's (exact_cost 0: not measured) */
    double seconds;      /* wall time of the calibration */
} pf_lambda_cal;

/* Traversal-time parameters: they change which nodes a ray stops at and how it
 * composites them, not the data. */
typedef struct pf_traverse_params {
    float lambda;     /* stop at a node whose diagonal is <= the cone width at entry / lambda (0: never;
                       * PF_LAMBDA_AUTO: chosen per effect, resolved by dp_render) */
    float band;       /* blend over r = diag / (lambda w) in (1 - band, 1): stop with probability (1 - r) / band
                       * (one draw per ray: pf_blend_scale) */
    int min_height;   /* never stop below this node height (0: leaves may stop) */
    int transmittance; /* PF_TRANSMIT_CHORD or PF_TRANSMIT_FLAT */
    float near;        /* stop only at a node at least near x its diagonal from the origin (t0 >= near d);
                        * PF_NEAR_EFFECT: the effect's default (pf_near_for_effect) */
    int stop_levels;   /* PF_STOP_ALL or PF_STOP_WIDE */
} pf_traverse_params;

/* near's default: shadow rays keep clear of the nodes next to their origin
 * (PF_NEAR_SHADOW diagonals), AO rays do not (their short reach leaves few
 * nodes to stop at beyond that): README "Stops near the origin". */
#define PF_NEAR_EFFECT (-1.0f)
#define PF_NEAR_SHADOW 2.0f
#define PF_NEAR_MAX 16.0

/* Parses "chord", "flat", "gradient"; returns -1 otherwise. */
int pf_transmittance_from_name(const char *name);
const char *pf_transmittance_name(int t);
/* "all" / "wide" and back (-1 for another name). */
int pf_stop_levels_from_name(const char *name);
const char *pf_stop_levels_name(int l);

/* The chord ratio l / lbar itself, capped to [0, 16]; NaN when it is undefined
 * (a zero extent, a negative or NaN chord), where a stop composites flat.
 * l / lbar = (t1 - t0) |d| A_B(d / |d|) / V = (t1 - t0) sum_i |d_i| / e_i
 * (independent of |d|). A chord can be several mean chords long (a thin slab
 * seen edge on), never unboundedly: the cap at 16, where (1 - alpha)^16 is
 * already dark, also bounds what rounding can do to a nearly flat box.
 * Inline, as the next two: they are a stop's cost, in every ISA path's loop. */
static inline float pf_chord_ratio(const float e[3], dp_vec3 d, float t0, float t1)
{
    if (!(e[0] > 0.0f && e[1] > 0.0f && e[2] > 0.0f))
        return NAN;
    float x = (t1 - t0) * (fabsf(d.x) / e[0] + fabsf(d.y) / e[1] + fabsf(d.z) / e[2]);
    if (!(x >= 0.0f))
        return NAN;
    return x < 16.0f ? x : 16.0f;
}

/* y^x for y in [2^-24, 1] (1 - alpha for a float alpha < 1) and x in [0, 16]:
 * exp2(x log2 y), both computed here rather than by libm, so a stop costs no
 * calls and gives the same bits on every path and every CPU (glibc picks its
 * exp2f and log2f by the CPU at run time). In double, so the float result is
 * within its last bit (test_pf_chord.c; libm's float formula is not: its
 * exponent is rounded to a float first). log2 y = e + log2 m with m in
 * [sqrt(1/2), sqrt 2), ln m = 2 atanh s, s = (m - 1) / (m + 1), |s| < 0.172,
 * to s^11 (the rest below 1e-11 of it); 2^z = 2^n 2^f with |f| <= 1/2 and
 * e^(f ln 2) to degree 8 (the rest below 3e-10). 0 below 2^-126 (T is cut off
 * at 1e-4 long before). No data-dependent branch: m and f move by selects. */
static inline float pf_pow_unit(float y, float x)
{
    uint32_t b;
    memcpy(&b, &y, sizeof b);
    int e = (int)(b >> 23) - 127;
    b = (b & 0x007fffffu) | 0x3f800000u;
    float mf;
    memcpy(&mf, &b, sizeof mf);
    const int up = mf > 1.41421356f;
    const double m = up ? 0.5 * (double)mf : (double)mf;
    e += up;
    const double s = (m - 1.0) / (m + 1.0), s2 = s * s;
    const double ln =
        2.0 * s * (1.0 + s2 * (1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0 + s2 * (1.0 / 11.0))))));
    const double z = (double)x * ((double)e + ln * 1.4426950408889634);
    if (!(z > -126.0))
        return 0.0f;
    int n = (int)z; /* toward 0: z - n in (-1, 0] */
    double f = z - (double)n;
    const int down = f < -0.5;
    f = down ? f + 1.0 : f;
    n -= down;
    const double u = f * 0.6931471805599453;
    const double p =
        1.0 + u * (1.0 + u * (1.0 / 2 + u * (1.0 / 6 + u * (1.0 / 24 + u * (1.0 / 120 + u * (1.0 / 720 +
                                                                                       u * (1.0 / 5040 + u * (1.0 / 40320))))))));
    const uint64_t sb = (uint64_t)(n + 1023) << 52;
    double scale;
    memcpy(&scale, &sb, sizeof scale);
    return (float)(p * scale);
}

/* The density weight of the gradient rule: rho at the midpoint of the ray's
 * chord (o + d (t0 + t1) / 2, clamped into the box lo + [0, e]) over rho0, for
 * a node of gradient g (PF_GRAD_BYTES), >= 0 (a NaN place counts as the
 * box's low face). */
static inline float pf_grad_weight(const int8_t g[PF_GRAD_BYTES], const float lo[3], const float e[3], dp_vec3 o,
                                   dp_vec3 d, float t0, float t1)
{
    /* 2 s - 1 = (2 m - 2 lo - e) / e for the midpoint's place s in [0, 1] along an axis */
    const float t2 = t0 + t1; /* 2 tm */
    float r[3] = {(2.0f * o.x + d.x * t2 - (2.0f * lo[0] + e[0])) / e[0],
                  (2.0f * o.y + d.y * t2 - (2.0f * lo[1] + e[1])) / e[1],
                  (2.0f * o.z + d.z * t2 - (2.0f * lo[2] + e[2])) / e[2]};
    float f = PF_GRAD_SCALE;
    for (int a = 0; a < 3; a++) {
        const float c = r[a] > -1.0f ? (r[a] < 1.0f ? r[a] : 1.0f) : -1.0f; /* e[a] > 0: pf_chord_ratio checked */
        f += (float)g[a] * c;
    }
    f *= 1.0f / PF_GRAD_SCALE;
    return f > 0.0f ? f : 0.0f;
}

/* Transmittance of a stop at a node of opacity alpha whose box is lo + [0, e]
 * (gradient g), crossed by a ray o + t d over [t0, t1]: the rule above.
 * Always in [0, 1]. */
static inline float pf_stop_transmittance(int mode, float alpha, const float lo[3], const float e[3],
                                          const int8_t g[PF_GRAD_BYTES], dp_vec3 o, dp_vec3 d, float t0, float t1)
{
    if (!(alpha < 1.0f))
        return 0.0f;
    if (!(alpha > 0.0f))
        return 1.0f;
    float x = mode == PF_TRANSMIT_FLAT ? NAN : pf_chord_ratio(e, d, t0, t1);
    if (!(x >= 0.0f)) /* flat mode, or undefined */
        return 1.0f - alpha;
    if (mode == PF_TRANSMIT_GRADIENT) {
        x *= pf_grad_weight(g, lo, e, o, d, t0, t1);
        x = x < 16.0f ? x : 16.0f;
    }
    float T = pf_pow_unit(1.0f - alpha, x);
    return T < 1.0f ? T : 1.0f;
}

/* Russian roulette after a stop: a prefiltered ray whose transmittance falls
 * below PF_ROULETTE_T at a node goes on with probability T / PF_ROULETTE_T,
 * carrying PF_ROULETTE_T, and ends (T = 0) otherwise: the same expected value,
 * without the stops a nearly dark ray would spend on the last few percent
 * (tube hair: 7-9% less CPU at the same RMSE; README "Russian roulette").
 * Ordinary rays stay exact (they end below DP_T_CUTOFF). */
#define PF_ROULETTE_T 0.05f

/* Whether the ray survives its n-th roulette at transmittance T (< PF_ROULETTE_T):
 * a draw from a hash of its key and n, so deterministic. */
int pf_roulette_survives(uint64_t key, unsigned n, float T);

/* The ray's blend draw: 1 - band u, u in [0, 1) from a hash of the ray's key.
 * The ray stops at a node (of those small enough and translucent) where
 * r = lambda diag / w(t) <= this, so a node with r in (1 - band, 1) stops with
 * probability (1 - r) / band over rays, and every test of one ray agrees. */
float pf_blend_scale(uint64_t key, float band);

/* near as a ray of the effect uses it: t->near, or its default where unset
 * (shadow: PF_NEAR_SHADOW, AO: 0). dp_render resolves it for the request's
 * effect; dp_trace_transmittance_pf takes tp->near as given (unset: 0). */
float pf_near_for_effect(const pf_traverse_params *t, int shadow);

/* Defaults: lambda 1, band 0.5, min_height 0, gradient transmittance, near by effect, stops at all levels. */
void pf_default_traverse(pf_traverse_params *t);

/* Prefiltered transmittance (trace_pf.c): traverses like the ordinary query but
 * stops at translucent nodes that the ray's cone covers, compositing
 * T *= 1 - alpha_n(w). A node is only stopped at when the ray crosses it whole
 * (enters after its origin, leaves before tmax), so a ray never composites the
 * node it starts in or the node its light lies in. `key` seeds the ray's own
 * blending decisions (deterministic). Counts stops in st->terminated_at_nodes. */
float dp_trace_transmittance_pf(const dp_bvh *bvh, const dp_prefilter *pf, const pf_traverse_params *tp,
                                const dp_ray *ray, uint64_t key, dp_trace_stats *st);

/* Connectivity analysis (pf_classify.c), linear in triangles and nodes.
 * Classification: if flags is non-NULL, finds closed connected components that
 * enclose volume (every edge shared by two triangles: the blob, a scanned
 * statue, a brick, a tube strand), marks PF_FLAG_OPAQUE on every node holding
 * part of one at the scale of its surface (up to SOLID_THICKNESS_SPAN times
 * its thickness: a node larger than that holds thin solids as an aggregate),
 * and PF_FLAG_MEASURE on nodes that hold them whole while a child does not, and
 * on nodes below height hc that hold any piece of one (a line through a closed
 * surface crosses it twice: the per-triangle estimate would count both).
 * Patches: if patch is non-NULL (ntris entries), patch[t] names the
 * flat patch of triangle t (edge-adjacent, coplanar, equal opacity: a leaf quad),
 * which the per-triangle estimate treats as one piece. Runs on up to `threads`
 * threads; the result does not depend on their number. Returns the number of
 * closed components, or -1 out of memory. */
long pf_analyze(const dp_bvh *bvh, uint8_t *flags, uint32_t *patch, int hc, int threads);

#endif
