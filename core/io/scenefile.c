/* scenefile.c - writing and verifying prefiltered scene files (scenefile.h).
 * Little-endian only: the endianness marker refuses files from big-endian hosts
 * rather than byte-swapping them. */
#include "scenefile.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/util/fileio.h"
#include "core/util/hash.h"
#include "core/util/mem.h"
#include "core/scene/scene_impl.h"
#include "scenefile_alpha.h"

#define MAGIC "DAPPLSC\0"
#define HEADER_BYTES 128
#define ENDIAN_MARK 0x01020304u
#define ALIGN 64
#define MAX_SECTIONS 16
#define MAX_FILE_BYTES ((size_t)8 << 30)

enum { SEC_META = 0x4154454d, SEC_TRIS = 0x53495254, SEC_NODE = 0x45444f4e, SEC_PFA8 = 0x38414650,
       SEC_PFSH = 0x48534650, SEC_PFFL = 0x4c464650, SEC_PFHT = 0x54484650, SEC_PFDG = 0x47444650,
       /* alpha textures (version 2): leaf-order UV records, map settings, level-0 codes of every map */
       SEC_TXUV = 0x56555854, SEC_TXMP = 0x504d5854, SEC_TXPX = 0x58505854 };

typedef struct file_header {
    char magic[8];
    uint32_t version;
    uint32_t endian;
    uint32_t header_bytes;
    uint32_t nsections;
    uint64_t file_bytes;
    unsigned char checksum[32]; /* SHA-256 of bytes [HEADER_BYTES, file_bytes) */
    char id[DP_SCENEFILE_ID_LEN];
} file_header;

typedef struct section {
    uint32_t tag;
    uint32_t elem_size;
    uint64_t offset;
    uint64_t count;
} section;

_Static_assert(sizeof(file_header) == HEADER_BYTES, "header layout");
_Static_assert(sizeof(section) == 24, "section layout");
_Static_assert(sizeof(bvh_node) == 32 && sizeof(dp_tri) == 40, "array layouts");

static size_t align_up(size_t x) { return (x + ALIGN - 1) & ~(size_t)(ALIGN - 1); }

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
    cJSON_AddStringToObject(pf, "method", pp->build.method == PF_METHOD_MEASURE ? "measure" : "estimate");
    cJSON_AddNumberToObject(pf, "hc", pp->build.hc);
    cJSON_AddNumberToObject(pf, "samples", pp->build.samples);
    cJSON_AddNumberToObject(pf, "lambda", pp->traverse.lambda);
    cJSON_AddNumberToObject(pf, "band", fmin(pp->traverse.band, 0.99));
    cJSON_AddNumberToObject(pf, "min_height", pp->traverse.min_height);
    cJSON_AddStringToObject(pf, "transmittance", pf_transmittance_name(pp->traverse.transmittance));
    cJSON *f = cJSON_AddObjectToObject(root, "file");
    cJSON_AddNumberToObject(f, "degenerate_dropped", s->geom.degenerate);
    cJSON_AddNumberToObject(f, "bvh_depth", s->bvh.depth);
    cJSON_AddNumberToObject(f, "solid_components", s->pf.solid_components);
    char *txt = cJSON_PrintUnformatted(root);
    cJSON_Delete(root);
    return txt;
}

dp_status dp_scenefile_encode(const dp_scene *s, const char *id, unsigned char **out, size_t *len, dp_error *err)
{
    const dp_bvh *b = &s->bvh;
    const dp_prefilter *pf = &s->pf;
    if (!b->nodes || !pf->flags || pf->nnodes != b->nnodes)
        return dp_fail(err, DP_ERR_INVALID, "scene", "the scene is not prefiltered yet");
    /* a prepared scene keeps its triangles in the wide tree's blocks only */
    dp_tri *tris; /* the copy rebuilt from the blocks, if one was needed */
    const dp_tri *all = bvh_triangles(b, &tris);
    if (!all)
        return dp_fail(err, DP_ERR_NOMEM, "scene", "out of memory encoding the scene");
    char *meta = meta_json(s);
    if (!meta) {
        free(tris);
        return dp_fail(err, DP_ERR_NOMEM, "scene", "out of memory encoding the scene");
    }
    const dp_alpha *al = b->wide.alpha;
    sf_map *fmaps;
    unsigned char *codes;
    uint32_t nmaps;
    size_t ncodes;
    if (sf_alpha_pack(al, &fmaps, &nmaps, &codes, &ncodes) != DP_OK) {
        free(meta);
        free(tris);
        return dp_fail(err, DP_ERR_NOMEM, "scene", "out of memory encoding the scene");
    }
    uint32_t nn = b->nnodes;
    struct {
        uint32_t tag, elem;
        const void *data;
        uint64_t count;
    } parts[] = {{SEC_META, 1, meta, strlen(meta)},
                 {SEC_TRIS, sizeof(dp_tri), all, b->ntris},
                 {SEC_NODE, sizeof(bvh_node), b->nodes, nn},
                 {SEC_PFA8, 1, pf->alpha8, pf->alpha8 ? (uint64_t)nn * (pf->params.basis == PF_CUBE3 ? 27 : 1) : 0},
                 {SEC_PFSH, sizeof(int16_t), pf->sh, pf->sh ? (uint64_t)nn * PF_SH6_COEFFS : 0},
                 {SEC_PFFL, 1, pf->flags, nn},
                 {SEC_PFHT, 1, pf->height, nn},
                 {SEC_PFDG, sizeof(float), pf->diag, nn},
                 {SEC_TXUV, sizeof(dp_tri_uv), al ? al->tri : NULL, al ? al->ntris : 0},
                 {SEC_TXMP, sizeof(sf_map), fmaps, nmaps},
                 {SEC_TXPX, 1, codes, ncodes}};
    const uint32_t nsec = sizeof parts / sizeof parts[0];
    size_t off = align_up(HEADER_BYTES + nsec * sizeof(section));
    section secs[MAX_SECTIONS];
    for (uint32_t i = 0; i < nsec; i++) {
        secs[i] = (section){parts[i].tag, parts[i].elem, off, parts[i].count};
        off = align_up(off + parts[i].count * parts[i].elem);
    }
    unsigned char *buf = calloc(1, off);
    if (!buf) {
        free(fmaps);
        free(codes);
        free(meta);
        free(tris);
        return dp_fail(err, DP_ERR_NOMEM, "scene", "out of memory for a %zu-byte scene file", off);
    }
    file_header h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, MAGIC, 8);
    h.version = DP_SCENEFILE_VERSION;
    h.endian = ENDIAN_MARK;
    h.header_bytes = HEADER_BYTES;
    h.nsections = nsec;
    h.file_bytes = off;
    if (id)
        memcpy(h.id, id, strnlen(id, sizeof h.id));
    memcpy(buf + HEADER_BYTES, secs, nsec * sizeof(section));
    for (uint32_t i = 0; i < nsec; i++)
        if (parts[i].count)
            memcpy(buf + secs[i].offset, parts[i].data, parts[i].count * parts[i].elem);
    dp_sha256 c;
    dp_sha256_init(&c);
    dp_sha256_update(&c, buf + HEADER_BYTES, off - HEADER_BYTES);
    dp_sha256_final(&c, h.checksum);
    memcpy(buf, &h, sizeof h);
    free(fmaps);
    free(codes);
    free(meta);
    free(tris);
    *out = buf;
    *len = off;
    return DP_OK;
}

int dp_scenefile_sniff(const void *data, size_t len) { return len >= 8 && memcmp(data, MAGIC, 8) == 0; }

#define BAD(...) (dp_fail(err, DP_ERR_INVALID, "file", __VA_ARGS__), (dp_scene *)NULL)

/* Finds section `tag` and checks it lies inside the file with the expected element size. */
static const section *find_section(const section *secs, uint32_t n, uint32_t tag, uint32_t elem, size_t len)
{
    for (uint32_t i = 0; i < n; i++)
        if (secs[i].tag == tag) {
            const section *s = &secs[i];
            if (s->elem_size != elem || s->offset % ALIGN != 0 || s->offset > len ||
                s->count > (len - s->offset) / elem)
                return NULL;
            return s;
        }
    return NULL;
}

/* Checks every node: children after their parent (so no cycles) and of no other
 * parent (a tree, not a DAG), leaf ranges inside the triangles, disjoint and
 * covering them all,
 * finite boxes, depth within the traversal stacks. Returns 1 if valid (0 also
 * out of memory). */
static int nodes_valid(const bvh_node *nodes, uint32_t nn, uint32_t ntris, uint32_t *depth_out)
{
    uint8_t *depth = calloc(nn ? nn : 1, 1), *used = calloc(ntris ? ntris : 1, 1);
    int ok = nn > 0 && depth && used;
    if (!ok) {
        free(depth);
        free(used);
        return 0;
    }
    depth[0] = 1;
    uint32_t maxd = 1;
    for (uint32_t i = 0; i < nn && ok; i++) {
        const bvh_node *n = &nodes[i];
        for (int k = 0; k < 3; k++)
            ok &= isfinite(n->bmin[k]) && isfinite(n->bmax[k]) && n->bmin[k] <= n->bmax[k];
        if (n->count > 0) {
            ok &= n->first <= ntris && n->count <= ntris - n->first;
            /* Leaves partition the triangles: overlapping ranges would let a
             * small file cost O(ntris^2) triangle tests per ray. */
            for (uint32_t t = n->first; ok && t < n->first + n->count; t++)
                ok = !used[t]++;
        } else if (!(nn == 1 && ntris == 0)) {
            ok &= n->first > i && n->first < nn - 1 && depth[i] > 0 && depth[i] < BVH_MAX_DEPTH;
            /* One parent per node: children shared by two parents make a DAG whose
             * traversal visits 2^depth nodes (81 nodes: days per ray). */
            ok = ok && depth[n->first] == 0 && depth[n->first + 1] == 0;
            if (ok)
                depth[n->first] = depth[n->first + 1] = (uint8_t)(depth[i] + 1);
            if (ok && depth[i] + 1u > maxd)
                maxd = depth[i] + 1u;
        }
    }
    for (uint32_t i = 0; i < nn && ok; i++)
        ok &= depth[i] > 0; /* every node reached from the root */
    /* ... and every triangle in a leaf: a prepared scene keeps its triangles in
     * the wide tree's blocks only, which hold what the leaves hold. */
    for (uint32_t t = 0; t < ntris && ok; t++)
        ok &= used[t] == 1;
    free(depth);
    free(used);
    *depth_out = maxd;
    return ok;
}

/* The sections a scene file must have, each checked to lie inside the file; the
 * pointers point into secs, the table copied from the file. */
typedef struct file_sections {
    section secs[MAX_SECTIONS];
    const section *meta, *tris, *nodes, *pfa8, *pfsh, *flags, *height, *diag;
    const section *txuv, *txmp, *txpx;
} file_sections;

#define BAD_RC(...) (dp_fail(err, DP_ERR_INVALID, "file", __VA_ARGS__), -1)

/* Checks the fingerprint (magic, byte order, version, sizes, checksum) and finds
 * every section, with the counts they must agree on. Returns 0 with *h and *fs
 * filled, or -1 with err filled (DP_ERR_INVALID, field "file"). */
static int locate_sections(const unsigned char *p, size_t len, file_header *h, file_sections *fs, dp_error *err)
{
    if (len < HEADER_BYTES || !dp_scenefile_sniff(p, len))
        return BAD_RC("not a dapple scene file (bad magic)");
    memcpy(h, p, sizeof *h);
    if (h->endian != ENDIAN_MARK)
        return BAD_RC("scene file has the wrong byte order");
    if (h->version != DP_SCENEFILE_VERSION && h->version != 1) /* 1: the same without alpha textures */
        return BAD_RC("scene file version %u is not supported (this build reads %d)", h->version,
                      DP_SCENEFILE_VERSION);
    if (h->header_bytes != HEADER_BYTES || h->file_bytes != len || h->nsections == 0 || h->nsections > MAX_SECTIONS ||
        HEADER_BYTES + (size_t)h->nsections * sizeof(section) > len)
        return BAD_RC("scene file is truncated or its sizes are inconsistent (%zu bytes, header says %llu)", len,
                      (unsigned long long)h->file_bytes);
    unsigned char sum[32];
    dp_sha256 c;
    dp_sha256_init(&c);
    dp_sha256_update(&c, p + HEADER_BYTES, len - HEADER_BYTES);
    dp_sha256_final(&c, sum);
    if (memcmp(sum, h->checksum, 32) != 0)
        return BAD_RC("scene file checksum mismatch: the file is corrupted");
    const section *secs = fs->secs;
    memcpy(fs->secs, p + HEADER_BYTES, h->nsections * sizeof(section));
    fs->meta = find_section(secs, h->nsections, SEC_META, 1, len);
    fs->tris = find_section(secs, h->nsections, SEC_TRIS, sizeof(dp_tri), len);
    fs->nodes = find_section(secs, h->nsections, SEC_NODE, sizeof(bvh_node), len);
    fs->pfa8 = find_section(secs, h->nsections, SEC_PFA8, 1, len);
    fs->pfsh = find_section(secs, h->nsections, SEC_PFSH, sizeof(int16_t), len);
    fs->flags = find_section(secs, h->nsections, SEC_PFFL, 1, len);
    fs->height = find_section(secs, h->nsections, SEC_PFHT, 1, len);
    fs->diag = find_section(secs, h->nsections, SEC_PFDG, sizeof(float), len);
    static const section none = {0, 0, 0, 0};
    fs->txuv = h->version == 1 ? &none : find_section(secs, h->nsections, SEC_TXUV, sizeof(dp_tri_uv), len);
    fs->txmp = h->version == 1 ? &none : find_section(secs, h->nsections, SEC_TXMP, sizeof(sf_map), len);
    fs->txpx = h->version == 1 ? &none : find_section(secs, h->nsections, SEC_TXPX, 1, len);
    if (!fs->meta || !fs->tris || !fs->nodes || !fs->pfa8 || !fs->pfsh || !fs->flags || !fs->height || !fs->diag ||
        !fs->txuv || !fs->txmp || !fs->txpx)
        return BAD_RC("scene file lacks a section or a section lies outside the file");
    if (fs->tris->count == 0 || fs->tris->count > DP_MAX_TRIANGLES || fs->nodes->count == 0 ||
        fs->nodes->count > 2 * fs->tris->count)
        return BAD_RC("scene file holds %llu triangles and %llu nodes", (unsigned long long)fs->tris->count,
                      (unsigned long long)fs->nodes->count);
    uint64_t nn = fs->nodes->count;
    if (fs->flags->count != nn || fs->height->count != nn || fs->diag->count != nn)
        return BAD_RC("scene file's node arrays disagree in length");
    return 0;
}

/* Checks what the file holds against what traversal and rendering trust:
 * triangles, the tree, the description (parsed into s, after its bounds) and the
 * prefilter arrays. Returns NULL if all is sound, else why not (which may point
 * into merr). Sets *depth to the tree's depth. */
static const char *check_contents(dp_scene *s, const unsigned char *p, const file_sections *fs, const cJSON *scj,
                                  uint32_t *depth, dp_error *merr)
{
    uint32_t nt = (uint32_t)fs->tris->count, nn = (uint32_t)fs->nodes->count;
    const dp_tri *tris = (const dp_tri *)(p + fs->tris->offset);
    const char *why = NULL;
    dp_vec3 lo = tris[0].v[0], hi = lo;
    for (uint32_t i = 0; i < nt && !why; i++) {
        /* The loaders never let a degenerate triangle in (trilist.h), and the
         * renderer normalises its normal: an overflowing one would give NaN. */
        if (!(tris[i].alpha >= 0.0f && tris[i].alpha <= 1.0f) ||
            dp_tri_is_degenerate(tris[i].v[0], tris[i].v[1], tris[i].v[2]))
            why = "a triangle is degenerate, has a non-finite vertex or an opacity outside [0, 1]";
        for (int k = 0; k < 3; k++) {
            lo = v3_min(lo, tris[i].v[k]);
            hi = v3_max(hi, tris[i].v[k]);
        }
    }
    /* Before the description: its camera and AO defaults derive from the bounds
     * (a description without "camera" would get eye == look_at). */
    s->bmin = lo;
    s->bmax = hi;
    if (!why && !nodes_valid((const bvh_node *)(p + fs->nodes->offset), nn, nt, depth))
        why = "the BVH's node indices, ranges or boxes are invalid";
    if (!why && dp_scene_parse_meta(scj, s, merr) != DP_OK)
        why = merr->message;
    int basis = s->prefilter.build.basis;
    const uint64_t na = fs->pfa8->count, ns = fs->pfsh->count;
    if (!why && (basis == PF_SH6 ? (ns != (uint64_t)nn * PF_SH6_COEFFS || na != 0)
                                 : (na != (uint64_t)nn * (basis == PF_CUBE3 ? 27 : 1) || ns != 0)))
        why = "the node opacities do not match the basis";
    if (!why)
        why = sf_alpha_check((const dp_tri_uv *)(p + fs->txuv->offset), fs->txuv->count,
                             (const sf_map *)(p + fs->txmp->offset), fs->txmp->count, fs->txpx->count, nt);
    const float *diag = (const float *)(p + fs->diag->offset);
    /* +inf is what the prefilter stores for a box whose diagonal overflows float
     * (coordinates near 3e38), so refusing it would refuse a scene's own file.
     * Nothing in a traversal reads these (it measures the box itself). */
    for (uint32_t i = 0; i < nn && !why; i++)
        if (!(diag[i] >= 0.0f))
            why = "a node diagonal is negative or NaN";
    return why;
}

/* Takes the file facts (dropped degenerates, solid components) and the scene's
 * name, where sound, from the metadata into s. */
static void read_file_facts(dp_scene *s, const cJSON *meta, const cJSON *scj)
{
    const cJSON *fi = cJSON_GetObjectItemCaseSensitive(meta, "file");
    const cJSON *dd = cJSON_GetObjectItemCaseSensitive(fi, "degenerate_dropped");
    const cJSON *sc = cJSON_GetObjectItemCaseSensitive(fi, "solid_components");
    if (cJSON_IsNumber(dd) && dd->valuedouble >= 0 && dd->valuedouble < 4e9)
        s->geom.degenerate = (uint32_t)dd->valuedouble;
    if (cJSON_IsNumber(sc) && sc->valuedouble >= 0 && sc->valuedouble < 4e9)
        s->pf.solid_components = (uint32_t)sc->valuedouble;
    const cJSON *nm = cJSON_GetObjectItemCaseSensitive(scj, "name");
    if (cJSON_IsString(nm) && strlen(nm->valuestring) < sizeof s->name &&
        strspn(nm->valuestring, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.") ==
            strlen(nm->valuestring))
        snprintf(s->name, sizeof s->name, "%s", nm->valuestring);
}

/* Copies the checked arrays out of the file (the buffer belongs to the caller)
 * into s and derives the counts. Returns DP_OK or DP_ERR_NOMEM (nothing reported;
 * s keeps what was allocated, for dp_scene_free). */
static dp_status copy_arrays(dp_scene *s, const unsigned char *p, const file_sections *fs, uint32_t depth)
{
    uint32_t nt = (uint32_t)fs->tris->count, nn = (uint32_t)fs->nodes->count;
    const dp_tri *tris = (const dp_tri *)(p + fs->tris->offset);
    s->bvh.tris = malloc((size_t)nt * sizeof(dp_tri));
    s->bvh.nodes = dp_alloc_big((size_t)nn * sizeof(bvh_node));
    dp_prefilter *pf = &s->pf;
    pf->params = s->prefilter.build;
    pf->nnodes = nn;
    if (pf->params.basis == PF_SH6)
        pf->sh = dp_alloc_big(fs->pfsh->count * sizeof(int16_t));
    else
        pf->alpha8 = dp_alloc_big(fs->pfa8->count); /* as pf_build allocates them */
    pf->flags = dp_alloc_big(nn);
    pf->height = dp_alloc_big(nn);
    pf->diag = malloc((size_t)nn * sizeof(float));
    if (!s->bvh.tris || !s->bvh.nodes || (!pf->sh && !pf->alpha8) || !pf->flags || !pf->height ||
        !pf->diag)
        return DP_ERR_NOMEM;
    memcpy(s->bvh.tris, tris, (size_t)nt * sizeof(dp_tri));
    memcpy(s->bvh.nodes, p + fs->nodes->offset, (size_t)nn * sizeof(bvh_node));
    if (pf->sh)
        memcpy(pf->sh, p + fs->pfsh->offset, fs->pfsh->count * sizeof(int16_t));
    else
        memcpy(pf->alpha8, p + fs->pfa8->offset, fs->pfa8->count);
    memcpy(pf->flags, p + fs->flags->offset, nn);
    memcpy(pf->height, p + fs->height->offset, nn);
    memcpy(pf->diag, p + fs->diag->offset, (size_t)nn * sizeof(float));
    s->geom.count = nt; /* a prepared scene keeps only the BVH's copy */
    s->bvh.ntris = nt;
    s->bvh.nnodes = nn;
    s->bvh.depth = depth;
    s->bvh.all_opaque = 1;
    for (uint32_t i = 0; i < nt; i++)
        s->bvh.all_opaque &= tris[i].alpha == 1.0f;
    for (uint32_t i = 0; i < nn; i++) {
        pf->flags[i] &= PF_FLAG_OPAQUE | PF_FLAG_MEASURE;
        if (pf->flags[i] & PF_FLAG_OPAQUE)
            pf->opaque_nodes++;
        else
            pf->translucent_nodes++;
    }
    s->info.translucent_nodes = pf->translucent_nodes;
    s->info.opaque_nodes = pf->opaque_nodes;
    if (sf_alpha_copy(s, (const dp_tri_uv *)(p + fs->txuv->offset), (uint32_t)fs->txuv->count,
                      (const sf_map *)(p + fs->txmp->offset), (uint32_t)fs->txmp->count,
                      p + fs->txpx->offset) != DP_OK)
        return DP_ERR_NOMEM;
    return pf_stop_bounds(pf, &s->bvh, NULL);
}

void dp_scenefile_content_id(const void *data, size_t len, char out[DP_SCENEFILE_ID_LEN + 1])
{
    dp_sha256 c;
    dp_sha256_init(&c);
    dp_sha256_update(&c, DP_SCENEFILE_CONTENT_VERSION "\n", sizeof DP_SCENEFILE_CONTENT_VERSION);
    if (len > HEADER_BYTES)
        dp_sha256_update(&c, (const unsigned char *)data + HEADER_BYTES, len - HEADER_BYTES);
    unsigned char d[DP_SHA256_BYTES];
    dp_sha256_final(&c, d);
    dp_hex_encode(d, sizeof d, out);
}

dp_scene *dp_scenefile_decode(const void *data, size_t len, char *id, dp_error *err)
{
    const unsigned char *p = data;
    file_header h;
    file_sections fs;
    if (locate_sections(p, len, &h, &fs, err) != 0)
        return NULL;
    cJSON *meta = cJSON_ParseWithLength((const char *)p + fs.meta->offset, fs.meta->count);
    const cJSON *scj = meta ? cJSON_GetObjectItemCaseSensitive(meta, "scene") : NULL;
    if (!cJSON_IsObject(scj)) {
        cJSON_Delete(meta);
        return BAD("scene file's description is not valid JSON");
    }
    dp_scene *s = calloc(1, sizeof *s);
    if (!s) {
        cJSON_Delete(meta);
        dp_fail(err, DP_ERR_NOMEM, "file", "out of memory");
        return NULL;
    }
    atomic_init(&s->refs, 1);
    dp_trilist_init(&s->geom);
    uint32_t depth = 0;
    dp_error merr;
    const char *why = check_contents(s, p, &fs, scj, &depth, &merr);
    if (why) {
        char msg[256];
        snprintf(msg, sizeof msg, "%s", why);
        cJSON_Delete(meta);
        dp_scene_free(s);
        return BAD("scene file rejected: %s", msg);
    }
    read_file_facts(s, meta, scj);
    cJSON_Delete(meta);
    if (copy_arrays(s, p, &fs, depth) != DP_OK) {
        dp_scene_free(s);
        dp_fail(err, DP_ERR_NOMEM, "file", "out of memory loading a scene file of %zu bytes", len);
        return NULL;
    }
    if (bvhw_build(&s->bvh, err) != DP_OK) {
        dp_scene_free(s);
        return NULL;
    }
    if (s->alpha.tri)
        s->bvh.wide.alpha = &s->alpha;
    bvh_drop_triangles(&s->bvh); /* as a prepared scene: the blocks hold them */
    if (id) {
        memcpy(id, h.id, DP_SCENEFILE_ID_LEN);
        id[DP_SCENEFILE_ID_LEN] = '\0';
    }
    return s;
}

dp_scene *dp_scenefile_read(const char *path, char *id, dp_error *err)
{
    char *buf;
    size_t len;
    if (dp_read_file(path, MAX_FILE_BYTES, "file", &buf, &len, err) != DP_OK)
        return NULL;
    dp_scene *s = dp_scenefile_decode(buf, len, id, err);
    free(buf);
    return s;
}

dp_status dp_scenefile_write(const dp_scene *s, const char *id, const char *path, dp_error *err)
{
    unsigned char *buf;
    size_t len;
    dp_status st = dp_scenefile_encode(s, id, &buf, &len, err);
    if (st != DP_OK)
        return st;
    FILE *f = fopen(path, "wb");
    int ok = f && fwrite(buf, 1, len, f) == len;
    ok = f && fclose(f) == 0 && ok;
    free(buf);
    if (!ok) {
        unlink(path);
        return dp_fail(err, DP_ERR_IO, "output", "cannot write %s: %s", path, strerror(errno));
    }
    return DP_OK;
}
