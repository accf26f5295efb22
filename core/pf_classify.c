/* pf_classify.c - finds closed connected geometry, in linear time.
 *
 * Prefiltering composes children as if they were independent; a closed surface
 * (a displaced sphere, a scanned statue, each brick of a wall) is the opposite:
 * every line that enters it must leave it, and the blocked regions of
 * neighbouring nodes tile exactly. Composing them leaks light. So we weld
 * vertices by exact position, join triangles across shared edges (union-find),
 * call a component closed when nearly all its edges are shared by exactly two
 * of its triangles, and mark every node made mostly of such triangles, and
 * every ancestor of one, as opaque: rays descend through them to the real
 * triangles instead of stopping. Open aggregates (leaves, blades, strands,
 * tubes) have boundary edges and stay translucent. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "prefilter.h"

/* A component is closed when at least this share of its edges has exactly two triangles
 * (a scanned mesh with a few holes or dropped degenerate triangles still counts). */
#define CLOSED_EDGE_SHARE 0.95
#define CLOSED_MIN_TRIS 4

static inline uint64_t mix(uint64_t z)
{
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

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

typedef struct vslot {
    float p[3];
    uint32_t id; /* 0: empty, else vertex id + 1 */
} vslot;

typedef struct eslot {
    uint64_t key; /* (vmin + 1) << 32 | (vmax + 1); 0: empty */
    uint32_t count, tri;
} eslot;

static size_t table_size(size_t n)
{
    size_t s = 16;
    while (s < 2 * n)
        s *= 2;
    return s;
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

long pf_analyze(const dp_bvh *bvh, uint8_t *flags, uint32_t *patch)
{
    uint32_t n = bvh->ntris;
    if (n == 0)
        return 0;
    size_t vs = table_size((size_t)n * 3), es = table_size((size_t)n * 3);
    vslot *vt = calloc(vs, sizeof *vt);
    eslot *et = calloc(es, sizeof *et);
    uint32_t *parent = malloc((size_t)n * sizeof *parent);
    uint32_t *pparent = patch ? patch : malloc((size_t)n * sizeof *pparent);
    uint32_t *comp_edges = calloc(n, sizeof *comp_edges), *comp_two = calloc(n, sizeof *comp_two);
    uint32_t *comp_tris = calloc(n, sizeof *comp_tris);
    long closed = -1;
    if (!vt || !et || !parent || !pparent || !comp_edges || !comp_two || !comp_tris)
        goto out;
    uint32_t nverts = 0;
    for (uint32_t t = 0; t < n; t++) {
        parent[t] = t;
        pparent[t] = t;
        uint32_t vid[3];
        for (int k = 0; k < 3; k++) {
            const float *p = &bvh->tris[t].v[k].x;
            uint32_t bits[3];
            memcpy(bits, p, sizeof bits);
            size_t h = (size_t)mix(((uint64_t)bits[0] << 32 | bits[1]) ^ mix(bits[2])) & (vs - 1);
            while (vt[h].id && memcmp(vt[h].p, p, sizeof vt[h].p) != 0)
                h = (h + 1) & (vs - 1);
            if (!vt[h].id) {
                memcpy(vt[h].p, p, sizeof vt[h].p);
                vt[h].id = ++nverts;
            }
            vid[k] = vt[h].id;
        }
        for (int k = 0; k < 3; k++) {
            uint32_t a = vid[k], b = vid[(k + 1) % 3];
            uint64_t key = a < b ? ((uint64_t)a << 32 | b) : ((uint64_t)b << 32 | a);
            size_t h = (size_t)mix(key) & (es - 1);
            while (et[h].key && et[h].key != key)
                h = (h + 1) & (es - 1);
            if (!et[h].key) {
                et[h].key = key;
                et[h].tri = t;
            } else {
                unite(parent, t, et[h].tri);
                if (et[h].count == 1 && same_patch(&bvh->tris[t], &bvh->tris[et[h].tri]))
                    unite(pparent, t, et[h].tri);
            }
            et[h].count++;
        }
    }
    for (uint32_t t = 0; t < n; t++) {
        comp_tris[find(parent, t)]++;
        pparent[t] = find(pparent, t);
    }
    for (size_t h = 0; h < es; h++) {
        if (!et[h].key)
            continue;
        uint32_t c = find(parent, et[h].tri);
        comp_edges[c]++;
        comp_two[c] += et[h].count == 2;
    }
    closed = 0;
    for (uint32_t c = 0; c < n; c++) {
        int is_closed = comp_tris[c] >= CLOSED_MIN_TRIS && comp_edges[c] > 0 &&
                        (double)comp_two[c] >= CLOSED_EDGE_SHARE * (double)comp_edges[c];
        comp_two[c] = (uint32_t)is_closed; /* reuse: component is closed */
        closed += is_closed;
    }
    /* Bottom-up: a leaf is opaque when most of its triangles are closed geometry;
     * an interior node when either child is. */
    for (uint32_t i = bvh->nnodes; i-- > 0;) {
        const bvh_node *nd = &bvh->nodes[i];
        if (bvh_is_leaf(nd)) {
            uint32_t s = 0;
            for (uint32_t t = nd->first; t < nd->first + nd->count; t++)
                s += comp_two[find(parent, t)];
            if (flags && 2 * s > nd->count)
                flags[i] |= PF_FLAG_OPAQUE;
        } else if (flags && nd->first != 0) {
            if ((flags[nd->first] | flags[nd->first + 1]) & PF_FLAG_OPAQUE)
                flags[i] |= PF_FLAG_OPAQUE;
        }
    }
out:
    free(vt);
    free(et);
    free(parent);
    if (!patch)
        free(pparent);
    free(comp_edges);
    free(comp_two);
    free(comp_tris);
    return closed;
}
