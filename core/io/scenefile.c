/* scenefile.c - writing prefiltered scene files (scenefile.h; the bytes:
 * scenefile_format.h; reading and verifying them: scenefile_read.c).
 * Little-endian only: the endianness marker refuses files from big-endian hosts
 * rather than byte-swapping them. */
#include "scenefile.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/util/fileio.h"
#include "core/util/hash.h"
#include "core/util/mem.h"
#include "core/util/parallel.h"
#include "core/scene/scene_impl.h"
#include "scenefile_alpha.h"
#include "scenefile_format.h"

static size_t align_up(size_t x) { return (x + SF_ALIGN - 1) & ~(size_t)(SF_ALIGN - 1); }

static cJSON *vec_json(dp_vec3 v)
{
    cJSON *a = cJSON_CreateArray();
    cJSON_AddItemToArray(a, cJSON_CreateNumber(v.x));
    cJSON_AddItemToArray(a, cJSON_CreateNumber(v.y));
    cJSON_AddItemToArray(a, cJSON_CreateNumber(v.z));
    return a;
}

/* The scene's non-geometry parts in the scene-description format, plus file facts.
 * A float at the top of its range (1e30, 0.99) rounds to a double just above it,
 * which the reader would refuse: the bound itself is
 * written instead, and it reads back as the same float. */
static char *meta_json(const dp_scene *s)
{
    cJSON *root = cJSON_CreateObject(), *sc = cJSON_AddObjectToObject(root, "scene");
    cJSON_AddStringToObject(sc, "name", s->name);
    cJSON *lights = cJSON_AddArrayToObject(sc, "lights");
    static const char *kinds[] = {"rect", "sphere", "point", "distant"};
    for (int i = 0; i < s->nlights; i++) {
        const dp_light *l = &s->lights[i];
        cJSON *o = cJSON_CreateObject();
        cJSON_AddStringToObject(o, "type", kinds[l->type]);
        if (l->type == DP_LIGHT_RECT) {
            cJSON_AddItemToObject(o, "corner", vec_json(l->p));
            cJSON_AddItemToObject(o, "u", vec_json(l->u));
            cJSON_AddItemToObject(o, "v", vec_json(l->v));
        } else if (l->type == DP_LIGHT_SPHERE) {
            cJSON_AddItemToObject(o, "center", vec_json(l->p));
            cJSON_AddNumberToObject(o, "radius", fmin(l->radius, 1e30));
        } else if (l->type == DP_LIGHT_POINT) {
            cJSON_AddItemToObject(o, "position", vec_json(l->p));
        } else {
            cJSON_AddItemToObject(o, "direction", vec_json(l->dir));
            cJSON_AddNumberToObject(o, "angle_deg", l->angle_deg);
        }
        cJSON_AddItemToArray(lights, o);
    }
    cJSON *cam = cJSON_AddObjectToObject(sc, "camera");
    cJSON_AddItemToObject(cam, "eye", vec_json(s->camera.eye));
    cJSON_AddItemToObject(cam, "look_at", vec_json(s->camera.look_at));
    cJSON_AddItemToObject(cam, "up", vec_json(s->camera.up));
    cJSON_AddNumberToObject(cam, "fov_deg", s->camera.fov_deg);
    cJSON *eff = cJSON_AddArrayToObject(sc, "effects");
    for (int i = 0; i < s->neffects; i++)
        cJSON_AddItemToArray(eff, cJSON_CreateString(dp_effect_name(s->effects[i])));
    cJSON_AddNumberToObject(cJSON_AddObjectToObject(sc, "ao"), "distance", fmin(s->ao_distance, 1e30));
    const dp_prefilter_params *pp = &s->prefilter;
    cJSON *pf = cJSON_AddObjectToObject(sc, "prefilter");
    cJSON_AddStringToObject(pf, "basis", pf_basis_name(pp->build.basis));
    cJSON_AddStringToObject(pf, "classify", pp->classify);
    cJSON_AddStringToObject(pf, "method", pf_method_name(pp->build.method));
    cJSON_AddNumberToObject(pf, "hc", pp->build.hc);
    cJSON_AddNumberToObject(pf, "samples", pp->build.samples);
    if (pp->traverse.lambda == PF_LAMBDA_AUTO)
        cJSON_AddStringToObject(pf, "lambda", "auto");
    else
        cJSON_AddNumberToObject(pf, "lambda", pp->traverse.lambda);
    cJSON_AddNumberToObject(pf, "band", fmin(pp->traverse.band, 0.99));
    cJSON_AddNumberToObject(pf, "min_height", pp->traverse.min_height);
    cJSON_AddStringToObject(pf, "transmittance", pf_transmittance_name(pp->traverse.transmittance));
    if (pp->traverse.stop_levels != PF_STOP_ALL) /* so a default scene's file stays readable by earlier builds */
        cJSON_AddStringToObject(pf, "stop_levels", pf_stop_levels_name(pp->traverse.stop_levels));
    cJSON *f = cJSON_AddObjectToObject(root, "file");
    cJSON_AddNumberToObject(f, "degenerate_dropped", s->geom.degenerate);
    cJSON_AddNumberToObject(f, "bvh_depth", s->bvh.depth);
    cJSON_AddNumberToObject(f, "solid_components", s->pf.solid_components);
    char *txt = cJSON_PrintUnformatted(root);
    cJSON_Delete(root);
    return txt;
}

typedef struct enc_part {
    uint32_t tag, elem;
    const void *data;
    uint64_t count;
} enc_part;

dp_status dp_scenefile_encode(const dp_scene *s, const char *id, unsigned char **out, size_t *len, dp_error *err)
{
    const dp_bvh *b = &s->bvh;
    const bvhw *w = &b->wide;
    const dp_prefilter *pf = &s->pf;
    if (!w->blocks || !pf->flags || !pf->stopw || pf->nwide != w->nnodes || pf->nnodes != b->nnodes)
        return dp_fail(err, DP_ERR_INVALID, "scene", "the scene is not prefiltered yet");
    char *meta = meta_json(s);
    if (!meta)
        return dp_fail(err, DP_ERR_NOMEM, "scene", "out of memory encoding the scene");
    const dp_alpha *al = w->alpha;
    sf_map *fmaps;
    unsigned char *codes;
    uint32_t nmaps;
    size_t ncodes;
    if (sf_alpha_pack(al, &fmaps, &nmaps, &codes, &ncodes) != DP_OK) {
        free(meta);
        return dp_fail(err, DP_ERR_NOMEM, "scene", "out of memory encoding the scene");
    }
    uint32_t nn = b->nnodes;
    sf_wide_header wh = {w->root, w->root_ref, b->ntris, nn, {0}, pf->root_stop_d2, 0};
    memcpy(wh.root_box, w->root_box, sizeof wh.root_box);
    /* The wide tree and the blocks as built: a reader maps them and renders at
     * once (no rebuild), and the blocks are the only copy of the triangles. */
    enc_part parts[] = {{SEC_META, 1, meta, strlen(meta)},
                        {SEC_WHDR, sizeof wh, &wh, 1},
                        {SEC_WNOD, sizeof(bvhw_node), w->nodes, w->nnodes},
                        {SEC_WFLD, sizeof(bvhw_folded), w->folded, w->nnodes},
                        {SEC_BLK4, sizeof(tri4_block), w->blocks, w->nblocks},
                        {SEC_WSUB, sizeof(bvhw_sub), w->sub, w->nblocks},
                        {SEC_PFA8, 1, pf->alpha8, pf->alpha8 ? (uint64_t)nn * pf_a8_stride(pf->params.basis) : 0},
                        {SEC_PFSH, sizeof(int16_t), pf->sh, pf->sh ? (uint64_t)nn * PF_SH6_STRIDE : 0},
                        {SEC_PFFL, 1, pf->flags, nn},
                        {SEC_PFHT, 1, pf->height, nn},
                        {SEC_PFSW, BVHW_WIDTH * sizeof(float), pf->stopw, w->nnodes},
                        {SEC_TXUV, sizeof(dp_tri_uv), al ? al->tri : NULL, al ? al->ntris : 0},
                        {SEC_TXMP, sizeof(sf_map), fmaps, nmaps},
                        {SEC_TXPX, 1, codes, ncodes}};
    const uint32_t nsec = sizeof parts / sizeof parts[0];
    _Static_assert(sizeof parts / sizeof parts[0] <= SF_MAX_SECTIONS, "section table");
    size_t off = align_up(SF_HEADER_BYTES + nsec * sizeof(sf_section));
    sf_section secs[SF_MAX_SECTIONS];
    for (uint32_t i = 0; i < nsec; i++) {
        /* every section this version writes is one its readers need */
        secs[i] = (sf_section){parts[i].tag, parts[i].elem, off, parts[i].count, SF_SEC_REQUIRED, 0};
        off = align_up(off + parts[i].count * parts[i].elem);
    }
    unsigned char *buf = dp_alloc_big(off);
    if (!buf) {
        free(fmaps);
        free(codes);
        free(meta);
        return dp_fail(err, DP_ERR_NOMEM, "scene", "out of memory for a %zu-byte scene file", off);
    }
    memset(buf, 0, off);
    sf_header h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, SF_MAGIC, 8);
    h.version = DP_SCENEFILE_VERSION;
    h.endian = SF_ENDIAN_MARK;
    h.header_bytes = SF_HEADER_BYTES;
    h.nsections = nsec;
    h.file_bytes = off;
    if (id)
        memcpy(h.id, id, strnlen(id, sizeof h.id));
    memcpy(buf + SF_HEADER_BYTES, secs, nsec * sizeof(sf_section));
    for (uint32_t i = 0; i < nsec; i++)
        if (parts[i].count)
            memcpy(buf + secs[i].offset, parts[i].data, parts[i].count * parts[i].elem);
    free(fmaps);
    free(codes);
    free(meta);
    if (sf_checksum(buf + SF_HEADER_BYTES, off - SF_HEADER_BYTES, sf_threads(), h.checksum) != 0) {
        free(buf);
        return dp_fail(err, DP_ERR_NOMEM, "scene", "cannot compute the scene file's checksum (libcrypto)");
    }
    memcpy(buf, &h, sizeof h);
    *out = buf;
    *len = off;
    return DP_OK;
}

/* ---- the two-level checksum ---- */

typedef struct sum_ctx {
    const unsigned char *data;
    uint64_t n;
    unsigned char (*digests)[DP_SHA256_BYTES];
    atomic_int failed;
} sum_ctx;

static int sum_chunks(void *arg, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    sum_ctx *c = arg;
    for (uint32_t i = begin; i < end; i++) {
        uint64_t at = (uint64_t)i * SF_CHUNK_BYTES, n = c->n - at < SF_CHUNK_BYTES ? c->n - at : SF_CHUNK_BYTES;
        if (dp_sha256_digest(c->data + at, (size_t)n, c->digests[i]) != 0)
            atomic_store(&c->failed, 1);
    }
    return 0;
}

int sf_checksum(const unsigned char *data, uint64_t n, int threads, unsigned char out[32])
{
    uint64_t nchunks = (n + SF_CHUNK_BYTES - 1) / SF_CHUNK_BYTES;
    sum_ctx c = {data, n, malloc((nchunks ? nchunks : 1) * DP_SHA256_BYTES), 0};
    if (!c.digests)
        return -1;
    dp_parallel_for(threads, (uint32_t)nchunks, 1, sum_chunks, &c);
    int rc = atomic_load(&c.failed) ? -1 : dp_sha256_digest(c.digests, nchunks * DP_SHA256_BYTES, out);
    free(c.digests);
    return rc;
}

int sf_threads(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : n > 16 ? 16 : (int)n;
}

int dp_scenefile_sniff(const void *data, size_t len) { return len >= 8 && memcmp(data, SF_MAGIC, 8) == 0; }

/* The content id of a file whose checksum is sum. */
static int content_id_of_sum(const unsigned char sum[DP_SHA256_BYTES], char out[DP_SCENEFILE_ID_LEN + 1])
{
    unsigned char d[DP_SHA256_BYTES];
    out[0] = '\0';
    dp_sha256 c;
    dp_sha256_init(&c);
    dp_sha256_update(&c, DP_SCENEFILE_CONTENT_VERSION "\n", sizeof DP_SCENEFILE_CONTENT_VERSION);
    dp_sha256_update(&c, sum, DP_SHA256_BYTES);
    if (dp_sha256_final(&c, d) != 0)
        return -1;
    dp_hex_encode(d, sizeof d, out);
    return 0;
}

int dp_scenefile_content_id(const void *data, size_t len, char out[DP_SCENEFILE_ID_LEN + 1])
{
    /* The checksum is a SHA-256 tree over the same bytes: hashing it stands for
     * hashing them, at the checksum's speed. Recomputed, never read from the header. */
    unsigned char sum[DP_SHA256_BYTES];
    out[0] = '\0';
    const unsigned char *p = data;
    if (sf_checksum(p + (len > SF_HEADER_BYTES ? SF_HEADER_BYTES : len), len > SF_HEADER_BYTES ? len - SF_HEADER_BYTES : 0,
                    sf_threads(), sum) != 0)
        return -1;
    return content_id_of_sum(sum, out);
}

int dp_scenefile_scene_content_id(const dp_scene *s, char out[DP_SCENEFILE_ID_LEN + 1])
{
    out[0] = '\0';
    return s->backing ? content_id_of_sum(s->file_sum, out) : -1;
}

dp_status dp_scenefile_write(const dp_scene *s, const char *id, const char *path, dp_error *err)
{
    unsigned char *buf;
    size_t len;
    dp_status st = dp_scenefile_encode(s, id, &buf, &len, err);
    if (st != DP_OK)
        return st;
    st = dp_write_file_atomic(path, buf, len, "output", err);
    free(buf);
    return st;
}

int dp_scenefile_seal(unsigned char *buf, size_t len)
{
    if (len < SF_HEADER_BYTES)
        return -1;
    return sf_checksum(buf + SF_HEADER_BYTES, len - SF_HEADER_BYTES, sf_threads(), buf + offsetof(sf_header, checksum));
}
