/* trace_pf_avx2.c - the prefiltered traversal on the avx2 path (trace_pf_body.h). Built
 * with -mavx2 on x86-64 (Makefile); run only where the CPU has AVX2. */
#define TRACE_PF_FN pf_transmittance_avx2
#if defined(__AVX2__)
#include "trace_pf_body.h"
#else
typedef int trace_pf_avx2_unavailable; /* not an empty translation unit */
#endif
