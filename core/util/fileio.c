/* fileio.c - bounded whole-file reads, read-only maps, atomic writes. */
#include "fileio.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

dp_status dp_read_file(const char *path, size_t max, const char *field, char **out, size_t *outlen, dp_error *err)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return dp_fail(err, DP_ERR_IO, field, "cannot open %s: %s", path, strerror(errno));
    char *buf = NULL;
    size_t len = 0, cap = 0;
    for (;;) {
        if (len == cap) {
            size_t ncap = cap ? cap * 2 : 65536;
            char *nb = cap <= max ? realloc(buf, ncap + 1) : NULL;
            if (!nb) {
                free(buf);
                fclose(f);
                return cap > max ? dp_fail(err, DP_ERR_TOO_LARGE, field, "%s is larger than %zu bytes", path, max)
                                 : dp_fail(err, DP_ERR_NOMEM, field, "out of memory reading %s", path);
            }
            buf = nb;
            cap = ncap;
        }
        size_t r = fread(buf + len, 1, cap - len, f);
        len += r;
        if (r == 0)
            break;
    }
    int bad = ferror(f);
    fclose(f);
    if (bad) {
        free(buf);
        return dp_fail(err, DP_ERR_IO, field, "error reading %s", path);
    }
    if (len > max) {
        free(buf);
        return dp_fail(err, DP_ERR_TOO_LARGE, field, "%s is larger than %zu bytes", path, max);
    }
    buf[len] = '\0';
    *out = buf;
    *outlen = len;
    return DP_OK;
}

dp_status dp_map_file(const char *path, size_t max, const char *field, void **map, size_t *len, dp_error *err)
{
    int fd = open(path, O_RDONLY | O_CLOEXEC | O_NOCTTY | O_NONBLOCK);
    if (fd < 0)
        return dp_fail(err, DP_ERR_IO, field, "cannot open %s: %s", path, strerror(errno));
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) || st.st_size <= 0) {
        close(fd);
        return dp_fail(err, DP_ERR_IO, field, "%s is not a non-empty regular file", path);
    }
    if ((uint64_t)st.st_size > max) {
        close(fd);
        return dp_fail(err, DP_ERR_TOO_LARGE, field, "%s is larger than %zu bytes", path, max);
    }
    void *p = mmap(NULL, (size_t)st.st_size, PROT_READ, MAP_SHARED, fd, 0);
    int e = errno;
    close(fd); /* the mapping keeps the file */
    if (p == MAP_FAILED)
        return dp_fail(err, DP_ERR_IO, field, "cannot map %s: %s", path, strerror(e));
    *map = p;
    *len = (size_t)st.st_size;
    return DP_OK;
}

void dp_unmap_file(void *map, size_t len)
{
    if (map)
        munmap(map, len);
}

int dp_is_atomic_tmp(const char *name) { return strstr(name, ".tmp.") != NULL; }

/* fsync of the directory holding path, so a rename into it survives a crash. */
static int sync_dir_of(const char *path)
{
    char dir[PATH_MAX];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (!slash)
        snprintf(dir, sizeof dir, ".");
    else if (slash == dir)
        dir[1] = '\0';
    else
        *slash = '\0';
    int fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0)
        return -1;
    int rc = fsync(fd);
    close(fd);
    return rc;
}

dp_status dp_write_file_atomic(const char *path, const void *data, size_t len, const char *field, dp_error *err)
{
    static atomic_uint seq;
    char tmp[PATH_MAX];
    int n = snprintf(tmp, sizeof tmp, "%s.tmp.%ld.%u", path, (long)getpid(), atomic_fetch_add(&seq, 1));
    if (n < 0 || (size_t)n >= sizeof tmp)
        return dp_fail(err, DP_ERR_IO, field, "path too long: %s", path);
    int fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0)
        return dp_fail(err, DP_ERR_IO, field, "cannot create %s: %s", tmp, strerror(errno));
    const unsigned char *p = data;
    size_t done = 0;
    while (done < len) {
        ssize_t w = write(fd, p + done, len - done);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0)
            break;
        done += (size_t)w;
    }
    int e = errno;
    int ok = done == len && fsync(fd) == 0;
    e = ok ? 0 : (errno ? errno : e);
    ok = close(fd) == 0 && ok;
    if (ok && rename(tmp, path) != 0) {
        e = errno;
        ok = 0;
    }
    if (!ok) {
        unlink(tmp);
        return dp_fail(err, DP_ERR_IO, field, "cannot write %s: %s", path, strerror(e ? e : EIO));
    }
    if (sync_dir_of(path) != 0)
        return dp_fail(err, DP_ERR_IO, field, "cannot sync the directory of %s: %s", path, strerror(errno));
    return DP_OK;
}
