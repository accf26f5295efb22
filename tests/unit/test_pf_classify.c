/* test_pf_classify.c - prefiltered occlusion's classification and per-node
 * method: closed meshes stop leaking, foliage keeps its speed, thin solids are
 * aggregates, correlated pieces are measured (moved from test_prefilter.c). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/prefilter/prefilter.h"
#include "core/util/sampling.h"
#include "helpers.h"
#include "test.h"

static double leak(const char *json, const char *classify, uint64_t *visits)
{
    char buf[4096];
    snprintf(buf, sizeof buf, "%.*s,\"prefilter\":{\"classify\":\"%s\",\"lambda\":1}}", (int)strlen(json) - 1, json, classify);
    dp_scene *s = h_scene_pf(buf);
    dp_render_params p;
    dp_render_defaults(s, &p);
    p.width = p.height = 32;
    p.spp = 2;
    p.rays = 16;
    p.threads = 2;
    dp_render_stats st;
    float *pf = h_render(s, &p, &st);
    *visits = st.occlusion_node_visits;
    p.mode = DP_MODE_ORDINARY;
    float *ord = h_render(s, &p, NULL);
    double d = h_mean_diff(pf, ord, 32 * 32);
    free(pf);
    free(ord);
    dp_scene_free(s);
    return d;
}

TEST(auto_classification_stops_closed_meshes_leaking_and_keeps_foliage_fast)
{
    char buddha[1024];
    snprintf(buddha, sizeof buddha,
             "{\"geometry\":[{\"mesh\":\"%s\",\"transform\":{\"scale\":0.3}},{\"procedural\":\"ground\",\"size\":20}],"
             "\"lights\":[{\"type\":\"rect\",\"corner\":[-2,6,0],\"u\":[1.5,0,0],\"v\":[0,0,1.5]}],"
             "\"camera\":{\"eye\":[1.5,4,3],\"look_at\":[0.8,1,0],\"fov_deg\":40},\"effects\":[\"shadow\"]}",
             h_data("models/happy-buddha-100k/stanford-buddha.obj"));
    const char *blob = "{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":96,\"transform\":{\"translate\":[0,1.5,0]}},"
                       "{\"procedural\":\"ground\",\"size\":20}],"
                       "\"lights\":[{\"type\":\"rect\",\"corner\":[-1,6,-1],\"u\":[2,0,0],\"v\":[0,0,2]}],"
                       "\"camera\":{\"eye\":[0,7,3],\"look_at\":[0,0,0],\"fov_deg\":45},\"effects\":[\"shadow\"]}";
    const char *scenes[] = {blob, buddha};
    for (int i = 0; i < 2; i++) {
        uint64_t v;
        double lt = leak(scenes[i], "translucent", &v), la = leak(scenes[i], "auto", &v);
        printf("    %s: mean error vs ordinary: translucent %+.4f, auto %+.4f\n", i ? "buddha" : "blob", lt, la);
        CHECK(fabs(lt) > 0.002); /* naive prefiltering really errs here (either way) */
        CHECK(fabs(la) <= fabs(lt) / 5);
    }
    uint64_t v_ord, v_tr, v_auto;
    {
        dp_scene *s = h_scene(H_TREE(50000));
        dp_render_params p;
        dp_render_defaults(s, &p);
        p.width = p.height = 32;
        p.spp = 2;
        p.rays = 16;
        p.mode = DP_MODE_ORDINARY;
        dp_render_stats st;
        free(h_render(s, &p, &st));
        v_ord = st.occlusion_node_visits;
        dp_scene_free(s);
    }
    leak(H_TREE(50000), "translucent", &v_tr);
    leak(H_TREE(50000), "auto", &v_auto);
    double sp_tr = (double)v_ord / v_tr, sp_auto = (double)v_ord / v_auto;
    printf("    tree: node-visit speed-up translucent %.2fx, auto %.2fx\n", sp_tr, sp_auto);
    CHECK(sp_tr > 1.0);
    CHECK(sp_auto >= 0.9 * sp_tr);
}

/* Where no ray can stop (a closed mesh classified opaque, so every node below
 * its top is opaque), a prefiltered ray does exactly an ordinary ray's work:
 * the same node visits, triangle tests and image, bit for bit. And the stop
 * bound of every node is the smallest squared diagonal among the translucent
 * nodes of its subtree. */
TEST(foliage_beside_a_heavier_solid_still_stops_at_nodes)
{
    const char *scene =
        "{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":3000,\"seed\":7},"
        "{\"procedural\":\"blob\",\"resolution\":60,\"radius\":1.5,\"transform\":{\"translate\":[6,2,0]}}],"
        "\"camera\":{\"eye\":[1.5,9,1.5],\"look_at\":[1.5,0,0.5],\"up\":[0,0,-1],\"fov_deg\":40},"
        "\"effects\":[\"ao\"],\"ao\":{\"distance\":2}}";
    dp_scene *s = h_scene_pf(scene);
    uint64_t blob_tris = s->bvh.ntris;
    dp_scene_free(s);
    dp_scene *t = h_scene_pf("{\"geometry\":[{\"procedural\":\"tree\",\"leaves\":3000,\"seed\":7}],"
                             "\"camera\":{\"eye\":[1.5,9,1.5],\"look_at\":[1.5,0,0.5],\"up\":[0,0,-1],\"fov_deg\":40},"
                             "\"effects\":[\"ao\"],\"ao\":{\"distance\":2}}");
    uint64_t tree_tris = t->bvh.ntris;
    CHECK(blob_tris - tree_tris > 2 * tree_tris); /* the solid outweighs the tree */
    double per_ray[2];
    for (int k = 0; k < 2; k++) {
        dp_scene *x = k ? h_scene_pf(scene) : t;
        dp_render_params p;
        dp_render_defaults(x, &p);
        p.width = 32;
        p.height = 24;
        p.spp = 2;
        p.rays = 4;
        p.threads = 2;
        p.mode = DP_MODE_PREFILTERED;
        dp_render_stats st;
        float *img = h_render(x, &p, &st);
        per_ray[k] = (double)st.terminated_at_nodes / (double)st.occlusion_rays;
        free(img);
        dp_scene_free(x);
    }
    printf("    stops per AO ray: tree %.2f, tree beside a %llu-triangle blob %.2f\n", per_ray[0],
           (unsigned long long)(blob_tris - tree_tris), per_ray[1]);
    CHECK(per_ray[0] > 0.3);
    CHECK(per_ray[1] > 0.5 * per_ray[0]);
}

/* Classification by thickness: a closed solid makes nodes opaque only up to
 * SOLID_THICKNESS_SPAN times its thickness. Tube strands (closed, watertight,
 * 2r thick) are held as an aggregate above that scale; a thick solid (the blob)
 * keeps every node it cuts opaque, as before; in a mixture each keeps its own
 * rule. Nodes below h_c holding pieces of a solid are measured, not estimated. */
static void count_flags(const dp_scene *s, uint32_t lo, uint32_t hi, uint32_t *opaque, uint32_t *measured,
                        uint32_t *nodes)
{
    *opaque = *measured = *nodes = 0;
    for (uint32_t i = 0; i < s->bvh.nnodes; i++) {
        const bvh_node *nd = &s->bvh.nodes[i];
        if (!bvh_is_leaf(nd))
            continue;
        if (nd->first < lo || nd->first >= hi) /* leaves of one item only */
            continue;
        (*nodes)++;
        *opaque += (s->pf.flags[i] & PF_FLAG_OPAQUE) != 0;
        *measured += (s->pf.flags[i] & PF_FLAG_MEASURE) != 0;
    }
}

TEST(thin_closed_solids_are_aggregates_thick_ones_stay_opaque)
{
    const char *tubes = "{\"geometry\":[{\"procedural\":\"hair\",\"profile\":\"tube\",\"sides\":3,\"strands\":1500,"
                        "\"segments\":8,\"radius\":0.8,\"seed\":3,\"opacity\":1}],\"effects\":[\"ao\"]}";
    dp_scene *s = h_scene_pf_keep(tubes);
    CHECK(s->pf.solid_components == 1500); /* every strand a closed tube */
    uint32_t opaque, measured, nodes;
    count_flags(s, 0, s->bvh.ntris, &opaque, &measured, &nodes);
    /* The leaves are at the strands' scale: a few are opaque pieces of surface,
     * most hold tube pieces of a node far larger than 2r: translucent, measured. */
    uint32_t interior_opaque = 0, interior = 0;
    for (uint32_t i = 0; i < s->bvh.nnodes; i++)
        if (!bvh_is_leaf(&s->bvh.nodes[i])) {
            interior++;
            interior_opaque += (s->pf.flags[i] & PF_FLAG_OPAQUE) != 0;
        }
    printf("    tubes: %u of %u interior nodes opaque, %u of %u leaves measured\n", interior_opaque, interior,
           measured, nodes);
    CHECK(interior_opaque * 4 < interior);
    CHECK(measured * 2 > nodes);
    dp_scene_free(s);

    s = h_scene_pf("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":48}],\"effects\":[\"ao\"]}");
    CHECK(s->pf.solid_components == 1);
    CHECK(s->pf.opaque_nodes > 0 && s->pf.translucent_nodes * 50 < s->pf.opaque_nodes);
    dp_scene_free(s);

    /* Both in one scene: the blob's leaves stay opaque, the strands' do not. */
    s = h_scene_pf_keep("{\"geometry\":[{\"procedural\":\"blob\",\"resolution\":48,\"transform\":{\"translate\":[4,0,0]}},"
                        "{\"procedural\":\"hair\",\"profile\":\"tube\",\"sides\":4,\"strands\":1000,\"segments\":6,"
                        "\"radius\":0.8,\"seed\":5,\"opacity\":1}],\"effects\":[\"ao\"]}");
    CHECK(s->pf.solid_components == 1001);
    uint32_t blob_opaque = 0, blob_leaves = 0, hair_opaque = 0, hair_leaves = 0;
    for (uint32_t i = 0; i < s->bvh.nnodes; i++) {
        const bvh_node *nd = &s->bvh.nodes[i];
        if (!bvh_is_leaf(nd))
            continue;
        int op = (s->pf.flags[i] & PF_FLAG_OPAQUE) != 0;
        if (nd->bmin[0] > 2.0f) { /* the blob sits at x = 4, the hairball at the origin */
            blob_leaves++;
            blob_opaque += op;
        } else {
            hair_leaves++;
            hair_opaque += op;
        }
    }
    printf("    mixture: blob leaves opaque %u of %u, strand leaves opaque %u of %u\n", blob_opaque, blob_leaves,
           hair_opaque, hair_leaves);
    CHECK(blob_leaves > 0 && blob_opaque == blob_leaves);
    CHECK(hair_leaves > 0 && hair_opaque * 2 < hair_leaves);
    dp_scene_free(s);
}

/* Texel opacities of the root of a BVH over l's triangles, read from its
 * triangles (h_c above the tree) by `method` with k x k samples. */
static void root_texels(const dp_trilist *l, int method, int k, float out[PF_TEXELS], uint32_t *measured)
{
    dp_bvh bvh;
    dp_error err;
    CHECK(bvh_build(&bvh, l->tris, l->count, 1, &err) == DP_OK);
    pf_build_params bp;
    pf_default_params(&bp);
    bp.hc = PF_MAX_HC;
    bp.method = method;
    bp.samples = k;
    bp.classify = PF_CLASSIFY_TRANSLUCENT;
    dp_prefilter pf;
    CHECK(pf_build(&pf, &bvh, &bp, 1, NULL, &err) == DP_OK);
    for (int t = 0; t < PF_TEXELS; t++)
        out[t] = pf.alpha8[t] / 255.0f;
    *measured = pf.measured_nodes;
    pf_free(&pf);
    bvh_free(&bvh);
}

TEST(auto_method_measures_stacked_and_crossed_cards_and_estimates_lone_ones)
{
    /* Three arrangements of 0.7-opaque unit quads in one small node: two
     * stacked 0.05 apart (every line through one crosses the other: the
     * independence estimate misjudges them), two crossed in an X, and one
     * alone (nothing to correlate). `auto` must measure
     * the first two (the same lines as `measure`, unbiased against 256 lines
     * per texel) and leave the lone quad's estimate as it is, bit for bit. */
    const float a = 0.7f;
    for (int arr = 0; arr < 3; arr++) {
        dp_trilist l;
        dp_trilist_init(&l);
        if (arr == 0) {
            for (int z = 0; z < 2; z++)
                dp_trilist_push_quad(&l, v3(0, 0, 0.05f * z), v3(1, 0, 0.05f * z), v3(1, 1, 0.05f * z),
                                     v3(0, 1, 0.05f * z), a, NULL);
        } else if (arr == 1) {
            dp_trilist_push_quad(&l, v3(0, 0, 0), v3(1, 1, 0), v3(1, 1, 1), v3(0, 0, 1), a, NULL);
            dp_trilist_push_quad(&l, v3(1, 0, 0), v3(0, 1, 0), v3(0, 1, 1), v3(1, 0, 1), a, NULL);
        } else {
            dp_trilist_push_quad(&l, v3(0, 0, 0), v3(1, 1, 0), v3(1, 1, 1), v3(0, 0, 1), a, NULL);
        }
        float est[PF_TEXELS], est16[PF_TEXELS], aut[PF_TEXELS], mea[PF_TEXELS], ref[PF_TEXELS];
        uint32_t m_est, m_est16, m_aut, m_mea, m_ref;
        root_texels(&l, PF_METHOD_ESTIMATE, 2, est, &m_est);
        root_texels(&l, PF_METHOD_ESTIMATE, 16, est16, &m_est16); /* the same 256 directions per texel as ref */
        root_texels(&l, PF_METHOD_AUTO, 2, aut, &m_aut);
        root_texels(&l, PF_METHOD_MEASURE, 2, mea, &m_mea);
        root_texels(&l, PF_METHOD_MEASURE, 16, ref, &m_ref);
        double est_err = 0, aut_bias = h_mean_diff(aut, ref, PF_TEXELS);
        for (int t = 0; t < PF_TEXELS; t++)
            est_err = fmax(est_err, fabs((double)est16[t] - ref[t]));
        if (getenv("DAPPLE_TEST_VERBOSE"))
            printf("    arrangement %d: estimate worst %.4f bias %+.4f, auto bias %+.4f, measured nodes %u\n", arr,
                   est_err, h_mean_diff(est16, ref, PF_TEXELS), aut_bias, m_aut);
        CHECK(m_est == 0 && m_est16 == 0 && m_mea >= 1);
        if (arr < 2) {
            /* measured: the same 2x2 lines per texel as `measure` (noise, no bias) */
            CHECK_MSG(m_aut >= 1, "arrangement %d: auto measured no node", arr);
            CHECK(memcmp(aut, mea, sizeof aut) == 0);
            CHECK_MSG(fabs(aut_bias) < 0.03, "arrangement %d: auto biased by %+.4f", arr, aut_bias);
        } else {
            CHECK_MSG(m_aut == 0, "a lone quad was measured (%u nodes)", m_aut);
            CHECK(memcmp(est, aut, sizeof est) == 0);
        }
        if (arr == 0) { /* stacked cards: the estimate's bias is what auto exists for (-0.022 against -0.005) */
            double eb = h_mean_diff(est16, ref, PF_TEXELS);
            CHECK_MSG(fabs(eb) > fabs(aut_bias) + 0.01, "stacked cards: estimate bias %+.4f, auto %+.4f", eb, aut_bias);
        }
        dp_trilist_free(&l);
    }
}

/* A prepared scene keeps the wide tree, its blocks and the per-node arrays a
 * render reads, nothing else (no BVH2 nodes, no triangle copies, no node
 * diagonals): its bytes are exactly those arrays', it renders bit for bit as
 * the same scene with the BVH2 kept, and it cannot be prepared twice. */
