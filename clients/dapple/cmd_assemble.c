/* cmd_assemble.c - `dapple assemble -o OUT TILE...`: one frame from the tiles
 * rendered for it (by `dapple render --nodes`, a Slurm job array of `dappled
 * render FILE.dapple --tile X,Y,W,H`, or anyone). Each tile names its window
 * and the frame's size in its own metadata (dapple:settings, written by every
 * renderer here), so tiles may come in any order; they must cover the frame
 * exactly once and agree on the channels. Floats are copied, never resampled:
 * from float tiles (EXR, TIFF) the frame holds the pixels a single render
 * with the same request would, bit for bit. In dapple-compare, the program
 * that links OpenImageIO. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/dapple.h"
#include "dapple.h"

#define DPC_SETTINGS_MAX 8192

static const char ASSEMBLE_HELP[] =
    "usage: dapple assemble -o OUT.{png,exr,tiff,pfm} TILE...\n"
    "\n"
    "Puts tiles rendered with --tile X,Y,W,H (EXR or TIFF: float pixels and the dapple:settings\n"
    "metadata naming each tile's window and the frame's size) together into one frame. The tiles\n"
    "must cover the frame exactly once. The frame's dapple:settings are the first tile's with the\n"
    "whole frame as its window. Exit 1 if a tile cannot be read, lacks its window, or the tiles do\n"
    "not cover the frame exactly once.\n";

typedef struct tile_win {
    long x, y, w, h, fw, fh;
} tile_win;

/* Reads a tile's window and frame size from its settings. Returns 0, or -1. */
static int tile_window(const char *settings, tile_win *t)
{
    cJSON *j = cJSON_Parse(settings);
    const cJSON *tl = cJSON_GetObjectItemCaseSensitive(j, "tile");
    int ok = cJSON_IsArray(tl) && cJSON_GetArraySize(tl) == 4;
    long v[4] = {0};
    for (int i = 0; ok && i < 4; i++) {
        const cJSON *e = cJSON_GetArrayItem(tl, i);
        ok = cJSON_IsNumber(e) && e->valuedouble >= 0 && e->valuedouble <= 1e6;
        v[i] = ok ? (long)e->valuedouble : 0;
    }
    const cJSON *jw = cJSON_GetObjectItemCaseSensitive(j, "width"), *jh = cJSON_GetObjectItemCaseSensitive(j, "height");
    double fw = cJSON_IsNumber(jw) ? jw->valuedouble : 0, fh = cJSON_IsNumber(jh) ? jh->valuedouble : 0;
    ok = ok && fw >= 1 && fw <= 1e6 && fh >= 1 && fh <= 1e6;
    cJSON_Delete(j);
    if (!ok)
        return -1;
    *t = (tile_win){v[0], v[1], v[2], v[3], (long)fw, (long)fh};
    return t->w > 0 && t->h > 0 && t->x + t->w <= t->fw && t->y + t->h <= t->fh ? 0 : -1;
}

/* The first tile's settings with the whole frame as its window (malloc'ed), or NULL. */
static char *frame_settings(const char *settings, long fw, long fh)
{
    cJSON *j = cJSON_Parse(settings);
    if (!j)
        return NULL;
    cJSON_DeleteItemFromObjectCaseSensitive(j, "tile");
    double win[4] = {0, 0, (double)fw, (double)fh};
    cJSON_AddItemToObject(j, "tile", cJSON_CreateDoubleArray(win, 4));
    char *t = cJSON_PrintUnformatted(j);
    cJSON_Delete(j);
    return t;
}

static int on_asm_opt(int c, const char *arg, void *ud)
{
    if (c != 'o')
        return -1;
    *(const char **)ud = arg;
    return 0;
}

int dpc_cmd_assemble(dpc_opts *o, int argc, char **argv)
{
    const char *out = NULL;
    static const struct option more[] = {{"out", required_argument, NULL, 'o'}};
    int pr = dpc_parse_opts(o, "assemble", ASSEMBLE_HELP, argc, argv, more, 1, "ho:", on_asm_opt, &out);
    if (pr)
        return pr - 1;
    if (!out || optind >= argc)
        return dpc_usage_error("assemble", "needs -o OUT and at least one tile");
    dp_image_format fmt = dp_image_format_from_path(out);
    if (fmt == DP_IMG_UNKNOWN)
        return dpc_usage_error("assemble", "cannot tell the format of '%s': use .png, .exr, .tiff or .pfm", out);
    int rc = DPC_EXIT_REFUSED, channels = 0;
    float *frame = NULL;
    unsigned char *covered = NULL;
    char *first = NULL, *settings = malloc(DPC_SETTINGS_MAX);
    tile_win fr = {0};
    for (int i = optind; i < argc && settings; i++) {
        dp_error err;
        dp_error_clear(&err);
        tile_win t;
        if (dp_image_read_meta(argv[i], "dapple:settings", settings, DPC_SETTINGS_MAX, &err) != DP_OK ||
            tile_window(settings, &t) != 0) {
            fprintf(stderr, "dapple assemble: %s names no tile window (dapple:settings): %s\n", argv[i],
                    err.code != DP_OK ? err.message : "no \"tile\" and frame size in it");
            goto done;
        }
        int w, h, c;
        float *px;
        if (dp_image_read(argv[i], &w, &h, &c, &px, &err) != DP_OK) {
            fprintf(stderr, "dapple assemble: %s\n", err.message);
            goto done;
        }
        if (!frame) {
            fr = t;
            channels = c;
            frame = calloc((size_t)t.fw * (size_t)t.fh * (size_t)c, sizeof *frame);
            covered = calloc((size_t)t.fw * (size_t)t.fh, 1);
            first = strdup(settings);
            if (!frame || !covered || !first) {
                free(px);
                fprintf(stderr, "dapple assemble: out of memory for a %ldx%ld frame\n", t.fw, t.fh);
                goto done;
            }
        }
        if (w != t.w || h != t.h || c != channels || t.fw != fr.fw || t.fh != fr.fh) {
            free(px);
            fprintf(stderr, "dapple assemble: %s is %dx%d with %d channel(s), its window %ldx%ld of a %ldx%ld "
                    "frame: it does not fit the first tile's %ldx%ld frame of %d channel(s)\n", argv[i], w, h, c,
                    t.w, t.h, t.fw, t.fh, fr.fw, fr.fh, channels);
            goto done;
        }
        for (long y = 0; y < t.h; y++) {
            size_t row = (size_t)(t.y + y) * (size_t)fr.fw + (size_t)t.x;
            for (long x = 0; x < t.w; x++)
                if (covered[row + (size_t)x]++) {
                    free(px);
                    fprintf(stderr, "dapple assemble: %s overlaps another tile at pixel %ld,%ld\n", argv[i],
                            t.x + x, t.y + y);
                    goto done;
                }
            memcpy(frame + row * (size_t)c, px + (size_t)y * (size_t)t.w * (size_t)c,
                   (size_t)t.w * (size_t)c * sizeof *frame);
        }
        free(px);
    }
    for (size_t i = 0; frame && i < (size_t)fr.fw * (size_t)fr.fh; i++)
        if (!covered[i]) {
            fprintf(stderr, "dapple assemble: pixel %zu,%zu is in no tile\n", i % (size_t)fr.fw, i / (size_t)fr.fw);
            goto done;
        }
    if (frame) {
        char *fs = frame_settings(first, fr.fw, fr.fh);
        dp_kv meta[] = {{"dapple:settings", fs ? fs : first}};
        dp_error err;
        dp_error_clear(&err);
        if (dp_image_write(out, fmt, (int)fr.fw, (int)fr.fh, channels, frame, meta, 1, &err) != DP_OK)
            fprintf(stderr, "dapple assemble: %s\n", err.message);
        else {
            rc = DPC_EXIT_OK;
            if (!o->quiet && !o->json)
                printf("wrote %s (%ldx%ld, %d tile%s)\n", out, fr.fw, fr.fh, argc - optind, argc - optind == 1 ? "" : "s");
        }
        free(fs);
    }
done:
    free(frame);
    free(covered);
    free(first);
    free(settings);
    return rc;
}
