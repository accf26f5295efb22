/* imgstat.c - compares two single-channel images: `imgstat TEST.exr REF.exr`
 * prints {"mae":..,"rmse":..,"bias":..,"max":..,"mean_test":..,"mean_ref":..}
 * (bias = mean(test - ref)). Used by the benchmarks and by hand. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "core/io/image.h"

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: imgstat TEST REF\n");
        return 2;
    }
    int w[2], h[2], c[2];
    float *px[2];
    dp_error err;
    for (int i = 0; i < 2; i++)
        if (dp_image_read(argv[1 + i], &w[i], &h[i], &c[i], &px[i], &err) != DP_OK) {
            fprintf(stderr, "imgstat: %s\n", err.message);
            return 1;
        }
    if (w[0] != w[1] || h[0] != h[1] || c[0] != c[1]) {
        fprintf(stderr, "imgstat: sizes differ\n");
        return 1;
    }
    size_t n = (size_t)w[0] * (size_t)h[0] * (size_t)c[0];
    double sa = 0, s2 = 0, sb = 0, mx = 0, m0 = 0, m1 = 0;
    for (size_t i = 0; i < n; i++) {
        double d = (double)px[0][i] - (double)px[1][i];
        sa += fabs(d);
        s2 += d * d;
        sb += d;
        mx = fabs(d) > mx ? fabs(d) : mx;
        m0 += px[0][i];
        m1 += px[1][i];
    }
    printf("{\"mae\":%.6f,\"rmse\":%.6f,\"bias\":%.6f,\"max\":%.6f,\"mean_test\":%.6f,\"mean_ref\":%.6f}\n", sa / n,
           sqrt(s2 / n), sb / n, mx, m0 / n, m1 / n);
    free(px[0]);
    free(px[1]);
    return 0;
}
