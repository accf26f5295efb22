/* texture_load.c - alpha textures from image files into a scene's coverage
 * maps: the file opened beneath the scene root (the rules mesh paths obey),
 * decoded by core/io/image.cpp, and shared by every item that reads the same
 * bytes the same way. */
#include "texture.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/io/image.h"
#include "core/util/hash.h"
#include "core/util/path.h"

/* Bytes of a texture file we read into memory at most (a PNG of 16384^2 RGBA
 * compresses far below this; a bigger file is refused as too large). */
#define DP_TEX_MAX_FILE ((size_t)1 << 30)

/* An existing map of the same bytes read the same way, or DP_NO_TEX. */
static uint32_t find_map(const dp_alpha *a, const unsigned char sha[32], const dp_alpha_opts *o)
{
    for (uint32_t i = 0; i < a->nmaps; i++) {
        const dp_coverage *m = &a->maps[i];
        if (!memcmp(m->sha256, sha, 32) && m->channel == o->channel && m->mode == o->mode &&
            m->cutoff == o->cutoff && m->clamp == (o->clamp != 0))
            return i;
    }
    return DP_NO_TEX;
}

dp_status dp_alpha_add_memory(dp_alpha *a, const void *data, size_t size, const char *name, const dp_alpha_opts *o,
                              int need_alpha, uint32_t *index, const char *field, dp_error *err)
{
    unsigned char sha[32];
    dp_sha256 c;
    dp_sha256_init(&c);
    dp_sha256_update(&c, data, size);
    dp_sha256_final(&c, sha);
    /* need_alpha only asks whether the image has alpha: a found map answers it. */
    if ((*index = find_map(a, sha, o)) != DP_NO_TEX)
        return DP_OK;
    int w = 0, h = 0;
    float *values = NULL;
    dp_status st = dp_image_decode_channel(data, size, name, o->channel, need_alpha, DP_TEX_MAX_SIDE,
                                           DP_TEX_MAX_TEXELS, &w, &h, &values, field, err);
    if (st != DP_OK)
        return st;
    if (!values) /* no alpha channel, and only alpha was asked for */
        return DP_OK;
    char source[160];
    if (o->channel >= 0)
        snprintf(source, sizeof source, "%.140s#%d", name, o->channel);
    else
        snprintf(source, sizeof source, "%.150s", name);
    st = dp_alpha_add_values(a, values, (uint32_t)w, (uint32_t)h, o, source, index, err);
    free(values);
    if (st != DP_OK)
        return dp_fail(err, st, field, "%s: %s", name, err ? err->message : "cannot keep the texture");
    memcpy(a->maps[*index].sha256, sha, 32);
    return DP_OK;
}

dp_status dp_alpha_add_file(dp_alpha *a, const char *root, const char *rel, const dp_alpha_opts *o, int need_alpha,
                            uint32_t *index, const char *field, dp_error *err)
{
    *index = DP_NO_TEX;
    int fd;
    dp_error oe;
    dp_status st = dp_path_open_beneath(root, rel, field, &fd, &oe);
    const char *reason = st != DP_OK ? dp_error_reason(&oe, field) : ""; /* the field is named once, by us */
    if (st == DP_ERR_IO)
        return dp_fail(err, DP_ERR_IO, field, "cannot read alpha texture '%s': %s", rel, reason);
    if (st != DP_OK)
        return dp_fail(err, st, field, "alpha texture refused: %s", reason);
    struct stat sb;
    if (fstat(fd, &sb) != 0) {
        close(fd);
        return dp_fail(err, DP_ERR_IO, field, "cannot read alpha texture '%s': %s", rel, strerror(errno));
    }
    if ((uint64_t)sb.st_size > DP_TEX_MAX_FILE) {
        close(fd);
        return dp_fail(err, DP_ERR_TOO_LARGE, field, "alpha texture '%s' is %lld bytes; at most %zu", rel,
                       (long long)sb.st_size, DP_TEX_MAX_FILE);
    }
    size_t n = (size_t)sb.st_size;
    unsigned char *buf = malloc(n ? n : 1);
    if (!buf) {
        close(fd);
        return dp_fail(err, DP_ERR_NOMEM, field, "out of memory reading '%s'", rel);
    }
    size_t got = 0;
    while (got < n) {
        ssize_t r = pread(fd, buf + got, n - got, (off_t)got);
        if (r <= 0)
            break;
        got += (size_t)r;
    }
    close(fd);
    if (got != n) {
        free(buf);
        return dp_fail(err, DP_ERR_IO, field, "cannot read alpha texture '%s'", rel);
    }
    st = dp_alpha_add_memory(a, buf, n, rel, o, need_alpha, index, field, err);
    free(buf);
    return st;
}

