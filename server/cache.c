/* cache.c - `dappled serve --cache-dir DIR`: prefiltered scene files that the
 * daemons of a farm share (on one machine, or over NFS), so a scene is
 * prefiltered once and every other daemon maps the file (core's
 * dp_scenefile_map: verified, used in place, pages shared).
 *
 * DIR/ID.dapple holds the scene whose description id is ID. A file is only
 * ever written whole under a temporary name and renamed into place
 * (dp_write_file_atomic), so a reader sees a whole file or none; one that is
 * refused anyway (damaged, truncated, another format version, another scene's
 * file under this id) is logged and renamed aside to ID.dapple.bad-TIME-PID, and
 * the scene is built again (and written again). Least recently used files go
 * when the directory holds more than --cache-max-bytes: a hit sets the file's
 * modification time, which is what eviction sorts on (access times are often
 * not kept). Removing a file another daemon has mapped is safe: the mapping
 * keeps its pages. */
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "core/dapple.h"
#include "srv.h"

/* A temporary file this old is what a writer killed mid-write left behind. */
#define SRV_CACHE_TMP_STALE_S 3600
/* Files one eviction pass looks at, at most. */
#define SRV_CACHE_MAX_FILES 100000

/* DIR/ID.dapple into out. Returns 0, or -1 if it does not fit. */
static int cache_path(const srv *s, const char *id, char *out, size_t n)
{
    int k = snprintf(out, n, "%s/%s.dapple", s->cfg.cache_dir, id);
    return k > 0 && (size_t)k < n ? 0 : -1;
}

/* Renames a refused file aside (it stays for a look, and eviction counts it). */
static void move_aside(const char *path, const char *id, const char *why)
{
    static atomic_uint seq;
    char bad[PATH_MAX];
    snprintf(bad, sizeof bad, "%s.bad-%ld-%ld-%u", path, (long)time(NULL), (long)getpid(), atomic_fetch_add(&seq, 1));
    int moved = rename(path, bad) == 0;
    cJSON *extra = cJSON_CreateObject();
    cJSON_AddStringToObject(extra, "scene", id);
    cJSON_AddStringToObject(extra, "file", path);
    if (moved)
        cJSON_AddStringToObject(extra, "moved_to", bad);
    srv_log("warn", extra, "cache file refused, %s; the scene is built again: %s",
            moved ? "moved aside" : "could not be moved aside", why);
}

dp_scene *srv_cache_get(srv *s, const char *id)
{
    char path[PATH_MAX];
    if (!s->cfg.cache_dir || cache_path(s, id, path, sizeof path) != 0)
        return NULL;
    struct stat st;
    if (stat(path, &st) != 0)
        return NULL; /* a miss */
    dp_error err;
    dp_error_clear(&err);
    char fid[DP_SCENEFILE_ID_LEN + 1];
    dp_scene *sc = dp_scenefile_map(path, fid, &err);
    if (!sc) {
        if (err.code == DP_ERR_INVALID)
            move_aside(path, id, err.message);
        else
            srv_log("warn", NULL, "cache file %s unreadable (%s); the scene is built", path, err.message);
        return NULL;
    }
    if (strcmp(fid, id) != 0) {
        char why[200];
        snprintf(why, sizeof why, "it holds scene %.64s, not %.64s", fid, id);
        dp_scene_release(sc);
        move_aside(path, id, why);
        return NULL;
    }
    utimensat(AT_FDCWD, path, NULL, 0); /* most recently used (best effort) */
    return sc;
}

typedef struct cache_file {
    char name[NAME_MAX + 1];
    off_t size;
    struct timespec mtime;
} cache_file;

static int by_mtime(const void *a, const void *b)
{
    const cache_file *x = a, *y = b;
    if (x->mtime.tv_sec != y->mtime.tv_sec)
        return x->mtime.tv_sec < y->mtime.tv_sec ? -1 : 1;
    if (x->mtime.tv_nsec != y->mtime.tv_nsec)
        return x->mtime.tv_nsec < y->mtime.tv_nsec ? -1 : 1;
    return strcmp(x->name, y->name);
}

/* Removes the least recently used scene files (and refused ones) until the
 * directory holds at most --cache-max-bytes, never `keep`; and temporary files
 * older than SRV_CACHE_TMP_STALE_S whatever the budget. */
static void evict(srv *s, const char *keep)
{
    DIR *d = opendir(s->cfg.cache_dir);
    if (!d)
        return;
    cache_file *files = NULL;
    size_t n = 0, cap = 0;
    unsigned long long total = 0;
    time_t now = time(NULL);
    struct dirent *e;
    while ((e = readdir(d)) && n < SRV_CACHE_MAX_FILES) {
        if (!strstr(e->d_name, ".dapple"))
            continue;
        char path[PATH_MAX];
        struct stat st;
        if (snprintf(path, sizeof path, "%s/%s", s->cfg.cache_dir, e->d_name) >= (int)sizeof path ||
            lstat(path, &st) != 0 || !S_ISREG(st.st_mode))
            continue;
        if (dp_is_atomic_tmp(e->d_name)) {
            if (now - st.st_mtime > SRV_CACHE_TMP_STALE_S)
                unlink(path);
            continue; /* another writer's, in progress */
        }
        if (n == cap) {
            cap = cap ? 2 * cap : 64;
            cache_file *nf = realloc(files, cap * sizeof *nf);
            if (!nf)
                break;
            files = nf;
        }
        snprintf(files[n].name, sizeof files[n].name, "%s", e->d_name);
        files[n].size = st.st_size;
        files[n].mtime = st.st_mtim;
        total += (unsigned long long)st.st_size;
        n++;
    }
    closedir(d);
    if (s->cfg.cache_max_bytes && total > s->cfg.cache_max_bytes) {
        qsort(files, n, sizeof *files, by_mtime);
        for (size_t i = 0; i < n && total > s->cfg.cache_max_bytes; i++) {
            if (!strcmp(files[i].name, keep))
                continue;
            char path[PATH_MAX];
            snprintf(path, sizeof path, "%s/%s", s->cfg.cache_dir, files[i].name);
            if (unlink(path) == 0) {
                total -= (unsigned long long)files[i].size;
                cJSON *extra = cJSON_CreateObject();
                cJSON_AddStringToObject(extra, "file", files[i].name);
                cJSON_AddNumberToObject(extra, "bytes", (double)files[i].size);
                srv_log("info", extra, "cache file evicted (least recently used; --cache-max-bytes)");
            }
        }
    }
    free(files);
}

void srv_cache_put(srv *s, const char *id, const dp_scene *scene, const void *bytes, size_t len)
{
    char path[PATH_MAX];
    if (!s->cfg.cache_dir || cache_path(s, id, path, sizeof path) != 0)
        return;
    struct stat st;
    if (stat(path, &st) == 0)
        return; /* another daemon wrote it meanwhile */
    double t0 = dp_now_seconds();
    dp_error err;
    dp_error_clear(&err);
    dp_status wr = bytes ? dp_write_file_atomic(path, bytes, len, "file", &err) : dp_scenefile_write(scene, id, path, &err);
    if (wr != DP_OK) {
        srv_log("warn", NULL, "cache file %s not written: %s", path, err.message);
        return;
    }
    if (stat(path, &st) == 0) {
        cJSON *extra = cJSON_CreateObject();
        cJSON_AddStringToObject(extra, "scene", id);
        cJSON_AddNumberToObject(extra, "bytes", (double)st.st_size);
        cJSON_AddNumberToObject(extra, "write_s", api_json_fixed(dp_now_seconds() - t0, 3));
        srv_log("info", extra, "cache file written");
    }
    char name[NAME_MAX + 1];
    snprintf(name, sizeof name, "%s.dapple", id);
    evict(s, name);
}
