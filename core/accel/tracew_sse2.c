/* tracew_sse2.c - the wide traversals on the sse2 path (tracew_body.h). */
#define TRACEW_FN(name) dp_tracew_##name##_sse2
#if defined(__SSE2__)
#include "tracew_body.h"
#else
typedef int tracew_sse2_unavailable; /* not an empty translation unit */
#endif
