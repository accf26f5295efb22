/* test_scenefile.c - the prefiltered scene file: a round trip renders the same
 * image; corrupted, truncated, foreign and hostile files are refused. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/util/fileio.h"
#include "core/util/hash.h"
#include "core/io/scenefile.h"
#include "core/io/scenefile_format.h"
#include "helpers.h"
#include "test.h"

static const char *SCENE = "{\"name\":\"filetest\",\"geometry\":[{\"procedural\":\"tree\",\"leaves\":3000},"
                           "{\"procedural\":\"ground\",\"size\":12}],"
                           "\"lights\":[{\"type\":\"rect\",\"corner\":[-3,9,-1],\"u\":[2,0,0],\"v\":[0,0,2]},"
                           "{\"type\":\"distant\",\"direction\":[0.3,-1,0.2],\"angle_deg\":2}],"
                           "\"camera\":{\"eye\":[0,3,10],\"look_at\":[0,2,0],\"fov_deg\":40},"
                           "\"effects\":[\"shadow\",\"ao\"],\"ao\":{\"distance\":1.5},"
                           "\"prefilter\":{\"basis\":\"sh6\",\"lambda\":1.5,\"transmittance\":\"flat\","
                           "\"stop_levels\":\"wide\"}}";

/* Recomputes the header checksum after a deliberate edit (a hostile, well-formed file). */
static void reseal(unsigned char *buf, size_t len) { CHECK(dp_scenefile_seal(buf, len) == 0); }

/* The section table entry of tag in a file's bytes (aborts the test if absent). */
static sf_section *section_of(unsigned char *buf, uint32_t tag)
{
    sf_header h;
    memcpy(&h, buf, sizeof h);
    for (uint32_t i = 0; i < h.nsections; i++) {
        sf_section *s = (sf_section *)(buf + SF_HEADER_BYTES) + i;
        if (s->tag == tag)
            return s;
    }
    fprintf(stderr, "no section %08x\n", tag);
    abort();
}

/* Edits a copy of file (len bytes) with fn, reseals it, and checks it is refused with `why` in the message. */
static void refused_after(const unsigned char *file, size_t len, void (*fn)(unsigned char *), const char *why)
{
    unsigned char *b = malloc(len);
    memcpy(b, file, len);
    fn(b);
    reseal(b, len);
    dp_error err;
    dp_scene *s = dp_scenefile_decode(b, len, NULL, &err);
    CHECK_MSG(!s && err.code == DP_ERR_INVALID && strstr(err.message, why), "wanted \"%s\", got \"%s\"", why,
              s ? "accepted" : err.message);
    dp_scene_free(s);
    free(b);
}

#define AT(buf, tag, type) ((type *)((buf) + section_of(buf, tag)->offset))
static void root_box_nan(unsigned char *b) { AT(b, SEC_WHDR, sf_wide_header)->root_box[4] = NAN; }
static void root_box_inside_out(unsigned char *b)
{
    sf_wide_header *h = AT(b, SEC_WHDR, sf_wide_header);
    h->root_box[0] = h->root_box[3] + 1.0f;
}
static void node_count_beyond_triangles(unsigned char *b)
{
    sf_wide_header *h = AT(b, SEC_WHDR, sf_wide_header);
    h->nnodes = 2 * h->ntris + 1;
}
static void stop_bound_nan(unsigned char *b) { AT(b, SEC_PFSW, float)[1] = NAN; }
static void stop_bound_negative(unsigned char *b) { AT(b, SEC_PFSW, float)[BVHW_WIDTH + 2] = -1.0f; }
static void root_stop_bound_nan(unsigned char *b) { AT(b, SEC_WHDR, sf_wide_header)->root_stop_d2 = NAN; }
static void packed_node_outside(unsigned char *b)
{
    bvhw_sub *s = AT(b, SEC_WSUB, bvhw_sub);
    while (s->n == 0) /* the first block with stop records */
        s++;
    s->first = 0x7ffffff0;
}
static void packed_node_without_lanes(unsigned char *b)
{
    bvhw_sub *s = AT(b, SEC_WSUB, bvhw_sub);
    while (s->n == 0)
        s++;
    s->node[0] &= 0xf0;
}
static void nan_vertex(unsigned char *b) { AT(b, SEC_BLK4, tri4_block)->v[1][1][0] = NAN; }
static void opacity_of_two(unsigned char *b) { AT(b, SEC_BLK4, tri4_block)->alpha[0] = 2.0f; }
static void lane_twice(unsigned char *b) { tri4_block *k = AT(b, SEC_BLK4, tri4_block); k[1].id[0] = k[0].id[0]; }
static void wide_cycle(unsigned char *b)
{
    bvhw_node *n = AT(b, SEC_WNOD, bvhw_node);
    for (int c = 0; c < BVHW_WIDTH; c++)
        if (n[1].child[c] != BVHW_EMPTY && !bvhw_is_leaf(n[1].child[c])) {
            n[1].child[c] = 0; /* back to the root: a cycle */
            return;
        }
    n[1].child[0] = 0;
}
static void wide_leaf_outside(unsigned char *b)
{
    bvhw_node *n = AT(b, SEC_WNOD, bvhw_node);
    for (int c = 0; c < BVHW_WIDTH; c++)
        if (bvhw_is_leaf(n[0].child[c])) {
            n[0].child[c] = BVHW_LEAF | (0xfffffffu << 3) | 1u;
            return;
        }
    n[0].child[0] = BVHW_LEAF | (0xfffffffu << 3) | 1u;
}
static void empty_slot_with_a_box(unsigned char *b)
{
    bvhw_node *n = AT(b, SEC_WNOD, bvhw_node);
    int last = BVHW_WIDTH - 1;
    n[0].child[last] = BVHW_EMPTY;
    for (int k = 0; k < 3; k++)
        n[0].lo[k][last] = 0.0f, n[0].hi[k][last] = 1.0f;
}
static void folded_ref_outside(unsigned char *b)
{
    bvhw_folded *f = AT(b, SEC_WFLD, bvhw_folded);
    f[0].n = 1;
    f[0].ref[0] = 0x7fffffff;
}
static void unknown_flag(unsigned char *b) { AT(b, SEC_PFFL, uint8_t)[0] |= 0x80; }
static void unknown_required_section(unsigned char *b) { section_of(b, SEC_PFHT)->tag = SF_TAG('X', 'T', 'R', 'A'); }

TEST(scene_file_round_trip_renders_identically)
{
    dp_scene *s = h_scene_pf(SCENE);
    unsigned char *buf;
    size_t len;
    dp_error err;
    CHECK(dp_scenefile_encode(s, "0123abcd", &buf, &len, &err) == DP_OK);
    char id[DP_SCENEFILE_ID_LEN + 1];
    dp_scene *r = dp_scenefile_decode(buf, len, id, &err);
    CHECK_MSG(r, "%s", err.message);
    CHECK(strcmp(id, "0123abcd") == 0);
    CHECK(strcmp(r->name, "filetest") == 0);
    CHECK(r->nlights == 2 && r->neffects == 2 && r->ao_distance == 1.5f);
    CHECK(r->prefilter.build.basis == PF_SH6 && r->prefilter.traverse.lambda == 1.5f);
    CHECK(r->prefilter.traverse.transmittance == PF_TRANSMIT_FLAT);
    CHECK(r->prefilter.traverse.stop_levels == PF_STOP_WIDE);
    CHECK(r->bvh.nnodes == s->bvh.nnodes && r->pf.translucent_nodes == s->pf.translucent_nodes);
    /* the stop bounds a render reads: the wide nodes' children's and the root's */
    CHECK(r->pf.stopw != s->pf.stopw && r->pf.nwide == s->bvh.wide.nnodes &&
          !memcmp(r->pf.stopw, s->pf.stopw, (size_t)r->pf.nwide * BVHW_WIDTH * sizeof(float)));
    CHECK(r->pf.root_stop_d2 == s->pf.root_stop_d2 && isfinite(r->pf.root_stop_d2));
    for (int e = 0; e < 2; e++) {
        dp_render_params p;
        dp_render_defaults(s, &p);
        p.effect = e;
        p.width = p.height = 24;
        float *a = h_render(s, &p, NULL);
        dp_render_defaults(r, &p);
        p.effect = e;
        p.width = p.height = 24;
        float *b = h_render(r, &p, NULL);
        CHECK(memcmp(a, b, sizeof(float) * 24 * 24) == 0);
        free(a);
        free(b);
    }
    /* The same scene encodes to the same bytes. */
    unsigned char *again;
    size_t len2;
    CHECK(dp_scenefile_encode(r, "0123abcd", &again, &len2, &err) == DP_OK);
    CHECK(len2 == len && memcmp(again, buf, len) == 0);
    free(again);
    free(buf);
    dp_scene_free(r);
    dp_scene_free(s);
}

TEST(scene_file_refuses_corrupt_truncated_and_hostile_files)
{
    dp_scene *s = h_scene_pf(SCENE);
    unsigned char *buf;
    size_t len;
    dp_error err;
    CHECK(dp_scenefile_encode(s, "x", &buf, &len, &err) == DP_OK);
    unsigned char *b = malloc(len);
    /* A flipped byte anywhere after the header: checksum. */
    for (size_t at = 128; at < len; at += len / 7) {
        memcpy(b, buf, len);
        b[at] ^= 0x40;
        CHECK(!dp_scenefile_decode(b, len, NULL, &err));
        CHECK(err.code == DP_ERR_INVALID && strcmp(err.field, "file") == 0 && strstr(err.message, "checksum"));
    }
    /* Truncated anywhere, or empty. */
    for (size_t cut = 0; cut < len; cut += len / 5 + 1)
        CHECK(!dp_scenefile_decode(buf, cut, NULL, &err) && err.code == DP_ERR_INVALID);
    /* Wrong magic, version, byte order. */
    memcpy(b, buf, len);
    b[0] = 'X';
    CHECK(!dp_scenefile_decode(b, len, NULL, &err) && strstr(err.message, "magic"));
    memcpy(b, buf, len);
    b[8] = 99;
    CHECK(!dp_scenefile_decode(b, len, NULL, &err) && strstr(err.message, "version"));
    memcpy(b, buf, len);
    b[12] = 0x01, b[13] = 0x02, b[14] = 0x03, b[15] = 0x04;
    CHECK(!dp_scenefile_decode(b, len, NULL, &err) && strstr(err.message, "byte order"));
    /* Hostile but checksummed: each index and value a traversal follows. */
    refused_after(buf, len, root_box_nan, "root box");
    refused_after(buf, len, root_box_inside_out, "root box");
    refused_after(buf, len, node_count_beyond_triangles, "nodes");
    refused_after(buf, len, stop_bound_nan, "stop bound");
    refused_after(buf, len, stop_bound_negative, "stop bound");
    refused_after(buf, len, root_stop_bound_nan, "root's stop bound");
    refused_after(buf, len, packed_node_outside, "stop candidate is out of range");
    refused_after(buf, len, packed_node_without_lanes, "stop candidate is out of range");
    refused_after(buf, len, nan_vertex, "triangle");
    refused_after(buf, len, opacity_of_two, "opacity");
    refused_after(buf, len, lane_twice, "two lanes");
    refused_after(buf, len, wide_cycle, "child index");
    refused_after(buf, len, wide_leaf_outside, "blocks are out of range");
    refused_after(buf, len, empty_slot_with_a_box, "box");
    refused_after(buf, len, folded_ref_outside, "folded");
    refused_after(buf, len, unknown_flag, "flags");
    refused_after(buf, len, unknown_required_section, "does not know");
    /* Unreadable path: an I/O error. */
    CHECK(!dp_scenefile_read("/nonexistent/scene.dapple", NULL, &err) && err.code == DP_ERR_IO);
    free(b);
    free(buf);
    dp_scene_free(s);
}

/* Version 3 dropped version 2's BVH2 nodes and node diagonals and moved the
 * root box into the wide header; version 4 keeps the stop bounds of the wide
 * tree's children and root only; version 5 adds each node's gradient (PFGR).
 * An older file, checksum intact, is refused by its version, named in the
 * message, before any section is read. */
TEST(scene_file_of_an_older_version_is_refused_naming_the_version)
{
    CHECK(DP_SCENEFILE_VERSION == 5);
    dp_scene *s = h_scene_pf(SCENE);
    unsigned char *buf;
    size_t len;
    dp_error err;
    CHECK(dp_scenefile_encode(s, "x", &buf, &len, &err) == DP_OK);
    sf_header h;
    memcpy(&h, buf, sizeof h);
    CHECK(h.version == 5);
    for (uint32_t v = 1; v <= 4; v++) {
        h.version = v;
        memcpy(buf, &h, sizeof h);
        reseal(buf, len);
        char want[64];
        snprintf(want, sizeof want, "scene file version %u is not supported", v);
        CHECK(!dp_scenefile_decode(buf, len, NULL, &err));
        CHECK_MSG(err.code == DP_ERR_INVALID && !strcmp(err.field, "file") && strstr(err.message, want) &&
                      strstr(err.message, "reads version 5"),
                  "got \"%s\"", err.message);
    }
    free(buf);
    dp_scene_free(s);
    /* A real version-2 file, as 89b4b26 wrote it (`dappled prefilter` of a
     * two-triangle ground, opacity 0.5): mapped, refused the same way. */
    CHECK(!dp_scenefile_read(h_data("scenefile-v2.dapple"), NULL, &err));
    CHECK_MSG(err.code == DP_ERR_INVALID && strstr(err.message, "scene file version 2 is not supported"), "got \"%s\"",
              err.message);
}

TEST(cli_prefilter_writes_a_file_that_renders_like_the_json)
{
    const char *bin = getenv("DAPPLED");
    CHECK_MSG(bin, "DAPPLED is not set");
    const char *json = h_tmpfile(".json", SCENE);
    char file[128], a[128], b[128], cmd[1024];
    snprintf(file, sizeof file, "/tmp/dapple-pf-%d.dapple", (int)getpid());
    snprintf(a, sizeof a, "/tmp/dapple-pf-a-%d.pfm", (int)getpid());
    snprintf(b, sizeof b, "/tmp/dapple-pf-b-%d.pfm", (int)getpid());
    snprintf(cmd, sizeof cmd,
             "%s prefilter %s -o %s >/dev/null && %s render %s -o %s --width 20 --height 20 >/dev/null && "
             "%s render %s -o %s --width 20 --height 20 >/dev/null && cmp -s %s %s",
             bin, json, file, bin, file, a, bin, json, b, a, b);
    CHECK_MSG(system(cmd) == 0, "%s", cmd);
    /* Build settings of a prefiltered file cannot be changed at render time. */
    snprintf(cmd, sizeof cmd, "%s render %s -o %s --basis dc 2>/dev/null", bin, file, a);
    CHECK(system(cmd) != 0);
    unlink(file);
    unlink(a);
    unlink(b);
    unlink(json);
}

/* The fuzz target's seeds (tests/fuzz/corpus/scenefile: a control byte, then
 * a file; bit 0 of the byte reseals it, fz_scenefile) must be files this build
 * reads: a seed of an older format version stops at the version check and
 * leads the fuzzer to no structure check at all. Written anew with each
 * format version (`dappled prefilter` of a small scene). */
TEST(fuzz_seeds_for_scene_files_are_of_the_current_version_and_decode)
{
    const char *seeds[] = {"a.resealed", "b.resealed", "c.raw", "c.resealed"};
    for (size_t i = 0; i < sizeof seeds / sizeof seeds[0]; i++) {
        char rel[128];
        snprintf(rel, sizeof rel, "../fuzz/corpus/scenefile/%s", seeds[i]);
        char *raw;
        size_t n;
        dp_error err;
        const int read = dp_read_file(h_data(rel), (size_t)1 << 20, "seed", &raw, &n, &err) == DP_OK;
        CHECK_MSG(read, "no seed %s: %s", rel, err.message);
        if (!read)
            continue;
        unsigned char *buf = (unsigned char *)raw;
        CHECK_MSG(n > 1 + sizeof(sf_header) && n < 65536, "%s: %zu bytes (the fuzz target reads 64 KiB at most)",
                  seeds[i], n);
        sf_header h;
        memcpy(&h, buf + 1, sizeof h);
        CHECK_MSG(h.version == DP_SCENEFILE_VERSION, "%s is version %u", seeds[i], h.version);
        if (buf[0] & 1)
            CHECK(dp_scenefile_seal(buf + 1, n - 1) == 0);
        dp_scene *s = dp_scenefile_decode(buf + 1, n - 1, NULL, &err);
        CHECK_MSG(s, "%s: %s", seeds[i], err.message);
        dp_scene_free(s);
        free(buf);
    }
}
