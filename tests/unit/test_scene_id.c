/* test_scene_id.c - server/scene_id.c alone: scene ids stay what they were
 * before hashing moved to libcrypto (pinned from the build before the change),
 * so caches, peers and clients keep finding scenes under the ids they know. */
#include <stdlib.h>
#include <string.h>

#include "../../server/srv.h"
#include "core/scene/default_scene.h"
#include "core/util/fileio.h"
#include "helpers.h"
#include "test.h"

/* The id of the scene file at rel (under tests/data), mesh paths confined to tests/data. */
static void id_of(const char *rel, char id[65])
{
    char *txt;
    size_t len;
    dp_error err;
    CHECK_MSG(dp_read_file(h_data(rel), 1 << 20, "file", &txt, &len, &err) == DP_OK, "%s", err.message);
    cJSON *root = cJSON_Parse(txt);
    CHECK(root);
    char dir[4096];
    snprintf(dir, sizeof dir, "%s", h_data("."));
    CHECK(srv_scene_id(root, dir, 1, id) == 0);
    cJSON_Delete(root);
    free(txt);
}

TEST(scene_ids_are_unchanged_by_the_hash_library)
{
    char id[65];
    /* a mesh scene: the id covers the description and the mesh file's bytes */
    id_of("bunny.json", id);
    CHECK_MSG(!strcmp(id, "f1c587ed0fcac2e468d78fbf92804d567c0f554e7e8a500dc7e3fe051897e2dc"), "%s", id);
    /* the built-in default scene, as dappled serve lists it */
    cJSON *root = cJSON_Parse(dp_default_scene_json);
    CHECK(root);
    CHECK(srv_scene_id(root, ".", 1, id) == 0);
    cJSON_Delete(root);
    CHECK_MSG(!strcmp(id, "0369481bc417c384d964af3d04225f99db99a7d509fe37c51a5df288d8b2a7c4"), "%s", id);
}
