/* pf_edges.h - which triangles share an edge: vertices welded by exact position
 * and edges matched by their welded ends, in parallel (pf_classify.c's input). */
#ifndef DP_PF_EDGES_H
#define DP_PF_EDGES_H

#include <stdint.h>

#include "core/scene/trilist.h"

/* pf_edges.link's flag: the later triangle is the second on its edge. */
#define PF_EDGE_SECOND 0x80000000u

/* What pf_edges_find returns per edge reference e = 3 t + k (edge k of triangle
 * t, from vertex k to vertex (k + 1) % 3), by array. */
typedef struct pf_edges {
    uint32_t nref;  /* 3 * ntris */
    uint32_t *link; /* 0 where e is its edge's first reference (in triangle order), else
                     * 1 + the first reference's triangle, | PF_EDGE_SECOND as above */
    uint8_t *first; /* at a first reference: 1, | 2 when exactly two references share
                     * the edge; 0 elsewhere */
} pf_edges;

/* Matches the edges of the n triangles tris with up to `threads` threads. The
 * result does not depend on the thread count: it says, per edge, which
 * triangle came first, which came second, and how many share it, exactly as
 * one pass in triangle order over one hash table would. Returns 0, or -1 out
 * of memory (then *out is zeroed). */
int pf_edges_find(const dp_tri *tris, uint32_t n, int threads, pf_edges *out);

/* Frees the arrays and zeroes *e. */
void pf_edges_free(pf_edges *e);

#endif
