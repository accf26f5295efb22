/* scene.c - the scene description of API.md into a dp_scene.
 *
 * Validation is strict: unknown fields, wrong types, NaN/Inf and out-of-range
 * values fail with the field named (e.g. "geometry[1].opacity"), so a typo never
 * silently renders something else. */
#include "scene_impl.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <string.h>

#include "core/prefilter/pf_coverage.h"
#include "core/util/clock.h"
#include "core/util/fileio.h"
#include "core/util/jsonutil.h"
#include "core/util/path.h"
#include "mesh.h"
#include "procedural.h"
#include "scene_alpha.h"

#define SCENE_MAX_FILE_BYTES (1u << 30)

#define TRY(x) DP_TRY(x)

/* A 3x4 affine matrix, rows. */
typedef struct xform {
    float m[3][4];
} xform;

static dp_vec3 xform_apply(const xform *x, dp_vec3 p)
{
    return v3(x->m[0][0] * p.x + x->m[0][1] * p.y + x->m[0][2] * p.z + x->m[0][3],
              x->m[1][0] * p.x + x->m[1][1] * p.y + x->m[1][2] * p.z + x->m[1][3],
              x->m[2][0] * p.x + x->m[2][1] * p.y + x->m[2][2] * p.z + x->m[2][3]);
}

static const char *const XFORM_KEYS[] = {"translate", "rotate_deg", "scale", NULL};

/* M = T * Rz * Ry * Rx * S: scale first, then rotate about x, y, z, then translate. */
static dp_status parse_xform(const cJSON *t, const char *pf, xform *x, int *identity, dp_error *err)
{
    char path[160];
    dp_vec3 tr, rot, sc;
    *identity = 1;
    memset(x, 0, sizeof *x);
    x->m[0][0] = x->m[1][1] = x->m[2][2] = 1.0f;
    if (!t)
        return DP_OK;
    if (!cJSON_IsObject(t))
        return dp_fail(err, DP_ERR_INVALID, pf, "%s must be an object", pf);
    TRY(dp_json_check_keys(t, XFORM_KEYS, pf, err));
    TRY(dp_json_vec3(t, "translate", v3(0, 0, 0), &tr, pf, err));
    TRY(dp_json_vec3(t, "rotate_deg", v3(0, 0, 0), &rot, pf, err));
    const cJSON *s = cJSON_GetObjectItemCaseSensitive(t, "scale");
    if (cJSON_IsNumber(s)) {
        double k;
        TRY(dp_json_num(t, "scale", 1.0, -1e30, 1e30, &k, pf, err));
        sc = v3((float)k, (float)k, (float)k);
    } else {
        TRY(dp_json_vec3(t, "scale", v3(1, 1, 1), &sc, pf, err));
    }
    if (sc.x == 0.0f || sc.y == 0.0f || sc.z == 0.0f)
        return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, pf, "scale"), "%s must be nonzero", path);
    const double d2r = 3.14159265358979323846 / 180.0;
    double cx = cos(rot.x * d2r), sx = sin(rot.x * d2r), cy = cos(rot.y * d2r), sy = sin(rot.y * d2r);
    double cz = cos(rot.z * d2r), sz = sin(rot.z * d2r);
    double r[3][3] = {{cy * cz, sx * sy * cz - cx * sz, cx * sy * cz + sx * sz},
                      {cy * sz, sx * sy * sz + cx * cz, cx * sy * sz - sx * cz},
                      {-sy, sx * cy, cx * cy}};
    double scv[3] = {sc.x, sc.y, sc.z}, trv[3] = {tr.x, tr.y, tr.z};
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++)
            x->m[i][j] = (float)(r[i][j] * scv[j]);
        x->m[i][3] = (float)trv[i];
    }
    *identity = tr.x == 0 && tr.y == 0 && tr.z == 0 && rot.x == 0 && rot.y == 0 && rot.z == 0 && sc.x == 1 &&
                sc.y == 1 && sc.z == 1;
    return DP_OK;
}

/* Transforms tris[from..) in place, dropping (and counting) any the transform made degenerate. */
static void transform_range(dp_trilist *l, uint32_t from, const xform *x)
{
    uint32_t w = from;
    for (uint32_t i = from; i < l->count; i++) {
        dp_tri t = l->tris[i];
        for (int k = 0; k < 3; k++)
            t.v[k] = xform_apply(x, t.v[k]);
        if (dp_tri_is_degenerate(t.v[0], t.v[1], t.v[2])) {
            l->degenerate++;
            continue;
        }
        if (l->uv)
            l->uv[w] = l->uv[i];
        l->tris[w++] = t;
    }
    l->count = w;
}

static const char *const ITEM_KEYS[] = {"mesh", "triangles", "opacity", "transform", "alpha_texture",
                                         "alpha_channel", "alpha_mode", "alpha_cutoff", "alpha_wrap", "uv", NULL};

static dp_status parse_geometry_item(const cJSON *it, int idx, const dp_load_opts *o, dp_trilist *out,
                                     dp_alpha *alpha, dp_error *err)
{
    char pf[64], path[160];
    snprintf(pf, sizeof pf, "geometry[%d]", idx);
    if (!cJSON_IsObject(it))
        return dp_fail(err, DP_ERR_INVALID, pf, "%s must be an object", pf);
    xform x;
    int identity;
    TRY(parse_xform(cJSON_GetObjectItemCaseSensitive(it, "transform"), dp_json_path(path, sizeof path, pf, "transform"),
                    &x, &identity, err));
    uint32_t from = out->count;
    const cJSON *mesh = cJSON_GetObjectItemCaseSensitive(it, "mesh");
    const cJSON *tris = cJSON_GetObjectItemCaseSensitive(it, "triangles");
    const cJSON *proc = cJSON_GetObjectItemCaseSensitive(it, "procedural");
    if ((mesh != NULL) + (tris != NULL) + (proc != NULL) != 1)
        return dp_fail(err, DP_ERR_INVALID, pf, "%s needs exactly one of mesh, procedural, triangles", pf);
    dp_status st;
    if (proc) {
        st = dp_procedural(it, pf, out, err);
    } else {
        double opacity;
        TRY(dp_json_check_keys(it, ITEM_KEYS, pf, err));
        TRY(dp_json_num(it, "opacity", 1.0, 0.0, 1.0, &opacity, pf, err));
        dp_mesh_tex mt;
        TRY(dp_scene_alpha_item(it, pf, o, alpha, &mt, err));
        if (mesh) {
            char full[PATH_MAX];
            dp_json_path(path, sizeof path, pf, "mesh");
            if (!cJSON_IsString(mesh))
                return dp_fail(err, DP_ERR_INVALID, path, "%s must be a string", path);
            TRY(dp_path_resolve(mesh->valuestring, o ? o->base_dir : NULL, o && o->confine, path, full, sizeof full, err));
            /* Confined, the open itself is checked again (nothing may change between the two). */
            st = o && o->confine
                     ? dp_mesh_load_tex_at(o->base_dir, mesh->valuestring, (float)opacity, mt.none ? NULL : &mt, out,
                                           path, err)
                     : dp_mesh_load_tex(full, (float)opacity, mt.none ? NULL : &mt, out, path, err);
        } else {
            dp_json_path(path, sizeof path, pf, "triangles");
            int n = cJSON_IsArray(tris) ? cJSON_GetArraySize(tris) : -1;
            if (n <= 0 || n % 9 != 0)
                return dp_fail(err, DP_ERR_INVALID, path, "%s must be a non-empty array of 9k numbers", path);
            const cJSON *e = tris->child, *ue;
            TRY(dp_scene_alpha_uv_start(it, pf, (uint32_t)(n / 9), mt.override, &ue, err));
            st = DP_OK;
            for (int t = 0; t < n / 9 && st == DP_OK; t++) {
                dp_tri_uv uv = {{0, 0, 0}, {0, 0, 0}, DP_NO_TEX};
                if (ue)
                    TRY(dp_scene_alpha_uv_next(&ue, pf, (uint32_t)t, mt.override, &uv, err));
                float c[9];
                for (int k = 0; k < 9; k++, e = e->next) {
                    if (!cJSON_IsNumber(e) || !isfinite(e->valuedouble) || fabs(e->valuedouble) > 3.0e38)
                        return dp_fail(err, DP_ERR_INVALID, path, "%s[%d] must be a finite number", path, t * 9 + k);
                    c[k] = (float)e->valuedouble;
                }
                st = dp_trilist_push_uv(out, v3(c[0], c[1], c[2]), v3(c[3], c[4], c[5]), v3(c[6], c[7], c[8]),
                                        (float)opacity, &uv, err);
            }
        }
    }
    if (st != DP_OK)
        return st;
    if (!identity)
        transform_range(out, from, &x);
    return DP_OK;
}

static const char *const SCENE_KEYS[] = {"name", "geometry", "lights", "camera", "effects", "ao", "prefilter", NULL};

static dp_status parse_scene(const cJSON *root, const dp_load_opts *o, dp_scene *s, dp_error *err)
{
    if (!cJSON_IsObject(root))
        return dp_fail(err, DP_ERR_INVALID, "", "a scene must be a JSON object");
    TRY(dp_json_check_keys(root, SCENE_KEYS, "", err));
    TRY(dp_json_str(root, "name", "", s->name, sizeof s->name, "", err));
    for (const char *c = s->name; *c; c++)
        if (!((*c >= 'a' && *c <= 'z') || (*c >= 'A' && *c <= 'Z') || (*c >= '0' && *c <= '9') || *c == '-' ||
              *c == '_' || *c == '.'))
            return dp_fail(err, DP_ERR_INVALID, "name", "name may hold only letters, digits, '-', '_' and '.'");
    const cJSON *geo = cJSON_GetObjectItemCaseSensitive(root, "geometry");
    if (!cJSON_IsArray(geo) || cJSON_GetArraySize(geo) == 0)
        return dp_fail(err, DP_ERR_INVALID, "geometry", "geometry must be a non-empty array");
    s->geom.limit = o && o->max_triangles ? o->max_triangles : 0;
    int idx = 0;
    for (const cJSON *it = geo->child; it; it = it->next, idx++)
        TRY(parse_geometry_item(it, idx, o, &s->geom, &s->alpha, err));
    if (s->geom.count == 0)
        return dp_fail(err, DP_ERR_UNPROCESSABLE, "geometry",
                       "the scene has no usable triangles (%u degenerate dropped)", s->geom.degenerate);

    dp_vec3 lo = s->geom.tris[0].v[0], hi = lo;
    for (uint32_t i = 0; i < s->geom.count; i++)
        for (int k = 0; k < 3; k++) {
            lo = v3_min(lo, s->geom.tris[i].v[k]);
            hi = v3_max(hi, s->geom.tris[i].v[k]);
        }
    s->bmin = lo;
    s->bmax = hi;
    return dp_scene_parse_meta(root, s, err);
}

dp_scene *dp_scene_parse(const char *json, size_t len, const dp_load_opts *opts, dp_error *err)
{
    double t0 = dp_now_seconds();
    const char *end = NULL;
    cJSON *root = cJSON_ParseWithLengthOpts(json, len, &end, 0);
    if (!root) {
        size_t at = end && end >= json ? (size_t)(end - json) : 0;
        dp_fail(err, DP_ERR_INVALID, "", "malformed JSON near byte %zu", at);
        return NULL;
    }
    dp_scene *s = calloc(1, sizeof *s);
    if (!s) {
        cJSON_Delete(root);
        dp_fail(err, DP_ERR_NOMEM, "", "out of memory");
        return NULL;
    }
    atomic_init(&s->refs, 1);
    pthread_mutex_init(&s->lambda_lock, NULL);
    dp_trilist_init(&s->geom);
    dp_status st = parse_scene(root, opts, s, err);
    cJSON_Delete(root);
    if (st != DP_OK) {
        dp_scene_free(s);
        return NULL;
    }
    s->load_seconds = dp_now_seconds() - t0;
    return s;
}

dp_scene *dp_scene_load_file(const char *path, dp_error *err)
{
    char *buf;
    size_t len;
    if (dp_read_file(path, SCENE_MAX_FILE_BYTES, "scene", &buf, &len, err) != DP_OK)
        return NULL;
    dp_scene *s = dp_scene_parse_as_file(buf, len, path, err);
    free(buf);
    return s;
}

dp_scene *dp_scene_parse_as_file(const char *json, size_t len, const char *path, dp_error *err)
{
    char dir[PATH_MAX];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (slash)
        *slash = '\0';
    else
        snprintf(dir, sizeof dir, ".");
    dp_load_opts o = {dir, 0, 0};
    return dp_scene_parse(json, len, &o, err);
}

dp_status dp_scene_build(dp_scene *s, int threads, dp_error *err)
{
    uint32_t *leaf_src = NULL;
    dp_status st = bvh_build_binary(&s->bvh, s->geom.tris, s->geom.count, threads, s->geom.uv ? &leaf_src : NULL,
                                    err);
    if (st == DP_OK) {
        /* The BVH holds its own leaf-order copy: the loaded order goes now (the
         * count stays, for the summary), so the wide tree's arrays are built
         * in memory the process has touched already. Faulting fresh pages in
         * was a sixth of the bush's build on the AMD VM. */
        free(s->geom.tris);
        s->geom.tris = NULL;
        s->geom.cap = 0;
        st = bvh_build_wide(&s->bvh, threads, err);
    }
    if (st == DP_OK)
        st = dp_scene_alpha_attach(&s->alpha, &s->geom, leaf_src, &s->bvh, err);
    free(leaf_src);
    s->info.build_seconds = s->bvh.build_seconds;
    return st;
}

dp_status dp_scene_prepare(dp_scene *s, int threads, const atomic_int *cancel, dp_error *err)
{
    if (cancel && atomic_load(cancel))
        return dp_fail(err, DP_ERR_CANCELLED, "", "scene preparation cancelled");
    if (s->pf.flags) /* its build's arrays are gone (below) */
        return dp_fail(err, DP_ERR_INVALID, "", "the scene is prepared already");
    dp_status st = s->bvh.nodes ? DP_OK : dp_scene_build(s, threads, err);
    if (st != DP_OK)
        return st;
    pf_free(&s->pf);
    if (s->bvh.wide.alpha && !s->alpha.mean_cov && (st = pf_coverage_build(&s->alpha, threads, err)) != DP_OK)
        return st;
    st = pf_build(&s->pf, &s->bvh, &s->prefilter.build, threads, cancel, err);
    if (st != DP_OK)
        return st;
    s->info.prefilter_seconds = s->pf.seconds;
    s->info.translucent_nodes = s->pf.translucent_nodes;
    s->info.opaque_nodes = s->pf.opaque_nodes;
    s->info.measured_nodes = s->pf.measured_nodes;
    /* A prepared scene renders from the wide tree and its blocks: the BVH's
     * leaf-order copy and the BVH2 nodes go (the loaded order went once the
     * BVH2 was built, dp_scene_build). */
    bvh_drop_triangles(&s->bvh);
    bvh_drop_nodes(&s->bvh);
    free(s->geom.uv); /* the leaf-order copy (s->alpha.tri) stays */
    s->geom.uv = NULL;
    s->geom.cap = 0;
#ifdef __GLIBC__
    /* and the memory the build freed goes back to the system: glibc keeps freed
     * heap and thread-arena pages otherwise (33 MB of a daemon's 426 on the 2M bush) */
    malloc_trim(0);
#endif
    return DP_OK;
}

size_t dp_scene_bytes(const dp_scene *s)
{
    return sizeof *s + (size_t)s->geom.cap * (sizeof(dp_tri) + (s->geom.uv ? sizeof(dp_tri_uv) : 0)) +
           bvh_bytes(&s->bvh) + pf_bytes(&s->pf) + dp_alpha_bytes(&s->alpha);
}
