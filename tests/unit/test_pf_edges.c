/* test_pf_edges.c - the partitioned shared-edge matcher (pf_edges.c) against a
 * plain sort of every edge by its ends' exact bits, on a mesh large enough to
 * span several buckets, for several thread counts. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/prefilter/pf_edges.h"
#include "test.h"

/* An edge reference with its ends' bits, lower end first (the reference's key). */
typedef struct edge_ref {
    uint32_t key[6];
    uint32_t e;
} edge_ref;

static int cmp_edge_ref(const void *pa, const void *pb)
{
    const edge_ref *a = pa, *b = pb;
    int c = memcmp(a->key, b->key, sizeof a->key);
    return c ? c : (a->e > b->e) - (a->e < b->e);
}

/* The answer pf_edges promises, by sorting: per group of equal edges in
 * triangle order, the first gets first = 1 (| 2 for a pair), the others link
 * to its triangle, the second with PF_EDGE_SECOND. Returns 0, -1 out of memory. */
static int reference_edges(const dp_tri *tris, uint32_t n, uint32_t *link, uint8_t *first)
{
    uint32_t nref = 3 * n;
    edge_ref *r = malloc((size_t)nref * sizeof *r);
    if (!r)
        return -1;
    for (uint32_t e = 0; e < nref; e++) {
        uint32_t a[3], b[3];
        memcpy(a, &tris[e / 3].v[e % 3], sizeof a);
        memcpy(b, &tris[e / 3].v[(e % 3 + 1) % 3], sizeof b);
        int swap = memcmp(a, b, sizeof a) > 0;
        memcpy(r[e].key, swap ? b : a, sizeof a);
        memcpy(r[e].key + 3, swap ? a : b, sizeof a);
        r[e].e = e;
    }
    qsort(r, nref, sizeof *r, cmp_edge_ref);
    for (uint32_t i = 0; i < nref;) {
        uint32_t j = i;
        while (j < nref && !memcmp(r[j].key, r[i].key, sizeof r[i].key))
            j++;
        first[r[i].e] = (uint8_t)(1u | (j - i == 2 ? 2u : 0u));
        link[r[i].e] = 0;
        for (uint32_t k = i + 1; k < j; k++) {
            first[r[k].e] = 0;
            link[r[k].e] = (r[i].e / 3 + 1) | (k == i + 1 ? PF_EDGE_SECOND : 0u);
        }
        i = j;
    }
    free(r);
    return 0;
}

static dp_tri tri3(dp_vec3 a, dp_vec3 b, dp_vec3 c)
{
    dp_tri t = {{a, b, c}, 0.5f};
    return t;
}

/* A g x g grid of quads (each inner edge shared by two triangles), shuffled
 * and with rotated corners so edge partners lie far apart in triangle order,
 * plus a fin (three triangles on one edge) and a triangle whose corner is
 * -0 where its neighbour's is +0 (different bits: not welded). */
static dp_tri *test_mesh(int g, uint32_t *n)
{
    uint32_t m = (uint32_t)(2 * g * g + 4);
    dp_tri *t = malloc(m * sizeof *t);
    if (!t)
        return NULL;
    uint32_t k = 0;
    for (int y = 0; y < g; y++)
        for (int x = 0; x < g; x++) {
            dp_vec3 p00 = v3((float)x, (float)y, 1.0f), p10 = v3((float)x + 1, (float)y, 1.0f);
            dp_vec3 p01 = v3((float)x, (float)y + 1, 1.0f), p11 = v3((float)x + 1, (float)y + 1, 1.0f);
            int rot = (x + y) % 2;
            t[k++] = tri3(p00, p10, p11);
            t[k++] = rot ? tri3(p11, p01, p00) : tri3(p01, p00, p11);
        }
    dp_vec3 a = v3(-5.0f, 0.0f, 0.0f), b = v3(-5.0f, 1.0f, 0.0f);
    t[k++] = tri3(a, b, v3(-6.0f, 0.5f, 0.0f));
    t[k++] = tri3(b, a, v3(-4.0f, 0.5f, 0.0f));
    t[k++] = tri3(a, b, v3(-5.0f, 0.5f, 1.0f));
    t[k++] = tri3(v3(-0.0f, 0.0f, 1.0f), v3(1.0f, 0.0f, 1.0f), v3(0.5f, -1.0f, 1.0f));
    uint64_t s = 12345;
    for (uint32_t i = k - 1; i > 0; i--) { /* Fisher-Yates with a fixed LCG */
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        uint32_t j = (uint32_t)((s >> 33) % (i + 1));
        dp_tri x = t[i];
        t[i] = t[j];
        t[j] = x;
    }
    *n = k;
    return t;
}

TEST(shared_edges_match_a_sort_by_exact_bits_for_any_thread_count)
{
    uint32_t n;
    dp_tri *tris = test_mesh(120, &n); /* 86,412 references: several buckets */
    uint32_t *link = malloc((size_t)3 * n * sizeof *link);
    uint8_t *first = malloc((size_t)3 * n);
    CHECK(tris && link && first);
    CHECK(reference_edges(tris, n, link, first) == 0);
    uint32_t pairs = 0;
    for (uint32_t e = 0; e < 3 * n; e++)
        pairs += first[e] == 3;
    CHECK(pairs == 2u * 120u * 119u + 120u * 120u); /* inner grid edges and quad diagonals */
    const int threads[] = {1, 2, 7};
    for (int i = 0; i < 3; i++) {
        pf_edges pe;
        CHECK(pf_edges_find(tris, n, threads[i], &pe) == 0);
        CHECK(pe.nref == 3 * n);
        CHECK_MSG(!memcmp(pe.link, link, (size_t)3 * n * sizeof *link), "links differ at %d threads", threads[i]);
        CHECK_MSG(!memcmp(pe.first, first, (size_t)3 * n), "first flags differ at %d threads", threads[i]);
        pf_edges_free(&pe);
    }
    free(tris);
    free(link);
    free(first);
}

TEST(shared_edges_of_a_fin_link_all_three_and_keep_minus_zero_apart)
{
    dp_vec3 a = v3(0.0f, 0.0f, 0.0f), b = v3(0.0f, 1.0f, 0.0f);
    dp_tri t[4] = {tri3(a, b, v3(-1.0f, 0.5f, 0.0f)), tri3(b, a, v3(1.0f, 0.5f, 0.0f)),
                   tri3(a, b, v3(0.0f, 0.5f, 1.0f)), tri3(b, v3(-0.0f, 0.0f, 0.0f), v3(0.0f, 0.5f, -1.0f))};
    pf_edges pe;
    CHECK(pf_edges_find(t, 4, 2, &pe) == 0);
    CHECK(pe.first[0] == 1);                       /* a-b: first of three, not a pair */
    CHECK(pe.link[3] == (1u | PF_EDGE_SECOND));    /* triangle 1's b-a: the second */
    CHECK(pe.link[6] == 1u);                       /* triangle 2's a-b: a third */
    CHECK(pe.link[9] == 0 && pe.first[9] == 1);    /* b to -0: an edge of its own */
    pf_edges_free(&pe);
    CHECK(pf_edges_find(t, 0, 2, &pe) == 0 && pe.nref == 0);
    pf_edges_free(&pe);
}
