/* render.c - camera rays, shadow and AO integrators, and the tile scheduler.
 *
 * Every random number is drawn from a stream keyed by (seed, absolute pixel,
 * camera sample), so a pixel's value does not depend on which thread rendered
 * it, on the tile size, or on whether it was rendered as part of a tile window. */
#include "render.h"
#include "lambda_auto.h"

#include <float.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>

#include "core/util/clock.h"
#include "core/util/parallel.h"
#include "core/util/sampling.h"
#include "core/scene/scene_impl.h"

#define PI_F 3.14159265358979323846f
#define SHADED_ALBEDO 0.8f
#define SHADED_AMBIENT 0.08f

typedef struct cam_frame {
    dp_vec3 eye, fwd, right, up;
    float tan_half, aspect;
} cam_frame;

typedef struct render_job {
    const dp_scene *s;
    const dp_render_params *p;
    pf_traverse_params traverse; /* p->traverse with near resolved for the effect */
    cam_frame cam;
    dp_plan plan;
    int wx, wy, ww, wh; /* window */
    int tile, tiles_x, ntiles;
    float *pixels;
    pthread_mutex_t lock;
    dp_render_stats total;
} render_job;

void dp_render_defaults(const dp_scene *s, dp_render_params *p)
{
    memset(p, 0, sizeof *p);
    p->effect = s->neffects > 0 ? s->effects[0] : DP_AO;
    p->mode = DP_MODE_PREFILTERED;
    p->width = p->height = 256;
    p->spp = 4;
    p->rays = 16;
    p->camera = s->camera;
    p->ao_distance = s->ao_distance;
    p->seed = 1;
    p->threads = 1;
    p->traverse = s->prefilter.traverse;
}

int dp_render_window(const dp_render_params *p, int *x, int *y, int *w, int *h)
{
    if (p->tile_w > 0) {
        *x = p->tile_x;
        *y = p->tile_y;
        *w = p->tile_w;
        *h = p->tile_h;
    } else {
        *x = *y = 0;
        *w = p->width;
        *h = p->height;
    }
    return *w * *h;
}

dp_status dp_render_validate(const dp_scene *s, const dp_render_params *p, int force, dp_error *err)
{
    if (p->effect != DP_SHADOW && p->effect != DP_AO)
        return dp_fail(err, DP_ERR_INVALID, "effect", "effect must be shadow or ao");
    if (!force && !dp_scene_has_effect(s, p->effect))
        return dp_fail(err, DP_ERR_INVALID, "effect",
                       "effect %s is not declared by the scene (set force to render it anyway)",
                       dp_effect_name(p->effect));
    if (p->mode != DP_MODE_PREFILTERED && p->mode != DP_MODE_ORDINARY)
        return dp_fail(err, DP_ERR_INVALID, "mode", "mode must be prefiltered or ordinary");
    if (p->width < 1 || p->width > DP_MAX_IMAGE_SIDE)
        return dp_fail(err, DP_ERR_INVALID, "width", "width must be in 1..%d", DP_MAX_IMAGE_SIDE);
    if (p->height < 1 || p->height > DP_MAX_IMAGE_SIDE)
        return dp_fail(err, DP_ERR_INVALID, "height", "height must be in 1..%d", DP_MAX_IMAGE_SIDE);
    if (p->spp < 1 || p->spp > DP_MAX_SPP)
        return dp_fail(err, DP_ERR_INVALID, "spp", "spp must be in 1..%d", DP_MAX_SPP);
    if (p->rays < 1 || p->rays > DP_MAX_RAYS)
        return dp_fail(err, DP_ERR_INVALID, "rays", "rays must be in 1..%d", DP_MAX_RAYS);
    if (p->effect == DP_SHADOW && (p->light < 0 || p->light >= s->nlights))
        return dp_fail(err, DP_ERR_INVALID, "light", "light must be in 0..%d", s->nlights - 1);
    if (p->effect == DP_AO && !(p->ao_distance > 0.0f && isfinite(p->ao_distance)))
        return dp_fail(err, DP_ERR_INVALID, "ao_distance", "ao_distance must be a finite number > 0");
    if (p->output != DP_OUT_VISIBILITY && p->output != DP_OUT_SHADED)
        return dp_fail(err, DP_ERR_INVALID, "output", "output must be visibility or shaded");
    if (p->threads < 0 || p->threads > DP_MAX_THREADS)
        return dp_fail(err, DP_ERR_INVALID, "threads", "threads must be in 1..%d", DP_MAX_THREADS);
    if (p->tile_size < 0 || p->tile_size > DP_MAX_IMAGE_SIDE)
        return dp_fail(err, DP_ERR_INVALID, "tile_size", "tile size must be in 1..%d", DP_MAX_IMAGE_SIDE);
    if (p->tile_w != 0 || p->tile_h != 0) {
        if (p->tile_w < 1 || p->tile_h < 1 || p->tile_x < 0 || p->tile_y < 0 ||
            (int64_t)p->tile_x + p->tile_w > p->width || (int64_t)p->tile_y + p->tile_h > p->height)
            return dp_fail(err, DP_ERR_INVALID, "tile", "tile must be a non-empty window inside the %dx%d image",
                           p->width, p->height);
    }
    const dp_camera *c = &p->camera;
    if (!v3_finite(c->eye) || !v3_finite(c->look_at) || !v3_finite(c->up))
        return dp_fail(err, DP_ERR_INVALID, "camera", "camera vectors must be finite");
    if (!(c->fov_deg > 0.0f && c->fov_deg < 180.0f))
        return dp_fail(err, DP_ERR_INVALID, "camera.fov_deg", "camera.fov_deg must be in (0, 180)");
    dp_vec3 f = v3_sub(c->look_at, c->eye);
    if (!(v3_len(f) > 0.0f) || !(v3_len(v3_cross(v3_norm(f), v3_norm(c->up))) > 1e-6f))
        return dp_fail(err, DP_ERR_INVALID, "camera", "camera look_at must differ from eye and up must not be "
                                                      "parallel to the view direction");
    int x, y, w, h;
    dp_render_window(p, &x, &y, &w, &h);
    dp_plan plan;
    dp_render_plan(s, p, &plan);
    if (p->tile_stride < 0)
        return dp_fail(err, DP_ERR_INVALID, "tile_stride", "tile stride must be >= 0");
    /* Halves need two rays, unless the plan traces one unwidened ray (no ray noise to estimate). */
    int extent = p->effect == DP_AO || strcmp(plan.light_kind, "point") != 0;
    if (p->effect == DP_SHADOW && s->lights[p->light].type == DP_LIGHT_DISTANT && s->lights[p->light].angle_deg == 0.0f)
        extent = 0;
    if (p->estimate_error && extent && p->rays < 2)
        return dp_fail(err, DP_ERR_INVALID, "rays", "estimate_error needs rays >= 2 (two halves of each sample's rays)");
    /* The pixels rendered: with tile_stride > 1, only every stride-th tile's (the pilot's). */
    uint64_t px = (uint64_t)w * (uint64_t)h;
    if (p->tile_stride > 1) {
        uint64_t t = p->tile_size > 0 ? (uint64_t)p->tile_size : 32, ntx = ((uint64_t)w + t - 1) / t;
        uint64_t nt = ntx * (((uint64_t)h + t - 1) / t);
        px = (nt + (uint64_t)p->tile_stride - 1) / (uint64_t)p->tile_stride * t * t;
        px = px < (uint64_t)w * (uint64_t)h ? px : (uint64_t)w * (uint64_t)h;
    }
    uint64_t total = px * (uint64_t)p->spp * (uint64_t)(1 + plan.rays_per_sample);
    if (total > DP_MAX_TOTAL_RAYS)
        return dp_fail(err, DP_ERR_TOO_LARGE, "rays",
                       "request traces %llu rays, over the limit of 2^34 (width*height*spp*(1+rays))",
                       (unsigned long long)total);
    return DP_OK;
}

static void note(dp_plan *plan, const char *text)
{
    size_t n = strlen(plan->notes);
    snprintf(plan->notes + n, sizeof plan->notes - n, "%s%s", n ? "; " : "", text);
}

/* Plan for prefilter.lambda "auto" having chosen to stop nowhere: ordinary rays. */
static void plan_no_stops(dp_plan *plan)
{
    plan->prefiltered = 0;
    plan->no_stops = 1;
    note(plan, "node opacities unused: lambda auto measured no gain from stops at these rays");
}

void dp_render_plan(const dp_scene *s, const dp_render_params *p, dp_plan *plan)
{
    memset(plan, 0, sizeof *plan);
    plan->effect = p->effect;
    plan->rays_per_sample = p->rays;
    plan->any_hit = s->bvh.all_opaque;
    if (p->effect == DP_AO) {
        note(plan, "shadow rays skipped: effect is ao");
    } else {
        note(plan, "ao rays skipped: effect is shadow");
        const dp_light *l = &s->lights[p->light >= 0 && p->light < s->nlights ? p->light : 0];
        static const char *kinds[] = {"rect", "sphere", "point", "distant"};
        snprintf(plan->light_kind, sizeof plan->light_kind, "%s", kinds[l->type]);
        if (l->type == DP_LIGHT_POINT || (l->type == DP_LIGHT_DISTANT && l->angle_deg == 0.0f)) {
            plan->rays_per_sample = 1;
            note(plan, "one unwidened shadow ray per sample: the light has no extent");
        }
    }
    if (plan->any_hit)
        note(plan, "any-hit: every triangle is opaque, compositing skipped");
    if (p->mode == DP_MODE_ORDINARY)
        note(plan, "node opacities unused: ordinary mode");
    else if (plan->rays_per_sample == 1 && p->effect == DP_SHADOW)
        note(plan, "node opacities unused: unwidened shadow rays are too narrow to stop at a node");
    else if (s->pf.nnodes == 0)
        note(plan, "node opacities unused: the scene is not prefiltered");
    else if (!(p->traverse.lambda > 0.0f) && p->traverse.lambda != PF_LAMBDA_AUTO)
        note(plan, "node opacities unused: lambda is 0");
    else if (s->pf.translucent_nodes == 0)
        note(plan, "node opacities unused: every node is classified opaque");
    else if (p->traverse.lambda == PF_LAMBDA_AUTO && !dp_lambda_auto_stops(s, p))
        plan_no_stops(plan);
    else
        plan->prefiltered = 1;
}

static void cam_setup(const dp_camera *c, int width, int height, cam_frame *f)
{
    f->eye = c->eye;
    f->fwd = v3_norm(v3_sub(c->look_at, c->eye));
    f->right = v3_norm(v3_cross(f->fwd, c->up));
    f->up = v3_cross(f->right, f->fwd);
    f->tan_half = tanf(0.5f * c->fov_deg * PI_F / 180.0f);
    f->aspect = (float)width / (float)height;
}

/* A point on the light for sample (u, v) seen from x, with the ray-cone width of
 * the 1/N patch it stands for; *dist is INFINITY for distant lights. */
static dp_vec3 light_sample(const dp_light *l, dp_vec3 x, float u, float v, int n, dp_vec3 *dir, float *dist,
                            float *patch)
{
    switch (l->type) {
    case DP_LIGHT_RECT: {
        dp_vec3 y = v3_add(l->p, v3_add(v3_mul(l->u, u), v3_mul(l->v, v)));
        dp_vec3 d = v3_sub(y, x);
        *dist = v3_len(d);
        *dir = v3_mul(d, 1.0f / *dist);
        *patch = sqrtf(v3_len(v3_cross(l->u, l->v)) / (float)n);
        return y;
    }
    case DP_LIGHT_SPHERE: {
        /* Area-uniform over the cap visible from x (uniform in cos alpha, Archimedes);
         * the whole sphere when x is inside it. */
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
        return y;
    }
    case DP_LIGHT_POINT: {
        dp_vec3 d = v3_sub(l->p, x);
        *dist = v3_len(d);
        *dir = *dist > 0.0f ? v3_mul(d, 1.0f / *dist) : v3(0, 1, 0);
        *patch = 0.0f;
        return l->p;
    }
    case DP_LIGHT_DISTANT:
    default: {
        dp_vec3 w = v3_mul(l->dir, -1.0f);
        float half = 0.5f * l->angle_deg * PI_F / 180.0f;
        if (half > 0.0f) {
            dp_vec3 t, b, c = dp_uniform_cone(u, v, cosf(half));
            v3_basis(w, &t, &b);
            w = v3_norm(v3_add(v3_add(v3_mul(t, c.x), v3_mul(b, c.y)), v3_mul(w, c.z)));
            /* Each ray stands for 1/N of the cone's solid angle: a sub-cone of half-angle th. */
            float cth = 1.0f - (1.0f - cosf(half)) / (float)n;
            *patch = 2.0f * tanf(acosf(cth)); /* width per unit distance */
        } else {
            *patch = 0.0f;
        }
        *dir = w;
        *dist = INFINITY;
        return x;
    }
    }
}

/* Light direction used by the shaded output's cosine term. */
static dp_vec3 light_center_dir(const dp_light *l, dp_vec3 x)
{
    switch (l->type) {
    case DP_LIGHT_RECT:
        return v3_norm(v3_sub(v3_add(l->p, v3_mul(v3_add(l->u, l->v), 0.5f)), x));
    case DP_LIGHT_SPHERE:
    case DP_LIGHT_POINT:
        return v3_norm(v3_sub(l->p, x));
    default:
        return v3_mul(l->dir, -1.0f);
    }
}

/* The output value of visibility vis at a shading point (affine in vis, so a
 * mean of halves maps to the mean of their outputs). */
static float output_value(const render_job *job, float vis, dp_vec3 x, dp_vec3 n)
{
    const dp_render_params *p = job->p;
    if (p->output == DP_OUT_VISIBILITY)
        return vis;
    if (p->effect == DP_AO)
        return SHADED_ALBEDO * vis;
    float cosl = fmaxf(0.0f, v3_dot(n, light_center_dir(&job->s->lights[p->light], x)));
    return SHADED_ALBEDO * (SHADED_AMBIENT + (1.0f - SHADED_AMBIENT) * vis * cosl);
}

/* Ray k's stratum among nrays: its index and count in the stratified pattern it
 * belongs to. With halves, even rays form one pattern and odd rays another
 * (drawn independently), so the halves are independent estimates. */
static void ray_stratum(int halves, int k, int nrays, uint32_t pattern, uint32_t pattern_b, float *u, float *v)
{
    if (!halves) {
        dp_cmj((uint32_t)k, (uint32_t)nrays, pattern, u, v);
        return;
    }
    int h = k & 1, nh = h ? nrays / 2 : (nrays + 1) / 2;
    dp_cmj((uint32_t)(k >> 1), (uint32_t)nh, h ? pattern_b : pattern, u, v);
}

/* A camera sample's ordinary occlusion rays, traced two at a time
 * (dp_trace_transmittance2): one is held until the next comes. Not with
 * estimate_error: there the even and the odd rays are two independent halves,
 * and what a pair shares hangs on how the two halves' sample patterns line up,
 * which changes with the ray count (hairball AO, 64x48, 1 spp, one thread:
 * 0.330 us a ray at 128 rays, 0.394 at 323; paired within each half, 0.351 and
 * 0.399). The planner prices rays by its pilot's halved renders at a few
 * powers of two and drew its straight line through them: its budgets came out
 * 15-50% over. One by one (0.398 / 0.424), halved renders cost as before. */
typedef struct ray_queue {
    dp_ray held;
    float *acc; /* where the held ray's transmittance goes; NULL: none held */
} ray_queue;

/* Traces one occlusion ray (prefiltered when the plan says so; key seeds its
 * blending) and adds its transmittance to *acc. An ordinary ray waits in q
 * (q NULL: traced at once) for a second; each is added to its sum in the order
 * the rays came, so every sum has the bits of a one-by-one trace. */
static void add_ray(const render_job *job, const dp_ray *occ, uint64_t key, float *acc, ray_queue *q,
                    dp_trace_stats *ts)
{
    const dp_scene *sc = job->s;
    if (job->plan.prefiltered) {
        *acc += dp_trace_transmittance_pf(&sc->bvh, &sc->pf, &job->traverse, occ, key, ts);
        return;
    }
    if (!q) {
        *acc += dp_trace_transmittance(&sc->bvh, occ, ts);
        return;
    }
    if (!q->acc) {
        q->held = *occ;
        q->acc = acc;
        return;
    }
    float T[2];
    dp_trace_transmittance2(&sc->bvh, &q->held, occ, T, ts);
    *q->acc += T[0];
    *acc += T[1];
    q->acc = NULL;
}

/* Traces the ray q still holds, if any. */
static void flush_rays(const render_job *job, ray_queue *q, dp_trace_stats *ts)
{
    if (q->acc)
        *q->acc += dp_trace_transmittance(&job->s->bvh, &q->held, ts);
    q->acc = NULL;
}

/* Value of one camera sample; with estimate_error (halves), *ha and *hb are the
 * values from the even and the odd rays alone (both the value itself otherwise). */
static float shade_sample(const render_job *job, int px, int py, int s, dp_render_stats *st, dp_trace_stats *cs,
                          dp_trace_stats *ts, float *ha, float *hb)
{
    const dp_render_params *p = job->p;
    const dp_scene *sc = job->s;
    uint32_t pixel = (uint32_t)py * (uint32_t)p->width + (uint32_t)px;
    dp_rng pr = dp_rng_make(p->seed, pixel, 0x63616d);
    float sx, sy;
    dp_cmj((uint32_t)s, (uint32_t)p->spp, dp_rng_u32(&pr), &sx, &sy);
    float nx = (2.0f * ((float)px + sx) / (float)p->width - 1.0f) * job->cam.tan_half * job->cam.aspect;
    float ny = (1.0f - 2.0f * ((float)py + sy) / (float)p->height) * job->cam.tan_half;
    dp_ray ray;
    ray.o = job->cam.eye;
    ray.d = v3_norm(v3_add(job->cam.fwd, v3_add(v3_mul(job->cam.right, nx), v3_mul(job->cam.up, ny))));
    ray.tmax = INFINITY;
    ray.skip = DP_NO_TRI;
    ray.cone.width0 = 0.0f;
    ray.cone.spread = 2.0f * job->cam.tan_half / ((float)p->height * sqrtf((float)p->spp));
    st->camera_rays++;
    dp_hit hit;
    *ha = *hb = 1.0f;
    if (!dp_trace_nearest(&sc->bvh, &ray, &hit, cs))
        return 1.0f;
    dp_tri tri; /* the prepared scene's only copy is in the blocks */
    bvhw_block_triangle(sc->bvh.wide.blocks, hit.lane, &tri);
    dp_vec3 x, xerr, n = dp_tri_normal(&tri);
    dp_hit_point(&tri, &hit, &x, &xerr);
    if (v3_dot(n, ray.d) > 0.0f)
        n = v3_mul(n, -1.0f);
    float w0 = hit.t * ray.cone.spread; /* camera footprint at the hit (DESIGN.md "Cones") */

    dp_rng lr = dp_rng_make(p->light_seed ? p->light_seed : p->seed, pixel, 0x6c6974000000ull + (uint64_t)s);
    uint32_t pattern = dp_rng_u32(&lr);
    uint64_t key = dp_rng_u64(&lr); /* each ray's blending decisions: key + k */
    int nrays = job->plan.rays_per_sample;
    const int halves = p->estimate_error && nrays >= 2;
    uint32_t pattern_b = halves ? dp_rng_u32(&lr) : 0; /* drawn last: the other streams stay as they were */
    float sum = 0.0f, half[2] = {0.0f, 0.0f};
    ray_queue q = {.acc = NULL}, *qp = halves ? NULL : &q; /* halves: one by one (ray_queue) */
    dp_ray occ;
    occ.skip = hit.tri;
    occ.cone.width0 = w0;
    if (p->effect == DP_AO) {
        dp_vec3 t, b;
        v3_basis(n, &t, &b);
        /* Each of N rays stands for 2pi/N sr: half-angle acos(1 - 1/N), capped short of 90 degrees. */
        float th = acosf(fmaxf(1.0f - 1.0f / (float)nrays, 0.0f));
        occ.cone.spread = 2.0f * tanf(fminf(th, 1.5f));
        for (int k = 0; k < nrays; k++) {
            float u, v;
            ray_stratum(halves, k, nrays, pattern, pattern_b, &u, &v);
            dp_vec3 l = dp_cosine_hemisphere(u, v);
            occ.d = v3_add(v3_add(v3_mul(t, l.x), v3_mul(b, l.y)), v3_mul(n, l.z));
            occ.o = dp_offset_origin(x, xerr, n, occ.d);
            occ.tmax = p->ao_distance;
            add_ray(job, &occ, key + (uint64_t)k, halves ? half + (k & 1) : &sum, qp, ts);
        }
    } else {
        const dp_light *l = &sc->lights[p->light];
        for (int k = 0; k < nrays; k++) {
            float u = 0.5f, v = 0.5f, dist, patch;
            if (nrays > 1)
                ray_stratum(halves, k, nrays, pattern, pattern_b, &u, &v);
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
            add_ray(job, &occ, key + (uint64_t)k, halves ? half + (k & 1) : &sum, qp, ts);
        }
    }
    flush_rays(job, &q, ts);
    st->occlusion_rays += (uint64_t)nrays;
    if (halves)
        sum = half[0] + half[1];
    float value = output_value(job, sum / (float)nrays, x, n);
    if (halves) {
        *ha = output_value(job, half[0] / (float)((nrays + 1) / 2), x, n);
        *hb = output_value(job, half[1] / (float)(nrays / 2), x, n);
    } else {
        *ha = *hb = value;
    }
    return value;
}

/* Nonzero once the render is asked to stop: cancelled, or past its deadline. */
static int stop_asked(const dp_render_params *p)
{
    return (p->cancel && atomic_load(p->cancel)) || (p->deadline > 0.0 && dp_now_seconds() > p->deadline);
}

static void render_tile(render_job *job, int t, dp_render_stats *st, dp_trace_stats *cs, dp_trace_stats *ts)
{
    int tx = t % job->tiles_x, ty = t / job->tiles_x;
    int x0 = job->wx + tx * job->tile, y0 = job->wy + ty * job->tile;
    int x1 = x0 + job->tile < job->wx + job->ww ? x0 + job->tile : job->wx + job->ww;
    int y1 = y0 + job->tile < job->wy + job->wh ? y0 + job->tile : job->wy + job->wh;
    const int packed = job->p->tile_packed, stride = job->p->tile_stride > 1 ? job->p->tile_stride : 1;
    const size_t base = packed ? (size_t)(t / stride) * (size_t)job->tile * (size_t)job->tile : 0;
    for (int y = y0; y < y1; y++) {
        /* Checked per row too, so a cancelled render stops within milliseconds. */
        if (stop_asked(job->p))
            return;
        for (int x = x0; x < x1; x++) {
            float acc = 0.0f;
            double acc_a = 0.0, acc_b = 0.0;
            for (int s = 0; s < job->p->spp; s++) {
                float ha, hb;
                acc += shade_sample(job, x, y, s, st, cs, ts, &ha, &hb);
                acc_a += ha;
                acc_b += hb;
            }
            size_t i = packed ? base + (size_t)(y - y0) * (size_t)job->tile + (size_t)(x - x0)
                              : (size_t)(y - job->wy) * (size_t)job->ww + (size_t)(x - job->wx);
            job->pixels[i] = acc / (float)job->p->spp;
            if (job->p->half_a)
                job->p->half_a[i] = (float)(acc_a / job->p->spp);
            double d = (acc_a - acc_b) / job->p->spp;
            st->half_diff2 += d * d;
            st->pixels++;
        }
    }
}

/* Renders tiles [begin, end), adding their statistics to the job's. Returns 1 once
 * the render is cancelled (the tile under way is not counted), else 0. */
static int render_tiles(void *arg, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    render_job *job = arg;
    int stop = 0;
    for (uint32_t t = begin; t < end && !stop; t++) {
        dp_render_stats st = {0};
        dp_trace_stats cs = {0}, ts = {0}; /* camera rays, occlusion rays */
        if (stop_asked(job->p))
            return 1;
        if (job->p->tile_stride > 1 && t % (uint32_t)job->p->tile_stride != 0)
            continue;
        double c0 = dp_thread_cpu_seconds();
        render_tile(job, (int)t, &st, &cs, &ts);
        st.cpu_seconds = dp_thread_cpu_seconds() - c0;
        if (stop_asked(job->p))
            stop = 1;
        else if (job->p->tiles_done)
            atomic_fetch_add(job->p->tiles_done, 1);
        pthread_mutex_lock(&job->lock);
        job->total.camera_rays += st.camera_rays;
        job->total.occlusion_rays += st.occlusion_rays;
        job->total.tiles += !stop;
        job->total.node_visits += cs.node_visits + ts.node_visits;
        job->total.tri_tests += cs.tri_tests + ts.tri_tests;
        job->total.occlusion_node_visits += ts.node_visits;
        job->total.occlusion_tri_tests += ts.tri_tests;
        job->total.terminated_at_nodes += ts.terminated_at_nodes;
        job->total.occlusion_cone_visits += ts.cone_visits;
        job->total.occlusion_stop_candidates += ts.stop_candidates;
        job->total.cpu_seconds += st.cpu_seconds;
        job->total.pixels += st.pixels;
        job->total.half_diff2 += st.half_diff2;
        pthread_mutex_unlock(&job->lock);
    }
    return stop;
}

dp_status dp_render(const dp_scene *s, const dp_render_params *p, float *pixels, dp_render_stats *stats,
                    dp_error *err)
{
    double t0 = dp_now_seconds();
    dp_status st = dp_render_validate(s, p, 1, err);
    if (st != DP_OK)
        return st;
    render_job job;
    memset(&job, 0, sizeof job);
    job.s = s;
    job.p = p;
    job.traverse = p->traverse;
    job.traverse.near = pf_near_for_effect(&p->traverse, p->effect == DP_SHADOW);
    cam_setup(&p->camera, p->width, p->height, &job.cam);
    dp_render_plan(s, p, &job.plan);
    if (job.plan.prefiltered && p->traverse.lambda == PF_LAMBDA_AUTO) {
        job.traverse.lambda = dp_lambda_auto(s, p, &job.traverse.band); /* calibrates at the first */
        if (!(job.traverse.lambda > 0.0f)) /* the calibration: no stops, ordinary rays */
            plan_no_stops(&job.plan);
    }
    dp_render_window(p, &job.wx, &job.wy, &job.ww, &job.wh);
    job.tile = p->tile_size > 0 ? p->tile_size : 32;
    job.tiles_x = (job.ww + job.tile - 1) / job.tile;
    job.ntiles = job.tiles_x * ((job.wh + job.tile - 1) / job.tile);
    job.pixels = pixels;
    pthread_mutex_init(&job.lock, NULL);
    dp_parallel_for(p->threads, (uint32_t)job.ntiles, 1, render_tiles, &job);
    pthread_mutex_destroy(&job.lock);
    job.total.render_seconds = dp_now_seconds() - t0;
    job.total.lambda = job.plan.prefiltered ? job.traverse.lambda : 0.0f;
    job.total.band = job.plan.prefiltered ? job.traverse.band : 0.0f;
    if (p->estimate_error && job.plan.rays_per_sample >= 2) {
        job.total.half_rays[0] = (job.plan.rays_per_sample + 1) / 2;
        job.total.half_rays[1] = job.plan.rays_per_sample / 2;
    }
    if (stats)
        *stats = job.total;
    int wanted = job.ntiles;
    if (p->tile_stride > 1)
        wanted = (job.ntiles + p->tile_stride - 1) / p->tile_stride;
    if (job.total.tiles < wanted)
        return dp_fail(err, DP_ERR_CANCELLED, "", "render cancelled after %d of %d tiles", job.total.tiles,
                       wanted);
    return DP_OK;
}

double dp_render_estimated_rmse(const dp_render_stats *st)
{
    double na = st->half_rays[0], nb = st->half_rays[1], n = na + nb;
    if (st->pixels == 0 || !(nb > 0))
        return 0.0;
    return sqrt(st->half_diff2 / (double)st->pixels * na * nb / (n * n));
}

void dp_render_stats_add(dp_render_stats *a, const dp_render_stats *b)
{
    a->camera_rays += b->camera_rays;
    a->occlusion_rays += b->occlusion_rays;
    a->node_visits += b->node_visits;
    a->tri_tests += b->tri_tests;
    a->occlusion_node_visits += b->occlusion_node_visits;
    a->occlusion_tri_tests += b->occlusion_tri_tests;
    a->terminated_at_nodes += b->terminated_at_nodes;
    a->occlusion_cone_visits += b->occlusion_cone_visits;
    a->occlusion_stop_candidates += b->occlusion_stop_candidates;
    if (!(a->lambda > 0.0f)) {
        a->lambda = b->lambda;
        a->band = b->band;
    }
    a->tiles += b->tiles;
    a->cpu_seconds += b->cpu_seconds;
    a->pixels += b->pixels;
    a->half_diff2 += b->half_diff2;
    if (b->half_rays[1] > 0) {
        a->half_rays[0] = b->half_rays[0];
        a->half_rays[1] = b->half_rays[1];
    }
}
