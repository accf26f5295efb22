/* image.h - image output and input through OpenImageIO, behind a C interface.
 *
 * Pixels handed in are linear floats, row-major, top row first, `channels`
 * interleaved values per pixel. PNG is written 8-bit with the sRGB transfer
 * curve applied; EXR as 32-bit float (one channel is named "Y"); TIFF 32-bit
 * float; PFM as float (grey "Pf", 3-channel "PF"). Every key/value pair in
 * `meta` is stored as string metadata in the file (as far as the format allows). */
#ifndef DP_IMAGE_H
#define DP_IMAGE_H

#include <stddef.h>

#include "core/util/dp_error.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum dp_image_format {
    DP_IMG_PNG = 0,
    DP_IMG_EXR,
    DP_IMG_TIFF,
    DP_IMG_PFM,
    DP_IMG_UNKNOWN
} dp_image_format;

typedef struct dp_kv {
    const char *key;
    const char *value;
} dp_kv;

/* Loads the OpenImageIO module (core/io/image_oiio.h) now rather than at the
 * first image that needs it, which is where every other call here loads it
 * (PFM output never does). A daemon calls it from a background thread at
 * start, so that its first PNG answer does not wait the 0.4-0.5 s the load
 * takes. Returns 1 if the module is loaded; 0 if it cannot be, and then the
 * calls that need it fail naming why. Safe from any thread, any number of times. */
int dp_image_preload(void);

/* Parses "png", "exr", "tiff"/"tif", "pfm" (case-insensitive). Returns DP_IMG_UNKNOWN otherwise. */
dp_image_format dp_image_format_from_name(const char *name);

/* Format from a path's extension; DP_IMG_UNKNOWN if none matches. */
dp_image_format dp_image_format_from_path(const char *path);

/* MIME type for the format ("image/png", "image/x-exr", "image/tiff", "image/x-portable-floatmap"). */
const char *dp_image_mime(dp_image_format fmt);

/* Writes the image to path in fmt. Returns DP_OK, or DP_ERR_IO/DP_ERR_INVALID with err filled
 * (field "output"); a partial file is removed on failure. */
dp_status dp_image_write(const char *path, dp_image_format fmt, int width, int height, int channels,
                         const float *pixels, const dp_kv *meta, int nmeta, dp_error *err);

/* Encodes the image into a malloc'ed buffer (*out, *outlen); the caller frees it with free().
 * Same formats and errors as dp_image_write. */
dp_status dp_image_encode(dp_image_format fmt, int width, int height, int channels, const float *pixels,
                          const dp_kv *meta, int nmeta, unsigned char **out, size_t *outlen, dp_error *err);

/* Reads any image OpenImageIO can read into linear float pixels (*pixels malloc'ed, caller frees;
 * 8-bit sRGB PNGs are converted back to linear). Returns DP_OK or DP_ERR_IO. */
dp_status dp_image_read(const char *path, int *width, int *height, int *channels, float **pixels,
                        dp_error *err);

/* Decodes one channel of the image held in data[0..size) (PNG, JPEG, TIFF,
 * EXR, TGA, ...: what OpenImageIO reads from memory; `name`'s extension picks
 * the reader, and is what messages name) into *values (w x h floats, row 0 at
 * the top, malloc'ed; the caller frees it). channel -1 takes the alpha channel,
 * else the last one; with need_alpha an image without alpha gives *values =
 * NULL and DP_OK. 8-bit data come back as code / 255 exactly, other types as
 * stored (clamped to [0, 1]). An image wider or taller than max_side, or with
 * more than max_texels texels, is refused before its pixels are read. Returns
 * DP_OK; DP_ERR_INVALID (undecodable, no such channel), DP_ERR_TOO_LARGE or
 * DP_ERR_NOMEM, with `field` named. */
dp_status dp_image_decode_channel(const void *data, size_t size, const char *name, int channel, int need_alpha,
                                  unsigned max_side, size_t max_texels, int *w, int *h, float **values,
                                  const char *field, dp_error *err);

/* Reads one string metadata value from an image file into buf (NUL terminated).
 * Returns DP_OK, DP_ERR_IO if unreadable, DP_ERR_INVALID if the key is absent. */
dp_status dp_image_read_meta(const char *path, const char *key, char *buf, size_t bufsize, dp_error *err);

#ifdef __cplusplus
}
#endif
#endif
