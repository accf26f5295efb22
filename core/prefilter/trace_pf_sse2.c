/* trace_pf_sse2.c - the prefiltered traversal on the sse2 path (trace_pf_body.h). */
#define TRACE_PF_FN pf_transmittance_sse2
#if defined(__SSE2__)
#include "trace_pf_body.h"
#else
typedef int trace_pf_sse2_unavailable; /* not an empty translation unit */
#endif
