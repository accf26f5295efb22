/* test_handle.c - the dp_scene handle: its reference count keeps a scene alive
 * for every holder, on any thread, and its accessors read what the description
 * said. */
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "helpers.h"
#include "test.h"

static const char *SCENE =
    "{\"name\":\"handle\",\"geometry\":[{\"procedural\":\"tree\",\"leaves\":400,\"seed\":5,\"height\":2},"
    "{\"procedural\":\"ground\",\"size\":4}],"
    "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,5,-1],\"u\":[2,0,0],\"v\":[0,0,2]},"
    "{\"type\":\"point\",\"position\":[1,4,1]}],"
    "\"camera\":{\"eye\":[0,2,6],\"look_at\":[0,1,0],\"fov_deg\":33},"
    "\"effects\":[\"ao\",\"shadow\"],\"ao\":{\"distance\":0.7},\"prefilter\":{\"basis\":\"sh6\"}}";

#define HOLDERS 4

typedef struct holder {
    dp_scene *s; /* the holder's own reference, released when it is done */
    const dp_render_params *p;
    float *px;
} holder;

/* A holder's thread: renders through its own reference, then gives it back. */
static void *hold_and_render(void *arg)
{
    holder *h = arg;
    dp_render_stats st;
    h->px = h_render(h->s, h->p, &st);
    dp_scene_release(h->s);
    return NULL;
}

TEST(scene_lives_until_the_last_holder_releases_it_on_any_thread)
{
    dp_scene *s = h_scene_pf(SCENE);
    CHECK(atomic_load(&s->refs) == 1);
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = 24;
    p.height = 16;
    p.spp = 1;
    p.rays = 2;
    dp_render_stats st;
    float *ref = h_render(s, &p, &st);
    holder h[HOLDERS];
    pthread_t tid[HOLDERS];
    for (int i = 0; i < HOLDERS; i++) {
        h[i] = (holder){dp_scene_retain(s), &p, NULL};
        CHECK(atomic_load(&s->refs) == 2 + i);
    }
    for (int i = 0; i < HOLDERS; i++)
        CHECK(pthread_create(&tid[i], NULL, hold_and_render, &h[i]) == 0);
    /* The creator lets go first: the holders' references keep the scene (a use
     * after free here is what AddressSanitizer and valgrind would report). */
    dp_scene_release(s);
    for (int i = 0; i < HOLDERS; i++)
        pthread_join(tid[i], NULL);
    for (int i = 0; i < HOLDERS; i++) {
        CHECK(memcmp(h[i].px, ref, (size_t)p.width * (size_t)p.height * sizeof *ref) == 0);
        free(h[i].px);
    }
    free(ref);
}

TEST(scene_accessors_read_what_the_description_says)
{
    dp_scene *s = h_scene_pf(SCENE);
    CHECK(strcmp(dp_scene_name(s), "handle") == 0);
    CHECK(dp_scene_light_count(s) == 2);
    CHECK(dp_scene_light(s, 0)->type == DP_LIGHT_RECT && dp_scene_light(s, 1)->type == DP_LIGHT_POINT);
    CHECK(dp_scene_light(s, 1)->p.x == 1.0f && dp_scene_light(s, 1)->p.y == 4.0f);
    CHECK(dp_scene_effect_count(s) == 2);
    CHECK(dp_scene_effect(s, 0) == DP_AO && dp_scene_effect(s, 1) == DP_SHADOW);
    CHECK(dp_scene_ao_distance(s) == 0.7f);
    CHECK(dp_scene_camera(s)->fov_deg == 33.0f && dp_scene_camera(s)->eye.z == 6.0f);
    CHECK(strcmp(dp_scene_prefilter(s)->basis, "sh6") == 0);
    CHECK(dp_scene_prefilter_settings(s) == dp_scene_prefilter(s));
    dp_vec3 lo, hi;
    dp_scene_bounds(s, &lo, &hi);
    /* a prepared scene keeps its triangles in the wide tree's blocks only */
    CHECK(s->geom.tris == NULL && s->bvh.tris == NULL);
    dp_tri *own;
    const dp_tri *tris = bvh_triangles(&s->bvh, &own);
    CHECK(tris != NULL && own == tris); /* rebuilt from the blocks */
    for (uint32_t i = 0; i < s->bvh.ntris; i++)
        for (int k = 0; k < 3; k++) {
            dp_vec3 v = tris[i].v[k];
            CHECK(v.x >= lo.x && v.y >= lo.y && v.z >= lo.z && v.x <= hi.x && v.y <= hi.y && v.z <= hi.z);
        }
    free(own);
    dp_scene_stats st;
    dp_scene_get_stats(s, &st);
    CHECK(st.triangles == s->geom.count && st.triangles > 0);
    CHECK(st.bvh_triangles == s->bvh.ntris && st.bvh_nodes == s->bvh.nnodes && st.bvh_nodes > 0);
    CHECK(st.bvh_bytes == bvh_bytes(&s->bvh) && st.pf_bytes == pf_bytes(&s->pf) && st.pf_bytes > 0);
    CHECK(st.pf_translucent_nodes + st.pf_opaque_nodes <= st.pf_nodes);
    CHECK(st.prepare.translucent_nodes == st.pf_translucent_nodes);
    CHECK(st.prepare.prefilter_seconds > 0 && st.bvh_build_seconds >= 0);
    CHECK(!st.all_opaque); /* tree leaves are translucent by default */
    dp_scene_release(s);
}
