/* test_isa.c - the 4-wide BVH and its ISA paths: every path renders the same
 * bits, and the wide traversals agree exactly with the BVH2 they were collapsed
 * from where the answer does not depend on the order of crossings. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/accel/isa.h"
#include "core/util/sampling.h"
#include "helpers.h"
#include "test.h"

static const char *const scenes[] = {
    "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":3000,\"seed\":4,\"opacity\":0.85},"
    "{\"procedural\":\"ground\",\"size\":8}],"
    "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,6,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
    "\"effects\":[\"shadow\",\"ao\"],\"ao\":{\"distance\":0.6}}",
    "{\"geometry\":[{\"procedural\":\"hair\",\"strands\":300,\"seed\":2,\"opacity\":0.6},"
    "{\"procedural\":\"ground\",\"size\":4}],"
    "\"lights\":[{\"type\":\"sphere\",\"center\":[0,4,1],\"radius\":0.5}],"
    "\"effects\":[\"shadow\",\"ao\"],\"ao\":{\"distance\":0.4}}",
    "{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":12}],"
    "\"lights\":[{\"type\":\"point\",\"position\":[1,3,2]}],\"effects\":[\"shadow\",\"ao\"]}",
};

TEST(every_isa_path_renders_identical_images)
{
    int paths = 0;
    for (size_t si = 0; si < sizeof scenes / sizeof scenes[0]; si++) {
        dp_scene *s = h_scene_pf(scenes[si]);
        for (int effect = 0; effect < 2; effect++)
            for (int mode = 0; mode < 3; mode++) { /* prefiltered, ordinary, prefiltered at the wide levels only */
                dp_render_params p;
                dp_render_defaults(s, &p);
                p.effect = effect;
                p.mode = mode == 1 ? DP_MODE_ORDINARY : DP_MODE_PREFILTERED;
                if (mode == 2)
                    p.traverse.stop_levels = PF_STOP_WIDE;
                p.width = 24;
                p.height = 18;
                p.spp = 2;
                p.rays = 9;
                p.threads = 2;
                float *ref = NULL;
                dp_render_stats ref_st = {0};
                for (int isa = 0; isa < DP_ISA_COUNT; isa++) {
                    if (!dp_isa_available((dp_isa)isa))
                        continue;
                    CHECK(dp_isa_select(dp_isa_name((dp_isa)isa), NULL) == DP_OK);
                    CHECK(dp_isa_active() == (dp_isa)isa);
                    dp_render_stats st;
                    float *img = h_render(s, &p, &st);
                    if (!ref) {
                        ref = img;
                        ref_st = st;
                        continue;
                    }
                    paths++;
                    CHECK_MSG(!memcmp(ref, img, sizeof(float) * 24 * 18),
                              "scene %zu effect %d mode %d: %s differs from %s", si, effect, mode,
                              dp_isa_name((dp_isa)isa), dp_isa_name(DP_ISA_SCALAR));
                    CHECK(st.node_visits == ref_st.node_visits && st.tri_tests == ref_st.tri_tests);
                    free(img);
                }
                free(ref);
            }
        dp_scene_free(s);
    }
    printf("    %d renders compared across ISA paths (scalar%s%s%s available)\n", paths,
           dp_isa_available(DP_ISA_SSE2) ? ", sse2" : "", dp_isa_available(DP_ISA_AVX2) ? ", avx2" : "",
           dp_isa_available(DP_ISA_AVX512) ? ", avx512" : "");
}

/* A ray from a random point of the box [-half, half] x [-0.5, 3.5] x [-half,
 * half] in a random direction (not normalised), unbounded, skipping nothing. */
static dp_ray random_ray(dp_rng *g, float half)
{
    dp_ray r;
    memset(&r, 0, sizeof r);
    r.o = v3(2.0f * half * dp_rng_float(g) - half, 4.0f * dp_rng_float(g) - 0.5f, 2.0f * half * dp_rng_float(g) - half);
    r.d = v3(dp_rng_float(g) - 0.5f, dp_rng_float(g) - 0.5f, dp_rng_float(g) - 0.5f);
    r.tmax = 1e30f;
    r.skip = DP_NO_TRI;
    return r;
}

/* With every opacity 1/2 a product of (1 - alpha) is a power of two, exact in
 * any order: the wide tree must give the BVH2's transmittance bit for bit, and
 * the same nearest hit, on every path. */
TEST(wide_traversal_equals_the_bvh2_it_was_collapsed_from)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":2000,\"seed\":9,\"opacity\":0.5},"
                          "{\"procedural\":\"ground\",\"size\":6,\"divisions\":5,\"opacity\":0.5}],"
                          "\"effects\":[\"ao\"]}");
    CHECK(s->bvh.wide.nblocks > 0);
    CHECK(bvh_restore_triangles(&s->bvh, NULL) == DP_OK); /* the BVH2 traversals read them */
    for (int isa = 0; isa < DP_ISA_COUNT; isa++) {
        if (!dp_isa_available((dp_isa)isa))
            continue;
        CHECK(dp_isa_select(dp_isa_name((dp_isa)isa), NULL) == DP_OK);
        dp_rng g = dp_rng_make(7, (uint64_t)isa, 0);
        int crossings = 0;
        for (int i = 0; i < 20000; i++) {
            dp_ray r = random_ray(&g, 3.0f);
            if (i % 7 == 0) /* axis-aligned rays, zero components */
                r.d = v3(0.0f, i % 2 ? 1.0f : -1.0f, 0.0f);
            float t2 = dp_trace_transmittance_from(&s->bvh, 0, &r, NULL);
            float t4 = dp_tracew_transmittance(&s->bvh, &r, NULL);
            CHECK_MSG(t2 == t4, "%s ray %d: BVH2 %.9g, wide %.9g", dp_isa_name((dp_isa)isa), i, t2, t4);
            crossings += t2 < 1.0f;
            dp_hit h2, h4;
            int f2 = dp_trace2_nearest(&s->bvh, &r, &h2, NULL);
            int f4 = dp_tracew_nearest(&s->bvh, &r, &h4, NULL);
            CHECK(f2 == f4);
            if (f2)
                CHECK_MSG(h2.t == h4.t && h2.tri == h4.tri, "%s ray %d: BVH2 t %.9g tri %u, wide t %.9g tri %u",
                          dp_isa_name((dp_isa)isa), i, h2.t, h2.tri, h4.t, h4.tri);
        }
        CHECK(crossings > 1000);
    }
    dp_scene_free(s);
}

/* A tree too large for the cache composites its leaves a few node visits
 * late (bvhw_lag_bytes, tracew_loops.h's subtreew_loop). Forced on a small
 * tree: with opacity 1/2 every product is exact, so the BVH2's transmittance
 * bit for bit on every path, the same triangles tested as the plain loop, and
 * at least its node visits (an opaque crossing ends the ray at most a few
 * visits later). */
TEST(leaves_composited_late_give_the_same_transmittance_on_every_path)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":2000,\"seed\":9,\"opacity\":0.5},"
                          "{\"procedural\":\"ground\",\"size\":6,\"divisions\":5,\"opacity\":0.5},"
                          "{\"procedural\":\"blob\",\"resolution\":10}],\"effects\":[\"ao\"]}");
    CHECK(bvh_restore_triangles(&s->bvh, NULL) == DP_OK);
    CHECK(bvhw_lag_bytes == BVHW_LAG_BYTES);
    int opaque = 0, crossings = 0;
    for (int isa = 0; isa < DP_ISA_COUNT; isa++) {
        if (!dp_isa_available((dp_isa)isa))
            continue;
        CHECK(dp_isa_select(dp_isa_name((dp_isa)isa), NULL) == DP_OK);
        dp_rng g = dp_rng_make(11, (uint64_t)isa, 0);
        for (int i = 0; i < 20000; i++) {
            dp_ray r = random_ray(&g, 3.0f);
            dp_trace_stats plain = {0}, late = {0};
            float t2 = dp_trace_transmittance_from(&s->bvh, 0, &r, NULL);
            float tp = dp_tracew_transmittance(&s->bvh, &r, &plain);
            bvhw_lag_bytes = 0;
            float tl = dp_tracew_transmittance(&s->bvh, &r, &late);
            bvhw_lag_bytes = BVHW_LAG_BYTES;
            CHECK_MSG(t2 == tp && t2 == tl, "%s ray %d: BVH2 %.9g, wide %.9g, late %.9g", dp_isa_name((dp_isa)isa), i,
                      t2, tp, tl);
            if (tp > 0.0f)
                CHECK(late.tri_tests == plain.tri_tests);
            CHECK(late.node_visits >= plain.node_visits);
            opaque += tp == 0.0f;
            crossings += tp < 1.0f;
        }
    }
    CHECK(opaque > 100 && crossings > 1000);
    CHECK(dp_isa_select("auto", NULL) == DP_OK);
    dp_scene_free(s);
}

/* Two rays traced at once (dp_trace_transmittance2: their walks interleaved)
 * give each the bits, node visits and triangle tests of its own trace, on every
 * path, compositing at once and late: opacity 0.85, so the products' rounding
 * would show any change of order; rays that miss the tree, that end on the
 * blob, that skip a triangle, and pairs where one ends long before the other. */
TEST(two_rays_at_once_give_each_its_own_bits_on_every_path)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":2000,\"seed\":9,\"opacity\":0.85},"
                          "{\"procedural\":\"ground\",\"size\":6,\"divisions\":5,\"opacity\":0.7},"
                          "{\"procedural\":\"blob\",\"resolution\":10}],\"effects\":[\"ao\"]}");
    int pairs = 0, missed = 0, ended = 0, partial = 0;
    for (int lag = 0; lag < 2; lag++)
        for (int isa = 0; isa < DP_ISA_COUNT; isa++) {
            if (!dp_isa_available((dp_isa)isa))
                continue;
            CHECK(dp_isa_select(dp_isa_name((dp_isa)isa), NULL) == DP_OK);
            bvhw_lag_bytes = lag ? 0 : BVHW_LAG_BYTES;
            dp_rng g = dp_rng_make(13, (uint64_t)isa, (uint64_t)lag);
            for (int i = 0; i < 10000; i++) {
                dp_ray r[2] = {random_ray(&g, 3.0f), random_ray(&g, 3.0f)};
                if (i % 5 == 0) /* outside the scene, pointing away */
                    r[i % 2].o = v3(0.0f, 50.0f, 0.0f), r[i % 2].d = v3(0.0f, 1.0f, 0.0f);
                if (i % 11 == 0) /* a short ray beside a long one */
                    r[1].tmax = 0.05f;
                if (i % 3 == 0)
                    r[0].skip = (uint32_t)(dp_rng_u32(&g) % s->bvh.ntris);
                dp_trace_stats one = {0}, two = {0};
                float t0 = dp_trace_transmittance(&s->bvh, &r[0], &one);
                float t1 = dp_trace_transmittance(&s->bvh, &r[1], &one);
                float T[2] = {-1.0f, -1.0f};
                dp_trace_transmittance2(&s->bvh, &r[0], &r[1], T, &two);
                CHECK_MSG(T[0] == t0 && T[1] == t1, "%s lag %d pair %d: %.9g %.9g, one by one %.9g %.9g",
                          dp_isa_name((dp_isa)isa), lag, i, T[0], T[1], t0, t1);
                CHECK(two.node_visits == one.node_visits && two.tri_tests == one.tri_tests);
                pairs++;
                missed += t0 == 1.0f || t1 == 1.0f;
                ended += t0 == 0.0f || t1 == 0.0f;
                partial += (t0 > 0.0f && t0 < 1.0f) + (t1 > 0.0f && t1 < 1.0f);
            }
        }
    bvhw_lag_bytes = BVHW_LAG_BYTES;
    CHECK(dp_isa_select("auto", NULL) == DP_OK);
    CHECK(missed > 1000 && ended > 1000 && partial > 1000);
    printf("    %d pairs (%d with a ray through nothing, %d with one ending opaque, %d partial crossings)\n", pairs,
           missed, ended, partial);
    dp_scene_free(s);
}

/* Renders with late leaves on every path: the same bits on each, and within
 * the rounding of the product's order of the plain loop's image. */
TEST(leaves_composited_late_render_the_same_image_on_every_path)
{
    dp_scene *s = h_scene_pf(scenes[0]);
    for (int mode = 0; mode < 2; mode++) {
        dp_render_params p;
        dp_render_defaults(s, &p);
        p.effect = DP_SHADOW;
        p.mode = mode ? DP_MODE_ORDINARY : DP_MODE_PREFILTERED;
        p.width = 24;
        p.height = 18;
        p.spp = 2;
        p.rays = 9;
        p.threads = 2;
        dp_render_stats st;
        float *plain = h_render(s, &p, &st), *first = NULL;
        bvhw_lag_bytes = 0;
        for (int isa = 0; isa < DP_ISA_COUNT; isa++) {
            if (!dp_isa_available((dp_isa)isa))
                continue;
            CHECK(dp_isa_select(dp_isa_name((dp_isa)isa), NULL) == DP_OK);
            float *img = h_render(s, &p, &st);
            if (!first) {
                first = img;
                double worst = 0.0;
                for (int i = 0; i < 24 * 18; i++)
                    worst = fabs((double)img[i] - plain[i]) > worst ? fabs((double)img[i] - plain[i]) : worst;
                CHECK_MSG(worst <= 1e-6, "mode %d: late leaves differ by %.3g", mode, worst);
                continue;
            }
            CHECK_MSG(!memcmp(first, img, sizeof(float) * 24 * 18), "mode %d: %s differs", mode,
                      dp_isa_name((dp_isa)isa));
            free(img);
        }
        bvhw_lag_bytes = BVHW_LAG_BYTES;
        free(first);
        free(plain);
    }
    CHECK(dp_isa_select("auto", NULL) == DP_OK);
    dp_scene_free(s);
}

/* A scene file's tree need only partition the triangles: where a subtree's
 * children hold their runs in reverse order, the wide build must not pack it
 * as one run (it would test the wrong triangles). Swapping the children of
 * small subtrees makes such a tree; the wide traversal must still equal the
 * BVH2's exactly (opacity 1/2: every product is exact in any order). */
TEST(wide_build_keeps_subtrees_whose_triangles_are_out_of_order)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":600,\"seed\":5,\"opacity\":0.5}],"
                          "\"effects\":[\"ao\"]}");
    CHECK(bvh_restore_triangles(&s->bvh, NULL) == DP_OK);
    dp_bvh *b = &s->bvh;
    int swapped = 0;
    for (uint32_t i = 0; i < b->nnodes; i++) {
        bvh_node *n = &b->nodes[i];
        if (n->count || !b->nodes[n->first].count || !b->nodes[n->first + 1].count ||
            b->nodes[n->first].count + b->nodes[n->first + 1].count > BVHW_PACK)
            continue;
        bvh_node t = b->nodes[n->first]; /* two leaves: swap them, ranges and boxes */
        b->nodes[n->first] = b->nodes[n->first + 1];
        b->nodes[n->first + 1] = t;
        swapped++;
    }
    CHECK(swapped > 10);
    CHECK(bvhw_build(b, 2, NULL) == DP_OK);
    dp_rng g = dp_rng_make(11, 0, 0);
    int crossings = 0;
    for (int i = 0; i < 5000; i++) {
        dp_ray r = random_ray(&g, 2.0f);
        float t2 = dp_trace_transmittance_from(b, 0, &r, NULL), tw = dp_tracew_transmittance(b, &r, NULL);
        CHECK_MSG(t2 == tw, "ray %d: BVH2 %.9g, wide %.9g", i, t2, tw);
        crossings += t2 < 1.0f;
    }
    CHECK(crossings > 500);
    dp_scene_free(s);
}

TEST(wide_tree_covers_every_triangle_once)
{
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":1500,\"seed\":3}],\"effects\":[\"ao\"]}");
    CHECK(bvh_restore_triangles(&s->bvh, NULL) == DP_OK);
    const bvhw *w = &s->bvh.wide;
    unsigned char *seen = calloc(s->bvh.ntris, 1);
    uint32_t lanes = 0;
    for (uint32_t b = 0; b < w->nblocks; b++)
        for (int l = 0; l < 4; l++) {
            uint32_t id = w->blocks[b].id[l];
            if (id == DP_NO_TRI)
                continue;
            CHECK(id < s->bvh.ntris && !seen[id]);
            seen[id] = 1;
            lanes++;
            CHECK(w->blocks[b].v[1][0][l] == s->bvh.tris[id].v[1].x && w->blocks[b].alpha[l] == s->bvh.tris[id].alpha);
        }
    CHECK(lanes == s->bvh.ntris);
    /* Every child box of a wide node is the box of the BVH2 node it refers to. */
    for (uint32_t n = 0; n < w->nnodes; n++)
        for (int i = 0; i < 4; i++) {
            if (w->nodes[n].child[i] == BVHW_EMPTY)
                continue;
            const bvh_node *b2 = &s->bvh.nodes[w->nodes[n].ref[i]];
            for (int k = 0; k < 3; k++)
                CHECK(w->nodes[n].lo[k][i] == b2->bmin[k] && w->nodes[n].hi[k][i] == b2->bmax[k]);
        }
    free(seen);
    dp_scene_free(s);
}

/* Box b (lo x y z, hi x y z) equals the BVH2 node's; *zero_signs counts
 * bounds that differ only as 0 and -0 (bvhw_lanes_box says why none matters). */
static int same_box(const float *b, const bvh_node *n, int *zero_signs)
{
    int same = 1;
    for (int k = 0; k < 3; k++) {
        same &= b[k] == n->bmin[k] && b[3 + k] == n->bmax[k];
        *zero_signs += memcmp(&b[k], &n->bmin[k], sizeof(float)) != 0;
        *zero_signs += memcmp(&b[3 + k], &n->bmax[k], sizeof(float)) != 0;
    }
    return same;
}

/* A prepared scene keeps no BVH2 nodes: the prefiltered traversal reads each
 * stop candidate's box from the wide tree (a child slot, the root box) or forms
 * it from the slots a folded node covers or the lanes a packed node holds, and
 * every one must be the BVH2 node's box, checked here on built trees that
 * still have them. */
TEST(wide_tree_holds_every_box_a_prefiltered_ray_reads)
{
    static const char *const json[] = {
        "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":4000,\"seed\":3},"
        "{\"procedural\":\"ground\",\"size\":6,\"divisions\":9},{\"procedural\":\"grass\",\"blades\":3000}]}",
        "{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":20},{\"procedural\":\"hair\",\"strands\":200}]}"};
    for (size_t j = 0; j < sizeof json / sizeof json[0]; j++) {
        dp_scene *s = h_scene(json[j]);
        const dp_bvh *b = &s->bvh;
        const bvhw *w = &b->wide;
        int zero_signs = 0;
        uint32_t slots = 0, folded = 0, subs = 0;
        CHECK(same_box(w->root_box, &b->nodes[0], &zero_signs));
        for (uint32_t n = 0; n < w->nnodes; n++) {
            const bvhw_node *wn = &w->nodes[n];
            for (int i = 0; i < BVHW_WIDTH; i++) {
                if (wn->child[i] == BVHW_EMPTY)
                    continue;
                float box[6] = {wn->lo[0][i], wn->lo[1][i], wn->lo[2][i], wn->hi[0][i], wn->hi[1][i], wn->hi[2][i]};
                CHECK(same_box(box, &b->nodes[wn->ref[i]], &zero_signs));
                slots++;
            }
            const bvhw_folded *f = &w->folded[n];
            for (int i = 0; i < f->n; i++, folded++) {
                float box[8];
                bvhw_slots_box(wn, f->mask[i], box);
                CHECK(same_box(box, &b->nodes[f->ref[i]], &zero_signs));
            }
        }
        for (uint32_t k = 0; k < w->nblocks; k++)
            for (int i = 0; i < w->sub[k].n; i++, subs++) {
                float box[8];
                bvhw_lanes_box(&w->blocks[k], bvhw_sub_mask(&w->sub[k], i), box);
                const bvh_node *nd = &b->nodes[bvhw_sub_ref(&w->sub[k], i)];
                CHECK(same_box(box, nd, &zero_signs));
                /* and its squared diagonal, which the record no longer keeps, bit for bit */
                float d2 = bvh_box_d2(box, box + 3), want = bvh_node_d2(nd);
                CHECK(memcmp(&d2, &want, sizeof d2) == 0);
            }
        printf("    %u slot, %u folded, %u packed boxes; %d bounds differ only in the sign of a zero\n", slots, folded,
               subs, zero_signs);
        CHECK(slots > 1000 && folded > 100 && subs > 1000);
        dp_scene_free(s);
    }
}

TEST(unknown_isa_name_is_refused_and_changes_nothing)
{
    CHECK(dp_isa_select("scalar", NULL) == DP_OK);
    dp_error e;
    CHECK(dp_isa_select("avx9000", &e) == DP_ERR_INVALID);
    CHECK(!strcmp(e.field, "isa"));
    CHECK(dp_isa_active() == DP_ISA_SCALAR);
    CHECK(dp_isa_select("auto", NULL) == DP_OK);
    dp_isa best = DP_ISA_SCALAR;
    for (int i = 0; i < DP_ISA_COUNT; i++)
        if (dp_isa_available((dp_isa)i))
            best = (dp_isa)i;
    CHECK(dp_isa_active() == best);
}

/* The prefilter's widest loops take the active path's vectors (AVX2 where it
 * is AVX2 or wider, core/prefilter/pf_kernels.h): node opacities, flags and
 * stop bounds are the same bytes on every path, for every basis and sample
 * count, the estimate and measurement both (method auto on the tree's leaves,
 * and on the hair's). */
TEST(every_isa_path_prefilters_the_same_bytes)
{
    const char *json[] = {"{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":4000,\"seed\":3,\"opacity\":0.85}]}",
                          "{\"geometry\":[{\"procedural\":\"hair\",\"strands\":200,\"seed\":5,\"opacity\":0.6}]}"};
    int compared = 0;
    for (int si = 0; si < 2; si++) {
        dp_scene *s = h_scene(json[si]);
        for (int basis = 0; basis < 3; basis++)
            for (int samples = 2; samples <= 3; samples++) {
                pf_build_params bp;
                pf_default_params(&bp);
                bp.basis = basis;
                bp.samples = samples;
                dp_prefilter ref = {0};
                int have_ref = 0;
                for (int isa = 0; isa < DP_ISA_COUNT; isa++) {
                    if (!dp_isa_available((dp_isa)isa))
                        continue;
                    CHECK(dp_isa_select(dp_isa_name((dp_isa)isa), NULL) == DP_OK);
                    dp_prefilter pf;
                    dp_error err;
                    CHECK_MSG(pf_build(&pf, &s->bvh, &bp, 2, NULL, &err) == DP_OK, "%s", err.message);
                    if (!have_ref) {
                        ref = pf;
                        have_ref = 1;
                        CHECK(ref.measured_nodes > 0);
                        continue;
                    }
                    size_t n = pf.nnodes;
                    int same = basis == PF_SH6 ? !memcmp(ref.sh, pf.sh, n * PF_SH6_STRIDE * sizeof(int16_t))
                                               : !memcmp(ref.alpha8, pf.alpha8, n * pf_a8_stride(basis));
                    CHECK_MSG(same && !memcmp(ref.flags, pf.flags, n) && ref.nwide == pf.nwide &&
                                  ref.root_stop_d2 == pf.root_stop_d2 &&
                                  !memcmp(ref.stopw, pf.stopw, (size_t)pf.nwide * BVHW_WIDTH * sizeof(float)),
                              "scene %d basis %d samples %d: %s differs from %s", si, basis, samples,
                              dp_isa_name((dp_isa)isa), dp_isa_name(DP_ISA_SCALAR));
                    pf_free(&pf);
                    compared++;
                }
                pf_free(&ref);
            }
        dp_scene_free(s);
    }
    /* every x86-64 has SSE2 beside the scalar path: at least one comparison per build */
    CHECK(compared >= 12 || !dp_isa_available(DP_ISA_SSE2));
}

/* The prefilter's measurement rays cross one BVH2 node's triangles on the
 * wide tree (bvhw_parts, dp_tracew_transmittance_part): every node has its
 * part, and on every path lines through any node's box composite what the
 * BVH2 subtree under it composites (opacity 1/2: every product is exact in
 * any order, so exactly). Leaves packed into a block with a free lane, folded
 * nodes and whole child slots all occur in these trees. */
TEST(wide_part_of_every_bvh2_node_crosses_its_triangles_only)
{
    const char *json[] = {"{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":1500,\"seed\":9,\"opacity\":0.5},"
                          "{\"procedural\":\"ground\",\"size\":6,\"divisions\":5,\"opacity\":0.5}]}",
                          "{\"geometry\":[{\"procedural\":\"hair\",\"strands\":120,\"seed\":3,\"opacity\":0.5,"
                          "\"profile\":\"tube\",\"sides\":3}]}"};
    for (int si = 0; si < 2; si++) {
        dp_scene *s = h_scene(json[si]);
        CHECK(bvh_restore_triangles(&s->bvh, NULL) == DP_OK); /* the BVH2 traversals read them */
        const uint32_t nn = s->bvh.nnodes;
        bvhw_part *parts = malloc(nn * sizeof *parts);
        CHECK(parts);
        bvhw_parts(&s->bvh.wide, nn, parts);
        int kinds[3] = {0, 0, 0};
        for (uint32_t n = 0; n < nn; n++) {
            CHECK_MSG(parts[n].word != BVHW_EMPTY, "scene %d: node %u has no part", si, n);
            kinds[parts[n].mask == BVHW_PART_WHOLE ? 0 : bvhw_is_leaf(parts[n].word) ? 2 : 1]++;
        }
        CHECK_MSG(kinds[0] > 0 && kinds[1] > 0 && kinds[2] > 0, "scene %d: whole %d, folded %d, packed %d", si,
                  kinds[0], kinds[1], kinds[2]);
        for (int isa = 0; isa < DP_ISA_COUNT; isa++) {
            if (!dp_isa_available((dp_isa)isa))
                continue;
            CHECK(dp_isa_select(dp_isa_name((dp_isa)isa), NULL) == DP_OK);
            dp_rng g = dp_rng_make(11, (uint64_t)isa, (uint64_t)si);
            int crossings = 0;
            for (uint32_t n = 0; n < nn; n++) {
                const bvh_node *nd = &s->bvh.nodes[n];
                for (int k = 0; k < 3; k++) {
                    /* a line from outside the box through a point inside it */
                    dp_vec3 in = v3(nd->bmin[0] + dp_rng_float(&g) * (nd->bmax[0] - nd->bmin[0]),
                                    nd->bmin[1] + dp_rng_float(&g) * (nd->bmax[1] - nd->bmin[1]),
                                    nd->bmin[2] + dp_rng_float(&g) * (nd->bmax[2] - nd->bmin[2]));
                    dp_vec3 d = v3_norm(v3(dp_rng_float(&g) - 0.5f, dp_rng_float(&g) - 0.5f, dp_rng_float(&g) - 0.5f));
                    if (k == 2)
                        d = v3(0.0f, 1.0f, 0.0f); /* zero components */
                    dp_ray r;
                    memset(&r, 0, sizeof r);
                    r.o = v3_sub(in, v3_mul(d, 10.0f));
                    r.d = d;
                    r.tmax = 20.0f;
                    r.skip = DP_NO_TRI;
                    float t2 = dp_trace_transmittance_from(&s->bvh, n, &r, NULL);
                    dp_ray_dir pre;
                    dp_ray_dir_prepare(r.d, &pre);
                    float tw = dp_tracew_transmittance_part(&s->bvh, parts[n].word, parts[n].mask, &r, k == 1 ? NULL : &pre);
                    CHECK_MSG(t2 == tw, "scene %d %s node %u (part %x/%x): BVH2 %.9g, wide %.9g", si,
                              dp_isa_name((dp_isa)isa), n, parts[n].word, parts[n].mask, t2, tw);
                    crossings += t2 < 1.0f;
                }
            }
            CHECK_MSG(crossings > (int)nn / 4, "scene %d: %d lines of %u crossed a triangle", si, crossings, 3 * nn);
        }
        free(parts);
        dp_scene_free(s);
    }
}
