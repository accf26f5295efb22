/* test_build_parallel.c - the parallel parts of the build (the wide collapse's
 * tasks, the top levels' partition) give the serial build's bytes: every array
 * of the BVH2 and of the wide tree, for 1, 2 and 5 threads. */
#include <stdlib.h>
#include <string.h>

#include "helpers.h"
#include "test.h"

/* Are two builds of the same triangles the same bytes, array by array? */
static int same_build(const dp_bvh *a, const dp_bvh *b)
{
    const bvhw *x = &a->wide, *y = &b->wide;
    return a->nnodes == b->nnodes && a->ntris == b->ntris && a->depth == b->depth &&
           !memcmp(a->nodes, b->nodes, a->nnodes * sizeof *a->nodes) &&
           !memcmp(a->tris, b->tris, a->ntris * sizeof *a->tris) && x->nnodes == y->nnodes &&
           x->nblocks == y->nblocks && x->root == y->root &&
           !memcmp(x->nodes, y->nodes, x->nnodes * sizeof *x->nodes) &&
           !memcmp(x->folded, y->folded, x->nnodes * sizeof *x->folded) &&
           !memcmp(x->blocks, y->blocks, x->nblocks * sizeof *x->blocks) &&
           !memcmp(x->sub, y->sub, x->nblocks * sizeof *x->sub);
}

TEST(build_is_the_same_bytes_for_any_thread_count)
{
    /* over 65536 triangles (the top is partitioned and binned on the threads)
     * and deep enough for many collapse tasks */
    dp_scene *s = h_scene_loaded("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":60000,\"seed\":5},"
                          "{\"procedural\":\"ground\",\"size\":4}],\"effects\":[\"ao\"]}");
    CHECK(s->geom.count > 100000);
    dp_bvh one;
    dp_error err;
    CHECK(bvh_build(&one, s->geom.tris, s->geom.count, 1, &err) == DP_OK);
    CHECK(one.wide.nnodes > 1000);
    const int threads[] = {2, 5};
    for (int i = 0; i < 2; i++) {
        dp_bvh b;
        CHECK(bvh_build(&b, s->geom.tris, s->geom.count, threads[i], &err) == DP_OK);
        int same = same_build(&one, &b);
        bvh_free(&b);
        CHECK_MSG(same, "the build with %d threads differs from the one with 1", threads[i]);
    }
    bvh_free(&one);
    dp_scene_free(s);
}
