/* test_bvh_image.c - BVH invariants and thread-count independence; image
 * files round-trip with their metadata; the dappled CLI end to end. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "core/io/image.h"
#include "helpers.h"
#include "test.h"

static int box_contains(const bvh_node *n, dp_vec3 p)
{
    return p.x >= n->bmin[0] && p.y >= n->bmin[1] && p.z >= n->bmin[2] && p.x <= n->bmax[0] && p.y <= n->bmax[1] &&
           p.z <= n->bmax[2];
}

TEST(bvh_covers_every_triangle_once_and_boxes_nest)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":40000},"
                          "{\"procedural\":\"grass\",\"blades\":5000}],\"effects\":[\"ao\"]}");
    CHECK(bvh_restore_triangles(&s->bvh, NULL) == DP_OK);
    const dp_bvh *b = &s->bvh;
    CHECK(b->ntris == s->geom.count);
    unsigned char *seen = calloc(b->ntris, 1);
    uint32_t stack[256], sp = 0, leaves_tris = 0;
    stack[sp++] = 0;
    while (sp) {
        const bvh_node *n = &b->nodes[stack[--sp]];
        if (bvh_is_leaf(n)) {
            CHECK(n->first + n->count <= b->ntris);
            for (uint32_t i = n->first; i < n->first + n->count; i++) {
                CHECK(!seen[i]);
                seen[i] = 1;
                leaves_tris++;
                for (int k = 0; k < 3; k++)
                    CHECK(box_contains(n, b->tris[i].v[k]));
            }
        } else {
            CHECK(n->first + 1 < b->nnodes);
            for (int c = 0; c < 2; c++) {
                const bvh_node *ch = &b->nodes[n->first + c];
                for (int k = 0; k < 3; k++)
                    CHECK(ch->bmin[k] >= n->bmin[k] && ch->bmax[k] <= n->bmax[k]);
                stack[sp++] = n->first + c;
            }
        }
        CHECK(sp < 250);
    }
    CHECK(leaves_tris == b->ntris);
    CHECK(b->depth <= BVH_MAX_DEPTH);
    free(seen);
    /* The same tree, byte for byte, with 1 thread and with 3: over 65536
     * triangles the top levels are binned in chunks on several threads. */
    CHECK(b->ntris > 65536);
    dp_bvh one, three;
    dp_error err;
    CHECK(bvh_build(&one, b->tris, b->ntris, 1, &err) == DP_OK);
    CHECK(bvh_build(&three, b->tris, b->ntris, 3, &err) == DP_OK);
    CHECK(one.nnodes == three.nnodes);
    CHECK(memcmp(one.nodes, three.nodes, one.nnodes * sizeof(bvh_node)) == 0);
    CHECK(memcmp(one.tris, three.tris, one.ntris * sizeof(dp_tri)) == 0);
    CHECK(one.wide.nnodes == three.wide.nnodes && one.wide.nblocks == three.wide.nblocks);
    CHECK(memcmp(one.wide.nodes, three.wide.nodes, one.wide.nnodes * sizeof(bvhw_node)) == 0);
    CHECK(memcmp(one.wide.blocks, three.wide.blocks, one.wide.nblocks * sizeof(tri4_block)) == 0);
    bvh_free(&one);
    bvh_free(&three);
    dp_scene_free(s);
}

TEST(images_round_trip_with_metadata)
{
    float px[6 * 4];
    for (int i = 0; i < 24; i++)
        px[i] = (float)i / 23.0f;
    dp_kv meta[] = {{"dapple:stats", "{\"camera_rays\":24}"}};
    const dp_image_format fmts[] = {DP_IMG_PNG, DP_IMG_EXR, DP_IMG_TIFF, DP_IMG_PFM};
    const char *ext[] = {".png", ".exr", ".tiff", ".pfm"};
    for (int f = 0; f < 4; f++) {
        char path[128];
        snprintf(path, sizeof path, "/tmp/dapple-img-%d%s", (int)getpid(), ext[f]);
        dp_error err;
        CHECK(dp_image_format_from_path(path) == fmts[f]);
        CHECK(dp_image_write(path, fmts[f], 6, 4, 1, px, meta, 1, &err) == DP_OK);
        int w, h, c;
        float *back;
        CHECK(dp_image_read(path, &w, &h, &c, &back, &err) == DP_OK);
        CHECK(w == 6 && h == 4 && c == 1);
        for (int i = 0; i < 24; i++)
            CHECK_NEAR(back[i], px[i], fmts[f] == DP_IMG_PNG ? 0.004 : 0.0);
        free(back);
        if (fmts[f] == DP_IMG_PNG || fmts[f] == DP_IMG_EXR) {
            char buf[256];
            CHECK(dp_image_read_meta(path, "dapple:stats", buf, sizeof buf, &err) == DP_OK);
            CHECK(strcmp(buf, meta[0].value) == 0);
        }
        /* Encoding in memory gives the same bytes as the file. */
        unsigned char *mem;
        size_t len;
        CHECK(dp_image_encode(fmts[f], 6, 4, 1, px, meta, 1, &mem, &len, &err) == DP_OK);
        FILE *fp = fopen(path, "rb");
        unsigned char *file = malloc(len + 1);
        size_t got = fread(file, 1, len + 1, fp);
        fclose(fp);
        CHECK(got == len && memcmp(file, mem, len) == 0);
        free(file);
        free(mem);
        unlink(path);
    }
    dp_error err;
    CHECK(dp_image_write("/nonexistent-dir/x.png", DP_IMG_PNG, 6, 4, 1, px, NULL, 0, &err) == DP_ERR_IO);
}

/* Whether this process has a library whose path contains `name` mapped (/proc/self/maps). */
static int mapped(const char *name)
{
    FILE *f = fopen("/proc/self/maps", "r");
    char line[1024];
    int found = 0;
    while (f && !found && fgets(line, sizeof line, f))
        found = strstr(line, name) != NULL;
    if (f)
        fclose(f);
    return found;
}

/* PFM is written without the OpenImageIO module, which is loaded only by the
 * first image that needs it; without the module every other image call fails
 * with DP_ERR_IO naming why, and nothing else is lost. (A fresh process: the
 * runner loads the module before it forks the other tests.) */
TEST_FRESH(only_images_that_need_it_load_the_openimageio_module)
{
    CHECK(!mapped("libOpenImageIO"));
    CHECK(setenv("DAPPLE_IMAGE_MODULE", "/nonexistent-dir/libdapple_oiio.so", 1) == 0);
    float px[3 * 2] = {0.0f, 0.25f, 0.5f, 0.75f, 1.0f, 2.0f};
    unsigned char *mem;
    size_t len;
    dp_error err;
    CHECK(dp_image_encode(DP_IMG_PFM, 3, 2, 1, px, NULL, 0, &mem, &len, &err) == DP_OK);
    /* header, then the rows bottom to top */
    const char *hdr = "Pf\n3 2\n-1.0\n";
    CHECK(len == strlen(hdr) + sizeof px && memcmp(mem, hdr, strlen(hdr)) == 0);
    CHECK(memcmp(mem + strlen(hdr), px + 3, 3 * sizeof(float)) == 0 && memcmp(mem + strlen(hdr) + 12, px, 12) == 0);
    free(mem);
    CHECK(dp_image_encode(DP_IMG_PNG, 3, 2, 1, px, NULL, 0, &mem, &len, &err) == DP_ERR_IO);
    CHECK(mem == NULL && len == 0 && strcmp(err.field, "output") == 0);
    CHECK_MSG(strstr(err.message, "OpenImageIO") && strstr(err.message, "/nonexistent-dir/libdapple_oiio.so"),
              "message: %s", err.message);
    float *back = (float *)1;
    int w, h, c;
    CHECK(dp_image_read("/tmp/x.png", &w, &h, &c, &back, &err) == DP_ERR_IO && back == NULL);
    CHECK(strcmp(err.field, "input") == 0);
    float *values = (float *)1;
    CHECK(dp_image_decode_channel("x", 1, "a.png", -1, 1, 64, 4096, &w, &h, &values, "geometry[0].alpha_texture",
                                  &err) == DP_ERR_IO);
    CHECK(values == NULL && strcmp(err.field, "geometry[0].alpha_texture") == 0);
    /* a bad image is still refused before the module is asked */
    CHECK(dp_image_encode(DP_IMG_PNG, 0, 2, 1, px, NULL, 0, &mem, &len, &err) == DP_ERR_INVALID);
    CHECK(!mapped("libOpenImageIO"));
}

/* Found beside the running binary (as the build puts it), the module is
 * loaded by the first PNG and stays. */
TEST_FRESH(the_openimageio_module_beside_the_binary_is_loaded_by_the_first_png)
{
    CHECK(unsetenv("DAPPLE_IMAGE_MODULE") == 0);
    CHECK(!mapped("libOpenImageIO"));
    float px[4] = {0.0f, 0.5f, 1.0f, 0.25f};
    unsigned char *mem;
    size_t len;
    dp_error err;
    CHECK(dp_image_encode(DP_IMG_PNG, 2, 2, 1, px, NULL, 0, &mem, &len, &err) == DP_OK);
    CHECK(len > 8 && memcmp(mem, "\x89PNG", 4) == 0);
    free(mem);
    CHECK(mapped("libdapple_oiio.so") && mapped("libOpenImageIO"));
}

/* Runs a shell command, capturing stdout+stderr into out; returns the exit status. */
static int run(const char *cmd, char *out, size_t n)
{
    FILE *p = popen(cmd, "r");
    if (!p)
        return -1;
    size_t len = fread(out, 1, n - 1, p);
    out[len] = '\0';
    int st = pclose(p);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

TEST(cli_render_writes_image_and_prints_stats_line)
{
    const char *bin = getenv("DAPPLED");
    CHECK_MSG(bin, "DAPPLED is not set");
    const char *scene = h_tmpfile(".json", "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":2000},"
                                           "{\"procedural\":\"ground\"}],"
                                           "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,8,-1],\"u\":[2,0,0],"
                                           "\"v\":[0,0,2]}],\"effects\":[\"shadow\",\"ao\"],"
                                           "\"camera\":{\"eye\":[0,10,0],\"look_at\":[0,0,0],\"up\":[0,0,-1]}}");
    char cmd[2048], out[8192];
    char img[128];
    snprintf(img, sizeof img, "/tmp/dapple-cli-%d.exr", (int)getpid());
    snprintf(cmd, sizeof cmd, "%s render %s -o %s --width 40 --height 30 --spp 2 --rays 4 --threads 2 2>&1", bin,
             scene, img);
    CHECK_MSG(run(cmd, out, sizeof out) == 0, "%s", out);
    const char *keys[] = {"\"render_seconds\":", "\"camera_rays\":2400,", "\"occlusion_rays\":9600,",
                          "\"rays_per_second\":", "\"node_visits\":", "\"triangle_tests\":"};
    for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++)
        CHECK_MSG(strstr(out, keys[i]), "missing %s in %s", keys[i], out);
    int w, h, c;
    float *px;
    dp_error err;
    CHECK(dp_image_read(img, &w, &h, &c, &px, &err) == DP_OK);
    CHECK(w == 40 && h == 30);
    free(px);
    char meta[2048];
    CHECK(dp_image_read_meta(img, "dapple:settings", meta, sizeof meta, &err) == DP_OK);
    CHECK(strstr(meta, "\"rays\":4"));
    unlink(img);
    /* --lambda auto: the stats line says which lambda the calibration chose */
    snprintf(cmd, sizeof cmd, "%s render %s -o %s --width 40 --height 30 --spp 2 --rays 4 --threads 2 --lambda auto 2>&1",
             bin, scene, img);
    CHECK_MSG(run(cmd, out, sizeof out) == 0, "%s", out);
    const char *lam = strstr(out, "\"lambda\":");
    CHECK_MSG(lam && (atof(lam + 9) == 1.0 || atof(lam + 9) == 0.7 || atof(lam + 9) == 0.5), "%s", out);
    unlink(img);
    /* Bad input: a clear message naming the field, non-zero exit, no file. */
    const char *bad[][2] = {{"--width 0", "width"},        {"--spp 5000", "spp"},      {"--mode fast", "mode"},
                            {"--effect fog", "effect"},    {"--tile 30,0,20,10", "tile"}, {"--bogus 1", "--bogus"},
                            {"--camera-fov 200", "camera.fov_deg"}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        snprintf(cmd, sizeof cmd, "%s render %s -o %s --width 40 --height 30 %s 2>&1", bin, scene, img, bad[i][0]);
        int rc = run(cmd, out, sizeof out);
        CHECK_MSG(rc == 2 && strstr(out, bad[i][1]), "%s: rc %d: %s", bad[i][0], rc, out);
        CHECK(access(img, F_OK) != 0);
    }
    unlink(scene);
}
