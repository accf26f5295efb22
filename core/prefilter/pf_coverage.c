/* pf_coverage.c - each textured triangle's mean coverage over its UV
 * footprint, the weight the prefilter's estimate gives its projected area.
 *
 * The coverage map is piecewise constant (nearest texel, texture.h), so the
 * mean over a UV triangle is an exact sum: texel value x area of the texel
 * inside the triangle, over the triangle's area. Row by row: the triangle
 * clipped to the texel row is a convex polygon; columns it covers for the
 * row's full height lie between the larger of its left ends and the smaller
 * of its right ends (convexity), and are summed from the row's prefix sums in
 * O(1) (wrap: whole periods plus a remainder; clamp: the edge texel repeated);
 * only the columns along its two sides are clipped polygon by polygon. Work
 * is the triangle's perimeter in texels. A triangle spanning more than
 * PF_COV_MAX_SPAN texels either way is summed on the first pyramid level
 * where it does not (level k texels are means of 2^k x 2^k, rounded to 8
 * bits, so exact only up to that rounding), and the 1x1 level is the map's
 * mean. Each distinct UV triangle is integrated once. */
#include "pf_coverage.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/parallel.h"

#define PF_COV_MAX_SPAN 4096.0

typedef struct pt2 {
    double x, y;
} pt2;

/* Keeps the part of polygon p[0..n) with sign * (coord - c) >= 0 (coord: x if
 * axis 0, else y) into out; returns its vertex count (at most n + 1). */
static int clip(const pt2 *p, int n, int axis, double c, double sign, pt2 *out)
{
    int m = 0;
    for (int i = 0; i < n; i++) {
        const pt2 a = p[i], b = p[(i + 1) % n];
        double da = sign * ((axis ? a.y : a.x) - c), db = sign * ((axis ? b.y : b.x) - c);
        if (da >= 0)
            out[m++] = a;
        if ((da >= 0) != (db >= 0)) {
            double t = da / (da - db);
            pt2 q = {a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)};
            *(axis ? &q.y : &q.x) = c; /* exactly on the line: the row's cross-sections are found by == */
            out[m++] = q;
        }
    }
    return m;
}

static double area(const pt2 *p, int n)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += p[i].x * p[(i + 1) % n].y - p[(i + 1) % n].x * p[i].y;
    return fabs(0.5 * s);
}

/* One pyramid level with per-row prefix sums. */
typedef struct level {
    uint32_t w, h;
    const uint8_t *t;
    uint64_t *pre; /* (w + 1) per row */
    int clamp;
} level;

static uint32_t wrap_i(int64_t k, uint32_t n, int clamp)
{
    if (clamp)
        return k < 0 ? 0 : k >= (int64_t)n ? n - 1 : (uint32_t)k;
    int64_t r = k % (int64_t)n;
    return (uint32_t)(r < 0 ? r + n : r);
}

/* Sum of codes of row r over columns [0, k), extended past the edges. */
static double row_prefix(const level *L, uint32_t r, int64_t k)
{
    const uint64_t *p = L->pre + (size_t)r * (L->w + 1);
    const int64_t w = L->w;
    if (L->clamp) {
        const uint8_t *row = L->t + (size_t)r * L->w;
        if (k <= 0)
            return (double)k * row[0];
        if (k >= w)
            return (double)p[w] + (double)(k - w) * row[w - 1];
        return (double)p[k];
    }
    int64_t q = k >= 0 ? k / w : -((-k + w - 1) / w);
    return (double)q * (double)p[w] + (double)p[k - q * w];
}

/* The integral of the codes over polygon p (in texel coordinates of L), clipped column by column over [i0, i1). */
static double columns(const level *L, uint32_t r, const pt2 *p, int n, int64_t i0, int64_t i1)
{
    double s = 0;
    const uint8_t *row = L->t + (size_t)r * L->w;
    for (int64_t i = i0; i < i1; i++) {
        pt2 a[8], b[8];
        int m = clip(p, n, 0, (double)i, 1.0, a);
        m = m ? clip(a, m, 0, (double)(i + 1), -1.0, b) : 0;
        if (m >= 3)
            s += area(b, m) * row[wrap_i(i, L->w, L->clamp)];
    }
    return s;
}

/* Mean code over the UV triangle (x[k], y[k] in texel coordinates of L) times its area. */
static double integrate(const level *L, const pt2 tri[3])
{
    double ymin = fmin(tri[0].y, fmin(tri[1].y, tri[2].y)), ymax = fmax(tri[0].y, fmax(tri[1].y, tri[2].y));
    double s = 0;
    for (int64_t j = (int64_t)floor(ymin); (double)j < ymax; j++) {
        pt2 a[8], p[8];
        int n = clip(tri, 3, 1, (double)j, 1.0, a);
        n = n ? clip(a, n, 1, (double)(j + 1), -1.0, p) : 0;
        if (n < 3)
            continue;
        uint32_t r = wrap_i(j, L->h, L->clamp);
        double xmin = p[0].x, xmax = p[0].x;
        double lo0 = INFINITY, hi0 = -INFINITY, lo1 = INFINITY, hi1 = -INFINITY; /* cross-sections at j, j + 1 */
        for (int k = 0; k < n; k++) {
            xmin = fmin(xmin, p[k].x);
            xmax = fmax(xmax, p[k].x);
            if (p[k].y == (double)j)
                lo0 = fmin(lo0, p[k].x), hi0 = fmax(hi0, p[k].x);
            if (p[k].y == (double)(j + 1))
                lo1 = fmin(lo1, p[k].x), hi1 = fmax(hi1, p[k].x);
        }
        int64_t c0 = (int64_t)floor(xmin), c1 = (int64_t)ceil(xmax);
        double in_lo = fmax(lo0, lo1), in_hi = fmin(hi0, hi1); /* infinite unless full height */
        int64_t f0 = isfinite(in_lo) ? (int64_t)ceil(in_lo) : c1, f1 = isfinite(in_hi) ? (int64_t)floor(in_hi) : c0;
        if (f0 < f1) { /* columns [f0, f1) are covered for the whole row */
            s += row_prefix(L, r, f1) - row_prefix(L, r, f0);
            s += columns(L, r, p, n, c0, f0) + columns(L, r, p, n, f1, c1);
        } else {
            s += columns(L, r, p, n, c0, c1);
        }
    }
    return s;
}

typedef struct cov_job {
    const dp_alpha *a;
    level *levels;    /* per map, DP_TEX_MAX_LEVELS each (pre NULL where not built) */
    float *out;
    const uint32_t *uniq; /* the records to integrate: one of each distinct UV triangle */
} cov_job;

/* Mean coverage of one record. */
static float tri_coverage(const cov_job *J, const dp_tri_uv *t)
{
    if (t->tex == DP_NO_TEX)
        return 1.0f;
    const dp_coverage *m = &J->a->maps[t->tex];
    for (uint32_t k = 0; k < m->nlevels; k++) {
        const level *L = &J->levels[(size_t)t->tex * DP_TEX_MAX_LEVELS + k];
        if (L->w == 1 && L->h == 1)
            break;
        pt2 p[3];
        for (int q = 0; q < 3; q++)
            p[q] = (pt2){(double)t->u[q] * L->w, (1.0 - (double)t->v[q]) * L->h};
        double ax = fmax(p[0].x, fmax(p[1].x, p[2].x)) - fmin(p[0].x, fmin(p[1].x, p[2].x));
        double ay = fmax(p[0].y, fmax(p[1].y, p[2].y)) - fmin(p[0].y, fmin(p[1].y, p[2].y));
        if (ax > PF_COV_MAX_SPAN || ay > PF_COV_MAX_SPAN)
            continue;
        double A = area(p, 3);
        if (!(A > 1e-12)) { /* a sliver in UV: the texel under its centroid */
            float cu = (t->u[0] + t->u[1] + t->u[2]) / 3.0f, cv = (t->v[0] + t->v[1] + t->v[2]) / 3.0f;
            return (float)dp_cov_code(m, cu, cv) / 255.0f;
        }
        double c = integrate(L, p) / (255.0 * A);
        return (float)(c < 0.0 ? 0.0 : c > 1.0 ? 1.0 : c);
    }
    return (float)m->mean;
}

static int cov_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    cov_job *J = ctx;
    for (uint32_t k = begin; k < end; k++)
        J->out[J->uniq[k]] = tri_coverage(J, &J->a->tri[J->uniq[k]]);
    return 0;
}

static uint64_t record_hash(const dp_tri_uv *t)
{
    uint32_t w[7];
    memcpy(w, t, sizeof w);
    uint64_t h = 0x9e3779b97f4a7c15ull;
    for (int i = 0; i < 7; i++) {
        h ^= w[i];
        h *= 0xbf58476d1ce4e5b9ull;
        h ^= h >> 31;
    }
    return h;
}

/* The first record of each distinct UV triangle (cards cut from one texture
 * share a few: the oak's 10,560 leaf triangles hold two), into uniq; rep[i]
 * is the first record equal to record i. Returns how many, or -1 when out of
 * memory. */
static int64_t distinct_records(const dp_alpha *a, uint32_t *uniq, uint32_t *rep)
{
    _Static_assert(sizeof(dp_tri_uv) == 28, "records compare as 7 words");
    size_t cap = 16;
    while (cap < 2 * (size_t)a->ntris)
        cap *= 2;
    uint32_t *slot = malloc(cap * sizeof *slot);
    if (!slot)
        return -1;
    memset(slot, 0xff, cap * sizeof *slot);
    int64_t n = 0;
    for (uint32_t i = 0; i < a->ntris; i++) {
        size_t h = (size_t)record_hash(&a->tri[i]) & (cap - 1);
        while (slot[h] != UINT32_MAX && memcmp(&a->tri[slot[h]], &a->tri[i], sizeof a->tri[i]) != 0)
            h = (h + 1) & (cap - 1);
        if (slot[h] == UINT32_MAX) {
            slot[h] = i;
            uniq[n++] = i;
        }
        rep[i] = slot[h];
    }
    free(slot);
    return n;
}

dp_status pf_coverage_build(dp_alpha *a, int threads, dp_error *err)
{
    free(a->mean_cov);
    a->mean_cov = NULL;
    if (!a->tri || a->ntris == 0)
        return DP_OK;
    cov_job J = {a, calloc((size_t)a->nmaps * DP_TEX_MAX_LEVELS + 1, sizeof(level)), NULL, NULL};
    float *out = malloc(((size_t)a->ntris + 1) * sizeof *out);
    int ok = J.levels && out;
    for (uint32_t m = 0; ok && m < a->nmaps; m++) {
        const dp_coverage *c = &a->maps[m];
        for (uint32_t k = 0; ok && k < c->nlevels; k++) {
            level *L = &J.levels[(size_t)m * DP_TEX_MAX_LEVELS + k];
            *L = (level){c->lw[k], c->lh[k], c->texels + c->off[k], NULL, c->clamp};
            if (!(L->pre = malloc((size_t)(L->w + 1) * L->h * sizeof *L->pre))) {
                ok = 0;
                break;
            }
            for (uint32_t y = 0; y < L->h; y++) {
                uint64_t *p = L->pre + (size_t)y * (L->w + 1);
                p[0] = 0;
                for (uint32_t x = 0; x < L->w; x++)
                    p[x + 1] = p[x] + L->t[(size_t)y * L->w + x];
            }
        }
    }
    uint32_t *uniq = ok ? malloc((size_t)a->ntris * sizeof *uniq) : NULL;
    uint32_t *rep = ok ? malloc((size_t)a->ntris * sizeof *rep) : NULL;
    int64_t nu = uniq && rep ? distinct_records(a, uniq, rep) : -1;
    ok = nu >= 0;
    if (ok) {
        J.out = out;
        J.uniq = uniq;
        dp_parallel_for(threads, (uint32_t)nu, 64, cov_run, &J);
        for (uint32_t i = 0; i < a->ntris; i++)
            out[i] = out[rep[i]];
    }
    free(uniq);
    free(rep);
    for (size_t i = 0; J.levels && i < (size_t)a->nmaps * DP_TEX_MAX_LEVELS; i++)
        free(J.levels[i].pre);
    free(J.levels);
    if (!ok) {
        free(out);
        return dp_fail(err, DP_ERR_NOMEM, "geometry", "out of memory for the coverage of %u triangles", a->ntris);
    }
    a->mean_cov = out;
    return DP_OK;
}

float pf_coverage_of_uv(const dp_alpha *a, const dp_tri_uv *t, dp_error *err)
{
    dp_alpha one = *a;
    one.tri = (dp_tri_uv *)t;
    one.ntris = 1;
    one.mean_cov = NULL;
    if (pf_coverage_build(&one, 1, err) != DP_OK)
        return -1.0f;
    float c = one.mean_cov[0];
    free(one.mean_cov);
    return c;
}
