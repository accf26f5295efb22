/* latency.c - `dapple_bench latency`: the in-process side of the server
 * overhead measurement. Loads and prepares a scene as `dappled serve` does,
 * then times the same small render R times through dp_render and prints the
 * latency percentiles (ms) as one JSON line, to be set against the same
 * request through HTTP (dapple_httpload); --dump FILE appends each latency. */
#include "bench.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/clock.h"
#include "core/render/lambda_auto.h"

#define LAT_MAX_REQUESTS 100000

/* qsort order for doubles, ascending. */
static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The q-quantile of sorted v[0..n) (nearest rank, as dapple_httpload). */
static double quantile(const double *v, int n, double q)
{
    int k = (int)ceil(q * n) - 1;
    return v[k < 0 ? 0 : (k >= n ? n - 1 : k)];
}

int bh_cmd_latency(int argc, char **argv)
{
    const char *scene = NULL, *mode = "prefiltered", *effect = "ao", *dump = NULL;
    int w = 64, h = 64, spp = 1, rays = 4, threads = 2, requests = 50;
    for (int i = 0; i + 1 < argc; i += 2) {
        const char *k = argv[i], *v = argv[i + 1];
        if (!strcmp(k, "--scene")) scene = v;
        else if (!strcmp(k, "--mode")) mode = v;
        else if (!strcmp(k, "--effect")) effect = v;
        else if (!strcmp(k, "--width")) w = atoi(v);
        else if (!strcmp(k, "--height")) h = atoi(v);
        else if (!strcmp(k, "--spp")) spp = atoi(v);
        else if (!strcmp(k, "--rays")) rays = atoi(v);
        else if (!strcmp(k, "--threads")) threads = atoi(v);
        else if (!strcmp(k, "--requests")) requests = atoi(v);
        else if (!strcmp(k, "--dump")) dump = v;
    }
    if (!scene || requests < 1 || requests > LAT_MAX_REQUESTS || dp_effect_from_name(effect) < 0) {
        fprintf(stderr, "usage: dapple_bench latency --scene FILE.json [--effect ao --mode prefiltered --width 64 "
                        "--height 64 --spp 1 --rays 4 --threads 2 --requests 50 --dump FILE]\n");
        return 2;
    }
    dp_error err;
    dp_scene *s = dp_scene_load_file(scene, &err);
    if (!s || dp_scene_prepare(s, threads, NULL, &err) != DP_OK) {
        fprintf(stderr, "latency: %s\n", err.message);
        dp_scene_free(s);
        return 1;
    }
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = dp_effect_from_name(effect);
    p.mode = strcmp(mode, "ordinary") ? DP_MODE_PREFILTERED : DP_MODE_ORDINARY;
    p.width = w, p.height = h, p.spp = spp, p.rays = rays, p.threads = threads;
    float *px = malloc((size_t)w * (size_t)h * sizeof *px);
    double *ms = malloc((size_t)requests * sizeof *ms), sum = 0;
    int rc = 1;
    if (!px || !ms)
        goto done;
    dp_lambda_auto_prepare(s, threads); /* the default lambda's calibrations: once per scene and effect, before the timing */
    for (int i = 0; i < requests; i++) {
        double t0 = dp_now_seconds();
        if (dp_render(s, &p, px, NULL, &err) != DP_OK) {
            fprintf(stderr, "latency: %s\n", err.message);
            goto done;
        }
        ms[i] = 1e3 * (dp_now_seconds() - t0);
        sum += ms[i];
    }
    FILE *df = dump ? fopen(dump, "a") : NULL;
    for (int i = 0; df && i < requests; i++)
        fprintf(df, "%.4f\n", ms[i]);
    if (df)
        fclose(df);
    qsort(ms, (size_t)requests, sizeof *ms, cmp_double);
    printf("{\"requests\":%d,\"mean_ms\":%.3f,\"p50_ms\":%.3f,\"p99_ms\":%.3f,\"triangles\":%u}\n", requests,
           sum / requests, quantile(ms, requests, 0.5), quantile(ms, requests, 0.99), s->bvh.ntris);
    rc = 0;
done:
    free(px);
    free(ms);
    dp_scene_free(s);
    return rc;
}
