/* tracew_avx512.c - the wide traversals on the avx512 path (tracew_body.h).
 * Built with -mavx512f -mavx512vl on x86-64 (Makefile); run only where the CPU
 * has both (isa.c). The vectors stay 256 bits wide (eight children); what
 * AVX-512 adds is compares into mask registers and compressed child lists. */
#define TRACEW_FN(name) dp_tracew_##name##_avx512
#if defined(__AVX512F__) && defined(__AVX512VL__)
#include "tracew_body.h"
const int dp_tracew_avx512_built = 1;
#else
const int dp_tracew_avx512_built = 0;
#endif
