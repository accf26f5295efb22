/* scenefile_read.c - verifying a prefiltered scene file and using its arrays
 * in place (scenefile.h; the bytes: scenefile_format.h).
 *
 * Nothing in a file is trusted: the fingerprint (magic, byte order, version,
 * sizes, checksum) catches damage, and the structure checks catch a hostile
 * file that was resealed: every index a traversal follows stays inside its
 * array, the tree is a tree (children after their parent, one parent each, so
 * no cycle and no shared subtree) no deeper than the traversal stacks, its
 * leaves partition the blocks and their lanes the triangles, and every value is finite and in range. Each
 * check is one linear pass, so a 2M-triangle file is ready in a fraction of a
 * second; then the scene's arrays point into the file's bytes (a read-only
 * mapping that daemons on one machine share, or one copy of a received file). */
#include "scenefile.h"

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/fileio.h"
#include "core/util/mem.h"
#include "core/scene/scene_impl.h"
#include "scenefile_alpha.h"
#include "scenefile_format.h"

#define BAD_RC(...) (dp_fail(err, DP_ERR_INVALID, "file", __VA_ARGS__), -1)

/* The sections a scene file must have, each checked to lie inside the file. */
typedef struct file_sections {
    sf_section secs[SF_MAX_SECTIONS];
    const sf_section *meta, *whdr, *wnodes, *folded, *blocks, *sub, *pfa8, *pfsh, *flags, *height, *stop;
    const sf_section *txuv, *txmp, *txpx;
} file_sections;

static const uint32_t known_tags[] = {SEC_META, SEC_WHDR, SEC_WNOD, SEC_WFLD, SEC_BLK4, SEC_WSUB, SEC_PFA8,
                                      SEC_PFSH, SEC_PFFL, SEC_PFHT, SEC_PFSW, SEC_TXUV, SEC_TXMP, SEC_TXPX};

/* Section `tag` if it lies inside the file with the expected element size, else NULL. */
static const sf_section *find_section(const file_sections *fs, uint32_t n, uint32_t tag, uint32_t elem, size_t len)
{
    for (uint32_t i = 0; i < n; i++)
        if (fs->secs[i].tag == tag) {
            const sf_section *s = &fs->secs[i];
            if (s->elem_size != elem || s->offset % SF_ALIGN != 0 || s->offset > len ||
                s->count > (len - s->offset) / elem)
                return NULL;
            return s;
        }
    return NULL;
}

/* Checks the fingerprint (magic, byte order, version, sizes; the checksum is
 * checked beside the structure, sum_main). Returns 0 with *h filled, or -1
 * with err filled. */
static int check_fingerprint(const unsigned char *p, size_t len, sf_header *h, dp_error *err)
{
    if (len < SF_HEADER_BYTES || !dp_scenefile_sniff(p, len))
        return BAD_RC("not a dapple scene file (bad magic)");
    memcpy(h, p, sizeof *h);
    if (h->endian != SF_ENDIAN_MARK)
        return BAD_RC("scene file has the wrong byte order");
    if (h->version != DP_SCENEFILE_VERSION)
        return BAD_RC("scene file version %u is not supported (this build reads version %d only: prefilter the "
                      "scene again to write one)", h->version, DP_SCENEFILE_VERSION);
    if (h->header_bytes != SF_HEADER_BYTES || h->file_bytes != len || h->nsections == 0 ||
        h->nsections > SF_MAX_SECTIONS || SF_HEADER_BYTES + (size_t)h->nsections * sizeof(sf_section) > len)
        return BAD_RC("scene file is truncated or its sizes are inconsistent (%zu bytes, header says %llu)", len,
                      (unsigned long long)h->file_bytes);
    return 0;
}

/* Finds every section in the table of a file that passed check_fingerprint.
 * Returns 0 with *fs filled, or -1 with err filled. */
static int locate_sections(const unsigned char *p, size_t len, const sf_header *h, file_sections *fs, dp_error *err)
{
    uint32_t n = h->nsections;
    memcpy(fs->secs, p + SF_HEADER_BYTES, n * sizeof(sf_section));
    for (uint32_t i = 0; i < n; i++) {
        int known = 0;
        for (size_t k = 0; k < sizeof known_tags / sizeof known_tags[0]; k++)
            known |= fs->secs[i].tag == known_tags[k];
        if (!known && (fs->secs[i].flags & SF_SEC_REQUIRED))
            return BAD_RC("it needs a section this build does not know (tag %08x)", fs->secs[i].tag);
        for (uint32_t j = 0; j < i; j++)
            if (fs->secs[j].tag == fs->secs[i].tag)
                return BAD_RC("it has section %08x twice", fs->secs[i].tag);
    }
    fs->meta = find_section(fs, n, SEC_META, 1, len);
    fs->whdr = find_section(fs, n, SEC_WHDR, sizeof(sf_wide_header), len);
    fs->wnodes = find_section(fs, n, SEC_WNOD, sizeof(bvhw_node), len);
    fs->folded = find_section(fs, n, SEC_WFLD, sizeof(bvhw_folded), len);
    fs->blocks = find_section(fs, n, SEC_BLK4, sizeof(tri4_block), len);
    fs->sub = find_section(fs, n, SEC_WSUB, sizeof(bvhw_sub), len);
    fs->pfa8 = find_section(fs, n, SEC_PFA8, 1, len);
    fs->pfsh = find_section(fs, n, SEC_PFSH, sizeof(int16_t), len);
    fs->flags = find_section(fs, n, SEC_PFFL, 1, len);
    fs->height = find_section(fs, n, SEC_PFHT, 1, len);
    fs->stop = find_section(fs, n, SEC_PFSW, BVHW_WIDTH * sizeof(float), len);
    fs->txuv = find_section(fs, n, SEC_TXUV, sizeof(dp_tri_uv), len);
    fs->txmp = find_section(fs, n, SEC_TXMP, sizeof(sf_map), len);
    fs->txpx = find_section(fs, n, SEC_TXPX, 1, len);
    if (!fs->meta || !fs->whdr || !fs->wnodes || !fs->folded || !fs->blocks || !fs->sub || !fs->pfa8 ||
        !fs->pfsh || !fs->flags || !fs->height || !fs->stop || !fs->txuv || !fs->txmp || !fs->txpx ||
        fs->whdr->count != 1)
        return BAD_RC("it lacks a section or a section lies outside the file");
    sf_wide_header wh;
    memcpy(&wh, p + fs->whdr->offset, sizeof wh);
    uint64_t nn = wh.nnodes;
    if (wh.ntris == 0 || wh.ntris > DP_MAX_TRIANGLES || nn == 0 || nn > 2 * (uint64_t)wh.ntris)
        return BAD_RC("it holds %u triangles and %llu nodes", wh.ntris, (unsigned long long)nn);
    int box_ok = 1;
    for (int k = 0; k < 3; k++)
        box_ok &= isfinite(wh.root_box[k]) && isfinite(wh.root_box[3 + k]) && wh.root_box[k] <= wh.root_box[3 + k];
    if (!box_ok)
        return BAD_RC("its root box is not finite or not a box");
    if (fs->flags->count != nn || fs->height->count != nn )
        return BAD_RC("its node arrays disagree in length");
    if (!(wh.root_stop_d2 >= 0.0f))
        return BAD_RC("its root's stop bound is negative or NaN");
    if (fs->wnodes->count > nn || fs->folded->count != fs->wnodes->count || fs->blocks->count == 0 ||
        fs->blocks->count >= (1u << 28) || fs->sub->count != fs->blocks->count ||
        fs->blocks->count > (uint64_t)wh.ntris || fs->stop->count != fs->wnodes->count)
        return BAD_RC("its wide-tree arrays disagree in length");
    return 0;
}

/* Checks the blocks: a used lane holds a sound triangle (finite, not degenerate,
 * opacity in [0, 1]) whose id is a triangle index no other lane has, every
 * triangle is in some lane, an unused lane is all zero; and each block's BVH2
 * stop candidates name nodes that exist. Fills the scene's bounds and
 * all-opaque flag. Returns NULL, or why the blocks are refused. */
static const char *blocks_valid(const tri4_block *blk, const bvhw_sub *sub, uint32_t nb, uint32_t ntris,
                                uint32_t nn, dp_scene *s)
{
    uint8_t *used = calloc(ntris, 1);
    if (!used)
        return "out of memory checking the triangles";
    const char *why = NULL;
    int first = 1, opaque = 1;
    dp_vec3 lo = {0, 0, 0}, hi = lo;
    for (uint32_t b = 0; b < nb && !why; b++) {
        for (int l = 0; l < 4 && !why; l++) {
            uint32_t id = blk[b].id[l];
            dp_tri t;
            bvhw_block_triangle(blk, bvhw_lane_ref(b, l), &t);
            if (id == DP_NO_TRI) {
                int zero = t.alpha == 0.0f;
                for (int k = 0; k < 3; k++)
                    zero &= t.v[k].x == 0.0f && t.v[k].y == 0.0f && t.v[k].z == 0.0f;
                if (!zero)
                    why = "an unused triangle lane holds data";
                continue;
            }
            if (id >= ntris || used[id]++)
                why = "a triangle id is out of range or in two lanes";
            /* The loaders never let a degenerate triangle in (trilist.h), and the
             * renderer normalises its normal: an overflowing one would give NaN. */
            else if (!(t.alpha >= 0.0f && t.alpha <= 1.0f) || dp_tri_is_degenerate(t.v[0], t.v[1], t.v[2]))
                why = "a triangle is degenerate, has a non-finite vertex or an opacity outside [0, 1]";
            opaque &= t.alpha == 1.0f;
            for (int k = 0; k < 3; k++) {
                lo = first ? t.v[k] : v3_min(lo, t.v[k]);
                hi = first ? t.v[k] : v3_max(hi, t.v[k]);
                first = 0;
            }
        }
        const bvhw_sub *sb = &sub[b];
        if (!why && sb->n > BVHW_SUB)
            why = "a block names too many stop candidates";
        for (int j = 0; j < sb->n && !why && j < BVHW_SUB; j++)
            if (bvhw_sub_ref(sb, j) >= nn || bvhw_sub_mask(sb, j) == 0 || sb->node[j] > 127)
                why = "a block's stop candidate is out of range";
    }
    for (uint32_t t = 0; t < ntris && !why; t++)
        if (!used[t])
            why = "a triangle is in no block";
    free(used);
    s->bmin = lo;
    s->bmax = hi;
    s->bvh.all_opaque = opaque;
    return why;
}

/* Checks a leaf word: 1..BVHW_LEAF_BLOCKS blocks inside the array, none in
 * another leaf. Returns 1 if valid. */
static int leaf_valid(uint32_t c, uint8_t *block_used, uint32_t nb)
{
    uint32_t first = bvhw_leaf_first(c), n = bvhw_leaf_count(c);
    if (n == 0 || first > nb || n > nb - first)
        return 0;
    for (uint32_t b = first; b < first + n; b++)
        if (block_used[b]++)
            return 0;
    return 1;
}

/* Nonzero if mask names child slots only (for any BVHW_WIDTH). */
static int slots_fit(unsigned mask) { return mask < (1u << BVHW_WIDTH); }

/* Checks the wide tree: children after their parent and of one parent, no
 * deeper than BVH_MAX_DEPTH (the stacks of tracew_loops.h and trace_pf_body.h
 * are sized by it), an empty slot exactly as the builder leaves it (a box every
 * slab test misses), finite boxes, BVH2 references and folded records inside
 * their arrays, and the leaves partition the blocks. Returns NULL or why not. */
static const char *wide_valid(const bvhw *w, uint32_t nn)
{
    uint8_t *depth = calloc(w->nnodes ? w->nnodes : 1, 1), *block_used = calloc(w->nblocks, 1);
    const char *why = NULL;
    if (!depth || !block_used)
        why = "out of memory checking the wide tree";
    else if (w->root_ref != 0)
        why = "the wide tree's root is not the BVH2's";
    else if (bvhw_is_leaf(w->root))
        why = w->nnodes == 0 && leaf_valid(w->root, block_used, w->nblocks) ? NULL : "the wide tree's root is invalid";
    else if (w->root != 0 || w->nnodes == 0)
        why = "the wide tree's root is invalid";
    else
        depth[0] = 1;
    for (uint32_t i = 0; i < w->nnodes && !why; i++) {
        const bvhw_node *n = &w->nodes[i];
        if (depth[i] == 0)
            why = "a wide node is not reached from the root";
        for (int c = 0; c < BVHW_WIDTH && !why; c++) {
            uint32_t ch = n->child[c];
            int empty = ch == BVHW_EMPTY, box_ok = 1;
            for (int k = 0; k < 3; k++)
                box_ok &= empty ? n->lo[k][c] == INFINITY && n->hi[k][c] == -INFINITY
                                : isfinite(n->lo[k][c]) && isfinite(n->hi[k][c]) && n->lo[k][c] <= n->hi[k][c];
            if (!box_ok || n->ref[c] >= nn)
                why = "a wide node's box or BVH2 reference is invalid";
            else if (empty)
                continue;
            else if (bvhw_is_leaf(ch)) {
                if (!leaf_valid(ch, block_used, w->nblocks))
                    why = "a wide leaf's blocks are out of range or shared";
            } else if (ch <= i || ch >= w->nnodes || depth[ch] != 0 || depth[i] >= BVH_MAX_DEPTH)
                why = "a wide node's child index is invalid";
            else
                depth[ch] = (uint8_t)(depth[i] + 1);
        }
        const bvhw_folded *f = &w->folded[i];
        if (!why && f->n > BVHW_FOLDED)
            why = "a wide node folds too many BVH2 nodes";
        for (int j = 0; j < f->n && !why && j < BVHW_FOLDED; j++) {
            if (!(f->ref[j] < nn && slots_fit(f->mask[j]) && !isnan(f->d2[j])))
                why = "a wide node's folded record is invalid";
        }
    }
    for (uint32_t b = 0; b < w->nblocks && !why; b++)
        if (!block_used[b])
            why = "a block is in no wide leaf";
    free(depth);
    free(block_used);
    return why;
}

/* Takes the file facts (dropped degenerates, solid components) and the scene's
 * name, where sound, from the metadata into s. */
static void read_file_facts(dp_scene *s, const cJSON *meta, const cJSON *scj)
{
    const cJSON *fi = cJSON_GetObjectItemCaseSensitive(meta, "file");
    const cJSON *dd = cJSON_GetObjectItemCaseSensitive(fi, "degenerate_dropped");
    const cJSON *sc = cJSON_GetObjectItemCaseSensitive(fi, "solid_components");
    const cJSON *bd = cJSON_GetObjectItemCaseSensitive(fi, "bvh_depth"); /* the summary's; nothing traverses the BVH2 */
    if (cJSON_IsNumber(bd) && bd->valuedouble >= 0 && bd->valuedouble <= BVH_MAX_DEPTH)
        s->bvh.depth = (uint32_t)bd->valuedouble;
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

/* Points s's arrays into the file's bytes p and derives the counts. */
static void point_arrays(dp_scene *s, unsigned char *p, const file_sections *fs, const sf_wide_header *wh)
{
    uint32_t nn = wh->nnodes;
    dp_bvh *b = &s->bvh;
    b->nnodes = nn; /* the BVH2 nodes themselves are not in the file: renders never read them */
    b->ntris = wh->ntris;
    b->wide.nodes = (bvhw_node *)(p + fs->wnodes->offset);
    b->wide.folded = (bvhw_folded *)(p + fs->folded->offset);
    b->wide.nnodes = (uint32_t)fs->wnodes->count;
    b->wide.blocks = (tri4_block *)(p + fs->blocks->offset);
    b->wide.sub = (bvhw_sub *)(p + fs->sub->offset);
    b->wide.nblocks = (uint32_t)fs->blocks->count;
    b->wide.root = wh->root;
    b->wide.root_ref = wh->root_ref;
    memcpy(b->wide.root_box, wh->root_box, sizeof wh->root_box);
    dp_prefilter *pf = &s->pf;
    pf->nnodes = nn;
    pf->alpha8 = fs->pfa8->count ? p + fs->pfa8->offset : NULL;
    pf->sh = fs->pfsh->count ? (int16_t *)(p + fs->pfsh->offset) : NULL;
    pf->flags = p + fs->flags->offset;
    pf->height = p + fs->height->offset;
    pf->stopw = (float *)(p + fs->stop->offset);
    pf->nwide = (uint32_t)fs->stop->count;
    pf->root_stop_d2 = wh->root_stop_d2;
    s->geom.count = wh->ntris; /* a prepared scene keeps only the blocks' copy */
}

/* Checks what the file holds against what traversal and rendering trust, with
 * s's arrays already pointing into it: triangles, both trees, the description
 * (parsed into s, after its bounds) and the prefilter arrays. Returns NULL if
 * all is sound, else why not (which may point into merr). */
static const char *check_contents(dp_scene *s, const unsigned char *p, const file_sections *fs, const cJSON *scj,
                                  dp_error *merr)
{
    dp_bvh *b = &s->bvh;
    dp_prefilter *pf = &s->pf;
    uint32_t nn = b->nnodes;
    /* Before the description: its camera and AO defaults derive from the bounds
     * (a description without "camera" would get eye == look_at). */
    const char *why = blocks_valid(b->wide.blocks, b->wide.sub, b->wide.nblocks, b->ntris, nn, s);
    if (!why)
        why = wide_valid(&b->wide, nn);
    if (!why && dp_scene_parse_meta(scj, s, merr) != DP_OK)
        why = merr->message;
    int basis = s->prefilter.build.basis;
    const uint64_t na = fs->pfa8->count, ns = fs->pfsh->count;
    /* any bytes are a gradient (pf_grad_weight clamps) */
    if (!why && (basis == PF_SH6 ? (ns != (uint64_t)nn * PF_SH6_STRIDE || na != 0)
                                 : (na != (uint64_t)nn * pf_a8_stride(basis) || ns != 0)))
        why = "the node opacities do not match the basis";
    if (!why)
        why = sf_alpha_check((const dp_tri_uv *)(p + fs->txuv->offset), fs->txuv->count,
                             (const sf_map *)(p + fs->txmp->offset), fs->txmp->count, fs->txpx->count, b->ntris);
    /* +inf is what the prefilter stores for a subtree of opaque nodes or a box
     * whose diagonal overflows float (coordinates near 3e38), so refusing it
     * would refuse a scene's own file. */
    for (size_t i = 0; i < (size_t)pf->nwide * BVHW_WIDTH && !why; i++)
        if (!(pf->stopw[i] >= 0.0f))
            why = "a node's stop bound is negative or NaN";
    for (uint32_t i = 0; i < nn && !why; i++) {
        if (pf->flags[i] & ~(PF_FLAG_OPAQUE | PF_FLAG_MEASURE))
            why = "a node has flags this build does not know";
        else if (pf->flags[i] & PF_FLAG_OPAQUE)
            pf->opaque_nodes++;
        else
            pf->translucent_nodes++;
    }
    return why;
}

typedef struct sum_job {
    const unsigned char *p;
    size_t len;
    unsigned char sum[32];
    int rc;
} sum_job;

static void *sum_main(void *arg)
{
    sum_job *j = arg;
    j->rc = sf_checksum(j->p + SF_HEADER_BYTES, j->len - SF_HEADER_BYTES, sf_threads(), j->sum);
    return NULL;
}

/* Verifies the file in p[0, len) and builds a scene on it; the scene takes
 * over p (mapped: unmapped with the scene, else freed), also on failure.
 * Returns the scene or NULL with err. */
static dp_scene *adopt(unsigned char *p, size_t len, int mapped, char *id, dp_error *err)
{
    dp_scene *s = calloc(1, sizeof *s);
    if (!s) {
        mapped ? dp_unmap_file(p, len) : free(p);
        dp_fail(err, DP_ERR_NOMEM, "file", "out of memory");
        return NULL;
    }
    atomic_init(&s->refs, 1);
    pthread_mutex_init(&s->lambda_lock, NULL);
    dp_trilist_init(&s->geom);
    s->backing = p;
    s->backing_bytes = len;
    s->backing_mapped = mapped;
    sf_header h;
    file_sections fs;
    if (check_fingerprint(p, len, &h, err) != 0) {
        dp_scene_free(s);
        return NULL;
    }
    /* The checksum on every core while this thread checks the structure: the
     * two are independent passes over the bytes, and both must pass. */
    sum_job sj = {p, len, {0}, -1};
    pthread_t th;
    int threaded = pthread_create(&th, NULL, sum_main, &sj) == 0;
    if (!threaded)
        sum_main(&sj);
    dp_error merr;
    const char *why = NULL;
    cJSON *meta = NULL;
    if (locate_sections(p, len, &h, &fs, &merr) != 0)
        why = merr.message;
    if (!why) {
        sf_wide_header wh;
        memcpy(&wh, p + fs.whdr->offset, sizeof wh);
        point_arrays(s, p, &fs, &wh);
        meta = cJSON_ParseWithLength((const char *)p + fs.meta->offset, fs.meta->count);
    }
    const cJSON *scj = meta ? cJSON_GetObjectItemCaseSensitive(meta, "scene") : NULL;
    if (!why && !cJSON_IsObject(scj))
        why = "the description is not valid JSON";
    if (!why)
        why = check_contents(s, p, &fs, scj, &merr);
    if (threaded)
        pthread_join(th, NULL);
    /* Damage is reported as such, whatever else it broke. */
    if (sj.rc != 0 || memcmp(sj.sum, h.checksum, 32) != 0)
        why = sj.rc != 0 ? "cannot compute its checksum (libcrypto)" : "checksum mismatch: the file is corrupted";
    if (why) {
        dp_fail(err, DP_ERR_INVALID, "file", "scene file rejected: %s", why);
        cJSON_Delete(meta);
        dp_scene_free(s);
        return NULL;
    }
    memcpy(s->file_sum, sj.sum, sizeof s->file_sum);
    read_file_facts(s, meta, scj);
    cJSON_Delete(meta);
    s->pf.params = s->prefilter.build;
    s->info.translucent_nodes = s->pf.translucent_nodes;
    s->info.opaque_nodes = s->pf.opaque_nodes;
    /* the textures: UV records and maps are copied (the pyramid is rebuilt), the rest stays mapped */
    if (sf_alpha_copy(s, (const dp_tri_uv *)(p + fs.txuv->offset), (uint32_t)fs.txuv->count,
                      (const sf_map *)(p + fs.txmp->offset), (uint32_t)fs.txmp->count, p + fs.txpx->offset) != DP_OK) {
        dp_scene_free(s);
        dp_fail(err, DP_ERR_NOMEM, "file", "out of memory loading a scene file of %zu bytes", len);
        return NULL;
    }
    if (s->alpha.tri) {
        s->bvh.wide.alpha = &s->alpha;
        s->bvh.all_opaque = 0; /* a card lets light through where its texture does */
    }
    if (id) {
        memcpy(id, h.id, DP_SCENEFILE_ID_LEN);
        id[DP_SCENEFILE_ID_LEN] = '\0';
    }
    return s;
}

dp_scene *dp_scenefile_decode(const void *data, size_t len, char *id, dp_error *err)
{
    /* One copy, 64-byte aligned like a mapping, that the scene then owns. */
    unsigned char *p = dp_alloc_big(len ? len : 1);
    if (!p) {
        dp_fail(err, DP_ERR_NOMEM, "file", "out of memory for a scene file of %zu bytes", len);
        return NULL;
    }
    if (len)
        memcpy(p, data, len);
    return adopt(p, len, 0, id, err);
}

dp_scene *dp_scenefile_map(const char *path, char *id, dp_error *err)
{
    void *map;
    size_t len;
    if (dp_map_file(path, SF_MAX_FILE_BYTES, "file", &map, &len, err) != DP_OK)
        return NULL;
    return adopt(map, len, 1, id, err);
}

dp_scene *dp_scenefile_read(const char *path, char *id, dp_error *err) { return dp_scenefile_map(path, id, err); }
