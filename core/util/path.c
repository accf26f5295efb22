/* path.c - scene-relative paths, confined to their root when asked. */
#include "path.h"

#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

dp_status dp_path_resolve(const char *rel, const char *base_dir, int confine, const char *field, char *out, size_t n,
                          dp_error *err)
{
    const char *base = base_dir && base_dir[0] ? base_dir : ".";
    if (rel[0] == '\0')
        return dp_fail(err, DP_ERR_INVALID, field, "%s must not be empty", field);
    if (confine) {
        if (rel[0] == '/')
            return dp_fail(err, DP_ERR_INVALID, field, "%s: absolute paths are not allowed", field);
        for (const char *p = rel; *p;) {
            const char *e = strchr(p, '/');
            size_t len = e ? (size_t)(e - p) : strlen(p);
            if (len == 2 && p[0] == '.' && p[1] == '.')
                return dp_fail(err, DP_ERR_INVALID, field, "%s: '..' is not allowed", field);
            p += len + (e ? 1 : 0);
        }
    }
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
