/* helpers.c - test fixtures. */
#include "helpers.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

dp_scene *h_scene_loaded(const char *json)
{
    dp_error err;
    dp_error_clear(&err);
    dp_scene *s = dp_scene_parse(json, strlen(json), NULL, &err);
    if (!s) {
        fprintf(stderr, "    h_scene: %s: %s\n", err.field, err.message);
        exit(3);
    }
    return s;
}

dp_scene *h_scene(const char *json)
{
    dp_error err;
    dp_error_clear(&err);
    dp_scene *s = h_scene_loaded(json);
    if (dp_scene_build(s, 2, &err) != DP_OK) {
        fprintf(stderr, "    h_scene build: %s\n", err.message);
        exit(3);
    }
    return s;
}

dp_scene *h_scene_pf(const char *json)
{
    dp_scene *s = h_scene(json);
    dp_error err;
    if (dp_scene_prepare(s, 2, NULL, &err) != DP_OK) {
        fprintf(stderr, "    h_scene_pf: %s\n", err.message);
        exit(3);
    }
    return s;
}

dp_scene *h_scene_pf_keep(const char *json)
{
    dp_scene *s = h_scene(json);
    dp_error err;
    if (pf_build(&s->pf, &s->bvh, &s->prefilter.build, 2, NULL, &err) != DP_OK) {
        fprintf(stderr, "    h_scene_pf_keep: %s\n", err.message);
        exit(3);
    }
    return s;
}

dp_error h_scene_error(const char *json, const dp_load_opts *opts)
{
    dp_error err;
    dp_error_clear(&err);
    dp_scene *s = dp_scene_parse(json, strlen(json), opts, &err);
    if (s) {
        dp_scene_free(s);
        err.code = DP_OK;
    }
    return err;
}

float h_transmit(const dp_scene *s, dp_vec3 o, dp_vec3 d, float tmax)
{
    dp_ray r;
    memset(&r, 0, sizeof r);
    r.o = o;
    r.d = d;
    r.tmax = tmax;
    r.skip = DP_NO_TRI;
    return dp_trace_transmittance(&s->bvh, &r, NULL);
}

float *h_render(const dp_scene *s, const dp_render_params *p, dp_render_stats *st)
{
    int x, y, w, h;
    dp_render_window(p, &x, &y, &w, &h);
    float *px = malloc((size_t)w * (size_t)h * sizeof *px);
    dp_error err;
    dp_render_stats local;
    if (!px || dp_render(s, p, px, st ? st : &local, &err) != DP_OK) {
        fprintf(stderr, "    h_render: %s\n", px ? err.message : "out of memory");
        exit(3);
    }
    return px;
}

const char *h_data(const char *rel)
{
    static char buf[4][4096];
    static int k;
    const char *root = getenv("DAPPLE_TESTDATA");
    char *b = buf[k++ & 3];
    snprintf(b, sizeof buf[0], "%s/%s", root && root[0] ? root : "tests/data", rel);
    return b;
}

const char *h_tmpfile(const char *suffix, const char *text)
{
    static char buf[4][256];
    static int k;
    char *b = buf[k++ & 3];
    snprintf(b, sizeof buf[0], "/tmp/dapple-test-XXXXXX%s", suffix);
    int fd = mkstemps(b, (int)strlen(suffix));
    if (fd < 0) {
        perror("mkstemps");
        exit(3);
    }
    size_t n = strlen(text);
    if (write(fd, text, n) != (ssize_t)n) {
        perror("write");
        exit(3);
    }
    close(fd);
    return b;
}

double h_mean_diff(const float *a, const float *b, int n)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += (double)a[i] - b[i];
    return s / n;
}

double h_mean_abs_diff(const float *a, const float *b, int n)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += fabs((double)a[i] - b[i]);
    return s / n;
}

int h_line_across_box(dp_rng *r, dp_vec3 c, dp_vec3 d, float side, float back, const float lo[3], const float hi[3],
                      dp_ray *ray, float *t0, float *t1)
{
    dp_vec3 u = v3_norm(v3_cross(d, fabsf(d.x) < 0.9f ? v3(1, 0, 0) : v3(0, 1, 0))), w = v3_cross(d, u);
    float pu = (dp_rng_float(r) - 0.5f) * side, pw = (dp_rng_float(r) - 0.5f) * side;
    memset(ray, 0, sizeof *ray);
    ray->o = v3_add(c, v3_add(v3_add(v3_mul(u, pu), v3_mul(w, pw)), v3_mul(d, -back)));
    ray->d = d;
    ray->tmax = 100;
    return dp_ray_box(ray, lo, hi, t0, t1);
}

pf_traverse_params h_traverse(const dp_scene *s)
{
    pf_traverse_params tp = s->prefilter.traverse;
    if (tp.lambda == PF_LAMBDA_AUTO)
        tp.lambda = 1.0f;
    return tp;
}
