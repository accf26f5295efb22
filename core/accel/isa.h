/* isa.h - which SIMD path the wide-BVH kernels take.
 *
 * Every path computes the same floating-point operations in the same order
 * per lane, so images are identical on every path (tests/unit/test_isa.c);
 * only the speed differs. The path is chosen once, at the first trace: the
 * best the CPU supports, or what DAPPLE_ISA names ("scalar", "sse2", "avx2", "avx512"), or what
 * dp_isa_select was given before. */
#ifndef DP_ISA_H
#define DP_ISA_H

#include "core/util/dp_error.h"

typedef enum dp_isa {
    DP_ISA_SCALAR = 0, /* portable C, any machine */
    DP_ISA_SSE2 = 1,   /* 4-wide SSE2: every x86-64 */
    DP_ISA_AVX2 = 2,   /* 8-wide AVX2 (x86-64 from 2013 on) */
    DP_ISA_AVX512 = 3, /* AVX-512 F + VL on 256-bit vectors: mask-register compares, compressed child lists */
    DP_ISA_COUNT
} dp_isa;

/* The path in use (chosen on the first call). */
dp_isa dp_isa_active(void);

/* Forces a path by name ("scalar", "sse2", "avx2", "avx512", or "auto" for the best available).
 * Returns DP_OK, or DP_ERR_INVALID (field "isa") for an unknown name or a path
 * this build or CPU cannot run; the active path is then unchanged. */
dp_status dp_isa_select(const char *name, dp_error *err);

/* Nonzero if this build and CPU can run the path. */
int dp_isa_available(dp_isa isa);

/* "scalar", "sse2", "avx2", "avx512". */
const char *dp_isa_name(dp_isa isa);

#endif
