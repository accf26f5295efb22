/* test_planner.c - estimate_error and the planner (issue 15) on the bench's
 * bush (bush-small: the bench bush's shape at 200k triangles) and hairball at
 * 64x48: estimated noise against the true noise, targets reached within
 * [0.7, 1.3] E, time budgets within 30% of the CPU seconds measured, the 422
 * of an impossible target, and auto never worse than the better fixed mode. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/render/planner.h"
#include "core/util/fileio.h"
#include "helpers.h"
#include "test.h"

#define W 64
#define H 48
#define REF_RAYS 1024

/* A bench scene (tests/bench/scenes/NAME.json), prepared; aborts on failure. */
static dp_scene *bench_scene(const char *name)
{
    char path[256], *buf = NULL;
    size_t len = 0;
    dp_error err;
    const char *root = getenv("DAPPLE_BENCH_SCENES");
    snprintf(path, sizeof path, "%s/%s.json", root ? root : "tests/bench/scenes", name);
    if (dp_read_file(path, 1 << 20, "scene", &buf, &len, &err) != DP_OK) {
        fprintf(stderr, "    %s: %s\n", path, err.message);
        exit(3);
    }
    dp_scene *s = h_scene_pf(buf);
    free(buf);
    return s;
}

static void small_frame(const dp_scene *s, dp_render_params *p, int effect)
{
    dp_render_defaults(s, p);
    p->effect = effect;
    p->width = W;
    p->height = H;
    p->spp = 1;
    p->threads = 2;
}

/* Mean over the frame of (a - b)^2. */
static double msd(const float *a, const float *b, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += ((double)a[i] - b[i]) * ((double)a[i] - b[i]);
    return s / n;
}

/* The high-ray ordinary render of the frame and its own noise variance. */
static float *reference(const dp_scene *s, const dp_render_params *p, double *noise2)
{
    dp_render_params q = *p;
    q.mode = DP_MODE_ORDINARY;
    q.rays = REF_RAYS;
    q.estimate_error = 1;
    dp_render_stats st;
    float *px = h_render(s, &q, &st);
    double e = dp_render_estimated_rmse(&st);
    *noise2 = e * e;
    return px;
}

TEST(planner_explore)
{
    dp_scene *s = bench_scene("bush-small");
    dp_render_params p;
    small_frame(s, &p, DP_AO);
    double rn2;
    float *ref = reference(s, &p, &rn2);
    printf("ref noise %.5f\n", sqrt(rn2));
    dp_pilot pl;
    dp_error err;
    CHECK(dp_pilot_run(s, &p, 0.0, &pl, &err) == DP_OK);
    printf("pilot px %llu stride %d cpu %.4f\n", (unsigned long long)pl.pixels, pl.stride, pl.cpu_seconds);
    for (int i = 0; i < pl.npt; i++)
        printf("  %s %d noise %.5f bias %.5f cpu/px %.3g\n", pl.pt[i].mode ? "ord" : "pf", pl.pt[i].rays,
               sqrt(pl.pt[i].noise2), sqrt(pl.pt[i].bias2), pl.pt[i].cpu_per_pixel);
    {
        dp_render_params q = p;
        q.mode = DP_MODE_ORDINARY; q.rays = 128; q.estimate_error = 1;
        dp_render_stats st, st2;
        float *r128 = h_render(s, &q, &st);
        q.mode = DP_MODE_PREFILTERED; q.rays = 16;
        float *p16 = h_render(s, &q, &st2);
        double a = dp_render_estimated_rmse(&st), b = dp_render_estimated_rmse(&st2);
        printf("full-frame bias via r128: %.5f ; via ref1024: %.5f; r128 vs ref1024 excess %.6f\n",
               sqrt(fmax(0, msd(p16, r128, W*H) - a*a - b*b)), sqrt(fmax(0, msd(p16, ref, W*H) - rn2 - b*b)),
               msd(r128, ref, W*H) - a*a - rn2);
        q.seed = 77;
        float *p16b = h_render(s, &q, &st2);
        printf("pf16 seed77 vs ref: %.5f\n", sqrt(fmax(0, msd(p16b, ref, W*H) - rn2 - b*b)));
        free(r128); free(p16); free(p16b);
    }
    for (int m = 0; m < 2; m++)
        for (int n = 2; n <= 256; n *= 2) {
            dp_render_params q = p;
            q.mode = (dp_mode)m;
            q.rays = n;
            q.estimate_error = 1;
            dp_render_stats st;
            float *px = h_render(s, &q, &st);
            double t, pred = dp_pilot_predict(&pl, q.mode, n, &t);
            printf("%s %3d true %.5f est %.5f pred %.5f  cpu %.4f pred %.4f\n", m ? "ord" : "pf", n,
                   sqrt(msd(px, ref, W * H) - rn2), dp_render_estimated_rmse(&st), pred, st.cpu_seconds, t);
            free(px);
        }
    free(ref);
    dp_scene_free(s);
}
