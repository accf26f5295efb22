/* handle.c - the dp_scene handle: its reference count, its destruction and
 * the accessors that api/ and server/ read a scene through (its inside is
 * scene_impl.h). */
#include <assert.h>
#include <stdlib.h>

#include "core/util/fileio.h"
#include "scene_impl.h"

dp_scene *dp_scene_retain(dp_scene *s)
{
    int before = atomic_fetch_add(&s->refs, 1);
    assert(before > 0); /* a scene already freed cannot be retained */
    (void)before;
    return s;
}

void dp_scene_destroy(dp_scene *s)
{
    if (!s)
        return;
    dp_trilist_free(&s->geom);
    if (s->backing) {
        /* in the file's bytes: only bvh.tris is the scene's own */
        s->bvh.wide.nodes = NULL;
        s->bvh.wide.folded = NULL;
        s->bvh.wide.blocks = NULL;
        s->bvh.wide.sub = NULL;
        s->pf.alpha8 = NULL;
        s->pf.sh = NULL;
        s->pf.flags = NULL;
        s->pf.height = NULL;
        s->pf.stopw = NULL;
    }
    bvh_free(&s->bvh);
    pf_free(&s->pf);
    dp_alpha_free(&s->alpha);
    if (s->backing_mapped)
        dp_unmap_file(s->backing, s->backing_bytes);
    else
        free(s->backing);
    pthread_mutex_destroy(&s->lambda_lock);
    free(s);
}

void dp_scene_release(dp_scene *s)
{
    if (!s)
        return;
    int before = atomic_fetch_sub(&s->refs, 1);
    assert(before > 0);
    if (before == 1)
        dp_scene_destroy(s);
}

void dp_scene_free(dp_scene *s) { dp_scene_release(s); }

void dp_scene_get_stats(const dp_scene *s, dp_scene_stats *out)
{
    *out = (dp_scene_stats){
        .triangles = s->geom.count,
        .degenerate = s->geom.degenerate,
        .bvh_nodes = s->bvh.nnodes,
        .bvh_triangles = s->bvh.ntris,
        .bvh_bytes = bvh_bytes(&s->bvh),
        .load_seconds = s->load_seconds,
        .bvh_build_seconds = s->bvh.build_seconds,
        .prepare = s->info,
        .pf_nodes = s->pf.nnodes,
        .pf_translucent_nodes = s->pf.translucent_nodes,
        .pf_opaque_nodes = s->pf.opaque_nodes,
        .pf_bytes = pf_bytes(&s->pf),
        .all_opaque = s->bvh.all_opaque,
        .alpha_textures = s->alpha.nmaps,
        .textured_triangles = s->alpha.textured,
        .alpha_bytes = dp_alpha_bytes(&s->alpha),
    };
}

int dp_scene_alpha_info_get(const dp_scene *s, uint32_t i, dp_alpha_info *out)
{
    if (i >= s->alpha.nmaps)
        return -1;
    const dp_coverage *m = &s->alpha.maps[i];
    *out = (dp_alpha_info){m->source, m->w, m->h, m->mode == DP_ALPHA_MASK ? "mask" : "blend", m->cutoff,
                           m->clamp ? "clamp" : "repeat", m->mean};
    return 0;
}

const char *dp_scene_name(const dp_scene *s) { return s->name; }

void dp_scene_bounds(const dp_scene *s, dp_vec3 *min, dp_vec3 *max)
{
    *min = s->bmin;
    *max = s->bmax;
}

const dp_camera *dp_scene_camera(const dp_scene *s) { return &s->camera; }

int dp_scene_light_count(const dp_scene *s) { return s->nlights; }

const dp_light *dp_scene_light(const dp_scene *s, int i)
{
    assert(i >= 0 && i < s->nlights);
    return &s->lights[i];
}

int dp_scene_effect_count(const dp_scene *s) { return s->neffects; }

int dp_scene_effect(const dp_scene *s, int i)
{
    assert(i >= 0 && i < s->neffects);
    return s->effects[i];
}

float dp_scene_ao_distance(const dp_scene *s) { return s->ao_distance; }

const dp_prefilter_params *dp_scene_prefilter(const dp_scene *s) { return &s->prefilter; }

dp_prefilter_params *dp_scene_prefilter_settings(dp_scene *s) { return &s->prefilter; }
