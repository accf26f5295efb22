/* trace_pf_avx512.c - the prefiltered traversal on the avx512 path (trace_pf_body.h).
 * Built with -mavx512f -mavx512vl on x86-64 (Makefile); run only where the CPU has both. */
#define TRACE_PF_FN pf_transmittance_avx512
#if defined(__AVX512F__) && defined(__AVX512VL__)
#include "trace_pf_body.h"
#else
typedef int trace_pf_avx512_unavailable; /* not an empty translation unit */
#endif
