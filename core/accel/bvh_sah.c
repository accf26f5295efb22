/* bvh_sah.c - the binned SAH split of one range of the BVH2 build (Wald
 * 2007): one pass bins the centroids on all three axes (in chunks on the
 * build's threads for a large range), the cheapest bin boundary is chosen by
 * the surface-area heuristic, and the range is partitioned along with its
 * triangle boxes, handing each half its box and centroid bounds. Split from
 * bvh.c, which schedules these splits over the tree. */
#include "bvh_build.h"

#include <assert.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/parallel.h"

/* Bin of a centroid offset times the axis scale, clamped to the bins. Near
 * FLT_MAX an extent overflows to inf, its scale is 0 and the product NaN
 * (found by the mesh fuzzer, UBSan): casting that to int is undefined, so NaN goes to bin 0. */
static inline int bin_index(float f)
{
    return f > 0.0f ? (f < (float)BVH_BINS ? (int)f : BVH_BINS - 1) : 0;
}

/* bin_index((p - lo) * scale) of every lane. */
static inline void bin_index4(const pt4 *p, const pt4 *lo, const pt4 *scale, int out[4])
{
    pt4 f = pt4_offset_scale(p, lo, scale);
#if defined(__SSE2__)
    __m128 v = _mm_load_ps(f.v);
    __m128i i = _mm_cvttps_epi32(v); /* (int)f where 0 < f < BVH_BINS */
    __m128i pos = _mm_castps_si128(_mm_cmpgt_ps(v, _mm_setzero_ps())); /* false for NaN */
    __m128i in = _mm_castps_si128(_mm_cmplt_ps(v, _mm_set1_ps((float)BVH_BINS)));
    i = _mm_or_si128(_mm_and_si128(in, i), _mm_andnot_si128(in, _mm_set1_epi32(BVH_BINS - 1)));
    _mm_storeu_si128((__m128i *)out, _mm_and_si128(pos, i));
#else
    for (int k = 0; k < 4; k++)
        out[k] = bin_index(f.v[k]);
#endif
}

/* The bins of one axis. Only occupied bins are initialised and visited (bit b
 * of `used`): near the leaves a range holds a few triangles, and sweeping all
 * BVH_BINS bins of three axes at every node cost more than the binning itself.
 * A split after an empty bin costs exactly what the split after the occupied
 * bin before it costs (same triangles on each side, same boxes), and ties keep
 * the first candidate, so visiting occupied bins only chooses the same split. */
typedef struct axis_bins {
    aabb box[BVH_BINS];
    uint32_t count[BVH_BINS];
    uint32_t used;
    float lo, scale;
    int valid;
} axis_bins;
_Static_assert(BVH_BINS <= 32, "one bit per bin in axis_bins.used");

/* Ranges at least this long are binned without the first-use test (bin_chunk). */
#define BIN_ALL_MIN 16u

/* Bins index[begin, end) into ab (set up by bins_setup) on its valid axes. */
static void bin_chunk(const build_ctx *c, uint32_t begin, uint32_t end, const pt4 *lo4, const pt4 *scale4,
                      axis_bins ab[3])
{
    if (end - begin >= BIN_ALL_MIN) {
        /* Long enough that making every bin empty first costs less than the
         * first-use test's mispredicted branches (callgrind's branch
         * simulator, bush-small: 16 beat 32, 64 and 256), so the loop has no
         * first-use branch; and an axis without extent (scale 0: every
         * centroid in bin 0) is binned too and ignored by the split (valid =
         * 0), so it has no axis branch either. The bins, counts and used bits
         * are those of the lazy loop below. bins_setup hands the bins over
         * unused (bin_range copies them so for each chunk). */
        uint32_t used[3] = {0, 0, 0};
        for (int axis = 0; axis < 3; axis++) {
            assert(ab[axis].used == 0);
            for (int b = 0; b < BVH_BINS; b++) {
                ab[axis].box[b] = aabb_empty();
                ab[axis].count[b] = 0;
            }
        }
        for (uint32_t i = begin; i < end; i++) {
            const aabb *tb = &c->box[i];
            pt4 cen = aabb_center(tb);
            int bins[4];
            bin_index4(&cen, lo4, scale4, bins);
#pragma GCC unroll 3
            for (int axis = 0; axis < 3; axis++) {
                int b = bins[axis];
                used[axis] |= 1u << b;
                ab[axis].count[b]++;
                aabb_merge(&ab[axis].box[b], tb);
            }
        }
        for (int axis = 0; axis < 3; axis++)
            ab[axis].used = ab[axis].valid ? used[axis] : 0;
        return;
    }
    const int valid[3] = {ab[0].valid, ab[1].valid, ab[2].valid};
    for (uint32_t i = begin; i < end; i++) {
        const aabb *tb = &c->box[i];
        pt4 cen = aabb_center(tb);
        int bins[4];
        bin_index4(&cen, lo4, scale4, bins);
        for (int axis = 0; axis < 3; axis++) {
            axis_bins *a = &ab[axis];
            if (!valid[axis])
                continue;
            int b = bins[axis];
            if (!(a->used & (1u << b))) {
                a->used |= 1u << b;
                a->box[b] = aabb_empty();
                a->count[b] = 0;
            }
            a->count[b]++;
            aabb_merge(&a->box[b], tb);
        }
    }
}

/* Empty bins for centroid bounds *cb; the per-axis offset and scale as vectors. */
static void bins_setup(const aabb *cb, axis_bins ab[3], pt4 *lo4, pt4 *scale4)
{
    *lo4 = (pt4){{0, 0, 0, 0}};
    *scale4 = (pt4){{0, 0, 0, 0}};
    for (int axis = 0; axis < 3; axis++) {
        float lo = cb->lo[axis], hi = cb->hi[axis];
        ab[axis].valid = hi > lo;
        ab[axis].lo = lo;
        ab[axis].scale = ab[axis].valid ? (float)BVH_BINS / (hi - lo) : 0.0f;
        ab[axis].used = 0;
        lo4->v[axis] = lo;
        scale4->v[axis] = ab[axis].scale;
    }
}

/* Adds the bins of src (binned after dst's triangles) to dst. A box merge keeps
 * the later of equal values, as the one-pass binning does, so binning in chunks
 * and adding them in order gives the same bits. */
static void bins_add(axis_bins dst[3], const axis_bins src[3])
{
    for (int axis = 0; axis < 3; axis++)
        for (uint32_t m = src[axis].used; m; m &= m - 1) {
            int b = __builtin_ctz(m);
            if (!(dst[axis].used & (1u << b))) {
                dst[axis].used |= 1u << b;
                dst[axis].box[b] = aabb_empty();
                dst[axis].count[b] = 0;
            }
            dst[axis].count[b] += src[axis].count[b];
            aabb_merge(&dst[axis].box[b], &src[axis].box[b]);
        }
}

/* Ranges at least this long are binned in chunks on the build's threads. */
#define BIN_PARALLEL_MIN 65536u
#define BIN_CHUNK 16384u

typedef struct bin_job {
    const build_ctx *c;
    uint32_t begin, end;
    pt4 lo4, scale4;
    axis_bins (*part)[3]; /* per chunk */
} bin_job;

static int bin_job_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    bin_job *j = ctx;
    for (uint32_t k = begin; k < end; k++) {
        uint32_t b = j->begin + k * BIN_CHUNK, e = b + BIN_CHUNK < j->end ? b + BIN_CHUNK : j->end;
        bin_chunk(j->c, b, e, &j->lo4, &j->scale4, j->part[k]);
    }
    return 0;
}

/* Bins index[begin, end) on every axis whose centroid extent is positive. */
static void bin_range(const build_ctx *c, uint32_t begin, uint32_t end, const aabb *cb, int threads,
                      axis_bins ab[3])
{
    pt4 lo4, scale4;
    bins_setup(cb, ab, &lo4, &scale4);
    uint32_t n = end - begin, nchunks = (n + BIN_CHUNK - 1) / BIN_CHUNK;
    bin_job j = {c, begin, end, lo4, scale4, NULL};
    if (threads > 1 && n >= BIN_PARALLEL_MIN)
        j.part = malloc((size_t)nchunks * sizeof *j.part);
    if (!j.part) { /* one thread, a short range, or no memory for the chunks: one pass */
        bin_chunk(c, begin, end, &lo4, &scale4, ab);
        return;
    }
    for (uint32_t k = 0; k < nchunks; k++)
        memcpy(j.part[k], ab, sizeof j.part[k]);
    dp_parallel_for(threads, nchunks, 1, bin_job_run, &j);
    for (uint32_t k = 0; k < nchunks; k++)
        bins_add(ab, j.part[k]);
    free(j.part);
}

/* The cheapest split of one axis's bins: the SAH cost of splitting after bin
 * *bin (left: bins <= *bin). Candidates in increasing bin order; a lower cost
 * than *best replaces it (strictly, so the first of equal costs stays). */
static void best_split(const axis_bins *a, int axis, float *best, int *best_axis, int *best_bin)
{
    float right_area[BVH_BINS];
    uint32_t right_count[BVH_BINS];
    aabb acc = aabb_empty();
    uint32_t cnt = 0;
    /* right_*[q]: what lies in the bins above occupied bin q */
    for (uint32_t m = a->used; m; m &= ~(1u << (31 - __builtin_clz(m)))) {
        int q = 31 - __builtin_clz(m);
        right_area[q] = aabb_half_area(&acc);
        right_count[q] = cnt;
        aabb_merge(&acc, &a->box[q]);
        cnt += a->count[q];
    }
    acc = aabb_empty();
    cnt = 0;
    /* Every occupied bin but the highest has something above it (an occupied
     * bin counts at least one triangle): the highest is no split, so it is
     * not visited, and the running best is chosen without a branch. */
    float b = *best;
    int bin = -1;
    uint32_t below_top = a->used ? a->used & ~(1u << (31 - __builtin_clz(a->used))) : 0u;
    for (uint32_t m = below_top; m; m &= m - 1) {
        int q = __builtin_ctz(m);
        aabb_merge(&acc, &a->box[q]);
        cnt += a->count[q];
        float cost = aabb_half_area(&acc) * (float)cnt + right_area[q] * (float)right_count[q];
        int better = cost < b;
        b = better ? cost : b;
        bin = better ? q : bin;
    }
    if (bin >= 0) {
        *best = b;
        *best_axis = axis;
        *best_bin = bin;
    }
}

/* Bounds of index[begin, end): triangle boxes and centroids (bvh_build.h). */
void bvh_range_bounds(const build_ctx *c, uint32_t begin, uint32_t end, aabb *box, aabb *cb)
{
    *box = aabb_empty();
    *cb = aabb_empty();
    for (uint32_t i = begin; i < end; i++) {
        pt4 cen = aabb_center(&c->box[i]);
        aabb_merge(box, &c->box[i]);
        aabb_grow(cb, &cen);
    }
}

/* Partitions index[begin, end) (and its boxes) so that the triangles whose
 * centroid falls in a bin <= bin of `axis` come first; returns where the rest
 * begin, and the centroid bounds of each side in *lcb and *rcb. Without a
 * branch on the side (a centroid's side is a coin toss to the branch
 * predictor, and its mispredictions were most of the build's time): element
 * k is swapped with the first of the right side and the boundary moves on if
 * it is a left one, so [begin, i) stays left and [i, k) right. Which side
 * each triangle goes to is the branching loop's, so the tree is the same; only
 * the order within a side differs. A side's bounds take a point of the other
 * side as +-FLT_MAX, which no min or max picks over a finite centroid. */
static uint32_t partition(build_ctx *c, uint32_t begin, uint32_t end, float lo, float scale, int axis, int bin,
                          aabb *lcb, aabb *rcb)
{
    aabb *box = c->box;
    uint32_t *index = c->index;
    uint32_t i = begin;
#if defined(__SSE2__)
    __m128 llo = _mm_set1_ps(FLT_MAX), lhi = _mm_set1_ps(-FLT_MAX), rlo = llo, rhi = lhi;
    const __m128 big = _mm_set1_ps(FLT_MAX), nbig = _mm_set1_ps(-FLT_MAX);
#else
    *lcb = aabb_empty();
    *rcb = aabb_empty();
#endif
    for (uint32_t k = begin; k < end; k++) {
        const aabb tb = box[k];
        pt4 cen = aabb_center(&tb);
        const int left = bin_index((cen.v[axis] - lo) * scale) <= bin;
#if defined(__SSE2__)
        const __m128 m = _mm_castsi128_ps(_mm_set1_epi32(-left)), p = _mm_load_ps(cen.v);
        llo = _mm_min_ps(llo, _mm_or_ps(_mm_and_ps(m, p), _mm_andnot_ps(m, big)));
        lhi = _mm_max_ps(lhi, _mm_or_ps(_mm_and_ps(m, p), _mm_andnot_ps(m, nbig)));
        rlo = _mm_min_ps(rlo, _mm_or_ps(_mm_andnot_ps(m, p), _mm_and_ps(m, big)));
        rhi = _mm_max_ps(rhi, _mm_or_ps(_mm_andnot_ps(m, p), _mm_and_ps(m, nbig)));
#else
        aabb_grow(left ? lcb : rcb, &cen);
#endif
        const uint32_t t = index[k];
        box[k] = box[i];
        index[k] = index[i];
        box[i] = tb;
        index[i] = t;
        i += (uint32_t)left;
    }
#if defined(__SSE2__)
    _mm_store_ps(lcb->lo, llo);
    _mm_store_ps(lcb->hi, lhi);
    _mm_store_ps(rcb->lo, rlo);
    _mm_store_ps(rcb->hi, rhi);
#endif
    return i;
}

/* Chooses a split of index[begin, end) (triangle box *box, centroid bounds
 * *cb) and partitions it, filling *out with the halves' bounds (the merges of
 * their bins and of their centroids: min and max, so the same as a pass over
 * each half). Returns the split point, or 0 if a leaf is cheaper (or
 * unavoidable). */
uint32_t bvh_split_range(build_ctx *c, uint32_t begin, uint32_t end, const aabb *box, const aabb *cb, int threads,
                         split_out *out)
{
    uint32_t n = end - begin;
    if (n <= 1)
        return 0;
    axis_bins ab[3];
    bin_range(c, begin, end, cb, threads, ab);
    float best_cost = FLT_MAX;
    int best_axis = -1, best_bin = 0;
    for (int axis = 0; axis < 3; axis++)
        if (ab[axis].valid)
            best_split(&ab[axis], axis, &best_cost, &best_axis, &best_bin);

    /* SAH with traversal cost 1 and intersection cost 1 (relative to the parent's area). */
    float leaf_cost = (float)n;
    float parent_area = aabb_half_area(box);
    if (best_axis >= 0 && parent_area > 0.0f && n <= BVH_MAX_LEAF &&
        1.0f + best_cost / parent_area >= leaf_cost)
        return 0;

    uint32_t mid;
    if (best_axis < 0) {
        /* All centroids coincide: split by position in the list to bound leaf size. */
        if (n <= BVH_MAX_LEAF)
            return 0;
        mid = begin + n / 2;
    } else {
        const axis_bins *a = &ab[best_axis];
        uint32_t i = partition(c, begin, end, a->lo, a->scale, best_axis, best_bin, &out->cb[0], &out->cb[1]);
        if (i != begin && i != end) {
            out->box[0] = out->box[1] = aabb_empty();
            for (uint32_t m = a->used; m; m &= m - 1) {
                int q = __builtin_ctz(m);
                aabb_merge(&out->box[q > best_bin], &a->box[q]);
            }
            return i;
        }
        mid = begin + n / 2;
    }
    bvh_range_bounds(c, begin, mid, &out->box[0], &out->cb[0]);
    bvh_range_bounds(c, mid, end, &out->box[1], &out->cb[1]);
    return mid;
}
