/* image_oiio.h - what core/io/image.c asks of the OpenImageIO module
 * (image_oiio.cpp), inside core/io only.
 *
 * OpenImageIO brings some 260 shared libraries, and loading them took 0.37 s
 * of every dappled start on the AMD EPYC VM, whether or not the process ever
 * reads or writes an image. So image_oiio.cpp is built into its own module,
 * build/libdapple_oiio.so, which image.c loads (dlopen) the first time an
 * image needs it: PNG, EXR or TIFF output, any image read, a texture. PFM
 * output and everything else a process does need no module. A program linked
 * with image_oiio.cpp itself (the fuzz targets) defines DP_IMAGE_LINKED when
 * compiling image.c, which then calls it directly. */
#ifndef DP_IMAGE_OIIO_H
#define DP_IMAGE_OIIO_H

#include "image.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Bumped whenever this table changes: a module built from other sources is refused. */
#define DP_OIIO_ABI 1

typedef struct dp_oiio_api {
    int abi; /* DP_OIIO_ABI */
    /* The whole file for a checked PNG, EXR or TIFF image (image.c validates
     * sizes, channels and metadata first) into a malloc'ed buffer. */
    dp_status (*encode)(dp_image_format fmt, int width, int height, int channels, const float *pixels,
                        const dp_kv *meta, int nmeta, unsigned char **out, size_t *outlen, dp_error *err);
    /* image.h's dp_image_read, dp_image_decode_channel and dp_image_read_meta. */
    dp_status (*read)(const char *path, int *width, int *height, int *channels, float **pixels, dp_error *err);
    dp_status (*decode_channel)(const void *data, size_t size, const char *name, int channel, int need_alpha,
                                unsigned max_side, size_t max_texels, int *w, int *h, float **values,
                                const char *field, dp_error *err);
    dp_status (*read_meta)(const char *path, const char *key, char *buf, size_t bufsize, dp_error *err);
} dp_oiio_api;

/* The module's one exported symbol (DP_OIIO_ENTRY): its table. */
#define DP_OIIO_ENTRY "dp_oiio_module"
const dp_oiio_api *dp_oiio_module(void);

/* The module's file name, looked for beside the running executable first. */
#define DP_OIIO_MODULE_FILE "libdapple_oiio.so"

#ifdef __cplusplus
}
#endif
#endif
