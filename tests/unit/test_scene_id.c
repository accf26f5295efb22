/* test_scene_id.c - server/scene_id.c alone: scene ids stay what they are,
 * so caches, peers and clients keep finding scenes under the ids they know.
 * Pinned from the build before hashing moved to libcrypto (the same ids), and
 * again when ids began to cover a mesh's material textures (id scheme 2, a
 * deliberate change). */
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
    CHECK_MSG(!strcmp(id, "e4b7b990c028b6a02676a031e5d6697a814c920381e085391348de5b4a77f84b"), "%s", id);
    /* the built-in default scene, as dappled serve lists it */
    cJSON *root = cJSON_Parse(dp_default_scene_json);
    CHECK(root);
    CHECK(srv_scene_id(root, ".", 1, id) == 0);
    cJSON_Delete(root);
    CHECK_MSG(!strcmp(id, "717d731a58142dea6c37c91b88656c3cfa40ce7ad0af63396169f9de05b09e3b"), "%s", id);
}
