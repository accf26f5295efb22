/* test_scene.c - the scene loader: every error path names its field; degenerate
 * triangles are dropped and counted; transforms and procedural generators. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "helpers.h"
#include "test.h"

#define EXPECT_ERROR(json, code_, field_)                                                              \
    do {                                                                                              \
        dp_error e_ = h_scene_error(json, NULL);                                                      \
        CHECK_MSG(e_.code == (code_), "%s: expected code %d, got %d (%s)", json, code_, e_.code, e_.message); \
        CHECK_MSG(strcmp(e_.field, field_) == 0, "%s: expected field '%s', got '%s' (%s)", json, field_,    \
                  e_.field, e_.message);                                                              \
    } while (0)

#define QUAD "{\"triangles\":[0,0,0, 1,0,0, 0,1,0]}"

TEST(loader_rejects_bad_scenes_naming_the_field)
{
    EXPECT_ERROR("{\"geometry\":[" QUAD "", DP_ERR_INVALID, "");
    EXPECT_ERROR("[1,2]", DP_ERR_INVALID, "");
    EXPECT_ERROR("{}", DP_ERR_INVALID, "geometry");
    EXPECT_ERROR("{\"geometry\":[]}", DP_ERR_INVALID, "geometry");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"colour\":1}", DP_ERR_INVALID, "colour");
    EXPECT_ERROR("{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,1e999]}]}", DP_ERR_INVALID,
                 "geometry[0].triangles");
    EXPECT_ERROR("{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1]}]}", DP_ERR_INVALID, "geometry[0].triangles");
    EXPECT_ERROR("{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,\"x\"]}]}", DP_ERR_INVALID,
                 "geometry[0].triangles");
    EXPECT_ERROR("{\"geometry\":[" QUAD ",{\"triangles\":[0,0,0, 1,0,0, 0,1,0],\"opacity\":1.5}]}",
                 DP_ERR_INVALID, "geometry[1].opacity");
    EXPECT_ERROR("{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,0],\"opacity\":-0.1}]}", DP_ERR_INVALID,
                 "geometry[0].opacity");
    EXPECT_ERROR("{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,0],\"opacity\":\"0.5\"}]}", DP_ERR_INVALID,
                 "geometry[0].opacity");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"forest\"}]}", DP_ERR_INVALID, "geometry[0].procedural");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"tree\",\"leafs\":10}]}", DP_ERR_INVALID, "geometry[0].leafs");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"hair\",\"profile\":\"cylinder\"}]}", DP_ERR_INVALID,
                 "geometry[0].profile");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"hair\",\"profile\":\"tube\",\"sides\":2}]}", DP_ERR_INVALID,
                 "geometry[0].sides");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":0}]}", DP_ERR_INVALID, "geometry[0].leaves");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":2.5}]}", DP_ERR_INVALID, "geometry[0].leaves");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"grass\",\"blades\":1e12}]}", DP_ERR_INVALID,
                 "geometry[0].blades");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"hair\",\"width\":-1}]}", DP_ERR_INVALID, "geometry[0].width");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":2}]}", DP_ERR_INVALID,
                 "geometry[0].resolution");
    EXPECT_ERROR("{\"geometry\":[{\"procedural\":\"ground\",\"size\":1e999}]}", DP_ERR_INVALID, "geometry[0].size");
    EXPECT_ERROR("{\"geometry\":[{\"mesh\":\"a.obj\",\"procedural\":\"tree\"}]}", DP_ERR_INVALID, "geometry[0]");
    EXPECT_ERROR("{\"geometry\":[{\"opacity\":1}]}", DP_ERR_INVALID, "geometry[0]");
    EXPECT_ERROR("{\"geometry\":[7]}", DP_ERR_INVALID, "geometry[0]");
    EXPECT_ERROR("{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,0],\"transform\":{\"scale\":0}}]}",
                 DP_ERR_INVALID, "geometry[0].transform.scale");
    EXPECT_ERROR("{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,0],\"transform\":{\"translate\":[1,2]}}]}",
                 DP_ERR_INVALID, "geometry[0].transform.translate");
    EXPECT_ERROR("{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,0],\"transform\":{\"shear\":1}}]}",
                 DP_ERR_INVALID, "geometry[0].transform.shear");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"lights\":[{\"type\":\"laser\"}]}", DP_ERR_INVALID, "lights[0].type");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"lights\":[{\"type\":\"rect\",\"corner\":[0,1,0],\"u\":[1,0,0],"
                 "\"v\":[2,0,0]}]}",
                 DP_ERR_INVALID, "lights[0].u");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"lights\":[{\"type\":\"sphere\",\"center\":[0,1,0],\"radius\":0}]}",
                 DP_ERR_INVALID, "lights[0].radius");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"lights\":[{\"type\":\"point\",\"position\":[0,1e999,0]}]}",
                 DP_ERR_INVALID, "lights[0].position");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"lights\":[{\"type\":\"distant\",\"direction\":[0,0,0]}]}",
                 DP_ERR_INVALID, "lights[0].direction");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"camera\":{\"fov_deg\":180}}", DP_ERR_INVALID, "camera.fov_deg");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"camera\":{\"eye\":[0,0,0],\"look_at\":[0,0,0]}}", DP_ERR_INVALID,
                 "camera.look_at");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"camera\":{\"eye\":[0,0,5],\"look_at\":[0,0,0],\"up\":[0,0,1]}}",
                 DP_ERR_INVALID, "camera.up");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"effects\":[\"caustics\"]}", DP_ERR_INVALID, "effects");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"effects\":[\"ao\",\"ao\"]}", DP_ERR_INVALID, "effects");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"effects\":[\"shadow\"]}", DP_ERR_UNPROCESSABLE, "lights");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"ao\":{\"distance\":0}}", DP_ERR_INVALID, "ao.distance");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"prefilter\":{\"basis\":\"wavelet\"}}", DP_ERR_INVALID,
                 "prefilter.basis");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"prefilter\":{\"classify\":\"maybe\"}}", DP_ERR_INVALID,
                 "prefilter.classify");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"prefilter\":{\"transmittance\":\"linear\"}}", DP_ERR_INVALID,
                 "prefilter.transmittance");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"prefilter\":{\"transmittance\":1}}", DP_ERR_INVALID,
                 "prefilter.transmittance");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"prefilter\":{\"stop_levels\":\"deep\"}}", DP_ERR_INVALID,
                 "prefilter.stop_levels");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"prefilter\":{\"stop_levels\":2}}", DP_ERR_INVALID,
                 "prefilter.stop_levels");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"prefilter\":{\"near\":-1}}", DP_ERR_INVALID, "prefilter.near");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"prefilter\":{\"near\":17}}", DP_ERR_INVALID, "prefilter.near");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"prefilter\":{\"near\":\"far\"}}", DP_ERR_INVALID, "prefilter.near");
    EXPECT_ERROR("{\"geometry\":[" QUAD "],\"name\":\"a b\"}", DP_ERR_INVALID, "name");
}

TEST(degenerate_triangles_are_dropped_and_counted)
{
    dp_error err;
    const char *json = "{\"geometry\":[{\"triangles\":[0,0,0, 1,0,0, 0,1,0,  0,0,0, 0,0,0, 1,1,1,"
                       "  0,0,0, 1,1,1, 2,2,2,  5,5,5, 6,5,5, 5,6,5]}],\"effects\":[\"ao\"]}";
    dp_scene *s = dp_scene_parse(json, strlen(json), NULL, &err);
    CHECK(s);
    CHECK(s->geom.count == 2);
    CHECK(s->geom.degenerate == 2);
    dp_scene_free(s);
    /* Only degenerate triangles: a clear error, not an empty scene. */
    EXPECT_ERROR("{\"geometry\":[{\"triangles\":[0,0,0, 0,0,0, 1,1,1]}]}", DP_ERR_UNPROCESSABLE, "geometry");
}

TEST(transform_is_scale_rotate_translate)
{
    dp_scene *s = h_scene_loaded("{\"geometry\":[{\"triangles\":[1,0,0, 0,1,0, 0,0,1],"
                          "\"transform\":{\"scale\":2,\"rotate_deg\":[0,90,0],\"translate\":[10,0,0]}}],"
                          "\"effects\":[\"ao\"]}");
    const dp_tri *t = &s->geom.tris[0];
    /* (1,0,0) scaled to (2,0,0), rotated 90 degrees about y to (0,0,-2), moved to (10,0,-2). */
    CHECK_NEAR(t->v[0].x, 10, 1e-5);
    CHECK_NEAR(t->v[0].y, 0, 1e-5);
    CHECK_NEAR(t->v[0].z, -2, 1e-5);
    CHECK_NEAR(t->v[1].y, 2, 1e-5);
    CHECK_NEAR(t->v[2].x, 12, 1e-5);
    dp_scene_free(s);
}

TEST(procedural_generators_are_deterministic_and_sized)
{
    const char *json = "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":1000,\"seed\":9,\"branches\":0}],"
                       "\"effects\":[\"ao\"]}";
    dp_scene *a = h_scene_loaded(json), *b = h_scene_loaded(json);
    CHECK(a->geom.count == b->geom.count);
    CHECK(memcmp(a->geom.tris, b->geom.tris, a->geom.count * sizeof(dp_tri)) == 0);
    /* Trunk: 8 sides x 2 triangles; then 2 triangles per leaf. */
    CHECK(a->geom.count == 16 + 2 * 1000);
    dp_scene *c = h_scene_loaded("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":1000,\"seed\":10,\"branches\":0}],"
                          "\"effects\":[\"ao\"]}");
    CHECK(memcmp(a->geom.tris, c->geom.tris, a->geom.count * sizeof(dp_tri)) != 0);
    /* Leaves have the item's opacity, wood is opaque. */
    CHECK(a->geom.tris[0].alpha == 1.0f);
    CHECK(a->geom.tris[a->geom.count - 1].alpha == 0.85f);
    dp_scene *g = h_scene_loaded("{\"geometry\":[{\"procedural\":\"grass\",\"blades\":100,\"segments\":3},"
                          "{\"procedural\":\"hair\",\"strands\":50,\"segments\":4},"
                          "{\"procedural\":\"blob\",\"resolution\":10}],\"effects\":[\"ao\"]}");
    /* grass: 2 quads + tip per blade; hair: one quad per segment; blob: 2*10*20 - 2*20 poles. */
    CHECK(g->geom.count == 100 * 5 + 50 * 4 * 2 + (2 * 10 * 20 - 2 * 20));
    CHECK(g->geom.degenerate == 0);
    dp_scene_free(a);
    dp_scene_free(b);
    dp_scene_free(c);
    dp_scene_free(g);
}

TEST(blob_is_closed_every_edge_shared_twice)
{
    dp_scene *s = h_scene_loaded("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":12}],\"effects\":[\"ao\"]}");
    /* Count each undirected edge (by exact vertex coordinates): a closed manifold has each exactly twice. */
    uint32_t n = s->geom.count;
    int bad = 0;
    for (uint32_t i = 0; i < n && !bad; i++)
        for (int e = 0; e < 3; e++) {
            dp_vec3 a = s->geom.tris[i].v[e], b = s->geom.tris[i].v[(e + 1) % 3];
            int uses = 0;
            for (uint32_t j = 0; j < n; j++)
                for (int f = 0; f < 3; f++) {
                    dp_vec3 c = s->geom.tris[j].v[f], d = s->geom.tris[j].v[(f + 1) % 3];
                    if ((!memcmp(&a, &c, sizeof a) && !memcmp(&b, &d, sizeof b)) ||
                        (!memcmp(&a, &d, sizeof a) && !memcmp(&b, &c, sizeof b)))
                        uses++;
                }
            bad |= uses != 2;
        }
    CHECK(!bad);
    dp_scene_free(s);
}

TEST(mesh_paths_resolve_and_confinement_refuses_escapes)
{
    char dir[] = "/tmp/dapple-root-XXXXXX";
    CHECK(mkdtemp(dir));
    char path[512];
    snprintf(path, sizeof path, "%s/quad.obj", dir);
    FILE *f = fopen(path, "w");
    CHECK(f);
    fprintf(f, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n");
    fclose(f);
    char link[512];
    snprintf(link, sizeof link, "%s/escape.obj", dir);
    CHECK(symlink("/etc/hostname", link) == 0);
    dp_load_opts o = {dir, 1, 0};
    const char *ok = "{\"geometry\":[{\"mesh\":\"quad.obj\",\"opacity\":0.5}],\"effects\":[\"ao\"]}";
    dp_error err;
    dp_scene *s = dp_scene_parse(ok, strlen(ok), &o, &err);
    CHECK_MSG(s, "%s", err.message);
    CHECK(s->geom.count == 2 && s->geom.tris[0].alpha == 0.5f);
    dp_scene_free(s);
    const char *bad[] = {"/etc/passwd", "../x.obj", "a/../../x.obj", "escape.obj", "missing.obj", ""};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        char json[512];
        snprintf(json, sizeof json, "{\"geometry\":[{\"mesh\":\"%s\"}],\"effects\":[\"ao\"]}", bad[i]);
        dp_error e = h_scene_error(json, &o);
        CHECK_MSG(e.code == DP_ERR_INVALID && !strcmp(e.field, "geometry[0].mesh"), "%s: code %d field %s: %s",
                  bad[i], e.code, e.field, e.message);
    }
    /* Without confinement (the CLI), an unreadable file is an I/O error naming the field. */
    dp_load_opts open_opts = {dir, 0, 0};
    dp_error e = h_scene_error("{\"geometry\":[{\"mesh\":\"missing.obj\"}],\"effects\":[\"ao\"]}", &open_opts);
    CHECK(e.code == DP_ERR_IO && !strcmp(e.field, "geometry[0].mesh"));
    /* A corrupted mesh file is an input error naming the field. */
    snprintf(path, sizeof path, "%s/junk.ply", dir);
    f = fopen(path, "w");
    CHECK(f);
    fprintf(f, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1 2\n");
    fclose(f);
    e = h_scene_error("{\"geometry\":[{\"mesh\":\"junk.ply\"}],\"effects\":[\"ao\"]}", &o);
    CHECK_MSG(e.code == DP_ERR_INVALID && !strcmp(e.field, "geometry[0].mesh"), "%d %s", e.code, e.message);
    unlink(path);
    unlink(link);
    snprintf(path, sizeof path, "%s/quad.obj", dir);
    unlink(path);
    rmdir(dir);
}

TEST(mesh_formats_obj_ply_gltf_load_with_node_transforms)
{
    const char *obj = h_tmpfile(".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    const char *ply = h_tmpfile(".ply", "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                                        "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                                        "end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n");
    /* glTF 2.0 with an embedded buffer: one triangle (0,0,0) (1,0,0) (0,1,0) under a node moved by (5,0,0). */
    const char *gltf = h_tmpfile(
        ".gltf",
        "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":[0]}],"
        "\"nodes\":[{\"mesh\":0,\"translation\":[5,0,0]}],"
        "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
        "\"buffers\":[{\"byteLength\":36,\"uri\":\"data:application/octet-stream;base64,"
        "AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA\"}],"
        "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}],"
        "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\","
        "\"min\":[0,0,0],\"max\":[1,1,0]}]}");
    const char *files[] = {obj, ply, gltf};
    const uint32_t expect[] = {1, 2, 1};
    for (int i = 0; i < 3; i++) {
        char json[512];
        snprintf(json, sizeof json, "{\"geometry\":[{\"mesh\":\"%s\"}],\"effects\":[\"ao\"]}", files[i]);
        dp_error err;
        dp_scene *s = dp_scene_parse(json, strlen(json), NULL, &err);
        CHECK_MSG(s, "%s: %s", files[i], err.message);
        CHECK_MSG(s->geom.count == expect[i], "%s: %u triangles", files[i], s->geom.count);
        if (i == 2)
            CHECK_NEAR(s->bmin.x, 5.0, 1e-6);
        dp_scene_free(s);
        unlink(files[i]);
    }
}

TEST(real_models_load_with_expected_triangle_counts)
{
    struct {
        const char *file;
        uint32_t tris;
    } models[] = {{"models/stanford-bunny/stanford-bunny.obj", 69451}, {"models/scopia-bush/bush.obj", 40292}};
    for (int i = 0; i < 2; i++) {
        dp_error err;
        char json[1024];
        snprintf(json, sizeof json, "{\"geometry\":[{\"mesh\":\"%s\"}],\"effects\":[\"ao\"]}", h_data(models[i].file));
        dp_scene *s = dp_scene_parse(json, strlen(json), NULL, &err);
        CHECK_MSG(s, "%s: %s", models[i].file, err.message);
        CHECK(s->geom.count == models[i].tris);
        dp_scene_free(s);
    }
}
