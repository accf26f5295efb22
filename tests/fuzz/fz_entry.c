/* fz_entry.c - the fuzz entries of fz_entry.h: each hands bytes to one parser,
 * then checks what its contract promises (an error carries a message; what
 * loads is finite, in range and renderable to values in [0, 1]). */
#include "fz_entry.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../../api/api.h"
#include "core/util/hash.h"
#include "core/scene/mesh.h"
#include "core/render/render.h"
#include "core/scene/scene_impl.h" /* the fuzz targets read a scene's inside */
#include "core/scene/scene.h"
#include "core/io/scenefile.h"

/* Never compiled out: a broken promise must stop the fuzzer (and fail the replay). */
#define FZ_CHECK(c)                                                                              \
    do {                                                                                         \
        if (!(c)) {                                                                              \
            fprintf(stderr, "fuzz: broken invariant %s at %s:%d\n", #c, __FILE__, __LINE__);     \
            abort();                                                                             \
        }                                                                                        \
    } while (0)

#define FZ_HEADER_BYTES 128 /* core/io/scenefile_format.h: the checksum at 32..63 covers [128, len) */
#define FZ_FILE_BYTES_AT 24

static char scratch[64]; /* the scene target's base_dir, "" until made */

/* A failed call must say why. */
static void check_error(const dp_error *err)
{
    FZ_CHECK(err->code != DP_OK);
    FZ_CHECK(err->message[0] != '\0');
    FZ_CHECK(memchr(err->message, '\0', sizeof err->message) && memchr(err->field, '\0', sizeof err->field));
}

/* Every triangle that got in is usable: finite, not degenerate, opacity in [0, 1]. */
static void check_tris(const dp_tri *t, uint32_t n)
{
    for (uint32_t i = 0; i < n; i++) {
        FZ_CHECK(!dp_tri_is_degenerate(t[i].v[0], t[i].v[1], t[i].v[2]));
        FZ_CHECK(t[i].alpha >= 0.0f && t[i].alpha <= 1.0f);
    }
}

/* What a loaded scene promises, geometry and parameters alike. */
static void check_scene(const dp_scene *s, uint32_t limit)
{
    FZ_CHECK(s->geom.count >= 1 && s->geom.count <= limit);
    /* A prepared scene (read from a scene file) keeps them in the wide tree's blocks only. */
    if (s->geom.tris) {
        check_tris(s->geom.tris, s->geom.count);
    } else {
        FZ_CHECK(s->bvh.ntris == s->geom.count);
        dp_tri *own;
        const dp_tri *t = bvh_triangles(&s->bvh, &own);
        FZ_CHECK(t != NULL && own != NULL);
        check_tris(t, s->bvh.ntris);
        free(own);
    }
    FZ_CHECK(s->nlights >= 0 && s->nlights <= DP_MAX_LIGHTS);
    FZ_CHECK(s->neffects >= 1 && s->neffects <= 2);
    FZ_CHECK(s->ao_distance > 0.0f && isfinite(s->ao_distance));
    FZ_CHECK(s->camera.fov_deg > 0.0f && s->camera.fov_deg < 180.0f);
    FZ_CHECK(v3_finite(s->camera.eye) && v3_finite(s->camera.look_at) && v3_finite(s->camera.up));
}

/* Renders p (already validated) and checks every pixel is finite and in [0, 1]. */
static void render_check(const dp_scene *s, const dp_render_params *p)
{
    int x, y, w, h;
    dp_render_window(p, &x, &y, &w, &h);
    float *px = malloc((size_t)w * (size_t)h * sizeof *px);
    FZ_CHECK(px);
    dp_render_stats st;
    dp_error err;
    dp_error_clear(&err);
    dp_status rc = dp_render(s, p, px, &st, &err);
    FZ_CHECK(rc == DP_OK);
    for (int i = 0; i < w * h; i++)
        FZ_CHECK(isfinite(px[i]) && px[i] >= 0.0f && px[i] <= 1.0f);
    free(px);
}

/* 4x4 renders of a prepared scene: every effect it can render, both modes. */
static void render_small(const dp_scene *s)
{
    for (int e = DP_SHADOW; e <= DP_AO; e++)
        for (int m = DP_MODE_PREFILTERED; m <= DP_MODE_ORDINARY; m++) {
            if (e == DP_SHADOW && s->nlights == 0)
                continue;
            dp_render_params p;
            dp_render_defaults(s, &p);
            p.effect = e;
            p.mode = (dp_mode)m;
            p.width = p.height = 4;
            p.spp = 1;
            p.rays = 2;
            p.light = s->nlights > 0 ? s->nlights - 1 : 0;
            dp_error err;
            dp_status rc = dp_render_validate(s, &p, 1, &err);
            if (rc != DP_OK)
                fprintf(stderr, "fuzz: a loaded scene's defaults do not validate: %s\n", err.message);
            FZ_CHECK(rc == DP_OK);
            render_check(s, &p);
        }
}

/* Builds, prefilters (one thread) and renders a small loaded scene. */
static void prepare_render(dp_scene *s)
{
    dp_error err;
    dp_error_clear(&err);
    dp_status rc = dp_scene_prepare(s, 1, NULL, &err);
    if (rc != DP_OK)
        fprintf(stderr, "fuzz: preparing a loaded scene failed: %s\n", err.message);
    FZ_CHECK(rc == DP_OK);
    render_small(s);
}

/* A prepared scene survives its scene file: it encodes, and that decodes to the same sizes. */
static void check_file_round_trip(const dp_scene *s, const char *id)
{
    unsigned char *buf;
    size_t len;
    dp_error err;
    FZ_CHECK(dp_scenefile_encode(s, id, &buf, &len, &err) == DP_OK);
    dp_scene *r = dp_scenefile_decode(buf, len, NULL, &err);
    if (!r)
        fprintf(stderr, "fuzz: a scene's own scene file does not decode: %s\n", err.message);
    FZ_CHECK(r && r->bvh.nnodes == s->bvh.nnodes && r->geom.count == s->geom.count);
    dp_scene_free(r);
    free(buf);
}

/* Removes the scratch folder; registered with atexit, also called by the replay. */
void fz_cleanup(void)
{
    if (!scratch[0])
        return;
    char path[128];
    snprintf(path, sizeof path, "%s/tri.obj", scratch);
    unlink(path);
    rmdir(scratch);
    scratch[0] = '\0';
}

/* Makes the scratch folder holding tri.obj once; returns its path. */
static const char *scratch_dir(void)
{
    if (scratch[0])
        return scratch;
    char tmpl[] = "/tmp/dapple-fuzz-XXXXXX";
    FZ_CHECK(mkdtemp(tmpl));
    snprintf(scratch, sizeof scratch, "%s", tmpl);
    atexit(fz_cleanup);
    char path[128];
    snprintf(path, sizeof path, "%s/tri.obj", scratch);
    FILE *f = fopen(path, "w");
    FZ_CHECK(f);
    fputs("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n", f);
    FZ_CHECK(fclose(f) == 0);
    return scratch;
}

int fz_scene(const uint8_t *data, size_t size)
{
    dp_load_opts o = {scratch_dir(), 1, FZ_MAX_TRIANGLES};
    dp_error err;
    dp_error_clear(&err);
    dp_scene *s = dp_scene_parse((const char *)data, size, &o, &err);
    if (!s) {
        check_error(&err);
        return 0;
    }
    check_scene(s, FZ_MAX_TRIANGLES);
    if (s->geom.count <= FZ_RENDER_MAX_TRIS) {
        prepare_render(s);
        check_file_round_trip(s, "fz");
    }
    dp_scene_free(s);
    return 0;
}

/* ---- render requests ---- */

static const char REQ_SCENE[] =
    "{\"name\":\"fz\",\"geometry\":[{\"procedural\":\"ground\",\"size\":4},"
    "{\"triangles\":[0,0.5,0, 1,0.5,0, 0,0.5,1], \"opacity\":0.5},"
    "{\"procedural\":\"blob\",\"resolution\":4,\"radius\":0.4,\"transform\":{\"translate\":[0,0.6,0]}}],"
    "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,3,-1],\"u\":[2,0,0],\"v\":[0,0,2]},"
    "{\"type\":\"sphere\",\"center\":[1,2,0],\"radius\":0.3},{\"type\":\"point\",\"position\":[0,2,0]},"
    "{\"type\":\"distant\",\"direction\":[0,-1,0.2],\"angle_deg\":3}],"
    "\"effects\":[\"shadow\",\"ao\"]}";

/* The prepared scene requests are parsed against; made once, kept for the process. */
static const dp_scene *req_scene(void)
{
    static dp_scene *s;
    if (s)
        return s;
    dp_error err;
    s = dp_scene_parse(REQ_SCENE, sizeof REQ_SCENE - 1, NULL, &err);
    FZ_CHECK(s && dp_scene_prepare(s, 1, NULL, &err) == DP_OK);
    return s;
}

/* Decodes %XX escapes in place, as the HTTP layer does before the API sees them. */
static void percent_decode(char *s)
{
    static const char hex[] = "0123456789abcdef0123456789ABCDEF";
    char *w = s;
    for (char *r = s; *r; r++) {
        const char *h1, *h2;
        if (r[0] == '%' && r[1] && r[2] && (h1 = strchr(hex, r[1])) && (h2 = strchr(hex, r[2]))) {
            *w++ = (char)(((h1 - hex) % 16) * 16 + (h2 - hex) % 16);
            r += 2;
        } else {
            *w++ = *r;
        }
    }
    *w = '\0';
}

/* Splits "k=v&k2&..." in place into kv (value NULL without '='). Returns the
 * count, or -1 past API_MAX_QUERY (the server refuses such a request). */
static int split_query(char *q, api_kv *kv)
{
    int n = 0;
    char *save = NULL;
    for (char *tok = strtok_r(q, "&", &save); tok; tok = strtok_r(NULL, "&", &save)) {
        if (n == API_MAX_QUERY)
            return -1;
        char *eq = strchr(tok, '=');
        if (eq)
            *eq = '\0';
        percent_decode(tok);
        if (eq)
            percent_decode(eq + 1);
        kv[n].key = tok;
        kv[n].value = eq ? eq + 1 : NULL;
        n++;
    }
    return n;
}

/* A refused request maps to a documented error response. */
static void check_error_response(const dp_error *err)
{
    check_error(err);
    api_response r;
    api_response_init(&r);
    api_error_from_dp(&r, err);
    FZ_CHECK(r.status >= 400 && r.status < 600 && r.body && r.body_len > 0);
    api_response_free(&r);
}

/* Parses the request object against the scene; renders it if it is cheap. */
static void parse_render(const cJSON *root, const dp_scene *s)
{
    api_render_req req;
    dp_error err;
    dp_error_clear(&err);
    if (api_render_parse(root, s, &req, &err) != DP_OK) {
        check_error_response(&err);
        return;
    }
    const dp_render_params *p = &req.params;
    FZ_CHECK(p->width >= 1 && p->width <= DP_MAX_IMAGE_SIDE && p->height >= 1 && p->height <= DP_MAX_IMAGE_SIDE);
    FZ_CHECK(p->spp >= 1 && p->spp <= DP_MAX_SPP && p->rays >= 1 && p->rays <= DP_MAX_RAYS);
    FZ_CHECK(p->threads == 1 && api_render_mime(req.format));
    int x, y, w, h;
    dp_render_window(p, &x, &y, &w, &h);
    FZ_CHECK(w >= 1 && h >= 1 && x >= 0 && y >= 0 && x + w <= p->width && y + h <= p->height);
    uint64_t rays = (uint64_t)w * (uint64_t)h * (uint64_t)p->spp * (1u + (uint64_t)p->rays);
    if (rays <= FZ_RENDER_MAX_RAYS)
        render_check(s, p);
}

int fz_render_request(const uint8_t *data, size_t size)
{
    if (size < 1)
        return 0;
    const dp_scene *s = req_scene();
    const char *body = (const char *)data + 1;
    size_t len = size - 1;
    dp_error err;
    dp_error_clear(&err);
    cJSON *root;
    if (data[0] % 2 == 0) {
        root = api_parse_json_body(body, len, &err);
    } else {
        char *q = malloc(len + 1);
        FZ_CHECK(q);
        memcpy(q, body, len);
        q[len] = '\0';
        api_kv kv[API_MAX_QUERY];
        int n = split_query(q, kv);
        root = n < 0 ? NULL : api_render_query_to_json(kv, n, &err);
        if (n < 0)
            dp_fail(&err, DP_ERR_INVALID, "", "too many query parameters");
        free(q);
    }
    if (!root) {
        check_error_response(&err);
        return 0;
    }
    parse_render(root, s);
    cJSON_Delete(root);
    return 0;
}

/* ---- meshes ---- */

/* Wraps loaded triangles (moved out of l) in a scene with default camera and AO. */
static dp_scene *scene_from_list(dp_trilist *l)
{
    dp_scene *s = calloc(1, sizeof *s);
    FZ_CHECK(s);
    atomic_init(&s->refs, 1);
    s->geom = *l;
    dp_trilist_init(l);
    s->bmin = s->bmax = s->geom.tris[0].v[0];
    for (uint32_t i = 0; i < s->geom.count; i++)
        for (int k = 0; k < 3; k++) {
            s->bmin = v3_min(s->bmin, s->geom.tris[i].v[k]);
            s->bmax = v3_max(s->bmax, s->geom.tris[i].v[k]);
        }
    cJSON *empty = cJSON_CreateObject();
    dp_error err;
    dp_status rc = dp_scene_parse_meta(empty, s, &err);
    cJSON_Delete(empty);
    if (rc != DP_OK) { /* e.g. a mesh so large or flat that no default camera fits: not a bug */
        dp_scene_free(s);
        return NULL;
    }
    return s;
}

int fz_mesh(const uint8_t *data, size_t size)
{
    static const char *const hints[] = {"obj", "ply", "gltf", "glb", "stl"};
    if (size < 1)
        return 0;
    dp_trilist l;
    dp_trilist_init(&l);
    l.limit = FZ_MAX_TRIANGLES;
    dp_error err;
    dp_error_clear(&err);
    dp_status rc = dp_mesh_load_memory(data + 1, size - 1, hints[data[0] % 5], 0.5f, &l, "mesh", &err);
    if (rc != DP_OK) {
        check_error(&err);
        FZ_CHECK(l.count == 0);
        dp_trilist_free(&l);
        return 0;
    }
    FZ_CHECK(l.count >= 1 && l.count <= FZ_MAX_TRIANGLES);
    check_tris(l.tris, l.count);
    if (l.count <= FZ_RENDER_MAX_TRIS) {
        dp_scene *s = scene_from_list(&l);
        if (s) {
            prepare_render(s);
            dp_scene_free(s);
        }
    }
    dp_trilist_free(&l);
    return 0;
}

/* ---- prefiltered scene files ---- */

int fz_scenefile(const uint8_t *data, size_t size)
{
    if (size < 1)
        return 0;
    size_t len = size - 1;
    /* A malloc'ed copy: the decoder reads its arrays in place, 64-byte aligned
     * relative to the start, as a file read into memory is. */
    unsigned char *buf = malloc(len ? len : 1);
    FZ_CHECK(buf);
    memcpy(buf, data + 1, len);
    if (len >= FZ_HEADER_BYTES && (data[0] & 2)) {
        uint64_t n = len;
        memcpy(buf + FZ_FILE_BYTES_AT, &n, sizeof n);
    }
    if (len >= FZ_HEADER_BYTES && (data[0] & 1))
        FZ_CHECK(dp_scenefile_seal(buf, len) == 0);
    char id[DP_SCENEFILE_ID_LEN + 1];
    dp_error err;
    dp_error_clear(&err);
    dp_scene *s = dp_scenefile_decode(buf, len, id, &err);
    free(buf);
    if (!s) {
        check_error(&err);
        return 0;
    }
    FZ_CHECK(strlen(id) <= DP_SCENEFILE_ID_LEN);
    check_scene(s, DP_MAX_TRIANGLES);
    FZ_CHECK(!s->bvh.nodes && s->bvh.wide.nblocks && s->bvh.nnodes >= 1 && s->bvh.ntris == s->geom.count && s->pf.nnodes == s->bvh.nnodes);
    render_small(s);
    check_file_round_trip(s, id); /* what decodes re-encodes, and decodes again */
    dp_scene_free(s);
    return 0;
}

fz_fn fz_target(const char *name)
{
    static const struct {
        const char *name;
        fz_fn fn;
    } t[] = {{"scene", fz_scene}, {"render_request", fz_render_request}, {"mesh", fz_mesh},
             {"scenefile", fz_scenefile}};
    for (size_t i = 0; i < sizeof t / sizeof t[0]; i++)
        if (strcmp(name, t[i].name) == 0)
            return t[i].fn;
    return NULL;
}
