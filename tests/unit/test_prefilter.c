/* test_prefilter.c - prefiltered occlusion: exactness for narrow cones, node
 * opacities against analytic values, agreement with ordinary renders, lower
 * variance, bounded cost growth, the stop bounds and stop levels (the
 * classification and the per-node method: test_pf_classify.c). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/prefilter/prefilter.h"
#include "core/prefilter/trace_pf_isa.h"
#include "core/util/sampling.h"
#include "helpers.h"
#include "test.h"


TEST(narrow_cones_give_ordinary_results_exactly)
{
    dp_scene *s = h_scene_pf(H_TREE(5000));
    const pf_traverse_params tp = h_traverse(s);
    /* Rays with no cone never stop at a node: bit-identical transmittance. */
    dp_rng r = dp_rng_make(3, 0, 0);
    for (int i = 0; i < 20000; i++) {
        dp_ray ray;
        memset(&ray, 0, sizeof ray);
        ray.o = v3(dp_rng_float(&r) * 4 - 2, dp_rng_float(&r) * 0.5f, dp_rng_float(&r) * 4 - 2);
        ray.d = v3_norm(v3(dp_rng_float(&r) - 0.5f, 1.0f, dp_rng_float(&r) - 0.5f));
        ray.tmax = 20;
        ray.skip = DP_NO_TRI;
        dp_trace_stats st = {0};
        float a = dp_trace_transmittance(&s->bvh, &ray, NULL);
        float b = dp_trace_transmittance_pf(&s->bvh, &s->pf, &tp, &ray, (uint64_t)i, &st);
        CHECK_MSG(a == b, "ray %d: ordinary %g prefiltered %g", i, a, b);
        CHECK(st.terminated_at_nodes == 0);
    }
    /* lambda 0 turns stopping off: the whole render equals ordinary. */
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = p.height = 24;
    p.rays = 8;
    p.mode = DP_MODE_ORDINARY;
    float *ord = h_render(s, &p, NULL);
    p.mode = DP_MODE_PREFILTERED;
    p.traverse.lambda = 0;
    float *pf = h_render(s, &p, NULL);
    CHECK(memcmp(ord, pf, sizeof(float) * 24 * 24) == 0);
    free(ord);
    free(pf);
    dp_scene_free(s);
}

/* A ray whose cone, at its widest within the ray, is narrower than every
 * translucent node (the root's stop bound) is handed to the ordinary
 * traversal before the cone is set up (dp_trace_transmittance_pf): the same
 * transmittance, visits and tests as the prefiltered loop itself gives it. */
TEST(rays_too_narrow_to_stop_anywhere_skip_the_prefiltered_loop_exactly)
{
    dp_scene *s = h_scene_pf(H_TREE(5000));
    const float bound = s->pf.root_stop_d2;
    CHECK(isfinite(bound) && bound > 0.0f);
    pf_traverse_params tp = h_traverse(s);
    dp_rng r = dp_rng_make(5, 0, 0);
    int narrow = 0, stopped = 0;
    for (int i = 0; i < 20000; i++) {
        dp_ray ray;
        memset(&ray, 0, sizeof ray);
        ray.o = v3(dp_rng_float(&r) * 4 - 2, dp_rng_float(&r) * 0.5f, dp_rng_float(&r) * 4 - 2);
        ray.d = v3_norm(v3(dp_rng_float(&r) - 0.5f, 1.0f, dp_rng_float(&r) - 0.5f));
        ray.skip = DP_NO_TRI;
        /* reach at tmax from 1/8 to 1024 times the smallest translucent
         * diagonal; every fourth ray unbounded (tmax infinite) with a cone
         * that does not grow, whose reach is its width0 */
        const float reach = sqrtf(bound) * exp2f(dp_rng_float(&r) * 13 - 3);
        ray.tmax = i % 4 ? 20.0f : INFINITY;
        if (i % 4)
            ray.cone.spread = reach / ray.tmax;
        else
            ray.cone.width0 = reach;
        const float wmax = reach / tp.lambda;
        narrow += !(bound < wmax * wmax);
        dp_trace_stats a = {0}, b = {0};
        float ta = dp_trace_transmittance_pf(&s->bvh, &s->pf, &tp, &ray, (uint64_t)i, &a);
        float tb = pf_transmittance_scalar(&s->bvh, &s->pf, &tp, &ray, (uint64_t)i, &b);
        CHECK_MSG(ta == tb && a.node_visits == b.node_visits && a.tri_tests == b.tri_tests &&
                      a.terminated_at_nodes == b.terminated_at_nodes,
                  "ray %d: %g against the loop's %g", i, ta, tb);
        stopped += b.terminated_at_nodes > 0;
    }
    printf("    %d of 20000 rays too narrow to stop anywhere, %d stopped at a node\n", narrow, stopped);
    CHECK(narrow > 1000 && stopped > 1000 && narrow + stopped < 20000);
    dp_scene_free(s);
}

TEST(point_light_shadows_are_ordinary_in_prefiltered_mode)
{
    dp_scene *s = h_scene_pf("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":5000},"
                             "{\"procedural\":\"ground\",\"size\":20}],"
                             "\"lights\":[{\"type\":\"point\",\"position\":[-2,9,0]}],\"effects\":[\"shadow\"]}");
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = p.height = 24;
    dp_render_stats st;
    dp_plan plan;
    dp_render_plan(s, &p, &plan);
    CHECK(!plan.prefiltered && plan.rays_per_sample == 1);
    float *pf = h_render(s, &p, &st);
    CHECK(st.terminated_at_nodes == 0);
    p.mode = DP_MODE_ORDINARY;
    float *ord = h_render(s, &p, NULL);
    CHECK(memcmp(ord, pf, sizeof(float) * 24 * 24) == 0);
    free(ord);
    free(pf);
    dp_scene_free(s);
}

/* N square leaves of side a, random orientation and position in the unit cube. */
static void random_leaves(dp_trilist *l, int n, float a, float alpha, uint64_t seed)
{
    dp_rng r = dp_rng_make(seed, 1, 2);
    for (int i = 0; i < n; i++) {
        float z = dp_rng_float(&r) * 2 - 1, ph = dp_rng_float(&r) * 6.2831853f, sz = sqrtf(1 - z * z);
        dp_vec3 nrm = v3(sz * cosf(ph), sz * sinf(ph), z), t, b;
        v3_basis(nrm, &t, &b);
        t = v3_mul(t, a / 2);
        b = v3_mul(b, a / 2);
        dp_vec3 c = v3(a + dp_rng_float(&r) * (1 - 2 * a), a + dp_rng_float(&r) * (1 - 2 * a),
                       a + dp_rng_float(&r) * (1 - 2 * a));
        dp_trilist_push_quad(l, v3_sub(v3_sub(c, t), b), v3_sub(v3_add(c, t), b), v3_add(v3_add(c, t), b),
                             v3_add(v3_sub(c, t), b), alpha, NULL);
    }
}

TEST(node_opacity_of_random_leaves_matches_analytic_expectation)
{
    /* For N independent leaves of area s^2 with isotropic normals inside a box,
     * E[alpha(w)] = 1 - (1 - alpha s^2 / (2 A_B(w)))^N, A_B the box's projected
     * area along w: the root (measured from its triangles: h_c above the tree)
     * must match per texel, for both ways of reading the triangles. */
    dp_trilist l;
    dp_trilist_init(&l);
    const int n = 3000;
    const float a = 0.02f, alpha = 0.85f;
    random_leaves(&l, n, a, alpha, 77);
    dp_bvh bvh;
    dp_error err;
    CHECK(bvh_build(&bvh, l.tris, l.count, 2, &err) == DP_OK);
    const bvh_node *root = &bvh.nodes[0];
    dp_vec3 e = v3(root->bmax[0] - root->bmin[0], root->bmax[1] - root->bmin[1], root->bmax[2] - root->bmin[2]);
    for (int method = 0; method < 2; method++) {
        pf_build_params bp;
        pf_default_params(&bp);
        bp.hc = PF_MAX_HC;
        bp.method = method;
        bp.samples = method == PF_METHOD_MEASURE ? 16 : 4;
        bp.classify = PF_CLASSIFY_TRANSLUCENT;
        dp_prefilter pf;
        CHECK(pf_build(&pf, &bvh, &bp, 2, NULL, &err) == DP_OK);
        double worst = 0, sum = 0;
        for (int t = 0; t < PF_TEXELS; t++) {
            /* A texel holds the average over its directions (uniform in face coordinates). */
            double expect = 0;
            for (int g = 0; g < 256; g++) {
                dp_vec3 w = v3_abs(pf_texel_dir(t, ((float)(g % 16) + 0.5f) / 16, ((float)(g / 16) + 0.5f) / 16));
                double area = w.x * e.y * e.z + w.y * e.x * e.z + w.z * e.x * e.y;
                expect += (1.0 - pow(1.0 - alpha * a * a / (2.0 * area), n)) / 256;
            }
            double got = pf.alpha8[t] / 255.0;
            worst = fmax(worst, fabs(got - expect));
            if (getenv("DAPPLE_TEST_VERBOSE"))
                printf("    method %d texel %d: expect %.4f got %.4f\n", method, t, expect, got);
            sum += got - expect;
        }
        /* The estimate reads the actual leaves (1% fluctuation of their summed
         * projected area); measurement adds 256-ray noise per texel (sd 0.03). */
        CHECK_MSG(worst < (method == PF_METHOD_MEASURE ? 0.1 : 0.02), "method %d: worst texel off by %.4f", method,
                  worst);
        CHECK_MSG(fabs(sum / PF_TEXELS) < (method == PF_METHOD_MEASURE ? 0.02 : 0.01), "method %d: mean off by %.4f",
                  method, sum / PF_TEXELS);
        pf_free(&pf);
    }
    bvh_free(&bvh);
    dp_trilist_free(&l);
}

TEST(prefilter_is_identical_across_thread_counts)
{
    dp_scene *s = h_scene(H_TREE(20000));
    pf_build_params bp;
    pf_default_params(&bp);
    for (int basis = 0; basis < 3; basis++) {
        bp.basis = basis;
        dp_prefilter a, b;
        dp_error err;
        CHECK(pf_build(&a, &s->bvh, &bp, 1, NULL, &err) == DP_OK);
        CHECK(pf_build(&b, &s->bvh, &bp, 3, NULL, &err) == DP_OK);
        if (basis == PF_SH6)
            CHECK(memcmp(a.sh, b.sh, a.nnodes * PF_SH6_STRIDE * sizeof(int16_t)) == 0);
        else
            CHECK(memcmp(a.alpha8, b.alpha8, a.nnodes * pf_a8_stride(basis)) == 0);
        CHECK(memcmp(a.flags, b.flags, a.nnodes) == 0);
        pf_free(&a);
        pf_free(&b);
    }
    dp_scene_free(s);
}

TEST(basis_reconstructions_stay_in_unit_interval)
{
    dp_rng r = dp_rng_make(8, 8, 8);
    for (int trial = 0; trial < 2000; trial++) {
        float alpha[PF_TEXELS];
        for (int t = 0; t < PF_TEXELS; t++) /* extremes: texels of exactly 0 and 1 mixed */
            alpha[t] = trial % 3 == 0 ? (float)(dp_rng_u32(&r) & 1) : dp_rng_float(&r);
        uint8_t cube[PF_CUBE3_BYTES];
        int16_t sh[PF_SH6_COEFFS];
        pf_fit_cube3(alpha, cube);
        pf_fit_sh6(alpha, sh);
        uint8_t dc = pf_fit_dc(alpha);
        for (int k = 0; k < 20; k++) {
            pf_lookup lk;
            dp_vec3 w = v3(dp_rng_float(&r) - 0.5f, dp_rng_float(&r) - 0.5f, dp_rng_float(&r) - 0.5f);
            if (k == 0)
                w = v3(0, 0, -1); /* axis directions and their negatives */
            pf_lookup_init(&lk, w);
            float c = pf_eval_cube3(cube, &lk), s = pf_eval_sh6(sh, &lk), d = pf_eval_dc(dc);
            CHECK(c >= 0 && c <= 1 && s >= 0 && s <= 1 && d >= 0 && d <= 1);
        }
    }
    /* A constant opacity is reproduced by every basis in every direction. */
    float half[PF_TEXELS];
    for (int t = 0; t < PF_TEXELS; t++)
        half[t] = 0.5f;
    uint8_t cube[PF_CUBE3_BYTES];
    int16_t sh[PF_SH6_COEFFS];
    pf_fit_cube3(half, cube);
    pf_fit_sh6(half, sh);
    for (int k = 0; k < 100; k++) {
        pf_lookup lk;
        pf_lookup_init(&lk, v3(dp_rng_float(&r) - 0.5f, dp_rng_float(&r) - 0.5f, dp_rng_float(&r) - 0.5f));
        CHECK_NEAR(pf_eval_cube3(cube, &lk), 0.5, 0.5 / 255 + 1e-6);
        CHECK_NEAR(pf_eval_sh6(sh, &lk), 0.5, 0.01);
    }
    CHECK_NEAR(pf_eval_dc(pf_fit_dc(half)), 0.5, 0.5 / 255 + 1e-6);
}

/* Converged renders (256 rays) of prefiltered and ordinary (512 rays) modes. */
static void converged_pair(const dp_scene *s, int effect, double *mae)
{
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.effect = effect;
    p.width = p.height = 20;
    p.spp = 2;
    p.rays = 256;
    p.threads = 2;
    float *pf = h_render(s, &p, NULL);
    p.mode = DP_MODE_ORDINARY;
    p.rays = 512;
    float *ord = h_render(s, &p, NULL);
    *mae = h_mean_abs_diff(pf, ord, 400);
    free(pf);
    free(ord);
}

TEST(converged_prefiltered_renders_agree_with_ordinary_within_0_02)
{
    const char *scenes[] = {
        H_TREE(20000),
        "{\"geometry\":[{\"procedural\":\"grass\",\"blades\":20000,\"size\":2,\"seed\":3},"
        "{\"procedural\":\"ground\",\"size\":4}],"
        "\"lights\":[{\"type\":\"rect\",\"corner\":[0.5,1.5,-0.5],\"u\":[0.5,0,0],\"v\":[0,0,0.5]}],"
        "\"camera\":{\"eye\":[0,0.8,1.2],\"look_at\":[0,0.1,0],\"fov_deg\":40},\"effects\":[\"shadow\",\"ao\"],"
        "\"ao\":{\"distance\":0.3}}",
        "{\"geometry\":[{\"procedural\":\"hair\",\"strands\":5000,\"seed\":5},"
        "{\"procedural\":\"ground\",\"size\":8,\"y\":-1.2}],"
        "\"lights\":[{\"type\":\"sphere\",\"center\":[2,4,1],\"radius\":0.7}],"
        "\"camera\":{\"eye\":[0,1,4.5],\"look_at\":[0,-0.3,0],\"fov_deg\":45},\"effects\":[\"shadow\",\"ao\"],"
        "\"ao\":{\"distance\":1}}",
        H_TREE_WITH(20000, ",\"prefilter\":{\"stop_levels\":\"wide\"}")};
    const char *names[] = {"tree", "grass", "hair", "tree, stop_levels wide"};
    for (int i = 0; i < 4; i++) {
        dp_scene *s = h_scene_pf(scenes[i]);
        for (int e = 0; e < 2; e++) {
            double mae;
            converged_pair(s, e, &mae);
            printf("    %s %s: MAE %.4f\n", names[i], dp_effect_name(e), mae);
            CHECK_MSG(mae <= 0.02, "%s %s: MAE %.4f > 0.02", names[i], dp_effect_name(e), mae);
        }
        dp_scene_free(s);
    }
}

/* Per-pixel variance over seeds at 4 shadow rays: ordinary, prefiltered with
 * near 0 (stops anywhere, the paper's rule) and with the default near (2 for
 * shadow rays), which gives up part of the cut next to the origin for less
 * bias (shadow_rays_do_not_stop_at_nodes_next_to_their_origin). */
TEST(prefiltered_variance_across_seeds_is_lower_at_equal_rays)
{
    dp_scene *s = h_scene_pf(H_TREE(100000));
    const int n = 24 * 24, seeds = 6;
    double var[3];
    for (int m = 0; m < 3; m++) {
        double *sum = calloc(n, sizeof *sum), *sq = calloc(n, sizeof *sq);
        for (int k = 0; k < seeds; k++) {
            dp_render_params p;
            dp_render_defaults(s, &p);
            p.mode = m == 0 ? DP_MODE_ORDINARY : DP_MODE_PREFILTERED;
            if (m == 1)
                p.traverse.near = 0.0f;
            p.width = p.height = 24;
            p.spp = 1;
            p.rays = 4;
            p.seed = (uint64_t)k + 1;
            p.threads = 2;
            float *px = h_render(s, &p, NULL);
            for (int i = 0; i < n; i++) {
                sum[i] += px[i];
                sq[i] += (double)px[i] * px[i];
            }
            free(px);
        }
        double v = 0;
        for (int i = 0; i < n; i++)
            v += (sq[i] - sum[i] * sum[i] / seeds) / (seeds - 1);
        var[m] = v / n;
        free(sum);
        free(sq);
    }
    printf("    per-pixel variance, 4 rays: ordinary %.5f, prefiltered %.5f (near 0), %.5f (default)\n", var[0], var[1],
           var[2]);
    CHECK(var[1] < 0.5 * var[0]);
    CHECK(var[2] < 0.6 * var[0]);
    dp_scene_free(s);
}

/* Occlusion-ray node visits per ray for a tree of `leaves` leaves (2 triangles
 * each), for shadow (v[0]) and AO (v[1]) rays of 4 per sample: wide cones. */
static void visits_per_wide_ray(int leaves, double v[2])
{
    char json[2048];
    snprintf(json, sizeof json,
             "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":%d,\"seed\":7},"
             "{\"procedural\":\"ground\",\"size\":20}],"
             "\"lights\":[{\"type\":\"rect\",\"corner\":[-3,9,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
             "\"camera\":{\"eye\":[1.5,9,1.5],\"look_at\":[1.5,0,0.5],\"up\":[0,0,-1],\"fov_deg\":40},"
             "\"effects\":[\"shadow\",\"ao\"],\"ao\":{\"distance\":2},\"prefilter\":{\"lambda\":1}}",
             leaves);
    /* lambda 1 on both sizes: "auto" could choose differently for each, and
     * the ratio would then measure the choice, not the tree */
    dp_scene *s = h_scene_pf(json);
    for (int e = 0; e < 2; e++) {
        dp_render_params p;
        dp_render_defaults(s, &p);
        p.effect = e;
        p.width = p.height = 24;
        p.spp = 1;
        p.rays = 4;
        p.threads = 2;
        dp_render_stats st;
        free(h_render(s, &p, &st));
        v[e] = (double)st.occlusion_node_visits / (double)st.occlusion_rays;
    }
    dp_scene_free(s);
}

TEST(wide_ray_node_visits_grow_at_most_1_3x_from_100k_to_4M_triangles)
{
    double small[2], big[2];
    visits_per_wide_ray(50000, small);
    visits_per_wide_ray(2000000, big);
    printf("    node visits per ray, 100k -> 4M triangles: shadow %.1f -> %.1f, ao %.1f -> %.1f\n", small[0], big[0],
           small[1], big[1]);
    CHECK(big[0] <= 1.3 * small[0]);
    CHECK(big[1] <= 1.3 * small[1]);
}

/* Mean difference of a prefiltered render (given classification) from ordinary at the same rays and seed. */
TEST(prefiltered_rays_cost_an_ordinary_ray_where_no_node_can_stop)
{
    dp_scene *s = h_scene_pf_keep("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":14}],"
                                  "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,3,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
                                  "\"effects\":[\"shadow\",\"ao\"]}");
    const dp_bvh *b = &s->bvh;
    const dp_prefilter *pf = &s->pf;
    CHECK(pf->opaque_nodes > pf->translucent_nodes);
    /* Every node's stop bound, bottom-up: the least squared diagonal of a
     * translucent node in its subtree; the prefilter keeps the wide tree's
     * children's (+inf where a slot is empty) and the root's. */
    float *d2 = malloc(b->nnodes * sizeof *d2);
    CHECK(d2 != NULL);
    for (uint32_t i = b->nnodes; i-- > 0;) {
        const bvh_node *nd = &b->nodes[i];
        d2[i] = (pf->flags[i] & PF_FLAG_OPAQUE) ? INFINITY : bvh_node_d2(nd);
        if (!bvh_is_leaf(nd))
            d2[i] = fminf(d2[i], fminf(d2[nd->first], d2[nd->first + 1]));
    }
    CHECK(pf->root_stop_d2 == d2[b->wide.root_ref]);
    CHECK(pf->stopw && pf->nwide == b->wide.nnodes);
    for (uint32_t k = 0; k < b->wide.nnodes; k++)
        for (int i = 0; i < BVHW_WIDTH; i++) {
            const bvhw_node *n = &b->wide.nodes[k];
            const float sw = pf->stopw[(size_t)k * BVHW_WIDTH + i];
            CHECK(n->child[i] == BVHW_EMPTY ? sw == INFINITY : sw == d2[n->ref[i]]);
        }
    free(d2);
    for (int effect = 0; effect < 2; effect++) {
        dp_render_params p;
        dp_render_defaults(s, &p);
        p.effect = effect;
        p.width = 32;
        p.height = 24;
        p.spp = 2;
        p.rays = 9;
        p.threads = 2;
        dp_render_stats so, sp;
        p.mode = DP_MODE_ORDINARY;
        float *o = h_render(s, &p, &so);
        p.mode = DP_MODE_PREFILTERED;
        float *q = h_render(s, &p, &sp);
        CHECK(sp.terminated_at_nodes == 0);
        CHECK(sp.occlusion_node_visits == so.occlusion_node_visits);
        CHECK(sp.occlusion_tri_tests == so.occlusion_tri_tests);
        CHECK(!memcmp(o, q, sizeof(float) * 32 * 24));
        free(o);
        free(q);
    }
    dp_scene_free(s);
}

/* A solid that outweighs the foliage beside it (more triangles, every node
 * opaque) must not switch the foliage's prefiltering off: the stop bounds
 * reach the minority subtree, so wide AO rays in the canopy stop at nodes as
 * they do without the solid. (A bound taken along the heavier child only,
 * tried once, traced such scenes wholly as ordinary rays.) */
TEST(prepared_scene_keeps_only_what_renders_read)
{
    const char *json = "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":3000,\"seed\":2},"
                       "{\"procedural\":\"ground\",\"size\":8}],"
                       "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,6,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
                       "\"effects\":[\"shadow\",\"ao\"]}";
    dp_scene *s = h_scene_pf(json), *k = h_scene_pf_keep(json);
    const dp_bvh *b = &s->bvh;
    CHECK(!b->nodes && !b->tris && !s->geom.tris && k->bvh.nodes && k->bvh.tris);
    CHECK(b->nnodes == k->bvh.nnodes && s->pf.nnodes == b->nnodes && b->wide.nblocks > 0);
    CHECK(bvh_bytes(b) == (size_t)b->wide.nnodes * (sizeof(bvhw_node) + sizeof(bvhw_folded)) +
                              (size_t)b->wide.nblocks * (sizeof(tri4_block) + sizeof(bvhw_sub)));
    CHECK(bvh_bytes(&k->bvh) == bvh_bytes(b) + (size_t)b->nnodes * sizeof(bvh_node) + (size_t)b->ntris * sizeof(dp_tri));
    CHECK(s->pf.params.basis == PF_CUBE3 && s->pf.nwide == b->wide.nnodes &&
          pf_bytes(&s->pf) == (size_t)b->nnodes * (PF_CUBE3_STRIDE + 2) +
                                  (size_t)b->wide.nnodes * BVHW_WIDTH * sizeof(float));
    for (int effect = 0; effect < 2; effect++) {
        dp_render_params p;
        dp_render_defaults(s, &p);
        p.effect = effect;
        p.mode = DP_MODE_PREFILTERED;
        p.width = p.height = 32;
        dp_render_stats a_st, b_st;
        float *a = h_render(s, &p, &a_st), *c = h_render(k, &p, &b_st);
        CHECK(memcmp(a, c, sizeof(float) * 32 * 32) == 0);
        CHECK(a_st.node_visits == b_st.node_visits && a_st.tri_tests == b_st.tri_tests &&
              a_st.terminated_at_nodes == b_st.terminated_at_nodes && a_st.terminated_at_nodes > 0);
        free(a);
        free(c);
    }
    dp_error err;
    CHECK(dp_scene_prepare(s, 2, NULL, &err) == DP_ERR_INVALID && strstr(err.message, "prepared already"));
    dp_scene_free(k);
    dp_scene_free(s);
}

/* stop_levels wide: a ray stops only at the wide tree's children, so it never
 * reads the stop records inside a wide node (the folded BVH2 levels, the nodes
 * packed into a block). Spoiling those records (every folded node as small as
 * a point, no packed node) changes the default render and leaves the wide one
 * bit for bit; the wide render still stops, and agrees with ordinary
 * (converged_prefiltered_renders_agree_with_ordinary_within_0_02). */
TEST(wide_stop_levels_stop_only_at_the_wide_trees_children)
{
    dp_scene *s = h_scene_pf(H_TREE(3000));
    dp_render_params p;
    dp_render_defaults(s, &p);
    CHECK(p.traverse.stop_levels == PF_STOP_ALL);
    p.width = 24;
    p.height = 18;
    p.spp = 2;
    p.rays = 4;
    p.threads = 2;
    const size_t n = 24 * 18;
    dp_render_stats st_all, st_wide;
    float *all = h_render(s, &p, &st_all);
    p.traverse.stop_levels = PF_STOP_WIDE;
    float *wide = h_render(s, &p, &st_wide);
    CHECK(st_all.terminated_at_nodes > 0 && st_wide.terminated_at_nodes > 0);
    CHECK(memcmp(all, wide, sizeof(float) * n) != 0);
    bvhw *w = &s->bvh.wide;
    for (uint32_t k = 0; k < w->nnodes; k++)
        for (int j = 0; j < w->folded[k].n; j++)
            w->folded[k].d2[j] = 0.0f;
    for (uint32_t b = 0; b < w->nblocks; b++)
        w->sub[b].n = 0;
    float *wide2 = h_render(s, &p, NULL);
    CHECK_MSG(!memcmp(wide, wide2, sizeof(float) * n), "a wide-only render read a record inside a wide node");
    p.traverse.stop_levels = PF_STOP_ALL;
    float *all2 = h_render(s, &p, NULL);
    CHECK(memcmp(all, all2, sizeof(float) * n) != 0);
    free(all);
    free(wide);
    free(wide2);
    free(all2);
    dp_scene_free(s);
}
