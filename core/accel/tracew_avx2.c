/* tracew_avx2.c - the wide traversals on the avx2 path (tracew_body.h). Built
 * with -mavx2 on x86-64 (Makefile); run only where the CPU has AVX2 (isa.c). */
#define TRACEW_FN(name) dp_tracew_##name##_avx2
#if defined(__AVX2__)
#include "tracew_body.h"
const int dp_tracew_avx2_built = 1;
#else
const int dp_tracew_avx2_built = 0;
#endif
