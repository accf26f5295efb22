/* pf_classify.c - finds closed connected geometry, in linear time.
 *
 * Prefiltering composes children as if they were independent; a closed surface
 * (a displaced sphere, a scanned statue, each brick of a wall) is the opposite:
 * every line that enters it must leave it, and the blocked regions of
 * neighbouring nodes tile exactly. Composing them leaks light. So we weld
 * vertices by exact position, join triangles across shared edges (union-find),
 * call a component closed when nearly all its edges are shared by exactly two
 * of its triangles and it encloses volume (a double-sided leaf card is closed
 * but flat). A node holding part of such a solid is opaque: rays descend
 * through it to the real triangles instead of stopping (stopping at several
 * pieces of one surface would treat them as independent and leak). A node
 * holding whole solids only may be stopped at, and is measured directly when
 * its children split a solid. So a scanned statue is traced exactly, while a
 * bush of small closed leaves, grass, hair and tubes stay translucent. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "prefilter.h"
#include "pf_edges.h"

/* A component is closed when at least this share of its edges has exactly two triangles
 * (a scanned mesh with a few holes or dropped degenerate triangles still counts). */
#define CLOSED_EDGE_SHARE 0.95
#define CLOSED_MIN_TRIS 4
/* ... and when it encloses volume: |V| / A^1.5 (0.094 for a sphere, 0.054 for a
 * 4x2x1 brick) above this. A double-sided card is closed but encloses nothing. */
#define SOLID_MIN_VOLUME_RATIO 1e-3
/* A node makes part of a solid's surface only up to this many times the
 * solid's thickness 4|V|/A (2r for a tube of radius r, 4R/3 for a ball): a
 * node larger than that holds pieces of thin solids (strands, needles, twigs)
 * as an aggregate. Measured diagonal / thickness: blob 2.7, bunny 4.7, Buddha
 * 9.4 (so they stay exactly as opaque as before), tube hair about 125. */
#define SOLID_THICKNESS_SPAN 16.0

static uint32_t find(uint32_t *parent, uint32_t x)
{
    while (parent[x] != x) {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    return x;
}

static void unite(uint32_t *parent, uint32_t a, uint32_t b)
{
    a = find(parent, a);
    b = find(parent, b);
    if (a != b) {
        if (a < b)
            parent[b] = a;
        else
            parent[a] = b;
    }
}

/* Are two edge-adjacent triangles one flat patch (coplanar, same opacity)? */
static int same_patch(const dp_tri *a, const dp_tri *b)
{
    if (a->alpha != b->alpha)
        return 0;
    dp_vec3 na = v3_norm(v3_cross(v3_sub(a->v[1], a->v[0]), v3_sub(a->v[2], a->v[0])));
    dp_vec3 nb = v3_norm(v3_cross(v3_sub(b->v[1], b->v[0]), v3_sub(b->v[2], b->v[0])));
    return fabsf(v3_dot(na, nb)) > 0.9999f;
}

/* Joins triangles sharing an edge into one component (parent) and, when the
 * edge's first two are coplanar with the same opacity, one flat patch
 * (pparent), from pf_edges_find's links. Union by the smaller root, so each
 * set's root is its first triangle whatever the order of the joins. */
static void join_by_shared_edges(const dp_tri *tris, const pf_edges *pe, uint32_t n, uint32_t *parent,
                                 uint32_t *pparent)
{
    for (uint32_t t = 0; t < n; t++) {
        parent[t] = t;
        pparent[t] = t;
    }
    for (uint32_t e = 0; e < pe->nref; e++) {
        uint32_t l = pe->link[e];
        if (!l)
            continue;
        uint32_t f = (l & ~PF_EDGE_SECOND) - 1, t = e / 3;
        unite(parent, t, f);
        if ((l & PF_EDGE_SECOND) && same_patch(&tris[t], &tris[f]))
            unite(pparent, t, f);
    }
}

/* Per-component sums, indexed by the component's root triangle (zeroed by the caller). */
typedef struct comp_sums {
    uint32_t *edges, *two, *tris; /* edges, edges shared by exactly two triangles, triangles */
    double *vol, *area;
} comp_sums;

/* Sums each component's triangles and edges (and, where those say closed, its
 * signed volume and area), resolves each triangle's patch to its root, and
 * leaves cs->two[c] = 1 for a closed solid component, else 0. Returns the
 * number of closed components. */
static long find_closed_components(const dp_bvh *bvh, const pf_edges *pe, uint32_t *parent, uint32_t *pparent,
                                   comp_sums *cs)
{
    uint32_t n = bvh->ntris;
    for (uint32_t t = 0; t < n; t++) {
        cs->tris[find(parent, t)]++;
        pparent[t] = find(pparent, t);
    }
    for (uint32_t e = 0; e < pe->nref; e++) {
        if (!(pe->first[e] & 1))
            continue;
        uint32_t c = find(parent, e / 3);
        cs->edges[c]++;
        cs->two[c] += (pe->first[e] & 2) != 0;
    }
    /* Volume and area only where the edges already say closed (foliage's
     * two-triangle cards never are): cs->two becomes that flag. */
    uint32_t candidates = 0;
    for (uint32_t c = 0; c < n; c++) {
        cs->two[c] = cs->tris[c] >= CLOSED_MIN_TRIS && cs->edges[c] > 0 &&
                     (double)cs->two[c] >= CLOSED_EDGE_SHARE * (double)cs->edges[c];
        candidates += cs->two[c];
    }
    for (uint32_t t = 0; candidates && t < n; t++) {
        uint32_t c = find(parent, t);
        if (!cs->two[c])
            continue;
        /* Signed volume by the divergence theorem, from a point on the component
         * (its root triangle's first vertex), so it does not depend on where the
         * component sits and is 0 for any flat piece whatever its winding. */
        const dp_tri *tr = &bvh->tris[t];
        dp_vec3 ref = bvh->tris[c].v[0];
        dp_vec3 a = v3_sub(tr->v[0], ref), b = v3_sub(tr->v[1], ref), d = v3_sub(tr->v[2], ref);
        cs->vol[c] += (double)v3_dot(a, v3_cross(b, d)) / 6.0;
        cs->area[c] += 0.5 * (double)v3_len(v3_cross(v3_sub(b, a), v3_sub(d, a)));
    }
    long closed = 0;
    for (uint32_t c = 0; candidates && c < n; c++) {
        int is_closed = cs->two[c] && fabs(cs->vol[c]) > SOLID_MIN_VOLUME_RATIO * pow(cs->area[c], 1.5);
        cs->two[c] = (uint32_t)is_closed; /* reuse: component is closed */
        closed += is_closed;
    }
    return closed;
}

/* Triangles of a subtree form a contiguous range [lo, hi) in leaf order, so a
 * node holds all of a component exactly when the component's first and last
 * triangle fall inside its range. Per node, bottom-up: span = the smallest
 * first and largest last triangle of the closed components it touches, and
 * the largest diagonal of those components. A node touching a solid larger
 * than itself holds part of a surface: opaque (rays descend to the real
 * triangles). A node holding only pieces smaller than itself (whole small
 * solids, or a few cut ones such as the closed leaves of a bush) stays
 * translucent; if a child cuts a solid it is measured directly rather than
 * composed, which keeps that correlation. is_closed[c] says if component c (by
 * root triangle) is a closed solid; cmin and cmax are scratch of ntris entries.
 * Returns 0, or -1 when out of memory (flags untouched). */
static int flag_nodes_holding_solids(const dp_bvh *bvh, uint32_t *parent, const uint32_t *is_closed,
                                     const double *vol, const double *area, uint32_t *cmin, uint32_t *cmax,
                                     int hc, uint8_t *flags)
{
    uint32_t n = bvh->ntris;
    float *cdiag = malloc((size_t)n * 7 * sizeof *cdiag); /* box (6) then diagonal */
    if (!cdiag)
        return -1;
    for (uint32_t c = 0; c < n; c++) {
        cmin[c] = UINT32_MAX;
        cmax[c] = 0;
        float *b = cdiag + (size_t)c * 7;
        b[0] = b[1] = b[2] = INFINITY;
        b[3] = b[4] = b[5] = -INFINITY;
    }
    for (uint32_t t = 0; t < n; t++) {
        uint32_t c = find(parent, t);
        if (!is_closed[c])
            continue;
        cmin[c] = t < cmin[c] ? t : cmin[c];
        cmax[c] = t > cmax[c] ? t : cmax[c];
        float *b = cdiag + (size_t)c * 7;
        for (int k = 0; k < 3; k++)
            for (int a = 0; a < 3; a++) {
                float x = v3_get(bvh->tris[t].v[k], a);
                b[a] = fminf(b[a], x);
                b[3 + a] = fmaxf(b[3 + a], x);
            }
    }
    for (uint32_t c = 0; c < n; c++) {
        float *b = cdiag + (size_t)c * 7;
        if (!is_closed[c]) {
            b[6] = 0.0f;
            continue;
        }
        /* the largest node the solid makes opaque: its own size, or SOLID_THICKNESS_SPAN
         * times its thickness where it is thin */
        double diag = v3_len(v3(b[3] - b[0], b[4] - b[1], b[5] - b[2]));
        double span = area[c] > 0.0 ? SOLID_THICKNESS_SPAN * 4.0 * fabs(vol[c]) / area[c] : diag;
        b[6] = (float)(span < diag ? span : diag);
    }
    uint32_t nn = bvh->nnodes;
    uint32_t *slo = malloc((size_t)nn * sizeof *slo), *shi = malloc((size_t)nn * sizeof *shi);
    uint32_t *rlo = malloc((size_t)nn * sizeof *rlo), *rhi = malloc((size_t)nn * sizeof *rhi);
    float *sd = malloc((size_t)nn * sizeof *sd);
    uint8_t *height = malloc((size_t)nn);
    int rc = -1;
    if (!slo || !shi || !rlo || !rhi || !sd || !height)
        goto out;
    for (uint32_t i = nn; i-- > 0;) {
        const bvh_node *nd = &bvh->nodes[i];
        slo[i] = UINT32_MAX;
        shi[i] = 0;
        sd[i] = 0.0f;
        height[i] = 0;
        if (bvh_is_leaf(nd) || nd->first == 0) {
            rlo[i] = nd->first;
            rhi[i] = nd->first + nd->count;
            for (uint32_t t = nd->first; t < nd->first + nd->count; t++) {
                uint32_t c = find(parent, t);
                if (is_closed[c]) {
                    slo[i] = cmin[c] < slo[i] ? cmin[c] : slo[i];
                    shi[i] = cmax[c] + 1 > shi[i] ? cmax[c] + 1 : shi[i];
                    sd[i] = fmaxf(sd[i], cdiag[(size_t)c * 7 + 6]);
                }
            }
        } else {
            uint32_t l = nd->first, r = l + 1;
            rlo[i] = rlo[l] < rlo[r] ? rlo[l] : rlo[r];
            rhi[i] = rhi[l] > rhi[r] ? rhi[l] : rhi[r];
            slo[i] = slo[l] < slo[r] ? slo[l] : slo[r];
            shi[i] = shi[l] > shi[r] ? shi[l] : shi[r];
            sd[i] = fmaxf(sd[l], sd[r]);
            int h = 1 + (height[l] > height[r] ? height[l] : height[r]);
            height[i] = (uint8_t)(h > 255 ? 255 : h);
        }
        float diag = v3_len(v3(nd->bmax[0] - nd->bmin[0], nd->bmax[1] - nd->bmin[1], nd->bmax[2] - nd->bmin[2]));
        if (sd[i] > diag)
            flags[i] |= PF_FLAG_OPAQUE;
        else if (!bvh_is_leaf(nd) && nd->first != 0) {
            uint32_t l = nd->first, r = l + 1;
            int cut = (slo[l] != UINT32_MAX && (slo[l] < rlo[l] || shi[l] > rhi[l])) ||
                      (slo[r] != UINT32_MAX && (slo[r] < rlo[r] || shi[r] > rhi[r]));
            if (cut)
                flags[i] |= PF_FLAG_MEASURE;
        }
        /* Below h_c a node's opacity comes from its triangles: where they are pieces
         * of a closed surface (a thin solid's, held as an aggregate), measure them by
         * rays, as the per-triangle estimate counts both crossings of each line. */
        if (!(flags[i] & PF_FLAG_OPAQUE) && slo[i] != UINT32_MAX && height[i] < hc)
            flags[i] |= PF_FLAG_MEASURE;
    }
    rc = 0;
out:
    free(sd);
    free(height);
    free(cdiag);
    free(slo);
    free(shi);
    free(rlo);
    free(rhi);
    return rc;
}

long pf_analyze(const dp_bvh *bvh, uint8_t *flags, uint32_t *patch, int hc, int threads)
{
    uint32_t n = bvh->ntris;
    if (n == 0)
        return 0;
    pf_edges pe;
    if (pf_edges_find(bvh->tris, n, threads, &pe) != 0)
        return -1;
    uint32_t *parent = malloc((size_t)n * sizeof *parent);
    uint32_t *pparent = patch ? patch : malloc((size_t)n * sizeof *pparent);
    comp_sums cs = {calloc(n, sizeof *cs.edges), calloc(n, sizeof *cs.two), calloc(n, sizeof *cs.tris),
                    calloc(n, sizeof *cs.vol), calloc(n, sizeof *cs.area)};
    long closed = -1;
    if (!parent || !pparent || !cs.edges || !cs.two || !cs.tris || !cs.vol || !cs.area)
        goto out;
    join_by_shared_edges(bvh->tris, &pe, n, parent, pparent);
    closed = find_closed_components(bvh, &pe, parent, pparent, &cs);
    /* The edge and triangle counts are spent: their arrays hold each component's
     * first and last triangle from here. With no closed component no node holds
     * one, and the flags stay as they are. */
    if (flags && closed > 0 &&
        flag_nodes_holding_solids(bvh, parent, cs.two, cs.vol, cs.area, cs.edges, cs.tris, hc, flags) != 0)
        closed = -1;
out:
    pf_edges_free(&pe);
    free(parent);
    if (!patch)
        free(pparent);
    free(cs.edges);
    free(cs.two);
    free(cs.tris);
    free(cs.vol);
    free(cs.area);
    return closed;
}
