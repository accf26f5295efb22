/* harness.c - core/render/render.c's visibility integrator over a pluggable tracer, so
 * Embree and our BVH trace exactly the same camera and occlusion rays.
 *
 * shade() mirrors render.c's shade_sample() line for line (camera ray, cone,
 * hit point and origin offset, CMJ light and hemisphere samples, blending keys);
 * `dapple_bench sweep` checks on every run that with our tracer the image is
 * bit-identical to dp_render's. Keep the two in step if render.c changes. */
#include "bench.h"

#include <assert.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "core/util/clock.h"
#include "core/util/sampling.h"

#define PI_F 3.14159265358979323846f

/* Our nearest-hit query over the scene's BVH. */
static int ours_nearest(void *ctx, const dp_ray *ray, dp_hit *hit)
{
    const bh_ours *o = ctx;
    return dp_trace_nearest(&o->s->bvh, ray, hit, NULL);
}

/* Our transmittance: prefiltered when o->pf is set, else ordinary. */
static float ours_transmittance(void *ctx, const dp_ray *ray, uint64_t key)
{
    const bh_ours *o = ctx;
    if (o->pf)
        return dp_trace_transmittance_pf(&o->s->bvh, o->pf, &o->tp, ray, key, NULL);
    return dp_trace_transmittance(&o->s->bvh, ray, NULL);
}

/* Our ordinary transmittance, two rays at once (n <= 2). */
static void ours_transmittance_n(void *ctx, const dp_ray *rays, int n, float *T)
{
    const bh_ours *o = ctx;
    if (n == 2)
        dp_trace_transmittance2(&o->s->bvh, &rays[0], &rays[1], T, NULL);
    else
        T[0] = dp_trace_transmittance(&o->s->bvh, &rays[0], NULL);
}

void bh_ours_tracer(bh_ours *o, bh_tracer *tr)
{
    memset(tr, 0, sizeof *tr);
    tr->name = o->pf ? "ours-prefiltered" : "ours-ordinary";
    tr->ctx = o;
    tr->nearest = ours_nearest;
    tr->transmittance = ours_transmittance;
    if (!o->pf) {
        tr->batch = 2;
        tr->transmittance_n = ours_transmittance_n;
    }
}

/* A camera sample's occlusion rays waiting for a full batch (bh_tracer.batch). */
typedef struct ray_batch {
    dp_ray ray[16];
    int n;
    float sum;
} ray_batch;

/* Traces the rays b holds and adds each T to b->sum, in the order they came. */
static void flush_batch(const bh_tracer *tr, ray_batch *b)
{
    float T[16];
    if (b->n)
        tr->transmittance_n(tr->ctx, b->ray, b->n, T);
    for (int i = 0; i < b->n; i++)
        b->sum += T[i];
    b->n = 0;
}

/* Traces a ray (now, or in batches: flush_batch) and adds its T to b->sum, in order. */
static void trace_ray(const bh_tracer *tr, ray_batch *b, const dp_ray *ray, uint64_t key)
{
    if (tr->batch <= 1) {
        b->sum += tr->transmittance(tr->ctx, ray, key);
        return;
    }
    b->ray[b->n++] = *ray;
    if (b->n == tr->batch)
        flush_batch(tr, b);
}

typedef struct job {
    const dp_scene *s;
    const dp_tri *tris; /* in leaf order: a hit's primID or tri indexes it */
    const dp_render_params *p;
    const bh_tracer *tr;
    uint64_t light_seed;
    int nrays;
    dp_vec3 eye, fwd, right, up;
    float tan_half, aspect;
    float *pixels;
    atomic_int next_row;
    atomic_uint_fast64_t camera_rays, occlusion_rays;
} job;

/* render.c's light_sample(): a point on the light for (u, v) seen from x and the
 * width of the 1/n patch it stands for; *dist is INFINITY for distant lights. */
static void light_sample(const dp_light *l, dp_vec3 x, float u, float v, int n, dp_vec3 *dir, float *dist,
                         float *patch)
{
    switch (l->type) {
    case DP_LIGHT_RECT: {
        dp_vec3 y = v3_add(l->p, v3_add(v3_mul(l->u, u), v3_mul(l->v, v)));
        dp_vec3 d = v3_sub(y, x);
        *dist = v3_len(d);
        *dir = v3_mul(d, 1.0f / *dist);
        *patch = sqrtf(v3_len(v3_cross(l->u, l->v)) / (float)n);
        return;
    }
    case DP_LIGHT_SPHERE: {
        dp_vec3 w = v3_sub(x, l->p);
        float D = v3_len(w), r = l->radius;
        float cmin = D > r ? r / D : -1.0f;
        w = D > 0.0f ? v3_mul(w, 1.0f / D) : v3(0, 1, 0);
        dp_vec3 t, b;
        v3_basis(w, &t, &b);
        float ca = 1.0f - u * (1.0f - cmin), sa = sqrtf(fmaxf(0.0f, 1.0f - ca * ca)), ph = 2.0f * PI_F * v;
        dp_vec3 y = v3_add(l->p, v3_mul(v3_add(v3_add(v3_mul(t, sa * cosf(ph)), v3_mul(b, sa * sinf(ph))),
                                               v3_mul(w, ca)), r));
        dp_vec3 d = v3_sub(y, x);
        *dist = v3_len(d);
        *dir = *dist > 0.0f ? v3_mul(d, 1.0f / *dist) : w;
        *patch = sqrtf(2.0f * PI_F * r * r * (1.0f - cmin) / (float)n);
        return;
    }
    case DP_LIGHT_POINT: {
        dp_vec3 d = v3_sub(l->p, x);
        *dist = v3_len(d);
        *dir = *dist > 0.0f ? v3_mul(d, 1.0f / *dist) : v3(0, 1, 0);
        *patch = 0.0f;
        return;
    }
    case DP_LIGHT_DISTANT:
    default: {
        dp_vec3 w = v3_mul(l->dir, -1.0f);
        float half = 0.5f * l->angle_deg * PI_F / 180.0f;
        if (half > 0.0f) {
            dp_vec3 t, b, c = dp_uniform_cone(u, v, cosf(half));
            v3_basis(w, &t, &b);
            w = v3_norm(v3_add(v3_add(v3_mul(t, c.x), v3_mul(b, c.y)), v3_mul(w, c.z)));
            float cth = 1.0f - (1.0f - cosf(half)) / (float)n;
            *patch = 2.0f * tanf(acosf(cth));
        } else {
            *patch = 0.0f;
        }
        *dir = w;
        *dist = INFINITY;
        return;
    }
    }
}

/* Camera sample s of pixel (px, py). */
static void camera_ray(const job *j, int px, int py, int s, dp_ray *ray)
{
    const dp_render_params *p = j->p;
    uint32_t pixel = (uint32_t)py * (uint32_t)p->width + (uint32_t)px;
    dp_rng pr = dp_rng_make(p->seed, pixel, 0x63616d);
    float sx, sy;
    dp_cmj((uint32_t)s, (uint32_t)p->spp, dp_rng_u32(&pr), &sx, &sy);
    float nx = (2.0f * ((float)px + sx) / (float)p->width - 1.0f) * j->tan_half * j->aspect;
    float ny = (1.0f - 2.0f * ((float)py + sy) / (float)p->height) * j->tan_half;
    ray->o = j->eye;
    ray->d = v3_norm(v3_add(j->fwd, v3_add(v3_mul(j->right, nx), v3_mul(j->up, ny))));
    ray->tmax = INFINITY;
    ray->skip = DP_NO_TRI;
    ray->cone.width0 = 0.0f;
    ray->cone.spread = 2.0f * j->tan_half / ((float)p->height * sqrtf((float)p->spp));
}

/* Visibility of camera sample s of pixel (px, py); counts occlusion rays in *nocc. */
static float shade(const job *j, int px, int py, int s, uint64_t *nocc)
{
    const dp_render_params *p = j->p;
    const bh_tracer *tr = j->tr;
    uint32_t pixel = (uint32_t)py * (uint32_t)p->width + (uint32_t)px;
    dp_ray ray;
    camera_ray(j, px, py, s, &ray);
    dp_hit hit;
    if (!tr->nearest(tr->ctx, &ray, &hit))
        return 1.0f;
    const dp_tri *tri = &j->tris[hit.tri];
    dp_vec3 x, xerr, n = dp_tri_normal(tri);
    dp_hit_point(tri, &hit, &x, &xerr);
    if (v3_dot(n, ray.d) > 0.0f)
        n = v3_mul(n, -1.0f);
    float w0 = hit.t * ray.cone.spread;
    dp_rng lr = dp_rng_make(j->light_seed, pixel, 0x6c6974000000ull + (uint64_t)s);
    uint32_t pattern = dp_rng_u32(&lr);
    uint64_t key = dp_rng_u64(&lr);
    const int nrays = j->nrays;
    ray_batch batch = {.n = 0, .sum = 0.0f};
    assert(tr->batch <= (int)(sizeof batch.ray / sizeof batch.ray[0])); /* a tracer's batch fits */
    dp_ray occ;
    occ.skip = hit.tri;
    occ.cone.width0 = w0;
    if (p->effect == DP_AO) {
        dp_vec3 t, b;
        v3_basis(n, &t, &b);
        float th = acosf(fmaxf(1.0f - 1.0f / (float)nrays, 0.0f));
        occ.cone.spread = 2.0f * tanf(fminf(th, 1.5f));
        for (int k = 0; k < nrays; k++) {
            float u, v;
            dp_cmj((uint32_t)k, (uint32_t)nrays, pattern, &u, &v);
            dp_vec3 l = dp_cosine_hemisphere(u, v);
            occ.d = v3_add(v3_add(v3_mul(t, l.x), v3_mul(b, l.y)), v3_mul(n, l.z));
            occ.o = dp_offset_origin(x, xerr, n, occ.d);
            occ.tmax = p->ao_distance;
            trace_ray(tr, &batch, &occ, key + (uint64_t)k);
        }
    } else {
        const dp_light *l = &j->s->lights[p->light];
        for (int k = 0; k < nrays; k++) {
            float u = 0.5f, v = 0.5f, dist, patch;
            if (nrays > 1)
                dp_cmj((uint32_t)k, (uint32_t)nrays, pattern, &u, &v);
            dp_vec3 dir;
            light_sample(l, x, u, v, nrays, &dir, &dist, &patch);
            occ.o = dp_offset_origin(x, xerr, n, dir);
            if (isfinite(dist)) {
                dp_vec3 y = v3_add(x, v3_mul(dir, dist));
                dp_vec3 d = v3_sub(y, occ.o);
                dist = v3_len(d);
                dir = dist > 0.0f ? v3_mul(d, 1.0f / dist) : dir;
                occ.cone.spread = dist > 0.0f ? (patch - w0) / dist : 0.0f;
            } else {
                occ.cone.spread = patch;
            }
            occ.d = dir;
            occ.tmax = dist;
            trace_ray(tr, &batch, &occ, key + (uint64_t)k);
        }
    }
    if (tr->batch > 1)
        flush_batch(tr, &batch);
    *nocc += (uint64_t)nrays;
    return batch.sum / (float)nrays;
}

/* A render thread: takes rows from the shared counter until none are left. */
static void *worker(void *arg)
{
    job *j = arg;
    const dp_render_params *p = j->p;
    uint64_t ncam = 0, nocc = 0;
    int y;
    while ((y = atomic_fetch_add(&j->next_row, 1)) < p->height) {
        for (int x = 0; x < p->width; x++) {
            float acc = 0.0f;
            for (int s = 0; s < p->spp; s++)
                acc += shade(j, x, y, s, &nocc);
            ncam += (uint64_t)p->spp;
            j->pixels[(size_t)y * (size_t)p->width + (size_t)x] = acc / (float)p->spp;
        }
    }
    atomic_fetch_add(&j->camera_rays, ncam);
    atomic_fetch_add(&j->occlusion_rays, nocc);
    return NULL;
}

/* The camera of p, as dp_render sets it up. */
static void job_camera(job *j, const dp_render_params *p)
{
    const dp_camera *c = &p->camera;
    j->eye = c->eye;
    j->fwd = v3_norm(v3_sub(c->look_at, c->eye));
    j->right = v3_norm(v3_cross(j->fwd, c->up));
    j->up = v3_cross(j->right, j->fwd);
    j->tan_half = tanf(0.5f * c->fov_deg * PI_F / 180.0f);
    j->aspect = (float)p->width / (float)p->height;
}

void bh_camera_coverage(const dp_scene *s, const dp_render_params *p, float *frac)
{
    job j;
    memset(&j, 0, sizeof j);
    j.p = p;
    job_camera(&j, p);
    for (int y = 0; y < p->height; y++)
        for (int x = 0; x < p->width; x++) {
            int hits = 0;
            for (int k = 0; k < p->spp; k++) {
                dp_ray ray;
                dp_hit hit;
                camera_ray(&j, x, y, k, &ray);
                hits += dp_trace_nearest(&s->bvh, &ray, &hit, NULL);
            }
            frac[(size_t)y * (size_t)p->width + (size_t)x] = (float)hits / (float)p->spp;
        }
}

dp_status bh_render(const dp_scene *s, const dp_render_params *p, uint64_t light_seed, const bh_tracer *tr,
                    float *pixels, bh_stats *st, dp_error *err)
{
    dp_status rc = dp_render_validate(s, p, 1, err);
    if (rc != DP_OK)
        return rc;
    if (p->output != DP_OUT_VISIBILITY || p->tile_w != 0)
        return dp_fail(err, DP_ERR_INVALID, "output", "the bench integrator renders whole visibility images only");
    /* A prepared scene keeps its triangles in the wide tree's blocks; the
     * integrator shades Embree's hits by primID, so it wants them by index
     * (copied out before the clock starts). */
    dp_tri *own;
    const dp_tri *tris = bvh_triangles(&s->bvh, &own);
    if (!tris)
        return dp_fail(err, DP_ERR_NOMEM, "scene", "out of memory for the triangles");
    double t0 = dp_now_seconds(), c0 = bh_cpu_seconds();
    dp_plan plan;
    dp_render_plan(s, p, &plan);
    job j;
    memset(&j, 0, sizeof j);
    j.s = s;
    j.tris = tris;
    j.p = p;
    j.tr = tr;
    j.light_seed = light_seed;
    j.nrays = plan.rays_per_sample;
    job_camera(&j, p);
    j.pixels = pixels;
    atomic_init(&j.next_row, 0);
    atomic_init(&j.camera_rays, 0);
    atomic_init(&j.occlusion_rays, 0);
    int threads = p->threads > 0 ? p->threads : 1;
    pthread_t tid[DP_MAX_THREADS];
    int started = 0;
    for (int i = 1; i < threads; i++)
        if (pthread_create(&tid[started], NULL, worker, &j) == 0)
            started++;
    worker(&j);
    for (int i = 0; i < started; i++)
        pthread_join(tid[i], NULL);
    if (st) {
        st->seconds = dp_now_seconds() - t0;
        st->cpu_seconds = bh_cpu_seconds() - c0;
        st->camera_rays = atomic_load(&j.camera_rays);
        st->occlusion_rays = atomic_load(&j.occlusion_rays);
    }
    free(own);
    return DP_OK;
}

bh_diff bh_compare(const float *test, const float *ref, size_t n)
{
    bh_diff d = {0, 0, 0, 0};
    if (n == 0)
        return d;
    double s2 = 0, s1 = 0, sa = 0;
    for (size_t i = 0; i < n; i++) {
        double e = (double)test[i] - (double)ref[i];
        s2 += e * e;
        s1 += e;
        sa += fabs(e);
        d.max = fabs(e) > d.max ? fabs(e) : d.max;
    }
    d.rmse = sqrt(s2 / (double)n);
    d.bias = s1 / (double)n;
    d.mae = sa / (double)n;
    return d;
}

int bh_parse_ints(const char *s, int *out)
{
    int n = 0;
    const char *c = s;
    while (*c) {
        char *end;
        long v = strtol(c, &end, 10);
        if (end == c || v < 1 || v > 1 << 26 || n == BH_MAX_LIST)
            return -1;
        out[n++] = (int)v;
        if (*end == ',')
            end++;
        else if (*end)
            return -1;
        c = end;
    }
    return n;
}

int bh_split(char *buf, char **out, int max)
{
    int n = 0;
    for (char *tok = strtok(buf, ","); tok; tok = strtok(NULL, ",")) {
        if (n == max)
            return -1; /* a longer list is refused, not cut short */
        out[n++] = tok;
    }
    return n;
}

void bh_json_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (; *s; s++) {
        unsigned char ch = (unsigned char)*s;
        if (ch == '"' || ch == '\\')
            fprintf(f, "\\%c", ch);
        else if (ch < 0x20)
            fprintf(f, "\\u%04x", ch);
        else
            fputc(ch, f);
    }
    fputc('"', f);
}

double bh_cpu_seconds(void)
{
    struct timespec ts;
    if (clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts) != 0)
        return 0.0;
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

size_t bh_rss_bytes(void)
{
    FILE *f = fopen("/proc/self/statm", "r");
    if (!f)
        return 0;
    unsigned long size = 0, res = 0;
    int ok = fscanf(f, "%lu %lu", &size, &res) == 2;
    fclose(f);
    long page = sysconf(_SC_PAGESIZE);
    return ok && page > 0 ? (size_t)res * (size_t)page : 0;
}
