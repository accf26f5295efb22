/* mem.h - allocation of the large arrays a resident scene is made of. */
#ifndef DP_MEM_H
#define DP_MEM_H

#include <stddef.h>

/* Allocates `bytes` (at least 1; not zeroed), 64-byte aligned. An array of
 * 4 MiB or more is 2 MiB aligned and advised into transparent huge pages
 * (madvise MADV_HUGEPAGE, Linux; the default THP mode "madvise" uses them only
 * where asked): traversals read nodes and blocks at random across hundreds of
 * MB, and with 4 KiB pages nearly every such read also missed the TLB. Free
 * with free(). Returns NULL when out of memory. */
void *dp_alloc_big(size_t bytes);

/* dp_alloc_big of n elements of sz bytes, zeroed; NULL if n * sz overflows. */
void *dp_calloc_big(size_t n, size_t sz);

#endif
