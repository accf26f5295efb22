/* pf_edges.c - shared edges by partitioned hashing, in parallel.
 *
 * One hash table over every vertex and edge of a 2M-triangle scene would be
 * 512 MB of slots, each probe a cache miss, on one thread. So (as a
 * partitioned hash join does) the references are first split by the top bits
 * of their hash into buckets of about BUCKET_REFS, stably (a counting sort:
 * each bucket keeps triangle order), and every bucket is then matched on its
 * own in a small table that stays in cache, buckets in parallel. A bucket
 * holds every reference of any key it holds, so what each bucket finds (the
 * first and second triangle of an edge, its count) is what one table over all
 * would find, whatever thread runs it. The partition carries each reference's key
 * with it, so a bucket reads its references in a row instead of fetching
 * each one's triangle. Vertices weld by their exact bits (as memcmp compares
 * them); a welded vertex is named by a number unique across buckets (its
 * bucket's offset plus its rank there), and an edge by its two ends'
 * numbers. */
#include "pf_edges.h"

#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/parallel.h"
#include "core/util/sampling.h"

#define BUCKET_REFS 16384u  /* references per bucket, aimed at: its table (16 bytes a slot, under half full) fits L2 */
#define MAX_BUCKET_BITS 14  /* at most 16384 buckets */
#define CHUNK_REFS 65536u   /* references per partitioning work item, at least */
#define MAX_CHUNKS 1024u

/* A reference with its key: vertices, the position's bits (x, y in key, z)
 * | edges, the ends' numbers (key; z 0). As a table slot, id is the vertex's
 * number + 1 | the edge's first reference + 1, with z its count (id 0: empty). */
typedef struct rec {
    uint64_t key;
    uint32_t z, id;
} rec;

typedef struct edge_job {
    const dp_tri *tris;
    uint32_t nref, nchunks, chunk;
    int bits, edges;   /* bucket bits; 0 welding vertices, 1 matching edges */
    uint32_t nb;       /* 1 << bits */
    uint32_t *hist;    /* nchunks x nb counts, then write offsets */
    uint32_t *bstart;  /* nb + 1: each bucket's first slot in part */
    rec *part;         /* references (in id) with their keys, by bucket, triangle order within one */
    uint32_t *vid;     /* per reference: its vertex's number + 1 */
    pf_edges *out;
    rec **table;        /* per worker, grown to the largest bucket it met */
    size_t *cap;
    atomic_int failed; /* a worker ran out of memory */
} edge_job;

static inline uint64_t vertex_key(const dp_tri *tris, uint32_t r, uint32_t *z)
{
    uint32_t b[3];
    memcpy(b, &tris[r / 3].v[r % 3], sizeof b);
    *z = b[2];
    return (uint64_t)b[0] << 32 | b[1];
}

static inline uint64_t edge_key(const uint32_t *vid, uint32_t e)
{
    uint32_t t = e / 3, k = e % 3, a = vid[e], b = vid[3 * t + (k + 1) % 3];
    return a < b ? ((uint64_t)a << 32 | b) : ((uint64_t)b << 32 | a);
}

/* Reference r with its key (vertex or edge, per the pass). */
static inline rec ref_rec(const edge_job *J, uint32_t r)
{
    rec x = {0, 0, r};
    if (J->edges)
        x.key = edge_key(J->vid, r);
    else
        x.key = vertex_key(J->tris, r, &x.z);
    return x;
}

static inline uint64_t rec_hash(const rec *x) { return dp_mix64(x->key ^ dp_mix64(x->z)); }

static inline uint32_t bucket_of(const edge_job *J, uint64_t h)
{
    return J->bits ? (uint32_t)(h >> (64 - J->bits)) : 0u;
}

static int count_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    edge_job *J = ctx;
    for (uint32_t c = begin; c < end; c++) {
        uint32_t *h = J->hist + (size_t)c * J->nb, lo = c * J->chunk, hi = lo + J->chunk;
        memset(h, 0, J->nb * sizeof *h);
        for (uint32_t r = lo; r < hi && r < J->nref; r++)
        {
            rec x = ref_rec(J, r);
            h[bucket_of(J, rec_hash(&x))]++;
        }
    }
    return 0;
}

static int scatter_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    (void)worker;
    edge_job *J = ctx;
    for (uint32_t c = begin; c < end; c++) {
        uint32_t *off = J->hist + (size_t)c * J->nb, lo = c * J->chunk, hi = lo + J->chunk;
        for (uint32_t r = lo; r < hi && r < J->nref; r++)
        {
            rec x = ref_rec(J, r);
            J->part[off[bucket_of(J, rec_hash(&x))]++] = x;
        }
    }
    return 0;
}

/* Splits the references into buckets (J->part, J->bstart) by the pass's hash. */
static void partition(edge_job *J, int threads)
{
    dp_parallel_for(threads, J->nchunks, 1, count_run, J);
    uint32_t at = 0;
    for (uint32_t b = 0; b < J->nb; b++) {
        J->bstart[b] = at;
        for (uint32_t c = 0; c < J->nchunks; c++) { /* counts become offsets, chunk order within a bucket */
            uint32_t n = J->hist[(size_t)c * J->nb + b];
            J->hist[(size_t)c * J->nb + b] = at;
            at += n;
        }
    }
    J->bstart[J->nb] = at;
    dp_parallel_for(threads, J->nchunks, 1, scatter_run, J);
}

/* Worker w's table, cleared, with at least 2 n slots (a power of two); NULL out of memory. */
static rec *table_for(edge_job *J, int w, uint32_t n, size_t *mask)
{
    size_t s = 16;
    while (s < 2 * (size_t)n)
        s *= 2;
    if (s > J->cap[w]) {
        free(J->table[w]);
        J->table[w] = malloc(s * sizeof(rec));
        J->cap[w] = J->table[w] ? s : 0;
        if (!J->table[w])
            return NULL;
    }
    memset(J->table[w], 0, s * sizeof(rec));
    *mask = s - 1;
    return J->table[w];
}

/* Welds bucket b's vertices: vid[r] = the number of r's position + 1. */
static void weld_bucket(edge_job *J, rec *tb, size_t mask, uint32_t b)
{
    uint32_t next = J->bstart[b];
    for (uint32_t i = J->bstart[b]; i < J->bstart[b + 1]; i++) {
        const rec *x = &J->part[i];
        size_t h = (size_t)rec_hash(x) & mask;
        while (tb[h].id && (tb[h].key != x->key || tb[h].z != x->z))
            h = (h + 1) & mask;
        if (!tb[h].id) {
            tb[h] = *x;
            tb[h].id = ++next; /* numbers bstart[b] + 1 .. bstart[b + 1]: unique across buckets */
        }
        J->vid[x->id] = tb[h].id;
    }
}

/* Matches bucket b's edges in triangle order: link and first, as pf_edges says. */
static void match_bucket(edge_job *J, rec *tb, size_t mask, uint32_t b)
{
    pf_edges *o = J->out;
    for (uint32_t i = J->bstart[b]; i < J->bstart[b + 1]; i++) {
        const rec *x = &J->part[i];
        uint32_t e = x->id;
        size_t h = (size_t)rec_hash(x) & mask;
        while (tb[h].id && tb[h].key != x->key)
            h = (h + 1) & mask;
        o->first[e] = 0;
        if (!tb[h].id) {
            tb[h] = (rec){x->key, 1, e + 1};
            o->link[e] = 0;
            continue;
        }
        o->link[e] = ((tb[h].id - 1) / 3 + 1) | (tb[h].z == 1 ? PF_EDGE_SECOND : 0u);
        tb[h].z++;
    }
    for (size_t h = 0; h <= mask; h++)
        if (tb[h].id)
            o->first[tb[h].id - 1] = (uint8_t)(1u | (tb[h].z == 2 ? 2u : 0u));
}

static int bucket_run(void *ctx, int worker, uint32_t begin, uint32_t end)
{
    edge_job *J = ctx;
    for (uint32_t b = begin; b < end; b++) {
        size_t mask;
        rec *tb = table_for(J, worker, J->bstart[b + 1] - J->bstart[b], &mask);
        if (!tb) {
            atomic_store(&J->failed, 1);
            return 1;
        }
        if (J->edges)
            match_bucket(J, tb, mask, b);
        else
            weld_bucket(J, tb, mask, b);
    }
    return 0;
}

int pf_edges_find(const dp_tri *tris, uint32_t n, int threads, pf_edges *out)
{
    memset(out, 0, sizeof *out);
    if (threads < 1)
        threads = 1;
    if (threads > DP_MAX_THREADS)
        threads = DP_MAX_THREADS;
    edge_job J = {.tris = tris, .nref = 3 * n, .out = out};
    atomic_init(&J.failed, 0);
    while (J.bits < MAX_BUCKET_BITS && ((size_t)BUCKET_REFS << J.bits) < J.nref)
        J.bits++;
    J.nb = 1u << J.bits;
    J.chunk = CHUNK_REFS;
    while ((J.nref + (size_t)J.chunk - 1) / J.chunk > MAX_CHUNKS)
        J.chunk *= 2;
    J.nchunks = (uint32_t)((J.nref + (size_t)J.chunk - 1) / J.chunk);
    out->nref = J.nref;
    J.hist = malloc(((size_t)J.nchunks * J.nb + 1) * sizeof *J.hist);
    J.bstart = malloc(((size_t)J.nb + 1) * sizeof *J.bstart);
    J.part = malloc(((size_t)J.nref + 1) * sizeof *J.part);
    J.vid = malloc(((size_t)J.nref + 1) * sizeof *J.vid);
    out->link = malloc(((size_t)J.nref + 1) * sizeof *out->link);
    out->first = malloc((size_t)J.nref + 1);
    J.table = calloc((size_t)threads, sizeof *J.table);
    J.cap = calloc((size_t)threads, sizeof *J.cap);
    int ok = J.hist && J.bstart && J.part && J.vid && out->link && out->first && J.table && J.cap;
    for (J.edges = 0; ok && J.edges < 2; J.edges++) {
        partition(&J, threads);
        dp_parallel_for(threads, J.nb, 1, bucket_run, &J);
        ok = !atomic_load(&J.failed);
    }
    for (int w = 0; J.table && w < threads; w++)
        free(J.table[w]);
    free(J.table);
    free(J.cap);
    free(J.hist);
    free(J.bstart);
    free(J.part);
    free(J.vid);
    if (!ok) {
        pf_edges_free(out);
        return -1;
    }
    return 0;
}

void pf_edges_free(pf_edges *e)
{
    free(e->link);
    free(e->first);
    memset(e, 0, sizeof *e);
}
