/* scene_id.c - content-hash scene ids: SHA-256 over the id version, the
 * canonical scene description and the bytes of every mesh file and
 * alpha_texture it names (not yet the files a mesh names itself: its .mtl,
 * glTF buffers and material textures). Two
 * posts of the same scene (whatever their formatting or key order) get the same
 * id; editing a mesh file on disk gives a new one. */
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/dapple.h"
#include "srv.h"

/* SHA-256 of the bytes of the open regular file fd as hex; fd is closed.
 * Returns 0, or -1 (then nothing is written). */
static int hash_fd(int fd, char hex[DP_SHA256_HEX])
{
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        close(fd);
        return -1;
    }
    dp_sha256 c;
    dp_sha256_init(&c);
    static __thread unsigned char buf[1 << 16];
    ssize_t r;
    while ((r = read(fd, buf, sizeof buf)) > 0)
        dp_sha256_update(&c, buf, (size_t)r);
    close(fd);
    if (r < 0)
        return -1;
    unsigned char d[DP_SHA256_BYTES];
    dp_sha256_final(&c, d);
    dp_hex_encode(d, sizeof d, hex);
    return 0;
}

/* Opens a mesh as the loader does (confined: beneath base_dir, regular files
 * only, never blocking). Returns a descriptor or -1. */
static int open_mesh(const char *rel, const char *base_dir, int confine)
{
    int fd = -1;
    if (confine)
        return dp_path_open_beneath(base_dir, rel, "mesh", &fd, NULL) == DP_OK ? fd : -1;
    char full[PATH_MAX];
    if (dp_path_resolve(rel, base_dir, 0, "mesh", full, sizeof full, NULL) != DP_OK)
        return -1;
    return open(full, O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
}

int srv_scene_id(const cJSON *root, const char *base_dir, int confine, char out[65])
{
    size_t clen;
    char *canon = api_canonical_json(root, &clen);
    if (!canon)
        return -1;
    dp_sha256 c;
    dp_sha256_init(&c);
    dp_sha256_update(&c, SRV_SCENE_ID_VERSION "\n", sizeof SRV_SCENE_ID_VERSION);
    dp_sha256_update(&c, canon, clen);
    free(canon);
    const cJSON *geo = cJSON_GetObjectItemCaseSensitive(root, "geometry");
    int i = 0;
    for (const cJSON *it = cJSON_IsArray(geo) ? geo->child : NULL; it; it = it->next, i++) {
        static const char *const files[] = {"mesh", "alpha_texture"}; /* files whose bytes the scene holds */
        for (int k = 0; k < 2; k++) {
            const cJSON *f = cJSON_GetObjectItemCaseSensitive(it, files[k]);
            if (!cJSON_IsString(f))
                continue;
            char hex[DP_SHA256_HEX], line[128];
            /* An unreadable or refused path hashes as such: the loader will reject the scene anyway. */
            int fd = open_mesh(f->valuestring, base_dir, confine);
            if (fd < 0 || hash_fd(fd, hex))
                snprintf(hex, sizeof hex, "unresolved");
            int n = snprintf(line, sizeof line, "\n%s[%d]=%s", files[k], i, hex);
            dp_sha256_update(&c, line, (size_t)n);
        }
    }
    unsigned char d[DP_SHA256_BYTES];
    dp_sha256_final(&c, d);
    dp_hex_encode(d, sizeof d, out);
    return 0;
}
