/* cmd_compare.c - `dapple compare A B`: how far image A is from image B, read
 * through OpenImageIO (core's dp_image_read; 8-bit sRGB PNGs back to linear).
 * RMSE and bias (mean of A - B) over every value; the 8x8-block MAE is the mean
 * absolute difference of 8x8-pixel block means, which averages noise away and
 * keeps what is systematic (a prefiltered image's bias against an ordinary one
 * shows there, its lower noise does not); max is the largest |A - B|. */
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/dapple.h"
#include "dapple.h"

#define DPC_BLOCK 8

static const char COMPARE_HELP[] =
    "usage: dapple compare A B [--json] [--max-rmse X]\n"
    "\n"
    "Compares two images of the same size (any format OpenImageIO reads: png, exr, tiff, pfm):\n"
    "RMSE, bias (mean A - B), 8x8-block MAE (mean |difference| of 8x8 block means: noise averages\n"
    "out, bias stays) and the max error, on linear values. A grey image and a colour one are\n"
    "compared on the colour one's mean of R, G, B. Exit 1 if a file cannot be read, the sizes\n"
    "differ, or the RMSE exceeds --max-rmse.\n";

typedef struct img {
    int w, h, c;
    float *px;
} img;

/* Value of pixel i as a grey image of `c` channels: itself, or the mean of R, G, B. */
static double grey(const img *m, size_t i, int as_grey)
{
    const float *p = m->px + i * (size_t)m->c;
    if (!as_grey || m->c == 1)
        return p[0];
    return m->c >= 3 ? ((double)p[0] + p[1] + p[2]) / 3.0 : p[0];
}

static int on_cmp_opt(int c, const char *arg, void *ud)
{
    if (c != 'm')
        return -1;
    char *end;
    double v = strtod(arg, &end);
    if (*end || end == arg || !(v >= 0))
        return -1;
    *(double *)ud = v;
    return 0;
}

int dpc_cmd_compare(dpc_opts *o, int argc, char **argv)
{
    double max_rmse = INFINITY;
    static const struct option more[] = {{"max-rmse", required_argument, NULL, 'm'}};
    int pr = dpc_parse_opts(o, "compare", COMPARE_HELP, argc, argv, more, 1, "h", on_cmp_opt, &max_rmse);
    if (pr)
        return pr - 1;
    if (argc - optind != 2)
        return dpc_usage_error("compare", "takes two images, A and B");
    img m[2] = {{0}};
    int rc = DPC_EXIT_OK;
    for (int i = 0; i < 2; i++) {
        dp_error err;
        dp_error_clear(&err);
        if (dp_image_read(argv[optind + i], &m[i].w, &m[i].h, &m[i].c, &m[i].px, &err) != DP_OK) {
            fprintf(stderr, "dapple compare: %s\n", err.message);
            rc = DPC_EXIT_REFUSED;
            goto done;
        }
    }
    if (m[0].w != m[1].w || m[0].h != m[1].h) {
        fprintf(stderr, "dapple compare: sizes differ: %dx%d and %dx%d\n", m[0].w, m[0].h, m[1].w, m[1].h);
        rc = DPC_EXIT_REFUSED;
        goto done;
    }
    int as_grey = m[0].c != m[1].c;
    int nc = as_grey ? 1 : m[0].c;
    size_t npix = (size_t)m[0].w * (size_t)m[0].h;
    double s2 = 0, sb = 0, mx = 0;
    for (size_t i = 0; i < npix; i++)
        for (int k = 0; k < nc; k++) {
            double a = as_grey ? grey(&m[0], i, 1) : m[0].px[i * nc + k];
            double b = as_grey ? grey(&m[1], i, 1) : m[1].px[i * nc + k];
            double d = a - b;
            s2 += d * d;
            sb += d;
            if (fabs(d) > mx)
                mx = fabs(d);
        }
    double nval = (double)npix * nc;
    double rmse = sqrt(s2 / nval), bias = sb / nval;
    /* Blocks at the right and bottom edges may be partial; each counts once. */
    double block_sum = 0;
    long nblocks = 0;
    for (int by = 0; by < m[0].h; by += DPC_BLOCK)
        for (int bx = 0; bx < m[0].w; bx += DPC_BLOCK)
            for (int k = 0; k < nc; k++) {
                double d = 0;
                int n = 0;
                for (int y = by; y < by + DPC_BLOCK && y < m[0].h; y++)
                    for (int x = bx; x < bx + DPC_BLOCK && x < m[0].w; x++) {
                        size_t i = (size_t)y * m[0].w + x;
                        double a = as_grey ? grey(&m[0], i, 1) : m[0].px[i * nc + k];
                        double b = as_grey ? grey(&m[1], i, 1) : m[1].px[i * nc + k];
                        d += a - b;
                        n++;
                    }
                block_sum += fabs(d / n);
                nblocks++;
            }
    double block_mae = block_sum / (double)nblocks;
    if (o->json)
        printf("{\"width\":%d,\"height\":%d,\"channels\":%d,\"rmse\":%.9g,\"bias\":%.9g,\"block8_mae\":%.9g,"
               "\"max\":%.9g}\n",
               m[0].w, m[0].h, nc, rmse, bias, block_mae, mx);
    else if (!o->quiet)
        printf("%dx%d, %d channel%s\nrmse        %.6g\nbias        %+.6g\nblock8_mae  %.6g\nmax         %.6g\n",
               m[0].w, m[0].h, nc, nc == 1 ? "" : "s", rmse, bias, block_mae, mx);
    if (rmse > max_rmse) {
        fprintf(stderr, "dapple compare: rmse %.6g exceeds --max-rmse %g\n", rmse, max_rmse);
        rc = DPC_EXIT_REFUSED;
    }
done:
    free(m[0].px);
    free(m[1].px);
    return rc;
}
