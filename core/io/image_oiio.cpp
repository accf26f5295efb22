/* image_oiio.cpp - the OpenImageIO module (image_oiio.h): PNG, EXR and TIFF
 * encoding and every image read, over OpenImageIO 2.4, built into
 * build/libdapple_oiio.so and loaded by core/io/image.c on first use.
 *
 * OIIO is a C++ library, so every exception and OIIO type
 * stays on this side of the extern "C" line. Files are encoded in memory (image.c
 * writes them); the caller's image is already checked (image.c's check()). */
#include "image_oiio.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include <strings.h>
#include <unistd.h>

using namespace OIIO;

namespace {

/* One image to write, as passed in by the caller. */
struct Img {
    dp_image_format fmt;
    int w, h, c, nmeta;
    const float *px;
    const dp_kv *meta;
    size_t n; /* samples: w * h * c */
};

/* Linear value to an 8-bit sRGB code; NaN and negatives give 0. */
unsigned char srgb_encode(float v)
{
    if (!(v > 0.0f))
        return 0;
    if (v >= 1.0f)
        return 255;
    float s = v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
    return (unsigned char)(s * 255.0f + 0.5f);
}

/* Linear value of each 8-bit sRGB code, as a table so a read decodes the exact code written. */
const float *srgb_decode_table()
{
    static const std::vector<float> table = [] {
        std::vector<float> t(256);
        for (int i = 0; i < 256; i++) {
            double s = i / 255.0;
            t[i] = (float)(s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4));
        }
        return t;
    }();
    return table.data();
}

/* Alpha channel index for a channel count, or -1; alpha never gets the sRGB curve. */
int alpha_index(int c) { return c == 4 ? 3 : c == 2 ? 1 : -1; }

/* Writes through a created OIIO writer to name, or to proxy if non-NULL. */
dp_status write_oiio(ImageOutput &out, const std::string &name, const Img &im, Filesystem::IOProxy *proxy,
                     dp_error *err)
{
    bool png = im.fmt == DP_IMG_PNG;
    ImageSpec spec(im.w, im.h, im.c, png ? TypeDesc::UINT8 : TypeDesc::FLOAT);
    static const char *const names[4][4] = {{"Y"}, {"Y", "A"}, {"R", "G", "B"}, {"R", "G", "B", "A"}};
    spec.channelnames.assign(names[im.c - 1], names[im.c - 1] + im.c);
    spec.alpha_channel = alpha_index(im.c);
    // Caller metadata goes first so that it cannot override the attributes defining the encoding.
    for (int i = 0; i < im.nmeta; i++)
        spec.attribute(im.meta[i].key, im.meta[i].value);
    // OIIO's TIFF writer drops custom keys; the description tag keeps them, one "key=value" a line.
    if (im.fmt == DP_IMG_TIFF && im.nmeta > 0 && !spec.find_attribute("ImageDescription")) {
        std::string desc;
        for (int i = 0; i < im.nmeta; i++)
            desc += std::string(im.meta[i].key) + "=" + im.meta[i].value + "\n";
        spec.attribute("ImageDescription", desc);
    }
    // EXR and TIFF get the current time unless DateTime is set; an empty one is dropped, which
    // keeps output reproducible (and encode equal to write). Callers may still pass their own.
    if (!png && !spec.find_attribute("DateTime"))
        spec.attribute("DateTime", "");
    std::vector<unsigned char> codes;
    if (png) {
        spec.attribute("oiio:ColorSpace", "sRGB");
        spec.attribute("oiio:UnassociatedAlpha", 1); // else OIIO un-premultiplies on write
        codes.resize(im.n);
        for (size_t i = 0; i < im.n; i++)
            codes[i] = (int)(i % (size_t)im.c) == spec.alpha_channel
                           ? (unsigned char)(std::fmin(std::fmax(im.px[i], 0.0f), 1.0f) * 255.0f + 0.5f)
                           : srgb_encode(im.px[i]);
    }
    if (proxy)
        spec.attribute("oiio:ioproxy", TypeDesc::PTR, &proxy);
    if (!out.open(name, spec))
        return dp_fail(err, DP_ERR_IO, "output", "cannot open %s: %s", name.c_str(), out.geterror().c_str());
    bool ok = png ? out.write_image(TypeDesc::UINT8, codes.data()) : out.write_image(TypeDesc::FLOAT, im.px);
    ok = out.close() && ok;
    return ok ? DP_OK
              : dp_fail(err, DP_ERR_IO, "output", "cannot write %s: %s", name.c_str(), out.geterror().c_str());
}

/* Unlinks the named file on every way out of a scope. */
struct TempFile {
    std::string path;
    ~TempFile() { if (!path.empty()) unlink(path.c_str()); }
};

/* The complete file for a checked image: through an OIIO ioproxy where the writer supports one,
 * else through a mkstemp file in /tmp that is always removed. */
dp_status encode_bytes(const Img &im, std::vector<unsigned char> &bytes, dp_error *err)
{
    auto io = ImageOutput::create(im.fmt == DP_IMG_PNG ? "png" : im.fmt == DP_IMG_EXR ? "openexr" : "tiff");
    if (!io)
        return dp_fail(err, DP_ERR_IO, "output", "no writer: %s", OIIO::geterror().c_str());
    if (io->supports("ioproxy")) {
        Filesystem::IOVecOutput proxy(bytes);
        return write_oiio(*io, std::string("dapple.") + io->format_name(), im, &proxy, err);
    }
    char name[] = "/tmp/dapple-XXXXXX";
    int fd = mkstemp(name);
    if (fd < 0)
        return dp_fail(err, DP_ERR_IO, "output", "cannot create a temporary file");
    close(fd);
    TempFile tmp{name};
    dp_status st = write_oiio(*io, tmp.path, im, nullptr, err);
    if (st != DP_OK)
        return st;
    uint64_t size = Filesystem::file_size(name);
    bytes.resize(size == (uint64_t)-1 ? 0 : (size_t)size);
    if (bytes.empty() || Filesystem::read_bytes(name, bytes.data(), bytes.size()) != bytes.size())
        return dp_fail(err, DP_ERR_IO, "output", "cannot read back %s", name);
    return DP_OK;
}

/* Maps the exception being handled to a status, so that none crosses into C. */
dp_status caught(dp_error *err, const char *field)
{
    try {
        throw;
    } catch (const std::bad_alloc &) {
        return dp_fail(err, DP_ERR_NOMEM, field, "out of memory in image code");
    } catch (const std::exception &e) {
        return dp_fail(err, DP_ERR_IO, field, "image library error: %s", e.what());
    } catch (...) {
        return dp_fail(err, DP_ERR_INTERNAL, field, "unknown exception in image code");
    }
}

/* PNG, EXR or TIFF bytes of a checked image (image_oiio.h). */
dp_status oiio_encode(dp_image_format fmt, int width, int height, int channels, const float *pixels,
                      const dp_kv *meta, int nmeta, unsigned char **out, size_t *outlen, dp_error *err)
{
    Img im = {fmt, width, height, channels, nmeta, pixels, meta, (size_t)width * (size_t)height * (size_t)channels};
    try {
        std::vector<unsigned char> bytes;
        dp_status st = encode_bytes(im, bytes, err);
        if (st != DP_OK)
            return st;
        if (!(*out = (unsigned char *)malloc(bytes.size())))
            return dp_fail(err, DP_ERR_NOMEM, "output", "out of memory for %zu bytes", bytes.size());
        memcpy(*out, bytes.data(), bytes.size());
        *outlen = bytes.size();
        return DP_OK;
    } catch (...) {
        return caught(err, "output");
    }
}

/* Reads subimage 0 as float; only 8-bit PNG is taken as sRGB-encoded, other input as linear. */
dp_status oiio_read(const char *path, int *width, int *height, int *channels, float **pixels, dp_error *err)
{
    float *px = nullptr;
    try {
        if (!path || !width || !height || !channels || !pixels)
            return dp_fail(err, DP_ERR_INVALID, "input", "missing argument");
        *pixels = nullptr;
        ImageSpec config; // keep alpha as stored, mirroring the write side (OIIO premultiplies PNG)
        config.attribute("oiio:UnassociatedAlpha", 1);
        auto in = ImageInput::open(path, &config);
        if (!in)
            return dp_fail(err, DP_ERR_IO, "input", "cannot open %s: %s", path, OIIO::geterror().c_str());
        const ImageSpec &spec = in->spec();
        int w = spec.width, h = spec.height, c = spec.nchannels;
        if (w <= 0 || h <= 0 || c <= 0 || spec.depth != 1 ||
            (size_t)w > SIZE_MAX / sizeof(float) / (size_t)c / (size_t)h)
            return dp_fail(err, DP_ERR_IO, "input", "%s has unusable size %dx%dx%d", path, w, h, c);
        size_t n = (size_t)w * (size_t)h * (size_t)c;
        if (!(px = (float *)malloc(n * sizeof(float))))
            return dp_fail(err, DP_ERR_NOMEM, "input", "out of memory for %dx%dx%d image", w, h, c);
        if (!in->read_image(0, 0, 0, c, TypeDesc::FLOAT, px)) {
            std::string msg = in->geterror();
            free(px);
            px = nullptr;
            return dp_fail(err, DP_ERR_IO, "input", "cannot read %s: %s", path, msg.c_str());
        }
        if (!strcmp(in->format_name(), "png") && spec.format == TypeDesc::UINT8) {
            // Recover each code from OIIO's code*(1/255) and decode it exactly; alpha is linear and
            // gets code/255.0f, which OIIO's multiply misses by an ulp.
            const float *lut = srgb_decode_table();
            for (size_t i = 0; i < n; i++) {
                long code = std::lrint(std::fmin(std::fmax(px[i], 0.0f), 1.0f) * 255.0f);
                px[i] = (int)(i % (size_t)c) == spec.alpha_channel ? code / 255.0f : lut[code];
            }
        }
        in->close();
        *width = w;
        *height = h;
        *channels = c;
        *pixels = px;
        return DP_OK;
    } catch (...) {
        free(px);
        return caught(err, "input");
    }
}

/* One channel of an image in memory; see image.h. */
dp_status oiio_decode_channel(const void *data, size_t size, const char *name, int channel, int need_alpha,
                              unsigned max_side, size_t max_texels, int *w, int *h, float **values, const char *field,
                              dp_error *err)
{
    float *px = nullptr;
    try {
        *values = nullptr;
        const char *slash = strrchr(name, '/');
        const char *dot = strrchr(slash ? slash + 1 : name, '.');
        std::string ext = dot ? dot + 1 : "";
        Filesystem::IOMemReader mem(data, size);
        ImageSpec config; // alpha as stored: coverage is never premultiplied
        config.attribute("oiio:UnassociatedAlpha", 1);
        void *proxy = &mem;
        config.attribute("oiio:ioproxy", TypeDesc::PTR, &proxy);
        auto in = ext.empty() ? nullptr : ImageInput::create(ext, false, &config);
        if (!in || !in->supports("ioproxy"))
            return dp_fail(err, DP_ERR_INVALID, field, "%s: not an image format that can be read (%s)", name,
                           ext.empty() ? "no extension" : ext.c_str());
        ImageSpec spec;
        if (!in->open(name, spec, config))
            return dp_fail(err, DP_ERR_INVALID, field, "%s: cannot decode the image: %s", name,
                           in->geterror().c_str());
        int c = spec.nchannels;
        if (spec.width <= 0 || spec.height <= 0 || c <= 0 || spec.depth != 1)
            return dp_fail(err, DP_ERR_INVALID, field, "%s has unusable size %dx%dx%d", name, spec.width,
                           spec.height, c);
        if ((unsigned)spec.width > max_side || (unsigned)spec.height > max_side ||
            (size_t)spec.width * (size_t)spec.height > max_texels)
            return dp_fail(err, DP_ERR_TOO_LARGE, field, "%s is %dx%d; textures may be at most %ux%u and %zu texels",
                           name, spec.width, spec.height, max_side, max_side, max_texels);
        int alpha = spec.alpha_channel >= 0 && spec.alpha_channel < c ? spec.alpha_channel
                    : (c == 2 || c == 4)                               ? c - 1
                                                                      : -1;
        if (need_alpha && alpha < 0) {
            in->close();
            return DP_OK;
        }
        int ch = channel >= 0 ? channel : alpha >= 0 ? alpha : c - 1;
        if (ch >= c)
            return dp_fail(err, DP_ERR_INVALID, field, "%s has %d channels; channel %d does not exist", name, c, ch);
        size_t n = (size_t)spec.width * (size_t)spec.height;
        if (!(px = (float *)malloc(n * sizeof(float))))
            return dp_fail(err, DP_ERR_NOMEM, field, "out of memory for a %dx%d texture", spec.width, spec.height);
        if (!in->read_image(0, 0, ch, ch + 1, TypeDesc::FLOAT, px)) {
            std::string msg = in->geterror();
            free(px);
            return dp_fail(err, DP_ERR_INVALID, field, "%s: cannot decode the image: %s", name, msg.c_str());
        }
        bool eight = spec.channelformat(ch) == TypeDesc::UINT8;
        for (size_t i = 0; i < n; i++) {
            float v = std::fmin(std::fmax(px[i], 0.0f), 1.0f); // NaN becomes 0 too
            px[i] = eight ? std::lrint(v * 255.0f) / 255.0f : (v == v ? v : 0.0f);
        }
        in->close();
        *w = spec.width;
        *h = spec.height;
        *values = px;
        return DP_OK;
    } catch (...) {
        free(px);
        return caught(err, field);
    }
}

/* Exact (case-sensitive) key; non-string attributes come formatted by OIIO. A value that does not
 * fit is DP_ERR_INVALID rather than silently cut (buf still holds the truncated text). */
dp_status oiio_read_meta(const char *path, const char *key, char *buf, size_t bufsize, dp_error *err)
{
    try {
        if (!path || !key || !buf || bufsize == 0)
            return dp_fail(err, DP_ERR_INVALID, "input", "missing argument");
        buf[0] = '\0';
        auto in = ImageInput::open(path);
        if (!in)
            return dp_fail(err, DP_ERR_IO, "input", "cannot open %s: %s", path, OIIO::geterror().c_str());
        const ParamValue *p = in->spec().find_attribute(key, TypeDesc::UNKNOWN, true);
        if (!p)
            return dp_fail(err, DP_ERR_INVALID, "input", "%s has no metadata \"%s\"", path, key);
        std::string v = p->type() == TypeDesc::STRING ? p->get_ustring().string() : p->get_string();
        snprintf(buf, bufsize, "%s", v.c_str());
        if (v.size() >= bufsize)
            return dp_fail(err, DP_ERR_INVALID, "input", "metadata \"%s\" is %zu bytes, buffer holds %zu", key,
                           v.size(), bufsize - 1);
        return DP_OK;
    } catch (...) {
        return caught(err, "input");
    }
}

} // namespace

/* The module's entry point (image_oiio.h); the only symbol it exports. */
extern "C" __attribute__((visibility("default"))) const dp_oiio_api *dp_oiio_module(void)
{
    static const dp_oiio_api api = {DP_OIIO_ABI, oiio_encode, oiio_read, oiio_decode_channel, oiio_read_meta};
    return &api;
}
