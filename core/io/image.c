/* image.c - image.h: formats, checks, PFM (built by hand: OIIO 2.4's pnm
 * writer cannot write PFM) and the writing of a file, here in C; PNG, EXR,
 * TIFF and every read through the OpenImageIO module, loaded on first use
 * (image_oiio.h says why). Every file is encoded in memory first and then
 * written here, so that encode and write give the same bytes and a failed
 * write is reported (OIIO 2.4's PNG writer ignores one). */
#include "image.h"

#include <errno.h>
#include <limits.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#ifndef DP_IMAGE_LINKED
#include <dlfcn.h>
#include <pthread.h>
#endif

#include "image_oiio.h"

/* Name to format, case-insensitive. */
dp_image_format dp_image_format_from_name(const char *name)
{
    static const struct {
        const char *name;
        dp_image_format fmt;
    } names[] = {{"png", DP_IMG_PNG}, {"exr", DP_IMG_EXR}, {"tiff", DP_IMG_TIFF}, {"tif", DP_IMG_TIFF},
                 {"pfm", DP_IMG_PFM}};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        if (name && !strcasecmp(name, names[i].name))
            return names[i].fmt;
    return DP_IMG_UNKNOWN;
}

/* Only the last path component's extension counts, so "a.png/b" is unknown. */
dp_image_format dp_image_format_from_path(const char *path)
{
    if (!path)
        return DP_IMG_UNKNOWN;
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(slash ? slash + 1 : path, '.');
    return dot ? dp_image_format_from_name(dot + 1) : DP_IMG_UNKNOWN;
}

/* MIME type; a generic one for DP_IMG_UNKNOWN so that callers never get NULL. */
const char *dp_image_mime(dp_image_format fmt)
{
    switch (fmt) {
    case DP_IMG_PNG: return "image/png";
    case DP_IMG_EXR: return "image/x-exr";
    case DP_IMG_TIFF: return "image/tiff";
    case DP_IMG_PFM: return "image/x-portable-floatmap";
    default: return "application/octet-stream";
    }
}

/* ---- the module ---- */

#ifdef DP_IMAGE_LINKED
static const dp_oiio_api *oiio_api(dp_error *err, const char *field)
{
    (void)err;
    (void)field;
    return dp_oiio_module();
}
#else
static pthread_once_t oiio_once = PTHREAD_ONCE_INIT;
static const dp_oiio_api *oiio_loaded;
static char oiio_why[512]; /* why it could not be loaded */

/* dlopen of path; on failure appends dlerror's reason to oiio_why. */
static void *try_open(const char *path)
{
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        const char *e = dlerror();
        size_t at = strlen(oiio_why);
        snprintf(oiio_why + at, sizeof oiio_why - at, "%s%s", at ? "; " : "", e ? e : path);
    }
    return h;
}

/* $DAPPLE_IMAGE_MODULE if set, else the module beside the running executable,
 * else the loader's own search (LD_LIBRARY_PATH, the system's directories). */
static void oiio_load(void)
{
    void *h = NULL;
    const char *env = getenv("DAPPLE_IMAGE_MODULE");
    if (env && env[0]) {
        h = try_open(env);
    } else {
        char exe[PATH_MAX];
        ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
        if (n > 0) {
            exe[n] = '\0';
            char *slash = strrchr(exe, '/');
            char path[PATH_MAX + sizeof DP_OIIO_MODULE_FILE];
            if (slash) {
                *slash = '\0';
                snprintf(path, sizeof path, "%s/%s", exe, DP_OIIO_MODULE_FILE);
                if (access(path, F_OK) == 0)
                    h = try_open(path);
            }
        }
        if (!h)
            h = try_open(DP_OIIO_MODULE_FILE);
    }
    if (!h)
        return;
    const dp_oiio_api *(*entry)(void) = NULL;
    void *sym = dlsym(h, DP_OIIO_ENTRY);
    memcpy(&entry, &sym, sizeof entry); /* object to function pointer, as POSIX allows */
    const dp_oiio_api *api = entry ? entry() : NULL;
    if (!api || api->abi != DP_OIIO_ABI) {
        snprintf(oiio_why, sizeof oiio_why, "%s is from another build (no %s of ABI %d)", DP_OIIO_MODULE_FILE,
                 DP_OIIO_ENTRY, DP_OIIO_ABI);
        dlclose(h);
        return;
    }
    oiio_loaded = api; /* kept loaded for the life of the process */
}

/* The module, loaded once; NULL with err filled (DP_ERR_IO on field) if it cannot be. */
static const dp_oiio_api *oiio_api(dp_error *err, const char *field)
{
    pthread_once(&oiio_once, oiio_load);
    if (!oiio_loaded)
        dp_fail(err, DP_ERR_IO, field, "image support (OpenImageIO) is not available: %s", oiio_why);
    return oiio_loaded;
}
#endif

int dp_image_preload(void) { return oiio_api(NULL, "") != NULL; }

/* ---- writing ---- */

/* Validates the caller's image. Errors are DP_ERR_INVALID on field "output". */
static dp_status check(dp_image_format fmt, int w, int h, int c, const float *px, const dp_kv *meta, int nmeta,
                       dp_error *err)
{
    if (fmt < DP_IMG_PNG || fmt >= DP_IMG_UNKNOWN)
        return dp_fail(err, DP_ERR_INVALID, "output", "unknown image format %d", (int)fmt);
    if (w <= 0 || h <= 0 || c < 1 || c > 4 || !px)
        return dp_fail(err, DP_ERR_INVALID, "output", "bad image %dx%d, %d channels", w, h, c);
    if (fmt == DP_IMG_PFM && c != 1 && c != 3)
        return dp_fail(err, DP_ERR_INVALID, "output", "PFM holds 1 or 3 channels, not %d", c);
    if ((size_t)w > SIZE_MAX / sizeof(float) / 4 / (size_t)h)
        return dp_fail(err, DP_ERR_INVALID, "output", "image %dx%d is too large", w, h);
    if (nmeta < 0 || (nmeta > 0 && !meta))
        return dp_fail(err, DP_ERR_INVALID, "output", "bad metadata list");
    for (int i = 0; i < nmeta; i++)
        if (!meta[i].key || !meta[i].key[0] || !meta[i].value)
            return dp_fail(err, DP_ERR_INVALID, "output", "metadata entry %d lacks key or value", i);
    return DP_OK;
}

/* The whole PFM file: rows bottom to top as the format demands, host byte
 * order (the sign of the scale line says which). No metadata: PFM has nowhere
 * to put it. */
static dp_status pfm_bytes(int w, int h, int c, const float *px, unsigned char **out, size_t *outlen, dp_error *err)
{
    const uint16_t probe = 1;
    const int little = *(const unsigned char *)&probe == 1;
    char hdr[64];
    int len = snprintf(hdr, sizeof hdr, "%s\n%d %d\n%s\n", c == 1 ? "Pf" : "PF", w, h, little ? "-1.0" : "1.0");
    size_t row = (size_t)w * (size_t)c * sizeof(float), total = (size_t)len + row * (size_t)h;
    unsigned char *b = malloc(total);
    if (!b)
        return dp_fail(err, DP_ERR_NOMEM, "output", "out of memory for %zu bytes", total);
    memcpy(b, hdr, (size_t)len);
    for (int y = 0; y < h; y++)
        memcpy(b + len + row * (size_t)y, px + (size_t)(h - 1 - y) * (size_t)w * (size_t)c, row);
    *out = b;
    *outlen = total;
    return DP_OK;
}

/* Exactly the bytes dp_image_write puts in the file. */
dp_status dp_image_encode(dp_image_format fmt, int width, int height, int channels, const float *pixels,
                          const dp_kv *meta, int nmeta, unsigned char **out, size_t *outlen, dp_error *err)
{
    if (!out || !outlen)
        return dp_fail(err, DP_ERR_INVALID, "output", "no output buffer");
    *out = NULL;
    *outlen = 0;
    DP_TRY(check(fmt, width, height, channels, pixels, meta, nmeta, err));
    if (fmt == DP_IMG_PFM)
        return pfm_bytes(width, height, channels, pixels, out, outlen, err);
    const dp_oiio_api *api = oiio_api(err, "output");
    if (!api)
        return DP_ERR_IO;
    return api->encode(fmt, width, height, channels, pixels, meta, nmeta, out, outlen, err);
}

/* On failure removes the file once opened, unless it is not a regular file (say /dev/stdout). */
dp_status dp_image_write(const char *path, dp_image_format fmt, int width, int height, int channels,
                         const float *pixels, const dp_kv *meta, int nmeta, dp_error *err)
{
    if (!path || !path[0])
        return dp_fail(err, DP_ERR_INVALID, "output", "no output path");
    unsigned char *bytes;
    size_t len;
    DP_TRY(dp_image_encode(fmt, width, height, channels, pixels, meta, nmeta, &bytes, &len, err));
    FILE *f = fopen(path, "wb");
    if (!f) {
        dp_status st = dp_fail(err, DP_ERR_IO, "output", "cannot open %s: %s", path, strerror(errno));
        free(bytes);
        return st;
    }
    struct stat sb;
    const int regular = fstat(fileno(f), &sb) == 0 && S_ISREG(sb.st_mode);
    const int ok = fwrite(bytes, 1, len, f) == len && fflush(f) == 0;
    const int e = errno; /* fclose of a failed stream may overwrite the useful errno */
    free(bytes);
    if (fclose(f) == 0 && ok)
        return DP_OK;
    dp_status st = dp_fail(err, DP_ERR_IO, "output", "cannot write %s: %s", path, strerror(ok ? errno : e));
    if (regular)
        unlink(path);
    return st;
}

/* ---- reading: all through the module ---- */

dp_status dp_image_read(const char *path, int *width, int *height, int *channels, float **pixels, dp_error *err)
{
    if (pixels)
        *pixels = NULL;
    const dp_oiio_api *api = oiio_api(err, "input");
    return api ? api->read(path, width, height, channels, pixels, err) : DP_ERR_IO;
}

dp_status dp_image_decode_channel(const void *data, size_t size, const char *name, int channel, int need_alpha,
                                  unsigned max_side, size_t max_texels, int *w, int *h, float **values,
                                  const char *field, dp_error *err)
{
    *values = NULL;
    const dp_oiio_api *api = oiio_api(err, field);
    return api ? api->decode_channel(data, size, name, channel, need_alpha, max_side, max_texels, w, h, values,
                                     field, err)
               : DP_ERR_IO;
}

dp_status dp_image_read_meta(const char *path, const char *key, char *buf, size_t bufsize, dp_error *err)
{
    if (buf && bufsize > 0)
        buf[0] = '\0';
    const dp_oiio_api *api = oiio_api(err, "input");
    return api ? api->read_meta(path, key, buf, bufsize, err) : DP_ERR_IO;
}
