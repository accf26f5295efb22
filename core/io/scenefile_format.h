/* scenefile_format.h - the bytes of a prefiltered scene file (format version 5),
 * shared by the writer (scenefile.c) and the reader (scenefile_read.c); core/io only.
 *
 * A 128-byte header, a table of up to SF_MAX_SECTIONS sections, then each
 * section's array at a 64-byte aligned offset, so that a reader maps the file
 * and points the scene's arrays into it (no copy, no parse; STYLE.md: no
 * pointers inside data that may be written to a file and mapped). A section is
 * found by its tag, never by its place: a new kind of data (texture
 * coordinates, coverage maps) is a new tag. A reader ignores a tag it does not
 * know unless the section is marked SF_SEC_REQUIRED, in which case it refuses
 * the file (a reader that would render it wrongly without it). */
#ifndef DP_SCENEFILE_FORMAT_H
#define DP_SCENEFILE_FORMAT_H

#include <stdint.h>

#include "core/accel/bvh.h"

#define SF_MAGIC "DAPPLSC\0"
#define SF_HEADER_BYTES 128
#define SF_ENDIAN_MARK 0x01020304u
#define SF_ALIGN 64
#define SF_MAX_SECTIONS 32
#define SF_MAX_FILE_BYTES ((size_t)8 << 30)
/* The checksum is a two-level SHA-256: of the concatenated digests of the
 * SF_CHUNK_BYTES pieces of everything after the header, so the pieces hash on
 * every core at once (one core's SHA instructions run ~1.7 GB/s; a 2M-triangle
 * file is ~0.4 GB). */
#define SF_CHUNK_BYTES ((uint64_t)4 << 20)

#define SF_TAG(a, b, c, d) ((uint32_t)(a) | (uint32_t)(b) << 8 | (uint32_t)(c) << 16 | (uint32_t)(d) << 24)
enum {
    /* Version 2's NODE (BVH2 nodes) and PFDG (node diagonals) are gone: renders
     * never read them (bvh_drop_nodes). Their tags are not to be reused. */
    SEC_META = SF_TAG('M', 'E', 'T', 'A'), /* the description and file facts, JSON */
    SEC_WHDR = SF_TAG('W', 'H', 'D', 'R'), /* the wide tree's root, root box and triangle count (sf_wide_header) */
    SEC_WNOD = SF_TAG('W', 'N', 'O', 'D'), /* wide nodes (bvhw_node) */
    SEC_WFLD = SF_TAG('W', 'F', 'L', 'D'), /* folded BVH2 nodes per wide node (bvhw_folded) */
    SEC_BLK4 = SF_TAG('B', 'L', 'K', '4'), /* triangle blocks (tri4_block): the only copy of the triangles */
    SEC_WSUB = SF_TAG('W', 'S', 'U', 'B'), /* BVH2 nodes inside each block (bvhw_sub) */
    SEC_PFA8 = SF_TAG('P', 'F', 'A', '8'), /* cube3/dc records: 8-bit opacities and the gradient (version 5 on) */
    SEC_PFSH = SF_TAG('P', 'F', 'S', 'H'), /* sh6 records, int16: coefficients and the gradient (version 5 on) */
    SEC_PFFL = SF_TAG('P', 'F', 'F', 'L'), /* PF_FLAG_* per node */
    SEC_PFHT = SF_TAG('P', 'F', 'H', 'T'), /* height per node */
    /* Version 3's PFSD (every BVH2 node's stop bound) is gone: renders read only
     * the wide tree's children's (PFSW) and the root's (sf_wide_header). */
    SEC_PFSW = SF_TAG('P', 'F', 'S', 'W'), /* stop bounds per wide node, BVHW_WIDTH floats (dp_prefilter.stopw) */
    /* alpha textures (scenefile_alpha.h); empty in an untextured scene */
    SEC_TXUV = SF_TAG('T', 'X', 'U', 'V'), /* leaf-order UV records (dp_tri_uv) */
    SEC_TXMP = SF_TAG('T', 'X', 'M', 'P'), /* one sf_map per coverage map */
    SEC_TXPX = SF_TAG('T', 'X', 'P', 'X'), /* every map's level-0 codes, in map order */
};

#define SF_SEC_REQUIRED 1u /* sf_section.flags: refuse the file if the tag is unknown */

typedef struct sf_header {
    char magic[8];
    uint32_t version;
    uint32_t endian;
    uint32_t header_bytes;
    uint32_t nsections;
    uint64_t file_bytes;
    unsigned char checksum[32]; /* two-level SHA-256 of bytes [SF_HEADER_BYTES, file_bytes) */
    char id[64];                /* the scene id it was written under (not covered by the checksum) */
} sf_header;

typedef struct sf_section {
    uint32_t tag;
    uint32_t elem_size;
    uint64_t offset; /* from the start of the file, a multiple of SF_ALIGN */
    uint64_t count;  /* elements */
    uint32_t flags;  /* SF_SEC_* */
    uint32_t reserved;
} sf_section;

typedef struct sf_wide_header {
    uint32_t root;     /* bvhw.root */
    uint32_t root_ref; /* bvhw.root_ref (0) */
    uint32_t ntris;    /* triangles (lanes in use across the blocks) */
    uint32_t nnodes;   /* BVH2 nodes: the length of every per-node array */
    float root_box[6]; /* bvhw.root_box: lo x y z, hi x y z */
    float root_stop_d2;/* dp_prefilter.root_stop_d2 */
    uint32_t reserved;
} sf_wide_header;

_Static_assert(sizeof(sf_header) == SF_HEADER_BYTES, "header layout");
_Static_assert(sizeof(sf_section) == 32, "section layout");
_Static_assert(sizeof(sf_wide_header) == 48, "wide header layout");
/* The arrays are written as the structs lie in memory: a change of layout is a
 * new format version (and these asserts say where). */
_Static_assert(sizeof(tri4_block) == 176 && sizeof(bvhw_sub) == 12, "array layouts");
_Static_assert(BVHW_WIDTH != 8 || (sizeof(bvhw_node) == 256 && sizeof(bvhw_folded) == 56), "wide layouts");

/* The two-level checksum of data[0, n) (sf_header.checksum) on up to `threads`
 * threads. Returns 0, or -1 if libcrypto failed. */
int sf_checksum(const unsigned char *data, uint64_t n, int threads, unsigned char out[32]);

/* Threads for checksums: the online cores, at most 16. */
int sf_threads(void);

#endif
