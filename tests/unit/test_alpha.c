/* test_alpha.c - alpha-textured cards: exact transmittance through known
 * texels, mask vs blend, UV wrap and clamp, channels, camera rays, the exact
 * mean coverage of a UV triangle, the prefilter's estimate weighted by it,
 * and bad textures refused with the field named. */
#define _XOPEN_SOURCE 700
#include <errno.h>
#include <ftw.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/io/image.h"
#include "core/io/scenefile.h"
#include "core/util/hash.h"
#include "core/prefilter/pf_coverage.h"
#include "helpers.h"
#include "test.h"

static char tmp_dir[64];

static int remove_entry(const char *path, const struct stat *sb, int flag, struct FTW *ftw)
{
    (void)sb, (void)flag, (void)ftw;
    return remove(path) != 0 && errno != ENOENT;
}

/* Removes the folder and everything in it (t_cleanup: when the test ends). */
static void tmpdir_remove(void)
{
    nftw(tmp_dir, remove_entry, 8, FTW_DEPTH | FTW_PHYS);
}

/* A fresh folder for this test's files (the test runs in its own process),
 * removed when it ends. */
static const char *tmpdir(void)
{
    if (!tmp_dir[0]) {
        snprintf(tmp_dir, sizeof tmp_dir, "/tmp/dapple_alpha_XXXXXX");
        if (!mkdtemp(tmp_dir))
            abort();
        t_cleanup(tmpdir_remove);
    }
    return tmp_dir;
}

/* Writes a w x h RGBA PNG named name in tmpdir whose alpha is a[i] (colour grey); returns its path. */
static const char *png_alpha(const char *name, int w, int h, const float *a)
{
    static char path[4][256];
    static int k;
    char *p = path[k++ & 3];
    snprintf(p, sizeof path[0], "%s/%s", tmpdir(), name);
    float *px = malloc((size_t)w * h * 4 * sizeof *px);
    for (int i = 0; i < w * h; i++) {
        px[4 * i] = px[4 * i + 1] = px[4 * i + 2] = 0.5f;
        px[4 * i + 3] = a[i];
    }
    dp_error err;
    if (dp_image_write(p, DP_IMG_PNG, w, h, 4, px, NULL, 0, &err) != DP_OK)
        abort();
    free(px);
    return p;
}

/* The unit quad at height y (x, z in [0, 1]) with UV = (x * s, z * s) reading texture tex under `extra` settings. */
static dp_scene *card(const char *tex, float opacity, float s, const char *extra, int prepare)
{
    char json[2048];
    snprintf(json, sizeof json,
             "{\"geometry\":[{\"triangles\":[0,1,0, 1,1,0, 1,1,1,  0,1,0, 1,1,1, 0,1,1],"
             "\"uv\":[0,0, %g,0, %g,%g,  0,0, %g,%g, 0,%g], \"opacity\":%g, \"alpha_texture\":\"%s\"%s},"
             "{\"triangles\":[-4,0,-4, 4,0,-4, 4,0,4, -4,0,-4, 4,0,4, -4,0,4], \"opacity\":1}],"
             "\"lights\":[{\"type\":\"rect\",\"corner\":[-20,40,-20],\"u\":[41,0,0],\"v\":[0,0,41]}],"
             "\"camera\":{\"eye\":[0.5,6,0.5001],\"look_at\":[0.5,0,0.5],\"fov_deg\":6},\"effects\":[\"shadow\"]}",
             s, s, s, s, s, s, opacity, tex, extra ? extra : "");
    return prepare ? h_scene_pf(json) : h_scene(json);
}

/* Transmittance straight up through the card at UV-plane point (x, z), wide and BVH2 traversals. */
static float up(const dp_scene *s, float x, float z, float *bvh2)
{
    dp_ray r;
    memset(&r, 0, sizeof r);
    r.o = v3(x, 0.5f, z);
    r.d = v3(0, 1, 0);
    r.tmax = 10.0f;
    r.skip = DP_NO_TRI;
    if (bvh2)
        *bvh2 = dp_trace_transmittance_from(&s->bvh, 0, &r, NULL);
    return dp_trace_transmittance(&s->bvh, &r, NULL);
}

static const float CHECKER2[4] = {1, 0, 0, 1};

TEST(point_rays_through_known_texels_pass_exactly_or_lose_the_opacity)
{
    /* 2x2 checker: image row 0 (top) is v in [0.5, 1]; texel (0, 0) covered, (1, 0) empty. */
    dp_scene *s = card(png_alpha("checker.png", 2, 2, CHECKER2), 0.6f, 1.0f, NULL, 0);
    CHECK(!s->bvh.all_opaque && s->bvh.wide.alpha);
    const float xs[2] = {0.25f, 0.75f}, zs[2] = {0.75f, 0.25f}; /* texel centres by column, by image row */
    for (int row = 0; row < 2; row++)
        for (int col = 0; col < 2; col++) {
            float t2, t = up(s, xs[col], zs[row], &t2);
            float expect = CHECKER2[row * 2 + col] > 0 ? 1.0f - 0.6f : 1.0f;
            CHECK_MSG(t == expect && t2 == expect, "texel (%d,%d): wide %g, bvh2 %g, expected %g", col, row, t, t2,
                      expect);
        }
    dp_scene_free(s);
}

TEST(camera_rays_hit_a_card_only_where_it_is_there)
{
    dp_scene *s = card(png_alpha("checker.png", 2, 2, CHECKER2), 0.6f, 1.0f, NULL, 0);
    dp_ray r;
    memset(&r, 0, sizeof r);
    r.d = v3(0, -1, 0);
    r.tmax = 100.0f;
    r.skip = DP_NO_TRI;
    dp_hit h;
    r.o = v3(0.25f, 3.0f, 0.75f); /* covered texel: the card at y = 1 */
    CHECK(dp_trace_nearest(&s->bvh, &r, &h, NULL) && fabsf(h.t - 2.0f) < 1e-5f);
    CHECK(dp_trace2_nearest(&s->bvh, &r, &h, NULL) && fabsf(h.t - 2.0f) < 1e-5f);
    r.o = v3(0.75f, 3.0f, 0.75f); /* empty texel: through to the ground at y = 0 */
    CHECK(dp_trace_nearest(&s->bvh, &r, &h, NULL) && fabsf(h.t - 3.0f) < 1e-5f);
    CHECK(dp_trace2_nearest(&s->bvh, &r, &h, NULL) && fabsf(h.t - 3.0f) < 1e-5f);
    dp_scene_free(s);
}

TEST(blend_composites_the_texel_value_and_mask_its_cutoff)
{
    const float quarter[1] = {0.25f}; /* stored as code 64 */
    const char *tex = png_alpha("quarter.png", 1, 1, quarter);
    dp_scene *b = card(tex, 0.8f, 1.0f, ",\"alpha_mode\":\"blend\"", 0);
    dp_scene *m5 = card(tex, 0.8f, 1.0f, ",\"alpha_mode\":\"mask\"", 0);
    dp_scene *m2 = card(tex, 0.8f, 1.0f, ",\"alpha_mode\":\"mask\",\"alpha_cutoff\":0.2", 0);
    CHECK(up(b, 0.5f, 0.5f, NULL) == 1.0f - 0.8f * (64.0f / 255.0f));
    CHECK(up(m5, 0.5f, 0.5f, NULL) == 1.0f);          /* 0.25 < 0.5: no card */
    CHECK(up(m2, 0.5f, 0.5f, NULL) == 1.0f - 0.8f);   /* 0.25 >= 0.2: the whole opacity */
    dp_scene_free(b);
    dp_scene_free(m5);
    dp_scene_free(m2);
}

TEST(uvs_past_the_edge_repeat_or_clamp)
{
    const float halves[2] = {0, 1}; /* one row: u < 0.5 empty, u >= 0.5 covered */
    const char *tex = png_alpha("halves.png", 2, 1, halves);
    dp_scene *rep = card(tex, 1.0f, 2.0f, NULL, 0); /* u = 2x in [0, 2] */
    dp_scene *cla = card(tex, 1.0f, 2.0f, ",\"alpha_wrap\":\"clamp\"", 0);
    /* x = 0.6: u = 1.2, repeat -> 0.2 (empty); clamp -> the last texel (covered). */
    CHECK(up(rep, 0.6f, 0.5f, NULL) == 1.0f);
    CHECK(up(cla, 0.6f, 0.5f, NULL) == 0.0f);
    /* x = 0.9: u = 1.8, covered either way; x = 0.1: u = 0.2, empty either way. */
    CHECK(up(rep, 0.9f, 0.5f, NULL) == 0.0f && up(cla, 0.9f, 0.5f, NULL) == 0.0f);
    CHECK(up(rep, 0.1f, 0.5f, NULL) == 1.0f && up(cla, 0.1f, 0.5f, NULL) == 1.0f);
    dp_scene_free(rep);
    dp_scene_free(cla);
}

TEST(texture_without_alpha_reads_its_last_channel_or_the_one_named)
{
    /* RGB, 2x1: red 1 0, blue 0 1 (linear; the PNG stores sRGB codes 255 and 0 exactly). */
    char path[256];
    snprintf(path, sizeof path, "%s/rgb.png", tmpdir());
    const float px[6] = {1, 0, 0, 0, 0, 1};
    dp_error err;
    CHECK(dp_image_write(path, DP_IMG_PNG, 2, 1, 3, px, NULL, 0, &err) == DP_OK);
    dp_scene *last = card(path, 1.0f, 1.0f, NULL, 0);
    dp_scene *red = card(path, 1.0f, 1.0f, ",\"alpha_channel\":0", 0);
    CHECK(up(last, 0.25f, 0.5f, NULL) == 1.0f && up(last, 0.75f, 0.5f, NULL) == 0.0f);
    CHECK(up(red, 0.25f, 0.5f, NULL) == 0.0f && up(red, 0.75f, 0.5f, NULL) == 1.0f);
    dp_scene_free(last);
    dp_scene_free(red);
}

TEST(tga_and_exr_textures_read_like_png)
{
    /* A hand-made uncompressed 32-bit TGA, 2x1, bottom-up: BGRA pixels, alpha 255 then 0. */
    char tga[256], exr[256];
    snprintf(tga, sizeof tga, "%s/card.tga", tmpdir());
    unsigned char t[18 + 8] = {0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 1, 0, 32, 8,
                               9, 9, 9, 255, 9, 9, 9, 0};
    FILE *f = fopen(tga, "wb");
    CHECK(f && fwrite(t, 1, sizeof t, f) == sizeof t && fclose(f) == 0);
    snprintf(exr, sizeof exr, "%s/card.exr", tmpdir());
    const float y[2] = {1, 0};
    dp_error err;
    CHECK(dp_image_write(exr, DP_IMG_EXR, 2, 1, 1, y, NULL, 0, &err) == DP_OK);
    const char *paths[2] = {tga, exr};
    for (int i = 0; i < 2; i++) {
        dp_scene *s = card(paths[i], 1.0f, 1.0f, NULL, 0);
        CHECK_MSG(up(s, 0.25f, 0.5f, NULL) == 0.0f && up(s, 0.75f, 0.5f, NULL) == 1.0f, "%s", paths[i]);
        dp_scene_free(s);
    }
}

/* 20 x 20 unit cards tiling [-10, 10]^2 at height 1, each reading all of tex
 * (UV [0, 1]^2), over a ground plane, under a light about 1 rad wide, seen by
 * a camera between them looking down; `pf` adds a prefilter object. */
static dp_scene *card_field(const char *tex, const char *pf)
{
    size_t cap = 1 << 17, n = 0;
    char *json = malloc(cap);
    n += (size_t)snprintf(json + n, cap - n, "{\"geometry\":[{\"opacity\":1,\"alpha_mode\":\"mask\","
                          "\"alpha_texture\":\"%s\",\"triangles\":[", tex);
    for (int i = 0; i < 400; i++) {
        int x = i % 20 - 10, z = i / 20 - 10;
        n += (size_t)snprintf(json + n, cap - n, "%s%d,1,%d, %d,1,%d, %d,1,%d, %d,1,%d, %d,1,%d, %d,1,%d",
                              i ? "," : "", x, z, x + 1, z, x + 1, z + 1, x, z, x + 1, z + 1, x, z + 1);
    }
    n += (size_t)snprintf(json + n, cap - n, "],\"uv\":[");
    for (int i = 0; i < 400; i++)
        n += (size_t)snprintf(json + n, cap - n, "%s0,0,1,0,1,1, 0,0,1,1,0,1", i ? "," : "");
    n += (size_t)snprintf(json + n, cap - n,
                          "]}, {\"procedural\":\"ground\",\"size\":30,\"opacity\":1}],"
                          "\"lights\":[{\"type\":\"rect\",\"corner\":[-20,40,-20],\"u\":[41,0,0],\"v\":[0,0,41]}],"
                          "\"camera\":{\"eye\":[0,0.5,0.001],\"look_at\":[0,0,0],\"fov_deg\":40},"
                          "\"effects\":[\"shadow\"]%s%s}", pf ? ",\"prefilter\":" : "", pf ? pf : "");
    dp_scene *s = h_scene_pf(json);
    free(json);
    return s;
}

/* Mean shadow visibility of an 8x8 render. */
static double shadow_mean(const dp_scene *s, dp_mode mode, float lambda, uint64_t *terminated)
{
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.mode = mode;
    p.width = p.height = 8;
    p.spp = 4;
    p.rays = 256;
    p.threads = 2;
    if (lambda > 0)
        p.traverse.lambda = lambda;
    /* The cards float within their own size of the ground they shade: with
     * shadow rays' default near (2 diagonals) no ray would stop at them, and
     * these tests are about what a stop reads. */
    p.traverse.near = 0.0f;
    dp_render_stats st;
    float *px = h_render(s, &p, &st);
    double sum = 0;
    for (int i = 0; i < 64; i++)
        sum += px[i];
    free(px);
    if (terminated)
        *terminated = st.terminated_at_nodes;
    return sum / 64;
}

/* A 16x16 checker, half its texels covered. */
static const char *checker16(void)
{
    float a[256];
    for (int i = 0; i < 256; i++)
        a[i] = ((i % 16) + (i / 16)) % 2 ? 1.0f : 0.0f;
    return png_alpha("checker16.png", 16, 16, a);
}

TEST(half_covered_checker_cards_cast_shadow_one_half_under_a_large_light)
{
    dp_scene *s = card_field(checker16(), NULL);
    uint64_t term = 0;
    double ord = shadow_mean(s, DP_MODE_ORDINARY, 0, NULL);
    double pf = shadow_mean(s, DP_MODE_PREFILTERED, 0.02f, &term);
    CHECK_NEAR(ord, 0.5, 0.02);
    /* Stopping at the cards' nodes reads opacities that hold their coverage
     * (the estimate's weight): 0.5, not the 0 of untextured opaque cards. */
    CHECK(term > 0);
    CHECK_NEAR(pf, 0.5, 0.02);
    dp_scene_free(s);
}

TEST(measured_prefilter_casts_its_rays_through_the_alpha)
{
    dp_scene *s = card_field(checker16(), "{\"method\":\"measure\",\"hc\":4,\"samples\":8}");
    uint64_t term = 0;
    double pf = shadow_mean(s, DP_MODE_PREFILTERED, 0.02f, &term);
    CHECK(term > 0);
    CHECK_NEAR(pf, 0.5, 0.03);
    dp_scene_free(s);
}

TEST(mean_coverage_of_a_uv_triangle_is_the_exact_area_integral)
{
    /* 2x2 texture, only the bottom-left texel (u, v < 0.5; image row 1) covered. */
    const float bl[4] = {0, 0, 1, 0};
    dp_scene *s = card(png_alpha("bl.png", 2, 2, bl), 1.0f, 1.0f, NULL, 0);
    const dp_alpha *a = &s->alpha;
    dp_error err;
    /* The lower-left half u + v <= 1 holds the whole texel: 0.25 of area 0.5. */
    dp_tri_uv t = {{0, 1, 0}, {0, 0, 1}, 0};
    CHECK_NEAR(pf_coverage_of_uv(a, &t, &err), 0.5, 1e-6);
    /* Moved by whole periods (repeat): the same integral. */
    dp_tri_uv t2 = {{3, 4, 3}, {-2, -2, -1}, 0};
    CHECK_NEAR(pf_coverage_of_uv(a, &t2, &err), 0.5, 1e-6);
    /* The triangle (0.5,0) (1,0) (0.5,0.5)... covers none of it; (0,0) (1,0) (0,1) scaled by 0.5: all of it. */
    dp_tri_uv t3 = {{0.5f, 1, 0.5f}, {0, 0, 0.5f}, 0};
    CHECK_NEAR(pf_coverage_of_uv(a, &t3, &err), 0.0, 1e-6);
    dp_tri_uv t4 = {{0, 0.5f, 0}, {0, 0, 0.5f}, 0};
    CHECK_NEAR(pf_coverage_of_uv(a, &t4, &err), 1.0, 1e-6);
    dp_scene_free(s);
    /* A slanted triangle over a random 37x23 texture against a brute-force sum on a fine grid. */
    float r[37 * 23];
    uint64_t x = 12345;
    for (int i = 0; i < 37 * 23; i++) {
        x = x * 6364136223846793005ull + 1442695040888963407ull;
        r[i] = (float)((x >> 40) % 256) / 255.0f;
    }
    s = card(png_alpha("rand.png", 37, 23, r), 1.0f, 1.0f, NULL, 0);
    a = &s->alpha;
    dp_tri_uv q = {{0.13f, 0.91f, 0.42f}, {0.07f, 0.33f, 0.95f}, 0};
    const dp_coverage *m = &a->maps[0];
    double sum = 0, n = 0;
    const int G = 1500;
    for (int i = 0; i < G; i++)
        for (int j = 0; j < G; j++) {
            double u = (i + 0.5) / G, v = (j + 0.5) / G;
            /* inside by edge functions */
            double e0 = (q.u[1] - q.u[0]) * (v - q.v[0]) - (q.v[1] - q.v[0]) * (u - q.u[0]);
            double e1 = (q.u[2] - q.u[1]) * (v - q.v[1]) - (q.v[2] - q.v[1]) * (u - q.u[1]);
            double e2 = (q.u[0] - q.u[2]) * (v - q.v[2]) - (q.v[0] - q.v[2]) * (u - q.u[2]);
            if ((e0 >= 0 && e1 >= 0 && e2 >= 0) || (e0 <= 0 && e1 <= 0 && e2 <= 0)) {
                sum += dp_cov_code(m, (float)u, (float)v) / 255.0;
                n++;
            }
        }
    CHECK_NEAR(pf_coverage_of_uv(a, &q, &err), sum / n, 2e-3);
    dp_scene_free(s);
}

TEST(mip_levels_are_box_means_and_the_summary_counts_textures)
{
    const float a4[16] = {1, 1, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
    dp_scene *s = card(png_alpha("mips.png", 4, 4, a4), 1.0f, 1.0f, NULL, 0);
    const dp_coverage *m = &s->alpha.maps[0];
    CHECK(m->nlevels == 3 && m->lw[1] == 2 && m->lh[1] == 2 && m->lw[2] == 1);
    const uint8_t *l1 = m->texels + m->off[1];
    CHECK(l1[0] == 255 && l1[1] == 0 && l1[2] == 0 && l1[3] == 64); /* (255 + 2) / 4 rounds to 64 */
    CHECK_NEAR(m->mean, 5.0 / 16.0, 1e-9);
    dp_scene_stats st;
    dp_scene_get_stats(s, &st);
    CHECK(st.alpha_textures == 1 && st.textured_triangles == 2 && st.triangles == 4);
    dp_scene_free(s);
}

TEST(untextured_scene_makes_no_lookup)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"triangles\":[0,1,0, 1,1,0, 1,1,1],\"opacity\":0.5}],"
                          "\"effects\":[\"ao\"]}");
    CHECK(s->bvh.wide.alpha == NULL && s->alpha.nmaps == 0 && s->geom.uv == NULL);
    dp_scene_free(s);
}

TEST(bad_alpha_textures_are_refused_naming_the_field)
{
    const char *dir = tmpdir();
    char junk[256], wide[256], okpng[256];
    snprintf(junk, sizeof junk, "%s/junk.png", dir);
    FILE *f = fopen(junk, "wb");
    CHECK(f && fputs("this is not a PNG", f) >= 0 && fclose(f) == 0);
    snprintf(wide, sizeof wide, "%s/wide.exr", dir);
    float *row = calloc(DP_TEX_MAX_SIDE + 1, sizeof *row);
    dp_error err;
    CHECK(dp_image_write(wide, DP_IMG_EXR, DP_TEX_MAX_SIDE + 1, 1, 1, row, NULL, 0, &err) == DP_OK);
    free(row);
    snprintf(okpng, sizeof okpng, "%s", png_alpha("ok.png", 2, 2, CHECKER2));
    /* A PNG cut short after its header, and an empty file. */
    char cut[256], empty[256];
    snprintf(cut, sizeof cut, "%s/cut.png", dir);
    snprintf(empty, sizeof empty, "%s/empty.png", dir);
    unsigned char head[60];
    f = fopen(okpng, "rb");
    CHECK(f && fread(head, 1, sizeof head, f) == sizeof head && fclose(f) == 0);
    f = fopen(cut, "wb");
    CHECK(f && fwrite(head, 1, sizeof head, f) == sizeof head && fclose(f) == 0);
    f = fopen(empty, "wb");
    CHECK(f && fclose(f) == 0);
    struct {
        const char *tex, *extra, *field;
        dp_status code;
        int confine;
    } cases[] = {
        {"/nonexistent/leaf.png", "", "geometry[0].alpha_texture", DP_ERR_IO, 0},
        {junk, "", "geometry[0].alpha_texture", DP_ERR_INVALID, 0},
        {cut, "", "geometry[0].alpha_texture", DP_ERR_INVALID, 0},
        {empty, "", "geometry[0].alpha_texture", DP_ERR_INVALID, 0},
        {dir, "", "geometry[0].alpha_texture", DP_ERR_INVALID, 0}, /* a folder */
        {wide, "", "geometry[0].alpha_texture", DP_ERR_TOO_LARGE, 0},
        {okpng, ",\"alpha_channel\":7", "geometry[0].alpha_texture", DP_ERR_INVALID, 0},
        {okpng, ",\"alpha_mode\":\"cutout\"", "geometry[0].alpha_mode", DP_ERR_INVALID, 0},
        {okpng, ",\"alpha_cutoff\":1.5", "geometry[0].alpha_cutoff", DP_ERR_INVALID, 0},
        {okpng, ",\"alpha_wrap\":\"mirror\"", "geometry[0].alpha_wrap", DP_ERR_INVALID, 0},
        {"../escape.png", "", "geometry[0].alpha_texture", DP_ERR_INVALID, 1},
        {okpng, "", "geometry[0].alpha_texture", DP_ERR_INVALID, 1}, /* absolute, confined */
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char json[1024];
        snprintf(json, sizeof json,
                 "{\"geometry\":[{\"triangles\":[0,1,0, 1,1,0, 1,1,1], \"uv\":[0,0,1,0,1,1],"
                 "\"alpha_texture\":\"%s\"%s}],\"effects\":[\"ao\"]}",
                 cases[i].tex, cases[i].extra);
        dp_load_opts o = {dir, 1, 0};
        dp_error e = h_scene_error(json, cases[i].confine ? &o : NULL);
        CHECK_MSG(e.code == cases[i].code && !strcmp(e.field, cases[i].field), "case %zu: %s %s: %s", i,
                  dp_status_name(e.code), e.field, e.message);
    }
    /* UVs: missing, the wrong length, not finite, or without a texture. */
    const char *uv_cases[] = {
        "\"alpha_texture\":\"%s\"",
        "\"alpha_texture\":\"%s\", \"uv\":[0,0,1,0,1]",
        "\"alpha_texture\":\"%s\", \"uv\":[0,0,1,0,1,\"x\"]",
        "\"uv\":[0,0,1,0,1,1], \"opacity\":%s1",
    };
    for (size_t i = 0; i < sizeof uv_cases / sizeof uv_cases[0]; i++) {
        char item[512], json[1024];
        snprintf(item, sizeof item, uv_cases[i], i == 3 ? "" : okpng);
        snprintf(json, sizeof json, "{\"geometry\":[{\"triangles\":[0,1,0, 1,1,0, 1,1,1], %s}],\"effects\":[\"ao\"]}",
                 item);
        dp_error e = h_scene_error(json, NULL);
        CHECK_MSG(e.code == DP_ERR_INVALID && !strcmp(e.field, "geometry[0].uv"), "uv case %zu: %s %s", i, e.field,
                  e.message);
    }
}

TEST(textured_scene_file_renders_identically_and_refuses_a_bad_texture_index)
{
    dp_scene *s = card_field(checker16(), NULL);
    unsigned char *buf;
    size_t len;
    dp_error err;
    CHECK(dp_scenefile_encode(s, "", &buf, &len, &err) == DP_OK);
    dp_scene *r = dp_scenefile_decode(buf, len, NULL, &err);
    CHECK_MSG(r, "%s", err.message);
    CHECK(r->bvh.wide.alpha && r->alpha.nmaps == 1 && r->alpha.textured == 800 && !r->bvh.all_opaque);
    CHECK(!memcmp(r->alpha.maps[0].sha256, s->alpha.maps[0].sha256, 32));
    for (int mode = 0; mode < 2; mode++) {
        dp_render_params p;
        dp_render_defaults(s, &p);
        p.mode = mode ? DP_MODE_ORDINARY : DP_MODE_PREFILTERED;
        p.width = p.height = 8;
        p.traverse.lambda = 0.02f;
        float *a = h_render(s, &p, NULL), *b = h_render(r, &p, NULL);
        CHECK(!memcmp(a, b, 64 * sizeof *a));
        free(a);
        free(b);
    }
    dp_scene_free(r);
    /* A record naming map 7 of 1, resealed: refused. */
    uint32_t nsec;
    memcpy(&nsec, buf + 20, 4);
    int found = 0;
    for (uint32_t i = 0; i < nsec; i++) {
        uint32_t tag;
        uint64_t off;
        memcpy(&tag, buf + 128 + 32 * i, 4); /* section records of 32 bytes: tag, size, offset, ... */
        memcpy(&off, buf + 128 + 32 * i + 8, 8);
        if (tag == 0x56555854u) { /* "TXUV" */
            uint32_t bad = 7;
            memcpy(buf + off + 24, &bad, 4); /* record 0's tex */
            found = 1;
        }
    }
    CHECK(found);
    CHECK(dp_scenefile_seal(buf, len) == 0);
    dp_error_clear(&err);
    CHECK(!dp_scenefile_decode(buf, len, NULL, &err) && err.code == DP_ERR_INVALID &&
          strstr(err.message, "alpha texture"));
    free(buf);
    dp_scene_free(s);
}

/* Base64 of n bytes into a malloc'ed string. */
static char *b64(const unsigned char *raw, size_t len)
{
    static const char tab[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    char *enc = malloc(4 * (len / 3 + 1) + 1);
    size_t n = 0;
    for (size_t i = 0; i < len; i += 3) {
        unsigned v = raw[i] << 16 | (i + 1 < len ? raw[i + 1] << 8 : 0) | (i + 2 < len ? raw[i + 2] : 0);
        enc[n++] = tab[v >> 18 & 63];
        enc[n++] = tab[v >> 12 & 63];
        enc[n++] = i + 1 < len ? tab[v >> 6 & 63] : '=';
        enc[n++] = i + 2 < len ? tab[v & 63] : '=';
    }
    enc[n] = 0;
    return enc;
}

/* A glTF 2.0 quad (x, z in [0, 1] at y = 1; glTF UV (x, 1 - z): the image's
 * top row at z = 1) whose material's baseColorTexture is the image at uri. */
static const char *gltf_card(const char *name, const char *uri, const char *material)
{
    /* positions (4 x vec3), texcoords (4 x vec2), indices (6 x u16), little-endian, in a data URI */
    static const float pos[12] = {0, 1, 0, 1, 1, 0, 1, 1, 1, 0, 1, 1};
    static const float uv[8] = {0, 1, 1, 1, 1, 0, 0, 0};
    static const uint16_t idx[6] = {0, 2, 1, 0, 3, 2};
    unsigned char raw[48 + 32 + 12];
    memcpy(raw, pos, 48);
    memcpy(raw + 48, uv, 32);
    memcpy(raw + 80, idx, 12);
    char *enc = b64(raw, sizeof raw);
    static char path[2][256];
    static int k;
    char *p = path[k++ & 1];
    snprintf(p, sizeof path[0], "%s/%s", tmpdir(), name);
    FILE *f = fopen(p, "w");
    if (!f)
        abort();
    fprintf(f,
            "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":[0]}],\"nodes\":[{\"mesh\":0}],"
            "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0,\"TEXCOORD_0\":1},\"indices\":2,"
            "\"material\":0}]}],"
            "\"materials\":[{\"pbrMetallicRoughness\":{\"baseColorTexture\":{\"index\":0}}%s}],"
            "\"textures\":[{\"source\":0}],\"images\":[{\"uri\":\"%s\"}],"
            "\"buffers\":[{\"byteLength\":92,\"uri\":\"data:application/octet-stream;base64,%s\"}],"
            "\"bufferViews\":[{\"buffer\":0,\"byteOffset\":0,\"byteLength\":48},"
            "{\"buffer\":0,\"byteOffset\":48,\"byteLength\":32},{\"buffer\":0,\"byteOffset\":80,\"byteLength\":12}],"
            "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\","
            "\"min\":[0,1,0],\"max\":[1,1,1]},{\"bufferView\":1,\"componentType\":5126,\"count\":4,\"type\":\"VEC2\"},"
            "{\"bufferView\":2,\"componentType\":5123,\"count\":6,\"type\":\"SCALAR\"}]}",
            material, uri, enc);
    fclose(f);
    free(enc);
    return p;
}

TEST(gltf_texture_top_row_is_at_texcoord_v_zero_in_files_and_data_uris)
{
    /* 1x2: the top row covered, the bottom one empty; glTF puts v = 0 at the top (z = 1 here). */
    const float a[2] = {1, 0};
    const char *png = png_alpha("rows.png", 1, 2, a);
    FILE *f = fopen(png, "rb");
    CHECK(f);
    unsigned char buf[4096];
    size_t n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    char *enc = b64(buf, n);
    char uri[8192];
    snprintf(uri, sizeof uri, "data:image/png;base64,%s", enc);
    free(enc);
    const char *uris[2] = {"rows.png", uri};
    for (int i = 0; i < 2; i++) {
        char json[1024];
        snprintf(json, sizeof json, "{\"geometry\":[{\"mesh\":\"%s\",\"opacity\":1}],\"effects\":[\"ao\"]}",
                 gltf_card("rows.gltf", uris[i], ",\"alphaMode\":\"MASK\""));
        dp_scene *s = h_scene(json);
        CHECK_MSG(s->alpha.nmaps == 1 && up(s, 0.5f, 0.75f, NULL) == 0.0f && up(s, 0.5f, 0.25f, NULL) == 1.0f,
                  "%s: %u maps, %g %g", i ? "data URI" : "file", s->alpha.nmaps, up(s, 0.5f, 0.75f, NULL),
                  up(s, 0.5f, 0.25f, NULL));
        dp_scene_free(s);
    }
}

TEST(gltf_base_color_alpha_is_read_with_its_alpha_mode_and_cutoff)
{
    /* 2x1: alpha 0.25 left (u < 0.5), 0.75 right. */
    const float a[2] = {0.25f, 0.75f};
    png_alpha("gl.png", 2, 1, a);
    struct {
        const char *material;
        float left, right; /* transmittance at u = 0.25, 0.75 through opacity 1 */
    } cases[] = {
        {",\"alphaMode\":\"MASK\",\"alphaCutoff\":0.5", 1.0f, 0.0f},
        {",\"alphaMode\":\"MASK\",\"alphaCutoff\":0.2", 0.0f, 0.0f},
        {",\"alphaMode\":\"BLEND\"", 1.0f - 64.0f / 255.0f, 1.0f - 191.0f / 255.0f},
        {"", 0.0f, 0.0f}, /* OPAQUE (the default): the alpha is ignored */
    };
    for (int i = 0; i < 4; i++) {
        char json[1024];
        snprintf(json, sizeof json, "{\"geometry\":[{\"mesh\":\"%s\",\"opacity\":1}],\"effects\":[\"ao\"]}",
                 gltf_card("card.gltf", "gl.png", cases[i].material));
        dp_scene *s = h_scene(json);
        float l = up(s, 0.25f, 0.5f, NULL), r = up(s, 0.75f, 0.5f, NULL);
        CHECK_MSG(l == cases[i].left && r == cases[i].right, "case %d: %g %g, expected %g %g (%u textured)", i, l, r,
                  cases[i].left, cases[i].right, s->alpha.textured);
        dp_scene_free(s);
    }
}

TEST(material_texture_leaving_the_scene_root_is_refused_naming_the_field)
{
    /* An OBJ whose material's map_d climbs out of the root; confined, the load fails naming alpha_texture. */
    char dir[256], path[320];
    snprintf(dir, sizeof dir, "%s/root", tmpdir());
    CHECK(mkdir(dir, 0700) == 0);
    const char *files[2][2] = {
        {"card.obj", "mtllib card.mtl\nv 0 1 0\nv 1 1 0\nv 1 1 1\nvt 0 0\nvt 1 0\nvt 1 1\nusemtl leaf\nf 1/1 2/2 3/3\n"},
        {"card.mtl", "newmtl leaf\nmap_d ../checker.png\n"}};
    png_alpha("checker.png", 2, 2, CHECKER2); /* beside the root, not in it */
    for (int i = 0; i < 2; i++) {
        snprintf(path, sizeof path, "%s/%s", dir, files[i][0]);
        FILE *f = fopen(path, "w");
        CHECK(f && fputs(files[i][1], f) >= 0 && fclose(f) == 0);
    }
    dp_load_opts o = {dir, 1, 0};
    dp_error e = h_scene_error("{\"geometry\":[{\"mesh\":\"card.obj\"}],\"effects\":[\"ao\"]}", &o);
    CHECK_MSG(e.code == DP_ERR_INVALID && !strcmp(e.field, "geometry[0].alpha_texture"), "%s %s: %s",
              dp_status_name(e.code), e.field, e.message);
    /* The same texture inside the root loads, and the card reads it. */
    snprintf(path, sizeof path, "%s/card.mtl", dir);
    FILE *f = fopen(path, "w");
    CHECK(f && fputs("newmtl leaf\nmap_d checker.png\n", f) >= 0 && fclose(f) == 0);
    snprintf(path, sizeof path, "%s/checker.png", dir);
    char from[320];
    snprintf(from, sizeof from, "%s/checker.png", tmpdir());
    CHECK(rename(from, path) == 0);
    e = h_scene_error("{\"geometry\":[{\"mesh\":\"card.obj\"}],\"effects\":[\"ao\"]}", &o);
    CHECK_MSG(e.code == DP_OK, "%s: %s", e.field, e.message);
}
