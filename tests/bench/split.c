/* split.c - where the error is (the sweep's "split" records): each pixel
 * classed by what its camera samples meet, and an image's mean squared error
 * per class (bench.h). */
#include "bench.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Where the error is: agg[i] = BH_SPLIT_AGGREGATE for the pixels whose camera
 * samples all meet the aggregate itself (the scene without its "ground"
 * entries, traced with the sweep's camera samples), BH_SPLIT_EDGE where some do,
 * BH_SPLIT_REST where none does (the ground, and the sky). On the aggregate a
 * shading point's occlusion rays start inside it, with cones too narrow to stop
 * at any node nearby. Fills count[] per class; returns 1, 0 for a scene
 * without a ground (no split is reported), -1 on an error. */
int bh_aggregate_pixels(const dp_render_params *p, const char *text, size_t len, const char *path, unsigned char *agg,
                        long count[BH_SPLIT_CLASSES])
{
    cJSON *root = cJSON_ParseWithLength(text, len);
    cJSON *geo = root ? cJSON_GetObjectItemCaseSensitive(root, "geometry") : NULL;
    int dropped = 0;
    for (cJSON *g = geo ? geo->child : NULL, *next; g; g = next) {
        next = g->next;
        const cJSON *kind = cJSON_GetObjectItemCaseSensitive(g, "procedural");
        if (cJSON_IsString(kind) && !strcmp(kind->valuestring, "ground")) {
            cJSON_Delete(cJSON_DetachItemViaPointer(geo, g));
            dropped++;
        }
    }
    char *alone = dropped ? cJSON_PrintUnformatted(root) : NULL;
    cJSON_Delete(root);
    if (!dropped)
        return 0;
    dp_error err;
    dp_scene *g = alone ? dp_scene_parse_as_file(alone, strlen(alone), path, &err) : NULL;
    free(alone);
    size_t n = (size_t)p->width * (size_t)p->height;
    float *frac = malloc(n * sizeof *frac);
    int rc = -1;
    if (g && frac && dp_scene_build(g, p->threads, &err) == DP_OK) {
        bh_camera_coverage(g, p, frac);
        for (int c = 0; c < BH_SPLIT_CLASSES; c++)
            count[c] = 0;
        for (size_t i = 0; i < n; i++) {
            agg[i] = frac[i] == 1.0f ? BH_SPLIT_AGGREGATE : frac[i] > 0.0f ? BH_SPLIT_EDGE : BH_SPLIT_REST;
            count[agg[i]]++;
        }
        rc = 1;
    } else {
        fprintf(stderr, "sweep: the aggregate alone: %s\n", g || alone ? err.message : "out of memory");
    }
    free(frac);
    dp_scene_free(g);
    return rc;
}

/* The mean squared error of px against ref over the pixels where agg[i] ==
 * which, less the reference's own noise there (var[i]: the variance of pixel
 * i's reference, from its two halves). */
double bh_region_mse(const float *px, const float *ref, const float *var, const unsigned char *agg, int which,
                     size_t n)
{
    double sum = 0.0;
    size_t k = 0;
    for (size_t i = 0; i < n; i++)
        if (agg[i] == which) {
            double d = (double)px[i] - ref[i];
            sum += d * d - var[i];
            k++;
        }
    return k ? fmax(0.0, sum / (double)k) : NAN;
}
