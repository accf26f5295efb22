/* path.c - scene-relative paths, confined to their root when asked, and the
 * one way a confined file is opened: beneath its root, without following a
 * symlink out of it, without blocking on a FIFO or device, regular files only. */
#define _GNU_SOURCE /* O_PATH */
#include "path.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>
#ifdef SYS_openat2
#include <linux/openat2.h>
#endif

/* Nonzero if rel is a path the confinement rules refuse by its text alone
 * (empty, absolute, a ".." component); the reason goes to why. */
static int text_refused(const char *rel, const char **why)
{
    if (rel[0] == '\0') {
        *why = "must not be empty";
        return 1;
    }
    if (rel[0] == '/') {
        *why = "absolute paths are not allowed";
        return 1;
    }
    for (const char *p = rel; *p;) {
        const char *e = strchr(p, '/');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        if (len == 2 && p[0] == '.' && p[1] == '.') {
            *why = "'..' is not allowed";
            return 1;
        }
        p += len + (e ? 1 : 0);
    }
    return 0;
}

dp_status dp_path_resolve(const char *rel, const char *base_dir, int confine, const char *field, char *out, size_t n,
                          dp_error *err)
{
    const char *base = base_dir && base_dir[0] ? base_dir : ".";
    const char *why;
    if (rel[0] == '\0')
        return dp_fail(err, DP_ERR_INVALID, field, "%s must not be empty", field);
    if (confine && text_refused(rel, &why))
        return dp_fail(err, DP_ERR_INVALID, field, "%s: %s", field, why);
    int w = rel[0] == '/' ? snprintf(out, n, "%s", rel) : snprintf(out, n, "%s/%s", base, rel);
    if (w < 0 || (size_t)w >= n)
        return dp_fail(err, DP_ERR_INVALID, field, "%s is too long", field);
    if (confine) {
        /* The textual checks above cannot see symlinks: compare real locations. */
        char rb[PATH_MAX], rp[PATH_MAX];
        if (!realpath(base, rb))
            return dp_fail(err, DP_ERR_IO, field, "scene root %s is unreadable: %s", base, strerror(errno));
        if (!realpath(out, rp))
            return dp_fail(err, DP_ERR_INVALID, field, "%s: cannot open %s: %s", field, rel, strerror(errno));
        size_t bl = strlen(rb);
        if (strncmp(rp, rb, bl) != 0 || (rp[bl] != '/' && rp[bl] != '\0'))
            return dp_fail(err, DP_ERR_INVALID, field, "%s: path leaves the scene root", field);
    }
    return DP_OK;
}

/* The portable way beneath rootfd: the real path of root/rel must lie in the
 * real root, and is then walked one component at a time with O_NOFOLLOW, so a
 * component swapped for a symlink after realpath() fails instead of being
 * followed. Returns a descriptor, or -1 with errno (EXDEV: it leaves the root). */
static int open_walk(int rootfd, const char *root, const char *rel, int flags)
{
    char joined[PATH_MAX], rb[PATH_MAX], rp[PATH_MAX];
    int w = snprintf(joined, sizeof joined, "%s/%s", root, rel);
    if (w < 0 || (size_t)w >= sizeof joined) {
        errno = ENAMETOOLONG;
        return -1;
    }
    if (!realpath(root, rb) || !realpath(joined, rp))
        return -1;
    size_t bl = strlen(rb);
    if (bl == 1)
        bl = 0; /* the root is "/" */
    if (strncmp(rp, rb, bl) != 0 || rp[bl] != '/') {
        errno = EXDEV;
        return -1;
    }
    int dfd = dup(rootfd);
    for (char *p = rp + bl + 1; dfd >= 0;) {
        char *slash = strchr(p, '/');
        if (slash)
            *slash = '\0';
        int next = openat(dfd, p, slash ? O_PATH | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC : flags | O_NOFOLLOW, 0);
        int e = errno;
        close(dfd);
        errno = e;
        dfd = next;
        if (!slash)
            break;
        p = slash + 1;
    }
    return dfd;
}

/* Opens rel beneath rootfd: openat2 with RESOLVE_BENEATH where the kernel has
 * it; the component walk where it does not (or a sandbox forbids it), and for
 * what RESOLVE_BENEATH refuses but the rules allow (an absolute symlink whose
 * target is inside the root), which the walk checks by the real path. */
static int open_beneath(int rootfd, const char *root, const char *rel, int flags)
{
#ifdef SYS_openat2
    struct open_how how;
    memset(&how, 0, sizeof how);
    how.flags = (unsigned long long)flags;
    how.resolve = RESOLVE_BENEATH | RESOLVE_NO_MAGICLINKS;
    long fd = syscall(SYS_openat2, rootfd, rel, &how, sizeof how);
    if (fd >= 0 || (errno != ENOSYS && errno != EPERM && errno != E2BIG && errno != EXDEV && errno != ELOOP))
        return (int)fd;
#endif
    return open_walk(rootfd, root, rel, flags);
}

dp_status dp_path_open_beneath(const char *root, const char *rel, const char *field, int *fd, dp_error *err)
{
    const char *base = root && root[0] ? root : ".", *why;
    *fd = -1;
    if (text_refused(rel, &why))
        return dp_fail(err, DP_ERR_INVALID, field, "%s: %.200s: %s", field, rel, why);
    int rootfd = open(base, O_PATH | O_DIRECTORY | O_CLOEXEC);
    if (rootfd < 0)
        return dp_fail(err, DP_ERR_IO, field, "%s: the folder %s is unreadable: %s", field, base, strerror(errno));
    /* O_NONBLOCK: opening a FIFO for reading must not wait for a writer. */
    int f = open_beneath(rootfd, base, rel, O_RDONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
    int e = errno;
    close(rootfd);
    if (f < 0) {
        if (e == EXDEV || e == ELOOP)
            return dp_fail(err, DP_ERR_INVALID, field, "%s: %s leaves the scene root", field, rel);
        return dp_fail(err, DP_ERR_IO, field, "%s: cannot open %s: %s", field, rel, strerror(e));
    }
    struct stat st;
    if (fstat(f, &st) != 0 || !S_ISREG(st.st_mode)) {
        close(f);
        return dp_fail(err, DP_ERR_INVALID, field, "%s: %s is not a regular file", field, rel);
    }
    *fd = f;
    return DP_OK;
}
