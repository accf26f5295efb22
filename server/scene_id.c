/* scene_id.c - content-hash scene ids: SHA-256 over the id version, the
 * canonical scene description and the bytes of every mesh file and
 * alpha_texture it names, and of the files a mesh names itself that the
 * loader reads (an OBJ's .mtl and its map_Kd / map_d textures, a .gltf's
 * buffers and images). Two
 * posts of the same scene (whatever their formatting or key order) get the same
 * id; editing a mesh file on disk gives a new one. */
#include <fcntl.h>
#include <stdint.h>
#include <strings.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/dapple.h"
#include "srv.h"

/* The largest .gltf whose JSON is read for the files it names (OBJ and MTL files are scanned line by line). */
#define SRV_ID_MAX_GLTF ((size_t)64 << 20)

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
    unsigned char d[DP_SHA256_BYTES];
    if (dp_sha256_final(&c, d) != 0 || r < 0)
        return -1;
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

/* The whole file at fd into a malloc'ed, NUL-terminated buffer (*len bytes),
 * if it is at most max bytes; fd is closed. NULL otherwise. */
static char *slurp_fd(int fd, size_t max, size_t *len)
{
    struct stat st;
    char *b = NULL;
    if (fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && (uint64_t)st.st_size <= max &&
        (b = malloc((size_t)st.st_size + 1))) {
        size_t got = 0;
        ssize_t r = 1;
        while (got < (size_t)st.st_size && (r = read(fd, b + got, (size_t)st.st_size - got)) > 0)
            got += (size_t)r;
        b[got] = '\0';
        *len = got;
    }
    close(fd);
    return b;
}

/* Hashes the file dir + name (a file a mesh names) as "\n<tag>[i]=<hex>". */
static void hash_named(dp_sha256 *c, const char *tag, int i, const char *dir, const char *name, const char *base_dir,
                       int confine)
{
    char rel[PATH_MAX], hex[DP_SHA256_HEX], line[PATH_MAX + 160];
    while (name[0] == '.' && name[1] == '/')
        name += 2;
    snprintf(rel, sizeof rel, "%s%s", dir, name);
    int fd = open_mesh(rel, base_dir, confine);
    if (fd < 0 || hash_fd(fd, hex))
        snprintf(hex, sizeof hex, "unresolved");
    int n = snprintf(line, sizeof line, "\n%s[%d]=%.1024s:%s", tag, i, name, hex);
    dp_sha256_update(c, line, (size_t)(n < (int)sizeof line ? n : (int)sizeof line - 1));
}

/* Calls fn on the last word of line p[0..n) if it starts with one of the keys. */
static void line_value(const char *p, size_t n, const char *const *keys, void (*fn)(const char *, void *), void *ctx)
{
    size_t lead = 0;
    while (lead < n && (p[lead] == ' ' || p[lead] == '\t'))
        lead++;
    p += lead, n -= lead;
    while (n > 0 && (p[n - 1] == ' ' || p[n - 1] == '\t' || p[n - 1] == '\r'))
        n--;
    for (int k = 0; keys[k]; k++) {
        size_t kl = strlen(keys[k]);
        if (n <= kl || strncmp(p, keys[k], kl) != 0 || (p[kl] != ' ' && p[kl] != '\t'))
            continue;
        size_t b = n;
        while (b > kl && p[b - 1] != ' ' && p[b - 1] != '\t')
            b--;
        char word[1024];
        if (n > b && n - b < sizeof word) {
            memcpy(word, p + b, n - b);
            word[n - b] = '\0';
            fn(word, ctx);
        }
    }
}

/* line_value on every line of the open file fd (closed here), read in blocks;
 * lines longer than 4 KiB are skipped. */
static void each_line_value(int fd, const char *const *keys, void (*fn)(const char *, void *), void *ctx)
{
    char buf[1 << 14], line[4096]; /* on the stack: an OBJ's scan calls this again for each .mtl */
    size_t ll = 0;
    int overlong = 0;
    ssize_t r = 0;
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) { /* never a device or FIFO that reads forever */
        close(fd);
        return;
    }
    while ((r = read(fd, buf, sizeof buf)) > 0)
        for (ssize_t q = 0; q < r; q++) {
            if (buf[q] == '\n') {
                if (!overlong)
                    line_value(line, ll, keys, fn, ctx);
                ll = 0;
                overlong = 0;
            } else if (ll < sizeof line) {
                line[ll++] = buf[q];
            } else {
                overlong = 1;
            }
        }
    if (!overlong)
        line_value(line, ll, keys, fn, ctx);
    close(fd);
}

typedef struct deps {
    dp_sha256 *c;
    int i;
    const char *dir, *base_dir;
    int confine;
} deps;

static void hash_texture_word(const char *w, void *ctx)
{
    deps *d = ctx;
    hash_named(d->c, "texture", d->i, d->dir, w, d->base_dir, d->confine);
}

static void hash_mtl_word(const char *w, void *ctx)
{
    deps *d = ctx;
    hash_named(d->c, "mtllib", d->i, d->dir, w, d->base_dir, d->confine);
    char rel[PATH_MAX];
    snprintf(rel, sizeof rel, "%s%s", d->dir, w);
    int fd = open_mesh(rel, d->base_dir, d->confine);
    static const char *const maps[] = {"map_Kd", "map_d", NULL}; /* the alpha sources (mesh_material.c) */
    if (fd >= 0)
        each_line_value(fd, maps, hash_texture_word, d);
}

/* Hashes the files mesh item i names itself, beneath its folder: an OBJ's
 * mtllib files and their map_Kd / map_d textures, a .gltf's buffers and
 * images (not data: URIs, which are in its bytes). */
static void hash_mesh_deps(dp_sha256 *c, int i, const char *mesh, const char *base_dir, int confine)
{
    char dir[PATH_MAX];
    const char *slash = strrchr(mesh, '/'), *dot = strrchr(mesh, '.');
    snprintf(dir, sizeof dir, "%.*s", slash ? (int)(slash - mesh + 1) : 0, mesh);
    deps d = {c, i, dir, base_dir, confine};
    if (!dot || (strcasecmp(dot, ".obj") && strcasecmp(dot, ".gltf")))
        return;
    int fd = open_mesh(mesh, base_dir, confine);
    if (fd < 0)
        return;
    if (!strcasecmp(dot, ".obj")) {
        static const char *const mtllib[] = {"mtllib", NULL};
        each_line_value(fd, mtllib, hash_mtl_word, &d);
    } else {
        size_t len;
        char *text = slurp_fd(fd, SRV_ID_MAX_GLTF, &len);
        cJSON *g = text ? cJSON_ParseWithLength(text, len) : NULL;
        static const char *const arrays[] = {"buffers", "images"};
        for (int a = 0; a < 2 && g; a++) {
            const cJSON *arr = cJSON_GetObjectItemCaseSensitive(g, arrays[a]);
            for (const cJSON *e = cJSON_IsArray(arr) ? arr->child : NULL; e; e = e->next) {
                const cJSON *uri = cJSON_GetObjectItemCaseSensitive(e, "uri");
                if (cJSON_IsString(uri) && strncmp(uri->valuestring, "data:", 5) != 0)
                    hash_named(c, arrays[a], i, dir, uri->valuestring, base_dir, confine);
            }
        }
        cJSON_Delete(g);
        free(text);
    }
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
            if (k == 0)
                hash_mesh_deps(&c, i, f->valuestring, base_dir, confine);
        }
    }
    unsigned char d[DP_SHA256_BYTES];
    if (dp_sha256_final(&c, d) != 0)
        return -1;
    dp_hex_encode(d, sizeof d, out);
    return 0;
}
