/* mem.c - large arrays in huge pages where the system offers them (mem.h). */
#include "mem.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#define BIG_BYTES ((size_t)4 << 20)
#define HUGE_PAGE ((size_t)2 << 20)

void *dp_alloc_big(size_t bytes)
{
    size_t b = ((bytes ? bytes : 1) + 63) & ~(size_t)63;
    if (b < bytes) /* overflow */
        return NULL;
    if (b < BIG_BYTES)
        return aligned_alloc(64, b);
    size_t rounded = (b + HUGE_PAGE - 1) & ~(HUGE_PAGE - 1);
    if (rounded < b)
        return NULL;
    void *p = aligned_alloc(HUGE_PAGE, rounded);
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    if (p)
        (void)madvise(p, rounded, MADV_HUGEPAGE); /* advice only: refused, the pages stay small */
#endif
    return p;
}

void *dp_calloc_big(size_t n, size_t sz)
{
    if (sz && n > SIZE_MAX / sz)
        return NULL;
    void *p = dp_alloc_big(n * sz);
    if (p)
        memset(p, 0, n * sz > 0 ? n * sz : 1);
    return p;
}
