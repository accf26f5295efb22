/* embree_peer.c - Embree 3 as the peer: the same triangles, the same rays.
 *
 * Camera rays use rtcIntersect1. Occlusion rays use rtcOccluded1 with an
 * occlusion filter that multiplies the ray's transmittance by (1 - alpha) of
 * each triangle reported and rejects the hit, so Embree keeps traversing; once
 * T falls below DP_T_CUTOFF the filter accepts the hit and Embree stops, as our
 * traversal does. Embree may report one triangle twice in a ray (spatial
 * splits), so each ray keeps a small set of the primIDs it has composited.
 * Alpha-textured cards: both filters make our lookup (core/scene/texture.h,
 * the same coverage maps and leaf-order UVs, primID being our leaf-order
 * index) at Embree's barycentrics: occlusion composites opacity x coverage,
 * and an intersect filter rejects camera hits where the card is not there.
 * Built only when DP_HAVE_EMBREE is defined (the Makefile finds embree3); the
 * stubs at the end keep `make bench` working without it. */
#include "bench.h"

#include <stdio.h>
#include <string.h>

#ifdef DP_HAVE_EMBREE
#include <embree3/rtcore.h>
#include <math.h>
#include <stdatomic.h>
#include <stdlib.h>

#include "core/util/clock.h"

#define SEEN_MAX 256 /* distinct triangles a ray remembers; more than enough above the cutoff */

struct bh_embree {
    RTCDevice dev;
    RTCScene scene;
    float *alpha;    /* per primID */
    const dp_alpha *tex; /* the scene's alpha textures (primID = leaf-order index), or NULL */
    atomic_llong bytes, peak;
    atomic_uint_fast64_t duplicates, overflow;
    char error[256];
};

/* What the filter finds first in its context: whether it is one ray's
 * (occ_ctx) or a packet's (occ_packet). */
typedef struct occ_head {
    struct RTCIntersectContext ctx;
    int packet;
} occ_head;

/* Per-ray state handed to the filter through the intersect context (first member). */
typedef struct occ_ctx {
    occ_head head;
    const bh_embree *e;
    float T;
    uint32_t skip;
    int nseen;
    uint32_t seen[SEEN_MAX];
    uint64_t duplicates;
} occ_ctx;

/* Embree's error callback: keeps the last message for bh_embree_new to report. */
static void on_error(void *user, enum RTCError code, const char *msg)
{
    bh_embree *e = user;
    snprintf(e->error, sizeof e->error, "embree error %d: %s", (int)code, msg ? msg : "");
}

/* Tracks Embree's allocations so we can report its resident bytes; never refuses. */
static bool on_memory(void *user, ssize_t bytes, bool post)
{
    bh_embree *e = user;
    (void)post;
    long long now = atomic_fetch_add(&e->bytes, (long long)bytes) + (long long)bytes;
    long long pk = atomic_load(&e->peak);
    while (now > pk && !atomic_compare_exchange_weak(&e->peak, &pk, now))
        ;
    return true;
}

/* A packet's state (rtcOccluded4 / rtcOccluded8): each lane's, and its ray
 * (the filter finds a hit's lane by its ray's origin and direction, as Embree
 * may hand it a packet's lanes or one ray at a time). */
#define PACKET_MAX 8
typedef struct occ_packet {
    occ_head head;
    int n;
    float org[PACKET_MAX][3], dir[PACKET_MAX][3];
    occ_ctx lane[PACKET_MAX];
} occ_packet;

static void occ_composite(occ_ctx *oc, const struct RTCFilterFunctionNArguments *args, unsigned i);

/* Field f of ray i of an N-wide SOA ray (RTCRayN): 0-2 the origin, 4-6 the
 * direction (rtcore_ray.h's RTCRayN_* accessors are C++ only). */
static float ray_n(const struct RTCRayN *ray, unsigned N, unsigned i, unsigned f) { return ((const float *)ray)[f * N + i]; }

/* The occlusion filter: composite each new triangle once, reject, stop below the cutoff. */
static void occ_filter(const struct RTCFilterFunctionNArguments *args)
{
    const occ_head *h = (const occ_head *)args->context;
    const unsigned N = args->N;
    for (unsigned i = 0; i < N; i++) {
        if (args->valid[i] == 0)
            continue;
        occ_ctx *oc = (occ_ctx *)args->context;
        if (h->packet) { /* the lane whose ray this is */
            occ_packet *pk = (occ_packet *)args->context;
            oc = NULL;
            for (int k = 0; k < pk->n && !oc; k++)
                if (ray_n(args->ray, N, i, 4) == pk->dir[k][0] && ray_n(args->ray, N, i, 5) == pk->dir[k][1] &&
                    ray_n(args->ray, N, i, 6) == pk->dir[k][2] && ray_n(args->ray, N, i, 0) == pk->org[k][0] &&
                    ray_n(args->ray, N, i, 1) == pk->org[k][1] && ray_n(args->ray, N, i, 2) == pk->org[k][2])
                    oc = &pk->lane[k];
            if (!oc) { /* not one of ours: leave the hit rejected */
                args->valid[i] = 0;
                continue;
            }
        }
        occ_composite(oc, args, i);
    }
}

/* Hit i of the filter's arguments for ray state oc: rejected, composited once
 * (its triangle's first report), or accepted once T falls below the cutoff. */
static void occ_composite(occ_ctx *oc, const struct RTCFilterFunctionNArguments *args, unsigned i)
{
    const unsigned N = args->N;
    const unsigned *prim = (const unsigned *)args->hit + 5 * N; /* SOA: Ng_x, Ng_y, Ng_z, u, v, primID */
    uint32_t id = prim[i];
    args->valid[i] = 0;
    if (id == oc->skip)
        return;
    int dup = 0;
    for (int k = 0; k < oc->nseen; k++)
        if (oc->seen[k] == id) {
            dup = 1;
            break;
        }
    if (dup) {
        oc->duplicates++;
        return;
    }
    if (oc->nseen < SEEN_MAX)
        oc->seen[oc->nseen++] = id;
    float a = oc->e->alpha[id];
    if (oc->e->tex) { /* SOA: u at hit[3N + i], v at hit[4N + i] */
        const float *hf = (const float *)args->hit; /* SOA floats: Ng x y z, u, v */
        float u = hf[3 * N + i], v = hf[4 * N + i];
        a *= dp_alpha_coverage(oc->e->tex, id, 1.0f - u - v, u, v);
    }
    oc->T *= 1.0f - a;
    if (oc->T < DP_T_CUTOFF) {
        oc->T = 0.0f;
        args->valid[i] = -1; /* accept: Embree ends the ray */
    }
}

/* Camera rays' intersect filter (textured scenes only): a hit counts where the card is there. */
static void cam_filter(const struct RTCFilterFunctionNArguments *args)
{
    const bh_embree *e = args->geometryUserPtr;
    const unsigned N = args->N;
    const unsigned *prim = (const unsigned *)args->hit + 5 * N;
    for (unsigned i = 0; i < N; i++) {
        if (args->valid[i] == 0)
            continue;
        const float *hf = (const float *)args->hit; /* SOA floats: Ng x y z, u, v */
        float u = hf[3 * N + i], v = hf[4 * N + i];
        if (!dp_alpha_camera_hit(e->tex, prim[i], 1.0f - u - v, u, v))
            args->valid[i] = 0;
    }
}

/* Camera rays: rtcIntersect1, converted to our hit (primID is our triangle index). */
static int emb_nearest(void *ctx, const dp_ray *ray, dp_hit *hit)
{
    bh_embree *e = ctx;
    struct RTCIntersectContext ic;
    rtcInitIntersectContext(&ic);
    struct RTCRayHit rh;
    memset(&rh, 0, sizeof rh);
    rh.ray.org_x = ray->o.x, rh.ray.org_y = ray->o.y, rh.ray.org_z = ray->o.z;
    rh.ray.dir_x = ray->d.x, rh.ray.dir_y = ray->d.y, rh.ray.dir_z = ray->d.z;
    rh.ray.tnear = 0.0f;
    rh.ray.tfar = ray->tmax;
    rh.ray.mask = 0xffffffffu;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(e->scene, &ic, &rh);
    if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID)
        return 0;
    hit->t = rh.ray.tfar;
    hit->b1 = rh.hit.u; /* Embree: p = (1-u-v) v0 + u v1 + v v2, as dp_hit_point's affine form */
    hit->b2 = rh.hit.v;
    hit->b0 = 1.0f - rh.hit.u - rh.hit.v;
    hit->tri = rh.hit.primID;
    return 1;
}

/* Occlusion rays: rtcOccluded1 with occ_filter compositing; 0 if the filter ended the ray. */
static float emb_transmittance(void *ctx, const dp_ray *ray, uint64_t key)
{
    bh_embree *e = ctx;
    (void)key;
    occ_ctx oc;
    rtcInitIntersectContext(&oc.head.ctx);
    oc.head.packet = 0;
    oc.e = e;
    oc.T = 1.0f;
    oc.skip = ray->skip;
    oc.nseen = 0;
    oc.duplicates = 0;
    struct RTCRay r;
    memset(&r, 0, sizeof r);
    r.org_x = ray->o.x, r.org_y = ray->o.y, r.org_z = ray->o.z;
    r.dir_x = ray->d.x, r.dir_y = ray->d.y, r.dir_z = ray->d.z;
    r.tnear = 0.0f;
    r.tfar = ray->tmax;
    r.mask = 0xffffffffu;
    rtcOccluded1(e->scene, &oc.head.ctx, &r);
    if (oc.duplicates)
        atomic_fetch_add(&e->duplicates, oc.duplicates);
    if (oc.nseen == SEEN_MAX)
        atomic_fetch_add(&e->overflow, 1);
    return r.tfar == -INFINITY ? 0.0f : oc.T;
}

/* The packet queries: rays[0..n) in the first lanes of a K-wide packet (K
 * = 4, 8), the others invalid; T[i] as emb_transmittance gives it. */
#define EMB_PACKET(K)                                                                                            \
    static void emb_transmittance##K(void *ctx, const dp_ray *rays, int n, float *T)                             \
    {                                                                                                            \
        bh_embree *e = ctx;                                                                                      \
        occ_packet pk;                                                                                           \
        rtcInitIntersectContext(&pk.head.ctx);                                                                   \
        pk.head.packet = 1;                                                                                      \
        pk.n = n;                                                                                                \
        struct RTCRay##K r;                                                                                      \
        memset(&r, 0, sizeof r);                                                                                 \
        int valid[K];                                                                                            \
        for (int i = 0; i < K; i++) {                                                                            \
            valid[i] = i < n ? -1 : 0;                                                                           \
            if (i >= n)                                                                                          \
                continue;                                                                                        \
            const dp_ray *y = &rays[i];                                                                          \
            occ_ctx *oc = &pk.lane[i];                                                                           \
            oc->e = e, oc->T = 1.0f, oc->skip = y->skip, oc->nseen = 0, oc->duplicates = 0;                      \
            pk.org[i][0] = r.org_x[i] = y->o.x, pk.org[i][1] = r.org_y[i] = y->o.y;                              \
            pk.org[i][2] = r.org_z[i] = y->o.z;                                                                  \
            pk.dir[i][0] = r.dir_x[i] = y->d.x, pk.dir[i][1] = r.dir_y[i] = y->d.y;                              \
            pk.dir[i][2] = r.dir_z[i] = y->d.z;                                                                  \
            r.tnear[i] = 0.0f, r.tfar[i] = y->tmax, r.mask[i] = 0xffffffffu;                                     \
        }                                                                                                        \
        rtcOccluded##K(valid, e->scene, &pk.head.ctx, &r);                                                       \
        for (int i = 0; i < n; i++) {                                                                            \
            const occ_ctx *oc = &pk.lane[i];                                                                     \
            if (oc->duplicates)                                                                                  \
                atomic_fetch_add(&e->duplicates, oc->duplicates);                                                \
            T[i] = r.tfar[i] == -INFINITY ? 0.0f : oc->T;                                                        \
        }                                                                                                        \
    }
EMB_PACKET(4)
EMB_PACKET(8)

int bh_embree_available(void) { return 1; }

const char *bh_embree_version(void) { return RTC_VERSION_STRING; }

bh_embree *bh_embree_new(const dp_bvh *bvh, int threads, int robust, double *build_seconds, size_t *bytes,
                         char *why, size_t whylen)
{
    bh_embree *e = calloc(1, sizeof *e);
    if (!e) {
        snprintf(why, whylen, "out of memory");
        return NULL;
    }
    atomic_init(&e->bytes, 0);
    atomic_init(&e->peak, 0);
    atomic_init(&e->duplicates, 0);
    atomic_init(&e->overflow, 0);
    char cfg[64];
    snprintf(cfg, sizeof cfg, "threads=%d", threads > 0 ? threads : 1);
    e->dev = rtcNewDevice(cfg);
    if (!e->dev) {
        snprintf(why, whylen, "rtcNewDevice failed");
        free(e);
        return NULL;
    }
    rtcSetDeviceErrorFunction(e->dev, on_error, e);
    rtcSetDeviceMemoryMonitorFunction(e->dev, on_memory, e);
    e->alpha = malloc((size_t)bvh->ntris * sizeof *e->alpha + 1);
    RTCGeometry g = rtcNewGeometry(e->dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    float *v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                       3 * (size_t)bvh->ntris);
    unsigned *ix = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned),
                                           bvh->ntris);
    if (!e->alpha || !v || !ix) {
        snprintf(why, whylen, "%s", e->error[0] ? e->error : "out of memory");
        rtcReleaseGeometry(g);
        bh_embree_free(e);
        return NULL;
    }
    /* One vertex triple per triangle: the same floats we trace, unshared (a
     * prepared scene keeps them in the wide tree's blocks only). */
    dp_tri *own;
    const dp_tri *tris = bvh_triangles(bvh, &own);
    if (!tris) {
        snprintf(why, whylen, "out of memory");
        rtcReleaseGeometry(g);
        bh_embree_free(e);
        return NULL;
    }
    for (uint32_t t = 0; t < bvh->ntris; t++) {
        const dp_tri *tr = &tris[t];
        for (int k = 0; k < 3; k++) {
            v[9 * (size_t)t + 3 * k + 0] = tr->v[k].x;
            v[9 * (size_t)t + 3 * k + 1] = tr->v[k].y;
            v[9 * (size_t)t + 3 * k + 2] = tr->v[k].z;
            ix[3 * (size_t)t + k] = 3 * t + (unsigned)k;
        }
        e->alpha[t] = tr->alpha;
    }
    free(own);
    rtcSetGeometryOccludedFilterFunction(g, occ_filter);
    e->tex = bvh->wide.alpha;
    if (e->tex) {
        rtcSetGeometryUserData(g, e);
        rtcSetGeometryIntersectFilterFunction(g, cam_filter);
    }
    rtcCommitGeometry(g);
    e->scene = rtcNewScene(e->dev);
    if (robust) /* robust traversal, "avoids optimizations that reduce arithmetic accuracy" */
        rtcSetSceneFlags(e->scene, RTC_SCENE_FLAG_ROBUST);
    rtcAttachGeometry(e->scene, g);
    rtcReleaseGeometry(g);
    double t0 = dp_now_seconds();
    rtcCommitScene(e->scene);
    *build_seconds = dp_now_seconds() - t0;
    if (rtcGetDeviceError(e->dev) != RTC_ERROR_NONE || e->error[0]) {
        snprintf(why, whylen, "%s", e->error[0] ? e->error : "rtcCommitScene failed");
        bh_embree_free(e);
        return NULL;
    }
    *bytes = (size_t)atomic_load(&e->bytes);
    return e;
}

void bh_embree_tracer(bh_embree *e, bh_tracer *tr)
{
    memset(tr, 0, sizeof *tr);
    tr->name = "embree";
    tr->ctx = e;
    tr->nearest = emb_nearest;
    tr->transmittance = emb_transmittance;
}

void bh_embree_packet_tracer(bh_embree *e, int width, bh_tracer *tr)
{
    bh_embree_tracer(e, tr);
    tr->name = width == 8 ? "embree8" : "embree4";
    tr->batch = width == 8 ? 8 : 4;
    tr->transmittance_n = width == 8 ? emb_transmittance8 : emb_transmittance4;
}

uint64_t bh_embree_duplicates(const bh_embree *e) { return e ? atomic_load(&e->duplicates) : 0; }

void bh_embree_free(bh_embree *e)
{
    if (!e)
        return;
    if (e->scene)
        rtcReleaseScene(e->scene);
    if (e->dev)
        rtcReleaseDevice(e->dev);
    free(e->alpha);
    free(e);
}

#else /* built without Embree */

struct bh_embree {
    int unused;
};

int bh_embree_available(void) { return 0; }

const char *bh_embree_version(void) { return "unavailable"; }

bh_embree *bh_embree_new(const dp_bvh *bvh, int threads, int robust, double *build_seconds, size_t *bytes,
                         char *why, size_t whylen)
{
    (void)bvh, (void)threads, (void)robust, (void)build_seconds, (void)bytes;
    snprintf(why, whylen, "built without Embree (install libembree-dev and rebuild)");
    return NULL;
}

void bh_embree_tracer(bh_embree *e, bh_tracer *tr)
{
    (void)e;
    memset(tr, 0, sizeof *tr);
}

void bh_embree_packet_tracer(bh_embree *e, int width, bh_tracer *tr)
{
    (void)e, (void)width;
    memset(tr, 0, sizeof *tr);
}

uint64_t bh_embree_duplicates(const bh_embree *e)
{
    (void)e;
    return 0;
}

void bh_embree_free(bh_embree *e) { (void)e; }

#endif
