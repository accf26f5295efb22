/* test_mem.c - the large-array allocator (core/util/mem.h). */
#include <stdint.h>
#include <stdlib.h>

#include "core/util/mem.h"
#include "test.h"

TEST(big_arrays_are_huge_page_aligned_small_ones_cache_line_aligned)
{
    unsigned char *small = dp_alloc_big(100), *big = dp_alloc_big((size_t)5 << 20);
    CHECK(small && big);
    CHECK((uintptr_t)small % 64 == 0);
    CHECK((uintptr_t)big % ((size_t)2 << 20) == 0);
    big[((size_t)5 << 20) - 1] = 1; /* the whole size is usable */
    free(small);
    free(big);
    unsigned char *z = dp_calloc_big((size_t)3 << 20, 2);
    CHECK(z != NULL);
    size_t nonzero = 0;
    for (size_t i = 0; i < ((size_t)6 << 20); i++)
        nonzero += z[i] != 0;
    CHECK(nonzero == 0);
    free(z);
    CHECK(dp_calloc_big(SIZE_MAX / 2, 4) == NULL); /* n * sz overflows */
    CHECK(dp_alloc_big(SIZE_MAX - 10) == NULL);
    void *zero = dp_alloc_big(0);
    CHECK(zero != NULL);
    free(zero);
}
