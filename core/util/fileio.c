/* fileio.c - bounded whole-file reads. */
#include "fileio.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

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
